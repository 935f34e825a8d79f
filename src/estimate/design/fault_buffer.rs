//! The error model (5.20)/(5.22) with the lifted fault buffer ([`super`]).

use super::{DesignError, Gains, ResidualRow, Residuals, Verification};
use crate::estimate::periodic_norm::{NormError, NormSettings, PeriodicSystem};
use crate::model::Model;
use crate::periodic::lifting::{entry_offsets, BufferEntry};
use nalgebra::DMatrix;

/// The error model (5.22) with the lifted fault buffer, per step `j` ([`super`]).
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
    pub(super) fn dims(&self, j: usize) -> (usize, usize) {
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

    /// The pattern of the slack `G(j)` of the reformulation ([`super`]): block diagonal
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
            let rows: Vec<usize> = self.entry_rows(jn, k).collect();
            for &r in &rows {
                for &c in &rows {
                    mask[(r, c)] = true;
                }
            }
        }
        mask
    }

    /// The sub-system of every row of `e(k, j) = [x(k, j); f(k, j)]`: the sub-system of
    /// the buffer entry (3.10) the row belongs to.
    pub fn row_subsystems(&self, j: usize) -> Vec<usize> {
        let (n, nf) = self.dims(j);
        let mut rows = vec![0; n + nf];
        for (k, e) in self.layout[j].iter().enumerate() {
            self.entry_rows(j, k).for_each(|r| rows[r] = e.subsystem);
        }
        rows
    }

    /// The rows of buffer entry `k` in `e(k, j) = [x(k, j); f(k, j)]`: its state rows, then
    /// its fault rows.
    fn entry_rows(&self, j: usize, k: usize) -> impl Iterator<Item = usize> {
        let (n, nf) = self.dims(j);
        let x = self.x_off[j][k]..self.x_off[j][k] + block_len(&self.x_off[j], k, n);
        let f = self.f_off[j][k]..self.f_off[j][k] + block_len(&self.f_off[j], k, nf);
        x.chain(f.map(move |r| n + r))
    }

    /// Number of sub-systems.
    pub fn subsystems(&self) -> usize {
        self.layout.iter().flatten().map(|e| e.subsystem + 1).max().unwrap_or(0)
    }

    /// `coupled[(i, i')]`: the plant couples sub-systems `i != i'`, that is some `A(j)` maps a
    /// sample of one into a sample of the other (the held neighbour samples of
    /// (3.8)-(3.9)); symmetric, false on the diagonal.
    pub fn coupling(&self) -> DMatrix<bool> {
        let ns = self.subsystems();
        let mut coupled = DMatrix::from_element(ns, ns, false);
        for j in 0..self.theta() {
            let (rows, cols) = (self.row_subsystems((j + 1) % self.theta()), self.row_subsystems(j));
            for (c, col) in self.a[j].column_iter().enumerate() {
                for (r, _) in col.iter().enumerate().filter(|(_, &v)| v != 0.0) {
                    let (i, k) = (rows[r], cols[c]);
                    if i != k {
                        coupled[(i, k)] = true;
                        coupled[(k, i)] = true;
                    }
                }
            }
        }
        coupled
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

/// Length of block `k` of a stacked vector with offsets `off` and total `total`.
fn block_len(off: &[usize], k: usize, total: usize) -> usize {
    off.get(k + 1).copied().unwrap_or(total) - off[k]
}
