//! A lockstep run over DDS reproduces `wncs simulate` at every estimator step: the nodes
//! run the library's components and wait for their exact inputs, so the estimates, the
//! commands and the summary are bit for bit those of the in-process co-simulation.

mod common;

use common::{data, read_trace, Netns};
use std::path::{Path, PathBuf};
use std::time::Duration;
use wncs::params::load_scenario;
use wncs::sim::run::simulate;

/// Runs `launch` (with `extra` arguments) and checks it against the in-process run of
/// `scenario`: every estimate, injected fault and flow, and the summary's figures. Returns
/// the in-process trace.
fn lockstep_equals_simulate(launch: &str, scenario: &str, extra: &[&str]) -> wncs::sim::trace::Trace {
    let ns = Netns::new();
    let out = tempdir(&format!("lockstep-{scenario}{}", extra.join("")));
    let launch = data(launch);
    let mut args = vec!["launch", launch.to_str().unwrap(), "--out", out.to_str().unwrap()];
    args.extend(extra);
    // A 300-period lockstep launch takes 5-30 s here; a hung one is retried once.
    let run = ns.run_launch(Path::new(env!("CARGO_BIN_EXE_wncs-node")), &args, Duration::from_secs(240));
    let log = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "launch failed: {log}");
    let middleware = extra.iter().position(|a| *a == "--middleware").map_or("dds", |i| extra[i + 1]);
    assert!(log.contains(&format!("over {middleware}")), "{log}");

    let s = load_scenario(&data(scenario), Default::default()).unwrap();
    let trace = simulate(&s, |_| {});
    let (header, rows) = read_trace(&out.join("trace.csv"));
    assert_eq!(rows.len(), trace.len(), "one row per estimator step");
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let mut worst = 0.0f64;
    for (step, (row, expected)) in rows.iter().zip(trace.rows()).enumerate() {
        assert_eq!(row[col("k")] as u64, expected.k);
        assert_eq!(row[col("j")] as usize, expected.j);
        for (c, name) in trace.channels.iter().enumerate() {
            worst = worst.max((row[col(&format!("fhat_{name}"))] - expected.f_hat[c]).abs());
            assert_eq!(row[col(&format!("f_{name}"))], expected.f_true[c]);
        }
        assert_eq!(vec![row[col("u1")], row[col("u2")]], expected.flows, "step {step}");
    }
    eprintln!("{scenario} {extra:?}: {} steps, largest estimate difference {worst:e}", rows.len());
    if extra.contains(&"--intra-process") {
        // The queues carried the run, and with nobody outside listening nothing went to DDS.
        let (handed, published) = intra_counts(&log);
        assert!(handed > 10 * rows.len() as u64 && published == 0, "{handed} / {published}: {log}");
    }
    assert_eq!(worst, 0.0, "largest estimate difference DDS vs in process");
    // The faults really moved the estimates: the comparison is not between two zeros.
    let peak = trace.rows().flat_map(|r| r.f_hat).fold(0.0, |m: f64, f| m.max(f.abs()));
    assert!(peak > 0.03, "peak estimate {peak}");
    assert!(trace.network.random_losses > 0);

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let expected = wncs::report::summary::summarise(&s, &trace);
    let expected = serde_json::to_value(&expected).unwrap();
    assert_eq!(summary["faults"], expected["faults"]);
    assert_eq!(summary["conditions_ok"], expected["conditions_ok"]);
    trace
}

/// `(handed, published)` from the launcher's intra-process line.
fn intra_counts(log: &str) -> (u64, u64) {
    // The last start's (a start that did not start the run is retried).
    let line = log.lines().rfind(|l| l.starts_with("[launch] intra-process:")).unwrap_or_else(|| panic!("{log}"));
    let n: Vec<u64> = line.split_whitespace().filter_map(|w| w.parse().ok()).collect();
    (n[0], n[1])
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wncs-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// One process per node.
#[test]
fn processes_reproduce_simulate() {
    lockstep_equals_simulate("noisy_short_launch.yaml", "noisy_short.yaml", &[]);
}

/// Every node in one process.
#[test]
fn composed_reproduces_simulate() {
    lockstep_equals_simulate("noisy_short_launch.yaml", "noisy_short.yaml", &["--composed"]);
}

/// Every node in one process, handing its messages to the others in memory
/// (`--intra-process`): the same run, bit for bit, the clock's ticks and the nodes'
/// acknowledgements going through the queues as well.
#[test]
fn intra_process_reproduces_simulate() {
    lockstep_equals_simulate("noisy_short_launch.yaml", "noisy_short.yaml", &["--intra-process"]);
}

/// The decentralized suite (control stations cs1..3 exchanging their states, no MCU), one
/// process per node: every station's estimate at every unit equals the in-process
/// stations' (same components, same per-station loss streams), with noise, 5 % random
/// loss and the tank-1 sensor fault.
#[test]
fn decentralized_processes_reproduce_simulate() {
    lockstep_equals_simulate("decentralized_short_launch.yaml", "decentralized_short.yaml", &[]);
}

/// Re-linearisation at the estimated levels, the MCU's (`relinearise` in the estimator's
/// block) and every control station's (`scenario.observer.relinearise`), one process per
/// node: the nodes rebuild their models at the same periods as the in-process components,
/// so every estimate still agrees bit for bit. The runs do re-linearise, more than 5 times
/// each (how often: docs/nodes-notes.md).
#[test]
fn relinearising_processes_reproduce_simulate() {
    for (launch, scenario) in [
        ("relinearise_short_launch.yaml", "relinearise_short.yaml"),
        ("decentralized_relinearise_short_launch.yaml", "decentralized_relinearise_short.yaml"),
    ] {
        let trace = lockstep_equals_simulate(launch, scenario, &[]);
        assert!(trace.relinearisations.is_some_and(|n| n > 5), "{scenario}: {:?}", trace.relinearisations);
    }
}

/// The decentralized suite with every node in one process.
#[test]
fn decentralized_composed_reproduces_simulate() {
    lockstep_equals_simulate("decentralized_short_launch.yaml", "decentralized_short.yaml", &["--composed"]);
}

/// The decentralized suite composed with intra-process delivery: the stations' state
/// broadcasts to each other go through the queues.
#[test]
fn decentralized_intra_process_reproduces_simulate() {
    lockstep_equals_simulate("decentralized_short_launch.yaml", "decentralized_short.yaml", &["--intra-process"]);
}

/// Over Zenoh (rmw_zenoh's protocol, the nodes peers of the launcher's router), one
/// process per node and composed, centralized and decentralized: the same runs, bit for bit.
#[test]
fn zenoh_reproduces_simulate() {
    for (launch, scenario) in [
        ("noisy_short_launch.yaml", "noisy_short.yaml"),
        ("decentralized_short_launch.yaml", "decentralized_short.yaml"),
    ] {
        lockstep_equals_simulate(launch, scenario, &["--middleware", "zenoh"]);
        lockstep_equals_simulate(launch, scenario, &["--composed", "--middleware", "zenoh"]);
    }
}

/// Realtime mode runs the same suite on 1 ms wall-clock slots: no determinism to compare,
/// but the run must finish, estimate, and report what the watchdog and the latency
/// measurement saw (dds.json). Timing on a loaded machine varies, so the bounds are loose.
fn realtime_runs_and_reports(extra: &[&str], transport: &str, priority: Option<i64>) {
    let ns = Netns::new();
    let out = tempdir(&format!("realtime{}", extra.join("")));
    let launch = data("noisy_short_launch.yaml");
    let mut args = vec![
        "launch",
        launch.to_str().unwrap(),
        "--mode",
        "realtime",
        "--periods",
        "100",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    // A 300-period lockstep launch takes 5-30 s here; a hung one is retried once.
    let run = ns.run_launch(Path::new(env!("CARGO_BIN_EXE_wncs-node")), &args, Duration::from_secs(240));
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let dds: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("dds.json")).unwrap()).unwrap();
    assert_eq!(dds["mode"], "realtime");
    assert_eq!(dds["transport"], transport);
    assert_eq!(dds["realtime_priority"].as_i64(), priority, "{dds}");
    let estimates = dds["estimates"].as_u64().unwrap();
    assert!(estimates > 100 && estimates <= 400, "{dds}");
    assert_eq!(estimates + dds["estimates_missed"].as_u64().unwrap(), 400, "every unit accounted for: {dds}");
    let [p50, p99, max] = [0, 1, 2].map(|i| dds["latency_us"][i].as_f64().unwrap());
    assert!(0.0 < p50 && p50 <= p99 && p99 <= max, "{dds}");
    let log = String::from_utf8_lossy(&run.stderr);
    assert!(log.contains("tick lateness"), "{log}");
    eprintln!("realtime {extra:?}: sensor to estimate p50 {p50:.0} us, p99 {p99:.0} us, max {max:.0} us");
}

/// One process per node, realtime.
#[test]
fn realtime_runs_and_reports_its_transport() {
    realtime_runs_and_reports(&[], "dds", None);
}

/// Under `--realtime-priority`, composed and one process per node: at the end of the run
/// every thread of the supervisor's process (composed: of every node, the clock's and
/// RustDDS's included, which were created after the policy was set, and the signal
/// handler's, which was not) runs under SCHED_FIFO at that priority, as the supervisor
/// reads them back into dds.json.
#[test]
fn realtime_priority_reaches_every_thread() {
    realtime_runs_and_reports(&["--composed", "--realtime-priority", "10"], "dds", Some(10));
    realtime_runs_and_reports(&["--realtime-priority", "11"], "dds", Some(11));
}

/// Realtime over Zenoh, one process per node and composed: the watchdog and the latency
/// (from the writers' attachment timestamps) reported as over DDS, the transport named.
/// Composed, the nodes' publishers deliver to their own session's subscriptions on their
/// own thread; the subscriptions' KeepLast queues drop rather than wait, so a starved suite
/// loses samples but never blocks.
#[test]
fn realtime_over_zenoh_runs_and_reports_its_transport() {
    realtime_runs_and_reports(&["--middleware", "zenoh"], "zenoh", None);
    realtime_runs_and_reports(&["--composed", "--middleware", "zenoh"], "zenoh", None);
}

/// Composed with intra-process delivery, realtime: the queues carry the sensor samples
/// within their deadlines, and the latency is measured from the writer's hand-over time.
#[test]
fn realtime_intra_process_runs_and_reports_its_transport() {
    realtime_runs_and_reports(&["--intra-process"], "intra-process", None);
}

/// The six-tank chain's suite (tank1..6, pumps on tanks 1 and 6, each tank exchanging
/// levels with its chain neighbours), composed: the suite follows the plant, and every
/// estimate and command is the in-process run's, bit for bit.
#[test]
fn the_chain_suite_reproduces_simulate() {
    let trace = lockstep_equals_simulate("chain_short_launch.yaml", "chain_short.yaml", &["--composed"]);
    assert_eq!(trace.channels.len(), 6);
    assert!(trace.rows().all(|r| r.flows.len() == 2));
}

/// The 24-tank chain decentralized (issue 21): the structured design, a control station
/// per tank exchanging states with every other, a sensor fault on tank 12, composed: every
/// estimate and command the in-process run's, bit for bit.
#[test]
fn the_24_tank_decentralized_chain_reproduces_simulate() {
    let trace = lockstep_equals_simulate(
        "chain24_decentralized_short_launch.yaml",
        "chain24_decentralized_short.yaml",
        &["--composed"],
    );
    assert_eq!(trace.channels.len(), 24);
    let middle = trace.channels.iter().position(|c| c == "tank12.sensor").unwrap();
    let last = trace.rows().last().unwrap();
    let window_end = trace.rows().filter(|r| r.f_true[middle] != 0.0).last().unwrap();
    assert!(
        (window_end.f_hat[middle] - 0.05).abs() < 0.0025,
        "tank12 at the window's end: {}",
        window_end.f_hat[middle]
    );
    assert!(last.f_hat.iter().all(|f| f.abs() < 0.02), "after the window: {:?}", last.f_hat);
}

/// A `coupled_lti` plant (Example 1) as `subsystem` nodes (s1, s2, s3: exact per-slot
/// dynamics, their states to their neighbours at their samples, inputs on `/<name>/input`),
/// centralized, one process per node and composed: every estimate and input the in-process
/// run's, bit for bit.
#[test]
fn the_subsystem_suite_reproduces_simulate() {
    for extra in [&[][..], &["--composed"]] {
        let trace = lockstep_equals_simulate("example_1_short_launch.yaml", "example_1_short.yaml", extra);
        assert_eq!(trace.channels, ["s1.sensor", "s2.actuator"]);
    }
}

/// Example 1 decentralized: a control station per sub-system with the designed observer,
/// one process per node and composed.
#[test]
fn the_decentralized_subsystem_suite_reproduces_simulate() {
    for extra in [&[][..], &["--composed"]] {
        lockstep_equals_simulate(
            "example_1_decentralized_short_launch.yaml",
            "example_1_decentralized_short.yaml",
            extra,
        );
    }
}
