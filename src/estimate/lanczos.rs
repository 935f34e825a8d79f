//! The largest eigenvalue of a Hermitian positive semidefinite operator, by the Lanczos
//! iteration with full reorthogonalization (Golub & Van Loan, *Matrix Computations*, 4th
//! ed., Sections 10.1-10.3), the operator given only by its product with a vector.
//!
//! After `k` steps from a unit vector `q_1`, the orthonormal basis `Q_k` of the Krylov
//! space `span{q_1, M q_1, .., M^{k-1} q_1}` satisfies `M Q_k = Q_k T_k + β_k q_{k+1}
//! e_kᵀ` with `T_k` real symmetric tridiagonal (diagonal `α`, off-diagonal `β`). The
//! largest eigenvalue `θ` of `T_k` is a Rayleigh quotient of `M`, hence **never above
//! `λ_max(M)`** (up to rounding): every value returned is a lower bound. With `s` its unit
//! eigenvector, `M y - θ y` for `y = Q_k s` has norm `β_k |s_k|`, so some eigenvalue of
//! `M` lies within that of `θ`; the iteration stops once it is at most
//! [`RELATIVE_RESIDUAL`] `θ`, or when the Krylov space is invariant (`β_k = 0`: `θ` is an
//! eigenvalue) or fills the whole space. The eigenvalue reached is `λ_max` unless the start
//! has no component along its eigenvector: the start is a fixed pseudo-random vector, and
//! rounding in the products adds such a component anyway. Reorthogonalizing each new
//! vector against the whole basis (twice, "twice is enough") keeps `Q_k` orthonormal, so
//! no spurious copies of converged eigenvalues appear.

use nalgebra::{Complex, DMatrix, DVector};

/// A complex vector.
pub type CVector = DVector<Complex<f64>>;

/// The residual bound, relative to the Ritz value, at which [`largest_eigenvalue`] stops.
/// The Ritz value's own error is smaller still: about the residual squared over the gap to
/// the next eigenvalue.
pub const RELATIVE_RESIDUAL: f64 = 1e-12;

/// Steps after which the callers of [`largest_eigenvalue`] stop in any case.
pub const MAX_STEPS: usize = 300;

/// What [`largest_eigenvalue`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ritz {
    /// The largest Ritz value: a lower bound of `λ_max`, and `λ_max` where converged.
    pub value: f64,
    /// Whether the residual bound met [`RELATIVE_RESIDUAL`] (or the Krylov space became
    /// invariant or filled the space) within the steps allowed.
    pub converged: bool,
}

/// The largest eigenvalue of the `dim x dim` Hermitian positive semidefinite operator
/// `apply` (`v -> M v`), by at most `max_steps` steps of the Lanczos iteration of the
/// module docs from a fixed pseudo-random start (so the result does not depend on the
/// caller's thread); 0 for `dim = 0` or `M = 0`.
pub fn largest_eigenvalue(dim: usize, max_steps: usize, apply: &dyn Fn(&CVector) -> CVector) -> Ritz {
    use rand::{Rng, SeedableRng};
    if dim == 0 {
        return Ritz { value: 0.0, converged: true };
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x01a9_c205);
    let start = DVector::from_fn(dim, |_, _| Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0)));
    let mut basis: Vec<CVector> = vec![start.normalize()];
    let (mut alpha, mut beta): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut top = 0.0;
    for k in 0..max_steps.min(dim) {
        let q = &basis[k];
        let mut w = apply(q);
        alpha.push(q.dotc(&w).re);
        for _ in 0..2 {
            for b in &basis {
                let h = b.dotc(&w);
                w.axpy(-h, b, Complex::new(1.0, 0.0));
            }
        }
        let next = w.norm();
        let (theta, last) = ritz(&alpha, &beta);
        top = theta;
        if (theta <= 0.0 && next == 0.0) || k + 1 == dim {
            return Ritz { value: theta.max(0.0), converged: true };
        }
        if next * last.abs() <= RELATIVE_RESIDUAL * theta || next <= f64::EPSILON * theta {
            return Ritz { value: theta, converged: true };
        }
        beta.push(next);
        basis.push(w.unscale(next));
    }
    Ritz { value: top.max(0.0), converged: false }
}

/// The largest eigenvalue of the tridiagonal `T` (diagonal `alpha`, off-diagonal `beta`)
/// and the last entry of its unit eigenvector.
fn ritz(alpha: &[f64], beta: &[f64]) -> (f64, f64) {
    let k = alpha.len();
    let t = DMatrix::from_fn(k, k, |r, c| match r.abs_diff(c) {
        0 => alpha[r],
        1 => beta[r.min(c)],
        _ => 0.0,
    });
    let eig = t.symmetric_eigen();
    let i = eig.eigenvalues.imax();
    (eig.eigenvalues[i], eig.eigenvectors[(k - 1, i)])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `λ_max` of `Gᴴ G` for random complex `G`, tall and wide, equals the square of the
    /// largest singular value of the SVD; a rank-one `G`, an operator with a double top
    /// eigenvalue, and a zero operator.
    #[test]
    fn lanczos_finds_the_largest_eigenvalue() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut next = move || Complex::new(rng.gen_range(-1.0..1.0), rng.gen_range(-1.0..1.0));
        let gram = |g: DMatrix<Complex<f64>>| move |v: &CVector| g.adjoint() * (&g * v);
        for (r, c) in [(40, 25), (25, 40), (120, 90), (1, 6)] {
            let g = DMatrix::from_fn(r, c, |_, _| next());
            let svd = g.singular_values().max();
            let top = largest_eigenvalue(c, MAX_STEPS, &gram(g));
            assert!(top.converged && (top.value.sqrt() - svd).abs() <= 1e-12 * svd, "{r}x{c}: {top:?} vs {svd}");
        }
        let u = DMatrix::from_fn(30, 1, |_, _| next());
        let rank_one = &u * u.adjoint();
        let svd = rank_one.singular_values().max();
        assert!((largest_eigenvalue(30, MAX_STEPS, &gram(rank_one)).value.sqrt() - svd).abs() <= 1e-12 * svd);
        let double = DVector::from_fn(50, |i, _| if i < 2 { 4.0 } else { 1.0 / (1.0 + i as f64) });
        let diag = move |v: &CVector| v.zip_map(&double, |x, d| x * d);
        assert!((largest_eigenvalue(50, MAX_STEPS, &diag).value - 4.0).abs() <= 1e-12);
        // Two steps on a spread spectrum: not converged, and below the top.
        let short = largest_eigenvalue(50, 2, &diag);
        assert!(!short.converged && short.value < 4.0, "{short:?}");
        let zero = Ritz { value: 0.0, converged: true };
        assert_eq!(largest_eigenvalue(8, MAX_STEPS, &|v: &CVector| v * Complex::new(0.0, 0.0)), zero);
        assert_eq!(largest_eigenvalue(0, MAX_STEPS, &|v: &CVector| v.clone()), zero);
    }
}
