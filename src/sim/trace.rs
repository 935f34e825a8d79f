//! The trace of a closed-loop run: one [`TraceRow`] per estimator step, what the
//! summary, `trace.csv` and the plots are made of (DESIGN.md section 6).
//!
//! A trace keeps its rows in memory, or, for runs meant to last days (the supervisor
//! node, long simulations), in a spill file of fixed-width binary rows beside the
//! outputs: the process then holds the trace's totals and its last row only, and every
//! reader streams the rows back ([`Trace::rows`]).

use super::scenario::Scenario;
use crate::estimate::krein::Violation;
use crate::plant::FaultEntry;
use crate::sim::network::NetworkStats;
use std::cell::RefCell;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::os::unix::fs::FileExt;
use std::path::Path;

/// An estimate beyond this magnitude (m, m^3/s or m/s) has diverged: a hundred times the
/// largest fault a scenario may state ([`crate::params::limits::SENSOR_FAULT`]).
pub const DIVERGED: f64 = 1e3;

/// Whether an estimate has diverged: non-finite, or beyond [`DIVERGED`].
pub fn diverged(estimate: f64) -> bool {
    !estimate.is_finite() || estimate.abs() > DIVERGED
}

/// Whether a fresh one of `estimates` (per channel, with its `fresh` flag) has
/// [`diverged`].
pub fn any_diverged(estimates: &[f64], fresh: &[bool]) -> bool {
    estimates.iter().zip(fresh).any(|(v, fresh)| *fresh && diverged(*v))
}

/// One row of a [`Trace`]: what the loop held at one estimator step.
#[derive(Debug, Clone, PartialEq)]
pub struct TraceRow {
    /// Time of the step (s).
    pub t: f64,
    /// Period `k`.
    pub k: u64,
    /// Unit `j`.
    pub j: usize,
    /// True (or, in the node suite, last received) levels (m, per tank).
    pub levels: Vec<f64>,
    /// Pump flows in force (m^3/s, per pump).
    pub flows: Vec<f64>,
    /// Injected fault per channel, physical units.
    pub f_true: Vec<f64>,
    /// Fault estimate per channel, physical units (last value where not fresh).
    pub f_hat: Vec<f64>,
    /// Which channels were estimated at the step.
    pub fresh: Vec<bool>,
}

/// Where the rows are.
#[derive(Debug)]
enum Rows {
    Memory(Vec<TraceRow>),
    Spill(Spill),
}

/// Rows as fixed-width records in an unlinked file: `t, k, j`, the levels, flows, true
/// and estimated faults as little-endian `f64`/`u64`, then one byte per fresh flag.
#[derive(Debug)]
struct Spill {
    /// Written by [`Trace::push`], flushed by each reader.
    file: RefCell<BufWriter<File>>,
    /// Levels, flows and channels per row, fixed by the first row.
    widths: Option<(usize, usize, usize)>,
}

impl Spill {
    fn record_len((n, p, c): (usize, usize, usize)) -> usize {
        8 * (3 + n + p + 2 * c) + c
    }

    fn encode(row: &TraceRow, out: &mut Vec<u8>) {
        out.clear();
        out.extend(row.t.to_le_bytes());
        out.extend(row.k.to_le_bytes());
        out.extend((row.j as u64).to_le_bytes());
        for v in row.levels.iter().chain(&row.flows).chain(&row.f_true).chain(&row.f_hat) {
            out.extend(v.to_le_bytes());
        }
        out.extend(row.fresh.iter().map(|&f| u8::from(f)));
    }

    fn decode(bytes: &[u8], (n, p, c): (usize, usize, usize)) -> TraceRow {
        let word = |i: usize| <[u8; 8]>::try_from(&bytes[8 * i..8 * i + 8]).expect("8 bytes");
        let f = |i: usize| f64::from_le_bytes(word(i));
        let list = |from: usize, len: usize| (from..from + len).map(f).collect::<Vec<f64>>();
        TraceRow {
            t: f(0),
            k: u64::from_le_bytes(word(1)),
            j: u64::from_le_bytes(word(2)) as usize,
            levels: list(3, n),
            flows: list(3 + n, p),
            f_true: list(3 + n + p, c),
            f_hat: list(3 + n + p + c, c),
            fresh: bytes[8 * (3 + n + p + 2 * c)..].iter().map(|&b| b != 0).collect(),
        }
    }
}

/// What a run records, one row per estimator step, with the run's totals.
#[derive(Debug)]
pub struct Trace {
    /// Estimator fault channels.
    pub channels: Vec<String>,
    /// Where each channel enters the plant (its units: m for a sensor, m^3/s for a pump).
    pub entries: Vec<FaultEntry>,
    /// Period length (s).
    pub t_period: f64,
    /// Steps that violated (4.26).
    pub violations: u64,
    /// The first violation.
    pub first_violation: Option<Violation>,
    /// The largest `γ` a step had to use.
    pub max_gamma_used: f64,
    /// What the network did.
    pub network: NetworkStats,
    /// How often the MCU re-linearised its model (`None`: it does not).
    pub relinearisations: Option<u64>,
    /// The first step (time, s) at which a fresh estimate [`diverged`].
    pub diverged_at: Option<f64>,
    rows: Rows,
    len: usize,
    last: Option<TraceRow>,
    /// The first I/O error of the spill file (kind and message), reported by
    /// [`Trace::check`] to every caller.
    error: RefCell<Option<(std::io::ErrorKind, String)>>,
}

impl Trace {
    /// An empty trace of `channels` entering the plant at `entries`, rows in memory.
    pub fn new(channels: Vec<String>, entries: Vec<FaultEntry>, t_period: f64) -> Self {
        Trace {
            channels,
            entries,
            t_period,
            violations: 0,
            first_violation: None,
            max_gamma_used: 0.0,
            network: NetworkStats::default(),
            relinearisations: None,
            diverged_at: None,
            rows: Rows::Memory(Vec::new()),
            len: 0,
            last: None,
            error: RefCell::new(None),
        }
    }

    /// An empty trace of scenario `s`'s estimator channels, rows in memory.
    pub fn of(s: &Scenario) -> Self {
        let plant = &s.model.plant;
        let empty = Trace::new(plant.fault_channels(), plant.fault_entries(), s.model.schedule.t_period);
        Trace { max_gamma_used: s.gamma(), ..empty }
    }

    /// As [`Trace::of`], with the rows in an unlinked spill file in `dir` (the run's
    /// output directory: a temporary directory may be memory).
    ///
    /// # Errors
    /// The spill file cannot be created.
    pub fn spilled(s: &Scenario, dir: &Path) -> std::io::Result<Self> {
        let file = tempfile::tempfile_in(dir)?;
        let file = RefCell::new(BufWriter::new(file));
        Ok(Trace { rows: Rows::Spill(Spill { file, widths: None }), ..Trace::of(s) })
    }

    /// Rows so far.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the trace has no row.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The last row.
    pub fn last(&self) -> Option<&TraceRow> {
        self.last.as_ref()
    }

    /// Appends a row, noting the first fresh estimate that [`diverged`].
    ///
    /// # Panics
    /// A spilled trace's rows must all have the first row's widths.
    pub fn push(&mut self, row: TraceRow) {
        if self.diverged_at.is_none() && any_diverged(&row.f_hat, &row.fresh) {
            self.diverged_at = Some(row.t);
        }
        match &mut self.rows {
            Rows::Memory(rows) => rows.push(row.clone()),
            Rows::Spill(spill) => {
                let widths = (row.levels.len(), row.flows.len(), row.f_hat.len());
                assert_eq!(*spill.widths.get_or_insert(widths), widths, "a trace's rows have one width");
                assert_eq!((row.f_true.len(), row.fresh.len()), (widths.2, widths.2), "one entry per channel");
                let mut bytes = Vec::with_capacity(Spill::record_len(widths));
                Spill::encode(&row, &mut bytes);
                if let Err(e) = spill.file.get_mut().write_all(&bytes) {
                    self.fail(&e);
                }
            }
        }
        self.len += 1;
        self.last = Some(row);
    }

    /// Every row in order (from the spill file: streamed back; an I/O error ends the
    /// rows early and is kept for [`Trace::check`]).
    pub fn rows(&self) -> Box<dyn Iterator<Item = TraceRow> + '_> {
        match &self.rows {
            Rows::Memory(rows) => Box::new(rows.iter().cloned()),
            Rows::Spill(spill) => {
                let Some(widths) = spill.widths else { return Box::new(std::iter::empty()) };
                let reader = {
                    let mut file = spill.file.borrow_mut();
                    file.flush().and_then(|()| file.get_ref().try_clone())
                };
                let file = match reader {
                    Ok(f) => f,
                    Err(e) => {
                        self.fail(&e);
                        return Box::new(std::iter::empty());
                    }
                };
                let len = Spill::record_len(widths);
                let per_read = (1 << 16) / len + 1;
                let mut buf = Vec::new();
                let mut at = 0usize;
                Box::new((0..self.len).map_while(move |i| {
                    if i % per_read == 0 {
                        buf.resize(per_read.min(self.len - i) * len, 0);
                        // Positioned reads: the writer's offset stays at the end.
                        if let Err(e) = file.read_exact_at(&mut buf, (i * len) as u64) {
                            self.fail(&e);
                            return None;
                        }
                        at = 0;
                    }
                    let row = Spill::decode(&buf[at..at + len], widths);
                    at += len;
                    Some(row)
                }))
            }
        }
    }

    /// Changes every row with `change` (the supervisor's injected ground truth, known at
    /// the end of a run); a spilled trace is rewritten in place, row by row.
    ///
    /// # Errors
    /// The spill file's I/O errors.
    pub fn change_rows(&mut self, mut change: impl FnMut(&mut TraceRow)) -> std::io::Result<()> {
        match &mut self.rows {
            Rows::Memory(rows) => rows.iter_mut().for_each(&mut change),
            Rows::Spill(spill) => {
                let Some(widths) = spill.widths else { return Ok(()) };
                let len = Spill::record_len(widths);
                let file = spill.file.get_mut();
                file.flush()?;
                let file = file.get_ref();
                let (mut record, mut bytes) = (vec![0; len], Vec::with_capacity(len));
                for i in 0..self.len {
                    let at = (i * len) as u64;
                    file.read_exact_at(&mut record, at)?;
                    let mut row = Spill::decode(&record, widths);
                    change(&mut row);
                    Spill::encode(&row, &mut bytes);
                    file.write_all_at(&bytes, at)?;
                }
            }
        }
        if let Some(last) = &mut self.last {
            change(last);
        }
        Ok(())
    }

    /// Keeps the first I/O error of the spill file.
    fn fail(&self, e: &std::io::Error) {
        self.error.borrow_mut().get_or_insert_with(|| (e.kind(), e.to_string()));
    }

    /// The first I/O error the spill file met, if any: a reader of [`Trace::rows`] that
    /// met one saw fewer rows than there are.
    ///
    /// # Errors
    /// That error (every call, not only the first).
    pub fn check(&self) -> std::io::Result<()> {
        match &*self.error.borrow() {
            Some((kind, message)) => Err(std::io::Error::new(*kind, format!("the trace's spill file: {message}"))),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize) -> TraceRow {
        TraceRow {
            t: i as f64 * 0.25,
            k: i as u64 / 4,
            j: i % 4,
            levels: vec![0.3 + i as f64, -0.0, f64::NAN],
            flows: vec![1e-5 * i as f64],
            f_true: vec![0.07, f64::INFINITY],
            f_hat: vec![1e-300, -2.5],
            fresh: vec![i.is_multiple_of(3), true],
        }
    }

    fn same(a: &TraceRow, b: &TraceRow) -> bool {
        let bits = |r: &TraceRow| -> Vec<u64> {
            [r.t]
                .iter()
                .chain(&r.levels)
                .chain(&r.flows)
                .chain(&r.f_true)
                .chain(&r.f_hat)
                .map(|v| v.to_bits())
                .collect()
        };
        bits(a) == bits(b) && (a.k, a.j, &a.fresh) == (b.k, b.j, &b.fresh)
    }

    /// A spilled trace gives back every row bit for bit (NaN, -0 and infinities
    /// included), across the reader's block boundary, as often as it is read, and a
    /// change of its rows rewrites them.
    #[test]
    fn spilled_rows_come_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/demo.yaml");
        let s = crate::params::load_scenario(&file, Default::default()).unwrap();
        let mut trace = Trace::spilled(&s, dir.path()).unwrap();
        let n = 3000; // 97-byte records: several 64 KiB blocks
        for i in 0..n {
            trace.push(row(i));
        }
        for _ in 0..2 {
            let back: Vec<TraceRow> = trace.rows().collect();
            assert_eq!(back.len(), n);
            assert!(back.iter().enumerate().all(|(i, r)| same(r, &row(i))));
        }
        trace.change_rows(|r| r.f_true[0] += 1.0).unwrap();
        assert!(trace.rows().enumerate().all(|(i, r)| r.f_true[0] == row(i).f_true[0] + 1.0));
        assert_eq!(trace.last().unwrap().f_true[0], 1.07);
        trace.check().unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0, "the spill file is unlinked");
    }

    /// Rows pushed after a read are read by the next one.
    #[test]
    fn rows_pushed_between_reads_are_read() {
        let dir = tempfile::tempdir().unwrap();
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/demo.yaml");
        let s = crate::params::load_scenario(&file, Default::default()).unwrap();
        let mut trace = Trace::spilled(&s, dir.path()).unwrap();
        trace.push(row(0));
        assert_eq!(trace.rows().count(), 1);
        trace.push(row(1));
        assert!(trace.rows().zip([row(0), row(1)]).all(|(a, b)| same(&a, &b)));
        assert_eq!(trace.rows().count(), 2);
        trace.check().unwrap();
    }
}
