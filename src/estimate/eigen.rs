//! Dense eigenvalues and singular values by LAPACK: general real matrices (`dgeev`), real
//! symmetric ones (`dsyev`), eigenvalues only, and the singular values with the right
//! singular vectors (`dgesdd`).
//!
//! nalgebra's Schur iteration, which has no iteration limit in `complex_eigenvalues`, ran
//! for minutes without converging on the Hamiltonians of the thesis's printed gains, where
//! LAPACK takes milliseconds; its symmetric eigensolver reduces to tridiagonal form one
//! column at a time, and took most of a design's time at N = 24 (the checks of the LMIs
//! and the frequency response of the exact l2 gain), where LAPACK's blocked reduction runs
//! on the BLAS. A complex Hermitian `H = A + iB` goes to `dsyev` as the real symmetric
//! `[A -B; B A]`, whose eigenvalues are those of `H`, each twice: the system's OpenBLAS
//! (0.3.21) crashed in `zheev` on matrices of order 400 and more when called from a thread
//! other than the main one. nalgebra's SVD, one Householder reflection at a time, took 40 %
//! of a design at N = 48 (the rank compression of the exact l2 gain).

use nalgebra::{Complex, DMatrix};

/// A LAPACK routine failed on a matrix: its QR iteration or divide and conquer did not
/// converge (`info > 0`), or it refused an argument (`info < 0`: NaN entries for `dgesdd`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("LAPACK's {routine} failed on a matrix of order {n} (info {info})")]
pub struct EigenError {
    /// The routine: `dgeev`, `dsyev` or `dgesdd`.
    pub routine: &'static str,
    /// The order of the matrix (of a rectangular one, its smaller side).
    pub n: usize,
    /// The routine's `info`: if `> 0`, that many eigenvalues (or off-diagonal elements of
    /// the tridiagonal form) did not converge; `< 0` would be an argument this module got
    /// wrong.
    pub info: i32,
}

/// The order of a square matrix as LAPACK takes it.
fn order(rows: usize, cols: usize) -> i32 {
    assert_eq!(rows, cols, "eigenvalues of a square matrix");
    i32::try_from(rows).expect("a matrix of fewer than 2^31 rows")
}

/// Runs a LAPACK routine twice: with `lwork = -1` for the optimal workspace (returned in
/// `work[0]`), then with that workspace (at least `min_work`).
fn with_workspace<W: Copy + Default>(
    (routine, n): (&'static str, usize),
    min_work: usize,
    size: impl Fn(W) -> usize,
    mut call: impl FnMut(&mut [W], i32, &mut i32),
) -> Result<(), EigenError> {
    let mut info = 0;
    let mut query = [W::default()];
    call(&mut query, -1, &mut info);
    if info != 0 {
        return Err(EigenError { routine, n, info });
    }
    let mut work = vec![W::default(); size(query[0]).max(min_work)];
    let lwork = i32::try_from(work.len()).unwrap_or(i32::MAX);
    call(&mut work, lwork, &mut info);
    if info != 0 {
        return Err(EigenError { routine, n, info });
    }
    Ok(())
}

/// The eigenvalues of a real square matrix by `dgeev` (balancing, Hessenberg reduction,
/// and the multishift QR of `dhseqr` with its exceptional shifts and aggressive early
/// deflation).
///
/// # Errors
/// [`EigenError`] if the QR iteration fails (`info > 0`).
pub fn eigenvalues(mut m: DMatrix<f64>) -> Result<Vec<Complex<f64>>, EigenError> {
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
/// [`EigenError`] if the QR iteration of the tridiagonal form fails.
pub fn symmetric_eigenvalues(mut m: DMatrix<f64>) -> Result<Vec<f64>, EigenError> {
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

/// The singular values `σ_1 >= .. >= σ_k` of an `m x n` matrix (`k = min(m, n)`) and the
/// `k x n` matrix `V_k^T` of its right singular vectors, by `dgesdd` (Householder
/// bidiagonalisation on the BLAS, then divide and conquer; `dgesvd`'s QR iteration spent
/// 4 minutes applying its rotations to `V^T` at order 4224 x 5787).
///
/// # Errors
/// [`EigenError`] if the divide and conquer fails to converge.
pub fn singular_values_and_rows(mut m: DMatrix<f64>) -> Result<(Vec<f64>, DMatrix<f64>), EigenError> {
    let (rows, cols) = m.shape();
    let k = rows.min(cols);
    if k == 0 {
        return Ok((Vec::new(), DMatrix::zeros(0, cols)));
    }
    crate::one_blas_thread();
    let int = |v: usize| i32::try_from(v).expect("a matrix of fewer than 2^31 rows and columns");
    let (lda, n, ldvt) = (int(rows), int(cols), int(k));
    let (mut sigma, mut u, mut v_t) = (vec![0.0; k], DMatrix::zeros(rows, k), DMatrix::zeros(k, cols));
    let mut iwork = vec![0; 8 * k];
    with_workspace(
        ("dgesdd", k),
        3 * k * k + (4 * k * k + 4 * k).max(rows.max(cols)),
        |w: f64| w as usize,
        |work, lwork, info| {
            // SAFETY: `m` is column-major `rows x cols` with leading dimension `rows`,
            // `sigma` holds `k` values, `u` is column-major `rows x k` and `v_t` `k x cols`
            // with leading dimensions `rows` and `k` (`jobz = 'S'`), `iwork` holds `8 k`
            // integers and `work` `max(1, lwork)` values.
            unsafe {
                lapack::dgesdd(
                    b'S',
                    lda,
                    n,
                    m.as_mut_slice(),
                    lda,
                    &mut sigma,
                    u.as_mut_slice(),
                    lda,
                    v_t.as_mut_slice(),
                    ldvt,
                    work,
                    lwork,
                    &mut iwork,
                    info,
                );
            }
        },
    )?;
    Ok((sigma, v_t))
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

    /// `dgesdd`'s singular values are nalgebra's, and `Σ V^T` keeps `m^T m`, for a wide and
    /// a tall matrix.
    #[test]
    fn lapack_singular_values_match_nalgebra() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for (rows, cols) in [(5, 9), (9, 5)] {
            let m = DMatrix::from_fn(rows, cols, |_, _| rng.gen_range(-1.0..1.0));
            let (sigma, v_t) = singular_values_and_rows(m.clone()).unwrap();
            let theirs = m.singular_values();
            assert_eq!((sigma.len(), v_t.shape()), (5, (5, cols)));
            sigma.iter().zip(theirs.iter()).for_each(|(a, b)| assert!((a - b).abs() < 1e-12, "{a} vs {b}"));
            let s_vt = DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&sigma)) * &v_t;
            assert!((s_vt.tr_mul(&s_vt) - m.tr_mul(&m)).amax() < 1e-12);
        }
    }
}
