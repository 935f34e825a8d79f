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
mod problem;
mod settings;
mod solve;
mod svec;

pub use expr::{Expr, MatrixVar, ScalarVar};
pub use problem::{BlockMatrix, Objective, Problem, Sense};
pub use settings::{ChordalMerge, LmiSettings, LmiSettingsBuilder};
pub use solve::{Feasp, LmiCheck, Report, Solution};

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

#[cfg(test)]
mod tests;
