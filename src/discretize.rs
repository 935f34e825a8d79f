//! Zero-order-hold discretisation and the coupling integrals of (3.7)-(3.9).
//!
//! Every integral here has the form
//!
//! ```text
//!   W(t0, t1) = ∫_{t0}^{t1} e^{A (T - τ)} M dτ ,   0 <= t0 <= t1 <= T ,
//! ```
//!
//! the effect, at the end of a sampling interval of length `T`, of a signal `v` held
//! constant on `[t0, t1)` and entering `dx/dt = A x + M v`. With `s = T - τ` it equals
//! `e^{A (T - t1)} Γ(t1 - t0) M`, where `Γ(h) = ∫_0^h e^{A s} ds`, and `Γ(h) M` is the
//! top-right block of the augmented exponential
//!
//! ```text
//!   exp( [ A  M ] h ) = [ e^{A h}  Γ(h) M ]
//!        [ 0  0 ]       [   0        I    ]
//! ```
//!
//! (Van Loan's block form). No quadrature is involved; the matrix exponential is
//! nalgebra's scaling-and-squaring Padé implementation.

use nalgebra::DMatrix;

/// `e^{A t}` for a square `A`.
pub fn expm(a: &DMatrix<f64>, t: f64) -> DMatrix<f64> {
    (a * t).exp()
}

/// `Γ(h) M = ∫_0^h e^{A s} ds M` from the augmented exponential (see the module docs).
///
/// `A` is `n x n`, `M` is `n x p`; the result is `n x p`. A `p = 0` input gives an
/// `n x 0` matrix.
pub fn gamma_times(a: &DMatrix<f64>, m: &DMatrix<f64>, h: f64) -> DMatrix<f64> {
    let n = a.nrows();
    let p = m.ncols();
    debug_assert_eq!(a.ncols(), n);
    debug_assert_eq!(m.nrows(), n);
    if p == 0 {
        return DMatrix::zeros(n, 0);
    }
    let mut aug = DMatrix::zeros(n + p, n + p);
    aug.view_mut((0, 0), (n, n)).copy_from(a);
    aug.view_mut((0, n), (n, p)).copy_from(m);
    let e = (aug * h).exp();
    e.view((0, n), (n, p)).into_owned()
}

/// (3.8) One coupling-integral block `∫_{t0}^{t1} e^{A (T - τ)} M dτ`.
///
/// This is the weight, in the sample at the end of an interval of length `T`, of a
/// neighbour state (`M = A_ij`), an input (`M = B_i`), a disturbance (`M = B_d,i`) or a
/// fault (`M = E_f,i`) held constant on `[t0, t1)`. With `t0 = 0, t1 = T` and `M = B_i`
/// it is the ZOH input matrix `B_d,i` of (3.7).
///
/// Requires `0 <= t0 <= t1 <= T` (checked in debug builds; callers derive the limits
/// from a validated schedule).
pub fn held_segment(a: &DMatrix<f64>, m: &DMatrix<f64>, t: f64, t0: f64, t1: f64) -> DMatrix<f64> {
    debug_assert!(0.0 <= t0 && t0 <= t1 && t1 <= t * (1.0 + 1e-12));
    let g = gamma_times(a, m, t1 - t0);
    expm(a, t - t1) * g
}

/// (3.7) ZOH pair `(A_d,ii, B_d,i) = (e^{A T}, ∫_0^T e^{A (T-τ)} B dτ)` from one augmented
/// exponential.
pub fn zoh(a: &DMatrix<f64>, b: &DMatrix<f64>, t: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    (expm(a, t), gamma_times(a, b, t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    /// Composite 5-point Gauss-Legendre rule on `[lo, hi]` with `pieces` panels.
    fn gauss_legendre(f: impl Fn(f64) -> DMatrix<f64>, lo: f64, hi: f64, pieces: usize) -> DMatrix<f64> {
        const X: [f64; 5] =
            [0.0, -0.538_469_310_105_683_1, 0.538_469_310_105_683_1, -0.906_179_845_938_664, 0.906_179_845_938_664];
        const W: [f64; 5] = [
            0.568_888_888_888_888_9,
            0.478_628_670_499_366_47,
            0.478_628_670_499_366_47,
            0.236_926_885_056_189_08,
            0.236_926_885_056_189_08,
        ];
        let h = (hi - lo) / pieces as f64;
        let mut acc = f(lo) * 0.0;
        for k in 0..pieces {
            let mid = lo + (k as f64 + 0.5) * h;
            for (x, w) in X.iter().zip(W) {
                acc += f(mid + 0.5 * h * x) * (0.5 * h * w);
            }
        }
        acc
    }

    fn sample_system() -> (DMatrix<f64>, DMatrix<f64>) {
        let a = DMatrix::from_row_slice(3, 3, &[-1.2, 0.4, 0.0, 0.3, -0.7, 0.2, 0.1, 0.0, -2.0]);
        let m = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.5, -1.0, 0.0, 2.0]);
        (a, m)
    }

    #[test]
    fn held_segment_matches_quadrature() {
        let (a, m) = sample_system();
        let t = 0.9;
        for (t0, t1) in [(0.0, 0.9), (0.0, 0.3), (0.3, 0.6), (0.6, 0.9), (0.2, 0.2)] {
            let closed = held_segment(&a, &m, t, t0, t1);
            let quad = gauss_legendre(|tau| expm(&a, t - tau) * &m, t0, t1, 16);
            assert_relative_eq!(closed, quad, epsilon = 1e-13);
        }
    }

    #[test]
    fn segments_add_up_to_the_full_zoh() {
        let (a, m) = sample_system();
        let t = 0.024;
        let (_, bd) = zoh(&a, &m, t);
        let parts = held_segment(&a, &m, t, 0.0, 0.008)
            + held_segment(&a, &m, t, 0.008, 0.016)
            + held_segment(&a, &m, t, 0.016, 0.024);
        assert_relative_eq!(bd, parts, epsilon = 1e-16, max_relative = 1e-13);
    }

    #[test]
    fn empty_input_gives_empty_block() {
        let (a, _) = sample_system();
        let g = gamma_times(&a, &DMatrix::zeros(3, 0), 1.0);
        assert_eq!(g.shape(), (3, 0));
    }
}
