//! The decentralized observer of Chapter 5 on the three-tank: the per-CS observers
//! (5.2)/(5.11) reproduce the lifted overall observer (5.18)/(5.21), and the lifted
//! observer's error follows the error system (5.22) of the design.

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use wncs::estimate::design::{FaultBufferModel, Gains, Residuals, ThesisCase};
use wncs::estimate::observer::{LiftedObserver, Stations};
use wncs::model::{Model, ModelSettings};
use wncs::plant::three_tank::ThreeTankParams;

const PERIODS: i64 = 50;

fn setup(residuals: Residuals) -> (Model, FaultBufferModel) {
    let model = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
    let fault = FaultBufferModel::build(&model, residuals).unwrap();
    (model, fault)
}

fn random(rng: &mut ChaCha8Rng, n: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| scale * rng.gen_range(-1.0..1.0))
}

/// Gains with a random entry in every free position of the masks and zeros elsewhere:
/// the thesis's printed sensor-fault gains of the same residual structure (Section 6.3.1/
/// 6.3.2) plus a random perturbation of every free entry, redrawn until the error system
/// (5.22) is stable so that the runs stay bounded.
fn masked_gains(fault: &FaultBufferModel, rng: &mut ChaCha8Rng) -> Gains {
    let case = match fault.residuals {
        Residuals::NonShared => ThesisCase::SensorNonShared,
        Residuals::Shared => ThesisCase::SensorShared,
    };
    let (l, v) = case.printed();
    let printed = fault.gains_from_entries(&l, &v).unwrap();
    for _ in 0..100 {
        let mut perturb = |g: &DMatrix<f64>, mask: &DMatrix<bool>| {
            g.zip_map(mask, |g, free| if free { g + 0.05 * rng.gen_range(-1.0..1.0) } else { 0.0 })
        };
        let l = printed.l.iter().zip(&fault.l_mask).map(|(g, m)| perturb(g, m)).collect();
        let v = printed.v.iter().zip(&fault.v_mask).map(|(g, m)| perturb(g, m)).collect();
        let gains = Gains { l, v };
        let every_free_entry_set = gains
            .l
            .iter()
            .chain(&gains.v)
            .zip(fault.l_mask.iter().chain(&fault.v_mask))
            .all(|(g, m)| g.iter().zip(m.iter()).all(|(&g, &free)| free == (g != 0.0)));
        if every_free_entry_set && fault.error_system(&gains).unwrap().spectral_radius() < 1.0 {
            return gains;
        }
    }
    panic!("no stable perturbation of the printed gains");
}

/// `y_r(k, j)`: the measurements of the residual rows of step `j`, from per-sample
/// measurements keyed by `(period, unit, sub-system)`.
fn residual_measurements(
    fault: &FaultBufferModel,
    meas: &HashMap<(i64, usize, usize), DVector<f64>>,
    k: i64,
    j: usize,
) -> DVector<f64> {
    DVector::from_iterator(
        fault.residual_rows[j].len(),
        fault.residual_rows[j].iter().map(|rr| {
            let e = fault.layout[j][rr.entry];
            meas[&(k - i64::from(e.previous_period), e.unit, rr.subsystem)][rr.row]
        }),
    )
}

fn max_abs(v: &DVector<f64>) -> f64 {
    v.amax()
}

/// Runs both implementations on the same random data for [`PERIODS`] periods; returns
/// `(max |difference| of x̂ and f̂ after every step, max |entry| of the lifted estimates)`.
/// With `swap`, halfway through the CSs swap to the model re-linearised at other levels
/// ([`Stations::swap_model`]) and the lifted observer starts afresh on that model from its
/// current estimates.
fn compare(residuals: Residuals, seed: u64, swap: bool) -> (f64, f64) {
    let (model, fault) = setup(residuals);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gains = masked_gains(&fault, &mut rng);
    let subs = model.plant.subsystems();
    let theta = fault.theta();
    let q = model.lifted.b[0].ncols();
    let mut meas = HashMap::new();
    for k in -1..PERIODS {
        for u in 0..theta {
            for (i, s) in subs.iter().enumerate() {
                meas.insert((k, u, i), random(&mut rng, s.m(), 1.0));
            }
        }
    }
    let x0 = random(&mut rng, fault.a[0].ncols(), 1.0);
    let f0 = random(&mut rng, fault.af[0].ncols(), 1.0);
    let y_prev: Vec<Vec<DVector<f64>>> = (0..subs.len())
        .map(|i| {
            fault.layout[0]
                .iter()
                .filter(|e| e.subsystem == i && e.previous_period)
                .map(|e| meas[&(-1, e.unit, i)].clone())
                .collect()
        })
        .collect();
    let mut lifted = LiftedObserver::new(&model, &fault, &gains, x0.clone(), f0.clone()).unwrap();
    let mut stations = Stations::new(&model, &fault, &gains, &x0, &f0, &y_prev).unwrap();
    let (mut diff, mut size) = (0.0_f64, 0.0_f64);
    for k in 0..PERIODS {
        if swap && k == PERIODS / 2 {
            let params = ThreeTankParams::default();
            let lin = params.relinearised([0.33, 0.22, 0.27]).unwrap();
            let relinearised = model.with_plant(params.plant_of(&lin).unwrap());
            let fault = FaultBufferModel::build(&relinearised, residuals).unwrap();
            assert_ne!(fault.a, setup(residuals).1.a, "the swap changes the blocks");
            let (x, f) = (lifted.state().clone(), lifted.fault().clone());
            lifted = LiftedObserver::new(&relinearised, &fault, &gains, x, f).unwrap();
            stations.swap_model(&relinearised, &fault, &gains).unwrap();
        }
        for j in 0..theta {
            let u = random(&mut rng, q, 1.0);
            lifted.step(&u, &residual_measurements(&fault, &meas, k, j));
            let y: Vec<Option<DVector<f64>>> = (0..subs.len()).map(|i| Some(meas[&(k, j, i)].clone())).collect();
            stations.step(&u, &y);
            let (xs, fs) = stations.lifted();
            diff = diff.max(max_abs(&(lifted.state() - xs))).max(max_abs(&(lifted.fault() - fs)));
            size = size.max(max_abs(lifted.state())).max(max_abs(lifted.fault()));
        }
    }
    assert_eq!(lifted.unit(), 0);
    (diff, size)
}

#[test]
fn stations_reproduce_the_lifted_observer() {
    for residuals in [Residuals::NonShared, Residuals::Shared] {
        for swap in [false, true] {
            let (diff, size) = compare(residuals, 7, swap);
            println!("{residuals:?}, swap {swap}: max |lifted - stations| = {diff:.3e}, max |estimate| = {size:.3e}");
            assert!(size > 1e-3 && size.is_finite(), "{residuals:?}: degenerate run, max |estimate| = {size}");
            assert!(diff <= 1e-12, "{residuals:?}, swap {swap}: difference {diff:e} (estimates up to {size:e})");
        }
    }
}

#[test]
fn shared_pattern_extends_the_non_shared_one() {
    let free = |residuals| {
        let (_, fault) = setup(residuals);
        fault.l_mask.iter().chain(&fault.v_mask).map(|m| m.iter().filter(|&&b| b).count()).sum::<usize>()
    };
    assert!(free(Residuals::Shared) > free(Residuals::NonShared));
}

#[test]
fn lifted_error_follows_the_design_error_system() {
    for residuals in [Residuals::NonShared, Residuals::Shared] {
        let (model, fault) = setup(residuals);
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let gains = masked_gains(&fault, &mut rng);
        let sys = fault.error_system(&gains).unwrap();
        let theta = fault.theta();
        let (q, lifted_b, g) = (model.lifted.b[0].ncols(), &model.lifted.b, &model.lifted.affine);
        // The plant in the buffer form of the design: x(k, j+1) = A x + B u + B_d d + E_f f + g,
        // f(k, j+1) = A_f f + Δf, y_r = C_r x + F_f f + v.
        let mut x = random(&mut rng, fault.a[0].ncols(), 1.0);
        let mut f = random(&mut rng, fault.af[0].ncols(), 1.0);
        let mut obs =
            LiftedObserver::new(&model, &fault, &gains, DVector::zeros(x.len()), DVector::zeros(f.len())).unwrap();
        let mut e_sys = DVector::from_iterator(x.len() + f.len(), x.iter().chain(f.iter()).copied());
        let (mut diff, mut size) = (0.0_f64, 0.0_f64);
        for _ in 0..PERIODS {
            for j in 0..theta {
                let jn = (j + 1) % theta;
                let u = random(&mut rng, q, 1.0);
                let d = random(&mut rng, fault.bd[j].ncols(), 0.1);
                let v = random(&mut rng, fault.c[j].nrows(), 0.1);
                let df = random(&mut rng, fault.af[jn].nrows(), 0.1);
                let y = &fault.c[j] * &x + &fault.ff[j] * &f + &v;
                obs.step(&u, &y);
                x = &fault.a[j] * &x + &lifted_b[j] * &u + &fault.bd[j] * &d + &fault.ef[j] * &f + &g[j];
                f = &fault.af[j] * &f + &df;
                let w = DVector::from_iterator(d.len() + v.len() + df.len(), d.iter().chain(&v).chain(&df).copied());
                e_sys = &sys.a()[j] * &e_sys + &sys.b()[j] * &w;
                let e_obs = DVector::from_iterator(
                    x.len() + f.len(),
                    (&x - obs.state()).iter().chain((&f - obs.fault()).iter()).copied(),
                );
                diff = diff.max(max_abs(&(e_obs - &e_sys)));
                size = size.max(max_abs(&e_sys));
            }
        }
        println!("{residuals:?}: max |e_observer - e_(5.22)| = {diff:.3e}, max |e| = {size:.3e}");
        assert!(size > 1e-3, "{residuals:?}: degenerate run");
        assert!(diff <= 1e-12, "{residuals:?}: error differs by {diff:e} (errors up to {size:e})");
    }
}
