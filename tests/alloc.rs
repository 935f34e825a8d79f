//! Allocation-free hot paths (issue 8): once built, the estimators' per-step updates run in
//! the storage they allocated at construction. A counting global allocator (per thread, so
//! the test harness's other threads do not count) shows zero allocations per step.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use nalgebra::{DMatrix, DVector};
use wncs::estimate::design::{FaultBufferModel, Residuals, ThesisCase};
use wncs::estimate::krein::{algorithm1_model, Horizon, KreinFilter, KreinModel, KreinSettings};
use wncs::estimate::krein_augmented::{augmented_model, FaultModel};
use wncs::estimate::observer::{Broadcast, StationObserver};
use wncs::model::{Model, ModelSettings};
use wncs::plant::three_tank::ThreeTankParams;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: forwards to the system allocator; the thread-local counter is const-initialised
// and has no destructor, so touching it never allocates or re-enters the allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        System.alloc(layout)
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        System.dealloc(ptr, layout)
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static COUNTING: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.with(Cell::get);
    f();
    ALLOCATIONS.with(Cell::get) - before
}

fn filter(model: KreinModel, gamma: f64, horizon: Horizon) -> KreinFilter {
    let n = model.steps[0].a.nrows();
    KreinFilter::new(model, KreinSettings { gamma, pi0: DMatrix::identity(n, n), z0: DVector::zeros(n), horizon })
}

/// Measurements of one period with every row delivered except row 0 in every third period
/// (a lost packet: the masked form of reading 6) and a non-finite value now and then.
fn measurements(model: &KreinModel, period: usize) -> Vec<Vec<Option<f64>>> {
    model
        .steps
        .iter()
        .enumerate()
        .map(|(j, s)| {
            (0..s.h.nrows())
                .map(|r| match (period % 3, period % 7, r) {
                    (0, _, 0) => None,
                    (_, 5, 1) if j == 2 => Some(f64::NAN),
                    _ => Some(1e-3 * ((period * 7 + j * 3 + r) % 11) as f64),
                })
                .collect()
        })
        .collect()
}

#[test]
fn krein_steps_allocate_nothing() {
    let m = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
    for (name, model, gamma) in [
        ("algorithm 1", algorithm1_model(&m.integrated), 1.5),
        ("augmented", augmented_model(&m.integrated, FaultModel::default()), 300.0),
    ] {
        for horizon in [Horizon::Continuous, Horizon::ResetPerPeriod] {
            let mut f = filter(model.clone(), gamma, horizon);
            let data: Vec<_> = (0..30).map(|k| measurements(&model, k)).collect();
            let u = DVector::from_element(2, 1e-6);
            let mut checksum = 0.0;
            let n = allocations(|| {
                for period in &data {
                    for y in period {
                        let out = f.step(y, &u);
                        assert!(out.violations.is_empty(), "{name}: {:?}", out.violations);
                        checksum += out.f_hat.sum();
                    }
                }
            });
            assert!(checksum.is_finite());
            assert_eq!(n, 0, "{name}, {horizon:?}: {n} allocations in {} steps", 30 * model.steps.len());
        }
    }
}

/// The per-CS observer (5.2)/(5.11): measuring (5.3) and the update allocate nothing; only
/// the broadcasts (the messages to the other CSs) are built outside the counted region.
#[test]
fn station_observer_steps_allocate_nothing() {
    let model = Model::build(ThreeTankParams::default().plant().unwrap(), &ModelSettings::default()).unwrap();
    let subs = model.plant.subsystems();
    for (residuals, case) in
        [(Residuals::Shared, ThesisCase::SensorShared), (Residuals::NonShared, ThesisCase::SensorNonShared)]
    {
        let fault = FaultBufferModel::build(&model, residuals).unwrap();
        let (l, v) = case.printed();
        let gains = fault.gains_from_entries(&l, &v).unwrap();
        let (x0, f0) = (DVector::zeros(fault.a[0].ncols()), DVector::zeros(fault.af[0].ncols()));
        let mut stations: Vec<StationObserver> = (0..subs.len())
            .map(|i| {
                let y_prev: Vec<DVector<f64>> = fault.layout[0]
                    .iter()
                    .filter(|e| e.subsystem == i && e.previous_period)
                    .map(|_| DVector::zeros(subs[i].m()))
                    .collect();
                StationObserver::new(&model, &fault, &gains, i, &x0, &f0, &y_prev).unwrap()
            })
            .collect();
        let u = DVector::from_element(model.lifted.b[0].ncols(), 1e-6);
        let mut counted = 0;
        for k in 0..20 {
            for j in 0..fault.theta() {
                let ys: Vec<DVector<f64>> =
                    subs.iter().map(|s| DVector::from_element(s.m(), 1e-3 * (k + j) as f64)).collect();
                counted += allocations(|| {
                    for (i, cs) in stations.iter_mut().enumerate() {
                        if cs.samples_now() {
                            // Every fifth sample of a CS lost: the zero residual of a loss.
                            cs.measure(((k + i) % 5 != 0).then_some(&ys[i]));
                        }
                    }
                });
                let sent: Vec<Vec<Broadcast>> = stations.iter().map(StationObserver::broadcast).collect();
                let received: Vec<Vec<Broadcast>> = (0..stations.len())
                    .map(|i| {
                        sent.iter().enumerate().filter(|&(l, _)| l != i).flat_map(|(_, b)| b.iter().cloned()).collect()
                    })
                    .collect();
                counted += allocations(|| {
                    for (cs, r) in stations.iter_mut().zip(&received) {
                        cs.step(&u, r);
                    }
                });
            }
        }
        assert!(stations.iter().all(|cs| cs.latest().1.iter().all(|f| f.is_finite())));
        assert_eq!(counted, 0, "{residuals:?}: allocations in 20 periods of measure + step");
    }
}
