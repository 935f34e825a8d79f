use super::lmis::{brl, step, variables, Gamma};
use super::reformulated::{certify, certify_minimised, gm, solve_reformulated, Level};
use super::*;
use crate::estimate::lmi::{BlockMatrix, Expr, LmiSettings, Objective, Problem, Sense};
use crate::model::{Model, ModelSettings};
use crate::plant::three_tank::ThreeTankParams;

/// `γ` minimised over the full reformulated LMIs, before the reductions of the module
/// docs: (5.25) with the slack `G(j)` (`P(j+1) - G - G^T`, `G A_e0 + Z A_e1`, ...), the
/// `-γ I` blocks and `P(j) >> 0`.
fn full_gamma(model: &FaultBufferModel, lmi: &LmiSettings) -> (f64, usize) {
    let theta = model.theta();
    let mut problem = Problem::new();
    let vars = variables(&mut problem, model, "Z", None).unwrap();
    let gamma = problem.scalar("gamma");
    for j in 0..theta {
        let g = problem.full_structured(&format!("G({j})"), &model.slack_mask(j));
        let p = BlockMatrix::single(vars.p[j].rows(), Expr::var(vars.p[j]));
        problem.constrain(&format!("P({j}) > 0"), p, Sense::PositiveDefinite).unwrap();
        let top = Expr::var(vars.p[(j + 1) % theta]) - Expr::var(g).he();
        let f = brl(model, &step(model, j, 1.0), &vars, j, top, &|m| gm(g, m), Gamma::Variable(gamma));
        problem.constrain(&format!("BRL j={j}"), f, Sense::NegativeDefinite).unwrap();
    }
    problem.minimize(&Objective::new().scalar(gamma, 1.0)).unwrap();
    let solution = problem.solve_unchecked(lmi).unwrap();
    (solution.scalar(gamma), solution.report.decisions)
}

/// The smaller form is equivalent: on the three-tank with sensor faults (non-shared
/// residuals) its minimal `γ` equals that of the full form to 2e-5 relative, both
/// non-strict (`eps = 0`, so that the margin, which acts on different forms, drops out),
/// with fewer decisions (the figures measured: docs/design-reformulation.md). A reduction
/// that cut the feasible set (a live state fixed, a row eliminated that is not a copied
/// sample) would raise `γ`, one that widened it would lower `γ`.
///
/// The same for pump faults (non-shared residuals). In both cases the eliminated rows
/// of a copied sample with a fault form a `2 x 2` block of `G(j)` (its level and its
/// fault).
#[test]
fn smaller_form_has_the_full_forms_gamma() {
    let sensor = ThreeTankParams::default();
    let actuator = ThreeTankParams {
        sensor_fault_gain: None,
        actuator_faults: Some(crate::plant::three_tank::ActuatorFaultEntry::LevelRate),
        ..ThreeTankParams::default()
    };
    for params in [sensor, actuator] {
        let model = Model::build(params.plant().unwrap(), &ModelSettings::default()).unwrap();
        let model = FaultBufferModel::build(&model, Residuals::NonShared).unwrap();
        let lmi = LmiSettings { eps: 0.0, ..LmiSettings::default() };
        let (full, full_decisions) = full_gamma(&model, &lmi);
        let (small, _, report) =
            solve_reformulated(&model, 1.0, Level::Minimised, None, LyapunovStructure::Full, &lmi).unwrap();
        eprintln!("gamma: smaller form {small} ({} decisions), full form {full} ({full_decisions})", report.decisions);
        assert!((small - full).abs() <= 2e-5 * full, "gamma: smaller form {small}, full form {full}");
        assert!(report.decisions < full_decisions, "decisions {} vs {full_decisions}", report.decisions);
    }
}

/// The minimised point's check admits an l2 gain above the LMI's `γ` by at most the
/// tolerance and then reports that gain; beyond the tolerance it refuses. Gains of a
/// real design with their exact l2 gain `g`: claimed `γ = g (1 - 1e-6)` passes with
/// `γ = g`, claimed `γ = 1.01 g` keeps its `γ`, claimed `γ = 0.97 g` fails at 2 %.
#[test]
fn minimised_point_is_certified_by_its_exact_l2_gain() {
    let model = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
    let model = FaultBufferModel::build(&model, Residuals::NonShared).unwrap();
    let d = design(&model, &DesignSettings::default()).unwrap();
    let g = d.verification.l2_gain;
    let found = |gamma: f64| (gamma, d.gains.clone(), d.report.clone());
    let ((gamma, _, _), v) = certify_minimised(&model, found(g * (1.0 - 1e-6)), None, 0.02).unwrap();
    assert_eq!((gamma, v.l2_gain), (g, g));
    let ((gamma, _, _), _) = certify_minimised(&model, found(g * 1.01), None, 0.02).unwrap();
    assert_eq!(gamma, g * 1.01);
    let err = certify_minimised(&model, found(g * 0.97), None, 0.02).unwrap_err();
    assert!(matches!(err, DesignError::NotVerified { gamma, .. } if gamma == g * 0.97), "{err}");
    assert!(certify(&model, &found(g * (1.0 - 1e-6)), None, 0.0).is_err(), "no slack: refused");
}

/// The three-tank chain of N = 3 (sensor faults, shared residuals) as the structured design
/// sees it.
fn chain3() -> FaultBufferModel {
    let plant = crate::plant::chain::TankChainParams::new(3).plant().unwrap();
    let model = Model::build(plant, &ModelSettings::default()).unwrap();
    FaultBufferModel::build(&model, Residuals::Shared).unwrap()
}

/// The sparse assembly changes no number: the structured LMIs of the N = 3 chain, split by
/// clarabel's chordal decomposition into cliques of at most 16 rows, have the minimal `γ` of
/// the same problem solved as six dense cones, to 1e-6 relative where both solves reach
/// clarabel's full accuracy (`Solved`), else to its reduced duality-gap tolerance (5e-5).
/// The sparse solve must converge; the dense one, the reference, may stop at its last
/// iterate: on an AMD EPYC (one thread) sparse `AlmostSolved` 1020.37746, dense
/// `NumericalError` 1020.38893, 1.1e-5 apart (an assembly error moves `γ` by far more).
#[test]
fn structured_gamma_is_that_of_the_dense_assembly() {
    let model = chain3();
    let solve = |chordal: bool| {
        // Non-strict, with refinement, as in the test of the smaller form; one factorisation
        // thread, as every design solves.
        let lmi = LmiSettings {
            chordal_decomposition: chordal,
            eps: 0.0,
            chordal_merge: crate::estimate::lmi::ChordalMerge::ParentChild,
            threads: 1,
            ..LmiSettings::default()
        };
        solve_reformulated(&model, 1.0, Level::Minimised, None, LyapunovStructure::BlockDiagonal, &lmi).unwrap()
    };
    let ((sparse, _, split), (dense, _, whole)) = (solve(true), solve(false));
    eprintln!(
        "gamma: sparse {sparse} ({} cones, {}), dense {dense} ({:?}, {})",
        split.cones.len(),
        split.status,
        whole.cones,
        whole.status
    );
    let statuses = [split.status.as_str(), whole.status.as_str()];
    assert!(matches!(statuses[0], "Solved" | "AlmostSolved"), "{statuses:?}");
    let tolerance = if statuses == ["Solved", "Solved"] {
        1e-6
    } else {
        clarabel::solver::DefaultSettings::<f64>::default().reduced_tol_gap_rel
    };
    assert!((sparse - dense).abs() <= tolerance * dense, "gamma: sparse {sparse}, dense {dense} ({statuses:?})");
    assert!(split.cones.len() > 6 && split.cones[0] < whole.cones[0], "{:?} vs {:?}", split.cones, whole.cones);
}

/// A structure error in the assembly is caught by the exact check: gains designed on the
/// N = 3 chain without its coupling of tanks 1 and 2 (the blocks of `A(j)` between their
/// samples zeroed), whose LMIs certify a `γ` for the wrong plant, fail the exact check of
/// the true error system.
#[test]
fn a_missing_coupling_block_fails_the_exact_check() {
    let model = chain3();
    let mut wrong = model.clone();
    for j in 0..wrong.theta() {
        let (rows, cols) = (wrong.row_subsystems((j + 1) % wrong.theta()), wrong.row_subsystems(j));
        let a = &mut wrong.a[j];
        for r in 0..a.nrows() {
            for c in 0..a.ncols() {
                if matches!((rows[r], cols[c]), (0, 1) | (1, 0)) {
                    a[(r, c)] = 0.0;
                }
            }
        }
    }
    assert_ne!(wrong.coupling(), model.coupling(), "the coupling of tanks 1 and 2 is gone");
    let settings = DesignSettings { structure: LyapunovStructure::BlockDiagonal, ..DesignSettings::default() };
    let d = design(&wrong, &settings).unwrap();
    let err = certify(&model, &(d.gamma, d.gains.clone(), d.report.clone()), None, 0.0).unwrap_err();
    assert!(matches!(err, DesignError::NotVerified { .. }), "{err}");
    eprintln!("designed on the wrong plant: gamma {}; on the true one: {err}", d.gamma);
}
