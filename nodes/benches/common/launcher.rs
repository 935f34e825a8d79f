//! `wncs-node launch` as the suite benches run and measure it (`suite.rs`, `security.rs`;
//! they include only this part of `common`, and [`netns`](super::netns)).

use anyhow::{bail, Context as _, Result};
use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use wncs_nodes::launch::die_with_parent;

/// The resident set (MB) of `root` and all its descendants, now.
fn tree_rss_mb(root: u32) -> f64 {
    let mut parent: HashMap<u32, u32> = HashMap::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Some(pid) = entry.file_name().to_str().and_then(|s| s.parse::<u32>().ok()) else { continue };
        // /proc/PID/stat: "pid (comm) state ppid ...", comm may hold spaces.
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else { continue };
        let ppid = stat.rsplit_once(')').and_then(|(_, rest)| rest.split_whitespace().nth(1)?.parse().ok());
        if let Some(ppid) = ppid {
            parent.insert(pid, ppid);
        }
    }
    let in_tree = |mut pid: u32| loop {
        if pid == root {
            return true;
        }
        match parent.get(&pid) {
            Some(&p) if p != 0 => pid = p,
            _ => return false,
        }
    };
    parent
        .keys()
        .filter(|&&pid| in_tree(pid))
        .filter_map(|pid| std::fs::read_to_string(format!("/proc/{pid}/status")).ok())
        .filter_map(|s| {
            s.lines().find_map(|l| l.strip_prefix("VmRSS:")?.split_whitespace().next()?.parse::<f64>().ok())
        })
        .sum::<f64>()
        / 1024.0
}

/// One measured run.
pub struct Run {
    /// The clock's slots per second.
    pub slots_per_s: f64,
    /// The clock's factor over real time.
    pub real_time: f64,
    /// The launcher's wall time from start to end (s), matching included.
    pub wall_s: f64,
    /// The peak RSS of the launcher's process tree (the sum over its processes, sampled
    /// every 100 ms).
    pub peak_rss_mb: f64,
}

/// The launcher on `launch` for `periods` periods with `flags`, stopped after `limit`: the
/// figures, and its stderr (its nodes' too) line by line.
///
/// # Errors
/// The launcher failed (its reasons, or the tail of its stderr if it gave none), did not
/// end within `limit`, or printed no clock figures.
pub fn run(launch: &Path, periods: u64, flags: &[&str], limit: Duration) -> Result<(Run, Vec<String>)> {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_wncs-node"));
    cmd.arg("launch").arg(launch).args(["--periods", &periods.to_string()]).args(flags);
    cmd.stdout(Stdio::null()).stderr(Stdio::piped());
    die_with_parent(&mut cmd);
    let t0 = Instant::now();
    let mut child = cmd.spawn().context("starting wncs-node launch")?;
    let stderr = child.stderr.take().context("the launcher's stderr")?;
    let log = std::thread::spawn(move || BufReader::new(stderr).lines().map_while(Result::ok).collect::<Vec<_>>());
    let mut peak: f64 = 0.0;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            bail!("not done in {} s", limit.as_secs());
        }
        peak = peak.max(tree_rss_mb(child.id()));
        std::thread::sleep(Duration::from_millis(100));
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let log = log.join().map_err(|_| anyhow::anyhow!("the log reader panicked"))?;
    if !status.success() {
        // The reasons, not the progress reports or the other nodes' "stopped".
        let mut said: Vec<&str> = log
            .iter()
            .filter(|l| l.contains("wncs-node:") && !l.ends_with("stopped") && !l.contains("node(s) failed"))
            .map(String::as_str)
            .collect();
        if said.is_empty() {
            said = log.iter().rev().take(5).rev().map(String::as_str).collect();
        }
        bail!("the launcher failed ({status}): {}", said.join(" / "));
    }
    // "[clock] 48000 slots in 0.5 s: 92056 slots/s, 92.1x real time"
    let line = log.iter().rfind(|l| l.starts_with("[clock]") && l.contains("slots/s")).context("no clock figures")?;
    let field = |after: &str, before: &str| -> Result<f64> {
        let rest = line.split_once(after).map(|(_, r)| r).context("clock line")?;
        rest.split_once(before).context("clock line")?.0.trim().parse().with_context(|| format!("clock line `{line}`"))
    };
    let run = Run {
        slots_per_s: field("s: ", "slots/s")?,
        real_time: field("slots/s, ", "x real time")?,
        wall_s,
        peak_rss_mb: peak,
    };
    Ok((run, log))
}
