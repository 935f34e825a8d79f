use super::kernel::{gemm, Nonzeros};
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
