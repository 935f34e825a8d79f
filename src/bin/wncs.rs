//! The `wncs` command line (DESIGN.md section 6).
//!
//! Exit codes (DESIGN.md section 6): 0 ok (also when stdout is a closed pipe, as in
//! `wncs ... | head`); 1 an internal error; 2 bad input (the message names the file and
//! field; clap's own errors are 2 as well). `wncs launch`, `wncs demo`, `wncs router` and
//! `wncs bag record|play|replay-estimate` become `wncs-node` and exit with its code: 1 also for a
//! failed node or a replay difference, 3 for a suite that was not ready, 130 for a stop by
//! SIGINT/SIGTERM (a code outside 0..=255, possible only where `wncs-node` is waited for
//! rather than exec'd, is 1).

use anyhow::Context;
use std::io::Write as _;

/// `println!` that returns the write error instead of panicking (a closed pipe, as in
/// `wncs ... | head`, ends the program quietly).
macro_rules! say {
    ($($arg:tt)*) => {
        writeln!(std::io::stdout().lock(), $($arg)*)?
    };
}
use clap::{Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use wncs::estimate::krein::{gamma_min, gamma_stationary, KreinFilter, KreinSettings};

/// Relative change of P(k, 0) per period below which the Riccati recursion counts as
/// stationary.
const STATIONARY_TOL: f64 = 1e-10;
use wncs::estimate::design::GammaTrial;
use wncs::estimate::design_scenario::DesignScenario;
use wncs::estimate::EstimatorKind;
use wncs::params::load_design_scenario;
use wncs::params::load_scenario;
use wncs::params::{load_model, InputError, PlantDescription};
use wncs::report::design::DesignReport;
use wncs::report::model::ModelReport;
use wncs::report::write_run;
use wncs::sim::mcu::estimator;
use wncs::sim::mcu::EstimatorConfig;
use wncs::sim::run::simulate_into;
use wncs::sim::scenario::{Estimator, Overrides, Scenario};
use wncs::sim::trace::Trace;

#[derive(Parser)]
#[command(name = "wncs", version, about = "Fault estimation for wireless networked control systems")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build the models of Chapter 3: discretisation, TDMA schedule, lifted, scheduler and
    /// integrated models.
    Model {
        /// Plant file (params/plants/*.yaml).
        #[arg(long, value_name = "FILE")]
        params: PathBuf,
        /// Schedule file (params/schedules/*.yaml); default: 1 ms slots, flat network, no
        /// delays or losses.
        #[arg(long, value_name = "FILE")]
        schedule: Option<PathBuf>,
        /// Print the whole model as JSON instead of a summary.
        #[arg(long)]
        json: bool,
    },
    /// Run a closed-loop scenario (params/scenarios/*.yaml): writes DIR/summary.json,
    /// DIR/trace.csv and plots.
    Simulate {
        /// Scenario file.
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Override the scenario's number of periods.
        #[arg(long, value_name = "N")]
        periods: Option<u64>,
        /// Run this estimator instead of the scenario's choice.
        #[arg(long, value_enum)]
        estimator: Option<EstimatorArg>,
        /// Observer: run the thesis's printed gains (Section 6.3) instead of the method of
        /// the file's `design:` section.
        #[arg(long)]
        printed_gains: bool,
    },
    /// Smallest gamma for which the scenario's estimator meets the existence conditions
    /// (4.26) over the run (bisection to 1e-7).
    GammaMin {
        /// Scenario file.
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// Override the scenario's number of periods.
        #[arg(long, value_name = "N")]
        periods: Option<u64>,
        /// Use this estimator instead of the scenario's choice.
        #[arg(long, value_enum)]
        estimator: Option<EstimatorArg>,
        /// Also compute the infinite-horizon gamma: the smallest gamma at which the periodic
        /// Riccati recursion becomes stationary within the run (then the conditions hold for
        /// any run length).
        #[arg(long)]
        stationary: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// LMI design of the decentralized fault estimator (Chapter 5; DESIGN.md reading 9):
    /// Theorems 1-2 as printed, their reformulation, or the thesis's printed gains, each
    /// checked by the exact l2 gain (params/scenarios/decentralized_*.yaml).
    Design {
        /// Design scenario file.
        #[arg(long, value_name = "FILE")]
        scenario: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Also print the orders of the PSD cones clarabel solved (the cliques of its
        /// chordal decomposition).
        #[arg(long)]
        verbose: bool,
    },
    /// The node suite over DDS or Zenoh: `wncs launch FILE [--mode lockstep|realtime]
    /// [--periods N] [--out DIR] [--composed] [--intra-process] [--realtime-priority P]
    /// [--middleware dds|zenoh] [--keep-going] [--list-nodes]` (runs `wncs-node launch`).
    #[command(disable_help_flag = true)]
    Launch {
        /// Arguments of `wncs-node launch`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// The estimators of an external-plant launch file on a rosbag2 bag of your own topics:
    /// `wncs estimate --bag BAG --launch FILE [--out DIR] [--truth FILE] [--fault
    /// CHANNEL=VALUE@START..END]` (runs `wncs-node estimate`).
    #[command(disable_help_flag = true)]
    Estimate {
        /// Arguments of `wncs-node estimate`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// rosbag2 bags (MCAP or sqlite3 storage): record, inspect, recover, play, replay into fresh
    /// estimators.
    #[command(subcommand)]
    Bag(BagCommand),
    /// DDS Security keystores: `wncs security create-keystore DIR`, `wncs security
    /// create-enclaves DIR --launch FILE [--days N]` (runs `wncs-node security`).
    #[command(disable_help_flag = true)]
    Security {
        /// Arguments of `wncs-node security`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// A Zenoh router for `--middleware zenoh` runs: `wncs router [--listen ENDPOINT]...
    /// [--connect ENDPOINT]...` (runs `wncs-node router`).
    #[command(disable_help_flag = true)]
    Router {
        /// Arguments of `wncs-node router`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// The main job: the centralized three-tank with the thesis's sensor faults over DDS
    /// in lockstep, into out/demo (runs `wncs-node demo`).
    #[command(disable_help_flag = true)]
    Demo {
        /// Arguments of `wncs-node demo`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
}

#[derive(Subcommand)]
enum BagCommand {
    /// What a bag holds, like `ros2 bag info`: files, size, duration, topics with types and
    /// counts.
    Info {
        /// A bag directory (with metadata.yaml) or one .mcap/.db3 file.
        bag: PathBuf,
    },
    /// Salvages a bag whose recorder was killed: every complete message is kept, files
    /// are rewritten with footers and metadata.yaml; a healthy bag is left untouched.
    Recover {
        /// The bag directory.
        bag: PathBuf,
    },
    /// Records a suite's topics: `wncs bag record --launch FILE --out BAG [--topic REGEX]..
    /// [--duration S] [--max-bag-size BYTES] [--mode M]` (runs `wncs-node record`).
    #[command(disable_help_flag = true)]
    Record {
        /// Arguments of `wncs-node record`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Publishes a bag on DDS: `wncs bag play BAG [--topic REGEX].. [--remap /from:=/to]..
    /// [--rate R] [--clock HZ] [--delay S]` (runs `wncs-node play`).
    #[command(disable_help_flag = true)]
    Play {
        /// Arguments of `wncs-node play`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
    /// Replays a bag's estimator inputs into fresh estimators without DDS and compares
    /// with the recorded estimates: `wncs bag replay-estimate --launch FILE BAG
    /// [--tolerance T]` (runs `wncs-node replay-estimate`; exit 1 on a difference).
    #[command(disable_help_flag = true)]
    ReplayEstimate {
        /// Arguments of `wncs-node replay-estimate`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<std::ffi::OsString>,
    },
}

/// `wncs bag info|recover`; a bag that cannot be read is bad input (exit 2).
fn bag_cmd(c: BagCommand) -> anyhow::Result<ExitCode> {
    let bad = |path: &Path, e: wncs_bag::BagError| anyhow::Error::from(InputError::new(path, "(bag)", e));
    match c {
        BagCommand::Info { bag } => say!("{}", wncs_bag::info(&bag).map_err(|e| bad(&bag, e))?),
        BagCommand::Recover { bag } => say!("{}", wncs_bag::recover(&bag).map_err(|e| bad(&bag, e))?),
        BagCommand::Record { args } => return node_suite("record", &args),
        BagCommand::ReplayEstimate { args } => return node_suite("replay-estimate", &args),
        BagCommand::Play { args } => return node_suite("play", &args),
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `wncs-node SUBCOMMAND ARGS`, the node suite's executable, installed next to this
/// one (the library cannot depend on the node crate, which depends on it). On Unix this
/// process becomes `wncs-node` (exec), so signals (SIGINT, SIGTERM) and the exit code are
/// the node suite's own; elsewhere it waits and passes the exit code on.
fn node_suite(subcommand: &str, args: &[std::ffi::OsString]) -> anyhow::Result<ExitCode> {
    let exe = std::env::current_exe()?.with_file_name(format!("wncs-node{}", std::env::consts::EXE_SUFFIX));
    let mut command = std::process::Command::new(&exe);
    command.arg(subcommand).args(args);
    let hint = || format!("running {} (build it with `cargo build --workspace`)", exe.display());
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        Err(anyhow::Error::from(command.exec()).context(hint()))
    }
    #[cfg(not(unix))]
    {
        let status = command.status().with_context(hint)?;
        Ok(status.code().and_then(|c| u8::try_from(c).ok()).map_or(ExitCode::from(1), ExitCode::from))
    }
}

/// The estimators of a scenario.
#[derive(Clone, Copy, clap::ValueEnum)]
enum EstimatorArg {
    /// Algorithm 1 as written.
    Krein,
    /// The fault-augmented estimator (reading 8).
    KreinAugmented,
    /// The decentralized observer (Chapter 5) with the gains of the file's `design:`.
    Observer,
}

impl From<EstimatorArg> for EstimatorKind {
    fn from(e: EstimatorArg) -> Self {
        match e {
            EstimatorArg::Krein => EstimatorKind::Krein,
            EstimatorArg::KreinAugmented => EstimatorKind::KreinAugmented,
            EstimatorArg::Observer => EstimatorKind::Observer,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) if e.downcast_ref::<std::io::Error>().is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe) => {
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<InputError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Launch { args } => return node_suite("launch", &args),
        Command::Demo { args } => return node_suite("demo", &args),
        Command::Security { args } => return node_suite("security", &args),
        Command::Router { args } => return node_suite("router", &args),
        Command::Estimate { args } => return node_suite("estimate", &args),
        Command::Bag(c) => return bag_cmd(c),
        Command::Model { params, schedule, json } => model(&params, schedule.as_deref(), json),
        Command::Simulate { scenario: file, out, periods, estimator, printed_gains } => {
            simulate_cmd(&scenario(&file, periods, overrides(estimator, printed_gains))?, &out)
        }
        Command::GammaMin { scenario: file, periods, estimator, stationary, json } => {
            let s = scenario(&file, periods, overrides(estimator, false))?;
            let Estimator::Krein(e) = &s.estimator else {
                return Err(InputError::new(
                    &file,
                    "scenario.estimator",
                    "gamma-min is for the centralized estimators; `wncs design` finds the observer's gamma",
                )
                .into());
            };
            gamma_min_cmd(&s, e, stationary, json)
        }
        Command::Design { scenario: file, json, verbose } => design_cmd(&load_design_scenario(&file)?, json, verbose),
    }?;
    Ok(ExitCode::SUCCESS)
}

fn design_cmd(s: &DesignScenario, json: bool, verbose: bool) -> anyhow::Result<()> {
    // One progress line per solve of a search (seconds to minutes each at N = 24 and more).
    let mut solves = 0;
    let mut progress = |t: &GammaTrial| {
        solves += 1;
        let what = if t.gamma.is_nan() { "minimise".to_string() } else { format!("gamma {:.4e}", t.gamma) };
        let outcome = t.outcome.as_ref().map_or_else(
            |e| e.clone(),
            |(margin, l2)| format!("verified, worst margin {margin:.3e}, l2 gain {l2:.4e}"),
        );
        eprintln!("wncs design: solve {solves}: {what}: {outcome} ({:.1} s)", t.seconds);
    };
    let r = DesignReport::run(s, &mut progress).with_context(|| format!("design of {}", s.name))?;
    if json {
        say!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
    say!("{}: {} design, {} residuals: {}", r.scenario, r.method, r.residuals, r.status);
    say!(
        "  gamma {} (claimed {}), l2 gain {}, spectral radius {}",
        opt(r.gamma),
        opt(r.claimed_gamma),
        opt(r.l2_gain),
        opt(r.spectral_radius)
    );
    say!(
        "  worst margin {}, feasp t {}, {} solve(s), {:.2} s",
        opt(r.worst_margin),
        opt(r.feasp_t),
        r.solves,
        r.solve_seconds
    );
    if let (true, Some(cones)) = (verbose, &r.psd_cones) {
        say!("  PSD cones: {}", cone_orders(cones));
    }
    if let Some(e) = &r.error {
        say!("  solver: {e}");
    }
    Ok(())
}

/// `841 of orders 18 (x40), 17 (x120), ..`: the PSD cones of a solve by order, largest first.
fn cone_orders(cones: &[usize]) -> String {
    let mut orders: Vec<(usize, usize)> = Vec::new();
    for &m in cones {
        match orders.last_mut() {
            Some((order, count)) if *order == m => *count += 1,
            _ => orders.push((m, 1)),
        }
    }
    let list: Vec<String> = orders.iter().map(|(m, k)| format!("{m} (x{k})")).collect();
    format!("{} of orders {}", cones.len(), list.join(", "))
}

fn overrides(estimator: Option<EstimatorArg>, printed_gains: bool) -> Overrides {
    Overrides { estimator: estimator.map(EstimatorKind::from), printed_gains }
}

fn scenario(path: &Path, periods: Option<u64>, overrides: Overrides) -> Result<Scenario, InputError> {
    let mut s = load_scenario(path, overrides)?;
    if let Some(p) = periods {
        for warning in s.run_for(p, path, "--periods")? {
            eprintln!("wncs: warning: {warning}");
        }
    }
    Ok(s)
}

fn simulate_cmd(s: &Scenario, out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).map_err(|e| InputError::new(out, "(--out)", format!("cannot create it: {e}")))?;
    let started = std::time::Instant::now();
    let mut bar: Option<indicatif::ProgressBar> = None;
    // The rows go to a spill file beside the outputs: memory stays flat over any run length.
    let trace = Trace::spilled(s, out).with_context(|| format!("{}: the trace's spill file", out.display()))?;
    let trace = simulate_into(s, trace, |k| {
        if bar.is_none() && started.elapsed().as_secs_f64() > 1.0 {
            let b = indicatif::ProgressBar::new(s.periods);
            b.set_style(
                indicatif::ProgressStyle::with_template("{msg} [{bar:40}] {pos}/{len} periods ({eta} left)")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b.set_message(s.name.clone());
            bar = Some(b);
        }
        if let Some(b) = &bar {
            b.set_position(k);
        }
    });
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let (summary, files) = write_run(out, s, &trace)?;
    say!(
        "{}: {} periods in {:.2} s, conditions {}",
        s.name,
        s.periods,
        started.elapsed().as_secs_f64(),
        if summary.conditions_ok { "ok" } else { "violated" }
    );
    say!("{}", summary.table().trim_end());
    for p in files {
        say!("  wrote {}", p.display());
    }
    Ok(())
}

fn gamma_min_cmd(s: &Scenario, e: &EstimatorConfig, stationary: bool, json: bool) -> anyhow::Result<()> {
    let (filter, _) = estimator(s.plant(), e);
    let model = filter.model().clone();
    let base: KreinSettings = filter.settings().clone();
    let mut hi = 1.0;
    while KreinFilter::first_violation(&model, &KreinSettings { gamma: hi, ..base.clone() }, s.periods).is_some() {
        hi *= 2.0;
        anyhow::ensure!(hi < 1e9, "no gamma below 1e9 meets the conditions over {} periods", s.periods);
    }
    let (g, below) =
        gamma_min(&model, &base, s.periods, 1e-9, hi, 1e-7).ok_or_else(|| anyhow::anyhow!("gamma = {hi} fails"))?;
    let gamma_inf = if stationary {
        let mut top = hi.max(g);
        loop {
            if let Some(v) = gamma_stationary(&model, &base, s.periods, STATIONARY_TOL, g, top, 1e-4 * top) {
                break Some(v);
            }
            top *= 2.0;
            if top > 1e9 {
                break None;
            }
        }
    } else {
        None
    };
    let report = serde_json::json!({
        "scenario": s.name,
        "estimator": e.kind,
        "horizon": format!("{:?}", e.horizon),
        "periods": s.periods,
        "gamma_min": g,
        "fails_below": below,
        "gamma_stationary": gamma_inf,
        "stationary_tol": STATIONARY_TOL,
    });
    if json {
        say!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        say!("{}: gamma_min = {g:.7} over {} periods", s.name, s.periods);
        if let Some(v) = below {
            say!("  just below: {} fails at k = {}, j = {} (by {:.3e})", v.condition, v.k, v.j, v.amount);
        }
        if stationary {
            match gamma_inf {
                Some(gi) => {
                    say!("  stationary Riccati solution from gamma = {gi:.4} (within {} periods)", s.periods)
                }
                None => say!("  no stationary Riccati solution within {} periods below gamma = 1e9", s.periods),
            }
        }
    }
    Ok(())
}

fn model(params: &Path, schedule: Option<&Path>, json: bool) -> anyhow::Result<()> {
    let (description, model) = load_model(params, schedule)?;
    let three_tank = match &description {
        PlantDescription::ThreeTank(t) => Some(t),
        PlantDescription::CoupledLti(_) | PlantDescription::TankChain(_) => None,
    };
    let report = ModelReport::new(description.kind(), &model, three_tank);
    if json {
        let text = serde_json::to_string_pretty(&report).context("serialising the model")?;
        say!("{text}");
    } else {
        print_summary(&report)?;
    }
    Ok(())
}

fn print_summary(r: &ModelReport) -> std::io::Result<()> {
    let ms = |t: f64| t * 1e3;
    say!("plant: {} ({} sub-systems: {})", r.plant.kind, r.plant.subsystems.len(), r.plant.subsystems.join(", "));
    say!(
        "T_slot = {} ms, T_cyc,min = {} ms, T_period = {} ms (h = {}), theta = {} arithmetic units",
        ms(r.t_slot),
        ms(r.t_cyc_min),
        ms(r.t_period),
        r.h,
        r.theta
    );
    say!(
        "\n  {:<10}{:>9}{:>5}{:>5}{:>11}{:>7}   (3.3): slots = M + 1 + reserved",
        "sub-system",
        "T_cyc/ms",
        "l",
        "M",
        "reserved",
        "slots"
    );
    for s in &r.subsystems {
        say!("  {:<10}{:>9}{:>5}{:>5}{:>11}{:>7}", s.name, ms(s.t_cyc), s.l, s.sensors, s.reserved, s.slots);
    }
    say!("\n  {:<4}{:>12}  updated", "j", "offset/ms");
    for u in &r.units {
        say!("  {:<4}{:>12}  {}", u.j, ms(u.offset), u.subsystems_updated.join(", "));
    }
    let n = r.integrated.n_plant;
    say!("\nlifted state n = {n}; scheduler n_s = {}; integrated n + n_s = {}", r.scheduler.n_s, n + r.scheduler.n_s);
    for (j, c) in r.integrated.c.iter().enumerate() {
        say!("  unit {j}: y_s has {} row(s)", c.len());
    }
    if let Some(s) = &r.scalars {
        say!("\nSection 6.1 scalars:");
        let v = serde_json::to_value(s).unwrap_or_default();
        if let Some(map) = v.as_object() {
            for (k, x) in map {
                say!("  {k:<8} = {:.6}", x.as_f64().unwrap_or(f64::NAN));
            }
        }
    }
    if let Some(l) = &r.linearisation {
        say!(
            "\nlinearised at the {} x = {:?} m; Taylor constant f(x, u) = {:?} m/s; equilibrium {:?} m",
            l.at.replace('_', " "),
            l.levels,
            l.affine,
            l.equilibrium
        );
    }
    Ok(())
}
