//! Estimator design: the LMI modelling layer over clarabel's semidefinite cone.

pub mod krein;
pub mod krein_augmented;
pub mod lmi;
