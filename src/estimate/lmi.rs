//! Linear matrix inequalities (LMIs) solved as semidefinite programs with clarabel.
//!
//! A [`Problem`] owns decision variables: symmetric and full matrices, each optionally with
//! a fixed sparsity pattern, and scalars. Affine [`Expr`]essions of them fill the blocks of
//! symmetric [`BlockMatrix`]es `F(x)`, and each block matrix is constrained with a
//! [`Sense`]:
//!
//! ```text
//!   F(x) << 0  imposed as  F(x) <= -eps I        F(x) <= 0  as stated
//!   F(x) >> 0  imposed as  F(x) >=  eps I        F(x) >= 0  as stated
//! ```
//!
//! with the margin `eps` of [`LmiSettings::eps`]. [`Problem::solve`] minimises the linear
//! [`Objective`] `c^T x` (a `gamma`, a trace) over these LMIs; [`Problem::feasp`] instead
//! solves MATLAB LMI Lab's feasibility problem
//!
//! ```text
//!   t_min = min t  subject to  G_k(x) <= t I  for every strict LMI k,  ||x||_2 <= R,
//! ```
//!
//! the non-strict LMIs kept as they are; `t_min < 0` means the strict LMIs hold at the
//! returned `x`, `t_min > 0` (up to the radius `R`) that they have no solution.
//!
//! # Conic form
//! Write every LMI in the negative form `G(x) = G_0 + sum_i x_i G_i <= -eps I` (`G = F`
//! for `<<`/`<=`, `G = -F` for `>>`/`>=`). clarabel solves
//! `min c^T x  s.t.  A x + s = b,  s in K`; the LMI becomes `s = svec(-G(x) - eps I)` in
//! `PSDTriangleConeT(m)`, so column `i` of `A` is `svec(G_i)` and `b = svec(-G_0 - eps I)`,
//! with `svec` the scaled upper-triangle layout of the private `svec` module. Exact zeros are
//! left out of `A` so that clarabel's chordal decomposition can split the cones.
//!
//! # Verification
//! clarabel's `Solved` and `AlmostSolved` count only after a check in `f64`: every `G_k(x)`
//! is evaluated from the expressions (not from the conic data) and its eigenvalues computed
//! with `nalgebra::SymmetricEigen`. A strict LMI passes when `lambda_max(G_k(x)) < 0`, a
//! non-strict one when `lambda_max(G_k(x)) <= check_tol max(1, ||G_k(x)||_2)`
//! ([`LmiSettings::check_tol`]). The [`Report`] gives the largest `lambda_max` over the LMIs
//! (the worst margin), clarabel's status, iterations and time.
//!
//! # Example
//! The discrete Lyapunov LMI `A^T P A - P + I <= 0` with `tr P` minimised has the solution
//! of `A^T P A - P = -I` as its optimum; for scalar `A = a`, `P = 1 / (1 - a^2)`:
//!
//! ```
//! use nalgebra::DMatrix;
//! use wncs::estimate::lmi::{BlockMatrix, Expr, LmiSettings, Objective, Problem, Sense};
//!
//! let a = DMatrix::from_element(1, 1, 0.5);
//! let mut problem = Problem::new();
//! let p = problem.symmetric("P", 1);
//! let f = Expr::term(&a.transpose(), p, &a) - Expr::var(p) + Expr::identity(1);
//! problem.constrain("Lyapunov", BlockMatrix::single(1, f), Sense::NegativeSemidefinite)?;
//! problem.minimize(&Objective::new().trace(p))?;
//! let solution = problem.solve(&LmiSettings::default())?;
//! assert!((solution.value(p)[(0, 0)] - 1.0 / (1.0 - 0.25)).abs() < 1e-6);
//! # Ok::<(), wncs::estimate::lmi::LmiError>(())
//! ```

mod expr;
mod svec;

pub use expr::{Expr, MatrixVar, ScalarVar};

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use expr::Term;
use nalgebra::{DMatrix, SymmetricEigen};
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Relative tolerance of the symmetry check of diagonal blocks: the coefficients of
/// `E_rc` and `E_cr` may differ by `SYMMETRY_TOL` times the largest coefficient of the LMI
/// (rounding of the products `L X R`), no more.
const SYMMETRY_TOL: f64 = 1e-10;

/// Errors of building or solving an LMI problem. Build errors name the LMI (and its block);
/// solve errors carry clarabel's status.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum LmiError {
    /// A block of an LMI does not fit: a term's factors do not match its variable, the
    /// term's shape is not the block's, or the block index is out of range.
    #[error("LMI `{lmi}`, block ({}, {}): {detail}", block.0, block.1)]
    Dimension {
        /// The LMI's name.
        lmi: String,
        /// The block `(i, j)` as the caller gave it.
        block: (usize, usize),
        /// What does not fit.
        detail: String,
    },
    /// An off-diagonal block was given both as `(i, j)` and `(j, i)`, or one block twice.
    #[error("LMI `{lmi}`, block ({}, {}): given twice; give each block of one triangle once", block.0, block.1)]
    BlockTwice {
        /// The LMI's name.
        lmi: String,
        /// The block given the second time.
        block: (usize, usize),
    },
    /// A diagonal block `E(x)` is not symmetric for all `x` (write `He(M) = M + M^T` with
    /// [`Expr::he`]).
    #[error("LMI `{lmi}`, diagonal block ({block}, {block}) is not symmetric: |E - E^T| reaches {asymmetry:e}")]
    NotSymmetric {
        /// The LMI's name.
        lmi: String,
        /// The diagonal block `i` of `(i, i)`.
        block: usize,
        /// The largest asymmetry of a coefficient or of the constant.
        asymmetry: f64,
    },
    /// An LMI of size 0.
    #[error("LMI `{lmi}` has size 0")]
    Empty {
        /// The LMI's name.
        lmi: String,
    },
    /// A variable handle from another problem (or from a clone that has diverged).
    #[error("{context}: the variable does not belong to this problem")]
    ForeignVariable {
        /// Where it was used, e.g. ``LMI `brl`, block (0, 1), term 2``.
        context: String,
    },
    /// A constant matrix or coefficient holds NaN or an infinity.
    #[error("{context}: every entry must be finite")]
    NonFinite {
        /// Where, e.g. ``LMI `brl`, block (0, 1), term 2``.
        context: String,
    },
    /// The mask of a symmetric variable is not square and symmetric.
    #[error("variable `{variable}`: the mask of a symmetric variable must be square and symmetric")]
    BadMask {
        /// The variable's name.
        variable: String,
    },
    /// An objective term does not fit its variable.
    #[error("objective: {detail}")]
    Objective {
        /// What does not fit.
        detail: String,
    },
    /// A setting is out of range.
    #[error("setting `{field}`: {message}")]
    Settings {
        /// The field of [`LmiSettings`].
        field: &'static str,
        /// Why.
        message: String,
    },
    /// [`Problem::feasp`] on a problem without a strict LMI (`t` would be free).
    #[error("feasp needs at least one strict LMI (NegativeDefinite or PositiveDefinite)")]
    NoStrictLmi,
    /// clarabel refused the data or the settings (a bug of this layer if it happens).
    #[error("clarabel refused the problem: {0}")]
    Solver(String),
    /// clarabel found an infeasibility certificate (also at reduced accuracy, `Almost*`).
    #[error("{certificate} (clarabel: {status})")]
    Infeasible {
        /// Which problem has no solution.
        certificate: Certificate,
        /// clarabel's status, e.g. `PrimalInfeasible`.
        status: String,
    },
    /// clarabel stopped without an answer: numerical trouble, insufficient progress, the
    /// iteration or time limit, or a non-finite solution.
    #[error("no answer: clarabel stopped with {status} after {iterations} iterations")]
    Unknown {
        /// clarabel's status.
        status: String,
        /// Iterations done.
        iterations: u32,
    },
    /// clarabel reported a solution but an LMI fails its eigenvalue check at it.
    #[error(
        "LMI `{lmi}` fails at the solution: lambda_max = {max_eigenvalue:e}, limit {limit:e} (clarabel: {status})"
    )]
    Verification {
        /// The LMI's name.
        lmi: String,
        /// `lambda_max(G(x))` in the negative form.
        max_eigenvalue: f64,
        /// The limit it exceeds.
        limit: f64,
        /// clarabel's status.
        status: String,
    },
}

/// Which side of the conic problem clarabel proved infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Certificate {
    /// Primal infeasible: no `x` satisfies the LMIs (with their margins).
    Primal,
    /// Dual infeasible: the objective is unbounded below on the LMIs' feasible set.
    Dual,
}

impl std::fmt::Display for Certificate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Certificate::Primal => write!(f, "infeasible: no x satisfies the LMIs"),
            Certificate::Dual => write!(f, "dual infeasible: the objective is unbounded below on the LMIs"),
        }
    }
}

/// Settings of [`Problem::solve`] and [`Problem::feasp`]. Build them with
/// [`LmiSettings::builder`] (which validates), or take [`LmiSettings::default`].
#[derive(Debug, Clone, PartialEq)]
pub struct LmiSettings {
    /// Margin `eps >= 0` of strict LMIs: `F << 0` is imposed as `F(x) <= -eps I`. Absolute,
    /// so meant for data of order 1 (scale the data rather than eps). Default `1e-6`: 100
    /// times the solver tolerances, so that the returned point is strictly feasible in
    /// `f64` although clarabel meets `A x + s = b` only to about `tol_feas`.
    pub eps: f64,
    /// clarabel's absolute and relative duality-gap tolerances (`tol_gap_abs`,
    /// `tol_gap_rel`). Default `1e-8`.
    pub tol_gap: f64,
    /// clarabel's primal and dual feasibility tolerance (`tol_feas`). Default `1e-8`.
    pub tol_feas: f64,
    /// clarabel's absolute and relative infeasibility tolerances (`tol_infeas_abs`,
    /// `tol_infeas_rel`). Default `1e-8`.
    pub tol_infeas: f64,
    /// Iteration limit. Default 200.
    pub max_iter: u32,
    /// clarabel's iterative refinement of every KKT solve (`iterative_refinement_enable`).
    /// Default `true`. It costs about 40 % of a solve of the Theorem 2 LMIs; a caller that
    /// certifies the answer by other means ([`crate::estimate::design`]: the exact l2 gain)
    /// can turn it off.
    pub iterative_refinement: bool,
    /// Threads of clarabel's KKT factorisation (`max_threads`: used by faer's supernodal LDL,
    /// which clarabel picks for the Theorem 2 LMIs, and not by QDLDL); 0 lets clarabel
    /// choose (rayon's global pool: every core unless `RAYON_NUM_THREADS` says otherwise).
    /// Default 0. On 2 cores one thread solved the three-tank's Theorem 2 LMIs (KKT
    /// systems of about 1,800 rows) 15 % faster than two (BENCHMARKS.md), so
    /// [`crate::estimate::design`] sets 1.
    pub threads: u32,
    /// Time limit of one solve in seconds. Default `f64::INFINITY` (none).
    pub time_limit: f64,
    /// clarabel's progress table on stdout. Default `false`.
    pub verbose: bool,
    /// Relative tolerance of the check of non-strict LMIs at the solution:
    /// `lambda_max(G(x)) <= check_tol max(1, ||G(x)||_2)`; in feasp also of
    /// `G_k(x) <= t I`. Default `1e-6`.
    pub check_tol: f64,
    /// Feasibility radius `R` of [`Problem::feasp`]: `||x||_2 <= R` keeps `t_min` finite
    /// when the LMIs are homogeneous (MATLAB's `options(3)`). `f64::INFINITY` drops the
    /// bound. Default `1e6`.
    pub feasp_radius: f64,
}

impl Default for LmiSettings {
    /// The defaults documented at each field (those of [`LmiSettingsBuilder::default`]).
    fn default() -> Self {
        LmiSettingsBuilder::default().settings
    }
}

impl LmiSettings {
    /// A builder starting from the defaults.
    pub fn builder() -> LmiSettingsBuilder {
        LmiSettingsBuilder::default()
    }

    /// Checks every field's range.
    ///
    /// # Errors
    /// [`LmiError::Settings`] naming the first field out of range.
    pub fn validate(&self) -> Result<(), LmiError> {
        let bad = |field, message: &str| Err(LmiError::Settings { field, message: message.to_string() });
        let positive = [
            ("tol_gap", self.tol_gap),
            ("tol_feas", self.tol_feas),
            ("tol_infeas", self.tol_infeas),
            ("check_tol", self.check_tol),
        ];
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return bad("eps", &format!("must be finite and >= 0, got {}", self.eps));
        }
        if let Some((field, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return bad(field, &format!("must be finite and > 0, got {v}"));
        }
        if self.max_iter == 0 {
            return bad("max_iter", "must be > 0");
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return bad("time_limit", &format!("must be > 0 (infinity for none), got {}", self.time_limit));
        }
        if self.feasp_radius.is_nan() || self.feasp_radius <= 0.0 {
            return bad("feasp_radius", &format!("must be > 0 (infinity for none), got {}", self.feasp_radius));
        }
        Ok(())
    }
}

/// Builder of [`LmiSettings`]; each setter replaces one field, [`LmiSettingsBuilder::build`]
/// validates.
#[derive(Debug, Clone)]
pub struct LmiSettingsBuilder {
    settings: LmiSettings,
}

impl Default for LmiSettingsBuilder {
    /// A builder holding the documented defaults.
    fn default() -> Self {
        LmiSettingsBuilder {
            settings: LmiSettings {
                eps: 1e-6,
                tol_gap: 1e-8,
                tol_feas: 1e-8,
                tol_infeas: 1e-8,
                max_iter: 200,
                iterative_refinement: true,
                threads: 0,
                time_limit: f64::INFINITY,
                verbose: false,
                check_tol: 1e-6,
                feasp_radius: 1e6,
            },
        }
    }
}

impl LmiSettingsBuilder {
    /// Sets [`LmiSettings::eps`].
    pub fn eps(mut self, eps: f64) -> Self {
        self.settings.eps = eps;
        self
    }

    /// Sets [`LmiSettings::tol_gap`].
    pub fn tol_gap(mut self, tol: f64) -> Self {
        self.settings.tol_gap = tol;
        self
    }

    /// Sets [`LmiSettings::tol_feas`].
    pub fn tol_feas(mut self, tol: f64) -> Self {
        self.settings.tol_feas = tol;
        self
    }

    /// Sets [`LmiSettings::tol_infeas`].
    pub fn tol_infeas(mut self, tol: f64) -> Self {
        self.settings.tol_infeas = tol;
        self
    }

    /// Sets [`LmiSettings::iterative_refinement`].
    pub fn iterative_refinement(mut self, on: bool) -> Self {
        self.settings.iterative_refinement = on;
        self
    }

    /// Sets [`LmiSettings::threads`] (0: clarabel's choice).
    pub fn threads(mut self, threads: u32) -> Self {
        self.settings.threads = threads;
        self
    }

    /// Sets [`LmiSettings::max_iter`].
    pub fn max_iter(mut self, max_iter: u32) -> Self {
        self.settings.max_iter = max_iter;
        self
    }

    /// Sets [`LmiSettings::time_limit`] (seconds).
    pub fn time_limit(mut self, seconds: f64) -> Self {
        self.settings.time_limit = seconds;
        self
    }

    /// Sets [`LmiSettings::verbose`].
    pub fn verbose(mut self, verbose: bool) -> Self {
        self.settings.verbose = verbose;
        self
    }

    /// Sets [`LmiSettings::check_tol`].
    pub fn check_tol(mut self, tol: f64) -> Self {
        self.settings.check_tol = tol;
        self
    }

    /// Sets [`LmiSettings::feasp_radius`].
    pub fn feasp_radius(mut self, radius: f64) -> Self {
        self.settings.feasp_radius = radius;
        self
    }

    /// The settings, validated.
    ///
    /// # Errors
    /// [`LmiError::Settings`] as [`LmiSettings::validate`].
    pub fn build(self) -> Result<LmiSettings, LmiError> {
        self.settings.validate()?;
        Ok(self.settings)
    }
}

/// The direction of an LMI `F(x) ~ 0`; the strict ones carry the margin
/// [`LmiSettings::eps`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sense {
    /// `F(x) << 0`, imposed as `F(x) <= -eps I`.
    NegativeDefinite,
    /// `F(x) <= 0`.
    NegativeSemidefinite,
    /// `F(x) >> 0`, imposed as `F(x) >= eps I`.
    PositiveDefinite,
    /// `F(x) >= 0`.
    PositiveSemidefinite,
}

impl Sense {
    /// `+1` if `G = F`, `-1` if `G = -F` in the negative form `G(x) <= 0`.
    fn sign(self) -> f64 {
        match self {
            Sense::NegativeDefinite | Sense::NegativeSemidefinite => 1.0,
            Sense::PositiveDefinite | Sense::PositiveSemidefinite => -1.0,
        }
    }

    fn strict(self) -> bool {
        matches!(self, Sense::NegativeDefinite | Sense::PositiveDefinite)
    }
}

/// A symmetric block matrix `F(x) = [F_ij(x)]` of expressions with diagonal blocks of the
/// given sizes. Give the blocks of one triangle (upper or lower, or mixed, but each pair
/// `(i, j)`/`(j, i)` once): the other triangle is the transpose. Diagonal blocks must be
/// symmetric expressions. Blocks left out are zero.
#[derive(Debug, Clone)]
pub struct BlockMatrix {
    sizes: Vec<usize>,
    blocks: Vec<(usize, usize, Expr)>,
}

impl BlockMatrix {
    /// An all-zero block matrix with diagonal blocks of sizes `sizes`.
    pub fn new(sizes: &[usize]) -> Self {
        BlockMatrix { sizes: sizes.to_vec(), blocks: Vec::new() }
    }

    /// The `n x n` single-block matrix `F(x) = e`.
    pub fn single(n: usize, e: Expr) -> Self {
        BlockMatrix::new(&[n]).block(0, 0, e)
    }

    /// Sets block `(i, j)` to `e` (`sizes[i] x sizes[j]`); checked by
    /// [`Problem::constrain`].
    pub fn block(mut self, i: usize, j: usize, e: Expr) -> Self {
        self.blocks.push((i, j, e));
        self
    }
}

/// A linear objective `c^T x`, built from scalar-variable and matrix-variable terms.
#[derive(Debug, Clone, Default)]
pub struct Objective {
    terms: Vec<ObjectiveTerm>,
}

#[derive(Debug, Clone)]
enum ObjectiveTerm {
    Scalar(ScalarVar, f64),
    Trace(MatrixVar),
    Inner(DMatrix<f64>, MatrixVar),
}

impl Objective {
    /// The zero objective (a pure feasibility problem).
    pub fn new() -> Self {
        Objective::default()
    }

    /// Adds `c s`.
    pub fn scalar(mut self, s: ScalarVar, c: f64) -> Self {
        self.terms.push(ObjectiveTerm::Scalar(s, c));
        self
    }

    /// Adds `tr X` (`X` square).
    pub fn trace(mut self, x: MatrixVar) -> Self {
        self.terms.push(ObjectiveTerm::Trace(x));
        self
    }

    /// Adds `<W, X> = tr(W^T X) = sum_rc W_rc X_rc` (`W` of the shape of `X`).
    pub fn inner(mut self, w: &DMatrix<f64>, x: MatrixVar) -> Self {
        self.terms.push(ObjectiveTerm::Inner(w.clone(), x));
        self
    }
}

/// The result of checking one LMI at a solution, in the negative form `G(x) <= 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct LmiCheck {
    /// The LMI's name.
    pub name: String,
    /// Its sense.
    pub sense: Sense,
    /// Its size `m` (`F(x)` is `m x m`).
    pub size: usize,
    /// `lambda_max(G(x))`, `G = F` for `<<`/`<=` and `G = -F` for `>>`/`>=`: below 0 by
    /// about `eps` for a strict LMI, about 0 for an active non-strict one.
    pub max_eigenvalue: f64,
    /// The limit it is held to: 0 (strictly) for a strict LMI, `check_tol max(1, ||G(x)||_2)`
    /// for a non-strict one; in feasp `t + check_tol max(1, ||G(x)||_2)` for a strict one.
    pub limit: f64,
    /// Whether `max_eigenvalue` meets `limit` (always, in a [`Problem::solve`] answer).
    pub holds: bool,
}

/// What a solve did: clarabel's status, effort and the checks of every LMI.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// clarabel's status (`Solved` or `AlmostSolved`).
    pub status: String,
    /// clarabel's interior-point iterations.
    pub iterations: u32,
    /// clarabel's own time, set-up (including chordal decomposition) and solve, seconds.
    pub solve_time: f64,
    /// Wall-clock time of the whole call: conic data, clarabel, check, seconds.
    pub total_time: f64,
    /// `c^T x` at the solution, in `f64` (`t` in feasp).
    pub objective: f64,
    /// The worst margin `max_k lambda_max(G_k(x))`, the most positive largest eigenvalue
    /// over all LMIs (negative form).
    pub worst_margin: f64,
    /// Number of scalar decisions of the problem ([`Problem::decisions`]; without feasp's `t`).
    pub decisions: usize,
    /// One check per LMI, in the order of [`Problem::constrain`].
    pub checks: Vec<LmiCheck>,
}

/// A verified solution: the value of every variable, the LMI multipliers and the
/// [`Report`].
#[derive(Debug, Clone)]
pub struct Solution {
    problem: u64,
    values: Vec<DMatrix<f64>>,
    x: Vec<f64>,
    multipliers: Vec<DMatrix<f64>>,
    /// The solve report.
    pub report: Report,
}

impl Solution {
    /// The value of a matrix variable; entries outside its mask are exactly 0.
    ///
    /// # Panics
    /// If `x` is not a variable of the solved problem.
    pub fn value(&self, x: MatrixVar) -> &DMatrix<f64> {
        let v = self.values.get(x.id).filter(|v| x.problem == self.problem && v.shape() == (x.rows, x.cols));
        v.unwrap_or_else(|| panic!("Solution::value: {x:?} is not a variable of this problem"))
    }

    /// The value of a scalar variable.
    ///
    /// # Panics
    /// If `s` is not a variable of the solved problem.
    pub fn scalar(&self, s: ScalarVar) -> f64 {
        let v = self.values.get(s.id).filter(|v| s.problem == self.problem && v.shape() == (1, 1));
        v.unwrap_or_else(|| panic!("Solution::scalar: {s:?} is not a variable of this problem"))[(0, 0)]
    }

    /// The decision vector `x` (every free entry of every variable, in order of creation;
    /// symmetric variables by their upper triangle column by column).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// The multiplier `Z_k >= 0` of LMI `k` (the index [`Problem::constrain`] returned),
    /// the dual variable of `G_k(x) <= -eps I`: complementary, `tr(Z_k (G_k(x) + eps I)) = 0`,
    /// and stationary, `c_i + sum_k tr(Z_k G_k,i) = 0` for every decision `x_i`.
    ///
    /// # Panics
    /// If `k` is not the index of an LMI.
    pub fn multiplier(&self, k: usize) -> &DMatrix<f64> {
        &self.multipliers[k]
    }
}

/// The result of [`Problem::feasp`]: `t_min` and the point attaining it.
#[derive(Debug, Clone)]
pub struct Feasp {
    /// `max_k lambda_max(G_k(x))` over the strict LMIs at the returned `x`, evaluated in
    /// `f64`: `t_min < 0` means every strict LMI holds there; `t_min > 0` that they are
    /// infeasible (within the radius [`LmiSettings::feasp_radius`]).
    pub t_min: f64,
    /// The point; its report's `objective` is clarabel's `t`.
    pub solution: Solution,
}

impl Feasp {
    /// `t_min < 0`: the strict LMIs hold at [`Feasp::solution`] (and the non-strict ones
    /// passed their check).
    pub fn feasible(&self) -> bool {
        self.t_min < 0.0
    }
}

/// One matrix (or scalar, `1 x 1`) variable: which decision holds each entry.
#[derive(Debug, Clone)]
struct Variable {
    name: String,
    rows: usize,
    cols: usize,
    /// Decision index of entry `(r, c)` at `r + c rows`; `None` for a fixed zero. A
    /// symmetric variable maps `(r, c)` and `(c, r)` to the same decision.
    index: Vec<Option<usize>>,
}

impl Variable {
    fn value(&self, x: &[f64]) -> DMatrix<f64> {
        DMatrix::from_fn(self.rows, self.cols, |r, c| self.index[r + c * self.rows].map_or(0.0, |k| x[k]))
    }
}

/// A validated LMI with its coefficients in the negative form `G(x) = G_0 + sum x_i G_i`.
#[derive(Debug, Clone)]
struct Lmi {
    name: String,
    sense: Sense,
    sizes: Vec<usize>,
    blocks: Vec<(usize, usize, Expr)>,
    /// `(i, position, value)`: entry `position` of `svec(G_i)`, exact zeros left out,
    /// sorted.
    coefs: Vec<(usize, usize, f64)>,
    /// `G_0`, symmetric.
    constant: DMatrix<f64>,
}

impl Lmi {
    fn size(&self) -> usize {
        self.sizes.iter().sum()
    }
}

/// Offsets of the diagonal blocks: `o_i = sizes[0] + ... + sizes[i-1]`.
fn offsets(sizes: &[usize]) -> Vec<usize> {
    sizes
        .iter()
        .scan(0, |acc, &s| {
            let o = *acc;
            *acc += s;
            Some(o)
        })
        .collect()
}

/// What is wrong with one term, before the context (LMI, block) is known.
enum TermError {
    Shape(String),
    Foreign,
    NonFinite,
}

/// The conic data `min c^T x s.t. A x + s = b, s in K` of a problem.
struct Conic {
    a: CscMatrix<f64>,
    b: Vec<f64>,
    c: Vec<f64>,
    cones: Vec<SupportedConeT<f64>>,
    /// First row of each LMI's cone.
    rows: Vec<usize>,
}

/// Counter making the handles of different problems distinct.
static NEXT_PROBLEM: AtomicU64 = AtomicU64::new(0);

/// An LMI problem: variables, LMIs and a linear objective. Variables are created with
/// [`Problem::symmetric`], [`Problem::full`], [`Problem::scalar`] (and the `_structured`
/// variants), LMIs added with [`Problem::constrain`], the objective set with
/// [`Problem::minimize`]; [`Problem::solve`] and [`Problem::feasp`] leave the problem as it
/// is, so it can be solved again with other settings.
#[derive(Debug, Clone)]
pub struct Problem {
    id: u64,
    vars: Vec<Variable>,
    /// Number of decisions (free scalar entries).
    n: usize,
    lmis: Vec<Lmi>,
    /// `c` as `(i, c_i)`.
    objective: Vec<(usize, f64)>,
}

impl Default for Problem {
    /// An empty problem.
    fn default() -> Self {
        Problem::new()
    }
}

impl Problem {
    /// An empty problem.
    pub fn new() -> Self {
        Problem {
            id: NEXT_PROBLEM.fetch_add(1, Ordering::Relaxed),
            vars: Vec::new(),
            n: 0,
            lmis: Vec::new(),
            objective: Vec::new(),
        }
    }

    /// Number of scalar decisions so far: `n (n + 1) / 2` per symmetric `n x n` variable,
    /// `rows cols` per full one, one per scalar, fewer with masks.
    pub fn decisions(&self) -> usize {
        self.n
    }

    /// Number of LMIs so far.
    pub fn lmis(&self) -> usize {
        self.lmis.len()
    }

    fn add_variable(
        &mut self,
        name: &str,
        rows: usize,
        cols: usize,
        symmetric: bool,
        free: &dyn Fn(usize, usize) -> bool,
    ) -> usize {
        let mut index = vec![None; rows * cols];
        for c in 0..cols {
            for r in 0..rows {
                if (!symmetric || r <= c) && free(r, c) {
                    index[r + c * rows] = Some(self.n);
                    self.n += 1;
                }
            }
        }
        if symmetric {
            for c in 0..cols {
                for r in c + 1..rows {
                    index[r + c * rows] = index[c + r * rows];
                }
            }
        }
        self.vars.push(Variable { name: name.to_string(), rows, cols, index });
        self.vars.len() - 1
    }

    fn matrix_handle(&self, id: usize) -> MatrixVar {
        MatrixVar { problem: self.id, id, rows: self.vars[id].rows, cols: self.vars[id].cols }
    }

    /// A symmetric `n x n` variable `X = X^T` with `n (n + 1) / 2` decisions.
    pub fn symmetric(&mut self, name: &str, n: usize) -> MatrixVar {
        let id = self.add_variable(name, n, n, true, &|_, _| true);
        self.matrix_handle(id)
    }

    /// A symmetric variable with fixed zeros: entry `(r, c)` is free where `mask[(r, c)]`.
    ///
    /// # Errors
    /// [`LmiError::BadMask`] if `mask` is not square and symmetric.
    pub fn symmetric_structured(&mut self, name: &str, mask: &DMatrix<bool>) -> Result<MatrixVar, LmiError> {
        if !mask.is_square() || mask != &mask.transpose() {
            return Err(LmiError::BadMask { variable: name.to_string() });
        }
        let id = self.add_variable(name, mask.nrows(), mask.ncols(), true, &|r, c| mask[(r, c)]);
        Ok(self.matrix_handle(id))
    }

    /// A full `rows x cols` variable with `rows cols` decisions.
    pub fn full(&mut self, name: &str, rows: usize, cols: usize) -> MatrixVar {
        let id = self.add_variable(name, rows, cols, false, &|_, _| true);
        self.matrix_handle(id)
    }

    /// A full variable of the shape of `mask` with fixed zeros: entry `(r, c)` is free
    /// where `mask[(r, c)]` (e.g. a decentralised gain `L`).
    pub fn full_structured(&mut self, name: &str, mask: &DMatrix<bool>) -> MatrixVar {
        let id = self.add_variable(name, mask.nrows(), mask.ncols(), false, &|r, c| mask[(r, c)]);
        self.matrix_handle(id)
    }

    /// A scalar variable.
    pub fn scalar(&mut self, name: &str) -> ScalarVar {
        ScalarVar { problem: self.id, id: self.add_variable(name, 1, 1, false, &|_, _| true) }
    }

    fn variable(&self, problem: u64, id: usize, shape: (usize, usize)) -> Option<&Variable> {
        self.vars.get(id).filter(|v| problem == self.id && (v.rows, v.cols) == shape)
    }

    /// Checks one term against its block's shape `rows x cols`.
    fn check_term(&self, term: &Term, rows: usize, cols: usize) -> Result<(), TermError> {
        let finite = |m: &DMatrix<f64>| m.iter().all(|v| v.is_finite());
        let (shape, data_ok) = match term {
            Term::Constant(c) => (c.shape(), finite(c)),
            Term::Scalar { var, coef } => {
                self.variable(var.problem, var.id, (1, 1)).ok_or(TermError::Foreign)?;
                (coef.shape(), finite(coef))
            }
            Term::Matrix { left, var, right, transposed } => {
                let v = self.variable(var.problem, var.id, (var.rows, var.cols)).ok_or(TermError::Foreign)?;
                let (inner_l, inner_r, form) =
                    if *transposed { (v.cols, v.rows, "L X^T R") } else { (v.rows, v.cols, "L X R") };
                if left.ncols() != inner_l || right.nrows() != inner_r {
                    return Err(TermError::Shape(format!(
                        "{form} with X = `{}` ({}x{}): L is {}x{}, R is {}x{}",
                        v.name,
                        v.rows,
                        v.cols,
                        left.nrows(),
                        left.ncols(),
                        right.nrows(),
                        right.ncols()
                    )));
                }
                ((left.nrows(), right.ncols()), finite(left) && finite(right))
            }
        };
        if shape != (rows, cols) {
            return Err(TermError::Shape(format!("the term is {}x{}, the block {rows}x{cols}", shape.0, shape.1)));
        }
        if !data_ok {
            return Err(TermError::NonFinite);
        }
        Ok(())
    }

    /// Calls `f(decision, r, c, value)` for every structurally nonzero coefficient of a
    /// checked term (`decision = None` for the constant): `L X R = sum_(a,b) X_ab L[:, a] R[b, :]`
    /// and `L X^T R = sum_(a,b) X_ab L[:, b] R[a, :]`.
    fn for_each_coefficient(&self, term: &Term, f: &mut dyn FnMut(Option<usize>, usize, usize, f64)) {
        let mut dense = |k: Option<usize>, m: &DMatrix<f64>| {
            for c in 0..m.ncols() {
                for r in 0..m.nrows() {
                    if m[(r, c)] != 0.0 {
                        f(k, r, c, m[(r, c)]);
                    }
                }
            }
        };
        match term {
            Term::Constant(m) => dense(None, m),
            Term::Scalar { var, coef } => {
                if let Some(k) = self.vars[var.id].index[0] {
                    dense(Some(k), coef);
                }
            }
            Term::Matrix { left, var, right, transposed } => {
                let v = &self.vars[var.id];
                for b in 0..v.cols {
                    for a in 0..v.rows {
                        let Some(k) = v.index[a + b * v.rows] else { continue };
                        let (lc, rr) = if *transposed { (b, a) } else { (a, b) };
                        for r in 0..left.nrows() {
                            let l = left[(r, lc)];
                            if l == 0.0 {
                                continue;
                            }
                            for c in 0..right.ncols() {
                                let rv = right[(rr, c)];
                                if rv != 0.0 {
                                    f(Some(k), r, c, l * rv);
                                }
                            }
                        }
                    }
                }
            }
        }
    }

    /// Adds the LMI `F(x) ~ 0` named `name` and returns its index (for
    /// [`Solution::multiplier`]). The blocks are checked here; diagonal blocks must be
    /// symmetric expressions, the off-diagonal pair `(i, j)`/`(j, i)` is given once and
    /// its other member is the transpose.
    ///
    /// # Errors
    /// [`LmiError::Dimension`] (naming the LMI and block) if a block index is out of range
    /// or a term's factors or shape do not fit; [`LmiError::BlockTwice`],
    /// [`LmiError::NotSymmetric`], [`LmiError::Empty`], [`LmiError::ForeignVariable`],
    /// [`LmiError::NonFinite`].
    pub fn constrain(&mut self, name: &str, f: BlockMatrix, sense: Sense) -> Result<usize, LmiError> {
        let lmi = self.assemble(name, f, sense)?;
        self.lmis.push(lmi);
        Ok(self.lmis.len() - 1)
    }

    fn assemble(&self, name: &str, f: BlockMatrix, sense: Sense) -> Result<Lmi, LmiError> {
        let BlockMatrix { sizes, blocks } = f;
        let (nb, size) = (sizes.len(), sizes.iter().sum::<usize>());
        if size == 0 {
            return Err(LmiError::Empty { lmi: name.to_string() });
        }
        let mut seen = HashSet::new();
        for &(i, j, ref e) in &blocks {
            if i >= nb || j >= nb {
                let detail = format!("block index out of range: the LMI has {nb}x{nb} blocks");
                return Err(LmiError::Dimension { lmi: name.to_string(), block: (i, j), detail });
            }
            if !seen.insert((i.min(j), i.max(j))) {
                return Err(LmiError::BlockTwice { lmi: name.to_string(), block: (i, j) });
            }
            for (t, term) in e.terms.iter().enumerate() {
                let context = || format!("LMI `{name}`, block ({i}, {j}), term {t}");
                self.check_term(term, sizes[i], sizes[j]).map_err(|err| match err {
                    TermError::Shape(s) => {
                        LmiError::Dimension { lmi: name.to_string(), block: (i, j), detail: format!("term {t}: {s}") }
                    }
                    TermError::Foreign => LmiError::ForeignVariable { context: context() },
                    TermError::NonFinite => LmiError::NonFinite { context: context() },
                })?;
            }
        }

        // Coefficients of the upper triangle of F, keyed (decision, row, column): a diagonal
        // block E contributes (E + E^T) / 2, an off-diagonal one E at (i, j) or E^T at
        // (j, i) when given below the diagonal. `skew` collects E_rc - E_cr of diagonal
        // blocks, which must vanish.
        let off = offsets(&sizes);
        let mut upper: HashMap<(Option<usize>, usize, usize), f64> = HashMap::new();
        let mut skew: HashMap<(Option<usize>, usize, usize), (f64, usize)> = HashMap::new();
        let mut scale = 0.0_f64;
        for (i, j, e) in &blocks {
            let (i, j) = (*i, *j);
            for term in &e.terms {
                self.for_each_coefficient(term, &mut |k, r, c, v| {
                    scale = scale.max(v.abs());
                    if i != j {
                        let (gr, gc) = if i < j { (off[i] + r, off[j] + c) } else { (off[j] + c, off[i] + r) };
                        *upper.entry((k, gr, gc)).or_insert(0.0) += v;
                    } else if r == c {
                        *upper.entry((k, off[i] + r, off[i] + c)).or_insert(0.0) += v;
                    } else {
                        let (gr, gc) = (off[i] + r.min(c), off[i] + r.max(c));
                        *upper.entry((k, gr, gc)).or_insert(0.0) += 0.5 * v;
                        let s = skew.entry((k, gr, gc)).or_insert((0.0, i));
                        s.0 += if r < c { v } else { -v };
                    }
                });
            }
        }
        if let Some(&(asym, block)) = skew.values().max_by(|a, b| a.0.abs().total_cmp(&b.0.abs())) {
            if asym.abs() > SYMMETRY_TOL * scale {
                return Err(LmiError::NotSymmetric { lmi: name.to_string(), block, asymmetry: asym.abs() });
            }
        }

        let sign = sense.sign();
        let mut constant = DMatrix::zeros(size, size);
        let mut coefs = Vec::new();
        for ((k, gr, gc), v) in upper {
            if v == 0.0 {
                continue;
            }
            match k {
                None => {
                    constant[(gr, gc)] = sign * v;
                    constant[(gc, gr)] = sign * v;
                }
                Some(k) => coefs.push((k, svec::index(gr, gc), sign * v * svec::weight(gr, gc))),
            }
        }
        coefs.sort_by_key(|&(k, p, _)| (k, p));
        Ok(Lmi { name: name.to_string(), sense, sizes, blocks, coefs, constant })
    }

    /// Sets the objective `min c^T x` of [`Problem::solve`], replacing an earlier one.
    ///
    /// # Errors
    /// [`LmiError::Objective`] if `tr` is taken of a non-square variable or `W` is not of
    /// its variable's shape; [`LmiError::ForeignVariable`]; [`LmiError::NonFinite`].
    pub fn minimize(&mut self, objective: &Objective) -> Result<(), LmiError> {
        let foreign = || LmiError::ForeignVariable { context: "objective".to_string() };
        let non_finite = || LmiError::NonFinite { context: "objective".to_string() };
        let mut c = Vec::new();
        for term in &objective.terms {
            match term {
                ObjectiveTerm::Scalar(s, w) => {
                    let v = self.variable(s.problem, s.id, (1, 1)).ok_or_else(foreign)?;
                    if !w.is_finite() {
                        return Err(non_finite());
                    }
                    c.extend(v.index[0].map(|k| (k, *w)));
                }
                ObjectiveTerm::Trace(x) => {
                    let v = self.variable(x.problem, x.id, (x.rows, x.cols)).ok_or_else(foreign)?;
                    if v.rows != v.cols {
                        return Err(LmiError::Objective {
                            detail: format!("tr of `{}` which is {}x{}", v.name, v.rows, v.cols),
                        });
                    }
                    c.extend((0..v.rows).filter_map(|d| v.index[d + d * v.rows].map(|k| (k, 1.0))));
                }
                ObjectiveTerm::Inner(w, x) => {
                    let v = self.variable(x.problem, x.id, (x.rows, x.cols)).ok_or_else(foreign)?;
                    if w.shape() != (v.rows, v.cols) {
                        return Err(LmiError::Objective {
                            detail: format!(
                                "<W, `{}`>: W is {}x{}, the variable {}x{}",
                                v.name,
                                w.nrows(),
                                w.ncols(),
                                v.rows,
                                v.cols
                            ),
                        });
                    }
                    if !w.iter().all(|e| e.is_finite()) {
                        return Err(non_finite());
                    }
                    for (e, k) in w.iter().zip(&v.index) {
                        c.extend(k.map(|k| (k, *e)));
                    }
                }
            }
        }
        self.objective = c;
        Ok(())
    }

    /// The conic data; with `feasp`, decision `t` is appended at index `n`.
    ///
    /// Solve: `s_k = svec(-G_k(x) - eps I)` (strict) or `svec(-G_k(x))`, so `A` holds
    /// `svec(G_k,i)` in column `i` and `b_k = svec(-G_k,0 - eps I)`. Feasp: strict LMIs
    /// become `s_k = svec(-G_k(x) + t I)` (column `t` holds `-svec(I)`) and the radius adds
    /// `(R, x) in SOC`: rows `R` in `b` and `-I` in `A`.
    fn conic(&self, settings: &LmiSettings, feasp: bool) -> Conic {
        let n = self.n + usize::from(feasp);
        let (mut triplets, mut b, mut cones, mut rows) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for lmi in &self.lmis {
            let (m, row) = (lmi.size(), b.len());
            let mut g0 = lmi.constant.clone();
            if lmi.sense.strict() && !feasp {
                for d in 0..m {
                    g0[(d, d)] += settings.eps;
                }
            }
            b.extend(svec::svec(&(-g0)));
            triplets.extend(lmi.coefs.iter().map(|&(k, p, v)| (row + p, k, v)));
            if lmi.sense.strict() && feasp {
                triplets.extend((0..m).map(|d| (row + svec::index(d, d), self.n, -1.0)));
            }
            // A 1x1 LMI is a scalar inequality s >= 0: the same one-entry layout.
            cones.push(if m == 1 { SupportedConeT::NonnegativeConeT(1) } else { SupportedConeT::PSDTriangleConeT(m) });
            rows.push(row);
        }
        if feasp && settings.feasp_radius.is_finite() {
            let row = b.len();
            b.push(settings.feasp_radius);
            b.extend(std::iter::repeat_n(0.0, self.n));
            triplets.extend((0..self.n).map(|i| (row + 1 + i, i, -1.0)));
            cones.push(SupportedConeT::SecondOrderConeT(self.n + 1));
        }
        let mut c = vec![0.0; n];
        if feasp {
            c[self.n] = 1.0;
        } else {
            for &(k, w) in &self.objective {
                c[k] += w;
            }
        }
        Conic { a: csc(b.len(), n, triplets), b, c, cones, rows }
    }

    /// `G(x)` of an LMI, evaluated from its block expressions (independently of the conic
    /// data) with the variables' values.
    fn evaluate(&self, lmi: &Lmi, values: &[DMatrix<f64>]) -> DMatrix<f64> {
        let off = offsets(&lmi.sizes);
        let m = lmi.size();
        let mut f = DMatrix::zeros(m, m);
        for &(i, j, ref e) in &lmi.blocks {
            let (ri, cj) = (lmi.sizes[i], lmi.sizes[j]);
            let mut v = DMatrix::zeros(ri, cj);
            for term in &e.terms {
                match term {
                    Term::Constant(c) => v += c,
                    Term::Scalar { var, coef } => v += coef * values[var.id][(0, 0)],
                    Term::Matrix { left, var, right, transposed } => {
                        let x = &values[var.id];
                        v += if *transposed { left * x.transpose() * right } else { left * x * right };
                    }
                }
            }
            if i == j {
                f.view_mut((off[i], off[i]), (ri, ri)).copy_from(&((&v + v.transpose()) * 0.5));
            } else {
                f.view_mut((off[i], off[j]), (ri, cj)).copy_from(&v);
                f.view_mut((off[j], off[i]), (cj, ri)).copy_from(&v.transpose());
            }
        }
        f * lmi.sense.sign()
    }

    /// Solves `min c^T x` subject to the LMIs and returns the verified solution.
    ///
    /// # Errors
    /// [`LmiError::Settings`]; [`LmiError::Infeasible`] on a (reduced-accuracy) primal or
    /// dual infeasibility certificate; [`LmiError::Unknown`] on `NumericalError`,
    /// `InsufficientProgress`, `MaxIterations`, `MaxTime` or a non-finite point;
    /// [`LmiError::Verification`] if clarabel reports a solution that fails the eigenvalue
    /// check ([`LmiSettings::check_tol`]).
    pub fn solve(&self, settings: &LmiSettings) -> Result<Solution, LmiError> {
        let solution = self.solve_unchecked(settings)?;
        verdict(&solution.report.checks, &solution.report.status)?;
        Ok(solution)
    }

    /// [`Problem::solve`] without the verdict of the eigenvalue check: clarabel's point
    /// (`Solved` or `AlmostSolved`) with the check of every LMI in its report, passed or
    /// not ([`LmiCheck::holds`]), for a caller that certifies the point by other means (the
    /// design's exact l2 gain). An LMI whose entries span many orders of magnitude can
    /// miss its margin `eps` by clarabel's absolute error, which grows with `||x||`.
    ///
    /// # Errors
    /// As [`Problem::solve`], except [`LmiError::Verification`].
    pub fn solve_unchecked(&self, settings: &LmiSettings) -> Result<Solution, LmiError> {
        let start = Instant::now();
        let raw = self.run(settings, false)?;
        let checks = self.checks(&raw, None, settings.check_tol);
        Ok(raw.into_solution(self.id, checks, start))
    }

    /// MATLAB LMI Lab's `feasp`: `t_min = min t` subject to `G_k(x) <= t I` for every strict
    /// LMI, the non-strict LMIs as they are and `||x||_2 <= R`
    /// ([`LmiSettings::feasp_radius`]); [`LmiSettings::eps`] and the objective are not used.
    /// `t_min` is evaluated at the returned point in `f64`.
    ///
    /// # Errors
    /// [`LmiError::NoStrictLmi`]; the errors of [`Problem::solve`] (an infeasibility here
    /// comes from the non-strict LMIs; a strict LMI that fails `G_k(x) <= t I` or a
    /// non-strict one failing its check is a [`LmiError::Verification`]).
    pub fn feasp(&self, settings: &LmiSettings) -> Result<Feasp, LmiError> {
        if !self.lmis.iter().any(|l| l.sense.strict()) {
            return Err(LmiError::NoStrictLmi);
        }
        let start = Instant::now();
        let raw = self.run(settings, true)?;
        let checks = self.checks(&raw, Some(raw.t), settings.check_tol);
        verdict(&checks, &raw.status)?;
        let strict = checks.iter().filter(|c| c.sense.strict());
        let t_min = strict.map(|c| c.max_eigenvalue).fold(f64::NEG_INFINITY, f64::max);
        Ok(Feasp { t_min, solution: raw.into_solution(self.id, checks, start) })
    }

    /// The check of every LMI at the point (see [`judge`]).
    fn checks(&self, raw: &Raw, feasp_t: Option<f64>, check_tol: f64) -> Vec<LmiCheck> {
        self.lmis
            .iter()
            .zip(&raw.spectra)
            .map(|(lmi, &(max_eigenvalue, norm))| {
                let (limit, holds) = judge(lmi.sense.strict(), feasp_t, max_eigenvalue, norm, check_tol);
                LmiCheck { name: lmi.name.clone(), sense: lmi.sense, size: lmi.size(), max_eigenvalue, limit, holds }
            })
            .collect()
    }

    /// Builds the conic data, runs clarabel, maps its status, and evaluates every LMI at
    /// the point.
    fn run(&self, settings: &LmiSettings, feasp: bool) -> Result<Raw, LmiError> {
        settings.validate()?;
        crate::one_blas_thread();
        let data = self.conic(settings, feasp);
        let n = data.c.len();
        let clarabel_settings = DefaultSettingsBuilder::default()
            .max_iter(settings.max_iter)
            .iterative_refinement_enable(settings.iterative_refinement)
            .max_threads(settings.threads)
            .time_limit(settings.time_limit)
            .verbose(settings.verbose)
            .tol_gap_abs(settings.tol_gap)
            .tol_gap_rel(settings.tol_gap)
            .tol_feas(settings.tol_feas)
            .tol_infeas_abs(settings.tol_infeas)
            .tol_infeas_rel(settings.tol_infeas)
            .build()
            .map_err(|e| LmiError::Solver(e.to_string()))?;
        let p = CscMatrix::zeros((n, n));
        let mut solver = DefaultSolver::new(&p, &data.c, &data.a, &data.b, &data.cones, clarabel_settings)
            .map_err(|e| LmiError::Solver(e.to_string()))?;
        solver.solve();
        let sol = &solver.solution;
        let status = sol.status.to_string();
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {}
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                return Err(LmiError::Infeasible { certificate: Certificate::Primal, status });
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                return Err(LmiError::Infeasible { certificate: Certificate::Dual, status });
            }
            _ => return Err(LmiError::Unknown { status, iterations: sol.iterations }),
        }
        if !sol.x.iter().all(|v| v.is_finite()) {
            return Err(LmiError::Unknown {
                status: format!("{status} with a non-finite x"),
                iterations: sol.iterations,
            });
        }
        let x = sol.x[..self.n].to_vec();
        let values: Vec<DMatrix<f64>> = self.vars.iter().map(|v| v.value(&x)).collect();
        let spectra = self
            .lmis
            .iter()
            .map(|lmi| {
                let eig = SymmetricEigen::new(self.evaluate(lmi, &values)).eigenvalues;
                (eig.max(), eig.amax())
            })
            .collect();
        let multipliers = self
            .lmis
            .iter()
            .zip(&data.rows)
            .map(|(lmi, &row)| {
                let m = lmi.size();
                svec::smat(&sol.z[row..row + svec::dim(m)], m)
            })
            .collect();
        let objective = data.c.iter().zip(&sol.x).map(|(c, x)| c * x).sum();
        Ok(Raw {
            t: if feasp { sol.x[self.n] } else { 0.0 },
            x,
            values,
            multipliers,
            spectra,
            objective,
            status,
            iterations: sol.iterations,
            solve_time: sol.solve_time,
        })
    }
}

/// A solved point before its checks are judged.
struct Raw {
    x: Vec<f64>,
    /// clarabel's `t` in feasp, else 0.
    t: f64,
    values: Vec<DMatrix<f64>>,
    multipliers: Vec<DMatrix<f64>>,
    /// `(lambda_max(G_k(x)), ||G_k(x)||_2)` per LMI.
    spectra: Vec<(f64, f64)>,
    objective: f64,
    status: String,
    iterations: u32,
    solve_time: f64,
}

impl Raw {
    fn into_solution(self, problem: u64, checks: Vec<LmiCheck>, start: Instant) -> Solution {
        let worst_margin = checks.iter().map(|c| c.max_eigenvalue).fold(f64::NEG_INFINITY, f64::max);
        let decisions = self.x.len();
        Solution {
            problem,
            values: self.values,
            x: self.x,
            multipliers: self.multipliers,
            report: Report {
                status: self.status,
                iterations: self.iterations,
                solve_time: self.solve_time,
                total_time: start.elapsed().as_secs_f64(),
                objective: self.objective,
                worst_margin,
                decisions,
                checks,
            },
        }
    }
}

/// [`LmiError::Verification`] for the first check that fails.
fn verdict(checks: &[LmiCheck], status: &str) -> Result<(), LmiError> {
    match checks.iter().find(|c| !c.holds) {
        Some(c) => Err(LmiError::Verification {
            lmi: c.name.clone(),
            max_eigenvalue: c.max_eigenvalue,
            limit: c.limit,
            status: status.to_string(),
        }),
        None => Ok(()),
    }
}

/// The check of one LMI at a solution from `lambda = lambda_max(G(x))` and
/// `norm = ||G(x)||_2`: its limit and whether `lambda` meets it. A strict LMI of a solve
/// needs `lambda < 0`; every other check `lambda <= base + check_tol max(1, norm)`, with
/// `base = t` for a strict LMI in feasp (`feasp_t = Some(t)`) and 0 otherwise.
fn judge(strict: bool, feasp_t: Option<f64>, lambda: f64, norm: f64, check_tol: f64) -> (f64, bool) {
    let slack = check_tol * norm.max(1.0);
    match (strict, feasp_t) {
        (true, None) => (0.0, lambda < 0.0),
        (true, Some(t)) => (t + slack, lambda <= t + slack),
        (false, _) => (slack, lambda <= slack),
    }
}

/// The `m x n` CSC matrix of `(row, column, value)` triplets at distinct positions (the
/// coefficients of different LMIs occupy different rows, and [`Problem::constrain`] left
/// exact zeros out of them).
fn csc(m: usize, n: usize, mut triplets: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    triplets.sort_by_key(|&(r, c, _)| (c, r));
    let mut colptr = vec![0; n + 1];
    for &(_, c, _) in &triplets {
        colptr[c + 1] += 1;
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    let (rowval, nzval) = triplets.into_iter().map(|(r, _, v)| (r, v)).unzip();
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Complex, DVector};

    /// Small deterministic generator for test data (xorshift64*), values in [-1, 1).
    pub(super) struct Rng(pub(super) u64);

    impl Rng {
        pub(super) fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            let v = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d);
            (v >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    fn eye(n: usize) -> DMatrix<f64> {
        DMatrix::identity(n, n)
    }

    /// A stable 3x3 `A` (`||A||_inf = 0.9`).
    fn stable_a() -> DMatrix<f64> {
        DMatrix::from_row_slice(3, 3, &[0.5, 0.2, 0.0, -0.1, 0.5, 0.3, 0.2, 0.0, 0.4])
    }

    /// An unstable 3x3 `A` (eigenvalues 1.2, 0.5, -0.3).
    fn unstable_a() -> DMatrix<f64> {
        DMatrix::from_row_slice(3, 3, &[1.2, 0.3, 0.0, 0.0, 0.5, 0.1, 0.0, 0.0, -0.3])
    }

    /// Reference solution of `A^T P A - P = -Q` by vectorisation:
    /// `(A^T kron A^T - I) vec P = -vec Q`, solved by LU.
    fn lyapunov_reference(a: &DMatrix<f64>, q: &DMatrix<f64>) -> DMatrix<f64> {
        let n = a.nrows();
        let at = a.transpose();
        let k = at.kronecker(&at) - eye(n * n);
        let vec_p = k.lu().solve(&-DVector::from_column_slice(q.as_slice())).expect("A has reciprocal eigenvalues");
        DMatrix::from_column_slice(n, n, vec_p.as_slice())
    }

    /// `A^T P A - P`.
    fn lyapunov(a: &DMatrix<f64>, p: MatrixVar) -> Expr {
        Expr::term(&a.transpose(), p, a) - Expr::var(p)
    }

    /// `min tr P  s.t.  A^T P A - P + I <= 0`.
    fn lyapunov_trace_problem(a: &DMatrix<f64>) -> Result<(Problem, MatrixVar), LmiError> {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", a.nrows());
        let f = lyapunov(a, p) + Expr::identity(a.nrows());
        problem.constrain("Lyapunov", BlockMatrix::single(a.nrows(), f), Sense::NegativeSemidefinite)?;
        problem.minimize(&Objective::new().trace(p))?;
        Ok((problem, p))
    }

    /// `A^T P A - P << 0`, `P >> I`: feasible iff `A` is Schur stable.
    fn lyapunov_strict_problem(a: &DMatrix<f64>) -> Result<Problem, LmiError> {
        let n = a.nrows();
        let mut problem = Problem::new();
        let p = problem.symmetric("P", n);
        problem.constrain("Lyapunov", BlockMatrix::single(n, lyapunov(a, p)), Sense::NegativeDefinite)?;
        problem.constrain(
            "P > I",
            BlockMatrix::single(n, Expr::var(p) - Expr::identity(n)),
            Sense::PositiveDefinite,
        )?;
        Ok(problem)
    }

    /// The 2-state stable system `(A, B, C)` of the bounded-real test.
    fn brl_system() -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
        (
            DMatrix::from_row_slice(2, 2, &[0.6, 0.5, -0.4, 0.7]),
            DMatrix::from_row_slice(2, 1, &[1.0, 0.5]),
            DMatrix::from_row_slice(1, 2, &[1.0, -0.5]),
        )
    }

    /// Discrete bounded-real lemma with `g = gamma^2`:
    /// `[A^T P A - P + C^T C, A^T P B; B^T P A, B^T P B - g I] <= 0`, `min g`.
    fn brl_problem(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<(Problem, ScalarVar), LmiError> {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", a.nrows());
        let g = problem.scalar("gamma^2");
        let f = BlockMatrix::new(&[a.nrows(), b.ncols()])
            .block(0, 0, lyapunov(a, p) + Expr::constant(&(c.transpose() * c)))
            .block(0, 1, Expr::term(&a.transpose(), p, b))
            .block(1, 1, Expr::term(&b.transpose(), p, b) - Expr::scalar(g, &eye(b.ncols())));
        problem.constrain("brl", f, Sense::NegativeSemidefinite)?;
        problem.minimize(&Objective::new().scalar(g, 1.0))?;
        Ok((problem, g))
    }

    /// `max_w |C (e^{jw} I - A)^{-1} B|` over 20001 frequencies in `[0, pi]` (SISO).
    fn hinf_norm_by_sweep(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
        let n = a.nrows();
        let to_c = |m: &DMatrix<f64>| m.map(|v| Complex::new(v, 0.0));
        let (ac, bc, cc) = (to_c(a), to_c(b), to_c(c));
        (0..=20000)
            .map(|k| {
                let w = std::f64::consts::PI * k as f64 / 20000.0;
                let z = DMatrix::<Complex<f64>>::identity(n, n) * Complex::new(w.cos(), w.sin()) - &ac;
                let x = z.lu().solve(&bc).expect("A has an eigenvalue on the unit circle");
                (&cc * x)[(0, 0)].norm()
            })
            .fold(0.0, f64::max)
    }

    /// A problem exercising every kind of term: `[He(P A - L C) + g I, (L^T A + C)^T; *, I - g I - C P C^T] >> 0`
    /// with a masked `L`, the off-diagonal block given below the diagonal.
    fn mixed_problem() -> Result<Problem, LmiError> {
        let a = stable_a();
        let c = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, -1.0, 0.5, 2.0, 0.0]);
        let mut problem = Problem::new();
        let p = problem.symmetric("P", 3);
        let l = problem.full_structured("L", &DMatrix::from_row_slice(3, 2, &[true, false, true, true, false, true]));
        let g = problem.scalar("g");
        let f = BlockMatrix::new(&[3, 2])
            .block(0, 0, (Expr::right_mul(p, &a) - Expr::term(&eye(3), l, &c)).he() + Expr::scalar(g, &eye(3)))
            .block(1, 0, Expr::term_t(&eye(2), l, &a) + Expr::constant(&c))
            .block(1, 1, Expr::identity(2) - Expr::scalar(g, &eye(2)) - Expr::term(&c, p, &c.transpose()));
        problem.constrain("mixed", f, Sense::PositiveDefinite)?;
        problem.constrain(
            "cancelling",
            BlockMatrix::single(3, Expr::var(p) - Expr::var(p)),
            Sense::NegativeSemidefinite,
        )?;
        Ok(problem)
    }

    #[test]
    fn conic_data_reproduce_the_lmi() -> Result<(), LmiError> {
        let problem = mixed_problem()?;
        let settings = LmiSettings::builder().eps(1e-3).build()?;
        let data = problem.conic(&settings, false);
        let mut rng = Rng(0x5eed_0003);
        let x: Vec<f64> = (0..problem.decisions()).map(|_| rng.next()).collect();
        // s = b - A x
        let mut s = data.b.clone();
        for (col, xc) in x.iter().enumerate() {
            for idx in data.a.colptr[col]..data.a.colptr[col + 1] {
                s[data.a.rowval[idx]] -= data.a.nzval[idx] * xc;
            }
        }
        let values: Vec<DMatrix<f64>> = problem.vars.iter().map(|v| v.value(&x)).collect();
        let lmi = &problem.lmis[0];
        let expected = -problem.evaluate(lmi, &values) - eye(5) * settings.eps;
        let err = (svec::smat(&s[..svec::dim(5)], 5) - &expected).amax();
        assert!(err <= 1e-12 * expected.amax(), "smat(b - A x) differs from -G(x) - eps I by {err:e}");
        Ok(())
    }

    #[test]
    fn sparse_a_holds_no_exact_zeros() -> Result<(), LmiError> {
        let data = mixed_problem()?.conic(&LmiSettings::default(), false);
        assert!(data.a.nzval.iter().all(|v| *v != 0.0), "A stores an exact zero");
        Ok(())
    }

    #[test]
    fn lyapunov_trace_min_equals_lyapunov_equation() -> Result<(), LmiError> {
        let a = stable_a();
        let (problem, p) = lyapunov_trace_problem(&a)?;
        let solution = problem.solve(&LmiSettings::default())?;
        let reference = lyapunov_reference(&a, &eye(3));
        let err = (solution.value(p) - &reference).amax() / reference.amax();
        assert!(err < 1e-6, "P differs from the Lyapunov solution by {err:e} (relative)");
        Ok(())
    }

    #[test]
    fn lyapunov_multiplier_solves_the_dual_equation() -> Result<(), LmiError> {
        // Stationarity of tr P + tr(Z (A^T P A - P + I)) in P: A Z A^T - Z + I = 0.
        let a = stable_a();
        let (problem, _) = lyapunov_trace_problem(&a)?;
        let z = problem.solve(&LmiSettings::default())?.multiplier(0).clone();
        let residual = (&a * &z * a.transpose() - &z + eye(3)).amax();
        assert!(residual < 1e-6 * z.amax(), "A Z A^T - Z + I = {residual:e}");
        Ok(())
    }

    #[test]
    fn contradictory_lmis_are_infeasible() -> Result<(), LmiError> {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", 2);
        problem.constrain("P > 0", BlockMatrix::single(2, Expr::var(p)), Sense::PositiveDefinite)?;
        problem.constrain("P < 0", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite)?;
        let result = problem.solve(&LmiSettings::default());
        assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Primal, .. })), "{result:?}");
        Ok(())
    }

    #[test]
    fn unstable_lyapunov_is_infeasible() -> Result<(), LmiError> {
        let result = lyapunov_strict_problem(&unstable_a())?.solve(&LmiSettings::default());
        assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Primal, .. })), "{result:?}");
        Ok(())
    }

    #[test]
    fn unbounded_objective_is_dual_infeasible() -> Result<(), LmiError> {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", 2);
        problem.constrain("P < 0", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite)?;
        problem.minimize(&Objective::new().trace(p))?;
        let result = problem.solve(&LmiSettings::default());
        assert!(matches!(result, Err(LmiError::Infeasible { certificate: Certificate::Dual, .. })), "{result:?}");
        Ok(())
    }

    #[test]
    fn iteration_limit_is_unknown() -> Result<(), LmiError> {
        let (problem, _) = lyapunov_trace_problem(&stable_a())?;
        let result = problem.solve(&LmiSettings::builder().max_iter(1).build()?);
        assert!(matches!(&result, Err(LmiError::Unknown { status, .. }) if status == "MaxIterations"), "{result:?}");
        Ok(())
    }

    #[test]
    fn feasp_of_unstable_lyapunov_is_positive() -> Result<(), LmiError> {
        let feasp = lyapunov_strict_problem(&unstable_a())?.feasp(&LmiSettings::default())?;
        assert!(feasp.t_min > 0.0, "t_min = {}", feasp.t_min);
        Ok(())
    }

    #[test]
    fn feasp_of_stable_lyapunov_is_negative() -> Result<(), LmiError> {
        let feasp = lyapunov_strict_problem(&stable_a())?.feasp(&LmiSettings::default())?;
        assert!(feasp.t_min < 0.0, "t_min = {}", feasp.t_min);
        Ok(())
    }

    #[test]
    fn masked_full_variable_keeps_its_zeros() -> Result<(), LmiError> {
        // min g  s.t.  [g I, (L - M)^T; L - M, I] >= 0, i.e. ||L - M||_2^2 <= g, with L(0, 1) and L(2, 0)
        // fixed at 0: the optimum is g = max(M(0,1)^2, M(2,0)^2) = 0.64 and needs nonzero L there.
        let m = DMatrix::from_row_slice(3, 2, &[1.0, 0.8, 0.5, -0.3, 0.6, 0.9]);
        let mask = DMatrix::from_row_slice(3, 2, &[true, false, true, true, false, true]);
        let mut problem = Problem::new();
        let l = problem.full_structured("L", &mask);
        let g = problem.scalar("g");
        let f = BlockMatrix::new(&[2, 3])
            .block(0, 0, Expr::scalar(g, &eye(2)))
            .block(1, 0, Expr::var(l) - Expr::constant(&m))
            .block(1, 1, Expr::identity(3));
        problem.constrain("norm bound", f, Sense::PositiveSemidefinite)?;
        problem.minimize(&Objective::new().scalar(g, 1.0))?;
        let solution = problem.solve(&LmiSettings::default())?;
        let value = solution.value(l);
        assert!(value[(0, 1)] == 0.0 && value[(2, 0)] == 0.0, "L = {value}");
        assert!((solution.scalar(g) - 0.64).abs() < 1e-6, "g = {}", solution.scalar(g));
        Ok(())
    }

    #[test]
    fn masked_symmetric_variable_keeps_its_zeros() -> Result<(), LmiError> {
        // Free: the diagonal and (0, 1); the unstructured optimum has P(0, 2), P(1, 2) != 0.
        let a = stable_a();
        let mask = DMatrix::from_row_slice(3, 3, &[true, true, false, true, true, false, false, false, true]);
        let mut problem = Problem::new();
        let p = problem.symmetric_structured("P", &mask)?;
        let f = lyapunov(&a, p) + Expr::identity(3);
        problem.constrain("Lyapunov", BlockMatrix::single(3, f), Sense::NegativeSemidefinite)?;
        problem.minimize(&Objective::new().trace(p))?;
        let value = problem.solve(&LmiSettings::default())?.value(p).clone();
        let reference = lyapunov_reference(&a, &eye(3));
        assert!(reference[(0, 2)].abs() > 1e-3, "the test needs an unstructured optimum with P(0, 2) != 0");
        assert!(value[(0, 2)] == 0.0 && value[(1, 2)] == 0.0 && value[(2, 0)] == 0.0, "P = {value}");
        Ok(())
    }

    #[test]
    fn bounded_real_gamma_equals_hinf_norm() -> Result<(), LmiError> {
        let (a, b, c) = brl_system();
        let (problem, g) = brl_problem(&a, &b, &c)?;
        let gamma = problem.solve(&LmiSettings::default())?.scalar(g).sqrt();
        let reference = hinf_norm_by_sweep(&a, &b, &c);
        assert!((gamma - reference).abs() < 1e-4 * reference, "gamma = {gamma}, sweep = {reference}");
        Ok(())
    }

    #[test]
    fn bad_factor_names_lmi_and_block() {
        let (a, _, c) = brl_system();
        let b3 = DMatrix::from_row_slice(3, 1, &[1.0, 0.5, 0.0]);
        let result = brl_problem(&a, &b3, &c);
        assert!(
            matches!(&result, Err(LmiError::Dimension { lmi, block: (0, 1), .. }) if lmi == "brl"),
            "{:?}",
            result.err()
        );
    }

    #[test]
    fn term_of_wrong_shape_names_lmi_and_block() {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", 2);
        let f = BlockMatrix::new(&[2, 1]).block(0, 0, Expr::var(p)).block(1, 1, Expr::identity(2));
        let result = problem.constrain("shape", f, Sense::NegativeDefinite);
        assert!(matches!(&result, Err(LmiError::Dimension { lmi, block: (1, 1), .. }) if lmi == "shape"), "{result:?}");
    }

    #[test]
    fn block_index_out_of_range_is_a_dimension_error() {
        let mut problem = Problem::new();
        let f = BlockMatrix::new(&[2, 1]).block(2, 0, Expr::zero());
        let result = problem.constrain("range", f, Sense::NegativeDefinite);
        assert!(matches!(&result, Err(LmiError::Dimension { block: (2, 0), .. })), "{result:?}");
    }

    #[test]
    fn block_given_in_both_triangles_is_refused() {
        let mut problem = Problem::new();
        let x = problem.full("X", 2, 1);
        let f = BlockMatrix::new(&[2, 1]).block(0, 1, Expr::var(x)).block(1, 0, Expr::var(x).transpose());
        let result = problem.constrain("twice", f, Sense::NegativeDefinite);
        assert!(matches!(&result, Err(LmiError::BlockTwice { block: (1, 0), .. })), "{result:?}");
    }

    #[test]
    fn asymmetric_diagonal_block_is_refused() {
        let mut problem = Problem::new();
        let p = problem.symmetric("P", 3);
        let result =
            problem.constrain("PA", BlockMatrix::single(3, Expr::right_mul(p, &stable_a())), Sense::NegativeDefinite);
        assert!(matches!(&result, Err(LmiError::NotSymmetric { block: 0, .. })), "{result:?}");
    }

    #[test]
    fn asymmetric_mask_is_refused() {
        let mask = DMatrix::from_row_slice(2, 2, &[true, true, false, true]);
        let result = Problem::new().symmetric_structured("P", &mask);
        assert!(matches!(&result, Err(LmiError::BadMask { variable }) if variable == "P"), "{result:?}");
    }

    #[test]
    fn foreign_variable_is_refused() {
        let p = Problem::new().symmetric("P", 2);
        let mut problem = Problem::new();
        let result = problem.constrain("foreign", BlockMatrix::single(2, Expr::var(p)), Sense::NegativeDefinite);
        assert!(matches!(&result, Err(LmiError::ForeignVariable { .. })), "{result:?}");
    }

    #[test]
    fn trace_of_non_square_variable_is_refused() {
        let mut problem = Problem::new();
        let x = problem.full("X", 2, 3);
        let result = problem.minimize(&Objective::new().trace(x));
        assert!(matches!(&result, Err(LmiError::Objective { .. })), "{result:?}");
    }

    #[test]
    fn negative_eps_is_refused() {
        let result = LmiSettings::builder().eps(-1e-6).build();
        assert!(matches!(&result, Err(LmiError::Settings { field: "eps", .. })), "{result:?}");
    }

    #[test]
    fn feasp_needs_a_strict_lmi() -> Result<(), LmiError> {
        let (problem, _) = lyapunov_trace_problem(&stable_a())?;
        let result = problem.feasp(&LmiSettings::default());
        assert!(matches!(&result, Err(LmiError::NoStrictLmi)), "{:?}", result.err());
        Ok(())
    }

    #[test]
    fn strict_check_needs_a_negative_eigenvalue() {
        assert_eq!((judge(true, None, -1e-12, 1.0, 1e-6).1, judge(true, None, 0.0, 1.0, 1e-6).1), (true, false));
    }

    #[test]
    fn non_strict_check_allows_check_tol_relative_to_the_norm() {
        let passes = [
            judge(false, None, 1e-6, 0.5, 1e-6).1,
            judge(false, None, 1.5e-6, 0.5, 1e-6).1,
            judge(false, None, 1.5e-5, 10.0, 1e-6).1,
        ];
        assert_eq!(passes, [true, false, false]);
    }

    #[test]
    fn feasp_check_is_relative_to_t() {
        assert_eq!(
            (judge(true, Some(-2.0), -2.0, 3.0, 1e-6).1, judge(true, Some(-2.0), -1.99, 3.0, 1e-6).1),
            (true, false)
        );
    }
}
