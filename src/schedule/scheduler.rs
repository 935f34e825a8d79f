//! (3.23) The scheduler as a theta-periodic state-space system with 0-1 matrices.
//!
//! ```text
//!   x_s(k, j+1) = A_s(j) x_s(k, j) + B_sy(j) y(k, j) + B_su(j) u(k, j)
//!   y_s(k, j)   = C_sy(j) x_s(k, j) + D_sy(j) y(k, j)
//!   u_s(k, j)   = C_su(j) x_s(k, j) + D_su(j) u(k, j)
//! ```
//!
//! Built from a [`Schedule`], the plant's output sizes and a list of per-entry delays
//! and losses (Remark 3). An *entry* is one row of `y(k, j)`: row `r` of `y_i` sampled at
//! unit `j`. An entry delayed by `tau` units is stored in `x_s` by `B_sy` at its sampling
//! unit, kept by `A_s` while `tau > 1`, and read by `C_sy` at unit `j + tau`; its column
//! of `D_sy(j)` is dropped. A lost entry is removed from `y_s(k, j)`
//! ([`LossForm::EmptyOutput`], DESIGN.md reading 6: the literal zero column of (6.5)
//! makes the estimator's `Theta(k, 1)` singular) or kept as a zero row
//! ([`LossForm::ZeroRow`], (6.5) as printed).
//!
//! Rows of `y_s(k, j)`: the entries delivered at their own unit, in the order of
//! `y(k, j)`, then the delayed entries delivered at `j`, oldest first (so (6.4) gives
//! `y_s(k, 1) = [y1(k, 1); y3(k, 0)]`).
//!
//! Two layouts of `x_s` are offered. [`SchedulerLayout::Thesis`] is the one printed in
//! (6.3): one row per plant output channel (every sampled entry is stored in its
//! channel's row), one row per input channel (`u` is stored at the last unit; no command
//! delays are modelled, so `C_su = 0` and nothing reads these rows), then one hold row per
//! concurrently pending entry with `tau > 1`. [`SchedulerLayout::Minimal`] keeps only the
//! rows some output reads (Remark 3's `n_s` = the largest number of entries pending at
//! once), which gives the same `y_s` with a smaller integrated state.

use super::{Schedule, ScheduleError};
use nalgebra::DMatrix;
use std::collections::HashMap;

/// Layout of the scheduler state `x_s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SchedulerLayout {
    /// As printed in (6.3): channel rows, input rows, hold rows.
    #[default]
    Thesis,
    /// Only the rows an output reads.
    Minimal,
}

/// How a lost entry appears in `y_s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LossForm {
    /// The row is absent: a time update only for that entry (reading 6).
    #[default]
    EmptyOutput,
    /// The row is present and reads zero (the zero column of `D_sy` in (6.5)).
    ZeroRow,
}

/// One delayed entry of `y(k, unit)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DelaySpec {
    /// Sub-system index.
    pub subsystem: usize,
    /// Unit `j` at which it is sampled.
    pub unit: usize,
    /// Row of `y_i`; `None` for all rows of the sub-system.
    pub row: Option<usize>,
    /// Delay in units, `1 <= tau <= theta`.
    pub tau: usize,
}

/// One lost entry of `y(k, unit)`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LossSpec {
    /// Sub-system index.
    pub subsystem: usize,
    /// Unit `j` at which it is sampled.
    pub unit: usize,
    /// Row of `y_i`; `None` for all rows of the sub-system.
    pub row: Option<usize>,
}

/// Delays and losses of the schedule, and the model's form.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SchedulerSpec {
    /// Delayed entries.
    pub delays: Vec<DelaySpec>,
    /// Lost entries.
    pub losses: Vec<LossSpec>,
    /// Layout of `x_s`.
    pub layout: SchedulerLayout,
    /// Form of a lost entry.
    pub loss_form: LossForm,
}

/// What one row of `y_s(k, j)` carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Delivered {
    /// Sub-system index.
    pub subsystem: usize,
    /// Row of `y_i`.
    pub row: usize,
    /// Unit at which the sample was taken.
    pub sampled_unit: usize,
    /// Units between sampling and delivery (0 = on time).
    pub delay: usize,
    /// True for a lost entry kept as a zero row ([`LossForm::ZeroRow`]).
    pub lost: bool,
}

/// The scheduler model (3.23), one matrix per unit `j = 0 .. theta-1`.
#[derive(Debug, Clone, PartialEq)]
pub struct SchedulerModel {
    /// `n_s`.
    pub n_s: usize,
    /// `A_s(j)`, `n_s x n_s`.
    pub a_s: Vec<DMatrix<f64>>,
    /// `B_sy(j)`, `n_s x m(j)`.
    pub b_sy: Vec<DMatrix<f64>>,
    /// `B_su(j)`, `n_s x q`.
    pub b_su: Vec<DMatrix<f64>>,
    /// `C_sy(j)`, `m_s(j) x n_s`.
    pub c_sy: Vec<DMatrix<f64>>,
    /// `D_sy(j)`, `m_s(j) x m(j)`.
    pub d_sy: Vec<DMatrix<f64>>,
    /// `C_su(j)`, `q x n_s`.
    pub c_su: Vec<DMatrix<f64>>,
    /// `D_su(j)`, `q x q`.
    pub d_su: Vec<DMatrix<f64>>,
    /// The rows of `y_s(k, j)`.
    pub delivered: Vec<Vec<Delivered>>,
}

/// Where a row of `y_s(k, j)` comes from: a row of `x_s` (`C_sy`) or of `y(k, j)` (`D_sy`).
#[derive(Debug, Clone, Copy)]
struct OutputRow {
    delivered: Delivered,
    from_state: Option<usize>,
    from_output: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Fate {
    OnTime,
    Delayed(usize),
    Lost,
}

/// Rows of `y(k, j)`: `(subsystem, row)` for each sub-system sampled at `j`, in index order.
pub fn output_rows(schedule: &Schedule, m: &[usize], j: usize) -> Vec<(usize, usize)> {
    schedule.units[j].subsystems_updated.iter().flat_map(|&i| (0..m[i]).map(move |r| (i, r))).collect()
}

/// The fate of every sampled row `rows[j]` of unit `j` under `spec`: on time unless an
/// entry of `spec.delays` or `spec.losses` says otherwise (3.23).
///
/// # Errors
/// As [`SchedulerModel::build`].
fn fates(
    schedule: &Schedule,
    m: &[usize],
    rows: &[Vec<(usize, usize)>],
    spec: &SchedulerSpec,
) -> Result<Vec<Vec<Fate>>, ScheduleError> {
    let theta = schedule.theta();
    let mut fate: Vec<Vec<Fate>> = rows.iter().map(|r| vec![Fate::OnTime; r.len()]).collect();
    let mut mark = |field: String, subsystem: usize, unit: usize, row: Option<usize>, f: Fate| {
        let name = &schedule.subsystems.get(subsystem).map(|s| s.name.clone()).unwrap_or_default();
        if unit >= theta {
            return Err(ScheduleError::BadEntry {
                field,
                message: format!("unit {unit} does not exist (theta = {theta})"),
            });
        }
        if !schedule.units[unit].subsystems_updated.contains(&subsystem) {
            return Err(ScheduleError::BadEntry {
                field,
                message: format!(
                    "sub-system `{name}` is not sampled at unit {unit}; its units are {:?}",
                    schedule.sampling_units(subsystem)
                ),
            });
        }
        if let Fate::Delayed(tau) = f {
            if tau == 0 || tau > theta {
                return Err(ScheduleError::BadEntry {
                    field,
                    message: format!("tau = {tau} must be between 1 and theta = {theta}"),
                });
            }
        }
        let selected: Vec<usize> = match row {
            Some(r) if r >= m[subsystem] => {
                return Err(ScheduleError::BadEntry {
                    field,
                    message: format!("sub-system `{name}` has {} output rows, row {r} does not exist", m[subsystem]),
                })
            }
            Some(r) => vec![r],
            None => (0..m[subsystem]).collect(),
        };
        for r in selected {
            let pos = rows[unit].iter().position(|&e| e == (subsystem, r)).expect("sampled entry");
            if fate[unit][pos] != Fate::OnTime {
                return Err(ScheduleError::BadEntry {
                    field,
                    message: format!("row {r} of `{name}` at unit {unit} is already delayed or lost"),
                });
            }
            fate[unit][pos] = f;
        }
        Ok(())
    };
    for (k, d) in spec.delays.iter().enumerate() {
        mark(format!("schedule.scheduler.delays[{k}]"), d.subsystem, d.unit, d.row, Fate::Delayed(d.tau))?;
    }
    for (k, l) in spec.losses.iter().enumerate() {
        mark(format!("schedule.scheduler.losses[{k}]"), l.subsystem, l.unit, l.row, Fate::Lost)?;
    }

    Ok(fate)
}

/// The hold rows of the entries delayed by `tau > 1` (Remark 3): an entry sampled at unit
/// `j0` occupies a hold row at states `j0+2 ..= j0+tau` (mod theta), and entries whose
/// states do not overlap share one. Returns the number of hold rows and the scheduler-state
/// row (from `first`) of each `(j0, position)`.
fn hold_rows(fate: &[Vec<Fate>], theta: usize, first: usize) -> (usize, HashMap<(usize, usize), usize>) {
    // Hold rows for entries with tau > 1: occupied at states j0+2 ..= j0+tau (mod theta).
    let mut holds: Vec<Vec<bool>> = Vec::new();
    let mut hold_of = HashMap::new();
    for (j0, fates) in fate.iter().enumerate() {
        for (pos, f) in fates.iter().enumerate() {
            if let Fate::Delayed(tau) = *f {
                if tau < 2 {
                    continue;
                }
                let states: Vec<usize> = (2..=tau).map(|s| (j0 + s) % theta).collect();
                let h = match holds.iter().position(|occ| states.iter().all(|&s| !occ[s])) {
                    Some(h) => h,
                    None => {
                        holds.push(vec![false; theta]);
                        holds.len() - 1
                    }
                };
                for &s in &states {
                    holds[h][s] = true;
                }
                hold_of.insert((j0, pos), first + h);
            }
        }
    }
    (holds.len(), hold_of)
}

impl SchedulerModel {
    /// Builds (3.23) for `schedule`, output sizes `m[i] = m_i`, input size `q`.
    ///
    /// # Errors
    /// [`ScheduleError::BadEntry`] (naming `schedule.scheduler.delays[k]` or
    /// `...losses[k]`) for an entry at a unit where its sub-system is not sampled, a row
    /// out of range, `tau` outside `1..=theta`, an entry given twice, or delayed and lost.
    pub fn build(schedule: &Schedule, m: &[usize], q: usize, spec: &SchedulerSpec) -> Result<Self, ScheduleError> {
        let theta = schedule.theta();
        let y_off: Vec<usize> = std::iter::once(0)
            .chain(m.iter().scan(0, |acc, &mi| {
                *acc += mi;
                Some(*acc)
            }))
            .collect();
        let n_y = y_off[m.len()];
        let rows: Vec<Vec<(usize, usize)>> = (0..theta).map(|j| output_rows(schedule, m, j)).collect();
        let fate = fates(schedule, m, &rows, spec)?;
        let (holds, hold_of) = hold_rows(&fate, theta, n_y + q);
        let n_full = n_y + q + holds;

        let mut a_s = vec![DMatrix::zeros(n_full, n_full); theta];
        let mut b_sy: Vec<DMatrix<f64>> = rows.iter().map(|r| DMatrix::zeros(n_full, r.len())).collect();
        let mut b_su = vec![DMatrix::zeros(n_full, q); theta];
        let mut read: Vec<Vec<OutputRow>> = vec![Vec::new(); theta];
        let mut late: Vec<Vec<(usize, Delivered, usize)>> = vec![Vec::new(); theta];
        for (j0, fates) in fate.iter().enumerate() {
            for (pos, f) in fates.iter().enumerate() {
                let (i, r) = rows[j0][pos];
                let channel = y_off[i] + r;
                b_sy[j0][(channel, pos)] = 1.0;
                let entry = |delay, lost| Delivered { subsystem: i, row: r, sampled_unit: j0, delay, lost };
                match *f {
                    Fate::OnTime => read[j0].push(OutputRow {
                        delivered: entry(0, false),
                        from_state: None,
                        from_output: Some(pos),
                    }),
                    Fate::Lost => {
                        if spec.loss_form == LossForm::ZeroRow {
                            read[j0].push(OutputRow { delivered: entry(0, true), from_state: None, from_output: None });
                        }
                    }
                    Fate::Delayed(tau) => {
                        let jd = (j0 + tau) % theta;
                        let src = if tau == 1 {
                            channel
                        } else {
                            let h = hold_of[&(j0, pos)];
                            a_s[(j0 + 1) % theta][(h, channel)] = 1.0;
                            for s in 2..tau {
                                a_s[(j0 + s) % theta][(h, h)] = 1.0;
                            }
                            h
                        };
                        late[jd].push((tau, entry(tau, false), src));
                    }
                }
            }
        }
        for k in 0..q {
            b_su[theta - 1][(n_y + k, k)] = 1.0;
        }
        for (j, mut l) in late.into_iter().enumerate() {
            l.sort_by_key(|(tau, e, _)| (std::cmp::Reverse(*tau), y_off[e.subsystem] + e.row));
            read[j].extend(l.into_iter().map(|(_, e, src)| OutputRow {
                delivered: e,
                from_state: Some(src),
                from_output: None,
            }));
        }
        let mut c_sy = Vec::with_capacity(theta);
        let mut d_sy = Vec::with_capacity(theta);
        let mut delivered = Vec::with_capacity(theta);
        for (j, rd) in read.iter().enumerate() {
            let mut c = DMatrix::zeros(rd.len(), n_full);
            let mut d = DMatrix::zeros(rd.len(), rows[j].len());
            for (k, row) in rd.iter().enumerate() {
                if let Some(s) = row.from_state {
                    c[(k, s)] = 1.0;
                }
                if let Some(p) = row.from_output {
                    d[(k, p)] = 1.0;
                }
            }
            c_sy.push(c);
            d_sy.push(d);
            delivered.push(rd.iter().map(|row| row.delivered).collect());
        }

        let keep: Vec<usize> = match spec.layout {
            SchedulerLayout::Thesis => (0..n_full).collect(),
            SchedulerLayout::Minimal => live_rows(&a_s, &c_sy, n_full),
        };
        let n_s = keep.len();
        let pick_rows = |mat: &DMatrix<f64>| mat.select_rows(keep.iter());
        let pick_cols = |mat: &DMatrix<f64>| mat.select_columns(keep.iter());
        Ok(SchedulerModel {
            n_s,
            a_s: a_s.iter().map(|a| pick_cols(&pick_rows(a))).collect(),
            b_sy: b_sy.iter().map(pick_rows).collect(),
            b_su: b_su.iter().map(pick_rows).collect(),
            c_sy: c_sy.iter().map(pick_cols).collect(),
            d_sy,
            c_su: vec![DMatrix::zeros(q, n_s); theta],
            d_su: vec![DMatrix::identity(q, q); theta],
            delivered,
        })
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a_s.len()
    }
}

/// Rows of `x_s` that some `C_sy(j)` reads, directly or after moves by `A_s`.
fn live_rows(a_s: &[DMatrix<f64>], c_sy: &[DMatrix<f64>], n: usize) -> Vec<usize> {
    let mut live = vec![false; n];
    for c in c_sy {
        for (col, v) in c.column_iter().enumerate() {
            if v.iter().any(|&x| x != 0.0) {
                live[col] = true;
            }
        }
    }
    loop {
        let mut changed = false;
        for a in a_s {
            for r in 0..n {
                for col in 0..n {
                    if live[r] && !live[col] && a[(r, col)] != 0.0 {
                        live[col] = true;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            break;
        }
    }
    (0..n).filter(|&r| live[r]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::schedule::TdmaSettings;

    fn three_tank_schedule() -> Schedule {
        let names: Vec<String> = (1..=3).map(|i| format!("tank{i}")).collect();
        Schedule::build(&names, &[0.008, 0.012, 0.024], &TdmaSettings::default()).unwrap()
    }

    fn m(rows: usize, cols: usize, ones: &[(usize, usize)]) -> DMatrix<f64> {
        let mut x = DMatrix::zeros(rows, cols);
        for &(r, c) in ones {
            x[(r, c)] = 1.0;
        }
        x
    }

    /// (6.3) with reading 3 (B_sy(1..3) keep their first column: e1, e2, e1).
    #[test]
    fn diss_eq_6_3_sampling_scheduler() {
        let s = SchedulerModel::build(&three_tank_schedule(), &[1, 1, 1], 2, &SchedulerSpec::default()).unwrap();
        assert_eq!(s.n_s, 5);
        for j in 0..4 {
            assert_eq!(s.a_s[j], DMatrix::zeros(5, 5));
            assert_eq!(s.c_su[j], DMatrix::zeros(2, 5));
            assert_eq!(s.d_su[j], DMatrix::identity(2, 2));
        }
        assert_eq!(s.b_sy[0], m(5, 3, &[(0, 0), (1, 1), (2, 2)]));
        assert_eq!(s.b_sy[1], m(5, 1, &[(0, 0)]));
        assert_eq!(s.b_sy[2], m(5, 1, &[(1, 0)]));
        assert_eq!(s.b_sy[3], m(5, 1, &[(0, 0)]));
        assert_eq!(s.b_su[3], m(5, 2, &[(3, 0), (4, 1)]));
        assert_eq!(s.b_su[0], DMatrix::zeros(5, 2));
        assert_eq!(s.c_sy[0], DMatrix::zeros(3, 5));
        assert_eq!(s.d_sy[0], DMatrix::identity(3, 3));
        for j in 1..4 {
            assert_eq!(s.c_sy[j], DMatrix::zeros(1, 5));
            assert_eq!(s.d_sy[j], DMatrix::identity(1, 1));
        }
    }

    /// (6.4): tank 3's level sampled at unit 0 is delivered at unit 1.
    #[test]
    fn diss_eq_6_4_delay_scheduler() {
        let spec = SchedulerSpec {
            delays: vec![DelaySpec { subsystem: 2, unit: 0, row: None, tau: 1 }],
            ..Default::default()
        };
        let s = SchedulerModel::build(&three_tank_schedule(), &[1, 1, 1], 2, &spec).unwrap();
        assert_eq!(s.c_sy[0], DMatrix::zeros(2, 5));
        assert_eq!(s.d_sy[0], m(2, 3, &[(0, 0), (1, 1)]));
        assert_eq!(s.c_sy[1], m(2, 5, &[(1, 2)]));
        assert_eq!(s.d_sy[1], m(2, 1, &[(0, 0)]));
        assert_eq!(s.delivered[1][1], Delivered { subsystem: 2, row: 0, sampled_unit: 0, delay: 1, lost: false });
    }

    /// (6.5): the sample of tank 1 at unit 1 is lost.
    #[test]
    fn diss_eq_6_5_loss_scheduler() {
        let losses = vec![LossSpec { subsystem: 0, unit: 1, row: None }];
        let literal = SchedulerSpec { losses: losses.clone(), loss_form: LossForm::ZeroRow, ..Default::default() };
        let s = SchedulerModel::build(&three_tank_schedule(), &[1, 1, 1], 2, &literal).unwrap();
        assert_eq!(s.d_sy[1], DMatrix::zeros(1, 1));
        let empty = SchedulerSpec { losses, ..Default::default() };
        let s = SchedulerModel::build(&three_tank_schedule(), &[1, 1, 1], 2, &empty).unwrap();
        assert_eq!(s.d_sy[1].shape(), (0, 1));
        assert_eq!(s.c_sy[1].shape(), (0, 5));
    }

    /// Remark 3 with tau > 1: A_s holds the sample until it is read; the minimal layout
    /// keeps just that one hold row and the channel row it passes through.
    #[test]
    fn long_delay_uses_a_s_and_minimal_layout_prunes() {
        let spec = SchedulerSpec {
            delays: vec![DelaySpec { subsystem: 2, unit: 0, row: None, tau: 3 }],
            layout: SchedulerLayout::Minimal,
            ..Default::default()
        };
        let s = SchedulerModel::build(&three_tank_schedule(), &[1, 1, 1], 2, &spec).unwrap();
        assert_eq!(s.n_s, 2);
        // Unit 0 stores y3 in its channel row (row 0 after pruning); unit 1 moves it to the
        // hold row; unit 2 keeps it; unit 3 reads it.
        assert_eq!(s.b_sy[0], m(2, 3, &[(0, 2)]));
        assert_eq!(s.a_s[1], m(2, 2, &[(1, 0)]));
        assert_eq!(s.a_s[2], m(2, 2, &[(1, 1)]));
        assert_eq!(s.c_sy[3], m(2, 2, &[(1, 1)]));
        assert_eq!(s.delivered[3][1].delay, 3);
    }

    #[test]
    fn bad_entries_name_their_field() {
        let sched = three_tank_schedule();
        let spec = SchedulerSpec { losses: vec![LossSpec { subsystem: 2, unit: 1, row: None }], ..Default::default() };
        let err = SchedulerModel::build(&sched, &[1, 1, 1], 2, &spec).unwrap_err();
        assert_eq!(err.field(), "schedule.scheduler.losses[0]");
        assert!(err.to_string().contains("not sampled at unit 1"), "{err}");
        let spec = SchedulerSpec {
            delays: vec![DelaySpec { subsystem: 0, unit: 1, row: None, tau: 1 }],
            losses: vec![LossSpec { subsystem: 0, unit: 1, row: None }],
            ..Default::default()
        };
        let err = SchedulerModel::build(&sched, &[1, 1, 1], 2, &spec).unwrap_err();
        assert!(err.to_string().contains("already delayed or lost"), "{err}");
        let spec = SchedulerSpec {
            delays: vec![DelaySpec { subsystem: 0, unit: 1, row: None, tau: 9 }],
            ..Default::default()
        };
        assert!(SchedulerModel::build(&sched, &[1, 1, 1], 2, &spec).is_err());
    }
}
