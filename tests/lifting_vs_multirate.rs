//! The lifted model (3.12) against the simulator's plant, a direct multirate simulation.
//!
//! The reference is `wncs::sim::lti::LtiPlant`, what `wncs simulate` and the `subsystem`
//! nodes run for a `coupled_lti` plant: each sub-system advances exactly over every TDMA
//! slot by its own `e^{A_ii T_slot}` with its input, disturbance and fault held since its
//! last sample and every neighbour held at that neighbour's last sample (the assumption of
//! (3.8)), without any of the lifting's index bookkeeping or coupling-segment integrals.
//! Over 1000 periods the lifted samples must agree to 1e-12 relative to the largest state.

mod common;

use common::{random_plant, TestRng};
use nalgebra::DVector;
use proptest::prelude::*;
use wncs::model::{Model, ModelSettings};
use wncs::plant::three_tank::ThreeTankParams;
use wncs::plant::CoupledPlant;
use wncs::sim::lti::{LtiPlant, SlotInputs};

/// Runs both simulations for `periods` periods and returns the worst relative error.
fn worst_error(plant: CoupledPlant, periods: usize, seed: u64) -> f64 {
    let model = Model::build(plant, &ModelSettings::default()).unwrap();
    let (plant, sched, lifted) = (&model.plant, &model.schedule, &model.lifted);
    let subs = plant.subsystems();
    let n_sub = subs.len();
    let h = sched.h;
    let theta = sched.theta();
    let l: Vec<usize> = sched.subsystems.iter().map(|s| s.l).collect();
    let mut rng = TestRng::new(seed ^ 0x9e37_79b9_7f4a_7c15);

    // Per-sample signals: u_i, d_i chosen at each sample of i; f per period.
    let total = (periods + 1) * h; // base ticks from t = -h
    let mut u_at: Vec<Vec<DVector<f64>>> = vec![Vec::new(); n_sub];
    let mut d_at: Vec<Vec<DVector<f64>>> = vec![Vec::new(); n_sub];
    for i in 0..n_sub {
        for _ in 0..total / l[i] + 1 {
            u_at[i].push(rng.vector(subs[i].q(), 1.0));
            d_at[i].push(rng.vector(subs[i].p(), 1.0));
        }
    }
    let f_per_period: Vec<Vec<DVector<f64>>> =
        (0..=periods).map(|_| subs.iter().map(|s| rng.vector(s.s(), 1.0)).collect()).collect();

    // Reference: the simulator's plant (sim::lti), exact per slot, from t = -h (slot 0).
    let base = sched.slots_per_base;
    let cycle: Vec<usize> = l.iter().map(|&li| li * base).collect();
    let x0: Vec<DVector<f64>> = subs.iter().map(|s| rng.vector(s.n(), 1.0)).collect();
    let mut sim = LtiPlant::new(&model, &x0);
    let mut samples: Vec<Vec<DVector<f64>>> = vec![Vec::new(); n_sub]; // samples[i][k] at tick k*l_i
    for slot in 0..=total * base {
        for i in 0..n_sub {
            if slot % cycle[i] == 0 {
                samples[i].push(sim.subsystems()[i].x.clone());
            }
        }
        if slot == total * base {
            break;
        }
        let u: Vec<DVector<f64>> = (0..n_sub).map(|i| u_at[i][slot / cycle[i]].clone()).collect();
        let d: Vec<DVector<f64>> = (0..n_sub).map(|i| d_at[i][slot / cycle[i]].clone()).collect();
        let f = &f_per_period[slot / (h * base)];
        sim.sample(slot as u64, f);
        sim.step(SlotInputs { u: &u, d: &d, f });
    }

    // Lifted model from the buffer of unit 0 of period 0 (tick h).
    let layout0 = &lifted.layout[0];
    let sample_of = |i: usize, tick: usize| &samples[i][tick / l[i]];
    let tick_of = |e: &wncs::periodic::lifting::BufferEntry, k: usize| {
        (k + if e.previous_period { 0 } else { 1 }) * h + sched.units[e.unit].offset_base
    };
    let mut xl = DVector::from_iterator(
        lifted.n(),
        layout0.iter().flat_map(|e| sample_of(e.subsystem, tick_of(e, 0)).iter().copied().collect::<Vec<_>>()),
    );
    let scale = samples.iter().flatten().map(|v| v.amax()).fold(1.0, f64::max);
    let mut worst: f64 = 0.0;
    let u_off = plant.offsets(|s| s.q());
    for k in 0..periods {
        for j in 0..theta {
            let t_unit = (k + 1) * h + sched.units[j].offset_base;
            // u(k, j): each sub-system's input since its last sample.
            let mut u = DVector::zeros(u_off[n_sub]);
            for i in 0..n_sub {
                u.rows_mut(u_off[i], subs[i].q()).copy_from(&u_at[i][t_unit / l[i]]);
            }
            let layout = &lifted.layout[j];
            let d = DVector::from_iterator(
                lifted.bd[j].ncols(),
                layout.iter().flat_map(|e| {
                    d_at[e.subsystem][tick_of(e, k) / l[e.subsystem]].iter().copied().collect::<Vec<_>>()
                }),
            );
            let f = DVector::from_iterator(
                lifted.ef[j].ncols(),
                f_per_period[k + 1].iter().flat_map(|v| v.iter().copied().collect::<Vec<_>>()),
            );
            xl = &lifted.a[j] * &xl + &lifted.b[j] * &u + &lifted.bd[j] * &d + &lifted.ef[j] * &f + &lifted.affine[j];
            let (k_next, j_next) = if j + 1 == theta { (k + 1, 0) } else { (k, j + 1) };
            let mut off = 0;
            for e in &lifted.layout[j_next] {
                let want = sample_of(e.subsystem, tick_of(e, k_next));
                let got = xl.rows(off, want.len());
                worst = worst.max((got - want).amax() / scale);
                off += want.len();
            }
        }
    }
    worst
}

#[test]
fn three_tank_lifted_equals_multirate_simulation() {
    let plant = ThreeTankParams::default().plant().unwrap();
    let err = worst_error(plant, 1000, 7);
    assert!(err < 1e-12, "relative error {err:e}");
}

#[test]
fn diss_example_1_rates_lifted_equals_multirate_simulation() {
    let err = worst_error(random_plant(&[2, 3, 6], 11), 1000, 3);
    assert!(err < 1e-12, "relative error {err:e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    #[test]
    fn random_plants_lifted_equal_multirate_simulation(
        rates in prop::collection::vec(prop::sample::select(vec![1usize, 2, 3, 4, 6]), 2..=5),
        seed in any::<u64>(),
    ) {
        let err = worst_error(random_plant(&rates, seed), 1000, seed);
        prop_assert!(err < 1e-12, "rates {:?}: relative error {:e}", rates, err);
    }
}
