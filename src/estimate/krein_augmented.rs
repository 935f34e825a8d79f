//! The Krein-space H-infinity estimator on the fault-augmented integrated model
//! (DESIGN.md section 8, reading 8).
//!
//! Algorithm 1 treats `f(k, j)` as an unknown input without memory, so a constant bias
//! shows as a spike at each edge and is then absorbed into the state estimate. Here the
//! fault is a state with (optionally leaky) integrator dynamics, as in the observers of
//! Chapter 5:
//!
//! ```text
//!   [x̄]⁺   [Ā  Ē_f ] [x̄]   [B̄]     [ḡ]   [B̄_d  0     ] [w ]
//!   [f ]  = [0  ρ I ] [f ] + [0 ] u + [0 ] + [0    W_f I ] [Δf]
//!   y_s   = [C̄  F̄_f] [x̄; f] + [D̄_d 0] [w; Δf] ,     s = f = [0 I] [x̄; f] ,
//! ```
//!
//! and the same recursion ([`super::krein`]) estimates `s = f` as a state. `W_f` weighs
//! the fault increment against the state disturbances: larger tracks faster with more
//! fault-free noise. With `ρ = 1` (a pure integrator) `P` never converges, so `γ_min`
//! grows with the run length (reading 8); `ρ < 1` gives a detectable, stabilisable model
//! whose Riccati recursion converges and whose conditions hold for any run length above
//! the stationary `γ`.

use super::krein::{KreinModel, KreinStep};
use crate::periodic::integrated::IntegratedModel;
use nalgebra::{DMatrix, DVector};

/// Parameters of the fault model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultModel {
    /// Weight `W_f` of the fault increment per step.
    pub weight: f64,
    /// Leak `ρ` (1 = integrator; `0 < ρ <= 1`).
    pub leak: f64,
}

impl Default for FaultModel {
    /// `W_f = 0.1`, `ρ = 1` (the values checked in reading 8).
    fn default() -> Self {
        FaultModel { weight: 0.1, leak: 1.0 }
    }
}

/// The augmented estimation model; the state is `[x̄; f]`.
pub fn augmented_model(m: &IntegratedModel, fault: FaultModel) -> KreinModel {
    let s = m.ff[0].ncols();
    let steps = (0..m.theta())
        .map(|j| {
            let n = m.a[j].nrows();
            let nw = m.bd[j].ncols();
            let rows = m.c[j].nrows();
            let mut a = DMatrix::zeros(n + s, n + s);
            a.view_mut((0, 0), (n, n)).copy_from(&m.a[j]);
            a.view_mut((0, n), (n, s)).copy_from(&m.ef[j]);
            a.view_mut((n, n), (s, s)).fill_diagonal(fault.leak);
            let mut b = DMatrix::zeros(n + s, m.b[j].ncols());
            b.rows_mut(0, n).copy_from(&m.b[j]);
            let mut g = DVector::zeros(n + s);
            g.rows_mut(0, n).copy_from(&m.affine[j]);
            let mut gw = DMatrix::zeros(n + s, nw + s);
            gw.view_mut((0, 0), (n, nw)).copy_from(&m.bd[j]);
            gw.view_mut((n, nw), (s, s)).fill_diagonal(fault.weight);
            let mut h = DMatrix::zeros(rows, n + s);
            h.columns_mut(0, n).copy_from(&m.c[j]);
            h.columns_mut(n, s).copy_from(&m.ff[j]);
            let mut jm = DMatrix::zeros(rows, nw + s);
            jm.columns_mut(0, nw).copy_from(&m.dd[j]);
            let mut l = DMatrix::zeros(s, n + s);
            l.view_mut((0, n), (s, s)).fill_with_identity();
            KreinStep { a, b, g, gw, h, j: jm, l, t: DMatrix::zeros(s, nw + s), targets: (0..s).collect() }
        })
        .collect();
    KreinModel { steps, channels: s }
}
