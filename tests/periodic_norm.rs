//! The exact l2 gain of periodic systems (`estimate::periodic_norm`) against answers
//! computed another way: closed forms for LTI systems, a time-domain lower bound that does
//! not use the lifting, and a brute-force dense sweep that does not use the level-set
//! iteration.

mod common;

use common::TestRng;
use nalgebra::DMatrix;
use wncs::estimate::periodic_norm::{NormError, NormSettings, PeriodicSystem};

fn scalar(v: f64) -> DMatrix<f64> {
    DMatrix::from_element(1, 1, v)
}

/// A theta = 3 system whose state size changes with the unit (2, 3, 1 states; 2, 1, 3
/// inputs; 1, 2, 2 outputs) and whose monodromy is stable with a broad peak.
fn periodic_example() -> PeriodicSystem {
    let n = [2, 3, 1];
    let nw = [2, 1, 3];
    let nz = [1, 2, 2];
    let mut s = TestRng::new(7);
    let mut a: Vec<DMatrix<f64>> = (0..3).map(|j| s.matrix(n[(j + 1) % 3], n[j], 0.9)).collect();
    let rho = PeriodicSystem::new(
        a.clone(),
        (0..3).map(|j| DMatrix::zeros(n[(j + 1) % 3], 1)).collect(),
        (0..3).map(|j| DMatrix::zeros(1, n[j])).collect(),
        (0..3).map(|_| DMatrix::zeros(1, 1)).collect(),
    )
    .unwrap()
    .spectral_radius();
    // Scale to rho(Φ) = 0.8 (Φ scales with the product of the three factors).
    let f = (0.8 / rho).powf(1.0 / 3.0);
    a.iter_mut().for_each(|m| *m *= f);
    let b = (0..3).map(|j| s.matrix(n[(j + 1) % 3], nw[j], 1.0)).collect();
    let c = (0..3).map(|j| s.matrix(nz[j], n[j], 1.0)).collect();
    let d = (0..3).map(|j| s.matrix(nz[j], nw[j], 0.3)).collect();
    PeriodicSystem::new(a, b, c, d).unwrap()
}

/// `G(z) = c b / (z - a)`: the peak is `|c b| / (1 - |a|)`, at `ω = 0` for `a > 0` and at
/// `ω = π` for `a < 0`.
#[test]
fn first_order_lti_norm_is_analytic() {
    for (a, omega) in [(0.9, 0.0), (-0.95, std::f64::consts::PI), (0.9999, 0.0)] {
        let sys = PeriodicSystem::lti(scalar(a), scalar(2.0), scalar(-0.5), scalar(0.0)).unwrap();
        let g = sys.l2_gain(&NormSettings::default()).unwrap();
        let want = 1.0 / (1.0 - a.abs());
        assert!((g.gain - want).abs() <= 1e-12 * want, "a = {a}: {} vs {want}", g.gain);
        assert!((g.frequency - omega).abs() < 1e-9, "a = {a}: peak at {}", g.frequency);
    }
}

/// `G(z) = 1 / ((z - p)(z - p*))`, `p = r e^{iφ}`: `|G|^-2 = 4 r^2 cos^2 ω - 4 r (1 + r^2)
/// cos φ cos ω + (1 + r^2)^2 - 4 r^2 sin^2 φ`, minimal at `cos ω = (1 + r^2) cos φ / (2 r)`,
/// so the norm is `1 / (sin φ (1 - r^2))`. With `r = 0.9995` the peak is 1e-3 wide, far
/// narrower than the starting grid: the level set must find it.
#[test]
fn sharp_resonance_matches_the_closed_form() {
    let (r, phi) = (0.9995_f64, 1.0_f64);
    let a = DMatrix::from_row_slice(2, 2, &[2.0 * r * phi.cos(), -r * r, 1.0, 0.0]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
    let c = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let sys = PeriodicSystem::lti(a, b, c, scalar(0.0)).unwrap();
    let g = sys.l2_gain(&NormSettings::default()).unwrap();
    let want = 1.0 / (phi.sin() * (1.0 - r * r));
    let rel = (g.gain - want).abs() / want;
    assert!(rel < 1e-9, "gain {} vs {want}: relative error {rel:e}", g.gain);
    let omega = ((1.0 + r * r) * phi.cos() / (2.0 * r)).acos();
    assert!((g.frequency - omega).abs() < 1e-6, "peak at {} vs {omega}", g.frequency);
}

/// The finite-horizon operator `w -> z` over `periods` periods from `x = 0`, built by
/// simulating the periodic recursion on unit impulses (no lifting): its largest singular
/// value is a lower bound of the l2 gain that tends to it as the horizon grows.
fn finite_horizon_gain(sys: &PeriodicSystem, periods: usize) -> f64 {
    let (a, b, c, d) = (sys.a(), sys.b(), sys.c(), sys.d());
    let theta = sys.theta();
    let steps = periods * theta;
    let nw: Vec<usize> = (0..steps).map(|t| b[t % theta].ncols()).collect();
    let nz: Vec<usize> = (0..steps).map(|t| c[t % theta].nrows()).collect();
    let (w_total, z_total): (usize, usize) = (nw.iter().sum(), nz.iter().sum());
    let mut op = DMatrix::zeros(z_total, w_total);
    let mut col = 0;
    for t0 in 0..steps {
        for k in 0..nw[t0] {
            let j0 = t0 % theta;
            let mut w = DMatrix::zeros(nw[t0], 1);
            w[(k, 0)] = 1.0;
            let mut row: usize = nz[..t0].iter().sum();
            op.view_mut((row, col), (nz[t0], 1)).copy_from(&(&d[j0] * &w));
            row += nz[t0];
            let mut x = &b[j0] * &w;
            for (t, &rows) in nz.iter().enumerate().skip(t0 + 1) {
                let j = t % theta;
                op.view_mut((row, col), (rows, 1)).copy_from(&(&c[j] * &x));
                row += rows;
                x = &a[j] * x;
            }
            col += 1;
        }
    }
    op.singular_values().max()
}

/// Lifting: the l2 gain from the lifted frequency response must bound the time-domain
/// gains over 80 and 160 periods, which approach it as `1/K^2` (measured: gaps 0.284 and
/// 0.0757 of 20.74); their Richardson extrapolation `T(2K) + (T(2K) - T(K)) / 3` must meet
/// it to 1e-3 relative (measured 3e-4). A lifting error of one block changes the gain by
/// far more.
#[test]
fn periodic_gain_bounds_and_approaches_the_time_domain_gain() {
    let sys = periodic_example();
    assert!((sys.spectral_radius() - 0.8).abs() < 1e-12);
    let g = sys.l2_gain(&NormSettings::default()).unwrap().gain;
    let (t80, t160) = (finite_horizon_gain(&sys, 80), finite_horizon_gain(&sys, 160));
    assert!(t80 < t160 && t160 <= g * (1.0 + 1e-12), "finite horizons {t80}, {t160} vs the l2 gain {g}");
    let extrapolated = t160 + (t160 - t80) / 3.0;
    assert!((extrapolated - g).abs() < 1e-3 * g, "extrapolated {extrapolated} vs the l2 gain {g}");
    // The lifted D is block lower triangular: nothing of unit 1's or 2's input reaches
    // unit 0's output.
    assert_eq!(sys.lift().d.view((0, 2), (1, 4)).abs().max(), 0.0);
}

/// The maximum of a dense brute-force sweep of the lifted response (200001 points).
fn dense_sweep(sys: &PeriodicSystem) -> f64 {
    let lifted = sys.lift();
    (0..=200_000).map(|k| lifted.gain_at(std::f64::consts::PI * k as f64 / 200_000.0)).fold(0.0, f64::max)
}

/// The level-set iteration equals the dense sweep to 1e-6 and is never below it, on the
/// periodic example and on random LTI systems of several sizes (several peaks each), in
/// a few dozen evaluations where the sweep takes 200001.
#[test]
fn level_set_equals_a_dense_sweep() {
    let mut s = TestRng::new(19);
    let mut systems = vec![periodic_example()];
    for (n, m, p) in [(4, 1, 1), (8, 3, 2), (12, 4, 5)] {
        let a = s.matrix(n, n, 1.0);
        let a = &a * (0.97 / wncs::estimate::periodic_norm::spectral_radius(&a));
        systems.push(PeriodicSystem::lti(a, s.matrix(n, m, 1.0), s.matrix(p, n, 1.0), s.matrix(p, m, 0.2)).unwrap());
    }
    for (k, sys) in systems.iter().enumerate() {
        let g = sys.l2_gain(&NormSettings::default()).unwrap();
        let dense = dense_sweep(sys);
        assert!(g.gain >= dense * (1.0 - 1e-12), "system {k}: level set {} below dense {dense}", g.gain);
        assert!((g.gain - dense) / dense < 1e-6, "system {k}: level set {} vs dense {dense}", g.gain);
        assert!((sys.lift().gain_at(g.frequency) - g.gain).abs() <= 1e-12 * g.gain, "system {k}: not its frequency");
        assert!(g.evaluations < 100, "system {k}: {} evaluations", g.evaluations);
    }
}

/// A response that is zero although `B` and `C` are not (the input drives a state that
/// no output reads): gain 0 to rounding.
#[test]
fn an_unobservable_input_has_zero_gain() {
    let a = DMatrix::from_row_slice(2, 2, &[0.5, 0.0, 0.0, -0.4]);
    let b = DMatrix::from_row_slice(2, 1, &[1.0, 0.0]);
    let c = DMatrix::from_row_slice(1, 2, &[0.0, 1.0]);
    let g = PeriodicSystem::lti(a, b, c, scalar(0.0)).unwrap().l2_gain(&NormSettings::default()).unwrap();
    assert!(g.gain < 1e-14, "gain {}", g.gain);
}

/// Reading 10: the per-unit eigenvalues say nothing. Nilpotent units (all eigenvalues 0)
/// with an unstable monodromy (rho = 4), and a unit with eigenvalue 1.5 in a stable one.
#[test]
fn stability_is_a_property_of_the_monodromy() {
    let a0 = DMatrix::from_row_slice(2, 2, &[0.0, 2.0, 0.0, 0.0]);
    let a1 = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 2.0, 0.0]);
    let b = vec![DMatrix::identity(2, 2); 2];
    let c = vec![DMatrix::identity(2, 2); 2];
    let d = vec![DMatrix::zeros(2, 2); 2];
    let sys = PeriodicSystem::new(vec![a0, a1], b.clone(), c.clone(), d.clone()).unwrap();
    assert!((sys.spectral_radius() - 4.0).abs() < 1e-12);
    match sys.l2_gain(&NormSettings::default()) {
        Err(NormError::Unstable { spectral_radius }) => assert!((spectral_radius - 4.0).abs() < 1e-12),
        other => panic!("expected Unstable, got {other:?}"),
    }
    let a0 = DMatrix::from_row_slice(2, 2, &[1.5, 0.0, 0.0, 0.1]);
    let a1 = DMatrix::from_row_slice(2, 2, &[0.0, 0.1, 1.5, 0.0]);
    let sys = PeriodicSystem::new(vec![a0, a1], b, c, d).unwrap();
    assert!((sys.spectral_radius() - 0.15).abs() < 1e-12);
    assert!(sys.l2_gain(&NormSettings::default()).is_ok());
}

#[test]
fn mismatched_feedthrough_names_its_unit() {
    let err = PeriodicSystem::new(
        vec![scalar(0.5), scalar(0.5)],
        vec![scalar(1.0), scalar(1.0)],
        vec![scalar(1.0), scalar(1.0)],
        vec![scalar(0.0), DMatrix::zeros(2, 1)],
    )
    .unwrap_err();
    assert!(matches!(err, NormError::Dimension { unit: 1, .. }), "{err}");
}
