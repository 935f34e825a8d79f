//! What DDS Security costs the centralized suite (issue 22): the suite of
//! `launch_scripts/centralized.yaml` with and without `security: {keystore: ...}`, in one run.
//!
//! The bench creates a keystore and the suite's enclaves in a temporary directory with the
//! built `wncs-node security create-keystore` and `create-enclaves`, writes two launch
//! files of that scenario (centralized.yaml with its scenario made absolute; the second one
//! with the keystore added) and runs the launcher on each, one process per node and
//! `--intra-process` (a composed suite under security needs intra-process delivery; plain
//! `--composed` is refused): lockstep for `--periods` periods (slots/s and x real time, the
//! clock's figures; the launcher's wall time from start to end, which includes the
//! participants' authentication; the part of it outside the clock's run; the peak RSS of
//! the launcher's process tree), then realtime for about `--seconds` s (whole periods) with
//! `--out`, from whose `summary.json` it takes the supervisor's sensor-to-estimate latency
//! (p50, p99, max) and the estimates that missed their deadline. Printed: one table with
//! the plain and the secured figure side by side and their ratio, and the load average at
//! the start and the end. A secured run must print its participants' `[security] enclave`
//! lines, a plain one none. A run that fails, or does not end within `--limit` seconds (plus
//! the realtime length), is `failed` in the table, its error printed below it.
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench security [-- --periods 2000 --seconds 30 --limit 600]
//! cargo bench -p wncs_nodes --bench security -- --help
//! ```
//! (as root: it makes its own network namespace).

#[path = "common/launcher.rs"]
mod launcher;
#[path = "common/netns.rs"]
mod netns;

use anyhow::{bail, Context as _, Result};
use clap::Parser;
use launcher::{run, Run};
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use wncs_nodes::launch::{Launch, Overrides};

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_SECURITY_IN_NETNS";

/// The bench's command line.
#[derive(Parser)]
#[command(about = "The centralized suite with and without DDS Security, one process per node and intra-process, \
                   lockstep and realtime (as root: it makes its own network namespace)")]
struct Args {
    /// Periods of each lockstep run.
    #[arg(long, default_value_t = 2000)]
    periods: u64,
    /// Seconds of each realtime run, about (whole periods).
    #[arg(long, value_name = "SECONDS", default_value_t = 30)]
    seconds: u64,
    /// Seconds a run may take (beyond a realtime run's length) before it is stopped.
    #[arg(long, value_name = "SECONDS", default_value_t = 600)]
    limit: u64,
    /// `cargo bench` passes `--bench`.
    #[arg(long, hide = true)]
    bench: bool,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if std::env::var_os(IN_NETNS).is_none() {
        return netns::in_network_namespace("wncs-security", IN_NETNS);
    }
    measure(&args)
}

/// The one-line load average (`/proc/loadavg`).
fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg").map_or_else(|e| format!("({e})"), |s| s.trim().to_string())
}

/// `wncs-node ARGS`, which must succeed.
fn wncs_node(args: &[&std::ffi::OsStr]) -> Result<()> {
    let out = Command::new(env!("CARGO_BIN_EXE_wncs-node")).args(args).output().context("running wncs-node")?;
    if !out.status.success() {
        bail!("wncs-node {:?}: {}: {}", args, out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(())
}

/// Writes `centralized.yaml` into `dir` as `name`, its scenario made absolute, with `extra`
/// lines added to its `launch:` block; returns the file.
fn launch_file(centralized: &Path, dir: &Path, name: &str, extra: &str) -> Result<PathBuf> {
    let text = std::fs::read_to_string(centralized).with_context(|| format!("reading {}", centralized.display()))?;
    let base = centralized.parent().context("the launch file's directory")?;
    let mut found = false;
    let mut lines: Vec<String> = text
        .lines()
        .map(|l| match l.strip_prefix("  scenario:") {
            Some(rest) => {
                found = true;
                let rel = rest.split('#').next().unwrap_or("").trim();
                let abs = base.join(rel).canonicalize().with_context(|| format!("the scenario {rel}"))?;
                Ok(format!("  scenario: {}", abs.display()))
            }
            None => Ok(l.to_string()),
        })
        .collect::<Result<_>>()?;
    if !found {
        bail!("{}: no `  scenario:` line", centralized.display());
    }
    lines.extend(extra.lines().map(str::to_string));
    let file = dir.join(name);
    std::fs::write(&file, lines.join("\n") + "\n")?;
    Ok(file)
}

/// Checks that a run was secured (`secured`: its log holds the `[security] enclave` line
/// of every participant's enclave) or was not, from its log `log`.
fn check(log: &[String], secured: bool) -> Result<()> {
    let enclaves = log.iter().filter(|l| l.starts_with("[security] enclave")).count();
    match (secured, enclaves) {
        (true, 0) => bail!("no `[security] enclave` line: the run was not secured"),
        (false, n) if n > 0 => bail!("{n} `[security] enclave` lines in a plain run"),
        _ => Ok(()),
    }
}

/// A lockstep run of `periods` periods on `launch` with `flags`.
fn lockstep(launch: &Path, periods: u64, flags: &[&str], secured: bool, limit: Duration) -> Result<Run> {
    let flags: Vec<&str> = flags.iter().copied().chain(["--mode", "lockstep"]).collect();
    let (run, log) = run(launch, periods, &flags, limit)?;
    check(&log, secured)?;
    Ok(run)
}

/// What the supervisor's `summary.json` says of a realtime run's transport.
struct Realtime {
    /// Sensor to estimate p50, p99, max (us).
    latency_us: [f64; 3],
    samples: u64,
    estimates: u64,
    estimates_missed: u64,
}

/// A realtime run of `periods` periods on `launch` with `flags`, its outputs in `out`.
fn realtime(
    launch: &Path,
    periods: u64,
    flags: &[&str],
    secured: bool,
    out: &Path,
    limit: Duration,
) -> Result<Realtime> {
    let out_s = out.to_str().context("the output directory's path")?;
    let flags: Vec<&str> = flags.iter().copied().chain(["--mode", "realtime", "--out", out_s]).collect();
    let (_, log) = run(launch, periods, &flags, limit)?;
    check(&log, secured)?;
    let file = out.join("summary.json");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?)?;
    if summary["complete"] != true {
        bail!("{}: incomplete run ({})", file.display(), summary["reason"]);
    }
    let dds = &summary["dds"];
    let n = |key: &str| dds[key].as_u64().with_context(|| format!("{}: no dds.{key}", file.display()));
    let lat: Vec<f64> = dds["latency_us"].as_array().into_iter().flatten().filter_map(|v| v.as_f64()).collect();
    let latency_us: [f64; 3] = lat.try_into().map_err(|_| anyhow::anyhow!("{}: no dds.latency_us", file.display()))?;
    Ok(Realtime {
        latency_us,
        samples: n("latency_samples")?,
        estimates: n("estimates")?,
        estimates_missed: n("estimates_missed")?,
    })
}

/// The two runs (lockstep, realtime) of a placement with or without security.
struct Measured {
    lockstep: Result<Run>,
    realtime: Result<Realtime>,
}

/// A table row: `figure` of both settings and the ratio secured / plain (`ratio`: whether
/// one makes sense).
fn row<T>(
    placement: &str,
    figure: &str,
    m: &[Measured; 2],
    get: impl Fn(&Measured) -> Option<T>,
    show: impl Fn(&T) -> String,
    ratio: impl Fn(&T, &T) -> Option<f64>,
) -> String {
    let cells: Vec<Option<T>> = m.iter().map(&get).collect();
    let text = |c: &Option<T>| c.as_ref().map_or("failed (below)".to_string(), &show);
    let r = match (&cells[0], &cells[1]) {
        (Some(a), Some(b)) => ratio(a, b).map_or("-".to_string(), |r| format!("{r:.2}")),
        _ => "-".to_string(),
    };
    format!("| {placement} | {figure} | {} | {} | {r} |", text(&cells[0]), text(&cells[1]))
}

/// Figure `f` of a placement's lockstep run, if it ran.
fn lock(f: impl Fn(&Run) -> f64) -> impl Fn(&Measured) -> Option<f64> {
    move |x| x.lockstep.as_ref().ok().map(&f)
}

/// Figure `f` of a placement's realtime run, if it ran.
fn rt(f: impl Fn(&Realtime) -> f64) -> impl Fn(&Measured) -> Option<f64> {
    move |x| x.realtime.as_ref().ok().map(&f)
}

fn measure(a: &Args) -> Result<()> {
    let load_start = loadavg();
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").canonicalize()?;
    let centralized = root.join("launch_scripts/centralized.yaml");
    let dir = tempfile::Builder::new().prefix("wncs-security-bench").tempdir()?;
    let keystore = dir.path().join("keystore");
    let plain = launch_file(&centralized, dir.path(), "plain.yaml", "")?;
    let secured = launch_file(&centralized, dir.path(), "secured.yaml", "  security: {keystore: keystore}")?;
    let t0 = Instant::now();
    wncs_node(&["security".as_ref(), "create-keystore".as_ref(), keystore.as_os_str()])?;
    let t_keystore = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    wncs_node(&[
        "security".as_ref(),
        "create-enclaves".as_ref(),
        keystore.as_os_str(),
        "--launch".as_ref(),
        plain.as_os_str(),
    ])?;
    let t_enclaves = t0.elapsed().as_secs_f64();
    let enclaves = std::fs::read_dir(keystore.join("enclaves"))?.flatten().filter(|e| e.path().is_dir()).count();

    let suite = Launch::load(&plain, &Overrides::default())?.suite;
    let spp = suite.slots_per_period();
    let t_period = spp as f64 * suite.t_slot();
    let lockstep_periods = a.periods.max(2);
    let realtime_periods = ((a.seconds as f64 / t_period).round() as u64).max(2);
    let limit = Duration::from_secs(a.limit);
    let realtime_limit = limit + Duration::from_secs_f64(realtime_periods as f64 * t_period);
    println!(
        "DDS Security: the centralized suite ({}), plain and secured ({enclaves} enclaves: keystore {t_keystore:.2} s, \
         enclaves {t_enclaves:.2} s); lockstep {lockstep_periods} periods ({} slots), realtime {realtime_periods} \
         periods ({:.1} s)",
        centralized.display(),
        lockstep_periods * spp,
        realtime_periods as f64 * t_period
    );
    println!("load average at the start: {load_start}");

    let placements: [(&str, &[&str]); 2] =
        [("one process per node", &[]), ("`--intra-process` (composed)", &["--intra-process"])];
    let mut rows = Vec::new();
    let mut errors = Vec::new();
    for (p, (name, flags)) in placements.into_iter().enumerate() {
        // Plain and secured back to back, lockstep first, so that both see the same load.
        let lockstep: Vec<Result<Run>> = [&plain, &secured]
            .iter()
            .enumerate()
            .map(|(i, f)| lockstep(f, lockstep_periods, flags, i == 1, limit))
            .collect();
        let realtime: Vec<Result<Realtime>> = [&plain, &secured]
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let out = dir.path().join(format!("out-{p}-{i}"));
                realtime(f, realtime_periods, flags, i == 1, &out, realtime_limit)
            })
            .collect();
        let mut lockstep = lockstep.into_iter();
        let mut realtime = realtime.into_iter();
        let m: [Measured; 2] = std::array::from_fn(|_| Measured {
            lockstep: lockstep.next().expect("two lockstep runs"),
            realtime: realtime.next().expect("two realtime runs"),
        });
        for (setting, x) in ["plain", "secured"].iter().zip(&m) {
            if let Err(e) = &x.lockstep {
                errors.push(format!("{name}, {setting}, lockstep: {e:#}"));
            }
            if let Err(e) = &x.realtime {
                errors.push(format!("{name}, {setting}, realtime: {e:#}"));
            }
        }
        let slots = (lockstep_periods * spp) as f64;
        let ratio = |a: &f64, b: &f64| (*a > 0.0).then(|| b / a);
        rows.push(row(
            name,
            "lockstep slots/s (x real time)",
            &m,
            |x| x.lockstep.as_ref().ok().map(|r| (r.slots_per_s, r.real_time)),
            |(v, x)| format!("{v:.0} ({x:.1}x)"),
            |(a, _), (b, _)| ratio(a, b),
        ));
        rows.push(row(
            name,
            "lockstep wall s, launcher start to end",
            &m,
            lock(|r| r.wall_s),
            |v| format!("{v:.1}"),
            ratio,
        ));
        rows.push(row(
            name,
            "of which outside the clock's run s (start-up, authentication, matching, shutdown)",
            &m,
            lock(move |r| r.wall_s - slots / r.slots_per_s),
            |v| format!("{v:.1}"),
            ratio,
        ));
        rows.push(row(name, "lockstep peak RSS MB (sum)", &m, lock(|r| r.peak_rss_mb), |v| format!("{v:.0}"), ratio));
        for (i, q) in ["p50", "p99", "max"].into_iter().enumerate() {
            let figure = format!("realtime sensor to estimate {q} us");
            rows.push(row(name, &figure, &m, rt(move |r| r.latency_us[i]), |v| format!("{v:.0}"), ratio));
        }
        rows.push(row(
            name,
            "realtime estimates: missed their deadline / on time (latency samples)",
            &m,
            |x| x.realtime.as_ref().ok().map(|r| (r.estimates_missed, r.estimates, r.samples)),
            |(missed, got, samples)| format!("{missed} / {got} ({samples})"),
            |_, _| None,
        ));
    }
    println!("| placement | figure | plain | secured | secured / plain |");
    println!("| --- | --- | --- | --- | --- |");
    for r in &rows {
        println!("{r}");
    }
    for e in &errors {
        println!("failed: {e}");
    }
    println!("load average at the end: {}", loadavg());
    Ok(())
}
