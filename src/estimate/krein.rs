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

/// What one step produces, borrowed from the filter's own storage (valid until the next
/// step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput<'a> {
    /// Fault estimate of every channel (channels not estimated at this unit keep their
    /// last value).
    pub f_hat: &'a DVector<f64>,
    /// Which channels were estimated at this step.
    pub fresh: &'a [bool],
    /// State estimate `x̂(k, j|j-1)` used in this step (known-input part included).
    pub z_hat: &'a DVector<f64>,
    /// Innovation `ỹ`, one entry per row of `y_s(k, j)`; `0` in the rows not used (lost,
    /// or dropped for a `Θ` that is not positive definite).
    pub innovation: &'a DVector<f64>,
    /// The `γ` this step used (> settings' γ only after a violated `Ξ < 0`).
    pub gamma_used: f64,
    /// Violations found in this step.
    pub violations: &'a [Violation],
}

/// A Cholesky factorisation refactored in place in storage allocated once.
#[derive(Debug, Clone)]
struct Factor {
    chol: Option<Cholesky<f64, Dyn>>,
    ok: bool,
}

impl Factor {
    fn new(n: usize) -> Self {
        Factor { chol: Some(Cholesky::new_unchecked(DMatrix::identity(n, n))), ok: false }
    }

    /// Factors `m` (symmetric); `true` if it is numerically positive definite.
    fn factor(&mut self, m: &DMatrix<f64>) -> bool {
        let mut storage = self.chol.take().map_or_else(|| DMatrix::zeros(m.nrows(), m.ncols()), Cholesky::unpack_dirty);
        storage.copy_from(m);
        let chol = Cholesky::new_unchecked(storage);
        let l = chol.l_dirty();
        self.ok = (0..l.nrows()).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0);
        self.chol = Some(chol);
        self.ok
    }

    /// `b <- M⁻¹ b` for the `M` of the last successful [`Self::factor`].
    fn solve_mut<C: nalgebra::Dim, S: nalgebra::StorageMut<f64, Dyn, C>>(
        &self,
        b: &mut nalgebra::Matrix<f64, Dyn, C, S>,
    ) {
        debug_assert!(self.ok, "solve with a failed factorisation");
        if let Some(c) = &self.chol {
            c.solve_mut(b);
        }
    }
}

/// The storage of one unit's step, allocated once: the model's fixed products and
/// nonzeros, and every intermediate of (4.16)-(4.25). A lost row is *masked*: its rows
/// of `H`, `J` are zero and its diagonal entry of `Θ` is 1, which decouples it exactly, so
/// the sizes never change (reading 6 without reallocation).
#[derive(Debug, Clone)]
struct UnitWork {
    a: Nonzeros,
    h: Nonzeros,
    l: Nonzeros,
    j: Nonzeros,
    t: Nonzeros,
    ggt: DMatrix<f64>,
    ttt: DMatrix<f64>,
    /// Rows of `y_s(k, j)` used in this step, and the rows `hm`, `jm` are masked for.
    used: Vec<bool>,
    masked_for: Vec<bool>,
    hm: DMatrix<f64>,
    jm: DMatrix<f64>,
    hp: DMatrix<f64>,
    theta: DMatrix<f64>,
    chol_theta: Factor,
    s: DMatrix<f64>,
    th_inv_s: DMatrix<f64>,
    lp: DMatrix<f64>,
    neg_xi: DMatrix<f64>,
    chol_xi: Factor,
    innovation: DVector<f64>,
    th_inv_innov: DVector<f64>,
    s_hat: DVector<f64>,
    n_mat: DMatrix<f64>,
    kt: DMatrix<f64>,
    q: DMatrix<f64>,
    w: DMatrix<f64>,
    wt: DMatrix<f64>,
}

impl UnitWork {
    fn new(st: &KreinStep) -> Self {
        let (n, m, r) = (st.a.nrows(), st.h.nrows(), st.l.nrows());
        UnitWork {
            a: Nonzeros::of(&st.a),
            h: Nonzeros::of(&st.h),
            l: Nonzeros::of(&st.l),
            j: Nonzeros::of(&st.j),
            t: Nonzeros::of(&st.t),
            ggt: &st.gw * st.gw.transpose(),
            ttt: &st.t * st.t.transpose(),
            used: vec![true; m],
            masked_for: vec![true; m],
            hm: st.h.clone(),
            jm: st.j.clone(),
            hp: DMatrix::zeros(m, n),
            theta: DMatrix::zeros(m, m),
            chol_theta: Factor::new(m),
            s: DMatrix::zeros(m, r),
            th_inv_s: DMatrix::zeros(m, r),
            lp: DMatrix::zeros(r, n),
            neg_xi: DMatrix::zeros(r, r),
            chol_xi: Factor::new(r),
            innovation: DVector::zeros(m),
            th_inv_innov: DVector::zeros(m),
            s_hat: DVector::zeros(r),
            n_mat: DMatrix::zeros(n, m),
            kt: DMatrix::zeros(m, n),
            q: DMatrix::zeros(n, r),
            w: DMatrix::zeros(n, r),
            wt: DMatrix::zeros(r, n),
        }
    }

    /// Copies the rows of `H`, `J` in use (zero rows for the others), unless already so.
    fn mask(&mut self, st: &KreinStep) {
        if self.masked_for == self.used {
            return;
        }
        for (r, &u) in self.used.iter().enumerate() {
            self.hm.row_mut(r).copy_from(&st.h.row(r));
            self.jm.row_mut(r).copy_from(&st.j.row(r));
            if !u {
                self.hm.row_mut(r).fill(0.0);
                self.jm.row_mut(r).fill(0.0);
            }
        }
        self.masked_for.copy_from_slice(&self.used);
    }
}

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

/// Relative tolerance for a pivot of `Θ` to count as positive.
const PIVOT_TOL: f64 = 1e-12;

/// `out <- alpha a b + beta out`, column by column through `gemv`. (nalgebra hands a
/// product whose four dimensions all exceed 5 to `matrixmultiply`, which allocates its
/// packing buffers on every call; a step must not allocate.)
fn gemm(out: &mut DMatrix<f64>, alpha: f64, a: &DMatrix<f64>, b: &DMatrix<f64>, beta: f64) {
    for (mut o, bc) in out.column_iter_mut().zip(b.column_iter()) {
        o.gemv(alpha, a, &bc, beta);
    }
}

/// The nonzero entries `(row, col, value)` of a model matrix, in column-major order: the
/// models' `A(j)`, `H(j)`, `L(j)`, `J(j)`, `T(j)` are mostly 0-1 selections and shifts
/// (11-17 nonzeros of 196 in the 14-state `A(j)` of the three-tank), so their products
/// with the dense `P` cost `nnz x n` instead of `n^2 x n`.
///
/// Both products add the nonzero terms in the order, and with the operations, of the
/// dense column-by-column product [`gemm`] (nalgebra's `gemv`:
/// `y <- (alpha a_ik) x_k + y`, `k` ascending); the zero terms it skips add `±0` for finite
/// operands. So the results are bit for bit those of [`gemm`] (up to the sign of an exact
/// zero; a unit test checks it), and the recorded runs replay exactly. nalgebra-sparse's
/// CSR products sum each dot product before adding it to the output, which rounds
/// differently.
#[derive(Debug, Clone)]
struct Nonzeros {
    shape: (usize, usize),
    entries: Vec<(usize, usize, f64)>,
}

impl Nonzeros {
    fn of(m: &DMatrix<f64>) -> Self {
        let (rows, cols) = m.shape();
        let entries = (0..cols).flat_map(|c| (0..rows).map(move |r| (r, c))).filter_map(|(r, c)| {
            let v = m[(r, c)];
            (v != 0.0).then_some((r, c, v))
        });
        Nonzeros { shape: m.shape(), entries: entries.collect() }
    }

    /// `out <- alpha S d (+ out if accumulate)`, `S` this matrix without the rows `r` where
    /// `keep(r)` is false.
    fn mul(
        &self,
        out: &mut DMatrix<f64>,
        alpha: f64,
        d: &DMatrix<f64>,
        accumulate: bool,
        keep: impl Fn(usize) -> bool,
    ) {
        debug_assert_eq!((out.nrows(), d.nrows(), out.ncols()), (self.shape.0, self.shape.1, d.ncols()));
        if !accumulate {
            out.fill(0.0);
        }
        for c in 0..d.ncols() {
            for &(r, k, v) in self.entries.iter().filter(|e| keep(e.0)) {
                out[(r, c)] += (alpha * v) * d[(k, c)];
            }
        }
    }

    /// `out <- alpha d Sᵀ (+ out if accumulate)`, `S` this matrix without the rows `r` where
    /// `keep(r)` is false (the columns `r` of `Sᵀ`).
    fn mul_transposed(
        &self,
        out: &mut DMatrix<f64>,
        alpha: f64,
        d: &DMatrix<f64>,
        accumulate: bool,
        keep: impl Fn(usize) -> bool,
    ) {
        debug_assert_eq!((out.nrows(), d.ncols(), out.ncols()), (d.nrows(), self.shape.1, self.shape.0));
        if !accumulate {
            out.fill(0.0);
        }
        for &(c, k, v) in self.entries.iter().filter(|e| keep(e.0)) {
            for i in 0..d.nrows() {
                out[(i, c)] += (alpha * d[(i, k)]) * v;
            }
        }
    }
}

/// Every row.
fn all(_: usize) -> bool {
    true
}

/// `m <- m + v I`.
fn add_to_diagonal(m: &mut DMatrix<f64>, v: f64) {
    for i in 0..m.nrows().min(m.ncols()) {
        m[(i, i)] += v;
    }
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

    /// One step of Algorithm 1 (generalised, see the module docs) at the current unit.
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
        // Θ (4.16) on the rows in use; a Θ that is not positive definite is recorded and
        // the rows with a non-positive pivot are dropped.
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
            self.violations.push(Violation {
                k: self.k,
                j,
                condition: Condition::ThetaPositive,
                amount: min_eig(&w.theta),
            });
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
        // Innovation of the unknown-input part (4.10)-(4.11).
        self.z_hat.copy_from(&self.x_u);
        self.z_hat += &self.x_d;
        for (r, v) in w.innovation.iter_mut().enumerate() {
            *v = if w.used[r] { y[r].unwrap_or(0.0) } else { 0.0 };
        }
        w.innovation.gemv(-1.0, &w.hm, &self.z_hat, 1.0);

        // Fault rows (4.16)-(4.18): S, Ξ = V - Sᵀ Θ⁻¹ S, checked through a Cholesky of -Ξ.
        w.l.mul_transposed(&mut w.s, 1.0, &w.hp, false, all);
        w.t.mul_transposed(&mut w.s, 1.0, &w.jm, true, all);
        w.th_inv_s.copy_from(&w.s);
        w.chol_theta.solve_mut(&mut w.th_inv_s);
        w.l.mul(&mut w.lp, 1.0, p, false, all);
        w.neg_xi.copy_from(&w.ttt);
        w.l.mul_transposed(&mut w.neg_xi, 1.0, &w.lp, true, all);
        w.neg_xi.gemm_tr(-1.0, &w.s, &w.th_inv_s, 1.0);
        w.neg_xi.neg_mut();
        let mut gamma = self.settings.gamma;
        add_to_diagonal(&mut w.neg_xi, gamma * gamma);
        if !w.chol_xi.factor(&w.neg_xi) {
            let xi_max = -min_eig(&w.neg_xi);
            self.violations.push(Violation { k: self.k, j, condition: Condition::XiNegative, amount: xi_max });
            // Smallest γ' with Ξ(γ') <= -δ I: γ'² = γ² + λmax(Ξ(γ)) + δ.
            let delta = 1e-9 * (gamma * gamma).max(1.0);
            let g2 = gamma * gamma + xi_max + delta;
            add_to_diagonal(&mut w.neg_xi, g2 - gamma * gamma);
            gamma = g2.sqrt();
            w.chol_xi.factor(&w.neg_xi);
        }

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

        // Riccati (4.24) through the factors of Θ and -Ξ:
        // P+ = A P Aᵀ + G Gᵀ - K Nᵀ + W (-Ξ)⁻¹ Wᵀ,  W = Q - K S.
        self.p_next.copy_from(&w.ggt);
        w.a.mul_transposed(&mut self.p_next, 1.0, &self.ap, true, all);
        gemm(&mut self.p_next, -1.0, &w.n_mat, &w.kt, 1.0);
        if w.chol_xi.ok && w.q.ncols() > 0 {
            w.w.copy_from(&w.q);
            w.w.gemm_tr(-1.0, &w.kt, &w.s, 1.0);
            w.wt.tr_copy_from(&w.w);
            w.chol_xi.solve_mut(&mut w.wt);
            gemm(&mut self.p_next, 1.0, &w.w, &w.wt, 1.0);
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `a` and `b` agree bit for bit, an exact zero of either sign counting as one value.
    fn same_bits(a: &DMatrix<f64>, b: &DMatrix<f64>) -> bool {
        a.iter().zip(b.iter()).all(|(x, y)| (*x == 0.0 && *y == 0.0) || x.to_bits() == y.to_bits())
    }

    /// [`Nonzeros::mul`] and [`Nonzeros::mul_transposed`] give the bits of [`gemm`] on the
    /// dense matrix with the dropped rows zeroed, writing and accumulating: a sparse `S`
    /// (about a third nonzero), dense `D` and `out` of random entries over decades.
    #[test]
    fn nonzeros_products_are_bit_for_bit_the_dense_ones() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut value = |sparse: bool| {
            if sparse && rng.gen_bool(0.65) {
                0.0
            } else {
                rng.gen_range(-1.0..1.0) * 10f64.powi(rng.gen_range(-3..3))
            }
        };
        let (m, n, c) = (7, 9, 6);
        let s = DMatrix::from_fn(m, n, |_, _| value(true));
        let d = DMatrix::from_fn(n, c, |_, _| value(false));
        let dt = DMatrix::from_fn(c, n, |_, _| value(false));
        let start = DMatrix::from_fn(m, c, |_, _| value(false));
        let keep = |r: usize| r % 3 != 1;
        let masked = DMatrix::from_fn(m, n, |r, k| if keep(r) { s[(r, k)] } else { 0.0 });
        let nz = Nonzeros::of(&s);
        for accumulate in [false, true] {
            let beta = if accumulate { 1.0 } else { 0.0 };
            let (mut dense, mut sparse) = (start.clone(), start.clone());
            gemm(&mut dense, 1.0, &masked, &d, beta);
            nz.mul(&mut sparse, 1.0, &d, accumulate, keep);
            assert!(same_bits(&dense, &sparse), "S D, accumulate {accumulate}");
            let start_t = start.transpose();
            let (mut dense, mut sparse) = (start_t.clone(), start_t.clone());
            gemm(&mut dense, 1.0, &dt, &masked.transpose(), beta);
            nz.mul_transposed(&mut sparse, 1.0, &dt, accumulate, keep);
            assert!(same_bits(&dense, &sparse), "D Sᵀ, accumulate {accumulate}");
        }
    }
}
