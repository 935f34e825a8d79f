//! `wncs design --json`: the LMI design of a decentralized fault estimator (Chapter 5) as one
//! JSON document.
//!
//! Keys (stable, snake_case): `scenario`, `method` (`reformulated`, `structured`, `literal`,
//! `printed`),
//! `case` (the thesis's case of Section 6.3 or null), `residuals`, `status`, `gamma` (the
//! certified `γ`; the printed `γ` for `literal` and `printed`), `claimed_gamma` (the thesis's,
//! or null), `search` (how `γ` was found), `l` and `v` (arrays over `j` of row-major gain
//! matrices `L(j)`, `V(j)` of (5.19); null without gains), `spectral_radius` (of the error
//! monodromy matrix), `l2_gain` (exact, of the period-lifted error system; null if infinite),
//! `worst_margin` (largest `lambda_max` over the LMIs, negative form), `feasp_t` (`literal`
//! only), `psd_cones` (the orders of the PSD cones clarabel solved in the solve that gave the
//! gains, largest first: the cliques of its chordal decomposition; null without a solve),
//! `solves` (the solves of the search), `solve_seconds`, `error` (the solver's message when
//! there is no design).
//!
//! `status`: `feasible` (the reformulation, verified: `l2_gain <= gamma`, `spectral_radius <
//! 1`), `infeasible` (an infeasibility certificate), `no_answer` (the solver stopped without
//! one), `not_verified` (a solution whose exact check fails), `printed` (the thesis's gains,
//! evaluated).

use super::periodic;
use crate::estimate::design::{design_observed, literal, DesignError, Gains, GammaTrial, ThesisCase, Verification};
use crate::estimate::design_scenario::{DesignMethod, DesignScenario};
use crate::estimate::lmi::LmiError;
use serde::Serialize;

type Periodic = Vec<Vec<Vec<f64>>>;

/// The document.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct DesignReport {
    pub scenario: String,
    pub method: String,
    pub case: Option<String>,
    pub residuals: String,
    pub status: String,
    pub gamma: Option<f64>,
    pub claimed_gamma: Option<f64>,
    pub search: Option<String>,
    pub l: Option<Periodic>,
    pub v: Option<Periodic>,
    pub spectral_radius: Option<f64>,
    pub l2_gain: Option<f64>,
    pub worst_margin: Option<f64>,
    pub feasp_t: Option<f64>,
    pub psd_cones: Option<Vec<usize>>,
    pub solves: usize,
    pub solve_seconds: f64,
    pub error: Option<String>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl DesignReport {
    fn empty(s: &DesignScenario, status: &str) -> Self {
        DesignReport {
            scenario: s.name.clone(),
            method: s.method.name().to_string(),
            case: s.case.map(|c| format!("{c:?}")),
            residuals: format!("{:?}", s.model.residuals),
            status: status.to_string(),
            gamma: None,
            claimed_gamma: s.case.map(ThesisCase::claimed_gamma),
            search: None,
            l: None,
            v: None,
            spectral_radius: None,
            l2_gain: None,
            worst_margin: None,
            feasp_t: None,
            psd_cones: None,
            solves: 0,
            solve_seconds: 0.0,
            error: None,
        }
    }

    fn with_gains(mut self, gains: &Gains, ver: &Verification) -> Self {
        self.l = Some(periodic(&gains.l));
        self.v = Some(periodic(&gains.v));
        self.spectral_radius = Some(ver.spectral_radius);
        self.l2_gain = finite(ver.l2_gain);
        self
    }

    /// Runs the scenario's design and reports it; `on_trial` sees every solve of a `γ`
    /// search ([`design_observed`]).
    ///
    /// # Errors
    /// [`DesignError`]s that are not an answer of the solver (bad settings, gains that do
    /// not fit, a failing l2-gain computation); solver outcomes (infeasible, no answer, not
    /// verified) are reported in `status` and `error`.
    pub fn run(s: &DesignScenario, on_trial: &mut dyn FnMut(&GammaTrial)) -> Result<Self, DesignError> {
        let start = std::time::Instant::now();
        let mut r = match &s.method {
            DesignMethod::Reformulated(settings) => match design_observed(&s.model, settings, on_trial) {
                Ok(d) => {
                    let mut r = Self::empty(s, "feasible").with_gains(&d.gains, &d.verification);
                    r.gamma = Some(d.gamma);
                    r.search = Some(d.search.to_string());
                    r.worst_margin = Some(d.report.worst_margin);
                    r.solves = d.solves();
                    r.psd_cones = Some(d.report.cones);
                    r
                }
                Err(e) => {
                    let status = match &e {
                        DesignError::Lmi(LmiError::Infeasible { .. }) => "infeasible",
                        DesignError::Lmi(LmiError::Unknown { .. } | LmiError::Verification { .. }) => "no_answer",
                        DesignError::NotVerified { .. } => "not_verified",
                        _ => return Err(e),
                    };
                    let mut r = Self::empty(s, status);
                    r.gamma = settings.gamma;
                    r.error = Some(e.to_string());
                    r
                }
            },
            DesignMethod::Literal(settings) => {
                let out = literal(&s.model, settings)?;
                let status = match &out.solve {
                    Ok(_) => "feasible_unverified",
                    Err(LmiError::Infeasible { .. }) => "infeasible",
                    Err(_) => "no_answer",
                };
                let mut r = Self::empty(s, status).with_gains(&out.gains, &out.verification);
                r.solves = 1;
                if let Ok(rep) = &out.solve {
                    r.worst_margin = Some(rep.worst_margin);
                    r.psd_cones = Some(rep.cones.clone());
                    // The printed LMIs certify gamma only through the exact check.
                    if out.verification.l2_gain <= settings.gamma.unwrap_or(f64::INFINITY) {
                        r.status = "feasible".to_string();
                    }
                }
                r.error = out.solve.as_ref().err().map(|e| e.to_string());
                r.gamma = settings.gamma;
                r.feasp_t = Some(out.feasp_t);
                r
            }
            DesignMethod::Printed(_) => {
                let printed = s.printed_gains()?;
                let mut r = Self::empty(s, "printed").with_gains(&printed.gains, &printed.verification);
                r.gamma = printed.gamma;
                r
            }
        };
        r.solve_seconds = start.elapsed().as_secs_f64();
        Ok(r)
    }
}
