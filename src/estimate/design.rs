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
//! with `P(j) >> 0`. [`literal`] reports them infeasible (reading 9: `P < 2I` and a buffer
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
//! # The problem solved: an equivalent, smaller form
//! [`design`] solves an LMI with the same feasible `(Q, γ)` as the one above, built smaller
//! and better scaled:
//!
//! * the output block `-γ I` (its (2, 4) entry is the constant `I`, `C'^T` in the
//!   coordinates of `Step`) is removed by a Schur complement, and the LMI multiplied
//!   by `γ` with `P, G, Z` renamed `γ P, γ G, γ Z` (so `Q = G^{-1} Z` is unchanged):
//!
//! ```text
//!   [P(j+1) - G - G^T   G A_e0 + Z A_e1   G B_e0 + Z B_e1]
//!   [*                  C'^T C' - P(j)    0              ]
//!   [*                  *                 -γ² I          ] << 0 ;
//! ```
//!
//!   with `γ` a decision `μ = γ²` is minimised; with `γ` fixed, the congruence
//!   `diag(I, I, I/γ)` makes the last block `-I` (data of order 1 for any `γ`). `P(j)` is
//!   of order 1 (`P(j) > C'^T C`) where the printed form has `P ~ I/γ`, which made the
//!   absolute margin `eps` of the LMI layer a relative `γ eps` on `P`;
//! * `P(j) >> 0` is left out: the (2, 2) block gives `P(j) > C'^T C' > 0`; likewise
//!   `P_r(j) >> 0` is implied by the bound's LMI (its (2, 2) block is `-β² P_r(j)`);
//! * the inputs of `w̄` that no row reaches, zero columns of both `B_e0(j)` and
//!   `B_e1(j)` (disturbances of lifted samples that `B_d(j)` does not use: 5 of the 6 at
//!   `j = 0..2`, 3 at `j = 3` for the three-tank), are left out: their rows and columns of
//!   the LMI hold only `-γ² I` on the diagonal;
//! * a state `p` of `e(k, j)` that step `j` does not read (column `p` of `A_e0(j)` and of
//!   `A_e1(j)` zero: the oldest sample, which the shift drops) is dead: its row of the
//!   (2, 2) block holds only `[C'^T C' - P(j)]_p`. Any solution gives one with `P(j)` fixed
//!   to `c_p = [C'^T C']_pp` on `p` and zero off it: with `P(j) = [a b^T; b C]` (`p` first),
//!   `P'(j) = [c_p + δ, 0; 0, C - b b^T / (a - c_p - δ)]` satisfies `P' <= P` (so the LMI of
//!   step `j-1`, increasing in `P(j)`, still holds) and, for small `δ > 0`, the LMI of step
//!   `j` (its Schur complement in `p` is unchanged up to `δ`), then `δ -> 0` in the LMI of
//!   `j-1`; conversely the fixed form gives back the full one with a small `δ`. So `P(j)`
//!   is a variable only on the live states, row and column `p` leave the LMI of step `j`,
//!   and `c_p` is a constant in the (1, 1) block of step `j-1` (`P_r(j)` likewise with
//!   `c_p = 0`);
//! * in the LMI of step `j`, the rows `p` of a block of `G(j)` (a sample's level and fault)
//!   where `P(j+1)` is that constant `C = diag(c_p)` and `Q(j)` has no entry (a copied
//!   sample that step `j+1` drops) are `[C - g - g^T, g a^T, g b^T]` (`a`, `b` those rows
//!   of `A_e0`, `B_e0`), and the block `g` appears nowhere else: the Schur complement in
//!   them adds `W^T g^T (g + g^T - C)^{-1} g W >= W^T C W` to the (2, 3) blocks (`W = [a b]`;
//!   from `g C^{-1} g^T >= g + g^T - C`, with equality at `g = C`), so the rows and `g` are
//!   eliminated exactly with `g = C` ([`stored_rows`]). (With a bound on `ρ(Φ_e)` the region
//!   LMI shares `g`: no elimination there.)
//!
//! For the three-tank with sensor faults and non-shared residuals the LMIs shrink from four
//! BRLs of 49 rows (51 at `j = 3`) and four `P(j) >> 0` cones of 12 (246 rows) to four LMIs
//! of 118 rows in all, and the decisions from 421 to 317 (shared residuals: 441 to 360;
//! measured by `cargo bench --bench compare -- lmi`, BENCHMARKS.md). The region LMI
//! uses the renamed `P_r` (`γ P_r`) and the same `G`, `Z`. The margin `eps` of the strict
//! LMIs acts on the smaller form, so `γ` differs from that of the printed scaling with the
//! same `eps` (there it bounds `P ~ I/γ`: about `γ eps` relative, 9e-4 for the three-tank);
//! without margins both forms have the same optimum (the unit test
//! `smaller_form_has_the_full_forms_gamma`).

use super::lmi::{BlockMatrix, Expr, LmiError, LmiSettings, MatrixVar, Objective, Problem, Report, Sense};
use super::periodic_norm::{NormError, NormSettings, PeriodicSystem};
use crate::model::Model;
use crate::periodic::lifting::{entry_offsets, BufferEntry};
use nalgebra::DMatrix;
use std::time::Instant;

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

/// The error model (5.22) with the lifted fault buffer, per step `j` (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct FaultBufferModel {
    /// The residual structure.
    pub residuals: Residuals,
    /// `A(j)`, `n x n` (3.12).
    pub a: Vec<DMatrix<f64>>,
    /// `B_d(j)`, `n x n_d` (3.12).
    pub bd: Vec<DMatrix<f64>>,
    /// `E_f(j)`, `n x n_f` (6.11).
    pub ef: Vec<DMatrix<f64>>,
    /// `A_f(j)`, `n_f x n_f` (6.6), (6.11).
    pub af: Vec<DMatrix<f64>>,
    /// `C_r(j)`, `m_r(j) x n`: the residual rows of step `j`.
    pub c: Vec<DMatrix<f64>>,
    /// `F_f(j)`, `m_r(j) x n_f` (6.6).
    pub ff: Vec<DMatrix<f64>>,
    /// What each residual row of step `j` is.
    pub residual_rows: Vec<Vec<ResidualRow>>,
    /// Free entries of `L(j)`, `n x m_r(j)`.
    pub l_mask: Vec<DMatrix<bool>>,
    /// Free entries of `V(j)`, `n_f x m_r(j)`.
    pub v_mask: Vec<DMatrix<bool>>,
    /// Buffer layout of `x(k, j)` and `f(k, j)`.
    pub layout: Vec<Vec<BufferEntry>>,
    /// Offsets of each entry in `x(k, j)`.
    x_off: Vec<Vec<usize>>,
    /// Offsets of each entry in `f(k, j)`.
    f_off: Vec<Vec<usize>>,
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

impl FaultBufferModel {
    /// The error model of `model`'s lifted plant with the residual structure `residuals`.
    ///
    /// # Errors
    /// [`DesignError::NoFault`] if no sub-system has a fault channel.
    pub fn build(model: &Model, residuals: Residuals) -> Result<Self, DesignError> {
        let subs = model.plant.subsystems();
        let lifted = &model.lifted;
        let theta = lifted.theta();
        let plant_f = model.plant.offsets(|s| s.s());
        if plant_f[subs.len()] == 0 {
            return Err(DesignError::NoFault);
        }
        let layout = lifted.layout.clone();
        let (x_off, n): (Vec<Vec<usize>>, Vec<usize>) =
            layout.iter().map(|l| entry_offsets(l, |i| subs[i].n())).unzip();
        let (f_off, n_f): (Vec<Vec<usize>>, Vec<usize>) =
            layout.iter().map(|l| entry_offsets(l, |i| subs[i].s())).unzip();
        let mut out = FaultBufferModel {
            residuals,
            a: lifted.a.clone(),
            bd: lifted.bd.clone(),
            ef: Vec::with_capacity(theta),
            af: Vec::with_capacity(theta),
            c: Vec::with_capacity(theta),
            ff: Vec::with_capacity(theta),
            residual_rows: Vec::with_capacity(theta),
            l_mask: Vec::with_capacity(theta),
            v_mask: Vec::with_capacity(theta),
            layout: layout.clone(),
            x_off: x_off.clone(),
            f_off: f_off.clone(),
        };
        for j in 0..theta {
            let jn = (j + 1) % theta;
            let (cur, next) = (&layout[j], &layout[jn]);
            let newest = |i: usize| cur.iter().rposition(|e| e.subsystem == i).expect("every sub-system is buffered");
            // The sample of `x(k, j)` that entry `e` of `x(k, j+1)` copies (a wrap to the next
            // period turns this period's samples into the previous period's).
            let source = |e: &BufferEntry| {
                let old = BufferEntry { previous_period: e.previous_period && jn != 0, ..*e };
                cur.iter().position(|c| *c == old).expect("a kept sample is in the buffer")
            };
            let is_new = |e: &BufferEntry| e.unit == jn && !e.previous_period;
            let mut af = DMatrix::zeros(n_f[jn], n_f[j]);
            let mut ef = DMatrix::zeros(n[jn], n_f[j]);
            for (k, e) in next.iter().enumerate() {
                let i = e.subsystem;
                let (si, ni) = (subs[i].s(), subs[i].n());
                let p = if is_new(e) { newest(i) } else { source(e) };
                af.view_mut((f_off[jn][k], f_off[j][p]), (si, si)).fill_with_identity();
                if is_new(e) {
                    let efi = lifted.ef[j].view((x_off[jn][k], plant_f[i]), (ni, si));
                    ef.view_mut((x_off[jn][k], f_off[j][p]), (ni, si)).copy_from(&efi);
                }
            }
            // Entries whose residual CS i may use in its update at unit j+1.
            let new_entries: Vec<usize> = (0..next.len()).filter(|&k| is_new(&next[k])).collect();
            let reads = |k: usize, p: usize| -> bool {
                let i = next[k].subsystem;
                match residuals {
                    Residuals::NonShared => p == newest(i),
                    Residuals::Shared => {
                        let blk =
                            lifted.a[j].view((x_off[jn][k], x_off[j][p]), (subs[i].n(), subs[cur[p].subsystem].n()));
                        blk.iter().any(|&v| v != 0.0)
                    }
                }
            };
            // Residual order: by CS for non-shared residuals as in (6.8), by buffer position
            // (the invariant output of Remark 1) for shared ones as in (6.10).
            let mut used: Vec<usize> = (0..cur.len()).filter(|&p| new_entries.iter().any(|&k| reads(k, p))).collect();
            if residuals == Residuals::NonShared {
                used.sort_by_key(|&p| cur[p].subsystem);
            }
            let rows: Vec<ResidualRow> = used
                .iter()
                .flat_map(|&p| {
                    let i = cur[p].subsystem;
                    (0..subs[i].m()).map(move |row| ResidualRow { entry: p, subsystem: i, row })
                })
                .collect();
            let m_r = rows.len();
            let mut c = DMatrix::zeros(m_r, n[j]);
            let mut ff = DMatrix::zeros(m_r, n_f[j]);
            let mut l_mask = DMatrix::from_element(n[jn], m_r, false);
            let mut v_mask = DMatrix::from_element(n_f[jn], m_r, false);
            for (r, rr) in rows.iter().enumerate() {
                let sub = &subs[rr.subsystem];
                c.view_mut((r, x_off[j][rr.entry]), (1, sub.n())).copy_from(&sub.c.row(rr.row));
                ff.view_mut((r, f_off[j][rr.entry]), (1, sub.s())).copy_from(&sub.ff.row(rr.row));
                for &k in new_entries.iter().filter(|&&k| reads(k, rr.entry)) {
                    let i = next[k].subsystem;
                    l_mask.view_mut((x_off[jn][k], r), (subs[i].n(), 1)).fill(true);
                    v_mask.view_mut((f_off[jn][k], r), (subs[i].s(), 1)).fill(true);
                }
            }
            out.af.push(af);
            out.ef.push(ef);
            out.c.push(c);
            out.ff.push(ff);
            out.residual_rows.push(rows);
            out.l_mask.push(l_mask);
            out.v_mask.push(v_mask);
        }
        Ok(out)
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a.len()
    }

    /// `(n, n_f)` at unit `j`.
    fn dims(&self, j: usize) -> (usize, usize) {
        (self.a[j].ncols(), self.af[j].ncols())
    }

    /// `A_e0(j) = [A E_f; 0 A_f]`.
    pub fn a_e0(&self, j: usize) -> DMatrix<f64> {
        let ((n, nf), (n1, nf1)) = (self.dims(j), self.dims((j + 1) % self.theta()));
        let mut m = DMatrix::zeros(n1 + nf1, n + nf);
        m.view_mut((0, 0), (n1, n)).copy_from(&self.a[j]);
        m.view_mut((0, n), (n1, nf)).copy_from(&self.ef[j]);
        m.view_mut((n1, n), (nf1, nf)).copy_from(&self.af[j]);
        m
    }

    /// `A_e1(j) = -[C_r F_f]`.
    pub fn a_e1(&self, j: usize) -> DMatrix<f64> {
        let (n, nf) = self.dims(j);
        let mut m = DMatrix::zeros(self.c[j].nrows(), n + nf);
        m.columns_mut(0, n).copy_from(&-&self.c[j]);
        m.columns_mut(n, nf).copy_from(&-&self.ff[j]);
        m
    }

    /// `B_e0(j) = [B_d 0 0; 0 0 I]` over `w̄ = [d; v; Δf]`.
    pub fn b_e0(&self, j: usize) -> DMatrix<f64> {
        let (n1, nf1) = self.dims((j + 1) % self.theta());
        let (nd, m_r) = (self.bd[j].ncols(), self.c[j].nrows());
        let mut m = DMatrix::zeros(n1 + nf1, nd + m_r + nf1);
        m.view_mut((0, 0), (n1, nd)).copy_from(&self.bd[j]);
        m.view_mut((n1, nd + m_r), (nf1, nf1)).fill_with_identity();
        m
    }

    /// `B_e1(j) = -[0 I 0]`: the residual noise `v` of `D_d = [0 I]`.
    pub fn b_e1(&self, j: usize) -> DMatrix<f64> {
        let nf1 = self.dims((j + 1) % self.theta()).1;
        let (nd, m_r) = (self.bd[j].ncols(), self.c[j].nrows());
        let mut m = DMatrix::zeros(m_r, nd + m_r + nf1);
        m.view_mut((0, nd), (m_r, m_r)).fill_diagonal(-1.0);
        m
    }

    /// `Q(j) = [L(j); V(j)]`.
    fn q(&self, gains: &Gains, j: usize) -> DMatrix<f64> {
        let (l, v) = (&gains.l[j], &gains.v[j]);
        let mut q = DMatrix::zeros(l.nrows() + v.nrows(), l.ncols());
        q.rows_mut(0, l.nrows()).copy_from(l);
        q.rows_mut(l.nrows(), v.nrows()).copy_from(v);
        q
    }

    /// The pattern of the slack `G(j)` of the reformulation (module docs): block diagonal
    /// over the samples of `[x(k, j+1); f(k, j+1)]`, one block per sample joining its state
    /// rows and its fault rows.
    ///
    /// The join is what makes pump faults (`F_f = 0`) feasible: with separate state and
    /// fault blocks, the vectors `[0; y]`, `y` the fault part of `A_e0(j) [0; x_f]`, turn the
    /// LMI into `y^T P(j+1) y < x_f^T P(j) x_f` along the buffer's copies of a fault sample
    /// (no gain acts on a fault column when `F_f = 0`), and around the period the copies of
    /// a constant fault return to themselves: `P(0) < P(0)` on them. `Q = G^{-1} Z` keeps the
    /// gain pattern with the joined blocks, since the `L` and `V` rows of a new sample read
    /// the same residuals.
    pub fn slack_mask(&self, j: usize) -> DMatrix<bool> {
        let jn = (j + 1) % self.theta();
        let (n, nf) = self.dims(jn);
        let mut mask = DMatrix::from_element(n + nf, n + nf, false);
        for k in 0..self.layout[jn].len() {
            let rows: Vec<usize> = (self.x_off[jn][k]..self.x_off[jn][k] + block_len(&self.x_off[jn], k, n))
                .chain((self.f_off[jn][k]..self.f_off[jn][k] + block_len(&self.f_off[jn], k, nf)).map(|r| n + r))
                .collect();
            for &r in &rows {
                for &c in &rows {
                    mask[(r, c)] = true;
                }
            }
        }
        mask
    }

    /// Checks that `gains` fit the model: sizes and the pattern.
    ///
    /// # Errors
    /// [`DesignError::Gain`] naming the step.
    pub fn check_gains(&self, gains: &Gains) -> Result<(), DesignError> {
        if gains.l.len() != self.theta() || gains.v.len() != self.theta() {
            return Err(DesignError::Gain { unit: 0, detail: format!("{} units expected", self.theta()) });
        }
        for j in 0..self.theta() {
            for (name, g, mask) in [("L", &gains.l[j], &self.l_mask[j]), ("V", &gains.v[j], &self.v_mask[j])] {
                if g.shape() != mask.shape() {
                    let detail = format!("{name} is {:?}, the model needs {:?}", g.shape(), mask.shape());
                    return Err(DesignError::Gain { unit: j, detail });
                }
                if let Some(k) = g.iter().zip(mask.iter()).position(|(&v, &free)| v != 0.0 && !free) {
                    let (r, c) = (k % g.nrows(), k / g.nrows());
                    let detail = format!("{name}[({r}, {c})] is outside the gain pattern");
                    return Err(DesignError::Gain { unit: j, detail });
                }
            }
        }
        Ok(())
    }

    /// (5.22) The error system `e(k, j+1) = A_e(j) e + B_e(j) w̄` with output `e` itself
    /// (the performance index (5.23)).
    ///
    /// # Errors
    /// [`DesignError::Gain`] as [`Self::check_gains`].
    pub fn error_system(&self, gains: &Gains) -> Result<PeriodicSystem, DesignError> {
        self.check_gains(gains)?;
        let theta = self.theta();
        let (mut a, mut b, mut c, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for j in 0..theta {
            let q = self.q(gains, j);
            let (n, nf) = self.dims(j);
            let be = self.b_e0(j) + &q * self.b_e1(j);
            a.push(self.a_e0(j) + &q * self.a_e1(j));
            c.push(DMatrix::identity(n + nf, n + nf));
            d.push(DMatrix::zeros(n + nf, be.ncols()));
            b.push(be);
        }
        Ok(PeriodicSystem::new(a, b, c, d)?)
    }

    /// The exact spectral radius and l2 gain of the error system of `gains`.
    ///
    /// # Errors
    /// [`DesignError::Gain`]; [`DesignError::Norm`] for bad settings or no convergence.
    pub fn verify(&self, gains: &Gains, settings: &NormSettings) -> Result<Verification, DesignError> {
        let sys = self.error_system(gains)?;
        match sys.l2_gain(settings) {
            Ok(g) => Ok(Verification { spectral_radius: g.spectral_radius, l2_gain: g.gain, frequency: g.frequency }),
            Err(NormError::Unstable { spectral_radius }) => {
                Ok(Verification { spectral_radius, l2_gain: f64::INFINITY, frequency: f64::NAN })
            }
            Err(e) => Err(e.into()),
        }
    }

    /// Gains from printed entries `(j, i, p, value)`: the gain of CS `i`'s new sample at
    /// step `j` on the residual of buffer entry `p` of `x(k, j)` (0-based here; the thesis
    /// prints `p + 1` as the column of `L_s(j)` in (6.10)).
    ///
    /// # Errors
    /// [`DesignError::Gain`] if an entry is not in the pattern (or `p` has no residual).
    pub fn gains_from_entries(
        &self,
        l: &[(usize, usize, usize, f64)],
        v: &[(usize, usize, usize, f64)],
    ) -> Result<Gains, DesignError> {
        let theta = self.theta();
        let mut gains = Gains {
            l: (0..theta).map(|j| DMatrix::zeros(self.l_mask[j].nrows(), self.l_mask[j].ncols())).collect(),
            v: (0..theta).map(|j| DMatrix::zeros(self.v_mask[j].nrows(), self.v_mask[j].ncols())).collect(),
        };
        for (entries, fault) in [(l, false), (v, true)] {
            for &(j, i, p, value) in entries {
                let jn = (j + 1) % theta;
                let missing =
                    |what: &str| DesignError::Gain { unit: j, detail: format!("sub-system {i}, entry {p}: {what}") };
                let col =
                    self.residual_rows[j].iter().position(|r| r.entry == p).ok_or_else(|| missing("no residual"))?;
                let k = self.layout[jn]
                    .iter()
                    .position(|e| e.subsystem == i && e.unit == jn && !e.previous_period)
                    .ok_or_else(|| missing("no new sample"))?;
                let (row, g) =
                    if fault { (self.f_off[jn][k], &mut gains.v[j]) } else { (self.x_off[jn][k], &mut gains.l[j]) };
                g[(row, col)] = value;
            }
        }
        self.check_gains(&gains)?;
        Ok(gains)
    }
}

/// Settings of [`literal`].
#[derive(Debug, Clone, PartialEq)]
pub struct LiteralSettings {
    /// `γ` of (5.25), fixed as in the thesis; `None` makes it a decision variable (an
    /// infeasible answer then holds for every `γ`).
    pub gamma: Option<f64>,
    /// `(α, τ)` of the region `D(α, τ)` of (5.24); `None` leaves (5.24) out.
    pub region: Option<(f64, f64)>,
    /// The LMI solver's settings.
    pub lmi: LmiSettings,
}

/// What [`literal`] found.
#[derive(Debug, Clone)]
pub struct LiteralOutcome {
    /// The solve of the strict LMIs: `Err(LmiError::Infeasible)` as reading 9 says.
    pub solve: Result<Report, LmiError>,
    /// LMI Lab's `feasp` on the same LMIs: `t_min > 0` means infeasible.
    pub feasp_t: f64,
    /// The gains at the feasp point.
    pub gains: Gains,
    /// Their exact figures.
    pub verification: Verification,
    /// Wall-clock time of the solve and feasp, seconds.
    pub solve_seconds: f64,
}

/// The LMI variables shared by both designs: `P(j)` and the gain (or `Z = G Q`) blocks.
struct Vars {
    p: Vec<MatrixVar>,
    l: Vec<MatrixVar>,
    v: Vec<MatrixVar>,
}

/// `P(j)` with the free entries `p_mask[j]` (full symmetric where `p_mask` is `None`) and
/// the gain (or `Z`) blocks with their patterns.
fn variables(
    problem: &mut Problem,
    model: &FaultBufferModel,
    prefix: &str,
    p_mask: Option<&[DMatrix<bool>]>,
) -> Result<Vars, LmiError> {
    let theta = model.theta();
    let p = (0..theta)
        .map(|j| match p_mask {
            Some(masks) => problem.symmetric_structured(&format!("P({j})"), &masks[j]),
            None => {
                let (n, nf) = model.dims(j);
                Ok(problem.symmetric(&format!("P({j})"), n + nf))
            }
        })
        .collect::<Result<_, _>>()?;
    let l = (0..theta).map(|j| problem.full_structured(&format!("{prefix}L({j})"), &model.l_mask[j])).collect();
    let v = (0..theta).map(|j| problem.full_structured(&format!("{prefix}V({j})"), &model.v_mask[j])).collect();
    Ok(Vars { p, l, v })
}

impl Vars {
    /// `S Q(j) M = S [L; V] M` (or `S Z M`) as an expression, `S` a row selection (`S = I`:
    /// every row of `e(k, j+1)`).
    fn q_times(&self, model: &FaultBufferModel, j: usize, s: &DMatrix<f64>, m: &DMatrix<f64>) -> Expr {
        let (n1, nf1) = model.dims((j + 1) % model.theta());
        Expr::term(&s.columns(0, n1).into_owned(), self.l[j], m)
            + Expr::term(&s.columns(n1, nf1).into_owned(), self.v[j], m)
    }
}

/// `I_n`.
fn eye(n: usize) -> DMatrix<f64> {
    DMatrix::identity(n, n)
}

/// The error model (5.22) of step `j` in the coordinates `e' = T e`, `T(j) = diag(I_n, s I_nf)`
/// (the fault coordinates scaled by `s`):
///
/// ```text
///   A'_e0 = T(j+1) A_e0 T(j)^-1,  A'_e1 = A_e1 T(j)^-1,  B'_e0 = T(j+1) B_e0,  B'_e1 = B_e1,
///   e = C' e',  C' = T(j)^-1,      Q' = T(j+1) Q  (L' = L, V' = s V).
/// ```
///
/// A change of state coordinates: the l2 gain `w̄ -> e` and the gain pattern are unchanged;
/// `s = 1` is the model as it is. With `s` about the size of `E_d,f`, the fault part of
/// `A'_e0` is of order 1 (the actuator case has `E_d,f` about 0.008).
struct Step {
    a0: DMatrix<f64>,
    a1: DMatrix<f64>,
    b0: DMatrix<f64>,
    b1: DMatrix<f64>,
    /// `C'`, square: the output `e` of the performance index (5.23).
    c_out: DMatrix<f64>,
}

/// Step `j` of the smaller form (module docs): [`Step`] on the live inputs (columns of
/// `B'_e0` or `B'_e1` that are not zero) and the live states (columns of `A'_e0` or `A'_e1`
/// that are not zero: a dead state of `e(k, j)` is read by nothing at step `j`).
struct Reduced {
    /// `A'_e0`, `A'_e1` on the live states, `B'_e0`, `B'_e1` on the live inputs, `C'` on the
    /// live states.
    step: Step,
    /// `S(j)`: the rows of `I` of the live states (`S P S^T` is `P` on them).
    select: DMatrix<f64>,
    /// Free entries of `P(j)`: the live rows and columns.
    p_mask: DMatrix<bool>,
    /// `P(j)` on the dead states: fixed to `C'^T C'` there (module docs), 0 elsewhere.
    p_dead: DMatrix<f64>,
}

fn reduced(model: &FaultBufferModel, j: usize, s: f64) -> Reduced {
    let st = step(model, j, s);
    let zero = |m: &DMatrix<f64>, c: usize| m.column(c).iter().all(|&v| v == 0.0);
    let inputs: Vec<usize> = (0..st.b0.ncols()).filter(|&c| !(zero(&st.b0, c) && zero(&st.b1, c))).collect();
    let ne = st.a0.ncols();
    let live: Vec<bool> = (0..ne).map(|c| !(zero(&st.a0, c) && zero(&st.a1, c))).collect();
    let states: Vec<usize> = (0..ne).filter(|&c| live[c]).collect();
    let select = DMatrix::identity(ne, ne).select_rows(&states);
    let p_dead = DMatrix::from_fn(ne, ne, |r, c| if r == c && !live[r] { st.c_out[(r, r)].powi(2) } else { 0.0 });
    Reduced {
        step: Step {
            a0: st.a0.select_columns(&states),
            a1: st.a1.select_columns(&states),
            b0: st.b0.select_columns(&inputs),
            b1: st.b1.select_columns(&inputs),
            c_out: &select * &st.c_out * select.transpose(),
        },
        select,
        p_mask: DMatrix::from_fn(ne, ne, |r, c| live[r] && live[c]),
        p_dead,
    }
}

/// `diag(T(j))` of [`Step`].
fn scaling(model: &FaultBufferModel, j: usize, s: f64) -> Vec<f64> {
    let (n, nf) = model.dims(j);
    std::iter::repeat_n(1.0, n).chain(std::iter::repeat_n(s, nf)).collect()
}

fn step(model: &FaultBufferModel, j: usize, s: f64) -> Step {
    let (tj, tn) = (scaling(model, j, s), scaling(model, (j + 1) % model.theta(), s));
    let rows = |m: DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)] * tn[r]);
    let cols = |m: DMatrix<f64>| DMatrix::from_fn(m.nrows(), m.ncols(), |r, c| m[(r, c)] / tj[c]);
    Step {
        a0: cols(rows(model.a_e0(j))),
        a1: cols(model.a_e1(j)),
        b0: rows(model.b_e0(j)),
        b1: model.b_e1(j),
        c_out: DMatrix::from_diagonal(&nalgebra::DVector::from_iterator(tj.len(), tj.iter().map(|t| 1.0 / t))),
    }
}

/// How `γ` enters the bounded-real LMI.
#[derive(Clone, Copy)]
enum Gamma {
    /// `-γ I` blocks as printed in (5.25).
    Fixed(f64),
    /// A decision variable: `γ` in the `-γ I` blocks of (5.25), `μ = γ²` in the smaller
    /// form (module docs).
    Variable(super::lmi::ScalarVar),
}

/// `-γ I_k` of (5.25) (`-I_k` when normalised).
fn minus_gamma(gamma: Gamma, k: usize) -> Expr {
    match gamma {
        Gamma::Fixed(g) => Expr::constant(&(DMatrix::identity(k, k) * -g)),
        Gamma::Variable(s) => Expr::scalar(s, &-DMatrix::identity(k, k)),
    }
}

/// The states `p` of `e(k, j+1)` whose row of the bounded-real LMI of step `j` is
/// eliminated (module docs): dead at step `j+1` (`P(j+1)` fixed to `c_p` there) with no gain
/// in row `p`, and so is every other row of `p`'s block of `G(j)`: whole blocks only, which
/// [`solve_reformulated`] relies on when it leaves their entries of `G(j)` out.
fn stored_rows(model: &FaultBufferModel, j: usize, next: &Reduced) -> Vec<usize> {
    let mask = model.slack_mask(j);
    let n1 = model.l_mask[j].nrows();
    let no_gain = |p: usize| {
        let row = if p < n1 { model.l_mask[j].row(p).into_owned() } else { model.v_mask[j].row(p - n1).into_owned() };
        row.iter().all(|&free| !free)
    };
    let candidate = |p: usize| next.p_dead[(p, p)] > 0.0 && no_gain(p);
    (0..mask.nrows()).filter(|&p| mask.row(p).iter().enumerate().all(|(c, &free)| !free || candidate(c))).collect()
}

/// The bounded-real LMI of step `j` in the smaller form (module docs): rows `stored` of the
/// (1, 1) block eliminated with `G_pp = c_p`, which adds `c_p [a_p; b_p] [a_p; b_p]^T` to the
/// (2, 3) blocks (`a_p`, `b_p` row `p` of `A'_e0`, `B'_e0`); `P(j+1)` is `p_next` plus its
/// fixed dead part, `P(j)` is `p` on the live states; `last` is the (3, 3) block's `-μ I` (or
/// `-I` with the inputs scaled by `input_scale = 1/γ`).
fn brl_reduced(
    model: &FaultBufferModel,
    vars: &Vars,
    j: usize,
    (red, next): (&Reduced, &Reduced),
    (p_next, p, g): (MatrixVar, MatrixVar, MatrixVar),
    stored: &[usize],
    (last, input_scale): (Gamma, f64),
) -> BlockMatrix {
    let st = &red.step;
    let (ne1, ne) = st.a0.shape();
    let (b0, b1) = (&st.b0 * input_scale, &st.b1 * input_scale);
    let nw = b0.ncols();
    let keep: Vec<usize> = (0..ne1).filter(|r| !stored.contains(r)).collect();
    let (s1, s1t) = (eye(ne1).select_rows(&keep), eye(ne1).select_columns(&keep));
    let mut elim = DMatrix::zeros(ne + nw, ne + nw);
    for &r in stored {
        let v = nalgebra::DVector::from_iterator(ne + nw, st.a0.row(r).iter().chain(b0.row(r).iter()).copied());
        elim += &v * v.transpose() * next.p_dead[(r, r)];
    }
    let top =
        Expr::term(&s1, p_next, &s1t) + Expr::constant(&(&s1 * &next.p_dead * &s1t)) - Expr::term(&s1, g, &s1t).he();
    let ctc = st.c_out.transpose() * &st.c_out + elim.view((0, 0), (ne, ne));
    BlockMatrix::new(&[keep.len(), ne, nw])
        .block(0, 0, top)
        .block(0, 1, Expr::term(&s1, g, &st.a0) + vars.q_times(model, j, &s1, &st.a1))
        .block(0, 2, Expr::term(&s1, g, &b0) + vars.q_times(model, j, &s1, &b1))
        .block(1, 1, Expr::constant(&ctc) - Expr::term(&red.select, p, &red.select.transpose()))
        .block(1, 2, Expr::constant(&elim.view((0, ne), (ne, nw)).into_owned()))
        .block(2, 2, minus_gamma(last, nw) + Expr::constant(&elim.view((ne, ne), (nw, nw)).into_owned()))
}

/// The bounded-real LMI (5.25) of step `j` with the (1, 1) block `top` (`P(j+1) - 2I`
/// printed, `P(j+1) - G - G^T` reformulated) and `M A_e0 + (Q or Z) A_e1` etc. with `M = I`
/// (printed) or `G` (reformulated); the (2, 4) block is the output matrix `C'^T` (`I` as
/// printed).
fn brl(
    model: &FaultBufferModel,
    st: &Step,
    vars: &Vars,
    j: usize,
    top: Expr,
    left: &dyn Fn(&DMatrix<f64>) -> Expr,
    gamma: Gamma,
) -> BlockMatrix {
    let (ne1, ne) = st.a0.shape();
    let nw = st.b0.ncols();
    let out = st.c_out.transpose();
    BlockMatrix::new(&[ne1, ne, nw, st.c_out.nrows()])
        .block(0, 0, top)
        .block(0, 1, left(&st.a0) + vars.q_times(model, j, &eye(ne1), &st.a1))
        .block(0, 2, left(&st.b0) + vars.q_times(model, j, &eye(ne1), &st.b1))
        .block(1, 1, -Expr::var(vars.p[j]))
        .block(1, 3, Expr::constant(&out))
        .block(2, 2, minus_gamma(gamma, nw))
        .block(3, 3, minus_gamma(gamma, st.c_out.nrows()))
}

/// The pole LMI (5.24) (or its dilation) of step `j`: `[top, M A + Q A_e1; *, -τ² P(j)]`
/// with `A = A_e0 - α I` (`(a, a1)`, the columns of the states kept) and `P(j)` the
/// expression `p`.
#[allow(clippy::too_many_arguments)]
fn region(
    model: &FaultBufferModel,
    vars: &Vars,
    j: usize,
    top: Expr,
    (a, a1): (&DMatrix<f64>, &DMatrix<f64>),
    p: Expr,
    left: &dyn Fn(&DMatrix<f64>) -> Expr,
    tau: f64,
) -> BlockMatrix {
    BlockMatrix::new(&[a.nrows(), a.ncols()])
        .block(0, 0, top)
        .block(0, 1, left(a) + vars.q_times(model, j, &eye(a.nrows()), a1))
        .block(1, 1, p * -(tau * tau))
}

/// Theorems 1 and 2 exactly as printed ((5.24), (5.25), `P(j) >> 0`): the solve, LMI Lab's
/// `feasp` with its `t_min` and gains, and their exact figures.
///
/// # Errors
/// [`DesignError::Lmi`] if feasp itself fails; [`DesignError::Settings`] for a
/// non-positive `γ` or `τ`.
pub fn literal(model: &FaultBufferModel, settings: &LiteralSettings) -> Result<LiteralOutcome, DesignError> {
    if let Some(g) = settings.gamma.filter(|g| !(g.is_finite() && *g > 0.0)) {
        return Err(DesignError::Settings { field: "gamma", message: format!("must be > 0, got {g}") });
    }
    let start = Instant::now();
    let theta = model.theta();
    let mut problem = Problem::new();
    let vars = variables(&mut problem, model, "", None)?;
    let gamma = match settings.gamma {
        Some(g) => Gamma::Fixed(g),
        None => Gamma::Variable(problem.scalar("gamma")),
    };
    let identity = |m: &DMatrix<f64>| Expr::constant(m);
    for j in 0..theta {
        let st = step(model, j, 1.0);
        let pn = vars.p[(j + 1) % theta];
        let two = DMatrix::identity(pn.rows(), pn.rows()) * 2.0;
        let top = || Expr::var(pn) - Expr::constant(&two);
        problem.constrain(
            &format!("P({j}) > 0"),
            BlockMatrix::single(pn.rows(), Expr::var(vars.p[j])),
            Sense::PositiveDefinite,
        )?;
        if let Some((alpha, tau)) = settings.region {
            problem.constrain(
                &format!("(5.24) j={j}"),
                region(
                    model,
                    &vars,
                    j,
                    top(),
                    (&(&st.a0 - DMatrix::identity(st.a0.nrows(), st.a0.ncols()) * alpha), &st.a1),
                    Expr::var(vars.p[j]),
                    &identity,
                    tau,
                ),
                Sense::NegativeDefinite,
            )?;
        }
        problem.constrain(
            &format!("(5.25) j={j}"),
            brl(model, &st, &vars, j, top(), &identity, gamma),
            Sense::NegativeDefinite,
        )?;
    }
    let solve = problem.solve(&settings.lmi).map(|s| s.report);
    let feasp = problem.feasp(&settings.lmi)?;
    let gains = Gains {
        l: vars.l.iter().map(|&l| feasp.solution.value(l).clone()).collect(),
        v: vars.v.iter().map(|&v| feasp.solution.value(v).clone()).collect(),
    };
    let verification = model.verify(&gains, &NormSettings::default())?;
    Ok(LiteralOutcome {
        solve,
        feasp_t: feasp.t_min,
        gains,
        verification,
        solve_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Settings of [`design`].
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSettings {
    /// `Some(γ)`: find gains for this `γ`; `None`: minimise `γ` (module docs).
    pub gamma: Option<f64>,
    /// A bound `r < 1` on the spectral radius of the error monodromy `Φ_e` (reading 10);
    /// `None` for none beyond stability.
    pub spectral_radius: Option<f64>,
    /// The scale `s > 0` of the fault coordinates of `Step` (an exact change of
    /// coordinates); `None`: 1. [`FaultBufferModel::fault_scale`] (the largest `|E_d,f|`
    /// or `|F_d,f|`) is the natural choice; the three-tank's four cases solve with 1.
    pub fault_scale: Option<f64>,
    /// Relative width at which the bisection on `γ` stops (`γ_hi / γ_lo <= 1 + tol`).
    /// Default `0.02`.
    pub bisection_tol: f64,
    /// The LMI solver's settings.
    pub lmi: LmiSettings,
}

impl Default for DesignSettings {
    /// `γ` minimised, no bound on `ρ(Φ_e)`, fault scale 1, bisection to 2 %, default LMI
    /// settings without clarabel's iterative refinement (every answer of [`design`] is
    /// checked, by the exact l2 gain and at a fixed `γ` by the LMI layer's eigenvalues, and
    /// refinement is about 40 % of the Theorem 2 solve) and with one factorisation thread
    /// (the three-tank's KKT systems, about 1,800 rows, gain nothing from a second core;
    /// BENCHMARKS.md).
    fn default() -> Self {
        DesignSettings {
            gamma: None,
            spectral_radius: None,
            fault_scale: None,
            bisection_tol: 0.02,
            lmi: LmiSettings { iterative_refinement: false, threads: 1, ..LmiSettings::default() },
        }
    }
}

/// How `γ` was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GammaSearch {
    /// Given by the caller.
    Fixed,
    /// The LMI minimum of `γ` (one solve; its gains passed the exact check, the LMIs hold at
    /// clarabel's point to its accuracy: [`Report::worst_margin`] may be slightly positive).
    Minimised,
    /// Bisection over fixed-`γ` solves (the minimisation had no verified answer).
    Bisection,
}

impl std::fmt::Display for GammaSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GammaSearch::Fixed => "fixed",
            GammaSearch::Minimised => "minimised",
            GammaSearch::Bisection => "bisection",
        })
    }
}

/// One fixed-`γ` solve of a search, and what came of it.
#[derive(Debug, Clone, PartialEq)]
pub struct GammaTrial {
    /// The `γ` tried.
    pub gamma: f64,
    /// `Ok(worst margin)` or the solver's error as text.
    pub outcome: Result<f64, String>,
}

/// A verified design of the reformulation.
#[derive(Debug, Clone)]
pub struct Design {
    /// The `γ` the LMIs certify (given, minimised or the bisection's upper end); minimised,
    /// the exact l2 gain of the gains (the level-set iteration's value) wherever that exceeds
    /// clarabel's `γ`, by at most [`DesignSettings::bisection_tol`] relative.
    pub gamma: f64,
    /// How `γ` was found.
    pub search: GammaSearch,
    /// Every solve of the search in order (empty for [`GammaSearch::Fixed`]): the minimisation
    /// attempt as `γ = NaN`, then the fixed-`γ` solves.
    pub trials: Vec<GammaTrial>,
    /// The fault scale `s` used.
    pub fault_scale: f64,
    /// The gains `Q = T^{-1} G^{-1} Z`.
    pub gains: Gains,
    /// Their exact figures: `l2_gain <= gamma`, `spectral_radius` below the bound.
    pub verification: Verification,
    /// The report of the solve that gave the gains (status, iterations, worst margin).
    pub report: Report,
    /// Wall-clock time of building, solving (all solves of the search) and verifying, seconds.
    pub solve_seconds: f64,
}

impl FaultBufferModel {
    /// The largest `|E_d,f|` or `|F_d,f|` entry over all units: the default fault scale of
    /// [`DesignSettings::fault_scale`] (1 if both are zero).
    pub fn fault_scale(&self) -> f64 {
        let m = self.ef.iter().chain(&self.ff).flat_map(|m| m.iter()).fold(0.0_f64, |a, v| a.max(v.abs()));
        if m > 0.0 {
            m
        } else {
            1.0
        }
    }
}

/// One solve of the reformulated LMIs (module docs, the smaller form) in the coordinates of
/// [`Step`] with scale `s`: `γ` fixed (checked by the LMI layer) or minimised (clarabel's
/// point unchecked, for [`design`]'s exact check); returns `γ`, the gains in the original
/// coordinates and the report.
fn solve_reformulated(
    model: &FaultBufferModel,
    s: f64,
    gamma: Option<f64>,
    rho: Option<f64>,
    lmi: &LmiSettings,
) -> Result<(f64, Gains, Report), DesignError> {
    let theta = model.theta();
    let steps: Vec<Reduced> = (0..theta).map(|j| reduced(model, j, s)).collect();
    let p_masks: Vec<DMatrix<bool>> = steps.iter().map(|r| r.p_mask.clone()).collect();
    let mut problem = Problem::new();
    let vars = variables(&mut problem, model, "Z", Some(&p_masks))?;
    // `γ` given (inputs scaled by 1/γ, last block -I) or `μ = γ²` a decision.
    let level = match gamma {
        Some(g) => Gamma::Fixed(g),
        None => Gamma::Variable(problem.scalar("gamma^2")),
    };
    let (last, input_scale) = match level {
        Gamma::Fixed(g) => (Gamma::Fixed(1.0), 1.0 / g),
        mu => (mu, 1.0),
    };
    // Rows of each BRL eliminated with their entry of G (none with a bound: G is shared).
    let stored: Vec<Vec<usize>> = (0..theta)
        .map(|j| if rho.is_some() { Vec::new() } else { stored_rows(model, j, &steps[(j + 1) % theta]) })
        .collect();
    let slack: Vec<MatrixVar> = (0..theta)
        .map(|j| {
            let mask = model.slack_mask(j);
            let free = DMatrix::from_fn(mask.nrows(), mask.ncols(), |r, c| mask[(r, c)] && !stored[j].contains(&r));
            problem.full_structured(&format!("G({j})"), &free)
        })
        .collect();
    let p_r: Vec<MatrixVar> = match rho {
        Some(_) => (0..theta)
            .map(|j| problem.symmetric_structured(&format!("P_r({j})"), &p_masks[j]))
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    for (j, &g) in slack.iter().enumerate() {
        let (red, next) = (&steps[j], &steps[(j + 1) % theta]);
        let p_next = vars.p[(j + 1) % theta];
        let f = brl_reduced(model, &vars, j, (red, next), (p_next, vars.p[j], g), &stored[j], (last, input_scale));
        problem.constrain(&format!("BRL j={j}"), f, Sense::NegativeDefinite)?;
        if let Some(r) = rho {
            // P_r(j+1) - G - G^T (P_r is 0 on dead states) and S P_r(j) S^T.
            let top = Expr::var(p_r[(j + 1) % theta]) - Expr::var(g).he();
            let p = Expr::term(&red.select, p_r[j], &red.select.transpose());
            let a = (&red.step.a0, &red.step.a1);
            let beta = r.powf(1.0 / theta as f64);
            let f = region(model, &vars, j, top, a, p, &|m| gm(g, m), beta);
            problem.constrain(&format!("rho j={j}"), f, Sense::NegativeDefinite)?;
        }
    }
    let (solution, gamma) = match level {
        Gamma::Fixed(g) => (problem.solve(lmi)?, g),
        Gamma::Variable(mu) => {
            problem.minimize(&Objective::new().scalar(mu, 1.0))?;
            let solution = problem.solve_unchecked(lmi)?;
            let gamma = solution.scalar(mu).max(0.0).sqrt();
            (solution, gamma)
        }
    };
    let mut gains = Gains { l: Vec::with_capacity(theta), v: Vec::with_capacity(theta) };
    for (j, &g) in slack.iter().enumerate() {
        let (n1, nf1) = model.dims((j + 1) % theta);
        let mut z = DMatrix::zeros(n1 + nf1, model.c[j].nrows());
        z.rows_mut(0, n1).copy_from(solution.value(vars.l[j]));
        z.rows_mut(n1, nf1).copy_from(solution.value(vars.v[j]));
        // G(j) with its eliminated entries, `c_p` (`brl_reduced`).
        let mut g_value = solution.value(g).clone();
        let next = &steps[(j + 1) % theta];
        stored[j].iter().for_each(|&p| g_value[(p, p)] = next.p_dead[(p, p)]);
        let q = g_value.lu().solve(&z).ok_or_else(|| {
            // The BRL gives G + G^T > P(j+1) > 0, so G is non-singular where it holds.
            LmiError::Unknown { status: format!("{}: G({j}) is singular", solution.report.status), iterations: 0 }
        })?;
        // Q = T(j+1)^-1 Q': L = L', V = V' / s.
        gains.l.push(q.rows(0, n1).zip_map(&model.l_mask[j], |v, free| if free { v } else { 0.0 }));
        gains.v.push(q.rows(n1, nf1).zip_map(&model.v_mask[j], |v, free| if free { v / s } else { 0.0 }));
    }
    Ok((gamma, gains, solution.report))
}

/// Whether a solver error means "no verified answer at this `γ`" (the bisection moves up)
/// rather than a bug or bad input (the search stops).
fn no_answer(e: &DesignError) -> bool {
    matches!(
        e,
        DesignError::Lmi(LmiError::Infeasible { .. } | LmiError::Unknown { .. } | LmiError::Verification { .. })
    )
}

/// The reformulated design (module docs): slack `G(j)` block diagonal over the samples, gain pattern kept,
/// `γ` fixed or minimised, optional bound on `ρ(Φ_e)`; verified by the exact l2 gain.
///
/// `γ` minimised: one solve with `μ = γ²` a decision (the smaller form of the module docs).
/// Its point is certified by the exact check, not by the LMI layer's eigenvalue check: at
/// the optimum the LMIs are active, and with `P(j)` spanning about `1e5` (the slow
/// bias/level mode) clarabel's absolute error exceeds the margin `eps` (measured: the BRL
/// misses `-eps` by up to `3e-5` while the gains pass the exact check); an exact l2 gain
/// above clarabel's `γ` by at most `bisection_tol` becomes the design's `γ`
/// (`certify_minimised`). If the exact check fails beyond that, or clarabel has no answer,
/// bisection on `log γ` over fixed-`γ` solves (checked by
/// the LMI layer): the upper end starts at 10 and grows tenfold to `1e8` until a solve is
/// verified, then the bracket is halved until `γ_hi / γ_lo <= 1 + bisection_tol`. A
/// fixed-`γ` solve that fails for any reason counts as "not feasible" there, so the
/// bisection's `γ` is an upper bound of the LMI's optimum to that tolerance where the
/// solver is reliable ([`Design::trials`] lists them).
///
/// # Errors
/// [`DesignError::Lmi`] (infeasible, no answer); [`DesignError::Settings`] for `γ <= 0`, a
/// bound outside `(0, 1]`, a scale `<= 0` or a tolerance `<= 0`; [`DesignError::Norm`];
/// [`DesignError::NotVerified`] if the exact l2 gain of the gains exceeds `γ` or `ρ(Φ_e)`
/// exceeds the bound (or 1).
pub fn design(model: &FaultBufferModel, settings: &DesignSettings) -> Result<Design, DesignError> {
    if let Some(g) = settings.gamma.filter(|g| !(g.is_finite() && *g > 0.0)) {
        return Err(DesignError::Settings { field: "gamma", message: format!("must be > 0, got {g}") });
    }
    if let Some(r) = settings.spectral_radius.filter(|r| !(*r > 0.0 && *r <= 1.0)) {
        return Err(DesignError::Settings { field: "spectral_radius", message: format!("must be in (0, 1], got {r}") });
    }
    if let Some(s) = settings.fault_scale.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(DesignError::Settings { field: "fault_scale", message: format!("must be > 0, got {s}") });
    }
    if !(settings.bisection_tol.is_finite() && settings.bisection_tol > 0.0) {
        let message = format!("must be > 0, got {}", settings.bisection_tol);
        return Err(DesignError::Settings { field: "bisection_tol", message });
    }
    let start = Instant::now();
    let s = settings.fault_scale.unwrap_or(1.0);
    let rho = settings.spectral_radius;
    let mut trials = Vec::new();
    let (search, (gamma, gains, report), verification) = match settings.gamma {
        Some(g) => {
            let found = solve_reformulated(model, s, Some(g), rho, &settings.lmi)?;
            let verification = certify(model, &found, rho, 0.0)?;
            (GammaSearch::Fixed, found, verification)
        }
        None => {
            let minimised = solve_reformulated(model, s, None, rho, &settings.lmi)
                .and_then(|found| certify_minimised(model, found, rho, settings.bisection_tol));
            match minimised {
                Ok((found, verification)) => (GammaSearch::Minimised, found, verification),
                Err(e) if no_answer(&e) || matches!(e, DesignError::NotVerified { .. }) => {
                    trials.push(GammaTrial { gamma: f64::NAN, outcome: Err(e.to_string()) });
                    let found = bisect(model, s, rho, settings, &mut trials)?;
                    let verification = certify(model, &found, rho, 0.0)?;
                    (GammaSearch::Bisection, found, verification)
                }
                Err(e) => return Err(e),
            }
        }
    };
    Ok(Design {
        gamma,
        search,
        trials,
        fault_scale: s,
        gains,
        verification,
        report,
        solve_seconds: start.elapsed().as_secs_f64(),
    })
}

/// The exact check of [`design`]: the error system of the gains has `l2 gain <= γ`,
/// `ρ(Φ_e) < 1` and `ρ(Φ_e) <= r` for a bound `r`; `slack` admits an l2 gain up to
/// `γ (1 + slack)` (the minimised point, below), 0 elsewhere.
///
/// # Errors
/// [`DesignError::NotVerified`] if not; [`DesignError::Norm`], [`DesignError::Gain`] from
/// [`FaultBufferModel::verify`].
fn certify(
    model: &FaultBufferModel,
    (gamma, gains, _): &(f64, Gains, Report),
    rho: Option<f64>,
    slack: f64,
) -> Result<Verification, DesignError> {
    let verification = model.verify(gains, &NormSettings::default())?;
    let r_e = verification.spectral_radius;
    if verification.l2_gain <= *gamma * (1.0 + slack) && r_e < 1.0 && rho.is_none_or(|r| r_e <= r) {
        Ok(verification)
    } else {
        Err(DesignError::NotVerified {
            gamma: *gamma,
            l2_gain: verification.l2_gain,
            spectral_radius: verification.spectral_radius,
        })
    }
}

/// The exact check of the minimised point, which admits an l2 gain above the LMI's `γ` by
/// at most the bisection's tolerance `tol` and then makes that gain the design's `γ`. At
/// the optimum the LMIs are active and clarabel meets them only to its tolerances, so the
/// exact l2 gain of its gains may exceed its `γ` slightly (measured: by 1.3e-6 relative,
/// with one OpenBLAS thread instead of two); the bisection could not certify a `γ` closer
/// to the optimum than `tol`, so these gains, with their exact l2 gain, are the better
/// answer.
///
/// # Errors
/// As [`certify`].
fn certify_minimised(
    model: &FaultBufferModel,
    found: (f64, Gains, Report),
    rho: Option<f64>,
    tol: f64,
) -> Result<((f64, Gains, Report), Verification), DesignError> {
    let verification = certify(model, &found, rho, tol)?;
    let (gamma, gains, report) = found;
    Ok(((gamma.max(verification.l2_gain), gains, report), verification))
}

/// The bisection of [`design`] on `log γ`.
fn bisect(
    model: &FaultBufferModel,
    s: f64,
    rho: Option<f64>,
    settings: &DesignSettings,
    trials: &mut Vec<GammaTrial>,
) -> Result<(f64, Gains, Report), DesignError> {
    let attempt = |g: f64, trials: &mut Vec<GammaTrial>| -> Result<Option<(f64, Gains, Report)>, DesignError> {
        match solve_reformulated(model, s, Some(g), rho, &settings.lmi) {
            Ok(found) => {
                trials.push(GammaTrial { gamma: g, outcome: Ok(found.2.worst_margin) });
                Ok(Some(found))
            }
            Err(e) if no_answer(&e) => {
                trials.push(GammaTrial { gamma: g, outcome: Err(e.to_string()) });
                Ok(None)
            }
            Err(e) => Err(e),
        }
    };
    let (mut lo, mut hi) = (1.0, 10.0);
    let mut best = loop {
        if let Some(found) = attempt(hi, trials)? {
            break found;
        }
        if hi >= 1e8 {
            let status = trials.last().and_then(|t| t.outcome.clone().err()).unwrap_or_default();
            return Err(DesignError::Lmi(LmiError::Unknown {
                status: format!("no verified solve for gamma in [10, 1e8]; last: {status}"),
                iterations: 0,
            }));
        }
        lo = hi;
        hi *= 10.0;
    };
    while hi / lo > 1.0 + settings.bisection_tol {
        let mid = (lo * hi).sqrt();
        match attempt(mid, trials)? {
            Some(found) => {
                hi = mid;
                best = found;
            }
            None => lo = mid,
        }
    }
    Ok(best)
}

/// `G M`: the slack times a constant of the error model.
fn gm(g: MatrixVar, m: &DMatrix<f64>) -> Expr {
    Expr::right_mul(g, m)
}

/// Length of block `k` of a stacked vector with offsets `off` and total `total`.
fn block_len(off: &[usize], k: usize, total: usize) -> usize {
    off.get(k + 1).copied().unwrap_or(total) - off[k]
}

/// Section 6.3: which printed design.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThesisCase {
    /// Section 6.3.1, (6.8): sensor faults, non-shared residuals, `γ = 3.18`.
    SensorNonShared,
    /// Section 6.3.2, (6.10): sensor faults, shared residuals, `γ = 3.18`.
    SensorShared,
    /// Section 6.3.3, (6.13): actuator faults, non-shared residuals, `γ = 3.31`.
    ActuatorNonShared,
    /// Section 6.3.4, (6.14): actuator faults, shared residuals, `γ = 3.5`.
    ActuatorShared,
}

impl ThesisCase {
    /// The `γ` the thesis claims.
    pub fn claimed_gamma(self) -> f64 {
        match self {
            ThesisCase::SensorNonShared | ThesisCase::SensorShared => 3.18,
            ThesisCase::ActuatorNonShared => 3.31,
            ThesisCase::ActuatorShared => 3.5,
        }
    }

    /// The residual structure.
    pub fn residuals(self) -> Residuals {
        match self {
            ThesisCase::SensorNonShared | ThesisCase::ActuatorNonShared => Residuals::NonShared,
            ThesisCase::SensorShared | ThesisCase::ActuatorShared => Residuals::Shared,
        }
    }

    /// The printed gains as `(j, i, p, value)` entries (0-based; see
    /// [`FaultBufferModel::gains_from_entries`]) for `L` and `V`. The shared actuator
    /// case prints `L_1(0) = 0.1682` where every other case has about 1.17; kept as
    /// printed.
    #[allow(clippy::type_complexity)]
    pub fn printed(self) -> (Vec<(usize, usize, usize, f64)>, Vec<(usize, usize, usize, f64)>) {
        // (j, CS, buffer position of the own newest sample) of the non-shared pattern.
        const OWN: [(usize, usize, usize); 6] = [(0, 0, 3), (1, 1, 3), (2, 0, 4), (3, 0, 5), (3, 1, 4), (3, 2, 2)];
        let own = |values: &[f64]| OWN.iter().zip(values).map(|(&(j, i, p), &v)| (j, i, p, v)).collect::<Vec<_>>();
        match self {
            ThesisCase::SensorNonShared => (
                own(&[0.1505, 0.1400, 0.1378, 0.1496, 0.1400, 0.1145]),
                own(&[0.3400, 0.3441, 0.3444, 0.3394, 0.3441, 0.3544]),
            ),
            ThesisCase::SensorShared => {
                let mut l = own(&[0.1505, 0.1398, 0.1376, 0.1496, 0.1398, 0.1143]);
                l.extend([
                    (0, 0, 5, 0.0002),
                    (1, 1, 4, 0.0003),
                    (3, 2, 0, 0.0001),
                    (3, 2, 3, 0.0002),
                    (3, 2, 1, 0.0002),
                ]);
                let mut v = own(&[0.3400, 0.3441, 0.3445, 0.3394, 0.3441, 0.3545]);
                v.push((2, 0, 3, -0.0001));
                (l, v)
            }
            ThesisCase::ActuatorNonShared => {
                (own(&[1.1710, 1.1984, 1.0672, 1.1767, 1.1984, 0.9992]), own(&[0.3294, 0.2538, 0.1303, 0.3406, 0.2538]))
            }
            ThesisCase::ActuatorShared => {
                let mut l = own(&[0.1682, 1.1778, 1.0669, 1.1736, 1.1778, 0.9992]);
                l.extend([
                    (0, 0, 5, 0.0001),
                    (1, 1, 4, 0.0002),
                    (3, 2, 0, 0.0001),
                    (3, 2, 3, 0.0002),
                    (3, 2, 5, 0.0001),
                    (3, 2, 1, 0.0002),
                    (3, 2, 4, 0.0001),
                ]);
                (l, own(&[0.3250, 0.2232, 0.1267, 0.3354, 0.2232]))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Model, ModelSettings};
    use crate::plant::three_tank::ThreeTankParams;

    /// `γ` minimised over the full reformulated LMIs, before the reductions of the module
    /// docs: (5.25) with the slack `G(j)` (`P(j+1) - G - G^T`, `G A_e0 + Z A_e1`, ...), the
    /// `-γ I` blocks and `P(j) >> 0`.
    fn full_gamma(model: &FaultBufferModel, lmi: &LmiSettings) -> (f64, usize) {
        let theta = model.theta();
        let mut problem = Problem::new();
        let vars = variables(&mut problem, model, "Z", None).unwrap();
        let gamma = problem.scalar("gamma");
        for j in 0..theta {
            let g = problem.full_structured(&format!("G({j})"), &model.slack_mask(j));
            let p = BlockMatrix::single(vars.p[j].rows(), Expr::var(vars.p[j]));
            problem.constrain(&format!("P({j}) > 0"), p, Sense::PositiveDefinite).unwrap();
            let top = Expr::var(vars.p[(j + 1) % theta]) - Expr::var(g).he();
            let f = brl(model, &step(model, j, 1.0), &vars, j, top, &|m| gm(g, m), Gamma::Variable(gamma));
            problem.constrain(&format!("BRL j={j}"), f, Sense::NegativeDefinite).unwrap();
        }
        problem.minimize(&Objective::new().scalar(gamma, 1.0)).unwrap();
        let solution = problem.solve_unchecked(lmi).unwrap();
        (solution.scalar(gamma), solution.report.decisions)
    }

    /// The smaller form is equivalent: on the three-tank with sensor faults (non-shared
    /// residuals) its minimal `γ` equals that of the full form to 2e-5 relative, both
    /// non-strict (`eps = 0`, so that the margin, which acts on different forms, drops out),
    /// with fewer decisions. Measured: 862.47221 against 862.45877, 1.6e-5 apart, with one
    /// OpenBLAS thread (`crate::one_blas_thread`); 862.47162 against 862.46958, 2.4e-6
    /// apart, with two: the accuracy clarabel reaches on the unscaled full form (`P(j)`
    /// spans about 1e5, and its `γ` moves with the rounding of BLAS, whatever the
    /// tolerances: 1e-10 gives the same point), while cvxpy's scaled full form gives
    /// 862.47121 and the exact l2 gain of the gains 862.47117 (BENCHMARKS.md). A reduction that cut the feasible set (a live state
    /// fixed, a row eliminated that is not a copied sample) would raise `γ`, one that widened
    /// it would lower `γ`.
    ///
    /// The same for pump faults (non-shared residuals). In both cases the eliminated rows
    /// of a copied sample with a fault form a `2 x 2` block of `G(j)` (its level and its
    /// fault).
    #[test]
    fn smaller_form_has_the_full_forms_gamma() {
        let sensor = ThreeTankParams::default();
        let actuator = ThreeTankParams {
            sensor_fault_gain: None,
            actuator_faults: Some(crate::plant::three_tank::ActuatorFaultEntry::LevelRate),
            ..ThreeTankParams::default()
        };
        for params in [sensor, actuator] {
            let model = Model::build(params.plant().unwrap(), &ModelSettings::default()).unwrap();
            let model = FaultBufferModel::build(&model, Residuals::NonShared).unwrap();
            let lmi = LmiSettings { eps: 0.0, ..LmiSettings::default() };
            let (full, full_decisions) = full_gamma(&model, &lmi);
            let (small, _, report) = solve_reformulated(&model, 1.0, None, None, &lmi).unwrap();
            eprintln!(
                "gamma: smaller form {small} ({} decisions), full form {full} ({full_decisions})",
                report.decisions
            );
            assert!((small - full).abs() <= 2e-5 * full, "gamma: smaller form {small}, full form {full}");
            assert!(report.decisions < full_decisions, "decisions {} vs {full_decisions}", report.decisions);
        }
    }

    /// The minimised point's check admits an l2 gain above the LMI's `γ` by at most the
    /// tolerance and then reports that gain; beyond the tolerance it refuses. Gains of a
    /// real design with their exact l2 gain `g`: claimed `γ = g (1 - 1e-6)` passes with
    /// `γ = g`, claimed `γ = 1.01 g` keeps its `γ`, claimed `γ = 0.97 g` fails at 2 %.
    #[test]
    fn minimised_point_is_certified_by_its_exact_l2_gain() {
        let model = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
        let model = FaultBufferModel::build(&model, Residuals::NonShared).unwrap();
        let d = design(&model, &DesignSettings::default()).unwrap();
        let g = d.verification.l2_gain;
        let found = |gamma: f64| (gamma, d.gains.clone(), d.report.clone());
        let ((gamma, _, _), v) = certify_minimised(&model, found(g * (1.0 - 1e-6)), None, 0.02).unwrap();
        assert_eq!((gamma, v.l2_gain), (g, g));
        let ((gamma, _, _), _) = certify_minimised(&model, found(g * 1.01), None, 0.02).unwrap();
        assert_eq!(gamma, g * 1.01);
        let err = certify_minimised(&model, found(g * 0.97), None, 0.02).unwrap_err();
        assert!(matches!(err, DesignError::NotVerified { gamma, .. } if gamma == g * 0.97), "{err}");
        assert!(certify(&model, &found(g * (1.0 - 1e-6)), None, 0.0).is_err(), "no slack: refused");
    }
}
