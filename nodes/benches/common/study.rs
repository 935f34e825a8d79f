//! The frame the scale benches over DDS share (`chain.rs`, `suite.rs`): the chain lengths of
//! the study, the command-line flags they share ([`StudyArgs`]), and the two columns
//! (placements) of a table per N with their log-log slopes and plot.

use anyhow::Result;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The chain lengths of the scale study.
pub const SIZES: [usize; 6] = [3, 6, 12, 24, 48, 96];

/// The flags every scale bench takes besides `--slots` and `--limit`, whose meaning and
/// defaults are each bench's own.
#[derive(clap::Args)]
pub struct StudyArgs {
    /// The smallest chain length measured (of 3, 6, 12, 24, 48, 96).
    #[arg(long, value_name = "N", default_value_t = 3)]
    min_n: usize,
    /// The largest chain length measured.
    #[arg(long, value_name = "N", default_value_t = 96)]
    max_n: usize,
    /// Write the log-log plot of the time per slot to FILE (relative to the workspace root).
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    /// `cargo bench` passes `--bench`.
    #[arg(long, hide = true)]
    bench: bool,
}

/// What a scale bench runs.
pub struct Options {
    /// `--slots`: how long a run is (each bench says in what unit of its runs).
    pub slots: u64,
    /// `--min-n`, `--max-n`: the sizes of [`SIZES`] measured.
    pub min_n: usize,
    pub max_n: usize,
    /// `--limit` (s): how long a run may take before it ends its column.
    pub limit: Duration,
    /// `--plot FILE`: the log-log plot of the time per slot.
    pub plot: Option<PathBuf>,
}

impl Options {
    /// The bench's `--slots` (at least 1) and `--limit` (s) with the shared flags `args`.
    pub fn new(slots: u64, limit_s: u64, args: StudyArgs) -> Options {
        Options {
            slots: slots.max(1),
            min_n: args.min_n,
            max_n: args.max_n,
            limit: Duration::from_secs(limit_s),
            // cargo bench runs a bench in its package's directory: a relative path is the
            // workspace root's, as for the root package's benches.
            plot: args.plot.map(|p| Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(p)),
        }
    }

    /// The sizes of [`SIZES`] within `--min-n ..= --max-n`.
    pub fn sizes(&self) -> impl Iterator<Item = usize> + '_ {
        SIZES.into_iter().filter(|n| (self.min_n..=self.max_n).contains(n))
    }
}

/// Two placements measured at every size: a placement that fails at one size is not run at
/// the larger ones.
pub struct Placements {
    names: [&'static str; 2],
    live: [bool; 2],
    points: [Vec<(f64, f64)>; 2],
}

impl Placements {
    /// Placements called `names`, in the order of the table's columns.
    pub fn new(names: [&'static str; 2]) -> Self {
        Placements { names, live: [true; 2], points: [Vec::new(), Vec::new()] }
    }

    /// The four table cells of placement `m` at size `n`: those of `measure`, which gives
    /// the slots per second and the cells; `not measured` and why if it fails; `-` once an
    /// earlier size failed.
    pub fn cells(&mut self, m: usize, n: usize, measure: impl FnOnce() -> Result<(f64, String)>) -> String {
        if !self.live[m] {
            return ["-"; 4].join(" | ");
        }
        match measure() {
            Ok((slots_per_s, cells)) => {
                self.points[m].push((n as f64, 1.0 / slots_per_s));
                cells
            }
            Err(e) => {
                self.live[m] = false;
                format!("not measured: {} | - | - | -", format!("{e:#}").replace('|', "/"))
            }
        }
    }

    /// Prints each placement's log-log slope of the time per slot against N and, with
    /// `plot`, writes their plot titled `title`.
    pub fn finish(&self, title: &str, plot: Option<&Path>) -> Result<()> {
        for (name, points) in self.names.iter().zip(&self.points) {
            match wncs::report::plot::loglog_slope(points) {
                Some(s) => println!("time per slot against N, {name}: log-log slope {s:.2}"),
                None => println!("time per slot against N, {name}: fewer than two sizes measured"),
            }
        }
        if let Some(file) = plot {
            let series: Vec<(String, Vec<(f64, f64)>)> =
                self.names.iter().zip(&self.points).map(|(name, p)| (name.to_string(), p.clone())).collect();
            wncs::report::plot::write_loglog(file, title, ("N tanks", "s per slot"), &series)?;
            println!("wrote {}", file.display());
        }
        Ok(())
    }
}
