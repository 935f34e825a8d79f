//! Fault estimators and their design.
//!
//! * [`krein`], [`krein_augmented`]: the centralized Krein-space H-infinity estimators of
//!   Chapter 4 (Algorithm 1 and the fault-augmented model of DESIGN.md reading 8);
//! * [`lmi`]: a small LMI modelling layer over clarabel's semidefinite cone;
//! * [`design`], [`design_scenario`]: the decentralized observer gains of Theorems 1-2 and
//!   their reformulation (reading 9); [`periodic_norm`]: the exact l2 gain that verifies them;
//! * [`observer`]: the decentralized observer run per control station (5.2)/(5.11).

pub mod design;
pub mod design_scenario;
pub mod krein;
pub mod krein_augmented;
pub mod lmi;
pub mod observer;
pub mod periodic_norm;
