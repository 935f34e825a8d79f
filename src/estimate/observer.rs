//! (5.2), (5.11), (5.18)/(5.21) The decentralized fault estimator as it runs: the lifted
//! overall observer and its per-control-station (CS) implementation.
//!
//! # The lifted observer (5.18)/(5.21)
//! On the fault buffer model of [`super::design`] (same `A(j)`, `E_f(j)`, `A_f(j)`,
//! `C_r(j)`, `F_f(j)`, residual rows and gain layout):
//!
//! ```text
//!   r(k, j)     = y_r(k, j) - C_r(j) x̂(k, j) - F_f(j) f̂(k, j)
//!   x̂(k, j+1) = A(j) x̂ + B(j) u(k, j) + E_f(j) f̂ + g(j) + L(j) r(k, j)
//!   f̂(k, j+1) = A_f(j) f̂ + V(j) r(k, j)
//! ```
//!
//! `y_r(k, j)` holds the measurements of the residual rows of step `j`
//! ([`FaultBufferModel::residual_rows`]); `g(j)` is the known response to the plant's
//! constant input (3.12), added like `B(j) u` so that the error follows (5.22) exactly:
//! `e(k, j+1) = A_e(j) e + B_e(j) [d; v; Δf]` ([`FaultBufferModel::error_system`]).
//!
//! # The per-CS observers (5.2)/(5.11)
//! CS `i` keeps only the buffer entries of sub-system `i` (its own samples of the last
//! period, with their `x̂_i`, `f̂_i` and residual `r_i`). The residual of a sample is fixed
//! once the sample is measured (later steps only copy the entry), so CS `i` computes
//! `r_i = y_i - C_i x̂_i - F_d,fi f̂_i` (5.3) when it measures and broadcasts it with the
//! estimate ([`Broadcast`]). At a unit where `i` samples, its new sample is
//! (5.2) `A_d,ii x̂_i + B_d,i u_i + E_d,fi f̂_i + L_i r_i + Σ_l A_d,il x̂_l` with the
//! neighbours' held samples `x̂_l` received, and with shared residuals (5.11) also
//! `+ Σ_l L_il r̄_l` over the received residuals the gain pattern (5.14)/(5.15) allows;
//! `f̂_i` is held and corrected by `V_i r_i` (and `V_il r̄_l`). The blocks are the rows of
//! `i`'s new sample in the lifted matrices, so [`Stations`] reproduces [`LiftedObserver`].

use super::design::{DesignError, FaultBufferModel, Gains};
use crate::model::Model;
use crate::periodic::lifting::{entry_offsets, BufferEntry};
use nalgebra::{DMatrix, DVector};

/// The lifted overall observer (5.18)/(5.21) on a [`FaultBufferModel`].
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedObserver {
    model: FaultBufferModel,
    b: Vec<DMatrix<f64>>,
    g: Vec<DVector<f64>>,
    gains: Gains,
    j: usize,
    x: DVector<f64>,
    f: DVector<f64>,
}

impl LiftedObserver {
    /// The observer of `fault`'s (built from `model`) with `gains`, starting at unit 0
    /// from `x̂(0, 0) = x0`, `f̂(0, 0) = f0`.
    ///
    /// # Errors
    /// [`DesignError::Gain`] if the gains do not fit the pattern ([`FaultBufferModel::check_gains`]).
    ///
    /// # Panics
    /// If `x0` or `f0` has the wrong length.
    pub fn new(
        model: &Model,
        fault: &FaultBufferModel,
        gains: &Gains,
        x0: DVector<f64>,
        f0: DVector<f64>,
    ) -> Result<Self, DesignError> {
        fault.check_gains(gains)?;
        assert_eq!(x0.len(), fault.a[0].ncols(), "x̂(0, 0) has the wrong length");
        assert_eq!(f0.len(), fault.af[0].ncols(), "f̂(0, 0) has the wrong length");
        Ok(LiftedObserver {
            model: fault.clone(),
            b: model.lifted.b.clone(),
            g: model.lifted.affine.clone(),
            gains: gains.clone(),
            j: 0,
            x: x0,
            f: f0,
        })
    }

    /// The current unit `j`.
    pub fn unit(&self) -> usize {
        self.j
    }

    /// `x̂(k, j)`.
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// `f̂(k, j)`.
    pub fn fault(&self) -> &DVector<f64> {
        &self.f
    }

    /// One step `j -> j+1` with the input `u(k, j)` and the measurements `y_r(k, j)` of
    /// the residual rows; returns the residual `r(k, j)`.
    ///
    /// # Panics
    /// If `u` or `y` has the wrong length.
    pub fn step(&mut self, u: &DVector<f64>, y: &DVector<f64>) -> DVector<f64> {
        let (m, j) = (&self.model, self.j);
        let r = y - &m.c[j] * &self.x - &m.ff[j] * &self.f;
        let x = &m.a[j] * &self.x + &self.b[j] * u + &m.ef[j] * &self.f + &self.g[j] + &self.gains.l[j] * &r;
        let f = &m.af[j] * &self.f + &self.gains.v[j] * &r;
        self.x = x;
        self.f = f;
        self.j = (j + 1) % m.theta();
        r
    }
}

/// What a CS broadcasts about one of its samples: the estimate and, once measured, the
/// residual (5.12).
#[derive(Debug, Clone, PartialEq)]
pub struct Broadcast {
    /// The sample (its place in the lifted buffer of the current unit).
    pub entry: BufferEntry,
    /// `x̂_i` of the sample.
    pub x: DVector<f64>,
    /// `r_i` of the sample, once measured.
    pub r: Option<DVector<f64>>,
}

/// One own sample kept by a CS; `r` is its residual once `measured`.
#[derive(Debug, Clone, PartialEq)]
struct Sample {
    entry: BufferEntry,
    x: DVector<f64>,
    f: DVector<f64>,
    r: DVector<f64>,
    measured: bool,
}

/// A residual a CS update reads: row `row` of the residual of sample `entry`, with the
/// gain columns of `L_i`/`L_il` and `V_i`/`V_il` on it.
#[derive(Debug, Clone, PartialEq)]
struct ResidualGain {
    entry: BufferEntry,
    row: usize,
    l: DVector<f64>,
    v: DVector<f64>,
}

/// The rows of CS `i`'s new sample at step `j` in the lifted matrices.
#[derive(Debug, Clone, PartialEq)]
struct Update {
    /// Blocks of `A(j)` on own (`A_d,ii`) and neighbour (`A_d,il`) samples.
    a: Vec<(BufferEntry, DMatrix<f64>)>,
    /// `B_d,i`: the block of `B(j)` on `u_i`.
    b: DMatrix<f64>,
    /// `g_i`.
    g: DVector<f64>,
    /// `E_d,fi` on own fault samples.
    ef: Vec<(BufferEntry, DMatrix<f64>)>,
    /// The `A_f(j)` blocks (the held fault sample).
    af: Vec<(BufferEntry, DMatrix<f64>)>,
    /// The residuals the gain pattern lets this update read.
    residuals: Vec<ResidualGain>,
}

/// The observer of one CS, (5.2) or (5.11).
#[derive(Debug, Clone, PartialEq)]
pub struct StationObserver {
    subsystem: usize,
    c: DMatrix<f64>,
    ff: DMatrix<f64>,
    /// `u_i` in `u(k, j)`: offset and length.
    u: (usize, usize),
    /// Per step `j`: the own entries of `x(k, j+1)`.
    next: Vec<OwnEntries>,
    j: usize,
    /// The own samples, allocated once: `buffers[cur]` is the buffer of the current unit
    /// and a step writes the next one in place (one buffer per unit, two if `θ = 1`).
    buffers: Vec<Vec<Sample>>,
    cur: usize,
}

/// `(&v[a], &mut v[b])` for `a != b`.
fn pair_mut<T>(v: &mut [T], a: usize, b: usize) -> (&T, &mut T) {
    assert_ne!(a, b, "two distinct buffers");
    if a < b {
        let (lo, hi) = v.split_at_mut(b);
        (&lo[a], &mut hi[0])
    } else {
        let (lo, hi) = v.split_at_mut(a);
        (&hi[0], &mut lo[b])
    }
}

/// Nonzero blocks `rows x (cols of each entry of cur)` of `m`.
fn blocks(
    m: &DMatrix<f64>,
    (row, nrows): (usize, usize),
    cur: &[BufferEntry],
    off: &[usize],
    size: impl Fn(usize) -> usize,
) -> Vec<(BufferEntry, DMatrix<f64>)> {
    cur.iter()
        .zip(off)
        .map(|(e, &o)| (*e, m.view((row, o), (nrows, size(e.subsystem))).into_owned()))
        .filter(|(_, b)| b.iter().any(|&v| v != 0.0))
        .collect()
}

/// The own entries of `x(k, j+1)` of a CS at one step, each a copied sample (the buffer
/// position of `x(k, j)` it is copied from) or a new one and its update.
type OwnEntries = Vec<(BufferEntry, Result<BufferEntry, Update>)>;

/// [`OwnEntries`] of CS `i` per step `j`, the updates (5.2)/(5.11) with the blocks of
/// `model`, `fault` and `gains`.
fn updates(model: &Model, fault: &FaultBufferModel, gains: &Gains, i: usize) -> Result<Vec<OwnEntries>, DesignError> {
    fault.check_gains(gains)?;
    let subs = model.plant.subsystems();
    let theta = fault.theta();
    let xo: Vec<Vec<usize>> = fault.layout.iter().map(|l| entry_offsets(l, |s| subs[s].n()).0).collect();
    let fo: Vec<Vec<usize>> = fault.layout.iter().map(|l| entry_offsets(l, |s| subs[s].s()).0).collect();
    let u_off = model.plant.offsets(|s| s.q());
    let (ni, si) = (subs[i].n(), subs[i].s());
    let mut next = Vec::with_capacity(theta);
    for j in 0..theta {
        let jn = (j + 1) % theta;
        let cur = &fault.layout[j];
        let mut own = Vec::new();
        for (k, e) in fault.layout[jn].iter().enumerate().filter(|(_, e)| e.subsystem == i) {
            if e.unit != jn || e.previous_period {
                // A kept sample: the shift rows of (3.12) and (6.6).
                own.push((*e, Ok(BufferEntry { previous_period: e.previous_period && jn != 0, ..*e })));
                continue;
            }
            let (xr, fr) = ((xo[jn][k], ni), (fo[jn][k], si));
            let ef = blocks(&fault.ef[j], xr, cur, &fo[j], |s| subs[s].s());
            let af = blocks(&fault.af[j], fr, cur, &fo[j], |s| subs[s].s());
            assert!(
                ef.iter().chain(&af).all(|(p, _)| p.subsystem == i),
                "the new sample of sub-system {i} at unit {jn} reads another sub-system's fault"
            );
            let residuals = fault.residual_rows[j]
                .iter()
                .enumerate()
                .filter(|&(r, _)| {
                    fault.l_mask[j].view((xr.0, r), (ni, 1)).iter().any(|&b| b)
                        || fault.v_mask[j].view((fr.0, r), (si, 1)).iter().any(|&b| b)
                })
                .map(|(r, rr)| ResidualGain {
                    entry: cur[rr.entry],
                    row: rr.row,
                    l: gains.l[j].view((xr.0, r), (ni, 1)).column(0).into_owned(),
                    v: gains.v[j].view((fr.0, r), (si, 1)).column(0).into_owned(),
                })
                .collect();
            let update = Update {
                a: blocks(&fault.a[j], xr, cur, &xo[j], |s| subs[s].n()),
                b: model.lifted.b[j].view((xr.0, u_off[i]), (ni, subs[i].q())).into_owned(),
                g: model.lifted.affine[j].rows(xr.0, ni).into_owned(),
                ef,
                af,
                residuals,
            };
            own.push((*e, Err(update)));
        }
        next.push(own);
    }
    Ok(next)
}

impl StationObserver {
    /// The observer of CS `i` for `fault` (built from `model`) with `gains`, from the own
    /// entries of `x̂(0, 0) = x0`, `f̂(0, 0) = f0` and the measurements `y_prev` of the own
    /// samples of the previous period in the buffer of unit 0 (in buffer order; the
    /// sample at unit 0 is measured by the first [`Self::measure`]).
    ///
    /// # Errors
    /// [`DesignError::Gain`] if the gains do not fit the pattern.
    ///
    /// # Panics
    /// If the lifted matrices couple a new sample of `i` to another sub-system's fault, or
    /// on wrong lengths.
    pub fn new(
        model: &Model,
        fault: &FaultBufferModel,
        gains: &Gains,
        i: usize,
        x0: &DVector<f64>,
        f0: &DVector<f64>,
        y_prev: &[DVector<f64>],
    ) -> Result<Self, DesignError> {
        let next = updates(model, fault, gains, i)?;
        let subs = model.plant.subsystems();
        let xo: Vec<Vec<usize>> = fault.layout.iter().map(|l| entry_offsets(l, |s| subs[s].n()).0).collect();
        let fo: Vec<Vec<usize>> = fault.layout.iter().map(|l| entry_offsets(l, |s| subs[s].s()).0).collect();
        let u_off = model.plant.offsets(|s| s.q());
        let (ni, si) = (subs[i].n(), subs[i].s());
        let theta = fault.theta();
        let mut prev = y_prev.iter();
        let ri = subs[i].c.nrows();
        let initial = fault.layout[0]
            .iter()
            .enumerate()
            .filter(|(_, e)| e.subsystem == i)
            .map(|(k, e)| {
                let x = x0.rows(xo[0][k], ni).into_owned();
                let f = f0.rows(fo[0][k], si).into_owned();
                let r = if e.previous_period {
                    let y = prev.next().expect("a measurement per own previous-period sample");
                    y - &subs[i].c * &x - &subs[i].ff * &f
                } else {
                    DVector::zeros(ri)
                };
                Sample { entry: *e, x, f, r, measured: e.previous_period }
            })
            .collect();
        // Buffer `b >= 1` is written by step `(b - 1) mod θ` (the order of `next`).
        let buffers = std::iter::once(initial)
            .chain((1..theta.max(2)).map(|b| {
                next[(b - 1) % theta]
                    .iter()
                    .map(|(entry, _)| Sample {
                        entry: *entry,
                        x: DVector::zeros(ni),
                        f: DVector::zeros(si),
                        r: DVector::zeros(ri),
                        measured: false,
                    })
                    .collect()
            }))
            .collect();
        Ok(StationObserver {
            subsystem: i,
            c: subs[i].c.clone(),
            ff: subs[i].ff.clone(),
            u: (u_off[i], subs[i].q()),
            next,
            j: 0,
            buffers,
            cur: 0,
        })
    }

    /// Runs on from here with the blocks of another `model` (a re-linearisation of the same
    /// plant: same sub-systems, schedule and buffer layout) and its `fault` model, keeping
    /// the estimates, residuals and position in the period.
    ///
    /// # Errors
    /// [`DesignError::Gain`] if `gains` do not fit `fault`'s pattern;
    /// [`DesignError::Settings`] (`model`) if its buffer layout is not this observer's.
    pub fn swap_model(&mut self, model: &Model, fault: &FaultBufferModel, gains: &Gains) -> Result<(), DesignError> {
        let next = updates(model, fault, gains, self.subsystem)?;
        let same = next.len() == self.next.len()
            && next.iter().zip(&self.next).all(|(a, b)| a.iter().map(|e| e.0).eq(b.iter().map(|e| e.0)));
        if !same {
            let message = "the new model has another buffer layout".to_string();
            return Err(DesignError::Settings { field: "model", message });
        }
        self.next = next;
        Ok(())
    }

    /// The unit `j` of the next [`Self::step`].
    pub fn unit(&self) -> usize {
        self.j
    }

    fn buffer(&self) -> &[Sample] {
        &self.buffers[self.cur]
    }

    /// The sub-system of this CS.
    pub fn subsystem(&self) -> usize {
        self.subsystem
    }

    /// Whether the CS samples at the current unit.
    pub fn samples_now(&self) -> bool {
        self.buffer().iter().any(|s| s.entry.unit == self.j && !s.entry.previous_period)
    }

    /// (5.3) Takes the measurement `y_i` of the sample at the current unit and forms its
    /// residual `r_i = y_i - C_i x̂_i - F_d,fi f̂_i`; returns it.
    ///
    /// A lost sample (`None`, or a measurement with a non-finite entry) gets the residual
    /// `r_i = 0`: no update reads an innovation from it, so the observer predicts through
    /// the loss (the decentralized counterpart of Remark 3's zero row) and nothing
    /// non-finite enters the estimates.
    ///
    /// # Panics
    /// If the CS does not sample at the current unit, or `y` has the wrong length.
    pub fn measure(&mut self, y: Option<&DVector<f64>>) -> &DVector<f64> {
        let j = self.j;
        let s = self.buffers[self.cur]
            .iter_mut()
            .find(|s| s.entry.unit == j && !s.entry.previous_period)
            .expect("the CS samples at this unit");
        match y {
            Some(y) if y.iter().all(|v| v.is_finite()) => {
                s.r.copy_from(y);
                s.r.gemv(-1.0, &self.c, &s.x, 1.0);
                s.r.gemv(-1.0, &self.ff, &s.f, 1.0);
            }
            _ => s.r.fill(0.0),
        }
        s.measured = true;
        &s.r
    }

    /// What this CS broadcasts at the current unit: its samples in the buffer.
    pub fn broadcast(&self) -> Vec<Broadcast> {
        self.buffer()
            .iter()
            .map(|s| Broadcast { entry: s.entry, x: s.x.clone(), r: s.measured.then(|| s.r.clone()) })
            .collect()
    }

    /// `x̂_i` and `f̂_i` of the own sample `entry` of the current buffer.
    pub fn sample(&self, entry: &BufferEntry) -> Option<(&DVector<f64>, &DVector<f64>)> {
        self.buffer().iter().find(|s| s.entry == *entry).map(|s| (&s.x, &s.f))
    }

    /// `x̂_i` and `f̂_i` of the newest own sample of the current buffer: the CS's current
    /// estimate.
    pub fn latest(&self) -> (&DVector<f64>, &DVector<f64>) {
        let s = self
            .buffer()
            .iter()
            .max_by_key(|s| (!s.entry.previous_period, s.entry.unit))
            .expect("the buffer keeps at least one sample of every sub-system");
        (&s.x, &s.f)
    }

    /// One step `j -> j+1` (5.2)/(5.11) with the lifted input `u(k, j)` (the CS reads
    /// only `u_i`) and the neighbours' broadcasts `received`; returns whether the step
    /// made a new own sample (an updated estimate) rather than only copying samples.
    ///
    /// # Panics
    /// If a sample the update reads was neither kept nor received, or a residual it reads
    /// was not measured.
    pub fn step(&mut self, u: &DVector<f64>, received: &[Broadcast]) -> bool {
        let ui = u.rows(self.u.0, self.u.1);
        let to = (self.cur + 1) % self.buffers.len();
        let (cur, next) = pair_mut(&mut self.buffers, self.cur, to);
        let own = |e: &BufferEntry| cur.iter().find(|s| s.entry == *e);
        let other = |e: &BufferEntry| received.iter().find(|b| b.entry == *e);
        let x_of = |e: &BufferEntry| {
            own(e).map(|s| &s.x).or_else(|| other(e).map(|b| &b.x)).expect("a sample the update reads")
        };
        let r_of = |e: &BufferEntry| {
            own(e)
                .map(|s| s.measured.then_some(&s.r))
                .or_else(|| other(e).map(|b| b.r.as_ref()))
                .flatten()
                .expect("a measured residual")
        };
        let f_of = |e: &BufferEntry| &own(e).expect("an own fault sample").f;
        for ((entry, how), s) in self.next[self.j].iter().zip(next.iter_mut()) {
            s.entry = *entry;
            match how {
                Ok(src) => {
                    let kept = own(src).expect("a kept sample");
                    s.x.copy_from(&kept.x);
                    s.f.copy_from(&kept.f);
                    s.r.copy_from(&kept.r);
                    s.measured = kept.measured;
                }
                Err(up) => {
                    s.x.gemv(1.0, &up.b, &ui, 0.0);
                    s.x += &up.g;
                    for (p, a) in &up.a {
                        s.x.gemv(1.0, a, x_of(p), 1.0);
                    }
                    for (p, e) in &up.ef {
                        s.x.gemv(1.0, e, f_of(p), 1.0);
                    }
                    s.f.fill(0.0);
                    for (p, a) in &up.af {
                        s.f.gemv(1.0, a, f_of(p), 1.0);
                    }
                    for rg in &up.residuals {
                        let r = r_of(&rg.entry)[rg.row];
                        s.x.axpy(r, &rg.l, 1.0);
                        s.f.axpy(r, &rg.v, 1.0);
                    }
                    s.measured = false;
                }
            }
        }
        let fresh = self.next[self.j].iter().any(|(_, how)| how.is_err());
        self.cur = to;
        self.j = (self.j + 1) % self.next.len();
        fresh
    }
}

/// All CSs of the plant, each running its [`StationObserver`] and exchanging
/// [`Broadcast`]s at every unit (the top-level communication between sub-systems of Section 5.1, taken as
/// ideal).
#[derive(Debug, Clone, PartialEq)]
pub struct Stations {
    stations: Vec<StationObserver>,
    layout: Vec<Vec<BufferEntry>>,
}

impl Stations {
    /// One [`StationObserver`] per sub-system from the lifted `x̂(0, 0)`, `f̂(0, 0)`;
    /// `y_prev[i]` as `y_prev` of [`StationObserver::new`].
    ///
    /// # Errors
    /// [`DesignError::Gain`] if the gains do not fit the pattern.
    pub fn new(
        model: &Model,
        fault: &FaultBufferModel,
        gains: &Gains,
        x0: &DVector<f64>,
        f0: &DVector<f64>,
        y_prev: &[Vec<DVector<f64>>],
    ) -> Result<Self, DesignError> {
        let stations = (0..model.plant.len())
            .map(|i| StationObserver::new(model, fault, gains, i, x0, f0, &y_prev[i]))
            .collect::<Result<_, _>>()?;
        Ok(Stations { stations, layout: fault.layout.clone() })
    }

    /// Every CS runs on with the blocks of `model` ([`StationObserver::swap_model`]).
    ///
    /// # Errors
    /// As [`StationObserver::swap_model`].
    pub fn swap_model(&mut self, model: &Model, fault: &FaultBufferModel, gains: &Gains) -> Result<(), DesignError> {
        self.stations.iter_mut().try_for_each(|cs| cs.swap_model(model, fault, gains))
    }

    /// The CSs.
    pub fn stations(&self) -> &[StationObserver] {
        &self.stations
    }

    /// One unit: every CS that samples now measures (`y[i]`; `None`: lost, see
    /// [`StationObserver::measure`]) and forms its residual, all broadcast, then every CS
    /// updates from what the others sent.
    pub fn step(&mut self, u: &DVector<f64>, y: &[Option<DVector<f64>>]) {
        for (cs, y) in self.stations.iter_mut().zip(y) {
            if cs.samples_now() {
                cs.measure(y.as_ref());
            }
        }
        let sent: Vec<Vec<Broadcast>> = self.stations.iter().map(StationObserver::broadcast).collect();
        for (i, cs) in self.stations.iter_mut().enumerate() {
            let received: Vec<Broadcast> =
                sent.iter().enumerate().filter(|&(l, _)| l != i).flat_map(|(_, b)| b.iter().cloned()).collect();
            cs.step(u, &received);
        }
    }

    /// The CSs' samples stacked in the lifted order of the current unit: `(x̂(k, j), f̂(k, j))`.
    pub fn lifted(&self) -> (DVector<f64>, DVector<f64>) {
        let j = self.stations[0].j;
        let (xs, fs): (Vec<_>, Vec<_>) = self.layout[j]
            .iter()
            .map(|e| self.stations[e.subsystem].sample(e).expect("every buffer entry is kept by its CS"))
            .unzip();
        let stack = |v: Vec<&DVector<f64>>| {
            DVector::from_iterator(v.iter().map(|x| x.len()).sum(), v.into_iter().flat_map(|x| x.iter().copied()))
        };
        (stack(xs), stack(fs))
    }
}
