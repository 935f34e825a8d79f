//! Speed of the centralized estimators and of the closed-loop simulation.
//!
//! `cargo bench --bench estimators`; figures in BENCHMARKS.md.

use criterion::{criterion_group, criterion_main, Criterion};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;
use std::path::Path;
use wncs::estimate::krein::{algorithm1_model, Horizon, KreinFilter, KreinModel, KreinSettings};
use wncs::estimate::krein_augmented::{augmented_model, FaultModel};
use wncs::model::{Model, ModelSettings};
use wncs::params::load_scenario;
use wncs::plant::three_tank::ThreeTankParams;
use wncs::sim::run::simulate;

fn filter(model: KreinModel, gamma: f64) -> KreinFilter {
    let n = model.steps[0].a.nrows();
    let settings =
        KreinSettings { gamma, pi0: DMatrix::identity(n, n), z0: DVector::zeros(n), horizon: Horizon::Continuous };
    KreinFilter::new(model, settings)
}

/// One period (theta = 4 steps) of each estimator on the three-tank with the sampling
/// scheduler, reported per step.
fn steps(c: &mut Criterion) {
    let m = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
    for (name, model, gamma) in [
        ("algorithm1_step_11_states", algorithm1_model(&m.integrated), 1.0),
        ("augmented_step_14_states", augmented_model(&m.integrated, FaultModel::default()), 300.0),
    ] {
        let ys: Vec<Vec<Option<f64>>> = model.steps.iter().map(|s| vec![Some(0.001); s.h.nrows()]).collect();
        let u = DVector::zeros(2);
        let mut f = filter(model, gamma);
        let mut j = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                let y = &ys[j];
                j = (j + 1) % ys.len();
                f.step(black_box(y), &u).f_hat[0]
            })
        });
    }
}

/// The full 20,000-period closed loop of `centralized_sampling.yaml` (80,000 estimator
/// steps, 480,000 slots of tank physics).
fn closed_loop(c: &mut Criterion) {
    let s = load_scenario(Path::new("params/scenarios/centralized_sampling.yaml"), Default::default()).unwrap();
    let mut g = c.benchmark_group("simulation");
    g.sample_size(10);
    g.bench_function("three_tank_20000_periods", |b| b.iter(|| simulate(black_box(&s), |_| {})));
    g.finish();
}

criterion_group!(benches, steps, closed_loop);
criterion_main!(benches);
