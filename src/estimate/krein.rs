//! Krein-space H-infinity fault estimation: Algorithm 1 (Chapter 4) and the recursion it
//! shares with the fault-augmented estimator of [`super::krein_augmented`].
//!
//! # The recursion
//!
//! Both estimators are instances of one Krein-space filter for a theta-periodic model
//!
//! ```text
//!   z(k, j+1) = A z + B u + g + G η ,     η: all unknown inputs, <η, η> = I
//!   y(k, j)   = H z + J η                 (the delivered measurements y_s)
//!   s(k, j)   = L z + T η                 (the signal to estimate: the fault)
//! ```
//!
//! with criterion (4.1): `Σ |ŝ - s|² < γ² (|z(0,0)|²_{Π0⁻¹} + Σ |η|²)`. Stacking `y` and
//! the fictitious observation `ŝ = s + v_f`, `<v_f, v_f> = -γ² I`, (4.15) gives
//!
//! ```text
//!   R = [Θ  S ]     Θ = H P Hᵀ + J Jᵀ                      (4.16)
//!       [Sᵀ V ]     S = H P Lᵀ + J Tᵀ,  V = L P Lᵀ + T Tᵀ - γ² I
//!   R = M Λ Mᵀ,     M = [I 0; Sᵀ Θ⁻¹ I],  Λ = diag(Θ, Ξ),  Ξ = V - Sᵀ Θ⁻¹ S   (4.18)
//! ```
//!
//! and the estimator exists if and only if `Θ > 0` and `Ξ < 0` at every step (4.26).
//! With `N = A P Hᵀ + G Jᵀ`, `Q = A P Lᵀ + G Tᵀ`, `K = N Θ⁻¹` (4.25) and
//! `W = Q - N Θ⁻¹ S`:
//!
//! ```text
//!   ŝ(k, j)       = L ẑ + Sᵀ Θ⁻¹ ỹ ,          ỹ = y - H ẑ                (4.17), (4.19)
//!   ẑ(k, j+1|j)   = A ẑ + B u + g + K ỹ                                    (4.23)
//!   P(k, j+1)     = A P Aᵀ + G Gᵀ - N Θ⁻¹ Nᵀ + W (-Ξ)⁻¹ Wᵀ                (4.24)
//! ```
//!
//! The last line is `A P Aᵀ + G Gᵀ - [N Q] R⁻¹ [N Q]ᵀ` evaluated through the triangular
//! factorisation of `R` (Cholesky factors of `Θ` and `-Ξ`, no explicit inverse). (The
//! thesis prints `M` with `-F̄ᵀΘ⁻¹`: that is `M⁻¹`; the factorisation above is the one
//! that reproduces `R`.) For Algorithm 1 (`H = C̄`, `J = [D̄_d F̄_f]`, `L = 0`,
//! `T = [0 I]`) these are exactly (4.15)-(4.25).
//!
//! # Known inputs
//!
//! The known input enters by superposition (4.10)-(4.11): the filter propagates the
//! known-input response `x_u` of the model separately, estimates the state `x_d` driven
//! by the unknown inputs from `y_d = y - H x_u`, and reports `x̂ = x_u + x̂_d`.
//!
//! # Conditions, defined behaviour
//!
//! The conditions (4.26) are checked at every step. A violated condition is recorded
//! ([`Violation`]: which step, which condition, by how much) and the step goes on:
//! * `Θ` not positive definite (a zero row, e.g. the literal (6.5) loss form): the rows
//!   with a non-positive pivot are dropped for this step, a time update for them
//!   (reading 6);
//! * `Ξ` not negative definite (γ below what the step needs): the step uses the smallest
//!   `γ' > γ` with `Ξ(γ') <= -δ I`, `δ = 1e-9 max(1, γ²)`, so `P` stays positive
//!   definite and the estimate finite. The output reports the `γ` used.
//!
//! A measurement that is absent (`None`) or not finite is treated as lost for this step
//! (reading 6), so a NaN never reaches the state.
//!
//! # Riccati horizon (reading 7)
//!
//! [`Horizon::Continuous`] runs one recursion from `P(0,0) = Π0`;
//! [`Horizon::ResetPerPeriod`] restarts `P(k, 0) = Π0` at every period, following the sums
//! over one period in (4.17) and (4.20).

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// One unit `j` of the estimation model. `L`, `T` have one row per fault channel
/// *estimated at this unit* (`targets`); the other channels keep their last estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinStep {
    /// `A(j)`, `n x n`.
    pub a: DMatrix<f64>,
    /// `B(j)`, `n x q` (known input).
    pub b: DMatrix<f64>,
    /// `g(j)`, known constant input.
    pub g: DVector<f64>,
    /// `G(j)`, `n x p` (unknown inputs, unit weight).
    pub gw: DMatrix<f64>,
    /// `H(j)`, `m(j) x n`.
    pub h: DMatrix<f64>,
    /// `J(j)`, `m(j) x p`.
    pub j: DMatrix<f64>,
    /// `L(j)`, `r(j) x n`.
    pub l: DMatrix<f64>,
    /// `T(j)`, `r(j) x p`.
    pub t: DMatrix<f64>,
    /// Fault channel of each row of `L(j)`.
    pub targets: Vec<usize>,
}

/// A theta-periodic estimation model.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinModel {
    /// One step per unit.
    pub steps: Vec<KreinStep>,
    /// Number of fault channels.
    pub channels: usize,
}

/// Riccati horizon (reading 7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Horizon {
    /// One recursion from `P(0,0) = Π0`.
    #[default]
    Continuous,
    /// `P(k, 0) = Π0` at every period start.
    ResetPerPeriod,
}

/// Settings of the filter.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinSettings {
    /// Performance level `γ` of (4.1).
    pub gamma: f64,
    /// `Π0` (`n x n`, positive definite).
    pub pi0: DMatrix<f64>,
    /// Initial state estimate `ẑ(0, 0|-1)`.
    pub z0: DVector<f64>,
    /// Riccati horizon.
    pub horizon: Horizon,
}

/// Which condition of (4.26) failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    /// `Θ(k, j) > 0`.
    ThetaPositive,
    /// `Ξ(k, j) < 0`.
    XiNegative,
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Condition::ThetaPositive => "Theta > 0",
            Condition::XiNegative => "Xi < 0",
        })
    }
}

/// A violated condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Violation {
    /// Period `k`.
    pub k: u64,
    /// Unit `j`.
    pub j: usize,
    /// The condition.
    pub condition: Condition,
    /// By how much: the smallest eigenvalue of `Θ` (<= 0) or the largest of `Ξ` (>= 0).
    pub amount: f64,
}

/// What one step produces.
#[derive(Debug, Clone, PartialEq)]
pub struct StepOutput {
    /// Fault estimate of every channel (channels not estimated at this unit keep their
    /// last value).
    pub f_hat: DVector<f64>,
    /// Which channels were estimated at this step.
    pub fresh: Vec<bool>,
    /// State estimate `x̂(k, j|j-1)` used in this step (known-input part included).
    pub z_hat: DVector<f64>,
    /// Innovation `ỹ` of the rows used.
    pub innovation: DVector<f64>,
    /// The `γ` this step used (> settings' γ only after a violated `Ξ < 0`).
    pub gamma_used: f64,
    /// Violations found in this step.
    pub violations: Vec<Violation>,
}

/// Running Krein-space estimator.
#[derive(Debug, Clone)]
pub struct KreinFilter {
    model: KreinModel,
    settings: KreinSettings,
    p: DMatrix<f64>,
    x_d: DVector<f64>,
    x_u: DVector<f64>,
    f_hat: DVector<f64>,
    k: u64,
    j: usize,
}

/// Relative tolerance for a pivot of `Θ` to count as positive.
const PIVOT_TOL: f64 = 1e-12;

/// Cholesky of a symmetric matrix, or `None` if it is not positive definite.
fn cholesky(m: &DMatrix<f64>) -> Option<Cholesky<f64, Dyn>> {
    if m.nrows() == 0 {
        return Cholesky::new(DMatrix::zeros(0, 0));
    }
    Cholesky::new(m.clone()).filter(|c| c.l_dirty().diagonal().iter().all(|d| d.is_finite() && *d > 0.0))
}

fn min_eig(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return f64::INFINITY;
    }
    m.clone().symmetric_eigenvalues().min()
}

impl KreinFilter {
    /// A filter at `(k, j) = (0, 0)` with `P = Π0`, `x̂ = z0`.
    ///
    /// # Panics
    /// If `Π0` or `z0` do not match the model's state size (callers build both from one
    /// model).
    pub fn new(model: KreinModel, settings: KreinSettings) -> Self {
        let n = model.steps[0].a.nrows();
        assert_eq!(settings.pi0.shape(), (n, n), "Pi0 size");
        assert_eq!(settings.z0.len(), n, "z0 size");
        KreinFilter {
            p: settings.pi0.clone(),
            x_d: settings.z0.clone(),
            x_u: DVector::zeros(n),
            f_hat: DVector::zeros(model.channels),
            model,
            settings,
            k: 0,
            j: 0,
        }
    }

    /// The model.
    pub fn model(&self) -> &KreinModel {
        &self.model
    }

    /// The current `(k, j)`.
    pub fn position(&self) -> (u64, usize) {
        (self.k, self.j)
    }

    /// The settings the filter started from.
    pub fn settings(&self) -> &KreinSettings {
        &self.settings
    }

    /// The Riccati matrix `P(k, j)`.
    pub fn p(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// One step of Algorithm 1 (generalised, see the module docs) at the current unit.
    ///
    /// `y[r]` is row `r` of `y_s(k, j)` (`None` or non-finite: lost), `u` the known
    /// input of this step.
    ///
    /// # Panics
    /// If `y` or `u` have the wrong length for this unit (a caller bug, not data).
    pub fn step(&mut self, y: &[Option<f64>], u: &DVector<f64>) -> StepOutput {
        let j = self.j;
        if j == 0 && self.k > 0 && self.settings.horizon == Horizon::ResetPerPeriod {
            self.p = self.settings.pi0.clone();
        }
        let st = &self.model.steps[j];
        assert_eq!(y.len(), st.h.nrows(), "measurement rows at unit {j}");
        let mut violations = Vec::new();
        // Rows delivered at this step (reading 6 for the others).
        let mut rows: Vec<usize> = (0..y.len()).filter(|&r| y[r].is_some_and(f64::is_finite)).collect();
        let p = &self.p;
        let (theta_full, h_full) = loop {
            let h = st.h.select_rows(rows.iter());
            let jm = st.j.select_rows(rows.iter());
            let theta = &h * p * h.transpose() + &jm * jm.transpose();
            if cholesky(&theta).is_some() {
                break (theta, h);
            }
            // Θ not positive definite: record, drop rows with a non-positive pivot.
            violations.push(Violation { k: self.k, j, condition: Condition::ThetaPositive, amount: min_eig(&theta) });
            let scale = theta.diagonal().amax().max(1.0);
            let keep: Vec<usize> =
                rows.iter().enumerate().filter(|(i, _)| theta[(*i, *i)] > PIVOT_TOL * scale).map(|(_, &r)| r).collect();
            rows = if keep.len() < rows.len() { keep } else { Vec::new() };
        };
        let jm = st.j.select_rows(rows.iter());
        let chol_theta = cholesky(&theta_full).expect("checked above");
        let y_d = DVector::from_iterator(rows.len(), rows.iter().map(|&r| y[r].unwrap_or(0.0))) - &h_full * &self.x_u;
        let innovation = &y_d - &h_full * &self.x_d;

        // Fault rows (4.16)-(4.18).
        let s = &h_full * p * st.l.transpose() + &jm * st.t.transpose();
        let th_inv_s = chol_theta.solve(&s);
        let v0 = &st.l * p * st.l.transpose() + &st.t * st.t.transpose();
        let st_th_s = s.transpose() * &th_inv_s;
        let mut gamma = self.settings.gamma;
        let xi_at = |g: f64| &v0 - DMatrix::identity(v0.nrows(), v0.ncols()) * (g * g) - &st_th_s;
        let mut xi = xi_at(gamma);
        let xi_max = -min_eig(&(-&xi));
        if xi.nrows() > 0 && (xi_max >= 0.0 || xi_max.is_nan()) {
            violations.push(Violation { k: self.k, j, condition: Condition::XiNegative, amount: xi_max });
            // Smallest γ' with Ξ(γ') <= -δ I: γ'² = γ² + λmax(Ξ(γ)) + δ.
            let delta = 1e-9 * (gamma * gamma).max(1.0);
            gamma = (gamma * gamma + xi_max + delta).sqrt();
            xi = xi_at(gamma);
        }
        let neg_xi = -&xi;
        let chol_xi = cholesky(&neg_xi);

        // Estimate (4.19) and state update (4.23).
        let th_inv_innov = chol_theta.solve(&innovation);
        let s_hat = &st.l * (&self.x_u + &self.x_d) + s.transpose() * &th_inv_innov;
        let mut fresh = vec![false; self.model.channels];
        for (row, &c) in st.targets.iter().enumerate() {
            self.f_hat[c] = s_hat[row];
            fresh[c] = true;
        }
        let z_hat = &self.x_u + &self.x_d;
        let n_mat = &st.a * p * h_full.transpose() + &st.gw * jm.transpose();
        let q_mat = &st.a * p * st.l.transpose() + &st.gw * st.t.transpose();
        let k_gain = chol_theta.solve(&n_mat.transpose()).transpose();
        let x_d_next = &st.a * &self.x_d + &k_gain * &innovation;
        let x_u_next = &st.a * &self.x_u + &st.b * u + &st.g;

        // Riccati (4.24) through the factors of Θ and -Ξ.
        let mut p_next = &st.a * p * st.a.transpose() + &st.gw * st.gw.transpose() - &k_gain * n_mat.transpose();
        if let Some(cx) = chol_xi.filter(|_| q_mat.ncols() > 0) {
            let w = &q_mat - &k_gain * &s;
            p_next += &w * cx.solve(&w.transpose());
        }
        let p_next = (&p_next + p_next.transpose()) * 0.5;

        self.p = p_next;
        self.x_d = x_d_next;
        self.x_u = x_u_next;
        self.j += 1;
        if self.j == self.model.steps.len() {
            self.j = 0;
            self.k += 1;
        }
        StepOutput { f_hat: self.f_hat.clone(), fresh, z_hat, innovation, gamma_used: gamma, violations }
    }

    /// Runs only the Riccati recursion (no data) for up to `periods` periods. The
    /// recursion does not depend on the data, so this decides (4.26) for a run of that
    /// length. With `stationary_tol`, it stops as soon as `P(k, 0)` has converged,
    /// `max|P(k+1, 0) - P(k, 0)| <= tol max|P(k, 0)|`: above the infinite-horizon `γ` the
    /// periodic Riccati recursion has a stationary solution, and then (4.26) holds for
    /// every run length.
    pub fn run_riccati(
        model: &KreinModel,
        settings: &KreinSettings,
        periods: u64,
        stationary_tol: Option<f64>,
    ) -> RiccatiOutcome {
        let mut f = KreinFilter::new(
            model.clone(),
            KreinSettings { z0: DVector::zeros(settings.z0.len()), ..settings.clone() },
        );
        let zeros: Vec<Vec<Option<f64>>> = model.steps.iter().map(|s| vec![Some(0.0); s.h.nrows()]).collect();
        let u: Vec<DVector<f64>> = model.steps.iter().map(|s| DVector::zeros(s.b.ncols())).collect();
        for k in 0..periods {
            let start = f.p.clone();
            for j in 0..model.steps.len() {
                if let Some(v) = f.step(&zeros[j], &u[j]).violations.first() {
                    return RiccatiOutcome::Violated(*v);
                }
            }
            if let Some(tol) = stationary_tol {
                if (&f.p - &start).amax() <= tol * start.amax() {
                    return RiccatiOutcome::Stationary { periods: k + 1 };
                }
            }
        }
        RiccatiOutcome::Completed
    }

    /// The first violated condition of (4.26) over `periods` periods at the settings'
    /// `γ`, if any ([`Self::run_riccati`] without the stationarity test).
    pub fn first_violation(model: &KreinModel, settings: &KreinSettings, periods: u64) -> Option<Violation> {
        match KreinFilter::run_riccati(model, settings, periods, None) {
            RiccatiOutcome::Violated(v) => Some(v),
            _ => None,
        }
    }
}

/// How a data-free Riccati run ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RiccatiOutcome {
    /// A condition of (4.26) failed.
    Violated(Violation),
    /// `P(k, 0)` converged after this many periods.
    Stationary {
        /// Periods run.
        periods: u64,
    },
    /// All periods ran without violation (and without convergence, if it was tested).
    Completed,
}

/// Fault channels that act at unit `j`: non-zero columns of `[Ē_f(j); F̄_f(j)]`
/// (reading 4: `Ξ` is evaluated on these only).
pub fn active_channels(ef: &DMatrix<f64>, ff: &DMatrix<f64>) -> Vec<usize> {
    (0..ff.ncols()).filter(|&c| ef.column(c).iter().chain(ff.column(c).iter()).any(|v| *v != 0.0)).collect()
}

/// Algorithm 1's estimation model on the integrated model (3.26): `z = x̄`,
/// `η = [w; f]`, `H = C̄`, `J = [D̄_d F̄_f]`, `L = 0`, `T` = the rows of `I` of the
/// channels active at `j`.
pub fn algorithm1_model(m: &crate::periodic::integrated::IntegratedModel) -> KreinModel {
    let channels = m.ff[0].ncols();
    let steps = (0..m.theta())
        .map(|j| {
            let n = m.a[j].nrows();
            let nw = m.bd[j].ncols();
            let targets = active_channels(&m.ef[j], &m.ff[j]);
            let mut gw = DMatrix::zeros(n, nw + channels);
            gw.columns_mut(0, nw).copy_from(&m.bd[j]);
            gw.columns_mut(nw, channels).copy_from(&m.ef[j]);
            let rows = m.c[j].nrows();
            let mut jm = DMatrix::zeros(rows, nw + channels);
            jm.columns_mut(0, nw).copy_from(&m.dd[j]);
            jm.columns_mut(nw, channels).copy_from(&m.ff[j]);
            let mut t = DMatrix::zeros(targets.len(), nw + channels);
            for (r, &c) in targets.iter().enumerate() {
                t[(r, nw + c)] = 1.0;
            }
            KreinStep {
                a: m.a[j].clone(),
                b: m.b[j].clone(),
                g: m.affine[j].clone(),
                gw,
                h: m.c[j].clone(),
                j: jm,
                l: DMatrix::zeros(targets.len(), n),
                t,
                targets,
            }
        })
        .collect();
    KreinModel { steps, channels }
}

/// Smallest `γ` (to `tol`) in `[lo, hi]` for which (4.26) holds over `periods` periods,
/// by bisection on [`KreinFilter::first_violation`] (feasibility is monotone in `γ`).
/// Returns `None` if even `hi` fails; also returns the violation just below the result.
pub fn gamma_min(
    model: &KreinModel,
    settings: &KreinSettings,
    periods: u64,
    lo: f64,
    hi: f64,
    tol: f64,
) -> Option<(f64, Option<Violation>)> {
    let fails = |g: f64| KreinFilter::first_violation(model, &KreinSettings { gamma: g, ..settings.clone() }, periods);
    let g = bisect(lo, hi, tol, |g| fails(g).is_none())?;
    Some((g, fails(g - tol)))
}

/// The infinite-horizon `γ` (to `tol`): the smallest `γ` in `[lo, hi]` at which the
/// periodic Riccati recursion reaches a stationary solution (relative change per period
/// below `stationary_tol`) within `max_periods` periods without violating (4.26).
/// Above it, the conditions hold for runs of any length.
pub fn gamma_stationary(
    model: &KreinModel,
    settings: &KreinSettings,
    max_periods: u64,
    stationary_tol: f64,
    lo: f64,
    hi: f64,
    tol: f64,
) -> Option<f64> {
    bisect(lo, hi, tol, |g| {
        let s = KreinSettings { gamma: g, ..settings.clone() };
        matches!(
            KreinFilter::run_riccati(model, &s, max_periods, Some(stationary_tol)),
            RiccatiOutcome::Stationary { .. }
        )
    })
}

/// Smallest `x` in `[lo, hi]` (to `tol`) with `ok(x)`, for a monotone `ok`; `None` if
/// `ok(hi)` is false.
fn bisect(lo: f64, hi: f64, tol: f64, ok: impl Fn(f64) -> bool) -> Option<f64> {
    if !ok(hi) {
        return None;
    }
    if ok(lo) {
        return Some(lo);
    }
    let (mut lo, mut hi) = (lo, hi);
    while hi - lo > tol {
        let mid = 0.5 * (lo + hi);
        if ok(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}
