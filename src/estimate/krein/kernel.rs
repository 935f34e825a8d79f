//! The allocation-free linear algebra of one step: in-place Cholesky factors, the storage
//! of a unit's step, and products that skip the zeros of the model's 0-1 matrices.

use super::KreinStep;
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};
/// A Cholesky factorisation refactored in place in storage allocated once.
#[derive(Debug, Clone)]
pub(super) struct Factor {
    pub(super) chol: Option<Cholesky<f64, Dyn>>,
    pub(super) ok: bool,
}

impl Factor {
    pub(super) fn new(n: usize) -> Self {
        Factor { chol: Some(Cholesky::new_unchecked(DMatrix::identity(n, n))), ok: false }
    }

    /// Factors `m` (symmetric); `true` if it is numerically positive definite.
    pub(super) fn factor(&mut self, m: &DMatrix<f64>) -> bool {
        let mut storage = self.chol.take().map_or_else(|| DMatrix::zeros(m.nrows(), m.ncols()), Cholesky::unpack_dirty);
        storage.copy_from(m);
        let chol = Cholesky::new_unchecked(storage);
        let l = chol.l_dirty();
        self.ok = (0..l.nrows()).all(|i| l[(i, i)].is_finite() && l[(i, i)] > 0.0);
        self.chol = Some(chol);
        self.ok
    }

    /// `b <- M⁻¹ b` for the `M` of the last successful [`Self::factor`].
    pub(super) fn solve_mut<C: nalgebra::Dim, S: nalgebra::StorageMut<f64, Dyn, C>>(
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
pub(super) struct UnitWork {
    pub(super) a: Nonzeros,
    pub(super) h: Nonzeros,
    pub(super) l: Nonzeros,
    pub(super) j: Nonzeros,
    pub(super) t: Nonzeros,
    pub(super) ggt: DMatrix<f64>,
    pub(super) ttt: DMatrix<f64>,
    /// Rows of `y_s(k, j)` used in this step, and the rows `hm`, `jm` are masked for.
    pub(super) used: Vec<bool>,
    pub(super) masked_for: Vec<bool>,
    pub(super) hm: DMatrix<f64>,
    pub(super) jm: DMatrix<f64>,
    pub(super) hp: DMatrix<f64>,
    pub(super) theta: DMatrix<f64>,
    pub(super) chol_theta: Factor,
    pub(super) s: DMatrix<f64>,
    pub(super) th_inv_s: DMatrix<f64>,
    pub(super) lp: DMatrix<f64>,
    pub(super) neg_xi: DMatrix<f64>,
    pub(super) chol_xi: Factor,
    pub(super) innovation: DVector<f64>,
    pub(super) th_inv_innov: DVector<f64>,
    pub(super) s_hat: DVector<f64>,
    pub(super) n_mat: DMatrix<f64>,
    pub(super) kt: DMatrix<f64>,
    pub(super) q: DMatrix<f64>,
    pub(super) w: DMatrix<f64>,
    pub(super) wt: DMatrix<f64>,
}

impl UnitWork {
    pub(super) fn new(st: &KreinStep) -> Self {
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
    pub(super) fn mask(&mut self, st: &KreinStep) {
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
/// Relative tolerance for a pivot of `Θ` to count as positive.
pub(super) const PIVOT_TOL: f64 = 1e-12;

/// `out <- alpha a b + beta out`, column by column through `gemv`. (nalgebra hands a
/// product whose four dimensions all exceed 5 to `matrixmultiply`, which allocates its
/// packing buffers on every call; a step must not allocate.)
pub(super) fn gemm(out: &mut DMatrix<f64>, alpha: f64, a: &DMatrix<f64>, b: &DMatrix<f64>, beta: f64) {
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
pub(super) struct Nonzeros {
    pub(super) shape: (usize, usize),
    pub(super) entries: Vec<(usize, usize, f64)>,
}

impl Nonzeros {
    pub(super) fn of(m: &DMatrix<f64>) -> Self {
        let (rows, cols) = m.shape();
        let entries = (0..cols).flat_map(|c| (0..rows).map(move |r| (r, c))).filter_map(|(r, c)| {
            let v = m[(r, c)];
            (v != 0.0).then_some((r, c, v))
        });
        Nonzeros { shape: m.shape(), entries: entries.collect() }
    }

    /// `out <- alpha S d (+ out if accumulate)`, `S` this matrix without the rows `r` where
    /// `keep(r)` is false.
    pub(super) fn mul(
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
    pub(super) fn mul_transposed(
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
pub(super) fn all(_: usize) -> bool {
    true
}

/// `m <- m + v I`.
pub(super) fn add_to_diagonal(m: &mut DMatrix<f64>, v: f64) {
    for i in 0..m.nrows().min(m.ncols()) {
        m[(i, i)] += v;
    }
}

pub(super) fn min_eig(m: &DMatrix<f64>) -> f64 {
    if m.nrows() == 0 {
        return f64::INFINITY;
    }
    m.clone().symmetric_eigenvalues().min()
}
