//! `wncs` side by side with what a user would write instead (issue 8): the Rust half of
//! `scripts/compare`.
//!
//! * `compare krein --out DIR` builds the scenario's two centralized estimators with the
//!   library's own constructor ([`wncs::sim::mcu::estimator`]): Algorithm 1 on the
//!   integrated model (3.26) and the fault-augmented Krein-space estimator (DESIGN.md
//!   section 8, reading 8). It runs both on one measurement record of the linear model
//!   (3.26) ([`Record`]), times our step, and writes `DIR/<estimator>.json` ([`Case`]):
//!   the estimation model, the settings, the record and our estimates, for
//!   `benches/compare/krein_numpy.py` to recompute and time.
//! * `compare lmi --out DIR` runs the decentralized design of Theorem 2 (the smaller
//!   equivalent form of `wncs::estimate::design`) on the sensor-fault scenarios, times it
//!   end to end and writes `DIR/lmi.json`: the error model (5.22) per step, the patterns of
//!   the decisions, the LMI settings and our `γ`, for `benches/compare/lmi_cvxpy.py` to
//!   write the full LMI in cvxpy, solve with Clarabel and time.
//! * `compare tradeoff` designs with bounds on `ρ(Φ_e)` of the error monodromy and runs the
//!   closed loop with each design: `γ`, `ρ`, the estimate and the fault-free statistics (a
//!   markdown table, issue 4).
//! * `compare simulation` times the in-process closed loop ([`simulate`]) and prints it
//!   against issue 8's target.
//!
//! Times are medians over repeated runs of the whole record, each from a fresh copy of the
//! filter made outside the clock. Run as `cargo bench --bench compare -- <command>` (cargo
//! appends `--bench`, which is accepted and ignored), or everything through
//! `scripts/compare`.

use anyhow::Context;
use clap::{Parser, Subcommand};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use wncs::estimate::krein::{Condition, Horizon, KreinFilter, KreinSettings, KreinStep};
use wncs::estimate::EstimatorKind;
use wncs::params::load_scenario;
use wncs::sim::mcu::estimator;
use wncs::sim::run::simulate;
use wncs::sim::scenario::{Estimator, Overrides, Scenario};

mod lmi;

/// Issue 8's target for the full in-process simulation (s).
const SIMULATION_TARGET_S: f64 = 1.0;

#[derive(Parser)]
#[command(about = "wncs against a numpy reference: data, our estimates and our times")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Appended by `cargo bench`; ignored.
    #[arg(long, global = true, hide = true)]
    bench: bool,
}

#[derive(Subcommand)]
enum Command {
    /// Both centralized estimators on one record: writes DIR/krein.json, DIR/krein_augmented.json.
    Krein {
        /// Scenario whose model, schedule, estimator settings and faults are used.
        #[arg(long, default_value = "params/scenarios/centralized_sampling.yaml")]
        scenario: PathBuf,
        /// Periods of the record (theta steps each).
        #[arg(long, default_value_t = 2000)]
        periods: u64,
        /// Timed runs of the whole record; the median is reported.
        #[arg(long, default_value_t = 21)]
        repeats: usize,
        /// Seed of the record's noise, known input and losses.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory.
        #[arg(long, default_value = "target/compare")]
        out: PathBuf,
    },
    /// The Theorem 2 design of each scenario, timed: writes DIR/lmi.json.
    Lmi {
        /// Design scenarios (`method: reformulated`).
        #[arg(
            long = "scenario",
            default_values = ["params/scenarios/decentralized_sensor_nonshared.yaml", "params/scenarios/decentralized_sensor_shared.yaml"]
        )]
        scenarios: Vec<PathBuf>,
        /// Timed runs of `design()`; the median is reported.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Margin of the strict LMIs instead of the scenario's (0: non-strict).
        #[arg(long)]
        eps: Option<f64>,
        /// Output directory.
        #[arg(long, default_value = "target/compare")]
        out: PathBuf,
    },
    /// Bounds on rho(Phi_e) against gamma and the closed loop (issue 4): a markdown table.
    Tradeoff {
        /// Scenario with `estimator: observer` and `method: reformulated`.
        #[arg(long, default_value = "params/scenarios/decentralized_sensor_shared.yaml")]
        scenario: PathBuf,
        /// Bounds on rho(Phi_e), each in (0, 1), comma separated (a row without a bound comes first).
        #[arg(long, value_delimiter = ',', default_value = "0.99993,0.9999,0.9998")]
        bounds: Vec<f64>,
        /// Process noise of the closed loop (m/sqrt(s)).
        #[arg(long, default_value_t = 1e-4)]
        process_std: f64,
        /// Measurement noise of the closed loop (m).
        #[arg(long, default_value_t = 5e-4)]
        measurement_std: f64,
        /// Seed of the noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Run the linear model (3.17) as the plant (no linearisation error).
        #[arg(long)]
        linear: bool,
    },
    /// The bar chart of every comparison's times (the `figures_*.json` the checkers wrote).
    Plot {
        /// Directory of the figures (the sections' output directory).
        #[arg(long, default_value = "target/compare")]
        out: PathBuf,
        /// The PNG to write.
        #[arg(long, default_value = "target/compare/compare.png")]
        file: PathBuf,
    },
    /// The in-process closed loop of a scenario, timed against the target (under 1 s).
    Simulation {
        /// Scenario to run (its own estimator).
        #[arg(long, default_value = "params/scenarios/centralized_sampling.yaml")]
        scenario: PathBuf,
        /// Periods to run.
        #[arg(long, default_value_t = 20000)]
        periods: u64,
        /// Timed runs; the median is reported.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("compare: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Krein { scenario, periods, repeats, seed, out } => {
            anyhow::ensure!(periods >= 1 && repeats >= 1, "--periods and --repeats must be at least 1");
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            // One record for both estimators (they start from the same initial estimate).
            let mut record = None;
            for kind in [EstimatorKind::Krein, EstimatorKind::KreinAugmented] {
                let (s, filter) = centralized(&scenario, kind)?;
                let record = record.get_or_insert_with(|| Record::generate(&s, &filter, periods, seed));
                let case = Case::run(&s, &filter, record, repeats);
                let path = out.join(format!("{}.json", kind.name()));
                let file = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
                serde_json::to_writer(std::io::BufWriter::new(file), &case)
                    .with_context(|| format!("writing {}", path.display()))?;
                eprintln!("compare: {} {:.2} us/step, wrote {}", kind.name(), case.ours.us_per_step, path.display());
            }
        }
        Command::Lmi { scenarios, repeats, eps, out } => {
            anyhow::ensure!(repeats >= 1, "--repeats must be at least 1");
            anyhow::ensure!(eps.is_none_or(|e| e >= 0.0), "--eps must be at least 0");
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            lmi::run(&scenarios, repeats, eps, &out)?;
        }
        Command::Tradeoff { scenario, bounds, process_std, measurement_std, seed, linear } => {
            let t = lmi::Tradeoff { scenario: &scenario, bounds: &bounds, process_std, measurement_std, seed, linear };
            lmi::tradeoff(&t)?
        }
        Command::Plot { out, file } => plot(&out, &file)?,
        Command::Simulation { scenario, periods, repeats } => {
            anyhow::ensure!(periods >= 1 && repeats >= 1, "--periods and --repeats must be at least 1");
            let mut s = load_scenario(&scenario, Overrides::default())?;
            s.periods = periods;
            let seconds = median((0..repeats).map(|_| {
                let t = Instant::now();
                black_box(simulate(black_box(&s), |_| {}));
                t.elapsed().as_secs_f64()
            }));
            print_simulation(&s, &scenario, repeats, seconds);
        }
    }
    Ok(())
}

/// One comparison's times as a checker wrote them (`DIR/figures_<section>.json`).
#[derive(serde::Deserialize)]
struct Figure {
    comparison: String,
    wncs_s: f64,
    theirs_s: f64,
    theirs: String,
}

/// `compare plot`: every `figures_*.json` of `out` (in name order) as one bar chart.
fn plot(out: &Path, file: &Path) -> anyhow::Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(out)
        .with_context(|| format!("reading {}", out.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            name.starts_with("figures_") && name.ends_with(".json")
        })
        .collect();
    files.sort();
    let mut pairs = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).with_context(|| format!("reading {}", f.display()))?;
        let figures: Vec<Figure> = serde_json::from_str(&text).with_context(|| format!("parsing {}", f.display()))?;
        pairs.extend(figures.into_iter().map(|g| (g.comparison, g.theirs, g.wncs_s, g.theirs_s)));
    }
    anyhow::ensure!(!pairs.is_empty(), "{}: no figures_*.json to plot", out.display());
    let title = "wncs against what users would pick instead (ratio: theirs / wncs)";
    wncs::report::plot::write_pairs(file, title, ("wncs", "theirs"), &pairs)
        .with_context(|| format!("--file {}", file.display()))?;
    eprintln!("compare: wrote {} ({} comparisons)", file.display(), pairs.len());
    Ok(())
}

/// The scenario with estimator `kind` and that estimator, built as the MCU builds it.
fn centralized(path: &Path, kind: EstimatorKind) -> anyhow::Result<(Scenario, KreinFilter)> {
    let s = load_scenario(path, Overrides { estimator: Some(kind), ..Default::default() })?;
    let Estimator::Krein(config) = &s.estimator else {
        anyhow::bail!("{}: no centralized estimator {}", path.display(), kind.name());
    };
    let (filter, _) = estimator(s.plant(), config);
    Ok((s, filter))
}

/// The simulation section of the table.
fn print_simulation(s: &Scenario, file: &Path, repeats: usize, seconds: f64) {
    let steps = s.periods * s.model.schedule.theta() as u64;
    println!("== Closed loop in process: wncs::sim::run::simulate ({}), {}", s.estimator_kind().name(), file.display());
    println!(
        "{} periods = {steps} estimator steps: {seconds:.3} s (median of {repeats} runs, {:.2} us per step)",
        s.periods,
        seconds * 1e6 / steps as f64
    );
    let verdict = if seconds < SIMULATION_TARGET_S { "pass" } else { "miss" };
    println!("target: full {}-period simulation under {SIMULATION_TARGET_S} s: {verdict} ({seconds:.3} s)", s.periods);
}

/// Median of a non-empty sequence.
fn median(values: impl Iterator<Item = f64>) -> f64 {
    let mut v: Vec<f64> = values.collect();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Process disturbance `σ_d` of the record (per step, model units).
const PROCESS_STD: f64 = 1e-5;
/// Measurement noise `σ_v` of the record (m).
const MEASUREMENT_STD: f64 = 2e-4;
/// Size of the known input's deviation from the linearisation point (m^3/s).
const INPUT_STD: f64 = 5e-6;
/// The known input is redrawn every this many periods.
const INPUT_HOLD: u64 = 100;
/// Probability that a delivered row is lost.
const LOSS: f64 = 0.05;

/// A measurement record of the linear integrated model (3.26),
///
/// ```text
///   x̄(k, j+1) = Ā x̄ + B̄ u + B̄_d w + Ē_f f + ḡ ,    y_s(k, j) = C̄ x̄ + D̄_d w + F̄_f f ,
/// ```
///
/// deterministic in the seed: `x̄(0, 0)` is the estimators' initial estimate, `w = [d; v]`
/// white Gaussian (`σ_d` = [`PROCESS_STD`], `σ_v` = [`MEASUREMENT_STD`]), `u` a pump
/// deviation of size [`INPUT_STD`] held for [`INPUT_HOLD`] periods, `f` the scenario's
/// faults (6.1) with their windows compressed onto the record's length, and every row lost
/// (`None`) with probability [`LOSS`], so the estimators take their lost-row path.
struct Record {
    /// `y_s(k, j)` per step, deviations from the linearisation point.
    y: Vec<Vec<Option<f64>>>,
    /// Known input per step.
    u: Vec<DVector<f64>>,
}

impl Record {
    /// `periods` periods of the integrated model of `s`, from `filter`'s initial estimate.
    fn generate(s: &Scenario, filter: &KreinFilter, periods: u64, seed: u64) -> Record {
        let m = &s.model.integrated;
        let x0 = filter.settings().z0.rows(0, m.a[0].nrows());
        let theta = m.theta();
        let scales = s.point.fault_scales.clone();
        let names = s.model.plant.fault_channels();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let unit = Normal::new(0.0, 1.0).expect("unit normal");
        let mut x = x0.into_owned();
        let mut u = DVector::zeros(m.b[0].ncols());
        let (mut ys, mut us) = (Vec::new(), Vec::new());
        for k in 0..periods {
            if k % INPUT_HOLD == 0 {
                u = DVector::from_fn(u.len(), |_, _| INPUT_STD * unit.sample(&mut rng));
            }
            let mut f = DVector::zeros(scales.len());
            for fault in &s.faults {
                if let Some(c) = names.iter().position(|c| *c == fault.channel) {
                    f[c] += fault.at(k * s.periods / periods) / scales[c];
                }
            }
            for j in 0..theta {
                let w = DVector::from_fn(m.bd[j].ncols(), |i, _| {
                    unit.sample(&mut rng) * if i < m.n_d { PROCESS_STD } else { MEASUREMENT_STD }
                });
                let y = &m.c[j] * &x + &m.dd[j] * &w + &m.ff[j] * &f;
                ys.push(y.iter().map(|&v| (!rng.gen_bool(LOSS)).then_some(v)).collect());
                us.push(u.clone());
                x = &m.a[j] * &x + &m.b[j] * &u + &m.bd[j] * &w + &m.ef[j] * &f + &m.affine[j];
            }
        }
        Record { y: ys, u: us }
    }
}

/// A matrix in the JSON file, row-major (shape explicit: some have no rows).
#[derive(Serialize)]
struct Matrix {
    rows: usize,
    cols: usize,
    data: Vec<f64>,
}

impl From<&DMatrix<f64>> for Matrix {
    fn from(m: &DMatrix<f64>) -> Self {
        Matrix { rows: m.nrows(), cols: m.ncols(), data: m.transpose().as_slice().to_vec() }
    }
}

/// One unit `j` of the estimation model (the fields of [`KreinStep`]).
#[derive(Serialize)]
struct Unit {
    a: Matrix,
    b: Matrix,
    g: Vec<f64>,
    gw: Matrix,
    h: Matrix,
    j: Matrix,
    l: Matrix,
    t: Matrix,
    targets: Vec<usize>,
}

impl From<&KreinStep> for Unit {
    fn from(s: &KreinStep) -> Self {
        Unit {
            a: (&s.a).into(),
            b: (&s.b).into(),
            g: s.g.as_slice().to_vec(),
            gw: (&s.gw).into(),
            h: (&s.h).into(),
            j: (&s.j).into(),
            l: (&s.l).into(),
            t: (&s.t).into(),
            targets: s.targets.clone(),
        }
    }
}

/// The filter's settings ([`KreinSettings`]).
#[derive(Serialize)]
struct Settings {
    gamma: f64,
    pi0: Matrix,
    z0: Vec<f64>,
    /// `continuous` or `reset_per_period` (reading 7).
    horizon: &'static str,
}

impl From<&KreinSettings> for Settings {
    fn from(s: &KreinSettings) -> Self {
        let horizon = match s.horizon {
            Horizon::Continuous => "continuous",
            Horizon::ResetPerPeriod => "reset_per_period",
        };
        Settings { gamma: s.gamma, pi0: (&s.pi0).into(), z0: s.z0.as_slice().to_vec(), horizon }
    }
}

/// What our filter computed on the record, and how fast.
#[derive(Serialize)]
struct Ours {
    /// `f̂` per step, every channel, model units (the filter's own output, before the
    /// MCU's physical scaling).
    f_hat: Vec<Vec<f64>>,
    /// Steps at which `Θ > 0` failed (rows dropped).
    theta_violations: usize,
    /// Steps at which `Ξ < 0` failed (`γ` raised).
    xi_violations: usize,
    /// Median time per step (us).
    us_per_step: f64,
    /// Timed runs of the whole record.
    repeats: usize,
}

/// The file `DIR/<estimator>.json`.
#[derive(Serialize)]
struct Case {
    estimator: &'static str,
    scenario: String,
    channels: Vec<String>,
    units: Vec<Unit>,
    settings: Settings,
    /// `y_s(k, j)` per step, `null` for a lost row.
    y: Vec<Vec<Option<f64>>>,
    /// Known input per step.
    u: Vec<Vec<f64>>,
    ours: Ours,
}

impl Case {
    /// Runs `filter` (the scenario's estimator) on the record and times it.
    fn run(s: &Scenario, filter: &KreinFilter, record: &Record, repeats: usize) -> Case {
        let mut f = filter.clone();
        let (mut f_hat, mut theta_violations, mut xi_violations) = (Vec::new(), 0, 0);
        for (y, u) in record.y.iter().zip(&record.u) {
            let out = f.step(y, u);
            f_hat.push(out.f_hat.iter().copied().collect());
            let count = |c: Condition| out.violations.iter().any(|v| v.condition == c) as usize;
            theta_violations += count(Condition::ThetaPositive);
            xi_violations += count(Condition::XiNegative);
        }
        let steps = record.y.len() as f64;
        let us_per_step = median((0..repeats).map(|_| {
            let mut f = filter.clone();
            let t = Instant::now();
            for (y, u) in record.y.iter().zip(&record.u) {
                black_box(&f.step(black_box(y), u).f_hat);
            }
            t.elapsed().as_secs_f64() * 1e6 / steps
        }));

        Case {
            estimator: s.estimator_kind().name(),
            scenario: s.file.display().to_string(),
            channels: s.model.plant.fault_channels(),
            units: filter.model().steps.iter().map(Unit::from).collect(),
            settings: filter.settings().into(),
            u: record.u.iter().map(|u| u.as_slice().to_vec()).collect(),
            y: record.y.clone(),
            ours: Ours { f_hat, theta_violations, xi_violations, us_per_step, repeats },
        }
    }
}
