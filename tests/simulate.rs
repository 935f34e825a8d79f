//! Closed-loop runs of the centralized scenarios (Section 6.2) with the fault-augmented
//! estimator: the estimated amplitudes of the sensor faults (6.1).

use std::path::Path;
use wncs::estimate::EstimatorKind;
use wncs::params::load_scenario;
use wncs::report::summary::summarise;
use wncs::sim::run::simulate;
use wncs::sim::scenario::{Estimator, Overrides, Physics};
use wncs::sim::tank::Noise;
use wncs::sim::tank::PlantKind;

fn amplitudes(file: &str, plant: PlantKind) -> Vec<(f64, f64, f64)> {
    let mut s = load_scenario(
        Path::new(file),
        Overrides { estimator: Some(EstimatorKind::KreinAugmented), ..Default::default() },
    )
    .unwrap();
    if let Physics::Tanks { kind, .. } = &mut s.physics {
        *kind = plant;
    }
    let trace = simulate(&s, |_| {});
    let summary = summarise(&s, &trace);
    assert!(summary.conditions_ok, "{file}: {:?}", summary.first_violation);
    summary.faults.iter().map(|f| (f.injected, f.estimated_amplitude.unwrap(), f.fault_free_mean.unwrap())).collect()
}

/// On the linear plant model (3.17) the estimate is within 1 % of each fault, noise-free
/// (seen: within 0.05 %), and the fault-free mean is below 0.1 mm.
#[test]
fn linear_plant_sampling_schedule_within_1_percent() {
    for (injected, estimated, free) in amplitudes("params/scenarios/centralized_sampling.yaml", PlantKind::Linear) {
        assert!((estimated - injected).abs() < 0.01 * injected.abs(), "{estimated} vs {injected}");
        assert!(free.abs() < 1e-4, "fault-free mean {free}");
    }
}

/// On the Torricelli plant, noise-free, every schedule is within 5 % (seen: 1-3.3 % high,
/// the linearisation error over the level changes the faults cause through the PI).
#[test]
fn nonlinear_plant_every_schedule_within_5_percent() {
    for file in ["sampling", "delay", "packet_loss", "random_loss"] {
        let path = format!("params/scenarios/centralized_{file}.yaml");
        for (injected, estimated, _) in amplitudes(&path, PlantKind::Nonlinear) {
            assert!((estimated - injected).abs() < 0.05 * injected.abs(), "{file}: {estimated} vs {injected}");
        }
    }
}

/// Unbounded runs (reading 8): the estimator the nodes run (augmented, continuous horizon,
/// the scenario's gamma = 300) keeps the existence conditions (4.26) at every step of a
/// 200,000-period run (80 min of plant time, 10x the thesis's), and tracks the faults of
/// (6.1) moved to the end of the run as well as in the 20,000-period run: within 5 % on
/// the Torricelli plant and within 1 % of the short run's amplitudes (seen 7.262 / 5.188 /
/// -5.011 cm after 200,000 periods, 7.205 / 5.162 / -5.050 cm after 20,000: at period 9,000
/// the slow level mode has not settled yet).
#[test]
fn a_200000_period_run_keeps_the_conditions_and_the_tracking() {
    let file = Path::new("params/scenarios/centralized_sampling.yaml");
    let mut s = load_scenario(file, Default::default()).unwrap();
    let short = summarise(&s, &simulate(&s, |_| {}));
    s.periods = 200_000;
    for f in &mut s.faults {
        f.start += 180_000;
        f.end += 180_000;
    }
    let trace = simulate(&s, |_| {});
    let long = summarise(&s, &trace);
    assert_eq!(trace.violations, 0, "first violation {:?}", trace.first_violation);
    assert!(long.conditions_ok);
    for (l, sh) in long.faults.iter().zip(&short.faults) {
        let (a, b) = (l.estimated_amplitude.unwrap(), sh.estimated_amplitude.unwrap());
        assert!((a - l.injected).abs() < 0.05 * l.injected.abs(), "{}: {a}", l.channel);
        assert!(
            (a - b).abs() < 0.01 * l.injected.abs(),
            "{}: {a} after 200,000 periods vs {b} after 20,000",
            l.channel
        );
    }
}

/// Re-linearising the MCU's model at its estimated levels (issue 3): on the Torricelli plant
/// with thesis-like noise (process 1e-4 m/sqrt(s), measurement 0.5 mm) the fault-free mean
/// of every channel is below 2 mm over seeds 1-3 (seen at most 1.31 mm; without it tank 1
/// has 2.4-3.8 mm, from the offset the old model leaves after each fault), the amplitudes
/// within 2 % (seen 0.9-1.9 %); noise-free, within 0.1 % and 0.1 mm (seen 0.04 %, 0.02 mm).
#[test]
fn relinearising_at_the_estimated_levels_removes_the_offset() {
    let run = |seed: Option<u64>, relinearise: Option<f64>| {
        let mut s = load_scenario(Path::new("params/scenarios/centralized_sampling.yaml"), Default::default()).unwrap();
        if let Some(seed) = seed {
            s.noise = Noise { seed, process_std: 1e-4, measurement_std: 5e-4 };
        }
        let Estimator::Krein(e) = &mut s.estimator else { panic!("a centralized scenario") };
        e.relinearise = relinearise;
        let trace = simulate(&s, |_| {});
        assert_eq!(trace.relinearisations.is_some(), relinearise.is_some());
        assert!(relinearise.is_none() || trace.relinearisations > Some(0));
        let summary = summarise(&s, &trace);
        assert!(summary.conditions_ok, "{:?}", summary.first_violation);
        summary.faults
    };
    for f in run(None, Some(0.005)) {
        let (amp, free) = (f.estimated_amplitude.unwrap(), f.fault_free_mean.unwrap());
        assert!(
            (amp - f.injected).abs() < 1e-3 * f.injected.abs() && free.abs() < 1e-4,
            "{}: {amp}, {free}",
            f.channel
        );
    }
    for seed in 1..=3 {
        for f in run(Some(seed), Some(0.005)) {
            let (amp, free) = (f.estimated_amplitude.unwrap(), f.fault_free_mean.unwrap());
            assert!((amp - f.injected).abs() < 0.02 * f.injected.abs(), "seed {seed} {}: {amp}", f.channel);
            assert!(free.abs() < 2e-3, "seed {seed} {}: fault-free mean {free}", f.channel);
        }
        let tank1 = &run(Some(seed), None)[0];
        assert!(tank1.fault_free_mean.unwrap() > 2e-3, "seed {seed}: without it {:?}", tank1.fault_free_mean);
    }
}

/// The six-tank chain (params/scenarios/tank_chain.yaml) runs the same closed loop: six
/// tanks, pumps on tanks 1 and 6 holding their set points, the augmented estimator on the
/// chain's lifted model. The sensor faults on tank 1 (pumped) and tank 4 (between) are
/// estimated within 10 % (seen: 7.3 % high and 1.3 % high; the levels settle away from the
/// linearisation point x*, which the chain's levels all start at and only the pumped tanks
/// keep), and the estimates of the tanks without a fault stay below 3 mm.
#[test]
fn the_tank_chain_runs_the_closed_loop() {
    let s = load_scenario(Path::new("params/scenarios/tank_chain.yaml"), Default::default()).unwrap();
    let trace = simulate(&s, |_| {});
    assert!(trace.rows().all(|r| r.levels.len() == 6 && r.flows.len() == 2));
    let summary = summarise(&s, &trace);
    assert!(summary.conditions_ok, "{:?}", summary.first_violation);
    for f in &summary.faults {
        let estimated = f.estimated_amplitude.unwrap();
        assert!(
            (estimated - f.injected).abs() < 0.1 * f.injected.abs(),
            "{}: {estimated} vs {}",
            f.channel,
            f.injected
        );
    }
    // Just before the first fault: the pumped tanks at their set points, every estimate small.
    let rows: Vec<_> = trace.rows().collect();
    let before = &rows[rows.iter().rposition(|r| r.k == 2999).unwrap()];
    let x = &before.levels;
    assert!(
        (x[0] - s.tanks().unwrap().setpoints[0]).abs() < 1e-3 && (x[5] - s.tanks().unwrap().setpoints[1]).abs() < 1e-3,
        "{x:?}"
    );
    assert!(before.f_hat.iter().all(|f| f.abs() < 3e-3), "{:?}", before.f_hat);
}

/// What the chain cannot do, or a scenario gets wrong about it, is refused naming the field.
#[test]
fn chain_scenarios_are_checked_against_the_chain() {
    let dir = std::env::temp_dir().join(format!("wncs-chain-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plant = std::fs::canonicalize("params/plants/tank_chain.yaml").unwrap();
    let case = |extra: &str, estimator: &str| {
        let file = dir.join("s.yaml");
        let text = format!(
            "scenario:\n  plant: {}\n  periods: 10\n  estimator: krein\n  krein: {{gamma: 1.0{estimator}}}\n{extra}",
            plant.display()
        );
        std::fs::write(&file, text).unwrap();
        load_scenario(&file, Default::default()).map(|_| ()).unwrap_err()
    };
    let e = case("  initial_levels: [0.3, 0.2, 0.25]\n", "");
    assert_eq!(e.field, "scenario.initial_levels");
    assert!(e.message.contains("needs 6 levels"), "{e}");
    let e = case("  faults: [{channel: tank3.actuator, value: 1.0e-5, start_period: 1, end_period: 2}]\n", "");
    assert_eq!(e.field, "scenario.faults[0].channel");
    assert!(e.message.contains("tank1|tank6"), "{e}");
    let e = case("", ", relinearise: 0.005");
    assert_eq!(e.field, "scenario.krein.relinearise");
    std::fs::remove_dir_all(&dir).unwrap();
}
