//! Algorithm 1 and the augmented estimator against independent computations.

mod common;

use common::TestRng;
use nalgebra::{DMatrix, DVector};
use wncs::estimate::krein::{algorithm1_model, gamma_min, Horizon, KreinFilter, KreinModel, KreinSettings};
use wncs::estimate::krein_augmented::{augmented_model, FaultModel};
use wncs::model::{Model, ModelSettings};
use wncs::params::load_schedule;
use wncs::plant::three_tank::ThreeTankParams;

fn three_tank(schedule: Option<&str>) -> Model {
    let plant = ThreeTankParams::default().plant().unwrap();
    let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
    let settings = match schedule {
        Some(f) => load_schedule(std::path::Path::new(f), &names).unwrap(),
        None => ModelSettings::default(),
    };
    Model::build(plant, &settings).unwrap()
}

fn settings(model: &KreinModel, gamma: f64, pi0: f64) -> KreinSettings {
    let n = model.steps[0].a.nrows();
    KreinSettings { gamma, pi0: DMatrix::identity(n, n) * pi0, z0: DVector::zeros(n), horizon: Horizon::Continuous }
}

/// Every unknown of `steps` steps stacked in one vector ξ = [z0; η_0..; v_0..] with its
/// Krein Gramian diag(Π0, I, .., -γ² I, ..), and per step the maps ξ -> y_a and
/// ξ -> ŝ_a = s_a + v_a, the fictitious observation of the fault.
struct DenseKrein {
    gram: DMatrix<f64>,
    y_maps: Vec<DMatrix<f64>>,
    s_hat_maps: Vec<DMatrix<f64>>,
}

impl DenseKrein {
    fn new(model: &KreinModel, s: &KreinSettings, steps: usize) -> Self {
        let theta = model.steps.len();
        let n = model.steps[0].a.nrows();
        let p_dims: Vec<usize> = (0..steps).map(|a| model.steps[a % theta].gw.ncols()).collect();
        let r_dims: Vec<usize> = (0..steps).map(|a| model.steps[a % theta].l.nrows()).collect();
        let dim = n + p_dims.iter().sum::<usize>() + r_dims.iter().sum::<usize>();
        let mut gram = DMatrix::zeros(dim, dim);
        gram.view_mut((0, 0), (n, n)).copy_from(&s.pi0);
        let mut z = DMatrix::zeros(n, dim);
        z.view_mut((0, 0), (n, n)).fill_with_identity();
        let (mut y_maps, mut s_hat_maps) = (Vec::new(), Vec::new());
        let mut off = n;
        let mut v_off = n + p_dims.iter().sum::<usize>();
        for a in 0..steps {
            let st = &model.steps[a % theta];
            let mut eta = DMatrix::zeros(p_dims[a], dim);
            eta.view_mut((0, off), (p_dims[a], p_dims[a])).fill_with_identity();
            for k in 0..p_dims[a] {
                gram[(off + k, off + k)] = 1.0;
            }
            let mut s_hat = &st.l * &z + &st.t * &eta;
            for r in 0..r_dims[a] {
                s_hat[(r, v_off + r)] = 1.0;
                gram[(v_off + r, v_off + r)] = -s.gamma * s.gamma;
            }
            y_maps.push(&st.h * &z + &st.j * &eta);
            s_hat_maps.push(s_hat);
            z = &st.a * &z + &st.gw * &eta;
            off += p_dims[a];
            v_off += r_dims[a];
        }
        DenseKrein { gram, y_maps, s_hat_maps }
    }
}

/// The Krein-space projection computed densely: project s_a onto
/// span{y_0..y_a, ŝ_0..ŝ_{a-1}} with the data and the earlier estimates as values. The
/// recursion must give the same ŝ_a. (`s_a` is `ŝ_a` without its own `v_a`, which is
/// orthogonal to every earlier observation, so `⟨s_a, O⟩ = ⟨ŝ_a, O⟩`.)
fn dense_estimates(model: &KreinModel, s: &KreinSettings, ys: &[DVector<f64>]) -> Vec<DVector<f64>> {
    let d = DenseKrein::new(model, s, ys.len());
    let mut obs_rows: Vec<DVector<f64>> = Vec::new();
    let mut obs_vals: Vec<f64> = Vec::new();
    let mut out = Vec::new();
    for (a, y) in ys.iter().enumerate() {
        for (r, value) in y.iter().enumerate() {
            obs_rows.push(d.y_maps[a].row(r).transpose());
            obs_vals.push(*value);
        }
        let o = DMatrix::from_columns(&obs_rows).transpose();
        let g_oo = &o * &d.gram * o.transpose();
        let g_so = &d.s_hat_maps[a] * &d.gram * o.transpose();
        let est = g_so * g_oo.lu().solve(&DVector::from_vec(obs_vals.clone())).expect("Gramian invertible");
        // ŝ_a becomes an observation with the estimate as its value.
        for r in 0..d.s_hat_maps[a].nrows() {
            obs_rows.push(d.s_hat_maps[a].row(r).transpose());
            obs_vals.push(est[r]);
        }
        out.push(est);
    }
    out
}

fn check_against_dense(mut model: KreinModel, gamma: f64, steps: usize) {
    // The dense projection has no known inputs; the constant input g is tested with the
    // superposition below.
    for st in &mut model.steps {
        st.g.fill(0.0);
    }
    let s = settings(&model, gamma, 1.0);
    let theta = model.steps.len();
    let mut rng = TestRng::new(99);
    let ys: Vec<DVector<f64>> =
        (0..steps).map(|a| DVector::from_fn(model.steps[a % theta].h.nrows(), |_, _| rng.next())).collect();
    let dense = dense_estimates(&model, &s, &ys);
    let mut f = KreinFilter::new(model.clone(), s);
    for a in 0..steps {
        let st = &model.steps[a % theta];
        let y: Vec<Option<f64>> = ys[a].iter().map(|v| Some(*v)).collect();
        let out = f.step(&y, &DVector::zeros(st.b.ncols()));
        assert!(out.violations.is_empty(), "step {a}: {:?}", out.violations);
        for (r, &c) in st.targets.iter().enumerate() {
            let err = (out.f_hat[c] - dense[a][r]).abs();
            assert!(
                err < 1e-8 * dense[a][r].abs().max(1.0),
                "step {a} channel {c}: {} vs {}",
                out.f_hat[c],
                dense[a][r]
            );
        }
    }
}

#[test]
fn algorithm1_equals_dense_krein_projection() {
    check_against_dense(algorithm1_model(&three_tank(None).integrated), 2.0, 12);
}

#[test]
fn algorithm1_with_delay_equals_dense_krein_projection() {
    let m = three_tank(Some("params/schedules/delay.yaml"));
    check_against_dense(algorithm1_model(&m.integrated), 2.0, 12);
}

#[test]
fn augmented_equals_dense_krein_projection() {
    let m = three_tank(None);
    check_against_dense(augmented_model(&m.integrated, FaultModel::default()), 30.0, 12);
}

/// The existence conditions (4.26) over `steps` steps decided densely: the Krein
/// Gramian of the observations `y_0, ŝ_0, y_1, ŝ_1, ..` must factor with positive
/// definite `y` pivots and negative definite `ŝ` pivots (sequential Schur complements),
/// which is what `Θ > 0`, `Ξ < 0` state step by step.
fn dense_conditions_hold(model: &KreinModel, s: &KreinSettings, steps: usize) -> bool {
    let d = DenseKrein::new(model, s, steps);
    let mut rows: Vec<DVector<f64>> = Vec::new();
    let mut blocks: Vec<(usize, bool)> = Vec::new(); // (size, positive)
    for (y_map, s_hat) in d.y_maps.iter().zip(&d.s_hat_maps) {
        rows.extend(y_map.row_iter().map(|r| r.transpose()));
        blocks.push((y_map.nrows(), true));
        rows.extend(s_hat.row_iter().map(|r| r.transpose()));
        blocks.push((s_hat.nrows(), false));
    }
    let gram = &d.gram;
    let o = DMatrix::from_columns(&rows).transpose();
    let g = &o * gram * o.transpose();
    let mut start = 0;
    for (size, positive) in blocks {
        if size == 0 {
            continue;
        }
        let b = g.view((start, start), (size, size)).into_owned();
        let schur = if start == 0 {
            b
        } else {
            let prev = g.view((0, 0), (start, start)).into_owned();
            let cross = g.view((0, start), (start, size)).into_owned();
            b - cross.transpose() * prev.lu().solve(&cross).unwrap()
        };
        let eig = schur.symmetric_eigenvalues();
        if (positive && eig.min() <= 0.0) || (!positive && eig.max() >= 0.0) {
            return false;
        }
        start += size;
    }
    true
}

/// gamma_min of Algorithm 1 with Pi0 = I over 1000 periods, both horizons, three
/// schedules. With `reset_per_period` every period repeats the first, so one period
/// decides: the dense Gramian test over one period must flip exactly at gamma_min.
/// With `continuous`, P grows with the run and gamma_min tends to 1 (the fault channel
/// of tank 1 is then hardly distinguishable from its state); neither reading reproduces
/// the thesis's 0.45 (reading 7).
#[test]
fn gamma_min_of_algorithm1() {
    let pinned = [
        ("sampling", None, 0.998787, 0.624671),
        ("delay", Some("params/schedules/delay.yaml"), 0.998787, 0.624671),
        ("loss", Some("params/schedules/packet_loss.yaml"), 0.998258, 0.569473),
    ];
    for (name, sched, continuous, reset) in pinned {
        let m = three_tank(sched);
        let model = algorithm1_model(&m.integrated);
        let base = settings(&model, 1.0, 1.0);
        let c = gamma_min(&model, &base, 1000, 1e-3, 10.0, 1e-7).unwrap();
        assert!((c.0 - continuous).abs() < 1e-6, "{name} continuous: {}", c.0);
        let below = c.1.expect("violated just below gamma_min");
        assert_eq!((below.k, below.j), (999, 3), "{name}: fails last, at the tank-1 unit");
        let rs = KreinSettings { horizon: Horizon::ResetPerPeriod, ..base.clone() };
        let r = gamma_min(&model, &rs, 1000, 1e-3, 10.0, 1e-7).unwrap();
        assert!((r.0 - reset).abs() < 1e-6, "{name} reset: {}", r.0);
        assert_eq!(r.1.unwrap().k, 0, "{name}: with resets the first period decides");
        assert!(dense_conditions_hold(&model, &KreinSettings { gamma: r.0 + 1e-6, ..rs.clone() }, 4), "{name} above");
        assert!(!dense_conditions_hold(&model, &KreinSettings { gamma: r.0 - 1e-6, ..rs.clone() }, 4), "{name} below");
    }
}

/// Noise-free data from the integrated model itself: `x̄⁺ = Ā x̄ + B̄ u + ḡ + Ē_f f`,
/// `y_s = C̄ x̄ + F̄_f f`, with `fault(k, j)` and input `u`.
fn simulate_integrated(
    m: &wncs::periodic::integrated::IntegratedModel,
    periods: usize,
    fault: impl Fn(usize, usize) -> DVector<f64>,
    u: impl Fn(usize, usize) -> DVector<f64>,
) -> Vec<(DVector<f64>, DVector<f64>, DVector<f64>)> {
    let mut x = DVector::zeros(m.a[0].nrows());
    let mut out = Vec::new();
    for k in 0..periods {
        for j in 0..m.theta() {
            let f = fault(k, j);
            let uj = u(k, j);
            let y = &m.c[j] * &x + &m.ff[j] * &f;
            x = &m.a[j] * &x + &m.b[j] * &uj + &m.affine[j] + &m.ef[j] * &f;
            out.push((y, uj, f));
        }
    }
    out
}

/// Runs the filter over the data; every step must meet (4.26).
fn run(filter: &mut KreinFilter, data: &[(DVector<f64>, DVector<f64>, DVector<f64>)]) -> Vec<DVector<f64>> {
    data.iter()
        .map(|(y, u, _)| {
            let y: Vec<Option<f64>> = y.iter().map(|v| Some(*v)).collect();
            let out = filter.step(&y, u);
            assert!(out.violations.is_empty(), "{:?}", out.violations);
            out.f_hat.clone()
        })
        .collect()
}

/// (4.10)-(4.11): the known input and the constant term do not change the estimates.
#[test]
fn known_input_superposition() {
    let m = three_tank(None);
    let model = algorithm1_model(&m.integrated);
    let fault = |k: usize, _| DVector::from_vec(vec![if k >= 5 { 0.07 } else { 0.0 }, 0.0, 0.0]);
    let with_u =
        simulate_integrated(&m.integrated, 20, fault, |k, j| DVector::from_vec(vec![1e-6 * (k + j) as f64, -2e-6]));
    let mut no_input = m.integrated.clone();
    no_input.affine.iter_mut().for_each(|g| g.fill(0.0));
    let without = simulate_integrated(&no_input, 20, fault, |_, _| DVector::zeros(2));
    let mut model0 = model.clone();
    model0.steps.iter_mut().for_each(|s| s.g.fill(0.0));
    let a = run(&mut KreinFilter::new(model.clone(), settings(&model, 2.0, 1.0)), &with_u);
    let b = run(&mut KreinFilter::new(model0.clone(), settings(&model0, 2.0, 1.0)), &without);
    for (step, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!((x - y).amax() < 1e-12, "step {step}: {x} vs {y}");
    }
}

/// Literal Algorithm 1 at a sensor-1 step of 7 cm: the first estimate is
/// `F̄_fᵀ Θ⁻¹ F̄_f f` with `Θ` of that step, and the memoryless estimator then lets the
/// state absorb the bias (reading 8): the estimate decays away from the onset.
#[test]
fn algorithm1_onset_peak() {
    let m = three_tank(None);
    let model = algorithm1_model(&m.integrated);
    let k0 = 400;
    let f = |k: usize, _| DVector::from_vec(vec![if k >= k0 { 0.07 } else { 0.0 }, 0.0, 0.0]);
    let data = simulate_integrated(&m.integrated, k0 + 200, f, |_, _| DVector::zeros(2));
    let mut filter = KreinFilter::new(model.clone(), settings(&model, 2.0, 1.0));
    let onset = k0 * 4;
    let before = run(&mut filter, &data[..onset]);
    assert!(before.iter().all(|e| e.amax() < 1e-12), "no fault, no estimate");
    let st = &model.steps[0];
    let p = filter.p().clone();
    let theta = &st.h * &p * st.h.transpose() + &st.j * st.j.transpose();
    let ff = m.integrated.ff[0].clone();
    let predicted = ff.transpose() * theta.cholesky().unwrap().solve(&ff) * &data[onset].2;
    let after = run(&mut filter, &data[onset..]);
    assert!((after[0][0] - predicted[0]).abs() < 1e-12, "{} vs {}", after[0][0], predicted[0]);
    assert!(after[0][0] > 0.5 * 0.07, "a visible spike: {}", after[0][0]);
    let late = after.last().unwrap()[0];
    assert!(late.abs() < 0.2 * after[0][0], "absorbed into the state: {late} vs peak {}", after[0][0]);
}

/// The augmented estimator tracks the three sensor steps of (6.1) on the linear model,
/// noise-free, to 1 % by the end of each window (W_f = 0.1, γ above γ_min of the run).
#[test]
fn augmented_tracks_constant_sensor_faults_on_linear_model() {
    let m = three_tank(None);
    let model = augmented_model(&m.integrated, FaultModel::default());
    let windows = [(0usize, 8969usize, 13470usize, 0.07), (1, 10169, 14670, 0.05), (2, 11670, 15570, -0.05)];
    let f = |k: usize, _| {
        DVector::from_iterator(3, windows.iter().map(|&(_, a, b, v)| if k >= a && k <= b { v } else { 0.0 }))
    };
    let periods = 16_000;
    let data = simulate_integrated(&m.integrated, periods, f, |_, _| DVector::zeros(2));
    let s = settings(&model, 200.0, 1.0);
    let mut filter = KreinFilter::new(model, s);
    let est = run(&mut filter, &data);
    for (c, _start, end, v) in windows {
        let e = est[end * 4][c];
        eprintln!("channel {c}: estimate {e} at the end of the window, injected {v}");
        assert!((e - v).abs() < 0.01 * v.abs(), "channel {c}: {e} vs {v}");
    }
}

/// Unbounded runs (reading 8): with W_f = 0.1 the augmented estimator's γ_min grows with
/// the run (24 at 1000 periods, 126 at 20000, 215 at 200000), but from γ ≈ 250 on the
/// periodic Riccati recursion reaches a stationary solution, so at the scenarios' γ = 300
/// the existence conditions hold for runs of any length. Below that it fails eventually.
#[test]
fn augmented_riccati_is_stationary_at_the_scenario_gamma() {
    use wncs::estimate::krein::RiccatiOutcome;
    let m = three_tank(None);
    let model = augmented_model(&m.integrated, FaultModel::default());
    let outcome = KreinFilter::run_riccati(&model, &settings(&model, 300.0, 1.0), 200_000, Some(1e-10));
    let RiccatiOutcome::Stationary { periods } = outcome else { panic!("{outcome:?}") };
    eprintln!("stationary after {periods} periods");
    let outcome = KreinFilter::run_riccati(&model, &settings(&model, 200.0, 1.0), 200_000, Some(1e-10));
    assert!(matches!(outcome, RiccatiOutcome::Violated(_)), "{outcome:?}");
}

/// Reading 6's alternative: the literal (6.5) keeps the lost sample as a zero row, which
/// makes Θ(k, 1) singular. The filter records the violation, drops the row for that step
/// (a time update), and stays finite; NaN samples are treated as lost.
#[test]
fn singular_theta_and_nan_samples_are_handled() {
    use wncs::estimate::krein::Condition;
    use wncs::schedule::scheduler::LossForm;
    let plant = ThreeTankParams::default().plant().unwrap();
    let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
    let mut settings_file = load_schedule(std::path::Path::new("params/schedules/packet_loss.yaml"), &names).unwrap();
    settings_file.scheduler.loss_form = LossForm::ZeroRow;
    let m = Model::build(plant, &settings_file).unwrap();
    let model = algorithm1_model(&m.integrated);
    let mut f = KreinFilter::new(model.clone(), settings(&model, 2.0, 1.0));
    let mut theta_violations = 0;
    for k in 0..50 {
        for (j, st) in model.steps.iter().enumerate() {
            let mut y: Vec<Option<f64>> = vec![Some(0.001); st.h.nrows()];
            if (k, j) == (7, 0) {
                y[0] = Some(f64::NAN);
            }
            let out = f.step(&y, &DVector::zeros(2));
            theta_violations += out.violations.iter().filter(|v| v.condition == Condition::ThetaPositive).count();
            assert!(out.f_hat.iter().chain(out.z_hat.iter()).all(|v| v.is_finite()));
        }
    }
    assert_eq!(theta_violations, 50, "one singular Theta per period, at unit 1");
    assert!(f.p().iter().all(|v| v.is_finite()));
}
