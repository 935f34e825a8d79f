//! The decentralized LMI design of Chapter 5 on the three-tank of Section 6.3: the lifted
//! fault buffer (6.6)/(6.11), the derived gain patterns (6.8)/(6.10), Theorems 1 and 2 as
//! printed (infeasible, DESIGN.md reading 9) with feasp, the thesis's printed gains
//! verified exactly, and the reformulated design.

use nalgebra::DMatrix;
use wncs::estimate::design::{
    design, literal, DesignSettings, FaultBufferModel, GammaSearch, LiteralSettings, ThesisCase,
};
use wncs::estimate::lmi::{LmiError, LmiSettings};
use wncs::estimate::periodic_norm::NormSettings;
use wncs::model::{Model, ModelSettings};
use wncs::plant::three_tank::{ActuatorFaultEntry, ThreeTankParams};

fn params(case: ThesisCase) -> ThreeTankParams {
    match case {
        ThesisCase::SensorNonShared | ThesisCase::SensorShared => ThreeTankParams::default(),
        ThesisCase::ActuatorNonShared | ThesisCase::ActuatorShared => ThreeTankParams {
            sensor_fault_gain: None,
            actuator_faults: Some(ActuatorFaultEntry::LevelRate),
            ..Default::default()
        },
    }
}

fn fault_model(case: ThesisCase) -> FaultBufferModel {
    let model = Model::build(params(case).plant().unwrap(), &ModelSettings::default()).unwrap();
    FaultBufferModel::build(&model, case.residuals()).unwrap()
}

const CASES: [ThesisCase; 4] =
    [ThesisCase::SensorNonShared, ThesisCase::SensorShared, ThesisCase::ActuatorNonShared, ThesisCase::ActuatorShared];

/// A 0-1 (or valued) matrix from 1-based `(row, col, value)` triples as printed.
fn sparse(rows: usize, cols: usize, entries: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut m = DMatrix::zeros(rows, cols);
    for &(r, c, v) in entries {
        m[(r - 1, c - 1)] = v;
    }
    m
}

fn shift(n: usize, last: &[(usize, usize, f64)]) -> DMatrix<f64> {
    let mut e: Vec<(usize, usize, f64)> = (1..n).map(|r| (r, r + 1, 1.0)).collect();
    e.extend_from_slice(last);
    sparse(n, n, &e)
}

/// (6.6): `A_f(j)` and `F_f(j)` of sensor faults with `F_d,fi = 2.5`. Our `F_f(j)` has
/// the residual rows of step j (one per updating CS), the printed one the rows of
/// `D_sy(j)` of (6.7): the same rows once the printed zero rows are dropped.
#[test]
fn diss_eq_6_6_sensor_fault_buffer() {
    let m = fault_model(ThesisCase::SensorNonShared);
    let af3 = sparse(6, 6, &[(1, 4, 1.0), (2, 5, 1.0), (3, 6, 1.0), (4, 6, 1.0), (5, 5, 1.0), (6, 3, 1.0)]);
    let want_af = [shift(6, &[(6, 4, 1.0)]), shift(6, &[(6, 4, 1.0)]), shift(6, &[(6, 5, 1.0)]), af3];
    let f = 2.5;
    let want_ff = [
        sparse(1, 6, &[(1, 4, f)]),
        sparse(1, 6, &[(1, 4, f)]),
        sparse(1, 6, &[(1, 5, f)]),
        sparse(3, 6, &[(1, 6, f), (2, 5, f), (3, 3, f)]),
    ];
    for j in 0..4 {
        assert_eq!(m.af[j], want_af[j], "A_f({j})");
        assert_eq!(m.ff[j], want_ff[j], "F_f({j})");
        assert_eq!(m.ef[j], DMatrix::zeros(6, 6), "E_f({j})");
    }
}

/// (6.11): `A_f(j)` and `E_f(j)` of pump faults with `E_d,fi = B_d,di` (the fault enters as
/// a level rate); tank 3 has no pump, so the buffer has 5 entries.
#[test]
fn diss_eq_6_11_actuator_fault_buffer() {
    let m = fault_model(ThesisCase::ActuatorNonShared);
    let s = params(ThesisCase::ActuatorNonShared).scalars().unwrap();
    let af3 = sparse(5, 5, &[(1, 3, 1.0), (2, 4, 1.0), (3, 5, 1.0), (4, 5, 1.0), (5, 4, 1.0)]);
    let want_af = [shift(5, &[(5, 4, 1.0)]), shift(5, &[(5, 4, 1.0)]), shift(5, &[(5, 4, 1.0)]), af3];
    let want_ef = [
        sparse(6, 5, &[(6, 4, s.b_dd1)]),
        sparse(6, 5, &[(6, 4, s.b_dd2)]),
        sparse(6, 5, &[(6, 4, s.b_dd1)]),
        sparse(6, 5, &[(4, 5, s.b_dd1), (5, 4, s.b_dd2)]),
    ];
    for j in 0..4 {
        assert_eq!(m.af[j], want_af[j], "A_f({j})");
        let diff = (&m.ef[j] - &want_ef[j]).abs().max();
        assert!(diff <= 1e-15, "E_f({j}): {diff:e}\n{}", m.ef[j]);
        assert_eq!(m.ff[j], DMatrix::zeros(m.c[j].nrows(), 5), "F_f({j})");
    }
}

/// The derived patterns: non-shared gives exactly the printed diagonal pattern (6.8),
/// shared contains every printed non-zero of (6.10) and adds only coupled samples.
#[test]
fn diss_eq_6_8_and_6_10_gain_patterns() {
    let non = fault_model(ThesisCase::SensorNonShared);
    let free = |mask: &DMatrix<bool>| mask.iter().filter(|&&b| b).count();
    assert_eq!((0..4).map(|j| free(&non.l_mask[j])).sum::<usize>(), 6);
    let (l, v) = ThesisCase::SensorNonShared.printed();
    non.gains_from_entries(&l, &v).expect("the printed non-shared gains fit the derived pattern");
    let shared = fault_model(ThesisCase::SensorShared);
    let (l, v) = ThesisCase::SensorShared.printed();
    shared.gains_from_entries(&l, &v).expect("the printed shared gains fit the derived pattern");
    // (6.10): x1 at unit 1 reads r1 and r3 (A_d,13 != 0), x3 at unit 0 reads all six.
    assert_eq!(free(&shared.l_mask[0]), 2);
    assert_eq!(free(&shared.l_mask[3]), 2 + 2 + 6);
    // A non-shared gain off the diagonal is refused.
    assert!(non.gains_from_entries(&[(0, 0, 5, 0.1)], &[]).is_err());
}

fn lmi_settings() -> LmiSettings {
    LmiSettings::default()
}

/// Reading 9: Theorems 1 and 2 as printed with region D(0, 1) at the printed gamma:
/// infeasible in all four cases (clarabel's primal infeasibility certificate), and feasp's
/// t_min > 0 (measured 0.3656, 0.3656, 0.4682, 0.4563).
#[test]
fn literal_theorems_are_infeasible() {
    for case in CASES {
        let m = fault_model(case);
        let gamma = case.claimed_gamma();
        let settings = LiteralSettings { gamma: Some(gamma), region: Some((0.0, 1.0)), lmi: lmi_settings() };
        let out = literal(&m, &settings).unwrap();
        eprintln!(
            "{case:?} gamma {gamma}: solve {:?}, feasp t = {:.4}, rho {:.6}, l2 {:.1}, {:.2} s",
            out.solve.as_ref().map(|r| r.status.clone()),
            out.feasp_t,
            out.verification.spectral_radius,
            out.verification.l2_gain,
            out.solve_seconds
        );
        assert!(matches!(out.solve, Err(LmiError::Infeasible { .. })), "{case:?}, gamma {gamma}: {:?}", out.solve);
        assert!(out.feasp_t > 0.0, "{case:?}: feasp t = {}", out.feasp_t);
    }
}

/// feasp on Theorem 2 (sensor faults, non-shared) at the printed gamma = 3.18: t_min is
/// about 0.37 (reading 9; measured 0.3656), so the LMIs are infeasible, and the gains it
/// returns are of the printed size (L 0.07-0.15, V about 0.36 against the printed L
/// 0.11-0.15, V 0.34-0.35: feasp's point is not unique). Their l2 gain is far above 3.18.
#[test]
fn feasp_of_theorem_2_at_the_printed_gamma() {
    let m = fault_model(ThesisCase::SensorNonShared);
    let out =
        literal(&m, &LiteralSettings { gamma: Some(3.18), region: Some((0.0, 1.0)), lmi: lmi_settings() }).unwrap();
    eprintln!("t_min = {}, {:?}", out.feasp_t, out.verification);
    for j in 0..4 {
        eprintln!("L({j}) = {:?}  V({j}) = {:?}", nonzeros(&out.gains.l[j]), nonzeros(&out.gains.v[j]));
    }
    assert!((out.feasp_t - 0.37).abs() < 0.02, "t_min = {}", out.feasp_t);
    for j in 0..4 {
        assert!(nonzeros(&out.gains.l[j]).iter().all(|l| (0.05..0.2).contains(l)), "L({j})");
        assert!(nonzeros(&out.gains.v[j]).iter().all(|v| (0.3..0.4).contains(v)), "V({j})");
    }
    assert!(out.verification.l2_gain > 1e3);
}

fn nonzeros(m: &DMatrix<f64>) -> Vec<f64> {
    m.iter().copied().filter(|v| *v != 0.0).collect()
}

/// Reading 9: the printed gains of Section 6.3 as fixed input. Sensor faults: exact l2 gain
/// about 3.8e4 (measured 37983 non-shared, 37979 shared), not 3.18; the error monodromy has
/// a mode at 0.99994 (the bias/level ambiguity of a level sensor). Actuator faults: about
/// 1.2e3 (measured 1235, 1244), not 3.31 / 3.5.
#[test]
fn printed_gains_exact_l2_gain() {
    let want = [(37983.0, 0.99994), (37979.0, 0.99994), (1235.2, 0.99492), (1244.1, 0.99545)];
    for (case, (l2, rho)) in CASES.into_iter().zip(want) {
        let m = fault_model(case);
        let (l, v) = case.printed();
        let ver = m.verify(&m.gains_from_entries(&l, &v).unwrap(), &NormSettings::default()).unwrap();
        eprintln!("{case:?}: claimed {}, {:?}", case.claimed_gamma(), ver);
        assert!((ver.l2_gain - l2).abs() < 1e-3 * l2, "{case:?}: l2 gain {}", ver.l2_gain);
        assert!((ver.spectral_radius - rho).abs() < 1e-5, "{case:?}: rho {}", ver.spectral_radius);
        assert!(ver.l2_gain > 100.0 * case.claimed_gamma());
    }
}

/// Acceptance: the reformulation (structured slack G(j)) is feasible in all four cases,
/// with gamma minimised; the exact l2 gain of the returned gains is below gamma and rho < 1.
/// Measured: sensor faults gamma 862.47 (l2 gain 862.47, rho 0.99993, 44 times below the
/// printed gains' l2 gain); pump faults gamma 25.90 (rho 0.754, 48 times below the printed
/// gains' 1235). Pump faults were infeasible while G(j) kept a sample's level and fault in
/// separate blocks (`FaultBufferModel::slack_mask`).
#[test]
fn reformulated_design_is_feasible_and_verified_in_all_four_cases() {
    // 2 % above the measured 862.47 and 25.90: the bisection's tolerance.
    let want_gamma = [880.0, 880.0, 26.5, 26.5];
    for (case, bound) in CASES.into_iter().zip(want_gamma) {
        let m = fault_model(case);
        let d = design(&m, &DesignSettings::default()).unwrap();
        eprintln!(
            "{case:?}: gamma {} ({}), {:?}, margin {:e}, {:.2} s, {} iterations",
            d.gamma, d.search, d.verification, d.report.worst_margin, d.solve_seconds, d.report.iterations
        );
        for j in 0..4 {
            eprintln!("  L({j}) = {:?}  V({j}) = {:?}", nonzeros(&d.gains.l[j]), nonzeros(&d.gains.v[j]));
        }
        m.check_gains(&d.gains).unwrap();
        assert!(d.verification.l2_gain <= d.gamma, "{case:?}");
        assert!(d.verification.spectral_radius < 1.0, "{case:?}");
        assert!(d.gamma <= bound, "{case:?}: gamma {}", d.gamma);
    }
}

/// A fixed gamma (1e3 for sensor faults, 100 for pump faults): the returned gains' exact l2
/// gain is below it in every case.
#[test]
fn reformulated_design_at_a_fixed_gamma() {
    for (case, gamma) in CASES.into_iter().zip([1e3, 1e3, 100.0, 100.0]) {
        let m = fault_model(case);
        let d = design(&m, &DesignSettings { gamma: Some(gamma), ..Default::default() }).unwrap();
        let v = d.verification;
        assert!(v.l2_gain <= gamma && v.spectral_radius < 1.0, "{case:?}: {v:?}");
    }
}

/// A bound on the spectral radius (0.9999, sensor faults, shared residuals), where the
/// minimisation has no verified answer: the search brackets and bisects with every verified
/// solve checked exactly. The gains returned have the least exact l2 gain of all verified
/// solves, and a level within the tolerance below it, or above it, had no verified solve.
#[test]
fn the_bisection_keeps_the_least_exact_gain_and_stops_within_its_tolerance() {
    let m = fault_model(ThesisCase::SensorShared);
    let settings = DesignSettings { spectral_radius: Some(0.9999), ..Default::default() };
    let d = design(&m, &settings).unwrap();
    for t in &d.trials {
        eprintln!("gamma {:e}: {:?}", t.gamma, t.outcome);
    }
    assert_eq!(d.search, GammaSearch::Bisection);
    assert_eq!(d.solves(), d.trials.len());
    let v = d.verification;
    assert!(v.l2_gain <= d.gamma && v.spectral_radius <= 0.9999, "{v:?}, gamma {}", d.gamma);
    let verified: Vec<f64> = d.trials.iter().filter_map(|t| t.outcome.as_ref().ok().map(|o| o.1)).collect();
    assert!(verified.contains(&v.l2_gain), "the gains are one verified solve's: {verified:?}");
    assert!(verified.iter().all(|&g| g >= v.l2_gain), "{verified:?} against {}", v.l2_gain);
    let lo = d.trials.iter().filter(|t| t.outcome.is_err() && t.gamma.is_finite()).map(|t| t.gamma).fold(0.0, f64::max);
    assert!(v.l2_gain / lo <= 1.0 + settings.bisection_tol, "l2 gain {} against the failed level {lo}", v.l2_gain);
}
