//! The running filter: one step (4.15)-(4.25) per unit, with the checks of (4.26).

use super::kernel::{add_to_diagonal, all, gemm, min_eig, UnitWork, PIVOT_TOL};
use super::{Condition, Horizon, KreinModel, KreinSettings, KreinStep, RiccatiOutcome, StepOutput, Violation};
use nalgebra::{DMatrix, DVector};
/// Running Krein-space estimator. Every step works in storage allocated by
/// [`KreinFilter::new`] (or [`KreinFilter::swap_model`]): a step allocates nothing unless
/// it records a violated condition (the report's eigenvalue).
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
    work: Vec<UnitWork>,
    ap: DMatrix<f64>,
    p_next: DMatrix<f64>,
    z_hat: DVector<f64>,
    x_next: DVector<f64>,
    fresh: Vec<bool>,
    violations: Vec<Violation>,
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
            work: model.steps.iter().map(UnitWork::new).collect(),
            ap: DMatrix::zeros(n, n),
            p_next: DMatrix::zeros(n, n),
            z_hat: DVector::zeros(n),
            x_next: DVector::zeros(n),
            fresh: vec![false; model.channels],
            violations: Vec::with_capacity(4),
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

    /// Swaps the model for another of the same shapes (a re-linearisation of the plant),
    /// keeping `P`, the state estimate and the position: the recursion goes on with the
    /// new matrices from the next step. Allocates the new model's work space.
    ///
    /// # Panics
    /// If a step of `model` differs in shape from the current one (a caller bug).
    pub fn swap_model(&mut self, model: KreinModel) {
        assert_eq!(model.steps.len(), self.model.steps.len(), "units per period");
        for (new, old) in model.steps.iter().zip(&self.model.steps) {
            assert_eq!((new.a.shape(), new.h.shape(), new.l.shape()), (old.a.shape(), old.h.shape(), old.l.shape()));
        }
        self.work = model.steps.iter().map(UnitWork::new).collect();
        self.model = model;
    }

    /// Entry `i` of the state estimate `x̂ = x̂_d + x̂_u` of the current step (before its
    /// update).
    pub fn state_entry(&self, i: usize) -> f64 {
        self.x_d[i] + self.x_u[i]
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

    /// One step of Algorithm 1 (generalised: the module docs of [`super`]) at the current unit.
    ///
    /// `y[r]` is row `r` of `y_s(k, j)` (`None` or non-finite: lost), `u` the known
    /// input of this step.
    ///
    /// # Panics
    /// If `y` or `u` have the wrong length for this unit (a caller bug, not data).
    pub fn step(&mut self, y: &[Option<f64>], u: &DVector<f64>) -> StepOutput<'_> {
        let j = self.j;
        if j == 0 && self.k > 0 && self.settings.horizon == Horizon::ResetPerPeriod {
            self.p.copy_from(&self.settings.pi0);
        }
        let st = &self.model.steps[j];
        let w = &mut self.work[j];
        assert_eq!(y.len(), st.h.nrows(), "measurement rows at unit {j}");
        self.violations.clear();
        let p = &self.p;
        // Rows delivered at this step (reading 6 for the others).
        for (used, v) in w.used.iter_mut().zip(y) {
            *used = v.is_some_and(f64::is_finite);
        }
        factor_theta(w, st, p, &mut self.violations, (self.k, j));
        // Innovation of the unknown-input part (4.10)-(4.11).
        self.z_hat.copy_from(&self.x_u);
        self.z_hat += &self.x_d;
        for (r, v) in w.innovation.iter_mut().enumerate() {
            *v = if w.used[r] { y[r].unwrap_or(0.0) } else { 0.0 };
        }
        w.innovation.gemv(-1.0, &w.hm, &self.z_hat, 1.0);

        let gamma = factor_xi(w, p, self.settings.gamma, &mut self.violations, (self.k, j));

        // Estimate (4.19): ŝ = L x̂ + Sᵀ Θ⁻¹ ỹ.
        w.th_inv_innov.copy_from(&w.innovation);
        w.chol_theta.solve_mut(&mut w.th_inv_innov);
        w.s_hat.gemv(1.0, &st.l, &self.z_hat, 0.0);
        w.s_hat.gemv_tr(1.0, &w.s, &w.th_inv_innov, 1.0);
        self.fresh.fill(false);
        for (row, &c) in st.targets.iter().enumerate() {
            self.f_hat[c] = w.s_hat[row];
            self.fresh[c] = true;
        }

        // Gain (4.25) K = N Θ⁻¹ (kept as Kᵀ = Θ⁻¹ Nᵀ) and state update (4.23).
        let used = &w.used;
        w.a.mul(&mut self.ap, 1.0, p, false, all);
        w.h.mul_transposed(&mut w.n_mat, 1.0, &self.ap, false, |r| used[r]);
        w.j.mul_transposed(&mut w.n_mat, 1.0, &st.gw, true, |r| used[r]);
        w.l.mul_transposed(&mut w.q, 1.0, &self.ap, false, all);
        w.t.mul_transposed(&mut w.q, 1.0, &st.gw, true, all);
        w.kt.tr_copy_from(&w.n_mat);
        w.chol_theta.solve_mut(&mut w.kt);
        self.x_next.gemv(1.0, &st.a, &self.x_d, 0.0);
        self.x_next.gemv_tr(1.0, &w.kt, &w.innovation, 1.0);
        std::mem::swap(&mut self.x_d, &mut self.x_next);
        self.x_next.gemv(1.0, &st.a, &self.x_u, 0.0);
        self.x_next.gemv(1.0, &st.b, u, 1.0);
        self.x_next += &st.g;
        std::mem::swap(&mut self.x_u, &mut self.x_next);

        riccati(w, &self.ap, &mut self.p_next);
        let n = self.p.nrows();
        for c in 0..n {
            for r in 0..n {
                self.p[(r, c)] = 0.5 * (self.p_next[(r, c)] + self.p_next[(c, r)]);
            }
        }

        self.j += 1;
        if self.j == self.model.steps.len() {
            self.j = 0;
            self.k += 1;
        }
        let w = &self.work[j];
        StepOutput {
            f_hat: &self.f_hat,
            fresh: &self.fresh,
            z_hat: &self.z_hat,
            innovation: &w.innovation,
            gamma_used: gamma,
            violations: &self.violations,
        }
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

/// Θ (4.16) on the rows delivered at this step, factored in `w.chol_theta`. A Θ that is
/// not positive definite is recorded in `violations` and the rows with a non-positive
/// pivot are dropped (reading 6), until the factorisation succeeds.
fn factor_theta(
    w: &mut UnitWork,
    st: &KreinStep,
    p: &DMatrix<f64>,
    violations: &mut Vec<Violation>,
    (k, j): (u64, usize),
) {
    loop {
        w.mask(st);
        let used = &w.used;
        w.h.mul(&mut w.hp, 1.0, p, false, |r| used[r]);
        w.h.mul_transposed(&mut w.theta, 1.0, &w.hp, false, |r| used[r]);
        w.j.mul_transposed(&mut w.theta, 1.0, &w.jm, true, |r| used[r]);
        for (r, _) in w.used.iter().enumerate().filter(|(_, u)| !**u) {
            w.theta[(r, r)] = 1.0;
        }
        if w.chol_theta.factor(&w.theta) {
            break;
        }
        violations.push(Violation { k, j, condition: Condition::ThetaPositive, amount: min_eig(&w.theta) });
        let scale = w.theta.diagonal().amax().max(1.0);
        let in_use = w.used.iter().filter(|u| **u).count();
        let mut kept = 0;
        for (r, used) in w.used.iter_mut().enumerate() {
            *used = *used && w.theta[(r, r)] > PIVOT_TOL * scale;
            kept += usize::from(*used);
        }
        if kept == in_use {
            w.used.fill(false);
        }
    }
}

/// The fault rows (4.16)-(4.18): `S` and `Ξ = V - Sᵀ Θ⁻¹ S` at `γ`, with `-Ξ` factored in
/// `w.chol_xi`. A `Ξ` that is not negative definite is recorded in `violations` and `γ`
/// raised to the smallest `γ'` with `Ξ(γ') <= -δ I` ([`super`]); returns the `γ` used.
fn factor_xi(
    w: &mut UnitWork,
    p: &DMatrix<f64>,
    mut gamma: f64,
    violations: &mut Vec<Violation>,
    (k, j): (u64, usize),
) -> f64 {
    w.l.mul_transposed(&mut w.s, 1.0, &w.hp, false, all);
    w.t.mul_transposed(&mut w.s, 1.0, &w.jm, true, all);
    w.th_inv_s.copy_from(&w.s);
    w.chol_theta.solve_mut(&mut w.th_inv_s);
    w.l.mul(&mut w.lp, 1.0, p, false, all);
    w.neg_xi.copy_from(&w.ttt);
    w.l.mul_transposed(&mut w.neg_xi, 1.0, &w.lp, true, all);
    w.neg_xi.gemm_tr(-1.0, &w.s, &w.th_inv_s, 1.0);
    w.neg_xi.neg_mut();
    add_to_diagonal(&mut w.neg_xi, gamma * gamma);
    if !w.chol_xi.factor(&w.neg_xi) {
        let xi_max = -min_eig(&w.neg_xi);
        violations.push(Violation { k, j, condition: Condition::XiNegative, amount: xi_max });
        // Smallest γ' with Ξ(γ') <= -δ I: γ'² = γ² + λmax(Ξ(γ)) + δ.
        let delta = 1e-9 * (gamma * gamma).max(1.0);
        let g2 = gamma * gamma + xi_max + delta;
        add_to_diagonal(&mut w.neg_xi, g2 - gamma * gamma);
        gamma = g2.sqrt();
        w.chol_xi.factor(&w.neg_xi);
    }
    gamma
}

/// The Riccati step (4.24) into `p_next` (not yet symmetrised), from `ap = A P` and the
/// factors of Θ and -Ξ.
fn riccati(w: &mut UnitWork, ap: &DMatrix<f64>, p_next: &mut DMatrix<f64>) {
    // P+ = A P Aᵀ + G Gᵀ - K Nᵀ + W (-Ξ)⁻¹ Wᵀ,  W = Q - K S.
    p_next.copy_from(&w.ggt);
    w.a.mul_transposed(p_next, 1.0, ap, true, all);
    gemm(p_next, -1.0, &w.n_mat, &w.kt, 1.0);
    if w.chol_xi.ok && w.q.ncols() > 0 {
        w.w.copy_from(&w.q);
        w.w.gemm_tr(-1.0, &w.kt, &w.s, 1.0);
        w.wt.tr_copy_from(&w.w);
        w.chol_xi.solve_mut(&mut w.wt);
        gemm(p_next, 1.0, &w.w, &w.wt, 1.0);
    }
}
