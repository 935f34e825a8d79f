//! Variable handles and affine matrix expressions
//! `E(x) = C + sum_k s_k M_k + sum_l L_l X_l R_l (or L_l X_l^T R_l)`.

use nalgebra::DMatrix;
use std::ops::{Add, Mul, Neg, Sub};

/// A matrix variable of a [`Problem`](super::Problem): symmetric (`n x n`) or full
/// (`rows x cols`), possibly with fixed zeros. Cheap to copy; valid only in the problem
/// (and its clones) that created it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct MatrixVar {
    pub(super) problem: u64,
    pub(super) id: usize,
    pub(super) rows: usize,
    pub(super) cols: usize,
}

impl MatrixVar {
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }
}

/// A scalar variable of a [`Problem`](super::Problem) (a `gamma`, a `gamma^2`, a `t`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ScalarVar {
    pub(super) problem: u64,
    pub(super) id: usize,
}

/// One summand of an [`Expr`].
#[derive(Debug, Clone)]
pub(super) enum Term {
    /// A constant matrix `C`.
    Constant(DMatrix<f64>),
    /// `s M`: a scalar variable times a constant matrix.
    Scalar { var: ScalarVar, coef: DMatrix<f64> },
    /// `L X R`, or `L X^T R` when `transposed`.
    Matrix { left: DMatrix<f64>, var: MatrixVar, right: DMatrix<f64>, transposed: bool },
}

impl Term {
    fn scaled(self, a: f64) -> Term {
        match self {
            Term::Constant(c) => Term::Constant(c * a),
            Term::Scalar { var, coef } => Term::Scalar { var, coef: coef * a },
            Term::Matrix { left, var, right, transposed } => Term::Matrix { left: left * a, var, right, transposed },
        }
    }

    /// `(L X R)^T = R^T X^T L^T`, `(s M)^T = s M^T`.
    fn transposed(self) -> Term {
        match self {
            Term::Constant(c) => Term::Constant(c.transpose()),
            Term::Scalar { var, coef } => Term::Scalar { var, coef: coef.transpose() },
            Term::Matrix { left, var, right, transposed } => {
                Term::Matrix { left: right.transpose(), var, right: left.transpose(), transposed: !transposed }
            }
        }
    }
}

/// An affine matrix expression: a linear map from the decision vector to matrix entries
/// plus a constant,
///
/// `E(x) = C + sum_k s_k M_k + sum_l L_l X_l R_l` (some summands `L_l X_l^T R_l`),
///
/// with constant `C, M_k, L_l, R_l`, scalar variables `s_k` and matrix variables `X_l`.
/// Summands are combined with `+`, `-`, unary `-` and `* f64`. Shapes are checked when the
/// expression is placed into a block of an LMI ([`Problem::constrain`](super::Problem::constrain)),
/// so that the error can name the LMI and the block; [`Expr::zero`] fits any block.
#[derive(Debug, Clone, Default)]
pub struct Expr {
    pub(super) terms: Vec<Term>,
}

impl Expr {
    /// The zero expression (fits a block of any shape).
    pub fn zero() -> Expr {
        Expr::default()
    }

    /// The constant `C`.
    pub fn constant(c: &DMatrix<f64>) -> Expr {
        Expr { terms: vec![Term::Constant(c.clone())] }
    }

    /// The constant identity `I_n`.
    pub fn identity(n: usize) -> Expr {
        Expr { terms: vec![Term::Constant(DMatrix::identity(n, n))] }
    }

    /// The variable `X` itself.
    pub fn var(x: MatrixVar) -> Expr {
        Expr::term(&DMatrix::identity(x.rows, x.rows), x, &DMatrix::identity(x.cols, x.cols))
    }

    /// `L X R`; `L` has `X.rows()` columns, `R` has `X.cols()` rows.
    pub fn term(left: &DMatrix<f64>, x: MatrixVar, right: &DMatrix<f64>) -> Expr {
        Expr { terms: vec![Term::Matrix { left: left.clone(), var: x, right: right.clone(), transposed: false }] }
    }

    /// `L X^T R`; `L` has `X.cols()` columns, `R` has `X.rows()` rows. `term_t(R^T, X, L^T)`
    /// is the transpose of `term(L, X, R)`.
    pub fn term_t(left: &DMatrix<f64>, x: MatrixVar, right: &DMatrix<f64>) -> Expr {
        Expr { terms: vec![Term::Matrix { left: left.clone(), var: x, right: right.clone(), transposed: true }] }
    }

    /// `L X`.
    pub fn left_mul(left: &DMatrix<f64>, x: MatrixVar) -> Expr {
        Expr::term(left, x, &DMatrix::identity(x.cols, x.cols))
    }

    /// `X R`.
    pub fn right_mul(x: MatrixVar, right: &DMatrix<f64>) -> Expr {
        Expr::term(&DMatrix::identity(x.rows, x.rows), x, right)
    }

    /// `s M`: scalar variable times a constant matrix (`s I_n` with `M = I_n`).
    pub fn scalar(s: ScalarVar, m: &DMatrix<f64>) -> Expr {
        Expr { terms: vec![Term::Scalar { var: s, coef: m.clone() }] }
    }

    /// `E^T`, summand by summand: `(L X R)^T = R^T X^T L^T`.
    pub fn transpose(self) -> Expr {
        Expr { terms: self.terms.into_iter().map(Term::transposed).collect() }
    }

    /// `He(E) = E + E^T`, the symmetric part used in diagonal blocks such as
    /// `He(P A - L C) = P A - L C + A^T P - C^T L^T`.
    pub fn he(self) -> Expr {
        let t = self.clone().transpose();
        self + t
    }
}

impl Add for Expr {
    type Output = Expr;
    /// `E_1 + E_2`.
    fn add(mut self, rhs: Expr) -> Expr {
        self.terms.extend(rhs.terms);
        self
    }
}

impl Neg for Expr {
    type Output = Expr;
    /// `-E`.
    fn neg(self) -> Expr {
        self * -1.0
    }
}

impl Sub for Expr {
    type Output = Expr;
    /// `E_1 - E_2`.
    fn sub(self, rhs: Expr) -> Expr {
        self + (-rhs)
    }
}

impl Mul<f64> for Expr {
    type Output = Expr;
    /// `a E`.
    fn mul(self, a: f64) -> Expr {
        Expr { terms: self.terms.into_iter().map(|t| t.scaled(a)).collect() }
    }
}

impl Mul<Expr> for f64 {
    type Output = Expr;
    /// `a E`.
    fn mul(self, e: Expr) -> Expr {
        e * self
    }
}
