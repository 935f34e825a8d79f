//! Theorems 1 and 2 exactly as printed, solved and run through LMI Lab's `feasp`.

use super::lmis::{brl, region, step, variables, Gamma};
use super::{DesignError, FaultBufferModel, Gains, Verification};
use crate::estimate::lmi::{BlockMatrix, Expr, LmiError, LmiSettings, Problem, Report, Sense};
use crate::estimate::periodic_norm::NormSettings;
use nalgebra::DMatrix;
use std::time::Instant;

/// Settings of [`literal`].
#[derive(Debug, Clone, PartialEq)]
pub struct LiteralSettings {
    /// `γ` of (5.25), fixed as in the thesis; `None` makes it a decision variable (an
    /// infeasible answer then holds for every `γ`).
    pub gamma: Option<f64>,
    /// `(α, τ)` of the region `D(α, τ)` of (5.24); `None` leaves (5.24) out.
    pub region: Option<(f64, f64)>,
    /// The LMI solver's settings.
    pub lmi: LmiSettings,
}

/// What [`literal`] found.
#[derive(Debug, Clone)]
pub struct LiteralOutcome {
    /// The solve of the strict LMIs: `Err(LmiError::Infeasible)` as reading 9 says.
    pub solve: Result<Report, LmiError>,
    /// LMI Lab's `feasp` on the same LMIs: `t_min > 0` means infeasible.
    pub feasp_t: f64,
    /// The gains at the feasp point.
    pub gains: Gains,
    /// Their exact figures.
    pub verification: Verification,
    /// Wall-clock time of the solve and feasp, seconds.
    pub solve_seconds: f64,
}

/// Theorems 1 and 2 exactly as printed ((5.24), (5.25), `P(j) >> 0`): the solve, LMI Lab's
/// `feasp` with its `t_min` and gains, and their exact figures.
///
/// # Errors
/// [`DesignError::Lmi`] if feasp itself fails; [`DesignError::Settings`] for a
/// non-positive `γ` or `τ`.
pub fn literal(model: &FaultBufferModel, settings: &LiteralSettings) -> Result<LiteralOutcome, DesignError> {
    if let Some(g) = settings.gamma.filter(|g| !(g.is_finite() && *g > 0.0)) {
        return Err(DesignError::Settings { field: "gamma", message: format!("must be > 0, got {g}") });
    }
    let start = Instant::now();
    let theta = model.theta();
    let mut problem = Problem::new();
    let vars = variables(&mut problem, model, "", None)?;
    let gamma = match settings.gamma {
        Some(g) => Gamma::Fixed(g),
        None => Gamma::Variable(problem.scalar("gamma")),
    };
    let identity = |m: &DMatrix<f64>| Expr::constant(m);
    for j in 0..theta {
        let st = step(model, j, 1.0);
        let pn = vars.p[(j + 1) % theta];
        let two = DMatrix::identity(pn.rows(), pn.rows()) * 2.0;
        let top = || Expr::var(pn) - Expr::constant(&two);
        problem.constrain(
            &format!("P({j}) > 0"),
            BlockMatrix::single(pn.rows(), Expr::var(vars.p[j])),
            Sense::PositiveDefinite,
        )?;
        if let Some((alpha, tau)) = settings.region {
            problem.constrain(
                &format!("(5.24) j={j}"),
                region(
                    model,
                    &vars,
                    j,
                    top(),
                    (&(&st.a0 - DMatrix::identity(st.a0.nrows(), st.a0.ncols()) * alpha), &st.a1),
                    Expr::var(vars.p[j]),
                    &identity,
                    tau,
                ),
                Sense::NegativeDefinite,
            )?;
        }
        problem.constrain(
            &format!("(5.25) j={j}"),
            brl(model, &st, &vars, j, top(), &identity, gamma),
            Sense::NegativeDefinite,
        )?;
    }
    let solve = problem.solve(&settings.lmi).map(|s| s.report);
    let feasp = problem.feasp(&settings.lmi)?;
    let gains = Gains {
        l: vars.l.iter().map(|&l| feasp.solution.value(l).clone()).collect(),
        v: vars.v.iter().map(|&v| feasp.solution.value(v).clone()).collect(),
    };
    let verification = model.verify(&gains, &NormSettings::default())?;
    Ok(LiteralOutcome {
        solve,
        feasp_t: feasp.t_min,
        gains,
        verification,
        solve_seconds: start.elapsed().as_secs_f64(),
    })
}
