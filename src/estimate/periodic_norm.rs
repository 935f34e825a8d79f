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
//! rounding, `γ_lb <= ||G||_∞ <= (1 + 2ε) γ_lb` ([`NormSettings`]). The iteration
//! converges quadratically; on the three-tank
//! design's error system it takes two or three levels and about ten evaluations of the
//! response, where the frequency sweep with local refinement it replaced took 600 and
//! bounded nothing between its points.

use super::eigen::{eigenvalues, singular_values_and_rows, EigenError};
use nalgebra::{Complex, DMatrix};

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
    /// A LAPACK routine did not converge: the eigenvalues of `Φ` or of a Hamiltonian
    /// (`dgeev`), of a Gram matrix (`dsyev`), or the SVD of the rank compression (`dgesdd`).
    #[error("LAPACK {routine} failed on a matrix of order {n} (info {info})")]
    Lapack {
        /// The routine.
        routine: &'static str,
        /// The order of the matrix (of a rectangular one, its smaller side).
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
    /// The level-set iteration did not meet its tolerance within `max_iterations`.
    #[error("the l2 gain did not converge in {iterations} levels: at least {lower}")]
    NoConvergence {
        /// Levels tested.
        iterations: usize,
        /// The lower bound reached (a value of the response).
        lower: f64,
    },
}

impl From<EigenError> for NormError {
    fn from(e: EigenError) -> Self {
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
    /// `σ_max(C (e^{iω} I - A)^{-1} B + D)`.
    ///
    /// # Panics
    /// If `e^{iω}` is an eigenvalue of `A` (never for `ρ(A) < 1`).
    pub fn gain_at(&self, omega: f64) -> f64 {
        let n = self.a.nrows();
        let z = Complex::new(omega.cos(), omega.sin());
        let resolvent = DMatrix::<Complex<f64>>::identity(n, n) * z - self.a.map(Complex::from);
        let x = resolvent
            .lu()
            .solve(&self.b.map(Complex::from))
            .expect("e^{i omega} is an eigenvalue of the monodromy matrix");
        // G = C X + D with real C, D: Re G = C Re X + D, Im G = C Im X.
        let (re, im) = (&self.c * x.map(|v| v.re) + &self.d, &self.c * x.map(|v| v.im));
        sigma_max(&re, &im)
    }

    /// The same response up to isometries on both sides: `[C D]` replaced by `Σ_r V_r^T`
    /// of its SVD (`U_r^T [C D]`, the output space it reaches), then `[B; D']` by `U_r Σ_r`
    /// (`[B; D'] V_r`, the input directions it reads). `G^H G` keeps its value through the
    /// first, `G G^H` through the second, so the singular values of the response are the
    /// same at every `ω`, up to the numerical rank's threshold. The lifted error system of
    /// the three-tank design has 48 outputs of rank 33 (copies of buffer samples) and 60
    /// inputs of rank 30, and every frequency point costs a `30 x 30` Gram matrix instead of
    /// a `48 x 48` one.
    ///
    /// # Errors
    /// [`EigenError`] where an SVD does not converge.
    fn compressed(&self) -> Result<LiftedSystem, EigenError> {
        let (n, nw) = (self.a.nrows(), self.b.ncols());
        let mut out = DMatrix::zeros(self.c.nrows(), n + nw);
        out.columns_mut(0, n).copy_from(&self.c);
        out.columns_mut(n, nw).copy_from(&self.d);
        let out = row_space(out)?;
        let r = out.nrows();
        let mut inp = DMatrix::zeros(n + r, nw);
        inp.rows_mut(0, n).copy_from(&self.b);
        inp.rows_mut(n, r).copy_from(&out.columns(n, nw));
        let inp = row_space(inp.transpose())?.transpose();
        Ok(LiftedSystem {
            a: self.a.clone(),
            b: inp.rows(0, n).into_owned(),
            c: out.columns(0, n).into_owned(),
            d: inp.rows(n, r).into_owned(),
        })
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
    /// [`NormError::Lapack`], [`NormError::Feedthrough`] and
    /// [`NormError::NoConvergence`] when rounding defeats the iteration.
    pub fn hinf_norm(&self, settings: &NormSettings) -> Result<L2Gain, NormError> {
        settings.validate()?;
        let eig = eigenvalues(self.a.clone())?;
        let rho = largest_modulus(&eig);
        if rho.is_nan() || rho >= 1.0 {
            return Err(NormError::Unstable { spectral_radius: rho });
        }
        let pi = std::f64::consts::PI;
        let sys = self.compressed()?;
        let peak = |points: &[f64]| {
            let values = evaluate(points, &|w| sys.gain_at(w));
            values
                .into_iter()
                .zip(points.iter().copied())
                .fold((f64::NEG_INFINITY, 0.0), |a, b| if b.0 > a.0 { b } else { a })
        };
        // The first lower bound: a grid of `START_GRID` intervals and the angles of the
        // `START_POLES` eigenvalues of largest modulus (where lightly damped modes peak).
        let mut by_modulus: Vec<&Complex<f64>> = eig.iter().filter(|l| l.norm() > 0.0).collect();
        by_modulus.sort_by(|a, b| b.norm().total_cmp(&a.norm()));
        let poles = by_modulus.iter().take(START_POLES).map(|l| l.arg().abs());
        let start = grid(START_GRID, poles);
        let (mut gain, mut frequency) = peak(&start);
        let mut evaluations = start.len();
        if gain == 0.0 {
            // Zero there: decide on the full grid and every angle.
            let full = grid((self.a.nrows() + 2) / 2, by_modulus.iter().map(|l| l.arg().abs()));
            (gain, frequency) = peak(&full);
            evaluations += full.len();
        }
        let result = |gain, frequency, evaluations| Ok(L2Gain { gain, frequency, spectral_radius: rho, evaluations });
        if gain == 0.0 {
            return result(0.0, 0.0, evaluations);
        }
        let continuous = sys.cayley();
        // `D_c` is the response at `ω = π`, computed another way: the levels must lie above
        // both values for `R` to be positive definite.
        let feedthrough = sigma_max(&continuous.d, &DMatrix::zeros(continuous.d.nrows(), continuous.d.ncols()));
        if feedthrough > gain {
            (gain, frequency) = (feedthrough, pi);
        }
        for _ in 0..settings.max_iterations {
            let level = (1.0 + 2.0 * settings.tolerance) * gain;
            let crossings = continuous.crossings(level)?;
            let midpoints: Vec<f64> = crossings.windows(2).map(|w| 0.5 * (w[0] + w[1])).collect();
            evaluations += midpoints.len();
            let (top, at) = peak(&midpoints);
            if top > gain {
                (gain, frequency) = (top, at);
            }
            if top <= level {
                return result(gain, frequency, evaluations);
            }
        }
        Err(NormError::NoConvergence { iterations: settings.max_iterations, lower: gain })
    }

    /// The continuous-time system of the Cayley transform (module docs): the same response
    /// at `s = iν` as `self` at `z = e^{iω}`, `ω = 2 atan ν`, with `(I + A)^{-1}` applied
    /// by LU solves. Needs `ρ(A) < 1`.
    fn cayley(&self) -> LiftedSystem {
        let n = self.a.nrows();
        let eye = DMatrix::<f64>::identity(n, n);
        let solve = |lu: &nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>, rhs: DMatrix<f64>| {
            lu.solve(&rhs).expect("I + A is invertible for rho(A) < 1")
        };
        let (lu, lu_t) = ((&eye + &self.a).lu(), (&eye + self.a.transpose()).lu());
        let m_b = solve(&lu, self.b.clone());
        let c_m = solve(&lu_t, self.c.transpose()).transpose();
        let root2 = std::f64::consts::SQRT_2;
        LiftedSystem { a: solve(&lu, &self.a - &eye), b: &m_b * root2, c: c_m * root2, d: &self.d - &self.c * &m_b }
    }

    /// The frequencies `ω = 2 atan ν` in `[0, π)`, ascending, of the imaginary eigenvalues
    /// `iν` of the Hamiltonian `H(level)` of this continuous-time system (module docs):
    /// where some singular value of the response equals `level`. An eigenvalue counts as
    /// imaginary within `1e-6 ||H||` of the axis, well above the `√ε ||H||` by which
    /// rounding can move a nearly double pair off it: a false one only adds a midpoint,
    /// whose value decides. The caller's levels lie above `σ_max(D)`, so `H` exists.
    ///
    /// # Errors
    /// [`NormError::Lapack`] if LAPACK's QR iteration fails on `H`;
    /// [`NormError::Feedthrough`] for a level at or below `σ_max(D)` in rounding.
    fn crossings(&self, level: f64) -> Result<Vec<f64>, NormError> {
        let n = self.a.nrows();
        let m = self.b.ncols();
        let r = DMatrix::<f64>::identity(m, m) * (level * level) - self.d.tr_mul(&self.d);
        let Some(r) = r.cholesky() else { return Err(NormError::Feedthrough { level }) };
        let dt_c = self.d.tr_mul(&self.c);
        let f = &self.a + &self.b * r.solve(&dt_c);
        let mut h = DMatrix::zeros(2 * n, 2 * n);
        h.view_mut((0, 0), (n, n)).copy_from(&f);
        h.view_mut((0, n), (n, n)).copy_from(&(&self.b * r.solve(&self.b.transpose())));
        h.view_mut((n, 0), (n, n)).copy_from(&-(self.c.tr_mul(&self.c) + dt_c.tr_mul(&r.solve(&dt_c))));
        h.view_mut((n, n), (n, n)).copy_from(&-f.transpose());
        let tol = 1e-6 * h.norm();
        let mut omega: Vec<f64> =
            eigenvalues(h)?.iter().filter(|l| l.re.abs() <= tol && l.im >= 0.0).map(|l| 2.0 * l.im.atan()).collect();
        omega.sort_by(f64::total_cmp);
        Ok(omega)
    }
}

/// `σ_max(G) = sqrt(λ_max(G^H G))` of `G = re + i im`, from the Hermitian Gram matrix of
/// `G`'s smaller side, formed in real arithmetic (`G^H G = re^T re + im^T im + i (re^T im -
/// im^T re)`; 0 for an empty matrix). Its largest eigenvalue has a relative error of order
/// the machine epsilon (Weyl: the error is at most `ε ||G||²`), so `σ_max` has too; the
/// symmetric eigenvalues of a `k x k` matrix cost a fraction of the SVD of `G`.
fn sigma_max(re: &DMatrix<f64>, im: &DMatrix<f64>) -> f64 {
    if re.is_empty() {
        return 0.0;
    }
    let (h_re, h_im) = if re.nrows() >= re.ncols() {
        // `X^T Y` as `(X^T) Y`: nalgebra's blocked product, where `tr_mul` takes dot products.
        let (re_t, im_t) = (re.transpose(), im.transpose());
        (&re_t * re + &im_t * im, &re_t * im - &im_t * re)
    } else {
        (re * re.transpose() + im * im.transpose(), im * re.transpose() - re * im.transpose())
    };
    // `λ_max` of the Hermitian `H_re + i H_im` as that of the real symmetric
    // `[H_re -H_im; H_im H_re]` ([`super::eigen`]); nalgebra's eigenvalues where LAPACK
    // does not converge.
    let k = h_re.nrows();
    let embedded = DMatrix::from_fn(2 * k, 2 * k, |r, c| match (r < k, c < k) {
        (true, true) => h_re[(r, c)],
        (false, false) => h_re[(r - k, c - k)],
        (true, false) => -h_im[(r, c - k)],
        (false, true) => h_im[(r - k, c)],
    });
    let top = super::eigen::symmetric_eigenvalues(embedded)
        .map_or_else(|_| h_re.zip_map(&h_im, Complex::new).symmetric_eigenvalues().max(), |w| w[2 * k - 1]);
    top.max(0.0).sqrt()
}

/// `Σ_r V_r^T` of the SVD `m = U Σ V^T` (`r` the numerical rank: singular values above
/// `max(rows, cols) ε σ_max`): a matrix with `m`'s row space and `(Σ_r V_r^T)^T Σ_r V_r^T =
/// m^T m`; `0 x cols` for a zero or empty `m`.
///
/// # Errors
/// [`EigenError`] where `dgesdd` does not converge.
fn row_space(m: DMatrix<f64>) -> Result<DMatrix<f64>, EigenError> {
    let tol = m.nrows().max(m.ncols()) as f64 * f64::EPSILON;
    let (sigma, v_t) = singular_values_and_rows(m)?;
    let top = sigma.first().copied().unwrap_or(0.0);
    let rank = sigma.iter().take_while(|&&s| s > tol * top).count();
    Ok(DMatrix::from_fn(rank, v_t.ncols(), |r, c| sigma[r] * v_t[(r, c)]))
}

/// `f` at every point of `grid`, in order, on up to `available_parallelism` threads (the
/// values do not depend on the split).
fn evaluate(grid: &[f64], f: &(dyn Fn(f64) -> f64 + Sync)) -> Vec<f64> {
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

    /// `σ_max` from the Gram matrix equals the largest singular value of the SVD, for tall,
    /// wide and rank-one complex matrices.
    #[test]
    fn sigma_max_equals_the_largest_singular_value() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
        let mut next = move || rng.gen_range(-1.0..1.0);
        let parts = |g: &DMatrix<Complex<f64>>| sigma_max(&g.map(|v| v.re), &g.map(|v| v.im));
        for (r, c) in [(7, 3), (3, 7), (5, 5), (1, 4)] {
            let g = DMatrix::from_fn(r, c, |_, _| Complex::new(next(), next()));
            let svd = g.singular_values().max();
            assert!((parts(&g) - svd).abs() <= 1e-14 * svd, "{r}x{c}: {} vs {svd}", parts(&g));
        }
        let u = DMatrix::from_fn(6, 1, |_, _| Complex::new(next(), next()));
        let rank_one = &u * u.adjoint();
        let svd = rank_one.singular_values().max();
        assert!((parts(&rank_one) - svd).abs() <= 1e-14 * svd);
    }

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

    /// The Cayley transform keeps the response, entry by entry: `G_c(iν) = G(e^{iω})`
    /// with `ω = 2 atan ν` (a wrong sign or factor in one of the four formulas breaks it).
    #[test]
    fn cayley_transform_keeps_the_response() {
        let sys = random_system(5, 2, 3, 11);
        let cont = sys.cayley();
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
        let cont = sys.cayley();
        let level = 0.5 * (sys.gain_at(0.0) + sys.gain_at(1.0));
        let crossings = cont.crossings(level).unwrap();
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

    /// Compression drops the zero input and output, the copy of output 0 and the input
    /// that only repeats input 0, and keeps the response's singular values.
    #[test]
    fn compression_keeps_the_response() {
        let sys = LiftedSystem {
            a: DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.0, -0.3]),
            b: DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 2.0, 0.5, 0.0, 0.0, 1.0]),
            c: DMatrix::from_row_slice(4, 2, &[1.0, 0.0, 0.0, 0.0, 0.2, 1.0, 1.0, 0.0]),
            d: DMatrix::from_row_slice(
                4,
                4,
                &[0.0, 0.0, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.2, 0.0, 0.0, 0.3, 0.0],
            ),
        };
        let t = sys.compressed().unwrap();
        assert_eq!((t.b.ncols(), t.c.nrows()), (2, 2), "rank 2 on both sides");
        for w in [0.0, 0.7, 3.0] {
            let (g, h) = (sys.gain_at(w), t.gain_at(w));
            assert!((g - h).abs() <= 1e-14 * g, "omega {w}: {g} against {h}");
        }
        let none = LiftedSystem { d: DMatrix::zeros(0, 4), c: DMatrix::zeros(0, 2), ..sys };
        assert_eq!(none.compressed().unwrap().gain_at(0.3), 0.0, "no output");
    }

    #[test]
    fn bad_settings_are_refused() {
        let tol = NormSettings::builder().tolerance(0.0).build();
        assert!(matches!(tol, Err(NormError::Settings { field: "tolerance", .. })));
        let iterations = NormSettings::builder().max_iterations(0).build();
        assert!(matches!(iterations, Err(NormError::Settings { field: "max_iterations", .. })));
    }
}
