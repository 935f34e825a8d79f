//! (3.10)-(3.16) The lifted LP model of coupled sub-systems sampled at different rates.
//!
//! The lifted state `x(k, j)` is a buffer of every sub-system sample taken in the last
//! period, `(ς_j - T_period, ς_j]`, in the thesis's order (3.10): the blocks of units
//! `j+1, .., theta-1` of the previous period, then the blocks of units `0, .., j` of this
//! one; a block holds the states of the sub-systems in `I_ς` in index order. For the
//! three-tank (Section 3.3)
//!
//! ```text
//!   x(k, 0) = [x1(k-1,1), x2(k-1,2), x1(k-1,3), x1(k,0), x2(k,0), x3(k,0)] .
//! ```
//!
//! A step drops the oldest block and appends the samples of unit `j+1`, each computed by
//! (3.7) from the sub-system's previous sample, its input, and the neighbours' samples
//! held piecewise constant between their own updates (3.8)-(3.9):
//!
//! ```text
//!   x(k, j+1) = A(j) x(k, j) + B(j) u(k, j) + B_d(j) d(k, j) + E_f(j) f(k, j) + g(j)
//!   y(k, j)   = C(j) x(k, j) + F_f(j) f(k, j)
//! ```
//!
//! with `A(j) = [0 I; A21(j) A22(j)]`, `B(j) = [0; B2(j)]` (3.12)-(3.13).
//!
//! Signals other than the state:
//! * `u(k, j)` (size `q = Σ q_i`) is the input in force on `[ς_j, ς_{j+1})`. The model
//!   is exact when sub-system `i`'s input changes only at its own sampling instants (the
//!   ZOH of (3.7)); (3.21) is this form with `u = [u1; u2]`.
//! * `d(k, j)` is lifted like the state, with blocks of size `p_i`: the disturbance of
//!   sub-system `i` held over the interval that starts at that sample, as in `B_d(j)` of
//!   (3.21).
//! * `f(k, j)` (size `s = Σ s_i`) is the fault vector, taken constant over each
//!   sub-system's sampling interval (the thesis: constant within one period).
//! * `g(j)` is the response to the known constant input `c_i` of the plant.
//!
//! `y(k, j)` holds the outputs of the sub-systems sampled at unit `j` (dimension
//! `m(j) = Σ_{i ∈ I_ς_j} m_i`, the newest block of `x(k, j)`). Remark 1's invariant form,
//! all outputs of the last period in buffer order, is [`LiftedModel::c_invariant`].

use crate::discretize::{expm, held_segment};
use crate::plant::{CoupledPlant, Subsystem};
use crate::schedule::Schedule;
use nalgebra::{DMatrix, DVector};

/// One entry of the lifted buffer: the sample of `subsystem` taken at unit `unit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct BufferEntry {
    /// Sub-system index.
    pub subsystem: usize,
    /// Unit at which the sample was taken.
    pub unit: usize,
    /// True if the sample is from the previous period (`k-1`).
    pub previous_period: bool,
}

/// The lifted model (3.12)-(3.16): one matrix per unit `j`.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedModel {
    /// `A(j)`, `n x n`.
    pub a: Vec<DMatrix<f64>>,
    /// `B(j)`, `n x q`.
    pub b: Vec<DMatrix<f64>>,
    /// `B_d(j)`, `n x n_d` with the lifted disturbance.
    pub bd: Vec<DMatrix<f64>>,
    /// `C(j)`, `m(j) x n`: outputs sampled at unit `j`.
    pub c: Vec<DMatrix<f64>>,
    /// Remark 1: `C(j)` of all outputs in the buffer, `Σ_i m_i (h / l_i) x n`.
    pub c_invariant: Vec<DMatrix<f64>>,
    /// `E_f(j)`, `n x s`.
    pub ef: Vec<DMatrix<f64>>,
    /// `F_f(j)`, `m(j) x s`.
    pub ff: Vec<DMatrix<f64>>,
    /// `g(j)`, length `n`: response to the plant's known constant input.
    pub affine: Vec<DVector<f64>>,
    /// Buffer order of `x(k, j)` (and of `d(k, j)`).
    pub layout: Vec<Vec<BufferEntry>>,
    /// Rows of `y(k, j)`: `(subsystem, row of y_i)`.
    pub outputs: Vec<Vec<(usize, usize)>>,
}

/// Buffer order of `x(k, j)` (3.10).
pub fn buffer_layout(schedule: &Schedule, j: usize) -> Vec<BufferEntry> {
    let theta = schedule.theta();
    let units = (j + 1..theta).map(|u| (u, true)).chain((0..=j).map(|u| (u, false)));
    units
        .flat_map(|(u, previous_period)| {
            schedule.units[u].subsystems_updated.iter().map(move |&i| BufferEntry {
                subsystem: i,
                unit: u,
                previous_period,
            })
        })
        .collect()
}

/// Offsets of the entries of a layout for block sizes `size(i)` of sub-system `i`, and
/// the total size.
pub fn entry_offsets(layout: &[BufferEntry], size: impl Fn(usize) -> usize) -> (Vec<usize>, usize) {
    let mut acc = 0;
    let offs = layout
        .iter()
        .map(|e| {
            let o = acc;
            acc += size(e.subsystem);
            o
        })
        .collect();
    (offs, acc)
}

/// The outputs of one unit of the lifted model ([`unit_outputs`]).
struct UnitOutputs {
    /// `(i, r)`: row `r` of sub-system `i`'s output, per row of `c`.
    rows: Vec<(usize, usize)>,
    /// `C(j)` (3.16).
    c: DMatrix<f64>,
    /// `F_f(j)`.
    ff: DMatrix<f64>,
    /// Remark 1's invariant output matrix.
    c_invariant: DMatrix<f64>,
}

/// The output matrices of unit `j` of the lifted model: `C(j)`, `F_f(j)` (3.16) on the
/// newest samples of the sub-systems sampled at `j` (with their rows `(i, r)`), and Remark
/// 1's invariant output of every sample in the buffer `cur` (entry offsets `x_off`, `n`
/// states in all; fault channel offsets `f_off`, `s_dim` in all).
fn unit_outputs(
    subs: &[Subsystem],
    schedule: &Schedule,
    j: usize,
    (cur, x_off, n): (&[BufferEntry], &[usize], usize),
    (f_off, s_dim): (&[usize], usize),
) -> UnitOutputs {
    let outputs: Vec<(usize, usize)> =
        schedule.units[j].subsystems_updated.iter().flat_map(|&i| (0..subs[i].m()).map(move |r| (i, r))).collect();
    let mut c = DMatrix::zeros(outputs.len(), n);
    let mut ff = DMatrix::zeros(outputs.len(), s_dim);
    let mut row = 0;
    for &i in &schedule.units[j].subsystems_updated {
        let p = cur.iter().position(|e| e.subsystem == i && e.unit == j && !e.previous_period).unwrap();
        let sub = &subs[i];
        c.view_mut((row, x_off[p]), sub.c.shape()).copy_from(&sub.c);
        ff.view_mut((row, f_off[i]), sub.ff.shape()).copy_from(&sub.ff);
        row += sub.m();
    }
    // Remark 1: all outputs in the buffer.
    let m_inv: usize = cur.iter().map(|e| subs[e.subsystem].m()).sum();
    let mut c_inv = DMatrix::zeros(m_inv, n);
    let mut row = 0;
    for (p, e) in cur.iter().enumerate() {
        let sub = &subs[e.subsystem];
        c_inv.view_mut((row, x_off[p]), sub.c.shape()).copy_from(&sub.c);
        row += sub.m();
    }
    UnitOutputs { rows: outputs, c, ff, c_invariant: c_inv }
}

impl LiftedModel {
    /// Builds the lifted model of `plant` under `schedule` (whose sub-systems are the
    /// plant's, in the same order).
    ///
    /// # Panics
    /// If the schedule was built for a different number of sub-systems.
    pub fn build(plant: &CoupledPlant, schedule: &Schedule) -> LiftedModel {
        let subs = plant.subsystems();
        assert_eq!(subs.len(), schedule.subsystems.len(), "schedule and plant differ");
        let theta = schedule.theta();
        let h = schedule.h as i64;
        let tmin = schedule.t_cyc_min;
        let l: Vec<i64> = schedule.subsystems.iter().map(|s| s.l as i64).collect();
        let u_off = plant.offsets(|s| s.q());
        let f_off = plant.offsets(|s| s.s());
        let (q, s_dim) = (u_off[subs.len()], f_off[subs.len()]);
        let layouts: Vec<Vec<BufferEntry>> = (0..theta).map(|j| buffer_layout(schedule, j)).collect();
        // Time (in T_cyc,min, relative to this period's start) of an entry of x(k, j).
        let time = |e: &BufferEntry| schedule.units[e.unit].offset_base as i64 - if e.previous_period { h } else { 0 };

        // Per sub-system: A_d,ii, B_d,i, B_d,d,i, E_d,f,i, g_i (all over a full T_cyc,i).
        let zoh: Vec<_> = subs
            .iter()
            .zip(&schedule.subsystems)
            .map(|(s, t)| {
                let tc = t.t_cyc;
                let full = |m: &DMatrix<f64>| held_segment(&s.a, m, tc, 0.0, tc);
                let affine = DMatrix::from_column_slice(s.n(), 1, s.affine.as_slice());
                (expm(&s.a, tc), full(&s.b), full(&s.bd), full(&s.ef), full(&affine))
            })
            .collect();

        let mut model = LiftedModel {
            a: Vec::with_capacity(theta),
            b: Vec::with_capacity(theta),
            bd: Vec::with_capacity(theta),
            c: Vec::with_capacity(theta),
            c_invariant: Vec::with_capacity(theta),
            ef: Vec::with_capacity(theta),
            ff: Vec::with_capacity(theta),
            affine: Vec::with_capacity(theta),
            layout: layouts.clone(),
            outputs: Vec::with_capacity(theta),
        };
        for j in 0..theta {
            let cur = &layouts[j];
            let next = &layouts[(j + 1) % theta];
            let (x_off, n) = entry_offsets(cur, |i| subs[i].n());
            let (d_off, nd) = entry_offsets(cur, |i| subs[i].p());
            let (nx_off, _) = entry_offsets(next, |i| subs[i].n());
            // Every sample a step needs lies in the buffer: a sub-system's previous sample is
            // at most one period old, and a neighbour's held sample is newer than
            // `t_new - T_period` because `T_cyc,i + T_cyc,l <= T_period` unless one of the
            // two equals `T_period`, whose samples fall on period starts (all sub-systems
            // sample there). A miss is therefore a bug, not bad input.
            let find = |i: usize, t: i64| {
                cur.iter().position(|e| e.subsystem == i && time(e) == t).unwrap_or_else(|| {
                    panic!("sample of sub-system {i} at {t} T_cyc,min is outside the buffer of unit {j}")
                })
            };
            let t_new = if j + 1 < theta { schedule.units[j + 1].offset_base as i64 } else { h };
            let mut a = DMatrix::zeros(n, n);
            let mut b = DMatrix::zeros(n, q);
            let mut bd = DMatrix::zeros(n, nd);
            let mut ef = DMatrix::zeros(n, s_dim);
            let mut g = DVector::zeros(n);
            let new_unit = (j + 1) % theta;
            for (k, e) in next.iter().enumerate() {
                let (i, row) = (e.subsystem, nx_off[k]);
                let ni = subs[i].n();
                if e.unit != new_unit {
                    // Shift: the entry is already in the buffer (the `[0 I]` rows of (3.12)).
                    let t = time(e) + if j + 1 == theta { h } else { 0 };
                    let p = find(i, t);
                    a.view_mut((row, x_off[p]), (ni, ni)).fill_with_identity();
                    continue;
                }
                // (3.14)-(3.15): the new sample of sub-system i.
                let t_prev = t_new - l[i];
                let p = find(i, t_prev);
                let (ad, bdi, bddi, efi, gi) = &zoh[i];
                a.view_mut((row, x_off[p]), (ni, ni)).copy_from(ad);
                b.view_mut((row, u_off[i]), bdi.shape()).copy_from(bdi);
                bd.view_mut((row, d_off[p]), bddi.shape()).copy_from(bddi);
                ef.view_mut((row, f_off[i]), efi.shape()).copy_from(efi);
                g.rows_mut(row, ni).copy_from(&gi.column(0));
                // (3.8)-(3.9): neighbours held between their own updates.
                for cp in plant.couplings().iter().filter(|c| c.to == i) {
                    let lj = l[cp.from];
                    let mut a_seg = t_prev;
                    while a_seg < t_new {
                        let held = a_seg.div_euclid(lj) * lj;
                        let b_seg = (held + lj).min(t_new);
                        let w = held_segment(
                            &subs[i].a,
                            &cp.a,
                            schedule.subsystems[i].t_cyc,
                            (a_seg - t_prev) as f64 * tmin,
                            (b_seg - t_prev) as f64 * tmin,
                        );
                        let pj = find(cp.from, held);
                        let mut blk = a.view_mut((row, x_off[pj]), w.shape());
                        blk += &w;
                        a_seg = b_seg;
                    }
                }
            }
            let out = unit_outputs(subs, schedule, j, (cur, &x_off, n), (&f_off, s_dim));
            model.a.push(a);
            model.b.push(b);
            model.bd.push(bd);
            model.ef.push(ef);
            model.affine.push(g);
            model.c.push(out.c);
            model.ff.push(out.ff);
            model.c_invariant.push(out.c_invariant);
            model.outputs.push(out.rows);
        }
        model
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a.len()
    }

    /// Lifted state dimension `n = Σ_i n_i h / l_i`.
    pub fn n(&self) -> usize {
        self.a[0].nrows()
    }
}
