//! The theta-periodic estimation model of the filter, and Algorithm 1's on the integrated
//! model (3.26).

use nalgebra::{DMatrix, DVector};
/// One unit `j` of the estimation model. `L`, `T` have one row per fault channel
/// *estimated at this unit* (`targets`); the other channels keep their last estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinStep {
    /// `A(j)`, `n x n`.
    pub a: DMatrix<f64>,
    /// `B(j)`, `n x q` (known input).
    pub b: DMatrix<f64>,
    /// `g(j)`, known constant input.
    pub g: DVector<f64>,
    /// `G(j)`, `n x p` (unknown inputs, unit weight).
    pub gw: DMatrix<f64>,
    /// `H(j)`, `m(j) x n`.
    pub h: DMatrix<f64>,
    /// `J(j)`, `m(j) x p`.
    pub j: DMatrix<f64>,
    /// `L(j)`, `r(j) x n`.
    pub l: DMatrix<f64>,
    /// `T(j)`, `r(j) x p`.
    pub t: DMatrix<f64>,
    /// Fault channel of each row of `L(j)`.
    pub targets: Vec<usize>,
}

/// A theta-periodic estimation model.
#[derive(Debug, Clone, PartialEq)]
pub struct KreinModel {
    /// One step per unit.
    pub steps: Vec<KreinStep>,
    /// Number of fault channels.
    pub channels: usize,
}
/// Fault channels that act at unit `j`: non-zero columns of `[Ē_f(j); F̄_f(j)]`
/// (reading 4: `Ξ` is evaluated on these only).
pub fn active_channels(ef: &DMatrix<f64>, ff: &DMatrix<f64>) -> Vec<usize> {
    (0..ff.ncols()).filter(|&c| ef.column(c).iter().chain(ff.column(c).iter()).any(|v| *v != 0.0)).collect()
}

/// Algorithm 1's estimation model on the integrated model (3.26): `z = x̄`,
/// `η = [w; f]`, `H = C̄`, `J = [D̄_d F̄_f]`, `L = 0`, `T` = the rows of `I` of the
/// channels active at `j`.
pub fn algorithm1_model(m: &crate::periodic::integrated::IntegratedModel) -> KreinModel {
    let channels = m.ff[0].ncols();
    let steps = (0..m.theta())
        .map(|j| {
            let n = m.a[j].nrows();
            let nw = m.bd[j].ncols();
            let targets = active_channels(&m.ef[j], &m.ff[j]);
            let mut gw = DMatrix::zeros(n, nw + channels);
            gw.columns_mut(0, nw).copy_from(&m.bd[j]);
            gw.columns_mut(nw, channels).copy_from(&m.ef[j]);
            let rows = m.c[j].nrows();
            let mut jm = DMatrix::zeros(rows, nw + channels);
            jm.columns_mut(0, nw).copy_from(&m.dd[j]);
            jm.columns_mut(nw, channels).copy_from(&m.ff[j]);
            let mut t = DMatrix::zeros(targets.len(), nw + channels);
            for (r, &c) in targets.iter().enumerate() {
                t[(r, nw + c)] = 1.0;
            }
            KreinStep {
                a: m.a[j].clone(),
                b: m.b[j].clone(),
                g: m.affine[j].clone(),
                gw,
                h: m.c[j].clone(),
                j: jm,
                l: DMatrix::zeros(targets.len(), n),
                t,
                targets,
            }
        })
        .collect();
    KreinModel { steps, channels }
}
