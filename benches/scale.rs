//! Scale study (issue 8 item 2, issue 4's N-tank design bench): N-tank chains
//! ([`wncs::plant::chain`], sampling multiples 1, 2, 3 cycled along the chain, the default
//! flat TDMA schedule with 1 ms slots) for N = 3, 6, 12, 24, 48, 96. Per N:
//!
//! * build: plant, TDMA schedule, lifted model, scheduler model and integrated model
//!   (`Model::build`), median of repeated builds;
//! * central step: one `KreinFilter::step` of Algorithm 1 (`algorithm1_model` of the
//!   integrated model, gamma 10, Pi0 = I), median over many steps;
//! * CS step: `measure` + `broadcast` + `step` of the `StationObserver` of one rate-1 tank
//!   in the middle of the chain (shared residuals, sensor faults; every station runs, each
//!   receiving its chain neighbours' broadcasts), median over many units;
//! * design: `design()` on the fault buffer model (sensor faults, shared residuals by
//!   default), `method: structured` (block-diagonal `P(j)` by default) with gamma
//!   minimised, and the full `reformulated` form beside it up to `--full-max-n`, each in a
//!   child process with a wall-clock and an address-space limit; once a design exceeds
//!   either, larger N are skipped; per design: gamma, exact l2 gain, spectral radius,
//!   solves, the PSD cones clarabel solved (largest order and count), time and peak RSS;
//! * peak RSS: `VmHWM` of the child process that measured the N (the design's own child
//!   separately).
//!
//! Then the log-log slopes of each figure against N (the lifted state size is `11 N / 3`
//! for N a multiple of 3, so its slopes are the same) and against the integrated state
//! size (lifted + scheduler states).
//!
//! Last, a log-log plot of the four times against N (`--plot FILE`, default
//! `scale.png` in cargo's bench scratch directory).
//!
//! `cargo bench --bench scale -- [--max-n N] [--design-max-n N] [--full-max-n N]
//! [--structure block-diagonal|coupled] [--residuals shared|non-shared] [--design-gamma G]
//! [--design-timeout S] [--plot FILE]`; results in BENCHMARKS.md.

use anyhow::{bail, Context};
use clap::Parser;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::hint::black_box;
use std::process::{Command, ExitCode, Stdio};
use std::time::{Duration, Instant};
use wncs::estimate::design::{design, DesignSettings, FaultBufferModel, Gains, LyapunovStructure, Residuals};
use wncs::estimate::krein::{algorithm1_model, Horizon, KreinFilter, KreinSettings};
use wncs::estimate::lmi::LmiSettings;
use wncs::estimate::observer::{Broadcast, StationObserver};
use wncs::model::{Model, ModelSettings};
use wncs::plant::chain::TankChainParams;
use wncs::report::peak_rss_mb;
use wncs::report::plot::loglog_slope;

/// The chain lengths of the study.
const SIZES: [usize; 6] = [3, 6, 12, 24, 48, 96];

/// The fixed observer gains of the CS step: `L = 0.14`, `V = 0.34` on each new sample's
/// own residual (about the thesis's printed non-shared gains of (6.8)), zero elsewhere in
/// the shared pattern. A `StationObserver` reads the pattern, not the values, so the step's
/// cost is that of any design's gains.
const GAIN_L: f64 = 0.14;
const GAIN_V: f64 = 0.34;

#[derive(Parser, Debug)]
#[command(about = "Scale study of the N-tank chain: build, estimator steps, LMI design, memory")]
struct Args {
    /// Largest chain length measured (of 3, 6, 12, 24, 48, 96).
    #[arg(long, default_value_t = 96)]
    max_n: usize,
    /// Largest chain length whose LMI design is attempted (0: no design).
    #[arg(long, default_value_t = 96)]
    design_max_n: usize,
    /// Wall-clock limit of one design, seconds (also clarabel's time limit).
    #[arg(long, default_value_t = 600.0)]
    design_timeout: f64,
    /// Address-space limit of the design's process, GiB.
    #[arg(long, default_value_t = 8.0)]
    design_mem_gib: f64,
    /// Largest chain length whose full (`reformulated`) design runs beside the structured
    /// one (the price of the structure: the ratio of their gammas).
    #[arg(long, default_value_t = 6)]
    full_max_n: usize,
    /// The structure of P(j) of the structured design.
    #[arg(long, value_enum, default_value_t = StructureArg::BlockDiagonal)]
    structure: StructureArg,
    /// The residuals of the observer.
    #[arg(long, value_enum, default_value_t = ResidualsArg::Shared)]
    residuals: ResidualsArg,
    /// A fixed gamma (one solve) instead of gamma minimised.
    #[arg(long)]
    design_gamma: Option<f64>,
    /// The log-log plot of the times against N.
    #[arg(long, default_value = concat!(env!("CARGO_TARGET_TMPDIR"), "/scale.png"))]
    plot: std::path::PathBuf,
    /// Wall-clock budget of each timed loop, seconds.
    #[arg(long, default_value_t = 2.0)]
    budget: f64,
    /// Internal: measure this N in this process and print JSON.
    #[arg(long, hide = true)]
    child: Option<usize>,
    /// Internal: design for this N in this process and print JSON.
    #[arg(long, hide = true)]
    child_design: Option<usize>,
    /// Internal: the child designs the full form.
    #[arg(long, hide = true)]
    full: bool,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    bench: bool,
}

/// What the measuring child reports for one N.
#[derive(Debug, Serialize, Deserialize)]
struct Measured {
    n_tanks: usize,
    theta: usize,
    n_lifted: usize,
    n_integrated: usize,
    t_period_s: f64,
    build_ms: f64,
    builds: usize,
    central_step_us: f64,
    central_steps: usize,
    central_violations: usize,
    cs_step_us: f64,
    cs_steps: usize,
    cs_station: usize,
    fixed_gains_rho: f64,
    peak_rss_mb: f64,
}

/// The structure of P(j) of `--structure`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum StructureArg {
    BlockDiagonal,
    Coupled,
}

/// The residuals of `--residuals`.
#[derive(clap::ValueEnum, Clone, Copy, Debug)]
enum ResidualsArg {
    Shared,
    NonShared,
}

/// The command-line spelling of a value of `--structure` or `--residuals`.
fn value_name(v: impl clap::ValueEnum) -> String {
    v.to_possible_value().map_or_else(String::new, |p| p.get_name().to_string())
}

/// What the design child reports.
#[derive(Debug, Serialize, Deserialize)]
struct Designed {
    seconds: f64,
    /// `(gamma, exact l2 gain)` of a verified design.
    gamma: Option<(f64, f64)>,
    outcome: String,
    peak_rss_mb: f64,
}

/// The design column of one N.
#[derive(Debug)]
enum DesignRow {
    /// Finished within the limits (whatever the solver's answer).
    Done(Designed),
    /// Attempted and stopped by the wall-clock or the memory limit: why.
    Stopped(String),
    /// Not attempted: why.
    Skipped(String),
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("scale: {e:#}");
            ExitCode::from(1)
        }
    }
}

fn run() -> anyhow::Result<ExitCode> {
    let args = Args::parse();
    if !(args.budget.is_finite() && args.budget > 0.0) {
        bail!("--budget: must be > 0, got {}", args.budget);
    }
    if !(args.design_timeout.is_finite() && args.design_timeout > 0.0) {
        bail!("--design-timeout: must be > 0, got {}", args.design_timeout);
    }
    if !(args.design_mem_gib.is_finite() && args.design_mem_gib > 0.0) {
        bail!("--design-mem-gib: must be > 0, got {}", args.design_mem_gib);
    }
    if let Some(n) = args.child {
        println!("{}", serde_json::to_string(&measure(n, args.budget)?)?);
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(n) = args.child_design {
        limit_address_space(args.design_mem_gib)?;
        println!("{}", serde_json::to_string(&design_once(n, &args)?)?);
        return Ok(ExitCode::SUCCESS);
    }
    parent(&args)?;
    Ok(ExitCode::SUCCESS)
}

/// RLIMIT_AS of this process: an allocation beyond it fails (and the process aborts)
/// instead of exhausting the machine's memory.
fn limit_address_space(gib: f64) -> anyhow::Result<()> {
    let bytes = (gib * (1u64 << 30) as f64) as libc::rlim_t;
    let limit = libc::rlimit { rlim_cur: bytes, rlim_max: bytes };
    // SAFETY: setrlimit reads the struct we pass and changes only this process's limit.
    if unsafe { libc::setrlimit(libc::RLIMIT_AS, &limit) } != 0 {
        bail!("setrlimit(RLIMIT_AS): {}", std::io::Error::last_os_error());
    }
    Ok(())
}

fn chain_model(n: usize) -> anyhow::Result<Model> {
    let plant = TankChainParams::new(n).plant().with_context(|| format!("chain of {n} tanks"))?;
    Model::build(plant, &ModelSettings::default()).with_context(|| format!("schedule of {n} tanks"))
}

/// Median of `samples` (sorted in place).
fn median(samples: &mut [f64]) -> f64 {
    samples.sort_by(f64::total_cmp);
    let k = samples.len() / 2;
    if samples.len() % 2 == 1 {
        samples[k]
    } else {
        0.5 * (samples[k - 1] + samples[k])
    }
}

/// Most timed calls per loop (the samples' memory would show in the peak RSS of small N).
const MAX_CALLS: usize = 20_000;

/// Whether a timed loop goes on after `calls` calls: fewer than `min`, or time left of
/// `budget` seconds since `start` and fewer than [`MAX_CALLS`].
fn more(calls: usize, min: usize, start: Instant, budget: f64) -> bool {
    calls < min || (calls < MAX_CALLS && start.elapsed().as_secs_f64() < budget)
}

/// Times `f` repeatedly (each call separately) until `budget` seconds have passed and at
/// least `min` calls were made; returns the per-call times in seconds.
fn time_calls(budget: f64, min: usize, mut f: impl FnMut()) -> Vec<f64> {
    let start = Instant::now();
    let mut out = Vec::new();
    while more(out.len(), min, start, budget) {
        let t = Instant::now();
        f();
        out.push(t.elapsed().as_secs_f64());
    }
    out
}

/// The fixed gains ([`GAIN_L`], [`GAIN_V`]) on the own residual of every new sample.
fn fixed_gains(fault: &FaultBufferModel) -> anyhow::Result<Gains> {
    let theta = fault.theta();
    let (mut l, mut v) = (Vec::new(), Vec::new());
    for j in 0..theta {
        let jn = (j + 1) % theta;
        for e in fault.layout[jn].iter().filter(|e| e.unit == jn && !e.previous_period) {
            let own = fault.layout[j].iter().rposition(|c| c.subsystem == e.subsystem).context("own sample")?;
            l.push((j, e.subsystem, own, GAIN_L));
            v.push((j, e.subsystem, own, GAIN_V));
        }
    }
    Ok(fault.gains_from_entries(&l, &v)?)
}

/// One N: build, central step, CS step (the child process's work).
fn measure(n: usize, budget: f64) -> anyhow::Result<Measured> {
    let mut model = chain_model(n)?;
    let builds = time_calls(budget, 3, || model = black_box(chain_model(n).expect("built once above")));
    let build_ms = median(&mut builds.clone()) * 1e3;

    // Algorithm 1 on the integrated model.
    let km = algorithm1_model(&model.integrated);
    let nbar = km.steps[0].a.nrows();
    let ys: Vec<Vec<Option<f64>>> = km.steps.iter().map(|s| vec![Some(0.0); s.h.nrows()]).collect();
    let u = DVector::zeros(km.steps[0].b.ncols());
    let settings = KreinSettings {
        gamma: 10.0,
        pi0: DMatrix::identity(nbar, nbar),
        z0: DVector::zeros(nbar),
        horizon: Horizon::Continuous,
    };
    let theta = km.steps.len();
    let mut filter = KreinFilter::new(km, settings);
    let (mut j, mut violations) = (0, 0);
    let mut central = time_calls(budget, 3 * theta, || {
        let out = filter.step(black_box(&ys[j]), &u);
        violations += out.violations.len();
        j = (j + 1) % theta;
    });

    // The decentralized observers, shared residuals.
    let fault = FaultBufferModel::build(&model, Residuals::Shared)?;
    let gains = fixed_gains(&fault)?;
    let rho = fault.error_system(&gains)?.spectral_radius();
    let x0 = DVector::zeros(model.lifted.n());
    let f0 = DVector::zeros(fault.af[0].ncols());
    let mut stations = (0..n)
        .map(|i| {
            let prev = fault.layout[0].iter().filter(|e| e.subsystem == i && e.previous_period).count();
            let y_prev = vec![DVector::zeros(1); prev];
            StationObserver::new(&model, &fault, &gains, i, &x0, &f0, &y_prev)
        })
        .collect::<Result<Vec<_>, _>>()?;
    // A tank of multiple 1 (it samples at every unit) near the middle of the chain.
    let cs = 3 * ((n / 2) / 3);
    let y = DVector::zeros(1);
    let mut cs_times = Vec::new();
    let start = Instant::now();
    while more(cs_times.len(), 3 * theta, start, budget) {
        let mut timed = Duration::ZERO;
        let mut sent = Vec::with_capacity(n);
        for (i, st) in stations.iter_mut().enumerate() {
            let t = Instant::now();
            if st.samples_now() {
                st.measure(Some(&y));
            }
            sent.push(st.broadcast());
            if i == cs {
                timed += t.elapsed();
            }
        }
        for (i, st) in stations.iter_mut().enumerate() {
            let received: Vec<Broadcast> = [i.checked_sub(1), Some(i + 1)]
                .into_iter()
                .flatten()
                .filter_map(|l| sent.get(l))
                .flatten()
                .cloned()
                .collect();
            let t = Instant::now();
            black_box(st.step(&u, &received));
            if i == cs {
                timed += t.elapsed();
            }
        }
        cs_times.push(timed.as_secs_f64());
    }

    Ok(Measured {
        n_tanks: n,
        theta,
        n_lifted: model.lifted.n(),
        n_integrated: nbar,
        t_period_s: model.schedule.t_period,
        build_ms,
        builds: builds.len(),
        central_step_us: median(&mut central) * 1e6,
        central_steps: central.len(),
        central_violations: violations,
        cs_step_us: median(&mut cs_times.clone()) * 1e6,
        cs_steps: cs_times.len(),
        cs_station: cs,
        fixed_gains_rho: rho,
        peak_rss_mb: peak_rss_mb("self"),
    })
}

/// One design for N (the design child's work): structured, or full with `--full`.
fn design_once(n: usize, args: &Args) -> anyhow::Result<Designed> {
    let model = chain_model(n)?;
    let residuals = match args.residuals {
        ResidualsArg::Shared => Residuals::Shared,
        ResidualsArg::NonShared => Residuals::NonShared,
    };
    let fault = FaultBufferModel::build(&model, residuals)?;
    let structure = match (args.full, args.structure) {
        (true, _) => LyapunovStructure::Full,
        (false, StructureArg::BlockDiagonal) => LyapunovStructure::BlockDiagonal,
        (false, StructureArg::Coupled) => LyapunovStructure::Coupled,
    };
    let settings = DesignSettings {
        gamma: args.design_gamma,
        structure,
        // clarabel picks its threads (as when BENCHMARKS.md's figures were measured): the
        // three-tank's one thread is measured on KKT systems far smaller than these.
        lmi: LmiSettings { time_limit: args.design_timeout, threads: 0, ..DesignSettings::default().lmi },
        ..Default::default()
    };
    let start = Instant::now();
    let result = design(&fault, &settings);
    let seconds = start.elapsed().as_secs_f64();
    let (gamma, outcome) = match result {
        Ok(d) => {
            let cones = &d.report.cones;
            let outcome = format!(
                "{}: gamma {:.4e} ({}, {} solves), l2 gain {:.4e}, rho {:.6}; the gains' solve {} iterations, \
                 clarabel {:.1} s of {:.1} s, {} PSD cones of order <= {}",
                structure.method(),
                d.gamma,
                d.search,
                d.solves(),
                d.verification.l2_gain,
                d.verification.spectral_radius,
                d.report.iterations,
                d.report.solve_time,
                d.report.total_time,
                cones.len(),
                cones.first().copied().unwrap_or(0)
            );
            (Some((d.gamma, d.verification.l2_gain)), outcome)
        }
        Err(e) => (None, format!("{}: error: {e}", structure.method())),
    };
    Ok(Designed { seconds, gamma, outcome, peak_rss_mb: peak_rss_mb("self") })
}

/// Runs this binary with `flag n`; kills it after `timeout` (returning `Err(reason)`).
fn child<T: serde::de::DeserializeOwned>(
    flag: &str,
    n: usize,
    args: &Args,
    (timeout, full): (Option<f64>, bool),
) -> anyhow::Result<Result<T, String>> {
    let exe = std::env::current_exe()?;
    let mut cmd = Command::new(exe);
    cmd.arg(flag).arg(n.to_string()).arg("--budget").arg(args.budget.to_string());
    for (name, value) in [
        ("--design-timeout", args.design_timeout.to_string()),
        ("--design-mem-gib", args.design_mem_gib.to_string()),
        ("--structure", value_name(args.structure)),
        ("--residuals", value_name(args.residuals)),
    ] {
        cmd.arg(name).arg(value);
    }
    if let Some(g) = args.design_gamma {
        cmd.arg("--design-gamma").arg(g.to_string());
    }
    if full {
        cmd.arg("--full");
    }
    let mut proc = cmd.env("RUST_BACKTRACE", "0").stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
    let pid = proc.id().to_string();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = proc.try_wait()? {
            break status;
        }
        if timeout.is_some_and(|t| start.elapsed().as_secs_f64() > t) {
            let rss = peak_rss_mb(&pid);
            proc.kill()?;
            proc.wait()?;
            return Ok(Err(format!("killed after {:.0} s (peak RSS {rss:.0} MB)", start.elapsed().as_secs_f64())));
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let out = proc.wait_with_output()?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !status.success() {
        let why = match stderr.lines().find(|l| l.starts_with("memory allocation")) {
            Some(oom) => format!("{oom} (address-space limit {} GiB)", args.design_mem_gib),
            None => stderr.lines().rev().find(|l| !l.trim().is_empty()).unwrap_or("").trim().to_string(),
        };
        return Ok(Err(format!("child failed ({status}) after {:.0} s: {why}", start.elapsed().as_secs_f64())));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().last().context("the child printed nothing")?;
    Ok(Ok(serde_json::from_str(line).with_context(|| format!("child output `{line}`"))?))
}

/// One design child (structured, or full with `full`) within `--design-timeout`: the
/// design, or why it stopped.
fn design_child(n: usize, args: &Args, full: bool) -> anyhow::Result<Result<Designed, String>> {
    let what = if full { "full design" } else { "design" };
    let result = match child::<Designed>("--child-design", n, args, (Some(args.design_timeout + 60.0), full))? {
        Ok(d) if d.seconds <= args.design_timeout => Ok(d),
        Ok(d) => Err(format!("{:.0} s, over --design-timeout: {}", d.seconds, d.outcome)),
        Err(reason) => Err(reason),
    };
    match &result {
        Ok(d) => eprintln!("N = {n}: {what} {:.1} s, {:.0} MB: {}", d.seconds, d.peak_rss_mb, d.outcome),
        Err(why) => eprintln!("N = {n}: {what} stopped: {why}"),
    }
    Ok(result)
}

fn fmt_slope(s: Option<f64>) -> String {
    s.map_or("-".into(), |s| format!("{s:.2}"))
}

fn parent(args: &Args) -> anyhow::Result<()> {
    let start = Instant::now();
    let sizes: Vec<usize> = SIZES.iter().copied().filter(|&n| n <= args.max_n).collect();
    if sizes.is_empty() {
        bail!("--max-n: {} is below the smallest chain ({})", args.max_n, SIZES[0]);
    }
    let mut rows: Vec<(Measured, DesignRow)> = Vec::new();
    let mut fulls: Vec<Option<Designed>> = Vec::new();
    let mut stopped: Option<String> = None;
    for &n in &sizes {
        let m = match child::<Measured>("--child", n, args, (None, false))? {
            Ok(m) => m,
            Err(reason) => bail!("N = {n}: {reason}"),
        };
        eprintln!("N = {n}: measured in {:.0} s so far", start.elapsed().as_secs_f64());
        let d = if n > args.design_max_n {
            DesignRow::Skipped("--design-max-n".into())
        } else if let Some(why) = &stopped {
            DesignRow::Skipped(why.clone())
        } else {
            match design_child(n, args, false)? {
                Ok(d) => DesignRow::Done(d),
                Err(why) => {
                    stopped = Some(format!("stopped at N = {n}"));
                    DesignRow::Stopped(why)
                }
            }
        };
        let full = match (&d, n <= args.full_max_n) {
            (DesignRow::Done(_), true) => design_child(n, args, true)?.ok(),
            _ => None,
        };
        if let (DesignRow::Done(Designed { gamma: Some((g, _)), .. }), Some(Designed { gamma: Some((f, _)), .. })) =
            (&d, &full)
        {
            eprintln!("N = {n}: price of the structure: gamma ratio {:.6}", g / f);
        }
        fulls.push(full);
        rows.push((m, d));
    }
    print_table(&rows, &fulls);
    plot(&rows, &args.plot)?;
    println!("\ntotal run time {:.0} s", start.elapsed().as_secs_f64());
    Ok(())
}

/// The log-log plot of build, central step, CS step and design times (seconds) against N.
fn plot(rows: &[(Measured, DesignRow)], file: &std::path::Path) -> anyhow::Result<()> {
    let series = |name: &str, value: &dyn Fn(&Measured, &DesignRow) -> Option<f64>| {
        (name.to_string(), rows.iter().filter_map(|(m, d)| Some((m.n_tanks as f64, value(m, d)?))).collect())
    };
    let all = [
        series("build (schedule + lifted + integrated model)", &|m, _| Some(m.build_ms * 1e-3)),
        series("central step (Algorithm 1)", &|m, _| Some(m.central_step_us * 1e-6)),
        series("CS step (one station observer)", &|m, _| Some(m.cs_step_us * 1e-6)),
        series("LMI design (structured, gamma minimised)", &|_, d| match d {
            DesignRow::Done(d) => Some(d.seconds),
            DesignRow::Stopped(_) | DesignRow::Skipped(_) => None,
        }),
    ];
    let title = "N-tank chains: time against chain length (log-log)";
    wncs::report::plot::write_loglog(file, title, ("N (tanks)", "time (s)"), &all)
        .with_context(|| format!("--plot {}", file.display()))?;
    println!("\nwrote {}", file.display());
    Ok(())
}

fn print_table(rows: &[(Measured, DesignRow)], fulls: &[Option<Designed>]) {
    println!(
        "| N | n lifted | n integrated | theta | T_period s | build ms | central step us | CS step us | design s | peak RSS MB | design RSS MB |"
    );
    println!("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | --- | ---: | ---: |");
    for (m, d) in rows {
        let (design, design_rss) = match d {
            DesignRow::Done(d) => (format!("{:.2}", d.seconds), format!("{:.0}", d.peak_rss_mb)),
            DesignRow::Stopped(_) => ("stopped (below)".into(), "-".into()),
            DesignRow::Skipped(why) => (format!("skipped ({why})"), "-".into()),
        };
        println!(
            "| {} | {} | {} | {} | {:.3} | {:.3} | {:.1} | {:.2} | {design} | {:.0} | {design_rss} |",
            m.n_tanks,
            m.n_lifted,
            m.n_integrated,
            m.theta,
            m.t_period_s,
            m.build_ms,
            m.central_step_us,
            m.cs_step_us,
            m.peak_rss_mb
        );
    }
    println!("\nsamples per row (builds / central steps / CS steps), CS station, violations of (4.26), rho(Phi_e) of the fixed gains:");
    for (m, _) in rows {
        println!(
            "  N = {}: {} / {} / {}, tank{}, {} violations, rho {:.8}",
            m.n_tanks,
            m.builds,
            m.central_steps,
            m.cs_steps,
            m.cs_station + 1,
            m.central_violations,
            m.fixed_gains_rho
        );
    }
    for ((m, d), full) in rows.iter().zip(fulls) {
        match d {
            DesignRow::Done(d) => println!("  design N = {}: {}", m.n_tanks, d.outcome),
            DesignRow::Stopped(why) => println!("  design N = {}: stopped: {why}", m.n_tanks),
            DesignRow::Skipped(_) => {}
        }
        if let Some(f) = full {
            println!("  full design N = {}: {} ({:.1} s, {:.0} MB)", m.n_tanks, f.outcome, f.seconds, f.peak_rss_mb);
        }
    }
    // Per figure, the points (N, n integrated, value) of the rows that have it.
    let series = |value: &dyn Fn(&Measured, &DesignRow) -> Option<f64>| -> Vec<(f64, f64, f64)> {
        rows.iter().filter_map(|(m, d)| Some((m.n_tanks as f64, m.n_integrated as f64, value(m, d)?))).collect()
    };
    let design_s = |_: &Measured, d: &DesignRow| match d {
        DesignRow::Done(d) => Some(d.seconds),
        DesignRow::Stopped(_) | DesignRow::Skipped(_) => None,
    };
    println!("\nlog-log slopes, all points (last two points): vs N (= vs n lifted, n = 11 N / 3) | vs n integrated");
    let metrics = [
        ("build", series(&|m, _| Some(m.build_ms))),
        ("central step", series(&|m, _| Some(m.central_step_us))),
        ("CS step", series(&|m, _| Some(m.cs_step_us))),
        ("design", series(&design_s)),
        ("peak RSS", series(&|m, _| Some(m.peak_rss_mb))),
    ];
    for (name, pts) in metrics {
        let vs_n: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.2)).collect();
        let vs_state: Vec<(f64, f64)> = pts.iter().map(|p| (p.1, p.2)).collect();
        let tail = |v: &[(f64, f64)]| loglog_slope(&v[v.len().saturating_sub(2)..]);
        println!(
            "  {name:<12} {} ({}) | {} ({})",
            fmt_slope(loglog_slope(&vs_n)),
            fmt_slope(tail(&vs_n)),
            fmt_slope(loglog_slope(&vs_state)),
            fmt_slope(tail(&vs_state))
        );
    }
}
