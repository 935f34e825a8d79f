//! Linear periodic (LP) systems: the lifted model of coupled multirate sub-systems
//! (3.10)-(3.16) and the integrated plant-scheduler model (3.26).
//!
//! Both are theta-periodic: one matrix per arithmetic unit `j = 0 .. theta-1`, the step
//! `j -> j+1` taking the state from `ς_j` to `ς_{j+1}` (from `ς_{theta-1}` to the next
//! period's `ς_0`).

pub mod integrated;
pub mod lifting;

use nalgebra::DMatrix;

/// The monodromy matrix `Φ = A(theta-1) ... A(1) A(0)`: the state transition over one
/// period from unit 0 to unit 0.
///
/// # Panics
/// If `a` is empty (a periodic system has at least one unit).
pub fn monodromy(a: &[DMatrix<f64>]) -> DMatrix<f64> {
    let n = a[0].nrows();
    a.iter().fold(DMatrix::identity(n, n), |acc, aj| aj * acc)
}
