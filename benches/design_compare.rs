//! Timing of the decentralized LMI design (`estimate::design::design`, Theorem 2's
//! reformulation) and the problem data for the cvxpy + Clarabel comparison of
//! `benches/compare/lmi_cvxpy.py`.
//!
//! ```sh
//! cargo bench --bench design_compare -- [--runs N] [--out FILE] [SCENARIO.yaml ...]
//! ```
//!
//! Runs `design()` end to end `N` times (default 5) per scenario (default: the four
//! `params/scenarios/decentralized_*.yaml`), times its phases on the last run (clarabel,
//! conic data and eigenvalue check, exact verification, the rest: building the LMIs), prints
//! a table and writes `FILE` (default `$CARGO_TARGET_TMPDIR/design_compare.json`): per
//! scenario the error model per step `j` (`a_e0`, `a_e1`, `b_e0`, `b_e1` of (5.22), the
//! patterns `l_mask`, `v_mask` of the gains and `g_mask` of the slack `G(j)`, row-major) and
//! our result (`gamma`, `search`, `l2_gain`, times in seconds).

use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use wncs::estimate::design::{design, Design, DesignError, FaultBufferModel};
use wncs::estimate::design_scenario::{load_design_scenario, DesignMethod};
use wncs::estimate::periodic_norm::SweepSettings;

type Rows<T> = Vec<Vec<T>>;

fn rows<T: nalgebra::Scalar + Copy>(m: &nalgebra::DMatrix<T>) -> Rows<T> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// The data of step `j` of the error model (5.22).
#[derive(Serialize)]
struct Unit {
    j: usize,
    a_e0: Rows<f64>,
    a_e1: Rows<f64>,
    b_e0: Rows<f64>,
    b_e1: Rows<f64>,
    /// Free entries of `L(j)`, `n(j+1) x m_r(j)`.
    l_mask: Rows<bool>,
    /// Free entries of `V(j)`, `n_f(j+1) x m_r(j)`.
    v_mask: Rows<bool>,
    /// Free entries of `G(j)`, square over `[x(k, j+1); f(k, j+1)]`.
    g_mask: Rows<bool>,
}

/// Where the time of the last run went, seconds.
#[derive(Serialize)]
struct Phases {
    /// clarabel's own time (set-up and iterations) of the solve that gave the gains.
    clarabel: f64,
    /// Conic data and the eigenvalue check of that solve.
    conic_and_check: f64,
    /// The exact l2 gain of the gains (`FaultBufferModel::verify`), timed alone.
    verify: f64,
    /// The rest of `design()`: building the LMIs, and every other solve of a bisection.
    build_and_other_solves: f64,
}

#[derive(Serialize)]
struct Ours {
    /// `feasible` or `error`.
    status: String,
    error: Option<String>,
    gamma: Option<f64>,
    search: Option<String>,
    l2_gain: Option<f64>,
    spectral_radius: Option<f64>,
    worst_margin: Option<f64>,
    iterations: Option<u32>,
    /// Scalar decisions and LMI sizes of the solve that gave the gains.
    decisions: Option<usize>,
    lmi_sizes: Option<Vec<usize>>,
    /// clarabel solves in the search: 1, or every trial of a bisection (the minimisation
    /// attempt included).
    solves: usize,
    /// End-to-end time of every run of `design()`.
    seconds: Vec<f64>,
    seconds_min: f64,
    seconds_median: f64,
    phases: Option<Phases>,
}

#[derive(Serialize)]
struct Scenario {
    name: String,
    file: PathBuf,
    case: Option<String>,
    residuals: String,
    theta: usize,
    /// The scale of the fault coordinates our solve used (an exact change of coordinates;
    /// the data above are unscaled).
    fault_scale: f64,
    eps: f64,
    tol_gap: f64,
    tol_feas: f64,
    units: Vec<Unit>,
    ours: Ours,
}

#[derive(Serialize)]
struct Output {
    command: &'static str,
    runs: usize,
    scenarios: Vec<Scenario>,
}

fn units(model: &FaultBufferModel) -> Vec<Unit> {
    (0..model.theta())
        .map(|j| Unit {
            j,
            a_e0: rows(&model.a_e0(j)),
            a_e1: rows(&model.a_e1(j)),
            b_e0: rows(&model.b_e0(j)),
            b_e1: rows(&model.b_e1(j)),
            l_mask: rows(&model.l_mask[j]),
            v_mask: rows(&model.v_mask[j]),
            g_mask: rows(&model.slack_mask(j)),
        })
        .collect()
}

fn phases(model: &FaultBufferModel, d: &Design, total: f64) -> Result<Phases, DesignError> {
    let start = Instant::now();
    model.verify(&d.gains, &SweepSettings::default())?;
    let verify = start.elapsed().as_secs_f64();
    Ok(Phases {
        clarabel: d.report.solve_time,
        conic_and_check: d.report.total_time - d.report.solve_time,
        verify,
        build_and_other_solves: (total - d.report.total_time - verify).max(0.0),
    })
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

fn run(file: &Path, runs: usize) -> anyhow::Result<Scenario> {
    let s = load_design_scenario(file)?;
    let DesignMethod::Reformulated(settings) = &s.method else {
        anyhow::bail!("{}: the comparison needs `method: reformulated`", file.display());
    };
    let mut seconds = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs {
        let start = Instant::now();
        let outcome = design(&s.model, settings);
        seconds.push(start.elapsed().as_secs_f64());
        last = Some(outcome);
    }
    let (seconds_min, seconds_median) = (seconds.iter().copied().fold(f64::INFINITY, f64::min), median(&seconds));
    let ours = match last.expect("runs >= 1") {
        Ok(d) => Ours {
            status: "feasible".to_string(),
            error: None,
            gamma: Some(d.gamma),
            search: Some(d.search.to_string()),
            l2_gain: Some(d.verification.l2_gain),
            spectral_radius: Some(d.verification.spectral_radius),
            worst_margin: Some(d.report.worst_margin),
            iterations: Some(d.report.iterations),
            decisions: Some(d.report.decisions),
            lmi_sizes: Some(d.report.checks.iter().map(|c| c.size).collect()),
            solves: d.trials.len().max(1),
            phases: Some(phases(&s.model, &d, *seconds.last().expect("runs >= 1"))?),
            seconds,
            seconds_min,
            seconds_median,
        },
        Err(e) => Ours {
            status: "error".to_string(),
            error: Some(e.to_string()),
            gamma: None,
            search: None,
            l2_gain: None,
            spectral_radius: None,
            worst_margin: None,
            iterations: None,
            decisions: None,
            lmi_sizes: None,
            solves: 0,
            phases: None,
            seconds,
            seconds_min,
            seconds_median,
        },
    };
    Ok(Scenario {
        name: s.name.clone(),
        file: file.to_path_buf(),
        case: s.case.map(|c| format!("{c:?}")),
        residuals: format!("{:?}", s.model.residuals),
        theta: s.model.theta(),
        fault_scale: settings.fault_scale.unwrap_or(1.0),
        eps: settings.lmi.eps,
        tol_gap: settings.lmi.tol_gap,
        tol_feas: settings.lmi.tol_feas,
        units: units(&s.model),
        ours,
    })
}

fn main() -> anyhow::Result<()> {
    let (mut runs, mut out, mut files) = (5, None, Vec::new());
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            // `cargo bench` passes `--bench` to a harness-less target.
            "--bench" => {}
            "--runs" => runs = args.next().and_then(|n| n.parse().ok()).filter(|&n| n > 0).ok_or_else(|| {
                anyhow::anyhow!("--runs needs a number > 0")
            })?,
            "--out" => out = Some(PathBuf::from(args.next().ok_or_else(|| anyhow::anyhow!("--out needs a file"))?)),
            f if !f.starts_with("--") => files.push(PathBuf::from(f)),
            other => anyhow::bail!("unknown argument `{other}`"),
        }
    }
    if files.is_empty() {
        files = ["sensor_nonshared", "sensor_shared", "actuator_nonshared", "actuator_shared"]
            .iter()
            .map(|c| PathBuf::from(format!("params/scenarios/decentralized_{c}.yaml")))
            .collect();
    }
    let out = out.unwrap_or_else(|| Path::new(env!("CARGO_TARGET_TMPDIR")).join("design_compare.json"));
    println!("| scenario | status | gamma | search | l2 gain | solves | decisions | LMI rows | min s | median s | clarabel | verify |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut scenarios = Vec::new();
    for f in &files {
        let s = run(f, runs)?;
        let o = &s.ours;
        let num = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:.6}"));
        let (clarabel, verify) = o.phases.as_ref().map_or((None, None), |p| (Some(p.clarabel), Some(p.verify)));
        println!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.3} | {} | {} |",
            s.name,
            o.status,
            num(o.gamma),
            o.search.as_deref().unwrap_or("-"),
            num(o.l2_gain),
            o.solves,
            o.decisions.map_or_else(|| "-".to_string(), |d| d.to_string()),
            o.lmi_sizes.as_ref().map_or_else(|| "-".to_string(), |s| format!("{s:?}")),
            o.seconds_min,
            o.seconds_median,
            num(clarabel),
            num(verify)
        );
        if let Some(e) = &o.error {
            println!("  {}: {e}", s.name);
        }
        scenarios.push(s);
    }
    let doc = Output { command: "cargo bench --bench design_compare", runs, scenarios };
    std::fs::write(&out, serde_json::to_string(&doc)?)?;
    println!("wrote {}", out.display());
    Ok(())
}
