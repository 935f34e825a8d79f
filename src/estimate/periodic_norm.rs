//! The exact l2 gain of a theta-periodic discrete system, by period lifting and the
//! level-set (Hamiltonian) iteration on the lifted system; the monodromy spectral radius.
//!
//! A [`PeriodicSystem`] is
//!
//! ```text
//!   x(j+1) = A(j) x(j) + B(j) w(j)
//!   z(j)   = C(j) x(j) + D(j) w(j) ,        j = 0 .. theta-1, then again from 0,
//! ```
//!
//! with sizes that may change from unit to unit (`A(j)` is `n_{j+1} x n_j`, `n_theta = n_0`).
//! Lifting over one period from unit 0 (the isometry `w(k, .) -> W(k)`, `z(k, .) -> Z(k)`)
//! gives the LTI system
//!
//! ```text
//!   x(k+1) = Φ x(k) + B_L W(k),     Z(k) = C_L x(k) + D_L W(k)
//!   Φ      = A(theta-1) .. A(0)                                  (the monodromy matrix)
//!   B_L    = [Φ(theta,1) B(0), Φ(theta,2) B(1), .., B(theta-1)]
//!   C_L    = [C(0); C(1) Φ(1,0); ..; C(theta-1) Φ(theta-1,0)]
//!   D_L    = [D(j)                   on the block diagonal,
//!             C(j) Φ(j,i+1) B(i)     below it (i < j), 0 above]
//! ```
//!
//! with `Φ(j, i) = A(j-1) .. A(i)`. Since lifting preserves l2 norms, the l2 gain of the
//! periodic system (from `x(0) = 0`) is the H-infinity norm of the lifted system,
//! `max_{ω in [0, π]} σ_max(C_L (e^{iω} I - Φ)^{-1} B_L + D_L)`, finite when `ρ(Φ) < 1`
//! (Bittanti & Colaneri, *Periodic Systems*, 2009, Section 6.6; the `ps2ls` lifting of
//! PeriodicSystems.jl).
//!
//! The maximum is found by the level-set iteration of Boyd & Balakrishnan (1990) and
//! Bruinsma & Steinbuch (1990), in the discrete-time form obtained by the Cayley transform
//! `z = (1 + s) / (1 - s)`, which maps the imaginary axis onto the unit circle
//! (`ω = 2 atan ν`) and keeps the response and hence the norm:
//!
//! ```text
//!   A_c = (I + Φ)^{-1} (Φ - I)       B_c = √2 (I + Φ)^{-1} B_L
//!   C_c = √2 C_L (I + Φ)^{-1}        D_c = D_L - C_L (I + Φ)^{-1} B_L
//! ```
//!
//! (`I + Φ` is invertible for `ρ(Φ) < 1`). For a level `γ > σ_max(D_c)`, with
//! `R = γ² I - D_cᵀ D_c`, `γ` is a singular value of `G(iν)` exactly when `iν` is an
//! eigenvalue of the Hamiltonian matrix
//!
//! ```text
//!   H(γ) = [ A_c + B_c R⁻¹ D_cᵀ C_c           B_c R⁻¹ B_cᵀ                ]
//!          [ -C_cᵀ (I + D_c R⁻¹ D_cᵀ) C_c     -(A_c + B_c R⁻¹ D_cᵀ C_c)ᵀ  ] .
//! ```
//!
//! Between two consecutive such frequencies `σ_max - γ` keeps its sign, so the midpoints of
//! those intervals show whether the response rises above `γ` anywhere. The iteration starts
//! from a lower bound `γ_lb` (the response at `ω = 0`, `π`, every eigenvalue angle of `Φ`
//! and a uniform grid, and `σ_max(D_c)`), tests the level `(1 + 2ε) γ_lb`, raises `γ_lb`
//! to the largest midpoint value and stops when no midpoint reaches the level: then, up to
//! rounding and the Lanczos residual of each value, `γ_lb <= ||G||_∞ <= (1 + 2ε) γ_lb`
//! ([`NormSettings`]). The iteration converges quadratically; on the three-tank design's
//! error system it takes two or three levels and about ten evaluations of the response,
//! where the frequency sweep with local refinement it replaced took 600 and bounded nothing
//! between its points.
//!
//! At scale (the lifted error system of a 96-tank chain has 704 states, 4224 outputs and
//! 5083 inputs) three things keep it fast: equal outputs and inputs merged exactly
//! ([`LiftedSystem::gain_at`]'s system is compressed first), `σ_max` by the Lanczos
//! iteration on the response applied to vectors ([`super::lanczos`]) instead of a dense
//! Gram matrix, and the Hamiltonian on the smaller side (the dual system where there are
//! fewer outputs) through blocked LAPACK factorizations (docs/design-structured.md).

use super::dense::{cholesky_whiten, eigenvalues, LapackError, Lu};
use super::lanczos::{largest_eigenvalue, CVector, Ritz, MAX_STEPS};
use nalgebra::{Complex, DMatrix};
use std::collections::HashMap;

/// Errors of [`PeriodicSystem::new`] and [`PeriodicSystem::l2_gain`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum NormError {
    /// The matrices of the periodic system do not fit together.
    #[error("periodic system, unit {unit}: {detail}")]
    Dimension {
        /// The unit `j` whose matrices do not fit.
        unit: usize,
        /// What does not fit.
        detail: String,
    },
    /// A system with no unit.
    #[error("a periodic system needs at least one unit")]
    Empty,
    /// An entry is NaN or infinite.
    #[error("periodic system, unit {unit}: every entry must be finite")]
    NonFinite {
        /// The unit.
        unit: usize,
    },
    /// `ρ(Φ) >= 1`: the l2 gain is not finite (for a reachable and observable mode).
    #[error("the monodromy matrix has spectral radius {spectral_radius} >= 1: no finite l2 gain")]
    Unstable {
        /// `ρ(Φ)`.
        spectral_radius: f64,
    },
    /// A setting is out of range.
    #[error("l2 gain setting `{field}`: {message}")]
    Settings {
        /// The field of [`NormSettings`].
        field: &'static str,
        /// Why.
        message: String,
    },
    /// A LAPACK routine failed: the eigenvalues of `Φ` or of a Hamiltonian (`dgeev`) did
    /// not converge, or a factorization refused its argument.
    #[error("LAPACK {routine} failed on a matrix of order {n} (info {info})")]
    Lapack {
        /// The routine.
        routine: &'static str,
        /// The order of the matrix.
        n: usize,
        /// The routine's `info`: `> 0` counts what did not converge; `< 0` would be an
        /// argument the wrapper got wrong.
        info: i32,
    },
    /// A level of the iteration is not above `σ_max(D)` of the Cayley transform in
    /// rounding (`R` has no Cholesky factor): the tolerance is too fine for the gain.
    #[error("the l2 gain's level {level} is not above the feedthrough in rounding: raise the tolerance")]
    Feedthrough {
        /// The level tested.
        level: f64,
    },
    /// The Lanczos iteration for the response's `σ_max` at a frequency did not meet its
    /// residual bound ([`super::lanczos`]): the value there is only a lower bound.
    #[error("the response's largest singular value at omega {frequency} did not converge in {steps} Lanczos steps")]
    Lanczos {
        /// The frequency `ω`.
        frequency: f64,
        /// The steps taken.
        steps: usize,
    },
    /// The level-set iteration did not meet its tolerance within `max_iterations`.
    #[error("the l2 gain did not converge in {iterations} levels: at least {lower}")]
    NoConvergence {
        /// Levels tested.
        iterations: usize,
        /// The lower bound reached (a value of the response).
        lower: f64,
    },
}

impl From<LapackError> for NormError {
    fn from(e: LapackError) -> Self {
        NormError::Lapack { routine: e.routine, n: e.n, info: e.info }
    }
}

/// Settings of the level-set iteration of the module docs. Build them with
/// [`NormSettings::builder`] (which validates) or take [`NormSettings::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct NormSettings {
    /// The relative tolerance `ε`: the gain returned, `γ_lb`, satisfies
    /// `γ_lb <= ||G||_∞ <= (1 + 2ε) γ_lb`. Default `1e-12`.
    pub tolerance: f64,
    /// Most levels tested before [`NormError::NoConvergence`]. Default 100 (the iteration
    /// converges quadratically: a handful is the rule).
    pub max_iterations: usize,
}

impl Default for NormSettings {
    /// The defaults documented at each field.
    fn default() -> Self {
        NormSettingsBuilder::default().settings
    }
}

impl NormSettings {
    /// A builder starting from the defaults.
    pub fn builder() -> NormSettingsBuilder {
        NormSettingsBuilder::default()
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`NormError::Settings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), NormError> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(NormError::Settings {
                field: "tolerance",
                message: format!("must be finite and > 0, got {}", self.tolerance),
            });
        }
        if self.max_iterations == 0 {
            return Err(NormError::Settings { field: "max_iterations", message: "must be >= 1, got 0".to_string() });
        }
        Ok(())
    }
}

/// Builder of [`NormSettings`]; [`NormSettingsBuilder::build`] validates.
#[derive(Debug, Clone)]
pub struct NormSettingsBuilder {
    settings: NormSettings,
}

impl Default for NormSettingsBuilder {
    /// A builder holding the documented defaults.
    fn default() -> Self {
        NormSettingsBuilder { settings: NormSettings { tolerance: 1e-12, max_iterations: 100 } }
    }
}

impl NormSettingsBuilder {
    /// Sets [`NormSettings::tolerance`].
    pub fn tolerance(mut self, tolerance: f64) -> Self {
        self.settings.tolerance = tolerance;
        self
    }

    /// Sets [`NormSettings::max_iterations`].
    pub fn max_iterations(mut self, iterations: usize) -> Self {
        self.settings.max_iterations = iterations;
        self
    }

    /// The settings, validated.
    ///
    /// # Errors
    /// As [`NormSettings::validate`].
    pub fn build(self) -> Result<NormSettings, NormError> {
        self.settings.validate()?;
        Ok(self.settings)
    }
}

/// A theta-periodic discrete system `(A(j), B(j), C(j), D(j))`, checked for consistent
/// sizes.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicSystem {
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    d: Vec<DMatrix<f64>>,
}

/// The lifted LTI system `(Φ, B_L, C_L, D_L)` of a [`PeriodicSystem`] over one period.
#[derive(Debug, Clone, PartialEq)]
pub struct LiftedSystem {
    /// `Φ = A(theta-1) .. A(0)`, `n_0 x n_0`.
    pub a: DMatrix<f64>,
    /// `B_L`, `n_0 x Σ_j cols B(j)`.
    pub b: DMatrix<f64>,
    /// `C_L`, `Σ_j rows C(j) x n_0`.
    pub c: DMatrix<f64>,
    /// `D_L`, block lower triangular.
    pub d: DMatrix<f64>,
}

/// The l2 gain of a periodic system and where it is attained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct L2Gain {
    /// `max_ω σ_max(G_L(e^{iω}))`, the l2 gain from `x(0) = 0`.
    pub gain: f64,
    /// The maximising frequency `ω` in `[0, π]`, radians per period.
    pub frequency: f64,
    /// `ρ(Φ)`.
    pub spectral_radius: f64,
    /// Number of evaluations of `σ_max(G_L(e^{iω}))`.
    pub evaluations: usize,
}

impl PeriodicSystem {
    /// The system with `A(j)`, `B(j)`, `C(j)`, `D(j)` for `j = 0 .. theta-1`.
    ///
    /// # Errors
    /// [`NormError::Empty`] for no unit; [`NormError::Dimension`] naming the unit where
    /// the four lists differ in length, `A(j)` does not map `n_j` to `n_{j+1}`, or
    /// `B(j)`, `C(j)`, `D(j)` do not fit `A(j)` and each other; [`NormError::NonFinite`].
    pub fn new(
        a: Vec<DMatrix<f64>>,
        b: Vec<DMatrix<f64>>,
        c: Vec<DMatrix<f64>>,
        d: Vec<DMatrix<f64>>,
    ) -> Result<Self, NormError> {
        let theta = a.len();
        if theta == 0 {
            return Err(NormError::Empty);
        }
        if b.len() != theta || c.len() != theta || d.len() != theta {
            let detail = format!("A, B, C, D have {}, {}, {}, {} units", theta, b.len(), c.len(), d.len());
            return Err(NormError::Dimension { unit: theta.min(b.len()).min(c.len()).min(d.len()), detail });
        }
        for j in 0..theta {
            let n_j = a[j].ncols();
            let n_next = a[(j + 1) % theta].ncols();
            let bad = |detail: String| Err(NormError::Dimension { unit: j, detail });
            if a[j].nrows() != n_next {
                return bad(format!("A is {}x{}, unit {} has {n_next} states", a[j].nrows(), n_j, (j + 1) % theta));
            }
            if b[j].nrows() != n_next {
                return bad(format!("B has {} rows, A has {}", b[j].nrows(), n_next));
            }
            if c[j].ncols() != n_j {
                return bad(format!("C has {} columns, A has {n_j}", c[j].ncols()));
            }
            if d[j].shape() != (c[j].nrows(), b[j].ncols()) {
                let (r, k) = d[j].shape();
                return bad(format!("D is {r}x{k}, C and B need {}x{}", c[j].nrows(), b[j].ncols()));
            }
            if [&a[j], &b[j], &c[j], &d[j]].iter().any(|m| m.iter().any(|v| !v.is_finite())) {
                return Err(NormError::NonFinite { unit: j });
            }
        }
        Ok(PeriodicSystem { a, b, c, d })
    }

    /// An LTI system as a periodic system with `theta = 1`.
    ///
    /// # Errors
    /// As [`PeriodicSystem::new`].
    pub fn lti(a: DMatrix<f64>, b: DMatrix<f64>, c: DMatrix<f64>, d: DMatrix<f64>) -> Result<Self, NormError> {
        PeriodicSystem::new(vec![a], vec![b], vec![c], vec![d])
    }

    /// Number of units `theta`.
    pub fn theta(&self) -> usize {
        self.a.len()
    }

    /// `A(0) .. A(theta-1)`.
    pub fn a(&self) -> &[DMatrix<f64>] {
        &self.a
    }

    /// `B(0) .. B(theta-1)`.
    pub fn b(&self) -> &[DMatrix<f64>] {
        &self.b
    }

    /// `C(0) .. C(theta-1)`.
    pub fn c(&self) -> &[DMatrix<f64>] {
        &self.c
    }

    /// `D(0) .. D(theta-1)`.
    pub fn d(&self) -> &[DMatrix<f64>] {
        &self.d
    }

    /// The monodromy matrix `Φ = A(theta-1) .. A(0)`.
    pub fn monodromy(&self) -> DMatrix<f64> {
        let n0 = self.a[0].ncols();
        self.a.iter().fold(DMatrix::identity(n0, n0), |acc, aj| aj * acc)
    }

    /// `ρ(Φ)`, the largest eigenvalue modulus of the monodromy matrix: the periodic
    /// system is exponentially stable iff `ρ(Φ) < 1` (the per-unit eigenvalues of `A(j)`
    /// say nothing about it; DESIGN.md section 8, reading 10).
    pub fn spectral_radius(&self) -> f64 {
        spectral_radius(&self.monodromy())
    }

    /// The lifted LTI system over one period from unit 0 (formulas in the module docs).
    pub fn lift(&self) -> LiftedSystem {
        let theta = self.theta();
        let n0 = self.a[0].ncols();
        let w_off = offsets(self.b.iter().map(|b| b.ncols()));
        let z_off = offsets(self.c.iter().map(|c| c.nrows()));
        let (nw, nz) = (w_off[theta], z_off[theta]);
        let mut b_l = DMatrix::zeros(n0, nw);
        let mut c_l = DMatrix::zeros(nz, n0);
        let mut d_l = DMatrix::zeros(nz, nw);
        // C_L and Φ forward: s = Φ(j, 0).
        let mut s = DMatrix::identity(n0, n0);
        for ((c, a), &row) in self.c.iter().zip(&self.a).zip(&z_off) {
            c_l.rows_mut(row, c.nrows()).copy_from(&(c * &s));
            s = a * s;
        }
        // B_L backward: t = Φ(theta, i+1).
        let mut t = DMatrix::identity(n0, n0);
        for i in (0..theta).rev() {
            b_l.columns_mut(w_off[i], self.b[i].ncols()).copy_from(&(&t * &self.b[i]));
            t = &t * &self.a[i];
        }
        // D_L column block by column block: x = Φ(j, i+1) B(i).
        for i in 0..theta {
            let cols = self.b[i].ncols();
            d_l.view_mut((z_off[i], w_off[i]), self.d[i].shape()).copy_from(&self.d[i]);
            let mut x = self.b[i].clone();
            for ((c, a), &row) in self.c.iter().zip(&self.a).zip(&z_off).skip(i + 1) {
                d_l.view_mut((row, w_off[i]), (c.nrows(), cols)).copy_from(&(c * &x));
                x = a * x;
            }
        }
        LiftedSystem { a: s, b: b_l, c: c_l, d: d_l }
    }

    /// The exact l2 gain (from `x(0) = 0`): the H-infinity norm of [`Self::lift`], see
    /// [`LiftedSystem::hinf_norm`].
    ///
    /// # Errors
    /// [`NormError::Unstable`] if `ρ(Φ) >= 1`; [`NormError::Settings`].
    pub fn l2_gain(&self, settings: &NormSettings) -> Result<L2Gain, NormError> {
        self.lift().hinf_norm(settings)
    }
}

/// Intervals of the starting grid of [`LiftedSystem::hinf_norm`] on `[0, π]`.
const START_GRID: usize = 16;

/// Eigenvalues of `Φ` whose angles start [`LiftedSystem::hinf_norm`].
const START_POLES: usize = 16;

/// `k` uniform intervals of `[0, π]` (their `k + 1` ends) and `angles`, sorted, without
/// repeats.
fn grid(k: usize, angles: impl Iterator<Item = f64>) -> Vec<f64> {
    let pi = std::f64::consts::PI;
    let mut points: Vec<f64> = (0..=k).map(|i| pi * i as f64 / k as f64).chain(angles).collect();
    points.sort_by(f64::total_cmp);
    points.dedup();
    points
}

impl LiftedSystem {
    /// `σ_max(C (e^{iω} I - A)^{-1} B + D)`: `√λ_max` of `Gᴴ G` (or of `G Gᴴ`, the smaller
    /// side) by [`largest_eigenvalue`], the response applied to vectors by [`Response`].
    /// A lower bound of the singular value, equal to it up to the Lanczos residual
    /// ([`super::lanczos`]): no Gram matrix is formed.
    ///
    /// # Panics
    /// If `e^{iω}` is an eigenvalue of `A` (never for `ρ(A) < 1`).
    pub fn gain_at(&self, omega: f64) -> f64 {
        self.peak_at(omega).value.sqrt()
    }

    /// `λ_max` of `Gᴴ G` at `ω` as [`Self::gain_at`] finds it, with its convergence.
    fn peak_at(&self, omega: f64) -> Ritz {
        let g = Response::new(self, omega).expect("e^{i omega} is an eigenvalue of the monodromy matrix");
        let (p, m) = (self.c.nrows(), self.b.ncols());
        if m <= p {
            largest_eigenvalue(m, MAX_STEPS, &|v| g.adjoint(&g.apply(v)))
        } else {
            largest_eigenvalue(p, MAX_STEPS, &|u| g.apply(&g.adjoint(u)))
        }
    }

    /// The same response with fewer outputs and inputs, exactly: the zero rows of `[C D]`
    /// dropped and each set of `k` equal rows kept once, times `√k` (the output space the
    /// response reaches, `Gᴴ G` unchanged); then the same for the columns of `[B; D']`
    /// (`G Gᴴ` unchanged). The singular values of the response are the same at every `ω`.
    /// The lifted error system's output is its state at every unit, and a sample kept in
    /// its buffer is the same output row at each unit it stays (docs/design-structured.md
    /// compares this with the SVD's ranks).
    fn compressed(&self) -> LiftedSystem {
        let (n, nw) = (self.a.nrows(), self.b.ncols());
        let mut out = DMatrix::zeros(n + nw, self.c.nrows());
        out.rows_mut(0, n).copy_from(&self.c.transpose());
        out.rows_mut(n, nw).copy_from(&self.d.transpose());
        let out = merge_columns(&out).transpose();
        let r = out.nrows();
        let mut inp = DMatrix::zeros(n + r, nw);
        inp.rows_mut(0, n).copy_from(&self.b);
        inp.rows_mut(n, r).copy_from(&out.columns(n, nw));
        let inp = merge_columns(&inp);
        LiftedSystem {
            a: self.a.clone(),
            b: inp.rows(0, n).into_owned(),
            c: out.columns(0, n).into_owned(),
            d: inp.rows(n, r).into_owned(),
        }
    }

    /// The continuous-time system of the Cayley transform (module docs): the same response
    /// at `s = iν` as `self` at `z = e^{iω}`, `ω = 2 atan ν`, with `(I + A)^{-1}` applied
    /// by LU solves. Needs `ρ(A) < 1`.
    ///
    /// # Errors
    /// [`NormError::Lapack`] where `I + A` is singular in rounding (`dgetrf`'s zero pivot).
    fn cayley(&self) -> Result<LiftedSystem, NormError> {
        let n = self.a.nrows();
        let eye = DMatrix::<f64>::identity(n, n);
        let singular = || NormError::Lapack { routine: "dgetrf", n, info: 1 };
        let lu = Lu::new(&eye + &self.a)?.ok_or_else(singular)?;
        let solve = |mut rhs: DMatrix<f64>, transpose: bool| {
            lu.solve_in_place(&mut rhs, transpose);
            rhs
        };
        let root2 = std::f64::consts::SQRT_2;
        let m_b = solve(self.b.clone(), false);
        let c_c = solve(self.c.transpose(), true).transpose() * root2;
        let d = &self.d - &self.c * &m_b;
        Ok(LiftedSystem { a: solve(&self.a - &eye, false), b: m_b * root2, c: c_c, d })
    }

    /// The dual system `(Aᵀ, Cᵀ, Bᵀ, Dᵀ)`, whose response is the transpose of this one's,
    /// with the same singular values at every `ω`.
    fn dual(&self) -> LiftedSystem {
        LiftedSystem { a: self.a.transpose(), b: self.c.transpose(), c: self.b.transpose(), d: self.d.transpose() }
    }

    /// The H-infinity norm `max_{ω in [0, π]} σ_max(G(e^{iω}))` by the level-set
    /// iteration of the module docs (the response of a real system is
    /// conjugate-symmetric, so `[0, π]` suffices).
    ///
    /// The iteration converges to the maximum from any lower bound; it starts from the
    /// response on a grid of [`START_GRID`] intervals and at the angles of the
    /// [`START_POLES`] eigenvalues of `Φ` of largest modulus (a few evaluations, where a
    /// start from every eigenvalue's angle took most of the time at `n = 350`). Where all
    /// of those are zero, a uniform grid of `⌈(n+1)/2⌉` intervals decides: with their
    /// conjugates they are `n + 1` distinct points of the unit circle, where the
    /// numerator `C adj(zI - Φ) B + D det(zI - Φ)` (degree `<= n`) cannot vanish unless it
    /// is zero, so a zero start there means a zero response.
    ///
    /// # Errors
    /// [`NormError::Unstable`] if `ρ(A) >= 1` (or not a number); [`NormError::Settings`];
    /// [`NormError::Lapack`], [`NormError::Feedthrough`], [`NormError::Lanczos`] and
    /// [`NormError::NoConvergence`] when rounding defeats the iteration.
    pub fn hinf_norm(&self, settings: &NormSettings) -> Result<L2Gain, NormError> {
        settings.validate()?;
        let eig = eigenvalues(self.a.clone())?;
        let rho = largest_modulus(&eig);
        if rho.is_nan() || rho >= 1.0 {
            return Err(NormError::Unstable { spectral_radius: rho });
        }
        let pi = std::f64::consts::PI;
        let sys = self.compressed();
        // The level test's `R` has the order of the inputs: the dual where the outputs are
        // fewer.
        let sys = if sys.b.ncols() > sys.c.nrows() { sys.dual() } else { sys };
        // The largest response of `points` and its frequency; a value short of its Lanczos
        // residual would only be a lower bound, and a midpoint's must be exact.
        let peak = |points: &[f64]| -> Result<(f64, f64), NormError> {
            let mut top = (f64::NEG_INFINITY, 0.0);
            for (ritz, &w) in evaluate(points, &|w| sys.peak_at(w)).iter().zip(points) {
                if !ritz.converged {
                    return Err(NormError::Lanczos { frequency: w, steps: MAX_STEPS });
                }
                if ritz.value.sqrt() > top.0 {
                    top = (ritz.value.sqrt(), w);
                }
            }
            Ok(top)
        };
        // The first lower bound: a grid of `START_GRID` intervals and the angles of the
        // `START_POLES` eigenvalues of largest modulus (where lightly damped modes peak).
        let mut by_modulus: Vec<&Complex<f64>> = eig.iter().filter(|l| l.norm() > 0.0).collect();
        by_modulus.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        let poles = by_modulus.iter().take(START_POLES).map(|l| l.arg().abs());
        let start = grid(START_GRID, poles);
        let (mut gain, mut frequency) = peak(&start)?;
        let mut evaluations = start.len();
        if gain == 0.0 {
            // Zero there: decide on the full grid and every angle.
            let full = grid((self.a.nrows() + 2) / 2, by_modulus.iter().map(|l| l.arg().abs()));
            (gain, frequency) = peak(&full)?;
            evaluations += full.len();
        }
        let result = |gain, frequency, evaluations| Ok(L2Gain { gain, frequency, spectral_radius: rho, evaluations });
        if gain == 0.0 {
            return result(0.0, 0.0, evaluations);
        }
        let test = LevelTest::new(sys.cayley()?);
        // `D_c` is the response at `ω = π`, computed another way: the levels must lie above
        // both values for `R` to be positive definite.
        let feedthrough = test.feedthrough();
        if feedthrough > gain {
            (gain, frequency) = (feedthrough, pi);
        }
        for _ in 0..settings.max_iterations {
            let level = (1.0 + 2.0 * settings.tolerance) * gain;
            let crossings = test.crossings(level)?;
            let mut midpoints: Vec<f64> = crossings.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
            // Crossings repeat where real eigenvalues of `H` count as on the axis (`ω = 0`):
            // each distinct midpoint once.
            midpoints.dedup();
            evaluations += midpoints.len();
            let (top, at) = peak(&midpoints)?;
            if top > gain {
                (gain, frequency) = (top, at);
            }
            if top <= level {
                return result(gain, frequency, evaluations);
            }
        }
        Err(NormError::NoConvergence { iterations: settings.max_iterations, lower: gain })
    }
}

/// The response `G(z) = C (zI - A)^{-1} B + D` of a [`LiftedSystem`] at one `z = e^{iω}`,
/// applied to vectors: `(zI - A)^{-1}` through the LU factors of its real form `[cI - A,
/// -sI; sI, cI - A]` on `[Re x; Im x]` (`z = c + is`), whose transpose is the real form of
/// `(zI - A)ᴴ`.
struct Response<'a> {
    sys: &'a LiftedSystem,
    lu: Lu,
}

impl<'a> Response<'a> {
    /// The factors at `ω`; `None` where `e^{iω}` is an eigenvalue of `A` (or LAPACK fails).
    fn new(sys: &'a LiftedSystem, omega: f64) -> Option<Self> {
        let n = sys.a.nrows();
        let (c, s) = (omega.cos(), omega.sin());
        let shifted = DMatrix::identity(n, n) * c - &sys.a;
        let mut real = DMatrix::zeros(2 * n, 2 * n);
        real.view_mut((0, 0), (n, n)).copy_from(&shifted);
        real.view_mut((n, n), (n, n)).copy_from(&shifted);
        real.view_mut((0, n), (n, n)).fill_diagonal(-s);
        real.view_mut((n, 0), (n, n)).fill_diagonal(s);
        Lu::new(real).ok().flatten().map(|lu| Response { sys, lu })
    }

    /// `(zI - A)^{-1} x` (`(zI - A)^{-H} x` for `adjoint`) of `x` as `[Re x, Im x]`.
    fn resolvent(&self, x: DMatrix<f64>, adjoint: bool) -> DMatrix<f64> {
        let n = x.nrows();
        let mut stacked = DMatrix::from_column_slice(2 * n, 1, x.as_slice());
        self.lu.solve_in_place(&mut stacked, adjoint);
        DMatrix::from_column_slice(n, 2, stacked.as_slice())
    }

    /// `G v`.
    fn apply(&self, v: &CVector) -> CVector {
        let v = split(v);
        let x = self.resolvent(&self.sys.b * &v, false);
        join(&(&self.sys.c * x + &self.sys.d * v))
    }

    /// `Gᴴ u = Bᵀ (zI - A)^{-H} Cᵀ u + Dᵀ u`.
    fn adjoint(&self, u: &CVector) -> CVector {
        let u = split(u);
        let y = self.resolvent(self.sys.c.tr_mul(&u), true);
        join(&(self.sys.b.tr_mul(&y) + self.sys.d.tr_mul(&u)))
    }
}

/// A complex vector as the real matrix `[Re v, Im v]`.
fn split(v: &CVector) -> DMatrix<f64> {
    DMatrix::from_fn(v.len(), 2, |r, c| if c == 0 { v[r].re } else { v[r].im })
}

/// The complex vector of `[Re v, Im v]`.
fn join(m: &DMatrix<f64>) -> CVector {
    CVector::from_fn(m.nrows(), |r, _| Complex::new(m[(r, 0)], m[(r, 1)]))
}

/// The level test of the module docs on the Cayley transform `(A_c, B_c, C_c, D_c)` of a
/// system, with the parts of `H(γ)` that do not depend on `γ` formed once: with
/// `R = γ² I - D_cᵀ D_c = L Lᵀ` and `[Y_b Y_c] = L⁻¹ [B_cᵀ  D_cᵀ C_c]`,
///
/// ```text
///   H(γ) = [ A_c + Y_bᵀ Y_c            Y_bᵀ Y_b                 ]
///          [ -(C_cᵀ C_c + Y_cᵀ Y_c)    -(A_c + Y_bᵀ Y_c)ᵀ       ] ,
/// ```
///
/// one Cholesky factorization, one triangular solve and one Gram product a level.
struct LevelTest {
    /// `A_c`.
    a: DMatrix<f64>,
    /// `[B_cᵀ  D_cᵀ C_c]`, `m x 2n`.
    x: DMatrix<f64>,
    /// `C_cᵀ C_c`.
    ctc: DMatrix<f64>,
    /// `D_cᵀ D_c`.
    dtd: DMatrix<f64>,
}

impl LevelTest {
    /// The products above of the Cayley transform `cont` ([`LiftedSystem::cayley`]).
    fn new(cont: LiftedSystem) -> LevelTest {
        let n = cont.a.nrows();
        // `Xᵀ Y` as `(Xᵀ) Y`: nalgebra's blocked product, where `tr_mul` takes dot products.
        let d_t = cont.d.transpose();
        let mut x = DMatrix::zeros(cont.b.ncols(), 2 * n);
        x.columns_mut(0, n).copy_from(&cont.b.transpose());
        x.columns_mut(n, n).copy_from(&(&d_t * &cont.c));
        LevelTest { x, ctc: cont.c.transpose() * &cont.c, dtd: d_t * cont.d, a: cont.a }
    }

    /// `σ_max(D_c)`, by [`largest_eigenvalue`] of `D_cᵀ D_c`: a lower bound where the
    /// Lanczos iteration falls short, and the Cholesky factor of `R` at each level is the
    /// test that the level lies above it ([`NormError::Feedthrough`]).
    fn feedthrough(&self) -> f64 {
        largest_eigenvalue(self.dtd.nrows(), MAX_STEPS, &|v| join(&(&self.dtd * split(v)))).value.sqrt()
    }

    /// The frequencies `ω = 2 atan ν` in `[0, π)`, ascending, of the imaginary eigenvalues
    /// `iν` of `H(level)`: where some singular value of the response equals `level`. An
    /// eigenvalue counts as imaginary within `1e-6 ||H||` of the axis, well above the
    /// `√ε ||H||` by which rounding can move a nearly double pair off it: a false one only
    /// adds a midpoint, whose value decides. The caller's levels lie above `σ_max(D_c)`, so
    /// `H` exists.
    ///
    /// # Errors
    /// [`NormError::Lapack`] if LAPACK's QR iteration fails on `H`;
    /// [`NormError::Feedthrough`] for a level at or below `σ_max(D_c)` in rounding.
    fn crossings(&self, level: f64) -> Result<Vec<f64>, NormError> {
        let n = self.a.nrows();
        let m = self.dtd.nrows();
        let r = DMatrix::<f64>::identity(m, m) * (level * level) - &self.dtd;
        let Some(y) = cholesky_whiten(r, self.x.clone())? else { return Err(NormError::Feedthrough { level }) };
        let yty = y.transpose() * &y;
        let f = &self.a + yty.view((0, n), (n, n));
        let mut h = DMatrix::zeros(2 * n, 2 * n);
        h.view_mut((0, 0), (n, n)).copy_from(&f);
        h.view_mut((0, n), (n, n)).copy_from(&yty.view((0, 0), (n, n)));
        h.view_mut((n, 0), (n, n)).copy_from(&-(&self.ctc + yty.view((n, n), (n, n))));
        h.view_mut((n, n), (n, n)).copy_from(&-f.transpose());
        let tol = 1e-6 * h.norm();
        let mut omega: Vec<f64> =
            eigenvalues(h)?.iter().filter(|l| l.re.abs() <= tol && l.im >= 0.0).map(|l| 2.0 * l.im.atan()).collect();
        omega.sort_by(f64::total_cmp);
        Ok(omega)
    }
}

/// `m`'s columns without the zero ones, each set of `k` equal columns kept once (where it
/// first appears) and scaled by `√k`: `M Mᵀ` unchanged. Columns are compared entry by
/// entry, after a hash of their bits (`-0` counts as `0`).
fn merge_columns(m: &DMatrix<f64>) -> DMatrix<f64> {
    use std::hash::{DefaultHasher, Hash, Hasher};
    let rows = m.nrows();
    let column = |c: usize| &m.as_slice()[c * rows..(c + 1) * rows];
    let mut by_hash: HashMap<u64, Vec<usize>> = HashMap::new();
    // (column, count) of the columns kept.
    let mut kept: Vec<(usize, usize)> = Vec::new();
    for c in 0..m.ncols() {
        let col = column(c);
        if col.iter().all(|v| *v == 0.0) {
            continue;
        }
        let mut hasher = DefaultHasher::new();
        col.iter().for_each(|v| (v + 0.0).to_bits().hash(&mut hasher));
        let same = by_hash.entry(hasher.finish()).or_default();
        match same.iter().find(|&&k| column(kept[k].0) == col) {
            Some(&k) => kept[k].1 += 1,
            None => {
                same.push(kept.len());
                kept.push((c, 1));
            }
        }
    }
    DMatrix::from_fn(rows, kept.len(), |r, k| m[(r, kept[k].0)] * (kept[k].1 as f64).sqrt())
}

/// `f` at every point of `grid`, in order, on up to `available_parallelism` threads (the
/// values do not depend on the split).
fn evaluate<T: Send>(grid: &[f64], f: &(dyn Fn(f64) -> T + Sync)) -> Vec<T> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(grid.len().max(1));
    let chunk = grid.len().div_ceil(threads).max(1);
    std::thread::scope(|scope| {
        let parts: Vec<_> = grid
            .chunks(chunk)
            .map(|part| scope.spawn(move || part.iter().map(|&w| f(w)).collect::<Vec<_>>()))
            .collect();
        parts.into_iter().flat_map(|p| p.join().unwrap_or_else(|e| std::panic::resume_unwind(e))).collect()
    })
}

/// `ρ(M)`, the largest eigenvalue modulus (0 for an empty matrix), from [`eigenvalues`];
/// NaN, which no stability test `ρ < 1` passes, if LAPACK fails or an eigenvalue is not
/// finite.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    eigenvalues(m.clone()).map_or(f64::NAN, |eig| largest_modulus(&eig))
}

/// The largest modulus of `eig` (0 if empty), NaN if one is not finite.
fn largest_modulus(eig: &[Complex<f64>]) -> f64 {
    eig.iter().map(|l| l.norm()).try_fold(0.0, |top: f64, r| r.is_finite().then(|| top.max(r))).unwrap_or(f64::NAN)
}

/// `[0, s_0, s_0 + s_1, ..]`: offsets of stacked blocks of the given sizes, with the total
/// last.
fn offsets(sizes: impl Iterator<Item = usize>) -> Vec<usize> {
    std::iter::once(0)
        .chain(sizes.scan(0, |acc, s| {
            *acc += s;
            Some(*acc)
        }))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A stable random LTI system: `n` states, `m` inputs, `p` outputs, `ρ(A) = 0.9`.
    fn random_system(n: usize, m: usize, p: usize, seed: u64) -> LiftedSystem {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut next = move || rng.gen_range(-1.0..1.0);
        let a = DMatrix::from_fn(n, n, |_, _| next());
        let a = &a * (0.9 / spectral_radius(&a));
        let (b, c, d) = (
            DMatrix::from_fn(n, m, |_, _| next()),
            DMatrix::from_fn(p, n, |_, _| next()),
            DMatrix::from_fn(p, m, |_, _| 0.3 * next()),
        );
        LiftedSystem { a, b, c, d }
    }

    /// `C (s I - A)^{-1} B + D` at a complex `s` (`z` for a discrete system).
    fn response(sys: &LiftedSystem, s: Complex<f64>) -> DMatrix<Complex<f64>> {
        let n = sys.a.nrows();
        let resolvent = DMatrix::<Complex<f64>>::identity(n, n) * s - sys.a.map(Complex::from);
        sys.c.map(Complex::from) * resolvent.lu().solve(&sys.b.map(Complex::from)).unwrap() + sys.d.map(Complex::from)
    }

    /// The response's largest singular value by Lanczos equals the SVD's, for systems with
    /// more outputs than inputs, fewer, and as many.
    #[test]
    fn gain_at_equals_the_largest_singular_value() {
        for (m, p, seed) in [(2, 5, 1), (6, 3, 2), (4, 4, 3)] {
            let sys = random_system(7, m, p, seed);
            for omega in [0.0, 0.4, 2.0, std::f64::consts::PI] {
                let svd = response(&sys, Complex::new(omega.cos(), omega.sin())).singular_values().max();
                let got = sys.gain_at(omega);
                assert!((got - svd).abs() <= 1e-13 * svd, "{m} inputs, {p} outputs, omega {omega}: {got} vs {svd}");
            }
        }
    }

    /// The Cayley transform keeps the response, entry by entry: `G_c(iν) = G(e^{iω})`
    /// with `ω = 2 atan ν` (a wrong sign or factor in one of the four formulas breaks it).
    #[test]
    fn cayley_transform_keeps_the_response() {
        let sys = random_system(5, 2, 3, 11);
        let cont = sys.cayley().unwrap();
        for nu in [0.0, 0.3, 1.0, 4.0, 50.0] {
            let omega = 2.0 * f64::atan(nu);
            let g = response(&sys, Complex::new(omega.cos(), omega.sin()));
            let gc = response(&cont, Complex::new(0.0, nu));
            assert!((&g - &gc).norm() <= 1e-12 * g.norm(), "nu {nu}: {g} against {gc}");
        }
    }

    /// At every frequency the Hamiltonian reports, the level is a singular value of the
    /// response; and a level between the response's values at two points is crossed
    /// between them.
    #[test]
    fn hamiltonian_crossings_are_where_a_singular_value_meets_the_level() {
        let sys = random_system(6, 2, 2, 5);
        let test = LevelTest::new(sys.cayley().unwrap());
        let level = 0.5 * (sys.gain_at(0.0) + sys.gain_at(1.0));
        let crossings = test.crossings(level).unwrap();
        assert!(!crossings.is_empty(), "no crossing for a level between two values");
        for w in crossings {
            let g = response(&sys, Complex::new(w.cos(), w.sin()));
            let nearest = g.singular_values().iter().map(|s| (s - level).abs()).fold(f64::INFINITY, f64::min);
            assert!(nearest <= 1e-8 * level, "omega {w}: no singular value within {nearest} of {level}");
        }
    }

    /// LAPACK's eigenvalues of a companion matrix are the roots of its polynomial
    /// `(z - 1)(z - 2)(z - 3)(z² + 1)`, real and complex; none of an empty matrix.
    #[test]
    fn eigenvalues_are_the_roots_of_the_companion_polynomial() {
        // z^5 - 6 z^4 + 12 z^3 - 12 z^2 + 11 z - 6, in the companion form with the
        // coefficients in the last column.
        let mut m = DMatrix::zeros(5, 5);
        for k in 1..5 {
            m[(k, k - 1)] = 1.0;
        }
        for (k, c) in [6.0, -11.0, 12.0, -12.0, 6.0].into_iter().enumerate() {
            m[(k, 4)] = c;
        }
        let mut got = eigenvalues(m).unwrap();
        got.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        let want = [Complex::new(0.0, -1.0), Complex::new(0.0, 1.0), 1.0.into(), 2.0.into(), 3.0.into()];
        for (g, w) in got.iter().zip(want) {
            assert!((g - w).norm() < 1e-12, "{got:?}");
        }
        assert!(eigenvalues(DMatrix::zeros(0, 0)).unwrap().is_empty());
    }

    /// The threaded evaluation returns the values in grid order.
    #[test]
    fn evaluation_keeps_the_grid_order() {
        let grid: Vec<f64> = (0..101).map(f64::from).collect();
        assert_eq!(evaluate(&grid, &|w| 2.0 * w), grid.iter().map(|w| 2.0 * w).collect::<Vec<_>>());
        assert!(evaluate(&[], &|w| w).is_empty());
    }

    /// Compression drops the zero input and output, the copy of output 0 and the copy of
    /// input 0, and keeps the response's singular values; so does the dual.
    #[test]
    fn compression_keeps_the_response() {
        let sys = LiftedSystem {
            a: DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, -0.3]),
            b: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 1.0, 0.5, 0.0, 0.0, 0.5]),
            c: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 0.0, 0.2, 1.0, 1.0, 0.0]),
            d: DMatrix::from_row_slice(
                4,
                4,
                &[0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 0.3, 0.0],
            ),
        };
        let t = sys.compressed();
        assert_eq!((t.b.ncols(), t.c.nrows()), (2, 2), "two distinct inputs and outputs");
        for w in [0.0, 0.7, 3.0] {
            let (g, h, k) = (sys.gain_at(w), t.gain_at(w), t.dual().gain_at(w));
            assert!((g - h).abs() <= 1e-14 * g && (g - k).abs() <= 1e-14 * g, "omega {w}: {g} against {h}, {k}");
        }
        let none = LiftedSystem { d: DMatrix::zeros(0, 4), c: DMatrix::zeros(0, 2), ..sys };
        assert_eq!(none.compressed().gain_at(0.3), 0.0, "no output");
    }

    #[test]
    fn bad_settings_are_refused() {
        let tol = NormSettings::builder().tolerance(0.0).build();
        assert!(matches!(tol, Err(NormError::Settings { field: "tolerance", .. })));
        let iterations = NormSettings::builder().max_iterations(0).build();
        assert!(matches!(iterations, Err(NormError::Settings { field: "max_iterations", .. })));
    }
}
