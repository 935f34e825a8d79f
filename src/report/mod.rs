//! Reports: the JSON documents of the CLI contract (DESIGN.md section 6), the trace CSV
//! and the plots, and the partial results of a run that stopped early.

pub mod design;
pub mod model;
pub mod plot;
pub mod summary;

use crate::sim::scenario::Scenario;
use crate::sim::trace::Trace;
use nalgebra::{DMatrix, DVector};
use std::path::{Path, PathBuf};

/// The peak resident set (`VmHWM` of `/proc/<pid>/status`, `pid` a number or `self`) in
/// MB, NaN if unreadable: the memory column of the benches.
pub fn peak_rss_mb(pid: &str) -> f64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmHWM:"))
                .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
        })
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

/// A run's outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The plots could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
}

/// Writes `path` through a temporary file in the same directory and a rename, so a
/// reader never sees half a file and a failed run leaves the previous one intact.
fn write_atomically(
    path: &Path,
    write: impl FnOnce(&mut dyn std::io::Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let io = |source| WriteError::Io { path: path.to_path_buf(), source };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut file = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io)?);
    write(&mut file).map_err(io)?;
    std::io::Write::flush(&mut file).map_err(io)?;
    drop(file);
    std::fs::rename(&tmp, path).map_err(io)
}

/// Marks `dir/summary.json` as the result of a run in which node `node` failed:
/// `complete: false`, `failed_node` and `reason`, the rest as the supervisor wrote it (its
/// figures over the trace so far). Where the supervisor wrote no summary (it was the node
/// that died, or the run never began) the summary holds these three keys and a null
/// `last_period`. Returns whether the supervisor's summary was there.
///
/// # Errors
/// [`WriteError`] naming the file that could not be read or written.
pub fn mark_failed(dir: &Path, node: &str, reason: &str) -> Result<bool, WriteError> {
    let path = dir.join("summary.json");
    let io = |source| WriteError::Io { path: path.clone(), source };
    let written = match std::fs::read_to_string(&path) {
        Ok(text) => serde_json::from_str::<serde_json::Value>(&text).ok().filter(serde_json::Value::is_object),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(io(e)),
    };
    let found = written.is_some();
    let mut summary = written.unwrap_or_else(|| serde_json::json!({ "last_period": null }));
    summary["complete"] = false.into();
    summary["failed_node"] = node.into();
    summary["reason"] = reason.into();
    let json = serde_json::to_string_pretty(&summary).map_err(|e| io(e.into()))?;
    std::fs::create_dir_all(dir).map_err(io)?;
    write_atomically(&path, |w| writeln!(w, "{json}"))?;
    Ok(found)
}

/// The outputs of a run in `dir` (DESIGN.md section 6): `summary.json`, `trace.csv` and
/// the plots. Returns the summary and the files written. Used by `wncs simulate` and by
/// the supervisor node, so both paths report the same figures.
///
/// # Errors
/// [`WriteError`] naming the file that could not be written.
pub fn write_run(dir: &Path, s: &Scenario, trace: &Trace) -> Result<(summary::Summary, Vec<PathBuf>), WriteError> {
    let summary = summary::summarise(s, trace);
    let files = write_outputs(dir, &summary, trace)?;
    Ok((summary, files))
}

/// [`write_run`] with a summary the caller completed (the supervisor adds its scores).
///
/// # Errors
/// [`WriteError`] naming the file that could not be written.
pub fn write_outputs(dir: &Path, summary: &summary::Summary, trace: &Trace) -> Result<Vec<PathBuf>, WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Io { path: dir.to_path_buf(), source })?;
    // A summary computed from a trace whose rows could not all be read is not written.
    trace.check().map_err(|source| WriteError::Io { path: dir.join("summary.json"), source })?;
    let json = serde_json::to_string_pretty(&summary)
        .map_err(|e| WriteError::Io { path: dir.join("summary.json"), source: e.into() })?;
    let summary_path = dir.join("summary.json");
    write_atomically(&summary_path, |w| writeln!(w, "{json}"))?;
    let trace_path = dir.join("trace.csv");
    write_atomically(&trace_path, |w| summary::write_trace(trace, w))?;
    let mut files = vec![summary_path, trace_path];
    files.extend(plot::write_plots(trace, dir)?);
    Ok(files)
}

/// A matrix as row-major rows.
pub fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// A periodic matrix as an array over `j` of row-major matrices.
pub fn periodic(ms: &[DMatrix<f64>]) -> Vec<Vec<Vec<f64>>> {
    ms.iter().map(rows).collect()
}

/// A periodic vector as an array over `j`.
pub fn periodic_vec(vs: &[DVector<f64>]) -> Vec<Vec<f64>> {
    vs.iter().map(|v| v.iter().copied().collect()).collect()
}
