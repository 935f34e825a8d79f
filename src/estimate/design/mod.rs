//! (5.18)-(5.28) LMI design of the decentralized fault estimator: Theorems 1 (actuator
//! faults) and 2 (sensor faults) as printed, and a feasible reformulation (DESIGN.md
//! section 8, readings 9 and 10), each verified by the exact l2 gain of the period-lifted
//! error system ([`super::periodic_norm`]).
//!
//! # The error model (5.20)/(5.22) with the lifted fault buffer
//! The fault buffer `f(k, j)` has the layout of the state buffer `x(k, j)` (3.10), with
//! block size `s_i` for sub-system `i`; for the three-tank with sensor faults
//! `f(k, 0) = [f1(k-1,1), f2(k-1,2), f1(k-1,3), f1(k,0), f2(k,0), f3(k,0)]` (Section 6.3.1).
//! Per step `j -> j+1`:
//!
//! * `A_f(j)` (6.6)/(6.11) shifts the buffer and gives each new entry of sub-system `i` the
//!   value of `i`'s newest fault sample (the fault is constant between samples);
//! * `E_f(j)` (6.11) puts `E_d,fi` on that newest fault sample in the rows of `i`'s new
//!   state sample (the fault held over `i`'s sampling interval, as `B_d` holds `d`);
//! * the residuals of step `j` are those CS `i` uses when it updates at unit `j+1`:
//!   non-shared (5.2), `r_i` of `i`'s newest sample in `x(k, j)`; shared (5.11), also the
//!   residuals of every sample of a coupled sub-system that `A(j)` uses in `i`'s update
//!   (the held neighbour samples of (3.8)-(3.9)). A residual row of buffer entry `p` is
//!   `C_i x_p + F_d,fi f_p + v`, which gives `C_r(j)`, `F_f(j)` (6.6) and `D_d = [0 I]`;
//! * the gain pattern (5.6)/(5.7), (5.14)/(5.15): `L(j)` and `V(j)` are zero except in the
//!   rows of the new samples, and the rows of sub-system `i` read only `i`'s own residual
//!   (non-shared) or the residuals of the entries its row of `A(j)` reads (shared).
//!
//! ```text
//!   e(k, j+1) = A_e(j) e(k, j) + B_e(j) w̄(k, j),  e = [e_x; e_f],  w̄ = [d; v; Δf]
//!   A_e = A_e0 + Q A_e1,  A_e0 = [A E_f; 0 A_f],  A_e1 = -[C_r F_f],  Q = [L; V]
//!   B_e = B_e0 + Q B_e1,  B_e0 = [B_d 0 0; 0 0 I], B_e1 = -[0 I 0]
//! ```
//!
//! The scheduler state of (3.26) is left out: under the sampling schedule of Section 6.3,
//! (6.7) has `C_sy = 0` and `A_s = 0`, so no residual reads it and its error is a copy of
//! past output errors that no gain corrects (`L̄_s = [L_s; 0]`).
//!
//! # Theorems 1 and 2 as printed
//! Both are the same LMIs on this model (Theorem 1 has `F_f = 0`, Theorem 2 `E_f = 0`):
//!
//! ```text
//!   (5.24) [P(j+1) - 2I   A_e(j) - α I]          (5.25) [P(j+1) - 2I  A_e(j)  B_e(j)  0 ]
//!          [*             -τ² P(j)   ] << 0             [*            -P(j)   0       I ]
//!                                                       [*            *       -γ I    0 ]
//!                                                       [*            *       *      -γ I] << 0
//! ```
//!
//! with `P(j) >> 0`. [`literal()`] reports them infeasible (reading 9: `P < 2I` and a buffer
//! step that copies a sample) and runs LMI Lab's `feasp` on them.
//!
//! # The reformulation (reading 9)
//! The bound `-P^{-1}(j+1) <= P(j+1) - 2I` is replaced by `-G P^{-1} G^T <= P(j+1) - G - G^T`
//! with a slack `G(j)` that is block diagonal over the samples of the buffer, one block per
//! sample joining its state and fault rows ([`FaultBufferModel::slack_mask`]: with the two
//! apart, pump faults are infeasible), and `Z = G Q`:
//!
//! ```text
//!   [P(j+1) - G - G^T   G A_e0 + Z A_e1   G B_e0 + Z B_e1   0 ]
//!   [*                  -P(j)             0                 I ]
//!   [*                  *                 -γ I              0 ]
//!   [*                  *                 *                -γ I] << 0 ,   Q = G^{-1} Z .
//! ```
//!
//! `G = I` gives back (5.25); a block-diagonal `G` keeps the gain pattern in `Q`, and the
//! LMI implies the exact periodic bounded-real inequality (congruence with
//! `diag(G^{-1}, I, I, I)`), hence `||e|| <= γ ||w̄||` and `ρ(Φ_e) < 1`. A bound `r` on the
//! spectral radius of the error monodromy `Φ_e` (reading 10: not the per-unit poles) is
//! imposed by the same dilation of the periodic Lyapunov inequality
//! `A_e^T(j) P_r(j+1) A_e(j) <= β² P_r(j)` with `β = r^{1/θ}`, which gives
//! `Φ_e^T P_r(0) Φ_e <= r² P_r(0)`.
//!
//! # The problem solved
//! [`design`] solves an equivalent, smaller form of these LMIs (the output block removed by
//! a Schur complement, dead states and unused inputs left out, copied samples eliminated):
//! docs/design-reformulation.md derives it and shows that it has the same feasible `(Q, γ)`.
//!
//! # Modules
//! `fault_buffer` builds the error model, `lmis` the LMI blocks both designs share,
//! `literal` runs the Theorems as printed, `reformulated` the design, `structure` the
//! block structure of `P(j)` of the structured design, `printed` holds Section 6.3's gains.

mod fault_buffer;
mod literal;
mod lmis;
mod printed;
mod reformulated;
mod structure;

pub use fault_buffer::FaultBufferModel;
pub use literal::{literal, LiteralOutcome, LiteralSettings};
pub use printed::ThesisCase;
pub use reformulated::{design, design_observed, Design, DesignSettings, GammaSearch, GammaTrial};
pub use structure::LyapunovStructure;

use super::lmi::LmiError;
use super::periodic_norm::NormError;
use nalgebra::DMatrix;

/// Errors of the design.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum DesignError {
    /// The LMI layer failed (infeasible, no answer, verification).
    #[error("LMI: {0}")]
    Lmi(#[from] LmiError),
    /// The exact l2 gain could not be computed.
    #[error("l2 gain: {0}")]
    Norm(#[from] NormError),
    /// A given gain has an entry outside the derived pattern, or the wrong size.
    #[error("gains, unit {unit}: {detail}")]
    Gain {
        /// The step `j`.
        unit: usize,
        /// What is wrong.
        detail: String,
    },
    /// The returned gains fail the exact check: l2 gain above `γ` or `ρ(Φ_e)` above the bound.
    #[error(
        "the design fails its exact check: l2 gain {l2_gain} for gamma {gamma}, spectral radius {spectral_radius}"
    )]
    NotVerified {
        /// The `γ` the LMIs certified.
        gamma: f64,
        /// The exact l2 gain of the gains.
        l2_gain: f64,
        /// `ρ(Φ_e)`.
        spectral_radius: f64,
    },
    /// The plant has no fault channel.
    #[error("the plant has no fault channel: nothing to estimate")]
    NoFault,
    /// A setting is out of range.
    #[error("design setting `{field}`: {message}")]
    Settings {
        /// The field.
        field: &'static str,
        /// Why.
        message: String,
    },
}

/// The residual structure of the decentralized observer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Residuals {
    /// (5.2): CS `i` uses only its own residual; gains (5.6)/(5.7).
    NonShared,
    /// (5.11): CS `i` also uses the residuals of the coupled CSs; gains (5.14)/(5.15).
    Shared,
}

/// One residual row of step `j`: row `row` of `y_i` of the sample at `entry` of `x(k, j)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ResidualRow {
    /// Position of the sample in the buffer layout of unit `j`.
    pub entry: usize,
    /// Sub-system.
    pub subsystem: usize,
    /// Row of `y_i`.
    pub row: usize,
}

/// The observer gains `L(j)` (`n x m_r(j)`) and `V(j)` (`n_f x m_r(j)`) of (5.19), zero
/// outside the pattern.
#[derive(Debug, Clone, PartialEq)]
pub struct Gains {
    /// `L(j)`.
    pub l: Vec<DMatrix<f64>>,
    /// `V(j)`.
    pub v: Vec<DMatrix<f64>>,
}

/// The exact figures of a design's error system (5.22).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Verification {
    /// `ρ(Φ_e)`, the spectral radius of the error monodromy matrix.
    pub spectral_radius: f64,
    /// The exact l2 gain `w̄ -> e` of the period-lifted error system (infinite if
    /// `ρ(Φ_e) >= 1`).
    pub l2_gain: f64,
    /// Where the gain peaks, radians per period.
    pub frequency: f64,
}

#[cfg(test)]
mod tests;
