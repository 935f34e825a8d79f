//! Estimator design: the LMI modelling layer over clarabel's semidefinite cone.

pub mod design;
pub mod design_scenario;
pub mod krein;
pub mod krein_augmented;
pub mod lmi;
pub mod observer;
pub mod periodic_norm;
