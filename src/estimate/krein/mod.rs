//! Krein-space H-infinity fault estimation: Algorithm 1 (Chapter 4) and the recursion it
//! shares with the fault-augmented estimator of [`super::krein_augmented`].
//!
//! # The recursion
//!
//! Both estimators are instances of one Krein-space filter for a theta-periodic model
//!
//! ```text
//!   z(k, j+1) = A z + B u + g + G η ,     η: all unknown inputs, <η, η> = I
//!   y(k, j)   = H z + J η                 (the delivered measurements y_s)
//!   s(k, j)   = L z + T η                 (the signal to estimate: the fault)
//! ```
//!
//! with criterion (4.1): `Σ |ŝ - s|² < γ² (|z(0,0)|²_{Π0⁻¹} + Σ |η|²)`. Stacking `y` and
//! the fictitious observation `ŝ = s + v_f`, `<v_f, v_f> = -γ² I`, (4.15) gives
//!
//! ```text
//!   R = [Θ  S ]     Θ = H P Hᵀ + J Jᵀ                      (4.16)
//!       [Sᵀ V ]     S = H P Lᵀ + J Tᵀ,  V = L P Lᵀ + T Tᵀ - γ² I
//!   R = M Λ Mᵀ,     M = [I 0; Sᵀ Θ⁻¹ I],  Λ = diag(Θ, Ξ),  Ξ = V - Sᵀ Θ⁻¹ S   (4.18)
//! ```
//!
//! and the estimator exists if and only if `Θ > 0` and `Ξ < 0` at every step (4.26).
//! With `N = A P Hᵀ + G Jᵀ`, `Q = A P Lᵀ + G Tᵀ`, `K = N Θ⁻¹` (4.25) and
//! `W = Q - N Θ⁻¹ S`:
//!
//! ```text
//!   ŝ(k, j)       = L ẑ + Sᵀ Θ⁻¹ ỹ ,          ỹ = y - H ẑ                (4.17), (4.19)
//!   ẑ(k, j+1|j)   = A ẑ + B u + g + K ỹ                                    (4.23)
//!   P(k, j+1)     = A P Aᵀ + G Gᵀ - N Θ⁻¹ Nᵀ + W (-Ξ)⁻¹ Wᵀ                (4.24)
//! ```
//!
//! The last line is `A P Aᵀ + G Gᵀ - [N Q] R⁻¹ [N Q]ᵀ` evaluated through the triangular
//! factorisation of `R` (Cholesky factors of `Θ` and `-Ξ`, no explicit inverse). (The
//! thesis prints `M` with `-F̄ᵀΘ⁻¹`: that is `M⁻¹`; the factorisation above is the one
//! that reproduces `R`.) For Algorithm 1 (`H = C̄`, `J = [D̄_d F̄_f]`, `L = 0`,
//! `T = [0 I]`) these are exactly (4.15)-(4.25).
//!
//! # Known inputs
//!
//! The known input enters by superposition (4.10)-(4.11): the filter propagates the
//! known-input response `x_u` of the model separately, estimates the state `x_d` driven
//! by the unknown inputs from `y_d = y - H x_u`, and reports `x̂ = x_u + x̂_d`.
//!
//! # Conditions, defined behaviour
//!
//! The conditions (4.26) are checked at every step. A violated condition is recorded
//! ([`Violation`]: which step, which condition, by how much) and the step goes on:
//! * `Θ` not positive definite (a zero row, e.g. the literal (6.5) loss form): the rows
//!   with a non-positive pivot are dropped for this step, a time update for them
//!   (reading 6);
//! * `Ξ` not negative definite (γ below what the step needs): the step uses the smallest
//!   `γ' > γ` with `Ξ(γ') <= -δ I`, `δ = 1e-9 max(1, γ²)`, so `P` stays positive
//!   definite and the estimate finite. The output reports the `γ` used.
//!
//! A measurement that is absent (`None`) or not finite is treated as lost for this step
//! (reading 6), so a NaN never reaches the state.
//!
//! # Riccati horizon (reading 7)
//!
//! [`Horizon::Continuous`] runs one recursion from `P(0,0) = Π0`;
//! [`Horizon::ResetPerPeriod`] restarts `P(k, 0) = Π0` at every period, following the sums
//! over one period in (4.17) and (4.20).

mod filter;
mod gamma;
mod kernel;
mod model;

pub use filter::KreinFilter;
pub use gamma::{gamma_min, gamma_stationary};
pub use model::{active_channels, algorithm1_model, KreinModel, KreinStep};

use nalgebra::{DMatrix, DVector};

/// Riccati horizon (reading 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Horizon {
    /// One recursion from `P(0,0) = Π0`.
    #[default]
    Continuous,
    /// `P(k, 0) = Π0` at every period start.
    ResetPerPeriod,
}

impl Horizon {
    /// The name used in scenario files and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Horizon::Continuous => "continuous",
            Horizon::ResetPerPeriod => "reset_per_period",
        }
    }
}

/// Settings of the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinSettings {
    /// Performance level `γ` of (4.1).
    pub gamma: f64,
    /// `Π0` (`n x n`, positive definite).
    pub pi0: DMatrix<f64>,
    /// Initial state estimate `ẑ(0, 0|-1)`.
    pub z0: DVector<f64>,
    /// Riccati horizon.
    pub horizon: Horizon,
}

/// Which condition of (4.26) failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// `Θ(k, j) > 0`.
    ThetaPositive,
    /// `Ξ(k, j) < 0`.
    XiNegative,
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Condition::ThetaPositive => "Theta > 0",
            Condition::XiNegative => "Xi < 0",
        })
    }
}

/// A violated condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Violation {
    /// Period `k`.
    pub k: u64,
    /// Unit `j`.
    pub j: usize,
    /// The condition.
    pub condition: Condition,
    /// By how much: the smallest eigenvalue of `Θ` (<= 0) or the largest of `Ξ` (>= 0).
    pub amount: f64,
}

/// What one step produces, borrowed from the filter's own storage (valid until the next
/// step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput<'a> {
    /// Fault estimate of every channel (channels not estimated at this unit keep their
    /// last value).
    pub f_hat: &'a DVector<f64>,
    /// Which channels were estimated at this step.
    pub fresh: &'a [bool],
    /// State estimate `x̂(k, j|j-1)` used in this step (known-input part included).
    pub z_hat: &'a DVector<f64>,
    /// Innovation `ỹ`, one entry per row of `y_s(k, j)`; `0` in the rows not used (lost,
    /// or dropped for a `Θ` that is not positive definite).
    pub innovation: &'a DVector<f64>,
    /// The `γ` this step used (> settings' γ only after a violated `Ξ < 0`).
    pub gamma_used: f64,
    /// Violations found in this step.
    pub violations: &'a [Violation],
}

/// How a data-free Riccati run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RiccatiOutcome {
    /// A condition of (4.26) failed.
    Violated(Violation),
    /// `P(k, 0)` converged after this many periods.
    Stationary {
        /// Periods run.
        periods: u64,
    },
    /// All periods ran without violation (and without convergence, if it was tested).
    Completed,
}

#[cfg(test)]
mod tests;
