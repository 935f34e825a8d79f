//! Fault estimators and their design.
//!
//! * [`krein`], [`krein_augmented`]: the centralized Krein-space H-infinity estimators of
//!   Chapter 4 (Algorithm 1 and the fault-augmented model of DESIGN.md reading 8);
//! * [`lmi`]: a small LMI modelling layer over clarabel's semidefinite cone;
//! * [`design`], [`design_scenario`]: the decentralized observer gains of Theorems 1-2 and
//!   their reformulation (reading 9); [`periodic_norm`]: the exact l2 gain that verifies them;
//! * [`observer`]: the decentralized observer run per control station (5.2)/(5.11);
//! * [`dense`]: dense eigenvalues, LU and Cholesky solves by LAPACK; [`lanczos`]: the
//!   largest eigenvalue of an operator given by its products.

pub mod dense;
pub mod design;
pub mod design_scenario;
pub mod krein;
pub mod krein_augmented;
pub mod lanczos;
pub mod lmi;
pub mod observer;
pub mod periodic_norm;

/// Which estimator runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// Algorithm 1 as written (fault as memoryless unknown input).
    Krein,
    /// The fault-augmented Krein-space estimator (reading 8).
    KreinAugmented,
    /// The decentralized observer (5.2)/(5.11), one per control station.
    Observer,
}

impl EstimatorKind {
    /// The name used in scenario files, summaries and messages.
    pub fn name(&self) -> &'static str {
        match self {
            EstimatorKind::Krein => "krein",
            EstimatorKind::KreinAugmented => "krein_augmented",
            EstimatorKind::Observer => "observer",
        }
    }
}
