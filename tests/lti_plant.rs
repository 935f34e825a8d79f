//! `wncs simulate` on a `coupled_lti` plant against the lifted model (3.10)-(3.16): two
//! independent computations of the same sampled outputs.
//!
//! The simulator advances every sub-system exactly over each TDMA slot with its neighbours
//! held at their last samples ([`wncs::sim::lti`]); the lifted model propagates
//! `x(k, j+1) = A(j) x(k, j) + B(j) u(k, j) + c(j)` with the inputs the run's controllers
//! put in force (the trace's `u` columns). With noise and faults off, the outputs
//! `C_i x_i` the trace records at every unit for the sub-systems sampled there must equal
//! the lifted state's samples to 1e-12 relative, over 1000 periods.

mod common;

use common::{plant_yaml, random_plant, TestRng};
use nalgebra::DVector;
use proptest::prelude::*;
use std::path::Path;
use wncs::params::load_scenario;
use wncs::periodic::lifting::entry_offsets;
use wncs::sim::run::simulate;
use wncs::sim::scenario::{Overrides, Scenario};
use wncs::sim::tank::Noise;

/// The scenario of `file` for `periods`, noise and faults off.
fn quiet(file: &Path, periods: u64) -> Scenario {
    let mut s = load_scenario(file, Overrides::default()).unwrap();
    s.periods = periods;
    s.noise = Noise { seed: 0, process_std: 0.0, measurement_std: 0.0 };
    s.faults.clear();
    s
}

/// The worst error of the simulated outputs against the lifted model's, relative to the
/// largest output.
fn worst_error(s: &Scenario) -> f64 {
    let trace = simulate(s, |_| {});
    let (plant, sched, lifted) = (&s.model.plant, &s.model.schedule, &s.model.lifted);
    let n = |i: usize| plant.subsystems()[i].n();
    let rows = plant.offsets(|x| x.m());
    // x(0, 0): every sample at the initial state (those of the previous period included).
    let mut x = DVector::from_iterator(
        lifted.n(),
        lifted.layout[0].iter().flat_map(|e| s.initial_states[e.subsystem].iter().copied().collect::<Vec<_>>()),
    );
    let mut worst: f64 = 0.0;
    let mut scale: f64 = 1e-300;
    for row in trace.rows() {
        let j = row.j;
        let (offsets, _) = entry_offsets(&lifted.layout[j], n);
        for &i in &sched.units[j].subsystems_updated {
            let e = lifted.layout[j].iter().position(|e| e.subsystem == i && e.unit == j && !e.previous_period);
            let at = offsets[e.expect("a sub-system sampled at unit j is in the buffer of j")];
            let predicted = &plant.subsystems()[i].c * x.rows(at, n(i));
            for (r, want) in predicted.iter().enumerate() {
                let got = row.levels[rows[i] + r];
                worst = worst.max((got - want).abs());
                scale = scale.max(want.abs());
            }
        }
        let u = DVector::from_column_slice(&row.flows);
        x = &lifted.a[j] * &x + &lifted.b[j] * &u + &lifted.affine[j];
    }
    assert_eq!(trace.len() as u64, s.periods * sched.theta() as u64);
    worst / scale
}

/// Example 1 (rates 2, 3, 6) in closed loop: the PI on s1, a step profile on s2.
#[test]
fn example_1_simulated_outputs_equal_the_lifted_model() {
    let s = quiet(Path::new("params/scenarios/example_1_centralized.yaml"), 1000);
    let err = worst_error(&s);
    assert!(err < 1e-12, "relative error {err:e}");
}

/// A scenario of `plant` driving every input open loop by random steps.
fn random_scenario(dir: &Path, rates: &[usize], seed: u64) -> Scenario {
    let plant = random_plant(rates, seed);
    std::fs::write(dir.join("plant.yaml"), plant_yaml(&plant)).unwrap();
    let mut rng = TestRng::new(seed ^ 0x5eed);
    let mut inputs = String::new();
    for sub in plant.subsystems() {
        for input in 0..sub.q() {
            let steps: Vec<String> =
                [0, 200, 450, 800].iter().map(|k| format!("{{from_period: {k}, value: {:?}}}", rng.next())).collect();
            inputs += &format!("    - {{subsystem: {}, input: {input}, steps: [{}]}}\n", sub.name, steps.join(", "));
        }
    }
    let state: Vec<String> = plant
        .subsystems()
        .iter()
        .map(|sub| {
            format!(
                "{}: [{}]",
                sub.name,
                (0..sub.n()).map(|_| format!("{:?}", rng.next())).collect::<Vec<_>>().join(", ")
            )
        })
        .collect();
    let scenario = format!(
        "scenario:\n  plant: plant.yaml\n  periods: 1000\n  initial_state: {{{}}}\n  inputs:{}\n  estimator: krein\n  krein: {{gamma: 1000.0}}\n",
        state.join(", "),
        if inputs.is_empty() { " []".to_string() } else { format!("\n{inputs}") }
    );
    let file = dir.join("scenario.yaml");
    std::fs::write(&file, scenario).unwrap();
    quiet(&file, 1000)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 16, .. ProptestConfig::default() })]
    /// Random stable coupled plants, N = 2..5 sub-systems at rates from {1, 2, 3, 4, 6},
    /// their inputs stepped at random.
    #[test]
    fn random_plants_simulated_outputs_equal_the_lifted_model(
        rates in prop::collection::vec(prop::sample::select(vec![1usize, 2, 3, 4, 6]), 2..=5),
        seed in any::<u64>(),
    ) {
        let dir = tempfile::tempdir().unwrap();
        let err = worst_error(&random_scenario(dir.path(), &rates, seed));
        prop_assert!(err < 1e-12, "rates {:?}: relative error {:e}", rates, err);
    }
}

/// `wncs simulate` of `scenario` into a fresh directory: its summary.json.
fn simulate_summary(scenario: &str) -> serde_json::Value {
    let out = tempfile::tempdir().unwrap();
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_wncs"))
        .args(["simulate", "--scenario", scenario, "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_slice(&std::fs::read(out.path().join("summary.json")).unwrap()).unwrap()
}

/// Each fault of the run estimated within 5 % of its amplitude over the last quarter of its
/// window, and the fault-free mean of every channel below 5 % of the smallest fault.
fn assert_estimated(summary: &serde_json::Value) {
    let faults = summary["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 2, "{summary}");
    let smallest = faults.iter().map(|f| f["injected"].as_f64().unwrap().abs()).fold(f64::MAX, f64::min);
    for f in faults {
        let (injected, estimated) = (f["injected"].as_f64().unwrap(), f["estimated_amplitude"].as_f64().unwrap());
        assert!((estimated - injected).abs() < 0.05 * injected.abs(), "{}: {estimated} for {injected}", f["channel"]);
        let free = f["fault_free_mean"].as_f64().unwrap();
        assert!(free.abs() < 0.05 * smallest, "{}: fault-free mean {free}", f["channel"]);
    }
    assert_eq!(summary["plant_model"], "coupled_lti");
    assert_eq!(summary["conditions_ok"], true, "{summary}");
}

#[test]
fn example_1_centralized_estimates_both_faults() {
    let s = simulate_summary("params/scenarios/example_1_centralized.yaml");
    assert_eq!(s["estimator"], "krein_augmented");
    assert_estimated(&s);
}

/// The designed observer (shared residuals) is verified: its exact l2 gain is at most the
/// design's γ, and the error system's monodromy has spectral radius below 1.
#[test]
fn example_1_decentralized_design_is_verified_and_estimates_both_faults() {
    let s = simulate_summary("params/scenarios/example_1_decentralized.yaml");
    assert_eq!(s["estimator"], "observer");
    let (gamma, l2) = (s["gamma"].as_f64().unwrap(), s["observer"]["l2_gain"].as_f64().unwrap());
    assert!(l2 <= gamma, "l2 gain {l2} > gamma {gamma}");
    assert!(s["observer"]["spectral_radius"].as_f64().unwrap() < 1.0, "{}", s["observer"]);
    assert_estimated(&s);
}
