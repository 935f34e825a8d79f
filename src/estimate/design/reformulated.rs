//! The reformulated design with the slack `G(j)` (reading 9), solved in the smaller form
//! (docs/design-reformulation.md), `γ` minimised or bisected, and verified.

use super::lmis::{brl_reduced, reduced, region, stored_rows, variables, Gamma, Reduced};
use super::{DesignError, FaultBufferModel, Gains, LyapunovStructure, Verification};
use crate::estimate::lmi::{ChordalMerge, Expr, LmiError, LmiSettings, MatrixVar, Objective, Problem, Report, Sense};
use crate::estimate::periodic_norm::NormSettings;
use nalgebra::DMatrix;
use std::time::Instant;

/// Settings of [`design`].
#[derive(Debug, Clone, PartialEq)]
pub struct DesignSettings {
    /// `Some(γ)`: find gains for this `γ`; `None`: minimise `γ` (the smaller form of
    /// docs/design-reformulation.md).
    pub gamma: Option<f64>,
    /// A bound `r < 1` on the spectral radius of the error monodromy `Φ_e` (reading 10);
    /// `None` for none beyond stability.
    pub spectral_radius: Option<f64>,
    /// The scale `s > 0` of the fault coordinates of `Step` (an exact change of
    /// coordinates); `None`: 1. [`FaultBufferModel::fault_scale`] (the largest `|E_d,f|`
    /// or `|F_d,f|`) is the natural choice; the three-tank's four cases solve with 1.
    pub fault_scale: Option<f64>,
    /// Which entries of `P(j)` are decisions: full (`method: reformulated`) or blocks along
    /// the sub-systems (`method: structured`, [`LyapunovStructure`]). Default full.
    pub structure: LyapunovStructure,
    /// Relative width at which the bisection on `γ` stops (`γ_hi / γ_lo <= 1 + tol`).
    /// Default `0.02`.
    pub bisection_tol: f64,
    /// The LMI solver's settings.
    pub lmi: LmiSettings,
}

impl Default for DesignSettings {
    /// `γ` minimised, no bound on `ρ(Φ_e)`, fault scale 1, bisection to 2 %, default LMI
    /// settings without clarabel's iterative refinement (every answer of [`design`] is
    /// checked, by the exact l2 gain and at a fixed `γ` by the LMI layer's eigenvalues, and
    /// refinement is about 40 % of the Theorem 2 solve), with one factorisation thread
    /// (the three-tank's KKT systems, about 1,800 rows, gain nothing from a second core;
    /// BENCHMARKS.md) and clarabel's parent-child merge of cliques (its clique-graph merge
    /// ran for over five minutes on the three-tank chain with a block-diagonal `P(j)`).
    fn default() -> Self {
        DesignSettings {
            gamma: None,
            spectral_radius: None,
            fault_scale: None,
            structure: LyapunovStructure::Full,
            bisection_tol: 0.02,
            lmi: LmiSettings {
                iterative_refinement: false,
                threads: 1,
                chordal_merge: ChordalMerge::ParentChild,
                ..LmiSettings::default()
            },
        }
    }
}

/// How `γ` was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GammaSearch {
    /// Given by the caller.
    Fixed,
    /// The LMI minimum of `γ` (one solve; its gains passed the exact check, the LMIs hold at
    /// clarabel's point to its accuracy: [`Report::worst_margin`] may be slightly positive).
    Minimised,
    /// Bisection over fixed-`γ` solves (the minimisation had no verified answer).
    Bisection,
}

impl std::fmt::Display for GammaSearch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            GammaSearch::Fixed => "fixed",
            GammaSearch::Minimised => "minimised",
            GammaSearch::Bisection => "bisection",
        })
    }
}

/// One solve of a search, and what came of it.
#[derive(Debug, Clone, PartialEq)]
pub struct GammaTrial {
    /// The `γ` tried (NaN for a minimisation).
    pub gamma: f64,
    /// `Ok((worst margin, exact l2 gain))` where the gains passed the LMI layer's and the
    /// exact check, or the solver's or the check's error as text.
    pub outcome: Result<(f64, f64), String>,
    /// Wall-clock time of the solve and its check, seconds.
    pub seconds: f64,
}

/// A verified design of the reformulation.
#[derive(Debug, Clone)]
pub struct Design {
    /// The certified bound on the l2 gain: the LMIs' `γ`, given or minimised (minimised,
    /// the exact l2 gain of the gains wherever that exceeds clarabel's `γ`, by at most
    /// [`DesignSettings::bisection_tol`] relative); after a bisection, the least exact l2
    /// gain of its verified solves (their LMI levels lie above it, and no level within the
    /// tolerance below it had a verified solve).
    pub gamma: f64,
    /// How `γ` was found.
    pub search: GammaSearch,
    /// Every solve of the search in order, the one that gave the gains included (empty for
    /// [`GammaSearch::Fixed`]): minimisations as `γ = NaN`, fixed-`γ` solves.
    pub trials: Vec<GammaTrial>,
    /// The fault scale `s` used.
    pub fault_scale: f64,
    /// The gains `Q = T^{-1} G^{-1} Z`.
    pub gains: Gains,
    /// Their exact figures: `l2_gain <= gamma`, `spectral_radius` below the bound.
    pub verification: Verification,
    /// The report of the solve that gave the gains (status, iterations, worst margin).
    pub report: Report,
    /// Wall-clock time of building, solving (all solves of the search) and verifying, seconds.
    pub solve_seconds: f64,
}

impl Design {
    /// The number of LMI solves: those of the search, or the one at a fixed `γ`.
    pub fn solves(&self) -> usize {
        self.trials.len().max(1)
    }
}

/// How `γ` enters one solve of [`solve_reformulated`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Level {
    /// `γ` given: the inputs scaled by `1/γ`, the LMI layer checks the point.
    Fixed(f64),
    /// `μ = γ²` a decision, minimised: clarabel's point unchecked, for [`design`]'s exact
    /// check.
    Minimised,
}

/// One solve of the reformulated LMIs (the smaller form of docs/design-reformulation.md) in the coordinates of
/// [`super::lmis::Step`] with scale `s` and `P(j)`, `P_r(j)` restricted to `structure`: `γ` fixed (checked by the LMI layer) or minimised (clarabel's
/// point unchecked, for [`design`]'s exact check); returns `γ`, the gains in the original
/// coordinates and the report.
pub(super) fn solve_reformulated(
    model: &FaultBufferModel,
    s: f64,
    level: Level,
    rho: Option<f64>,
    structure: LyapunovStructure,
    lmi: &LmiSettings,
) -> Result<Found, DesignError> {
    let theta = model.theta();
    let steps: Vec<Reduced> = (0..theta).map(|j| reduced(model, j, s)).collect();
    let p_masks: Vec<DMatrix<bool>> = steps
        .iter()
        .enumerate()
        .map(|(j, r)| match structure.mask(model, j) {
            Some(m) => r.p_mask.zip_map(&m, |live, free| live && free),
            None => r.p_mask.clone(),
        })
        .collect();
    let mut problem = Problem::new();
    let vars = variables(&mut problem, model, "Z", Some(&p_masks))?;
    // `γ` given (inputs scaled by 1/γ, last block -I) or `μ = γ²` a decision.
    let (mu, scale) = match level {
        Level::Fixed(g) => (None, g),
        Level::Minimised => (Some(problem.scalar("gamma^2")), 1.0),
    };
    let (last, input_scale) = (mu.map_or(Gamma::Fixed(1.0), Gamma::Variable), 1.0 / scale);
    // Rows of each BRL eliminated with their entry of G (none with a bound: G is shared).
    let stored: Vec<Vec<usize>> = (0..theta)
        .map(|j| if rho.is_some() { Vec::new() } else { stored_rows(model, j, &steps[(j + 1) % theta]) })
        .collect();
    let slack: Vec<MatrixVar> = (0..theta)
        .map(|j| {
            let mask = model.slack_mask(j);
            let free = DMatrix::from_fn(mask.nrows(), mask.ncols(), |r, c| mask[(r, c)] && !stored[j].contains(&r));
            problem.full_structured(&format!("G({j})"), &free)
        })
        .collect();
    let p_r: Vec<MatrixVar> = match rho {
        Some(_) => (0..theta)
            .map(|j| problem.symmetric_structured(&format!("P_r({j})"), &p_masks[j]))
            .collect::<Result<_, _>>()?,
        None => Vec::new(),
    };
    for (j, &g) in slack.iter().enumerate() {
        let (red, next) = (&steps[j], &steps[(j + 1) % theta]);
        let p_next = vars.p[(j + 1) % theta];
        let f = brl_reduced(model, &vars, j, (red, next), (p_next, vars.p[j], g), &stored[j], (last, input_scale));
        problem.constrain(&format!("BRL j={j}"), f, Sense::NegativeDefinite)?;
        if let Some(r) = rho {
            // P_r(j+1) - G - G^T (P_r is 0 on dead states) and S P_r(j) S^T.
            let top = Expr::var(p_r[(j + 1) % theta]) - Expr::var(g).he();
            let p = Expr::term(&red.select, p_r[j], &red.select.transpose());
            let a = (&red.step.a0, &red.step.a1);
            let beta = r.powf(1.0 / theta as f64);
            let f = region(model, &vars, j, top, a, p, &|m| gm(g, m), beta);
            problem.constrain(&format!("rho j={j}"), f, Sense::NegativeDefinite)?;
        }
    }
    let (solution, gamma) = match mu {
        Some(mu) => {
            problem.minimize(&Objective::new().scalar(mu, 1.0))?;
            let solution = problem.solve_last_iterate(lmi)?;
            let gamma = solution.scalar(mu).max(0.0).sqrt();
            (solution, gamma)
        }
        None => (problem.solve(lmi)?, scale),
    };
    let mut gains = Gains { l: Vec::with_capacity(theta), v: Vec::with_capacity(theta) };
    for (j, &g) in slack.iter().enumerate() {
        let (n1, nf1) = model.dims((j + 1) % theta);
        let mut z = DMatrix::zeros(n1 + nf1, model.c[j].nrows());
        z.rows_mut(0, n1).copy_from(solution.value(vars.l[j]));
        z.rows_mut(n1, nf1).copy_from(solution.value(vars.v[j]));
        // G(j) with its eliminated entries, `c_p` (`brl_reduced`).
        let mut g_value = solution.value(g).clone();
        let next = &steps[(j + 1) % theta];
        stored[j].iter().for_each(|&p| g_value[(p, p)] = next.p_dead[(p, p)]);
        let q = g_value.lu().solve(&z).ok_or_else(|| {
            // The BRL gives G + G^T > P(j+1) > 0, so G is non-singular where it holds.
            LmiError::Unknown { status: format!("{}: G({j}) is singular", solution.report.status), iterations: 0 }
        })?;
        // Q = T(j+1)^-1 Q': L = L', V = V' / s.
        gains.l.push(q.rows(0, n1).zip_map(&model.l_mask[j], |v, free| if free { v } else { 0.0 }));
        gains.v.push(q.rows(n1, nf1).zip_map(&model.v_mask[j], |v, free| if free { v / s } else { 0.0 }));
    }
    Ok((gamma, gains, solution.report))
}

/// Whether a solver error means "no verified answer at this `γ`" (the bisection moves up)
/// rather than a bug or bad input (the search stops).
fn no_answer(e: &DesignError) -> bool {
    matches!(
        e,
        DesignError::Lmi(LmiError::Infeasible { .. } | LmiError::Unknown { .. } | LmiError::Verification { .. })
    )
}

/// The reformulated design ([`super`], reading 9): slack `G(j)` block diagonal over the
/// samples, gain pattern kept, `P(j)` full or structured ([`DesignSettings::structure`]),
/// `γ` fixed or minimised, optional bound on `ρ(Φ_e)`; verified by the exact l2 gain.
///
/// `γ` minimised: one solve with `μ = γ²` a decision (the smaller form of
/// docs/design-reformulation.md).
/// Its point is certified by the exact check, not by the LMI layer's eigenvalue check: at
/// the optimum the LMIs are active, and with `P(j)` spanning about `1e5` (the slow
/// bias/level mode) clarabel's absolute error can exceed the margin `eps` while the gains
/// pass the exact check; clarabel's last iterate is taken where it stalls short of its
/// tolerances ([`Problem::solve_last_iterate`]), and an exact l2 gain above clarabel's `γ`
/// by at most `bisection_tol` becomes the design's `γ` (`certify_minimised`). If the exact
/// check fails beyond that, or clarabel has no answer, a bisection on `log γ` over fixed-`γ`
/// solves, each checked by the LMI layer and then exactly: the upper end starts at 10 and
/// grows a hundredfold to `1e9` until a solve is verified; from then on the upper end is the
/// least exact l2 gain of the gains found, which can lie far below the level they were
/// solved at, and the search stops at `γ_hi / γ_lo <= 1 + bisection_tol`
/// (`Search::descend`), `γ_hi` the design's `γ`. A fixed-`γ` solve that fails for any
/// reason counts as "not feasible" there, so the design's l2 gain is at most
/// `1 + bisection_tol` times the LMI's optimum where the solver is reliable
/// ([`Design::trials`] lists the solves).
///
/// # Errors
/// [`DesignError::Lmi`] (infeasible, no answer); [`DesignError::Settings`] for `γ <= 0`, a
/// bound outside `(0, 1]`, a scale `<= 0` or a tolerance `<= 0`; [`DesignError::Norm`];
/// [`DesignError::NotVerified`] if the exact l2 gain of the gains exceeds `γ` or `ρ(Φ_e)`
/// exceeds the bound (or 1).
pub fn design(model: &FaultBufferModel, settings: &DesignSettings) -> Result<Design, DesignError> {
    design_observed(model, settings, &mut |_| {})
}

/// [`design`], calling `on_trial` after every solve of the search
/// (the progress of a long search).
///
/// # Errors
/// As [`design`].
pub fn design_observed(
    model: &FaultBufferModel,
    settings: &DesignSettings,
    on_trial: &mut dyn FnMut(&GammaTrial),
) -> Result<Design, DesignError> {
    if let Some(g) = settings.gamma.filter(|g| !(g.is_finite() && *g > 0.0)) {
        return Err(DesignError::Settings { field: "gamma", message: format!("must be > 0, got {g}") });
    }
    if let Some(r) = settings.spectral_radius.filter(|r| !(*r > 0.0 && *r <= 1.0)) {
        return Err(DesignError::Settings { field: "spectral_radius", message: format!("must be in (0, 1], got {r}") });
    }
    if let Some(s) = settings.fault_scale.filter(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(DesignError::Settings { field: "fault_scale", message: format!("must be > 0, got {s}") });
    }
    if !(settings.bisection_tol.is_finite() && settings.bisection_tol > 0.0) {
        let message = format!("must be > 0, got {}", settings.bisection_tol);
        return Err(DesignError::Settings { field: "bisection_tol", message });
    }
    let start = Instant::now();
    let mut search = Search {
        model,
        settings,
        s: settings.fault_scale.unwrap_or(1.0),
        rho: settings.spectral_radius,
        trials: Vec::new(),
        on_trial,
        since: start,
    };
    let (how, (gamma, gains, report), verification) = match settings.gamma {
        Some(g) => {
            let found = search.solve(Level::Fixed(g))?;
            let verification = certify(model, &found, search.rho, 0.0)?;
            (GammaSearch::Fixed, found, verification)
        }
        None => search.minimise()?,
    };
    Ok(Design {
        gamma,
        search: how,
        trials: search.trials,
        fault_scale: search.s,
        gains,
        verification,
        report,
        solve_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Verified levels just below the best gain in a row before [`Search::descend`] bisects: each
/// lowers the bracket's upper end by at least `(1 + tol)²`, a bisection step halves its log.
const DESCENT_STEPS: usize = 2;

/// A solve's `γ`, gains and report.
type Found = (f64, Gains, Report);

/// The search of [`design`] for `γ` minimised, and its record of trials.
struct Search<'a> {
    model: &'a FaultBufferModel,
    settings: &'a DesignSettings,
    /// The fault scale.
    s: f64,
    /// The bound on `ρ(Φ_e)`.
    rho: Option<f64>,
    trials: Vec<GammaTrial>,
    on_trial: &'a mut dyn FnMut(&GammaTrial),
    /// The end of the last trial (or the start).
    since: Instant,
}

impl Search<'_> {
    fn solve(&self, level: Level) -> Result<Found, DesignError> {
        let (m, st) = (self.model, self.settings);
        solve_reformulated(m, self.s, level, self.rho, st.structure, &st.lmi)
    }

    fn record(&mut self, gamma: f64, outcome: Result<(f64, f64), String>) {
        let trial = GammaTrial { gamma, outcome, seconds: self.since.elapsed().as_secs_f64() };
        (self.on_trial)(&trial);
        self.trials.push(trial);
        self.since = Instant::now();
    }

    /// Records a checked solve at `gamma` (NaN: the minimisation): `Some` where it passed,
    /// `None` where the solver or the exact check had no answer.
    fn checked(
        &mut self,
        gamma: f64,
        result: Result<(Found, Verification), DesignError>,
    ) -> Result<Option<(Found, Verification)>, DesignError> {
        match result {
            Ok(found) => {
                self.record(gamma, Ok((found.0 .2.worst_margin, found.1.l2_gain)));
                Ok(Some(found))
            }
            // The exact check failing on one solve's gains (rounding defeating the level-set
            // iteration) says nothing of the other levels.
            Err(e) if no_answer(&e) || matches!(e, DesignError::NotVerified { .. } | DesignError::Norm(_)) => {
                self.record(gamma, Err(e.to_string()));
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// `γ` minimised in one solve; failing that, the bracket and the bisection.
    fn minimise(&mut self) -> Result<(GammaSearch, Found, Verification), DesignError> {
        let tol = self.settings.bisection_tol;
        let minimised = self.solve(Level::Minimised).and_then(|f| certify_minimised(self.model, f, self.rho, tol));
        if let Some((found, verification)) = self.checked(f64::NAN, minimised)? {
            return Ok((GammaSearch::Minimised, found, verification));
        }
        let (lo, best) = self.bracket()?;
        let ((_, gains, report), verification) = self.descend(lo, best)?;
        Ok((GammaSearch::Bisection, (verification.l2_gain, gains, report), verification))
    }

    /// One fixed-`γ` solve, checked by the LMI layer and exactly, recorded.
    fn attempt(&mut self, g: f64) -> Result<Option<(Found, Verification)>, DesignError> {
        let result = self.solve(Level::Fixed(g)).and_then(|found| {
            let verification = certify(self.model, &found, self.rho, 0.0)?;
            Ok((found, verification))
        });
        self.checked(g, result)
    }

    /// The bracket: `γ_hi = 10, 1e3, ..` (two decades a step: the gains of a verified
    /// level are often far better than it, [`Self::descend`]) up to `1e9` until a fixed-`γ`
    /// solve is verified; returns `γ_lo = γ_hi / 100` (1 at first) and that solve.
    fn bracket(&mut self) -> Result<(f64, (Found, Verification)), DesignError> {
        let (mut lo, mut hi) = (1.0, 10.0);
        loop {
            if let Some(found) = self.attempt(hi)? {
                return Ok((lo, found));
            }
            if hi >= 1e9 {
                let status = self.trials.last().and_then(|t| t.outcome.clone().err()).unwrap_or_default();
                return Err(DesignError::Lmi(LmiError::Unknown {
                    status: format!("no verified solve for gamma in [10, 1e9]; last: {status}"),
                    iterations: 0,
                }));
            }
            lo = hi;
            hi *= 100.0;
        }
    }

    /// The bisection on `log γ` between `γ_lo`, a level without a verified solve, and
    /// `γ_hi`, the least exact l2 gain of the verified solves so far, until `γ_hi / γ_lo <=
    /// 1 + tol`; returns the solve of `γ_hi`. Where the last verified solve's gains beat its
    /// level by more than `tol` (the LMIs are loose there: on the N = 24 chain, gains solved
    /// at `γ = 1e5` have l2 gain `1.98e4`), the next level is just below `γ_hi`,
    /// `γ_hi / (1 + tol)`, which either lowers `γ_hi` again or ends the search; otherwise,
    /// and after [`DESCENT_STEPS`] such levels in a row were verified, the midpoint. Since
    /// the LMIs' feasibility is monotone in `γ`, no level below `γ_lo` is feasible, so a
    /// `γ_hi` that falls below `γ_lo` (gains better than any level the LMIs certify) ends
    /// the search too.
    fn descend(&mut self, mut lo: f64, mut best: (Found, Verification)) -> Result<(Found, Verification), DesignError> {
        let tol = self.settings.bisection_tol;
        let beats = |level: f64, found: &(Found, Verification)| found.1.l2_gain * (1.0 + tol) <= level;
        let mut hi = best.1.l2_gain;
        // Verified levels just below `γ_hi` in a row, and whether the last gains beat theirs.
        let (mut streak, mut below) = (0, beats(best.0 .0, &best));
        while hi / lo > 1.0 + tol {
            let descend = below && streak < DESCENT_STEPS;
            let level = if descend { hi / (1.0 + tol) } else { (lo * hi).sqrt() };
            match self.attempt(level)? {
                Some(found) => {
                    streak = if descend { streak + 1 } else { 0 };
                    below = beats(level, &found);
                    hi = found.1.l2_gain;
                    best = found;
                }
                None => {
                    lo = level;
                    below = false;
                }
            }
        }
        Ok(best)
    }
}

/// The exact check of [`design`]: the error system of the gains has `l2 gain <= γ`,
/// `ρ(Φ_e) < 1` and `ρ(Φ_e) <= r` for a bound `r`; `slack` admits an l2 gain up to
/// `γ (1 + slack)` (the minimised point, below), 0 elsewhere.
///
/// # Errors
/// [`DesignError::NotVerified`] if not; [`DesignError::Norm`], [`DesignError::Gain`] from
/// [`FaultBufferModel::verify`].
pub(super) fn certify(
    model: &FaultBufferModel,
    (gamma, gains, _): &Found,
    rho: Option<f64>,
    slack: f64,
) -> Result<Verification, DesignError> {
    let verification = model.verify(gains, &NormSettings::default())?;
    let r_e = verification.spectral_radius;
    if verification.l2_gain <= *gamma * (1.0 + slack) && r_e < 1.0 && rho.is_none_or(|r| r_e <= r) {
        Ok(verification)
    } else {
        Err(DesignError::NotVerified {
            gamma: *gamma,
            l2_gain: verification.l2_gain,
            spectral_radius: verification.spectral_radius,
        })
    }
}

/// The exact check of the minimised point, which admits an l2 gain above the LMI's `γ` by
/// at most the bisection's tolerance `tol` and then makes that gain the design's `γ`. At
/// the optimum the LMIs are active and clarabel meets them only to its tolerances, so the
/// exact l2 gain of its gains may exceed its `γ` slightly (by the rounding of BLAS); the
/// bisection could not certify a `γ` closer
/// to the optimum than `tol`, so these gains, with their exact l2 gain, are the better
/// answer.
///
/// # Errors
/// As [`certify`].
pub(super) fn certify_minimised(
    model: &FaultBufferModel,
    found: Found,
    rho: Option<f64>,
    tol: f64,
) -> Result<(Found, Verification), DesignError> {
    let verification = certify(model, &found, rho, tol)?;
    let (gamma, gains, report) = found;
    Ok(((gamma.max(verification.l2_gain), gains, report), verification))
}

/// `G M`: the slack times a constant of the error model.
pub(super) fn gm(g: MatrixVar, m: &DMatrix<f64>) -> Expr {
    Expr::right_mul(g, m)
}
