//! The frame the scale benches over DDS share (`chain.rs`, `suite.rs`): the chain lengths of
//! the study, their command-line flags, and the two columns (placements) of a table per N
//! with their log-log slopes and plot.

use anyhow::{bail, Context as _, Result};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The chain lengths of the scale study.
pub const SIZES: [usize; 6] = [3, 6, 12, 24, 48, 96];

/// The flags every scale bench takes.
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
    /// The command line's flags over the defaults `slots` and `limit`; a flag none of these
    /// knows goes to `own(flag, value)` (`value` reads the flag's value), which says
    /// whether it took it.
    pub fn parse(
        slots: u64,
        limit: Duration,
        mut own: impl FnMut(&str, &mut dyn FnMut() -> Result<u64>) -> Result<bool>,
    ) -> Result<Options> {
        let mut o = Options { slots, min_n: 3, max_n: 96, limit, plot: None };
        let mut args = std::env::args().skip(1);
        while let Some(a) = args.next() {
            let mut text = || args.next().with_context(|| format!("{a}: needs a value"));
            let mut count = || -> Result<u64> {
                let v = text()?;
                v.parse::<u64>().with_context(|| format!("{a}: `{v}` is not a count"))
            };
            match a.as_str() {
                "--slots" => o.slots = count()?.max(1),
                "--min-n" => o.min_n = count()? as usize,
                "--max-n" => o.max_n = count()? as usize,
                "--limit" => o.limit = Duration::from_secs(count()?),
                // cargo bench runs a bench in its package's directory: a relative path is
                // the workspace root's, as for the root package's benches.
                "--plot" => o.plot = Some(Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(text()?)),
                "--bench" => {} // cargo bench's
                other => {
                    if !own(other, &mut count)? {
                        bail!("unknown argument `{other}` (--slots, --min-n, --max-n, --limit, --plot)");
                    }
                }
            }
        }
        Ok(o)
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
