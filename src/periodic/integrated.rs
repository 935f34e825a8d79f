//! (3.26) The integrated plant-scheduler model `P - S`.
//!
//! With `x̄ = [x; x_s]` and `w = [d; v]` (3.25):
//!
//! ```text
//!   x̄(k, j+1) = Ā(j) x̄(k, j) + B̄(j) u(k, j) + B̄_d(j) w(k, j) + Ē_f(j) f(k, j) + ḡ(j)
//!   y_s(k, j) = C̄(j) x̄(k, j) + D̄_d(j) w(k, j) + F̄_f(j) f(k, j)
//!
//!   Ā = [A        B C_su]   B̄ = [B D_su]   B̄_d = [B_d   0  ]   Ē_f = [E_f      ]
//!       [B_sy C   A_s   ]       [B_su  ]         [0    B_sy]         [B_sy F_f ]
//!   C̄ = [D_sy C   C_sy]     D̄_d = [0  D_sy]    F̄_f = D_sy F_f ,   ḡ = [g; 0] .
//! ```
//!
//! `v(k, j)` has the size `m(j)` of `y(k, j)`, so `w(k, j)` has size `n_d + m(j)`.
//!
//! Faults of delayed samples (DESIGN.md section 8, reading 5): read literally, the fault
//! in a delayed sample reaches `y_s` only through the scheduler state (`B_sy F_f` in
//! `Ē_f`), one or more units after `f(k, j)` of that unit, so Algorithm 1 never sees it
//! in `F̄_f` and cannot estimate it. [`DelayedFault::CurrentFault`] instead takes the
//! fault as constant within the period: the stored sample carries no fault and the
//! delivered row gets the channel's `F_f` row on the current `f(k, j)`.

use super::lifting::LiftedModel;
use crate::plant::CoupledPlant;
use crate::schedule::scheduler::{Delivered, SchedulerModel};
use nalgebra::{DMatrix, DVector};

/// How the fault of a delayed sample enters the integrated model (reading 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DelayedFault {
    /// Fault constant within the period: delayed rows see the current fault.
    #[default]
    CurrentFault,
    /// As (3.26) is printed: the stored sample carries the fault of its own unit.
    Literal,
}

/// The integrated model (3.26), one matrix per unit `j`.
#[derive(Debug, Clone, PartialEq)]
pub struct IntegratedModel {
    /// `Ā(j)`.
    pub a: Vec<DMatrix<f64>>,
    /// `B̄(j)`.
    pub b: Vec<DMatrix<f64>>,
    /// `B̄_d(j)`.
    pub bd: Vec<DMatrix<f64>>,
    /// `C̄(j)`.
    pub c: Vec<DMatrix<f64>>,
    /// `D̄_d(j)`.
    pub dd: Vec<DMatrix<f64>>,
    /// `Ē_f(j)`.
    pub ef: Vec<DMatrix<f64>>,
    /// `F̄_f(j)`.
    pub ff: Vec<DMatrix<f64>>,
    /// `ḡ(j)`: the lifted model's constant-input response, zero on the scheduler rows.
    pub affine: Vec<DVector<f64>>,
    /// Rows of `y_s(k, j)`.
    pub delivered: Vec<Vec<Delivered>>,
    /// Plant part of the state, `n`.
    pub n_plant: usize,
    /// Scheduler part of the state, `n_s`.
    pub n_s: usize,
    /// Size of the lifted process disturbance `d`, the first block of `w`.
    pub n_d: usize,
}

/// Stacks `[[a, b], [c, d]]`; the blocks must agree in size.
fn block2(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>, d: &DMatrix<f64>) -> DMatrix<f64> {
    let (r1, r2) = (a.nrows(), c.nrows());
    let (c1, c2) = (a.ncols(), b.ncols());
    let mut m = DMatrix::zeros(r1 + r2, c1 + c2);
    m.view_mut((0, 0), (r1, c1)).copy_from(a);
    m.view_mut((0, c1), (r1, c2)).copy_from(b);
    m.view_mut((r1, 0), (r2, c1)).copy_from(c);
    m.view_mut((r1, c1), (r2, c2)).copy_from(d);
    m
}

impl IntegratedModel {
    /// (3.26) from the lifted plant and the scheduler model.
    ///
    /// # Panics
    /// If the two models have different `theta` or the scheduler was built for other
    /// output sizes (both come from one schedule in [`crate::model`]).
    pub fn build(plant: &CoupledPlant, lifted: &LiftedModel, s: &SchedulerModel, fault: DelayedFault) -> Self {
        let theta = lifted.theta();
        assert_eq!(theta, s.theta(), "lifted and scheduler models differ in theta");
        let n = lifted.n();
        let f_off = plant.offsets(|sub| sub.s());
        let mut out = IntegratedModel {
            a: Vec::with_capacity(theta),
            b: Vec::with_capacity(theta),
            bd: Vec::with_capacity(theta),
            c: Vec::with_capacity(theta),
            dd: Vec::with_capacity(theta),
            ef: Vec::with_capacity(theta),
            ff: Vec::with_capacity(theta),
            affine: Vec::with_capacity(theta),
            delivered: s.delivered.clone(),
            n_plant: n,
            n_s: s.n_s,
            n_d: lifted.bd[0].ncols(),
        };
        for j in 0..theta {
            let (a, b, bd, c) = (&lifted.a[j], &lifted.b[j], &lifted.bd[j], &lifted.c[j]);
            let m_j = c.nrows();
            let m_s = s.d_sy[j].nrows();
            let nd = bd.ncols();
            out.a.push(block2(a, &(b * &s.c_su[j]), &(&s.b_sy[j] * c), &s.a_s[j]));
            let mut bbar = DMatrix::zeros(n + s.n_s, b.ncols());
            bbar.rows_mut(0, n).copy_from(&(b * &s.d_su[j]));
            bbar.rows_mut(n, s.n_s).copy_from(&s.b_su[j]);
            out.b.push(bbar);
            out.bd.push(block2(bd, &DMatrix::zeros(n, m_j), &DMatrix::zeros(s.n_s, nd), &s.b_sy[j]));
            let mut cbar = DMatrix::zeros(m_s, n + s.n_s);
            cbar.columns_mut(0, n).copy_from(&(&s.d_sy[j] * c));
            cbar.columns_mut(n, s.n_s).copy_from(&s.c_sy[j]);
            out.c.push(cbar);
            let mut dd = DMatrix::zeros(m_s, nd + m_j);
            dd.columns_mut(nd, m_j).copy_from(&s.d_sy[j]);
            out.dd.push(dd);
            let ff = &lifted.ff[j];
            let mut ef = DMatrix::zeros(n + s.n_s, ff.ncols());
            ef.rows_mut(0, n).copy_from(&lifted.ef[j]);
            let mut ffbar = &s.d_sy[j] * ff;
            match fault {
                DelayedFault::Literal => ef.rows_mut(n, s.n_s).copy_from(&(&s.b_sy[j] * ff)),
                DelayedFault::CurrentFault => {
                    for (row, d) in s.delivered[j].iter().enumerate().filter(|(_, d)| d.delay > 0) {
                        let sub = &plant.subsystems()[d.subsystem];
                        ffbar.view_mut((row, f_off[d.subsystem]), (1, sub.s())).copy_from(&sub.ff.row(d.row));
                    }
                }
            }
            out.ef.push(ef);
            out.ff.push(ffbar);
            let mut g = DVector::zeros(n + s.n_s);
            g.rows_mut(0, n).copy_from(&lifted.affine[j]);
            out.affine.push(g);
        }
        out
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a.len()
    }

    /// The model with the unknown inputs weighted, `w = [σ_d d; σ_v v]` with `d`, `v` of
    /// unit size: the first `n_d` columns of `B̄_d` and `D̄_d` (they carry `d`) are scaled
    /// by `process`, the others (they carry `v`) by `measurement`. This tells an
    /// H-infinity estimator the relative size of the disturbances (the thesis uses 1, 1).
    pub fn with_noise_weights(&self, process: f64, measurement: f64) -> IntegratedModel {
        let mut out = self.clone();
        for (bd, dd) in out.bd.iter_mut().zip(out.dd.iter_mut()) {
            for m in [bd, dd] {
                let cols = m.ncols();
                m.columns_mut(0, self.n_d).scale_mut(process);
                m.columns_mut(self.n_d, cols - self.n_d).scale_mut(measurement);
            }
        }
        out
    }
}
