//! `compare lmi` and `compare rho`: the decentralized observer design of Theorem 2 (Chapter
//! 5, the LMIs (5.24)/(5.25) in the reformulation of `wncs::estimate::design`) against
//! cvxpy + Clarabel, and the spectral radius of the error monodromy versus `γ`.

use crate::{median, Matrix};
use anyhow::Context;
use nalgebra::DMatrix;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use wncs::estimate::design::{design, Design, DesignSettings, FaultBufferModel};
use wncs::estimate::design_scenario::{load_design_scenario, DesignMethod};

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

/// `compare rho`: `γ` minimised, then fixed at `factor γ_min` for every factor; prints the
/// spectral radius `ρ(Φ_e)` of the error monodromy and the exact l2 gain of each design as a
/// markdown table.
pub fn rho_table(file: &Path, factors: &[f64]) -> anyhow::Result<()> {
    anyhow::ensure!(factors.iter().all(|&f| f >= 1.0), "--factors must be at least 1");
    let (name, model, settings) = scenario(file)?;
    let min = design(&model, &DesignSettings { gamma: None, ..settings.clone() })?;
    println!("== rho(Phi_e) versus gamma: reformulated Theorem 2 design, {name} ({})", file.display());
    println!("| gamma / gamma_min | gamma | search | rho(Phi_e) | 1 - rho | exact l2 gain | l2 gain / gamma |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let row = |factor: f64, d: &Design| {
        let v = &d.verification;
        println!(
            "| {factor} | {:.6} | {} | {:.8} | {:.3e} | {:.6} | {:.4} |",
            d.gamma,
            d.search,
            v.spectral_radius,
            1.0 - v.spectral_radius,
            v.l2_gain,
            v.l2_gain / d.gamma
        );
    };
    row(1.0, &min);
    for &factor in factors.iter().filter(|&&f| f > 1.0) {
        let gamma = factor * min.gamma;
        match design(&model, &DesignSettings { gamma: Some(gamma), ..settings.clone() }) {
            Ok(d) => row(factor, &d),
            Err(e) => println!("| {factor} | {gamma:.6} | - | - | - | - | {e} |"),
        }
    }
    Ok(())
}
