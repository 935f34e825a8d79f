//! clarabel's layout of a symmetric `m x m` matrix in `PSDTriangleConeT(m)`; the only place
//! in wncs that knows it.
//!
//! `svec(X)` stacks the upper triangle column by column, `(0,0), (0,1), (1,1), (0,2), ...`,
//! the entry `(r, c)`, `r <= c`, at [`index`]`(r, c) = c (c + 1) / 2 + r`, off-diagonal
//! entries multiplied by `sqrt 2` ([`weight`]), so that the Euclidean inner product is the
//! trace inner product:
//!
//! `<svec X, svec Y> = tr(X Y)` for symmetric `X, Y`.
//!
//! The vector has [`dim`]`(m) = m (m + 1) / 2` entries; [`smat`] inverts [`svec`].

use nalgebra::DMatrix;
use std::f64::consts::SQRT_2;

/// `m (m + 1) / 2`: the length of `svec` of an `m x m` matrix.
pub(crate) fn dim(m: usize) -> usize {
    m * (m + 1) / 2
}

/// Position of the entry `(r, c)` in `svec`: `c (c + 1) / 2 + r` for `r <= c`; a lower
/// entry `(r, c)`, `r > c`, is read as its mirror `(c, r)`.
pub(crate) fn index(r: usize, c: usize) -> usize {
    let (r, c) = if r <= c { (r, c) } else { (c, r) };
    c * (c + 1) / 2 + r
}

/// The factor of entry `(r, c)` in `svec`: 1 on the diagonal, `sqrt 2` off it.
pub(crate) fn weight(r: usize, c: usize) -> f64 {
    if r == c {
        1.0
    } else {
        SQRT_2
    }
}

/// `svec(X)` of a square matrix, reading its upper triangle only.
pub(crate) fn svec(x: &DMatrix<f64>) -> Vec<f64> {
    let m = x.nrows();
    let mut v = vec![0.0; dim(m)];
    for c in 0..m {
        for r in 0..=c {
            v[index(r, c)] = weight(r, c) * x[(r, c)];
        }
    }
    v
}

/// `smat(v)`: the symmetric `m x m` matrix `X` with `svec(X) = v`.
///
/// # Panics
/// If `v.len() != m (m + 1) / 2`.
pub(crate) fn smat(v: &[f64], m: usize) -> DMatrix<f64> {
    assert_eq!(v.len(), dim(m), "smat: svec of a {m}x{m} matrix has {} entries", dim(m));
    DMatrix::from_fn(m, m, |r, c| v[index(r, c)] / weight(r, c))
}

#[cfg(test)]
mod tests {
    use super::*;

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn symmetric(rng: &mut ChaCha8Rng, m: usize) -> DMatrix<f64> {
        let x = DMatrix::from_fn(m, m, |_, _| rng.gen_range(-1.0..1.0));
        (&x + x.transpose()) * 0.5
    }

    #[test]
    fn layout_is_upper_triangle_column_by_column() {
        let order: Vec<usize> =
            [(0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2)].iter().map(|&(r, c)| index(r, c)).collect();
        assert_eq!(order, vec![0, 1, 2, 3, 4, 5]);
    }

    #[test]
    fn inner_product_is_trace_of_product() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
        for m in 1..=10 {
            let (x, y) = (symmetric(&mut rng, m), symmetric(&mut rng, m));
            let lhs: f64 = svec(&x).iter().zip(svec(&y)).map(|(a, b)| a * b).sum();
            let rhs = (&x * &y).trace();
            assert!((lhs - rhs).abs() <= 1e-14 * (1.0 + rhs.abs()), "m = {m}: {lhs} vs {rhs}");
        }
    }

    #[test]
    fn smat_inverts_svec() {
        let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0002);
        for m in 1..=10 {
            let x = symmetric(&mut rng, m);
            let err = (smat(&svec(&x), m) - &x).amax();
            assert!(err <= 1e-15, "m = {m}: |smat(svec X) - X| = {err:e}");
        }
    }
}
