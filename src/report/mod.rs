//! Reports: the JSON documents of the CLI contract (DESIGN.md section 6).

pub mod design;
pub mod model;
pub mod plot;
pub mod summary;

use nalgebra::{DMatrix, DVector};

/// A matrix as row-major rows.
pub fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

/// A periodic matrix as an array over `j` of row-major matrices.
pub fn periodic(ms: &[DMatrix<f64>]) -> Vec<Vec<Vec<f64>>> {
    ms.iter().map(rows).collect()
}

/// A periodic vector as an array over `j`.
pub fn periodic_vec(vs: &[DVector<f64>]) -> Vec<Vec<f64>> {
    vs.iter().map(|v| v.iter().copied().collect()).collect()
}
