//! The three-tank of Section 3.3 through the whole Chapter 3 chain: the lifted model must
//! be exactly (3.21), its monodromy must match the continuous-time plant, and one step
//! must match the exact ZOH solution of the continuous linear model.

use nalgebra::DMatrix;
use wncs::model::{Model, ModelSettings};
use wncs::periodic::monodromy;
use wncs::plant::three_tank::{ThreeTankParams, ThreeTankScalars};

fn model() -> (Model, ThreeTankScalars) {
    let p = ThreeTankParams::default();
    let m = Model::build(p.plant().unwrap(), &ModelSettings::default()).unwrap();
    (m, p.scalars().unwrap())
}

/// Builds a 6x6 (or 6xk) matrix from (row, col, value) triples (1-based as printed).
fn sparse(rows: usize, cols: usize, entries: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(rows, cols);
    for &(r, c, v) in entries {
        m[(r - 1, c - 1)] = v;
    }
    m
}

fn shift_rows() -> Vec<(usize, usize, f64)> {
    (1..=5).map(|r| (r, r + 1, 1.0)).collect()
}

fn assert_close(what: &str, got: &DMatrix<f64>, want: &DMatrix<f64>) {
    assert_eq!(got.shape(), want.shape(), "{what}: shape");
    let diff = (got - want).abs().max();
    // Entries are computed by the same closed form as the scalars; 1e-15 allows for the
    // summation of coupling segments.
    assert!(diff <= 1e-15, "{what}: max difference {diff:e}\n got {got}\nwant {want}");
}

/// (3.21) entry by entry, with the scalars of (3.19).
#[test]
fn diss_eq_3_21_lifted_three_tank() {
    let (m, s) = model();
    let l = &m.lifted;
    assert_eq!(l.theta(), 4);
    let mut a0 = shift_rows();
    a0.extend([(6, 4, s.a_d11), (6, 6, s.a_d13)]);
    let mut a1 = shift_rows();
    a1.extend([(6, 4, s.a_d22), (6, 5, s.a_d23)]);
    let mut a2 = shift_rows();
    a2.extend([(6, 4, s.a_d13), (6, 5, s.a_d11)]);
    let a3 = [
        (1, 4, 1.0),
        (2, 5, 1.0),
        (3, 6, 1.0),
        (4, 3, s.a_d13),
        (4, 6, s.a_d11),
        (5, 3, s.a_d23),
        (5, 5, s.a_d22),
        (6, 1, s.a_d311),
        (6, 2, s.a_d321),
        (6, 3, s.a_d33),
        (6, 4, s.a_d312),
        (6, 5, s.a_d322),
        (6, 6, s.a_d313),
    ];
    for (j, want) in [a0, a1, a2, a3.to_vec()].iter().enumerate() {
        assert_close(&format!("A({j})"), &l.a[j], &sparse(6, 6, want));
    }
    let b02 = sparse(6, 2, &[(6, 1, s.b_d1)]);
    assert_close("B(0)", &l.b[0], &b02);
    assert_close("B(1)", &l.b[1], &sparse(6, 2, &[(6, 2, s.b_d2)]));
    assert_close("B(2)", &l.b[2], &b02);
    assert_close("B(3)", &l.b[3], &sparse(6, 2, &[(4, 1, s.b_d1), (5, 2, s.b_d2)]));
    assert_close("Bd(0)", &l.bd[0], &sparse(6, 6, &[(6, 4, s.b_dd1)]));
    assert_close("Bd(1)", &l.bd[1], &sparse(6, 6, &[(6, 4, s.b_dd2)]));
    assert_close("Bd(2)", &l.bd[2], &sparse(6, 6, &[(6, 5, s.b_dd1)]));
    assert_close("Bd(3)", &l.bd[3], &sparse(6, 6, &[(4, 6, s.b_dd1), (5, 5, s.b_dd2), (6, 3, s.b_dd3)]));
    assert_close("C(0)", &l.c[0], &sparse(3, 6, &[(1, 4, 1.0), (2, 5, 1.0), (3, 6, 1.0)]));
    for j in 1..4 {
        assert_close(&format!("C({j})"), &l.c[j], &sparse(1, 6, &[(1, 6, 1.0)]));
    }
    // Remark 1 / Section 6.3.2: the invariant output of the three-tank is I_6.
    for j in 0..4 {
        assert_close(&format!("C_inv({j})"), &l.c_invariant[j], &DMatrix::identity(6, 6));
    }
    // Section 6.2.1 with reading 3: F_f(0) = 2.5 I_3, F_f(1) = F_f(3) = [2.5 0 0],
    // F_f(2) = [0 2.5 0]; E_f = 0.
    assert_close("Ff(0)", &l.ff[0], &(DMatrix::identity(3, 3) * 2.5));
    assert_close("Ff(1)", &l.ff[1], &sparse(1, 3, &[(1, 1, 2.5)]));
    assert_close("Ff(2)", &l.ff[2], &sparse(1, 3, &[(1, 2, 2.5)]));
    assert_close("Ff(3)", &l.ff[3], &sparse(1, 3, &[(1, 1, 2.5)]));
    for j in 0..4 {
        assert_close(&format!("Ef({j})"), &l.ef[j], &DMatrix::zeros(6, 3));
    }
}

/// The integrated model with the sampling scheduler (6.3): `C̄(j) = [C(j) 0]`, and the
/// scheduler rows of `Ā` store the outputs as `B_sy C`.
#[test]
fn integrated_model_with_sampling_scheduler() {
    let (m, _) = model();
    let i = &m.integrated;
    assert_eq!((i.n_plant, i.n_s), (6, 5));
    for j in 0..4 {
        assert_eq!(i.a[j].shape(), (11, 11));
        assert_close(&format!("Abar({j}) plant"), &i.a[j].view((0, 0), (6, 6)).into_owned(), &m.lifted.a[j]);
        let lower = i.a[j].view((6, 0), (5, 6)).into_owned();
        assert_close(&format!("Abar({j}) B_sy C"), &lower, &(&m.scheduler.b_sy[j] * &m.lifted.c[j]));
        let mut cbar = DMatrix::zeros(m.lifted.c[j].nrows(), 11);
        cbar.columns_mut(0, 6).copy_from(&m.lifted.c[j]);
        assert_close(&format!("Cbar({j})"), &i.c[j], &cbar);
        assert_close(&format!("Ffbar({j})"), &i.ff[j], &m.lifted.ff[j]);
    }
}

/// The nonzero monodromy eigenvalues equal exp(lambda T_period) of the continuous model
/// to 1e-6 (the held-neighbour approximation of (3.8) is what separates them).
#[test]
fn monodromy_matches_continuous_time_eigenvalues() {
    let (m, _) = model();
    let phi = monodromy(&m.lifted.a);
    let mut got: Vec<f64> = phi.complex_eigenvalues().iter().map(|z| z.norm()).collect();
    got.sort_by(|a, b| b.partial_cmp(a).unwrap());
    let (a, _, _) = m.plant.continuous();
    let mut want: Vec<f64> = a.complex_eigenvalues().iter().map(|z| (z.re * m.schedule.t_period).exp()).collect();
    want.sort_by(|a, b| b.partial_cmp(a).unwrap());
    for k in 0..3 {
        assert!((got[k] - want[k]).abs() < 1e-6, "eigenvalue {k}: {} vs {}", got[k], want[k]);
    }
    // The other three are the buffer's shift: exactly zero.
    assert!(got[3..].iter().all(|v| v.abs() < 1e-12), "{got:?}");
}

/// One step of the lifted model from unit j predicts each new sample like the exact ZOH
/// solution of the continuous linear model, started from the same levels, to 1e-8 m for
/// 1 cm deviations.
#[test]
fn one_step_prediction_matches_exact_zoh() {
    let (m, _) = model();
    let (a, b, _) = m.plant.continuous();
    let tmin = m.schedule.t_cyc_min;
    let x0 = nalgebra::DVector::from_vec(vec![0.01, -0.01, 0.01]);
    let u = nalgebra::DVector::from_vec(vec![2e-6, -1e-6]);
    // Exact trajectory at every T_cyc,min over one period + one unit.
    let h = m.schedule.h;
    let (phi, gam) = wncs::discretize::zoh(&a, &b, tmin);
    let mut traj = vec![x0.clone()];
    for _ in 0..2 * h {
        let last = traj.last().unwrap();
        traj.push(&phi * last + &gam * &u);
    }
    // Fill the buffer of unit j from the exact samples (period 1 = k), step once, compare.
    for j in 0..4 {
        let layout = &m.lifted.layout[j];
        let offset = |e: &wncs::periodic::lifting::BufferEntry| {
            m.schedule.units[e.unit].offset_base + if e.previous_period { 0 } else { h }
        };
        let x: Vec<f64> = layout.iter().map(|e| traj[offset(e)][e.subsystem]).collect();
        let x = nalgebra::DVector::from_vec(x);
        let next = &m.lifted.a[j] * &x + &m.lifted.b[j] * &u;
        let next_layout = &m.lifted.layout[(j + 1) % 4];
        for (k, e) in next_layout.iter().enumerate() {
            let t = offset(e) + if j == 3 { h } else { 0 };
            let err = (next[k] - traj[t][e.subsystem]).abs();
            assert!(err < 1e-8, "unit {j}, entry {k} ({e:?}): error {err:e}");
        }
    }
}
