//! `compare lmi` and `compare tradeoff`: the decentralized observer design of Theorem 2
//! (Chapter 5, the LMIs (5.24)/(5.25) in the reformulation of `wncs::estimate::design`)
//! against cvxpy + Clarabel, and how a bound on the spectral radius of the error monodromy
//! trades against `γ` and the closed loop.

use crate::{median, Matrix};
use anyhow::Context;
use nalgebra::DMatrix;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use wncs::estimate::design::{design, Design, DesignSettings, FaultBufferModel};
use wncs::estimate::design_scenario::{DesignMethod, ObserverGains};
use wncs::params::load_design_scenario;
use wncs::params::load_scenario;
use wncs::report::summary::summarise;
use wncs::sim::run::simulate;
use wncs::sim::scenario::{Estimator, Overrides, Physics, Scenario};
use wncs::sim::tank::Noise;
use wncs::sim::tank::PlantKind;

/// Step `j` of the error model (5.22) and the patterns of the decisions, unscaled.
#[derive(Serialize)]
struct Unit {
    a_e0: Matrix,
    a_e1: Matrix,
    b_e0: Matrix,
    b_e1: Matrix,
    /// Free entries (1) of `L(j)`, `n(j+1) x m_r(j)`.
    l_mask: Matrix,
    /// Free entries (1) of `V(j)`, `n_f(j+1) x m_r(j)`.
    v_mask: Matrix,
    /// Free entries (1) of the slack `G(j)`, square over `[x(k, j+1); f(k, j+1)]`.
    g_mask: Matrix,
}

fn mask(m: &DMatrix<bool>) -> Matrix {
    (&m.map(|free| if free { 1.0 } else { 0.0 })).into()
}

fn units(model: &FaultBufferModel) -> Vec<Unit> {
    (0..model.theta())
        .map(|j| Unit {
            a_e0: (&model.a_e0(j)).into(),
            a_e1: (&model.a_e1(j)).into(),
            b_e0: (&model.b_e0(j)).into(),
            b_e1: (&model.b_e1(j)).into(),
            l_mask: mask(&model.l_mask[j]),
            v_mask: mask(&model.v_mask[j]),
            g_mask: mask(&model.slack_mask(j)),
        })
        .collect()
}

/// Our design of a scenario and its time.
#[derive(Serialize)]
struct Ours {
    gamma: f64,
    /// `minimised` or `bisection` ([`wncs::estimate::design::GammaSearch`]).
    search: String,
    l2_gain: f64,
    spectral_radius: f64,
    /// The gains `L(j)`, `V(j)` in the model's coordinates (`lmi_cvxpy.py` recomputes
    /// their l2 gain in numpy).
    l: Vec<Matrix>,
    v: Vec<Matrix>,
    /// Scalar decisions and LMI sizes of the (smaller) problem clarabel solved.
    decisions: usize,
    lmi_rows: Vec<usize>,
    iterations: u32,
    /// clarabel's own time of the solve that gave the gains (s).
    clarabel_seconds: f64,
    /// `design()` end to end (build, solve, exact l2 check): median and every run (s).
    seconds: f64,
    seconds_all: Vec<f64>,
}

/// The file `DIR/lmi.json`: one entry per scenario.
#[derive(Serialize)]
struct Case {
    scenario: String,
    file: String,
    /// The strict-LMI margin and clarabel's tolerances of our solve.
    eps: f64,
    tol_gap: f64,
    tol_feas: f64,
    max_iter: u32,
    units: Vec<Unit>,
    ours: Ours,
}

/// The reformulated design's settings of a design scenario.
fn scenario(file: &Path) -> anyhow::Result<(String, FaultBufferModel, DesignSettings)> {
    let s = load_design_scenario(file)?;
    let DesignMethod::Reformulated(settings) = s.method else {
        anyhow::bail!("{}: the LMI comparison needs `method: reformulated`", file.display());
    };
    Ok((s.name, s.model, settings))
}

/// `compare lmi`: `design()` of every scenario `repeats` times (with the strict-LMI margin
/// `eps` if given), written to `out/lmi.json` for `benches/compare/lmi_cvxpy.py`.
pub fn run(files: &[PathBuf], repeats: usize, eps: Option<f64>, out: &Path) -> anyhow::Result<()> {
    let mut cases = Vec::new();
    for file in files {
        let (name, model, mut settings) = scenario(file)?;
        settings.lmi.eps = eps.unwrap_or(settings.lmi.eps);
        let mut runs = Vec::with_capacity(repeats);
        let mut last: Option<Design> = None;
        for _ in 0..repeats {
            let t = Instant::now();
            let d = design(&model, &settings).with_context(|| format!("design of {}", file.display()))?;
            runs.push(t.elapsed().as_secs_f64());
            last = Some(d);
        }
        let d = last.context("no run")?;
        let seconds = median(runs.iter().copied());
        eprintln!("compare: lmi {name}: gamma {:.9} ({}), {seconds:.3} s", d.gamma, d.search);
        cases.push(Case {
            scenario: name,
            file: file.display().to_string(),
            eps: settings.lmi.eps,
            tol_gap: settings.lmi.tol_gap,
            tol_feas: settings.lmi.tol_feas,
            max_iter: settings.lmi.max_iter,
            units: units(&model),
            ours: Ours {
                gamma: d.gamma,
                search: d.search.to_string(),
                l2_gain: d.verification.l2_gain,
                spectral_radius: d.verification.spectral_radius,
                l: d.gains.l.iter().map(Matrix::from).collect(),
                v: d.gains.v.iter().map(Matrix::from).collect(),
                decisions: d.report.decisions,
                lmi_rows: d.report.checks.iter().map(|c| c.size).collect(),
                iterations: d.report.iterations,
                clarabel_seconds: d.report.solve_time,
                seconds,
                seconds_all: runs,
            },
        });
    }
    let path = out.join("lmi.json");
    let file = std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?;
    serde_json::to_writer(std::io::BufWriter::new(file), &cases)
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("compare: wrote {}", path.display());
    Ok(())
}

/// What `compare tradeoff` varies and keeps: the bounds on `ρ(Φ_e)` (`None` first: the
/// design without one) and the closed loop's noise.
pub struct Tradeoff<'a> {
    pub scenario: &'a Path,
    pub bounds: &'a [f64],
    pub process_std: f64,
    pub measurement_std: f64,
    pub seed: u64,
    /// The linear model (3.17) as the plant instead of Torricelli's law.
    pub linear: bool,
}

/// `compare tradeoff` (issue 4): for every bound `r` on the spectral radius of the error
/// monodromy (reading 10), the reformulated design with `γ` minimised, then the scenario's
/// closed loop with its gains twice: noise-free (the first fault's estimate and settling
/// within 5 %) and with the given noise (its fault-free mean and std); prints them with `γ`,
/// `ρ(Φ_e)` and the exact l2 gain as a markdown table.
pub fn tradeoff(t: &Tradeoff) -> anyhow::Result<()> {
    anyhow::ensure!(t.bounds.iter().all(|&r| r > 0.0 && r < 1.0), "--bounds must be in (0, 1)");
    let mut s = load_scenario(t.scenario, Overrides::default())?;
    s.noise = Noise { seed: t.seed, process_std: t.process_std, measurement_std: t.measurement_std };
    if t.linear {
        if let Physics::Tanks { kind, .. } = &mut s.physics {
            *kind = PlantKind::Linear;
        }
    }
    let Estimator::Observer(config) = &s.estimator else {
        anyhow::bail!("{}: the trade-off needs `estimator: observer`", t.scenario.display());
    };
    let DesignMethod::Reformulated(settings) = config.design.method.clone() else {
        anyhow::bail!("{}: the trade-off needs `method: reformulated`", t.scenario.display());
    };
    let model = config.design.model.clone();
    println!(
        "== rho(Phi_e) bound against gamma and the closed loop: {}, {} plant (noise: process {} m/sqrt(s), measurement {} m, seed {})",
        t.scenario.display(),
        if t.linear { "linear" } else { "Torricelli" },
        t.process_std,
        t.measurement_std,
        t.seed
    );
    println!(
        "| bound on ρ(Φ_e) | γ | search | ρ(Φ_e) | exact l2 gain | design s | noise-free: estimated / injected | noise-free: settling s | noise: fault-free mean | noise: fault-free std |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for bound in std::iter::once(None).chain(t.bounds.iter().copied().map(Some)) {
        let label = bound.map_or_else(|| "none".to_string(), |r| r.to_string());
        let d = match design(&model, &DesignSettings { spectral_radius: bound, gamma: None, ..settings.clone() }) {
            Ok(d) => d,
            Err(e) => {
                println!("| {label} | - | - | - | - | - | - | - | - | {e} |");
                continue;
            }
        };
        let mut run = s.clone();
        if let Estimator::Observer(o) = &mut run.estimator {
            o.gains = ObserverGains { gains: d.gains.clone(), verification: d.verification, gamma: Some(d.gamma) };
        }
        // Settling without noise, the fault-free statistics with it.
        let mut quiet = run.clone();
        quiet.noise = Noise { process_std: 0.0, measurement_std: 0.0, ..run.noise };
        let first = |s: &Scenario| summarise(s, &simulate(s, |_| {})).faults.into_iter().next();
        let (q, n) = (first(&quiet).context("the scenario has no fault")?, first(&run).context("no fault")?);
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.3e}"));
        println!(
            "| {label} | {:.2} | {} | {:.8} | {:.2} | {:.1} | {} | {} | {} | {} |",
            d.gamma,
            d.search,
            d.verification.spectral_radius,
            d.verification.l2_gain,
            d.solve_seconds,
            q.estimated_amplitude.map_or_else(|| "-".to_string(), |a| format!("{:.4}", a / q.injected)),
            q.settling_time_s.map_or_else(|| "never".to_string(), |v| format!("{v:.1}")),
            opt(n.fault_free_mean),
            opt(n.fault_free_std),
        );
    }
    Ok(())
}
