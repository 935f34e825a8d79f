//! Dense linear algebra by LAPACK: the eigenvalues of general real matrices (`dgeev`) and
//! of real symmetric ones (`dsyev`), LU solves (`dgetrf`, `dgetrs`) and the Cholesky
//! whitening `L⁻¹ x` (`dpotrf`, `dtrtrs`).
//!
//! nalgebra's Schur iteration, which has no iteration limit in `complex_eigenvalues`, ran
//! for minutes without converging on the Hamiltonians of the thesis's printed gains, where
//! LAPACK takes milliseconds; its symmetric eigensolver reduces to tridiagonal form one
//! column at a time, where LAPACK's blocked reduction runs on the BLAS (the eigenvalue
//! checks of the LMIs); its LU and Cholesky solves also go one column at a time, where the
//! blocked LAPACK ones assemble the Hamiltonian of the exact l2 gain. Everything here is
//! real: the system's OpenBLAS (0.3.21) crashed in the complex `zheev` on matrices of
//! order 400 and more when called from a thread other than the main one.

use nalgebra::{Complex, DMatrix};

/// A LAPACK routine failed on a matrix: its QR iteration did not converge (`info > 0`), or
/// it refused an argument (`info < 0`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("LAPACK's {routine} failed on a matrix of order {n} (info {info})")]
pub struct LapackError {
    /// The routine.
    pub routine: &'static str,
    /// The order of the matrix.
    pub n: usize,
    /// The routine's `info`: if `> 0`, that many eigenvalues (or off-diagonal elements of
    /// the tridiagonal form) did not converge; `< 0` would be an argument this module got
    /// wrong.
    pub info: i32,
}

/// The order of a square matrix as LAPACK takes it.
fn order(rows: usize, cols: usize) -> i32 {
    assert_eq!(rows, cols, "a square matrix");
    i32::try_from(rows).expect("a matrix of fewer than 2^31 rows")
}

/// Runs a LAPACK routine twice: with `lwork = -1` for the optimal workspace (returned in
/// `work[0]`), then with that workspace (at least `min_work`).
fn with_workspace<W: Copy + Default>(
    (routine, n): (&'static str, usize),
    min_work: usize,
    size: impl Fn(W) -> usize,
    mut call: impl FnMut(&mut [W], i32, &mut i32),
) -> Result<(), LapackError> {
    let mut info = 0;
    let mut query = [W::default()];
    call(&mut query, -1, &mut info);
    if info != 0 {
        return Err(LapackError { routine, n, info });
    }
    let mut work = vec![W::default(); size(query[0]).max(min_work)];
    let lwork = i32::try_from(work.len()).unwrap_or(i32::MAX);
    call(&mut work, lwork, &mut info);
    if info != 0 {
        return Err(LapackError { routine, n, info });
    }
    Ok(())
}

/// The eigenvalues of a real square matrix by `dgeev` (balancing, Hessenberg reduction,
/// and the multishift QR of `dhseqr` with its exceptional shifts and aggressive early
/// deflation).
///
/// # Errors
/// [`LapackError`] if the QR iteration fails (`info > 0`).
pub fn eigenvalues(mut m: DMatrix<f64>) -> Result<Vec<Complex<f64>>, LapackError> {
    let n = m.nrows();
    let ord = order(n, m.ncols());
    if n == 0 {
        return Ok(Vec::new());
    }
    crate::one_blas_thread();
    let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
    let (mut unused_left, mut unused_right) = ([0.0], [0.0]);
    with_workspace(
        ("dgeev", n),
        3 * n,
        |w: f64| w as usize,
        |work, lwork, info| {
            // SAFETY: `m` is column-major `n x n` with leading dimension `n`, `re` and `im`
            // hold `n` values, no eigenvectors are asked for (`'N'`), so the one-element
            // `vl`/`vr` with leading dimension 1 are never touched, and `work` holds
            // `max(1, lwork)` values.
            unsafe {
                lapack::dgeev(
                    b'N',
                    b'N',
                    ord,
                    m.as_mut_slice(),
                    ord,
                    &mut re,
                    &mut im,
                    &mut unused_left,
                    1,
                    &mut unused_right,
                    1,
                    work,
                    lwork,
                    info,
                );
            }
        },
    )?;
    Ok(re.into_iter().zip(im).map(|(re, im)| Complex::new(re, im)).collect())
}

/// The eigenvalues of a real symmetric matrix, ascending, by `dsyev` (only its upper
/// triangle is read).
///
/// # Errors
/// [`LapackError`] if the QR iteration of the tridiagonal form fails.
pub fn symmetric_eigenvalues(mut m: DMatrix<f64>) -> Result<Vec<f64>, LapackError> {
    let n = m.nrows();
    let ord = order(n, m.ncols());
    if n == 0 {
        return Ok(Vec::new());
    }
    crate::one_blas_thread();
    let mut w = vec![0.0; n];
    with_workspace(
        ("dsyev", n),
        (3 * n).max(1),
        |v: f64| v as usize,
        |work, lwork, info| {
            // SAFETY: `m` is column-major `n x n` with leading dimension `n`, `w` holds `n`
            // values and `work` `max(1, lwork)`; no eigenvectors are asked for (`'N'`).
            unsafe { lapack::dsyev(b'N', b'U', ord, m.as_mut_slice(), ord, &mut w, work, lwork, info) }
        },
    )?;
    Ok(w)
}

/// The LU factors `P L U` of a real square matrix by `dgetrf` (partial pivoting, blocked
/// on the BLAS), for solves with it and with its transpose.
#[derive(Debug, Clone)]
pub struct Lu {
    factors: DMatrix<f64>,
    pivots: Vec<i32>,
}

impl Lu {
    /// The factors of `m`; `None` where `m` is exactly singular (a zero pivot).
    ///
    /// # Errors
    /// [`LapackError`] where `dgetrf` refuses an argument (never for a square matrix).
    pub fn new(mut m: DMatrix<f64>) -> Result<Option<Lu>, LapackError> {
        let n = m.nrows();
        let ord = order(n, m.ncols());
        crate::one_blas_thread();
        let (mut pivots, mut info) = (vec![0; n], 0);
        // SAFETY: `m` is column-major `n x n` with leading dimension `n`; `pivots` holds `n`
        // integers.
        unsafe { lapack::dgetrf(ord, ord, m.as_mut_slice(), ord.max(1), &mut pivots, &mut info) };
        match info {
            0 => Ok(Some(Lu { factors: m, pivots })),
            i if i > 0 => Ok(None),
            i => Err(LapackError { routine: "dgetrf", n, info: i }),
        }
    }

    /// `m⁻¹ b` (or `m⁻ᵀ b` for `transpose`) by `dgetrs`, in place.
    ///
    /// # Panics
    /// If `b` does not have `m`'s order of rows.
    pub fn solve_in_place(&self, b: &mut DMatrix<f64>, transpose: bool) {
        let n = self.factors.nrows();
        assert_eq!(b.nrows(), n, "a right-hand side of the factored matrix's order");
        let (ord, nrhs) = (order(n, n), i32::try_from(b.ncols()).expect("fewer than 2^31 right-hand sides"));
        let mut info = 0;
        // SAFETY: the factors are column-major `n x n` with leading dimension `n` and the
        // pivots of `dgetrf`; `b` is column-major `n x nrhs` with leading dimension `n`.
        unsafe {
            lapack::dgetrs(
                if transpose { b'T' } else { b'N' },
                ord,
                nrhs,
                self.factors.as_slice(),
                ord.max(1),
                &self.pivots,
                b.as_mut_slice(),
                ord.max(1),
                &mut info,
            );
        }
        assert_eq!(info, 0, "dgetrs refused an argument");
    }
}

/// `L⁻¹ x` for the Cholesky factor `r = L Lᵀ` of a symmetric positive definite `r`
/// (`dpotrf`, then the triangular solve `dtrtrs`, both blocked on the BLAS; only `r`'s
/// lower triangle is read); `None` where `r` is not positive definite in rounding.
///
/// # Errors
/// [`LapackError`] where a routine refuses an argument (never for fitting sizes).
///
/// # Panics
/// If `x` does not have `r`'s order of rows.
pub fn cholesky_whiten(mut r: DMatrix<f64>, mut x: DMatrix<f64>) -> Result<Option<DMatrix<f64>>, LapackError> {
    let n = r.nrows();
    let ord = order(n, r.ncols());
    assert_eq!(x.nrows(), n, "a right-hand side of the factored matrix's order");
    let nrhs = i32::try_from(x.ncols()).expect("fewer than 2^31 right-hand sides");
    crate::one_blas_thread();
    let mut info = 0;
    // SAFETY: `r` is column-major `n x n` with leading dimension `n`.
    unsafe { lapack::dpotrf(b'L', ord, r.as_mut_slice(), ord.max(1), &mut info) };
    if info > 0 {
        return Ok(None);
    }
    if info < 0 {
        return Err(LapackError { routine: "dpotrf", n, info });
    }
    // SAFETY: `r` holds the lower factor `L` (column-major, leading dimension `n`), `x` is
    // column-major `n x nrhs` with leading dimension `n`.
    unsafe {
        lapack::dtrtrs(b'L', b'N', b'N', ord, nrhs, r.as_slice(), ord.max(1), x.as_mut_slice(), ord.max(1), &mut info)
    };
    match info {
        0 => Ok(Some(x)),
        i => Err(LapackError { routine: "dtrtrs", n, info: i }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Both routines agree with nalgebra's eigenvalues on random matrices: a symmetric one,
    /// and a general one with a known spectrum.
    #[test]
    fn lapack_eigenvalues_match_nalgebra() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let mut next = move || rng.gen_range(-1.0..1.0);
        let x = DMatrix::from_fn(9, 9, |_, _| next());
        let sym = &x + x.transpose();
        let mut ours = symmetric_eigenvalues(sym.clone()).unwrap();
        let mut theirs: Vec<f64> = sym.symmetric_eigenvalues().iter().copied().collect();
        theirs.sort_by(f64::total_cmp);
        ours.sort_by(f64::total_cmp);
        ours.iter().zip(&theirs).for_each(|(a, b)| assert!((a - b).abs() < 1e-12, "{a} vs {b}"));
        // Similar to diag(1..9): the same eigenvalues.
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_fn(9, |i, _| (i + 1) as f64));
        let t = DMatrix::identity(9, 9) + &x * 0.1;
        let m = &t * d * t.clone().try_inverse().unwrap();
        let mut eig: Vec<f64> = eigenvalues(m).unwrap().iter().map(|l| l.re).collect();
        eig.sort_by(f64::total_cmp);
        eig.iter().enumerate().for_each(|(i, l)| assert!((l - (i + 1) as f64).abs() < 1e-9, "{l}"));
    }

    /// The LU solves and the Cholesky whitening invert what they factor: `m (m⁻¹ b) = b`,
    /// `mᵀ (m⁻ᵀ b) = b`, `(L⁻¹ x)ᵀ (L⁻¹ x) = xᵀ r⁻¹ x`; a singular or indefinite matrix is
    /// `None`.
    #[test]
    fn lu_and_cholesky_solve_what_they_factor() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let m = DMatrix::from_fn(7, 7, |_, _| rng.gen_range(-1.0..1.0));
        let b = DMatrix::from_fn(7, 3, |_, _| rng.gen_range(-1.0..1.0));
        let lu = Lu::new(m.clone()).unwrap().unwrap();
        for transpose in [false, true] {
            let mut x = b.clone();
            lu.solve_in_place(&mut x, transpose);
            let back = if transpose { m.transpose() * x } else { &m * x };
            assert!((back - &b).amax() < 1e-12, "transpose {transpose}");
        }
        assert!(Lu::new(DMatrix::zeros(3, 3)).unwrap().is_none());
        let r = m.transpose() * &m + DMatrix::identity(7, 7);
        let y = cholesky_whiten(r.clone(), b.clone()).unwrap().unwrap();
        let want = b.transpose() * r.clone().try_inverse().unwrap() * &b;
        assert!((y.transpose() * y - want).amax() < 1e-12);
        assert!(cholesky_whiten(-r, b).unwrap().is_none());
    }
}
