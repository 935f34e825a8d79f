//! Closed-loop runs of the decentralized scenarios (Section 6.3): one control station per
//! tank with its own observer (5.2)/(5.11), on the sensor fault of (6.9).

use std::path::Path;
use wncs::params::load_scenario;
use wncs::report::summary::{summarise, Summary};
use wncs::sim::run::simulate;
use wncs::sim::scenario::{Estimator, Overrides, Physics};
use wncs::sim::tank::PlantKind;
use wncs::sim::trace::Trace;

fn run(file: &str, plant: PlantKind, printed_gains: bool) -> (Trace, Summary) {
    run_with(file, plant, printed_gains, None)
}

/// [`run`] with the stations re-linearising at `relinearise` (m).
fn run_with(file: &str, plant: PlantKind, printed_gains: bool, relinearise: Option<f64>) -> (Trace, Summary) {
    let overrides = Overrides { printed_gains, ..Default::default() };
    let mut s = load_scenario(Path::new(file), overrides).unwrap();
    if let Physics::Tanks { kind, .. } = &mut s.physics {
        *kind = plant;
    }
    if let Estimator::Observer(o) = &mut s.estimator {
        o.relinearise = relinearise;
    }
    let trace = simulate(&s, |_| {});
    let summary = summarise(&s, &trace);
    (trace, summary)
}

/// A closed loop of 3000 periods on a chain of `tanks` tanks with sensor faults (nonlinear
/// plant, shared residuals): the design section's `method` lines and the scenario's lines
/// after its `periods`, in a scenario file of a fresh directory.
fn run_chain(tanks: usize, method: &str, scenario: &str) -> (Trace, Summary) {
    let dir = tempfile::tempdir().unwrap();
    let plant = format!("plant:\n  kind: tank_chain\n  tanks: {tanks}\n  faults:\n    sensor: {{gain: 2.5}}\n");
    std::fs::write(dir.path().join("plant.yaml"), plant).unwrap();
    let text = format!(
        "design:\n  plant: plant.yaml\n  residuals: shared\n  {method}\n\
         scenario:\n  plant: plant.yaml\n  periods: 3000\n  {scenario}\n"
    );
    std::fs::write(dir.path().join("scenario.yaml"), text).unwrap();
    run(dir.path().join("scenario.yaml").to_str().unwrap(), PlantKind::Nonlinear, false)
}

/// The thesis's printed gains (Section 6.3.2), linear plant: at the onset of the 7 cm
/// fault of sensor 1 (period 8969) the first update of CS 1's estimate jumps by 85 % of it
/// (the thesis's Fig. 6.15: 5.93 of 7 cm, 84.7 %; seen 5.950 cm), and the rest closes only
/// with the slow mode (the printed gains leave the error monodromy at rho = 0.99994:
/// 92 % by the end of the window, seen 6.46 cm). The summary reports the printed gains'
/// exact l2 gain far above the claimed 3.18 and `conditions_ok` false.
#[test]
fn printed_gains_jump_like_the_thesis() {
    let (trace, summary) = run("params/scenarios/decentralized_sensor_shared.yaml", PlantKind::Linear, true);
    let c = trace.channels.iter().position(|c| c == "tank1.sensor").unwrap();
    let rows: Vec<_> = trace.rows().collect();
    let onset = rows.iter().position(|r| r.k == 8969).unwrap();
    let jump = rows[onset].f_hat[c] - rows[onset - 1].f_hat[c];
    assert!((jump / 0.07 - 0.85).abs() < 0.01, "first-update jump {jump}");
    let f = &summary.faults[0];
    let estimated = f.estimated_amplitude.unwrap();
    assert!(estimated > 0.85 * 0.07 && estimated < 0.95 * 0.07, "estimated {estimated}");
    let o = summary.observer.as_ref().unwrap();
    assert_eq!(o.method, "printed");
    assert!(o.spectral_radius < 1.0 && o.spectral_radius > 0.9999, "rho {}", o.spectral_radius);
    assert!(o.l2_gain.unwrap() > 100.0 * summary.gamma, "l2 gain {:?} vs claimed {}", o.l2_gain, summary.gamma);
    assert!(!summary.conditions_ok);
}

/// Our design (reading 9), non-shared residuals, linear plant: the estimate is within
/// 1 % of the fault (seen 0.06999 m) and the fault-free mean below 0.1 mm; the design's
/// exact l2 gain is within its certified gamma.
#[test]
fn design_tracks_the_sensor_fault() {
    let (_, summary) = run("params/scenarios/decentralized_sensor_nonshared.yaml", PlantKind::Linear, false);
    let f = &summary.faults[0];
    let estimated = f.estimated_amplitude.unwrap();
    assert!((estimated - 0.07).abs() < 0.01 * 0.07, "estimated {estimated}");
    assert!(f.fault_free_mean.unwrap().abs() < 1e-4, "fault-free mean {:?}", f.fault_free_mean);
    let o = summary.observer.as_ref().unwrap();
    assert_eq!(o.method, "reformulated");
    assert!(o.l2_gain.unwrap() <= summary.gamma, "l2 gain {:?} vs gamma {}", o.l2_gain, summary.gamma);
    assert!(summary.conditions_ok);
}

/// Pump fault (6.12), `f_a1 = -0.2 u1max` in periods 8969-13470, Torricelli plant, both
/// residual structures: the bar is the fault's sign and half its size by the end of
/// the window. Our design (gamma 25.9, rho 0.754) reaches 99.0 % (seen -2.4586e-5 of
/// -2.4834e-5 m^3/s) and settles within 5 % in 2.1 s; the printed gains (rho 0.995) reach
/// 98.9 % and settle in 12-13 s.
#[test]
fn both_gains_follow_the_pump_fault() {
    for file in [
        "params/scenarios/decentralized_actuator_nonshared.yaml",
        "params/scenarios/decentralized_actuator_shared.yaml",
    ] {
        for printed in [false, true] {
            let (_, summary) = run(file, PlantKind::Nonlinear, printed);
            let f = &summary.faults[0];
            let (ratio, settling) = (f.estimated_amplitude.unwrap() / f.injected, f.settling_time_s);
            eprintln!("{file}, printed {printed}: {ratio:.4} of the fault, settling {settling:?} s");
            assert!(ratio > 0.95 && ratio < 1.05, "{file}, printed {printed}: {ratio}");
            let o = summary.observer.as_ref().unwrap();
            if printed {
                assert!(settling.unwrap() > 5.0 && o.spectral_radius > 0.99, "{file}: {settling:?}, {o:?}");
            } else {
                assert!(settling.unwrap() < 5.0 && o.spectral_radius < 0.8, "{file}: {settling:?}, {o:?}");
                assert!(summary.conditions_ok, "{file}: {o:?}");
            }
        }
    }
}

/// Our design on the Torricelli plant, noise-free: with one model the sensor-fault estimate
/// ends 8 % high (the linearisation error of the 7 cm level change the PI makes, seen
/// 7.575 cm); with every station re-linearising at its estimated levels (`relinearise:
/// 5 mm`) it ends within 0.1 % (seen 7.0018 cm) with a fault-free mean under 0.1 mm (seen
/// 0.026 mm), and the pump fault within 0.1 % (seen 99.992 %).
#[test]
fn relinearising_stations_remove_the_linearisation_error() {
    let sensor = "params/scenarios/decentralized_sensor_nonshared.yaml";
    let (_, one_model) = run_with(sensor, PlantKind::Nonlinear, false, None);
    let f = &one_model.faults[0];
    assert!(f.estimated_amplitude.unwrap() > 1.05 * 0.07, "one model: {:?}", f.estimated_amplitude);
    let (_, summary) = run_with(sensor, PlantKind::Nonlinear, false, Some(0.005));
    let f = &summary.faults[0];
    let estimated = f.estimated_amplitude.unwrap();
    assert!((estimated - 0.07).abs() < 1e-3 * 0.07, "re-linearised: {estimated}");
    assert!(f.fault_free_mean.unwrap().abs() < 1e-4, "fault-free mean {:?}", f.fault_free_mean);
    assert!(summary.relinearisations.is_some_and(|n| n > 10), "{:?}", summary.relinearisations);
    assert_eq!(summary.relinearise, Some(0.005));
    let pump = "params/scenarios/decentralized_actuator_nonshared.yaml";
    let (_, summary) = run_with(pump, PlantKind::Nonlinear, false, Some(0.005));
    let f = &summary.faults[0];
    let ratio = f.estimated_amplitude.unwrap() / f.injected;
    assert!((ratio - 1.0).abs() < 1e-3, "pump: {ratio}");
}

/// The decentralized suite on a three-tank chain (`kind: tank_chain`, tanks 1-2-3 in a row,
/// pumps at both ends, shared residuals, the design's gains at a fixed γ = 1e4): one station
/// per tank, a PI loop on each pumped tank, and the fault of the middle tank's sensor (the
/// one without a pump) estimated within 1 % (seen 5.002 of 5 cm), the other stations'
/// estimates below 1 mm.
#[test]
fn stations_run_on_a_tank_chain() {
    let (trace, summary) = run_chain(
        3,
        "method: reformulated\n  gamma: 10000.0",
        "warmup_s: 5\n  estimator: observer\n  faults:\n    - {channel: tank2.sensor, value: 0.05, start_period: 1000, end_period: 2500}",
    );
    assert_eq!(trace.channels, ["tank1.sensor", "tank2.sensor", "tank3.sensor"]);
    let rows: Vec<_> = trace.rows().collect();
    assert!(rows.iter().all(|r| r.flows.len() == 2 && r.flows.iter().all(|&u| u > 0.0)));
    let f = &summary.faults[0];
    let estimated = f.estimated_amplitude.unwrap();
    assert!((estimated - 0.05).abs() < 5e-4, "{estimated}");
    let during = &rows[rows.iter().rposition(|r| r.k == 2400).unwrap()].f_hat;
    assert!(during[0].abs() < 1e-3 && during[2].abs() < 1e-3, "{during:?}");
}

/// The structured design (`method: structured`, block-diagonal `P(j)`, γ minimised) on a
/// chain of six tanks closes the loop: the shared-residual stations estimate the fault of
/// tank 3's sensor (no pump) within 1 % by the end of its window, and the summary reports
/// the design as structured with its exact l2 gain at most its γ. (The shipped N = 24
/// scenario, params/scenarios/tank_chain_decentralized.yaml, estimated 5.0036 of 5 cm.)
#[test]
fn structured_design_runs_on_a_six_tank_chain() {
    let (_, summary) = run_chain(
        6,
        "method: structured",
        "warmup_s: 10\n  estimator: observer\n  faults:\n    - {channel: tank3.sensor, value: 0.05, start_period: 1000, end_period: 2500}",
    );
    let estimated = summary.faults[0].estimated_amplitude.unwrap();
    assert!((estimated - 0.05).abs() < 5e-4, "{estimated}");
    let observer = summary.observer.as_ref().unwrap();
    assert_eq!(observer.method, "structured");
    let l2 = observer.l2_gain.unwrap();
    assert!(l2 <= summary.gamma, "l2 gain {l2}, gamma {}", summary.gamma);
}
