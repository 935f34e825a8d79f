//! Replaying the golden bags (tests/data/golden/, recorded by `scripts/golden-bags` from
//! lockstep runs over DDS) into fresh estimators reproduces every recorded estimate, state
//! and command exactly (max difference 0.0: the nodes are pure functions of their inputs
//! ordered by slot), and a change of an estimator parameter makes the replay fail loudly.

use std::path::{Path, PathBuf};
use std::process::Command;
use wncs::sim::scenario::Estimator;
use wncs_nodes::launch::{Launch, Overrides};
use wncs_nodes::replay::replay_estimate;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn centralized() -> (Launch, PathBuf) {
    let launch = Launch::load(&root().join("nodes/tests/data/noisy_short_launch.yaml"), &Overrides::default()).unwrap();
    (launch, root().join("tests/data/golden/centralized"))
}

/// The recorded estimates (1200 units) and commands (300 periods) come back bit for bit.
#[test]
fn golden_centralized_bag_replays_exactly() {
    let (launch, bag) = centralized();
    let report = replay_estimate(&launch.suite, &bag).unwrap();
    eprintln!("{report}");
    assert_eq!(report.topics[0].topic, "/fe/mcu/estimate");
    assert_eq!(report.topics[0].compared, 1200);
    assert_eq!(report.topics[1].compared, 300);
    for t in &report.topics {
        assert_eq!(t.max_abs_diff, 0.0, "{}", t.topic);
        assert_eq!(t.unmatched, 0, "{}", t.topic);
    }
    assert!(report.within(0.0));
}

/// A different weight of the fault increment (0.1 -> 0.2; gamma, which the estimates also
/// carry, unchanged) changes the estimates: the replay reports the difference and `within`
/// fails.
#[test]
fn a_changed_estimator_parameter_fails_the_replay() {
    let (mut launch, bag) = centralized();
    let Estimator::Krein(e) = &mut launch.suite.scenario.estimator else { panic!("centralized") };
    e.fault.weight *= 2.0;
    let report = replay_estimate(&launch.suite, &bag).unwrap();
    let est = &report.topics[0];
    assert!(est.max_abs_diff > 1e-4, "{report}");
    assert!(est.worst_slot.is_some());
    assert!(!report.within(1e-9));
}

fn decentralized() -> (Launch, PathBuf) {
    let file = root().join("nodes/tests/data/decentralized_short_launch.yaml");
    (Launch::load(&file, &Overrides::default()).unwrap(), root().join("tests/data/golden/decentralized"))
}

/// Every station's estimates and states (1200 units each) and the pump commands (300
/// periods) come back bit for bit: the stations replayed on their levels and the other
/// stations' recorded states.
#[test]
fn golden_decentralized_bag_replays_exactly() {
    let (launch, bag) = decentralized();
    let report = replay_estimate(&launch.suite, &bag).unwrap();
    eprintln!("{report}");
    let names: Vec<&str> = report.topics.iter().map(|t| t.topic.as_str()).collect();
    assert_eq!(
        names,
        [
            "/fe/cs1/estimate",
            "/fe/cs2/estimate",
            "/fe/cs3/estimate",
            "/cs1/state",
            "/cs2/state",
            "/cs3/state",
            "/pump1/command",
            "/pump2/command"
        ]
    );
    for t in &report.topics {
        assert_eq!(t.compared, if t.topic.ends_with("command") { 300 } else { 1200 }, "{}", t.topic);
    }
    assert!(report.within(0.0), "{report}");
}

/// Observer gains 10 % larger at unit 0 change every station's outputs.
#[test]
fn changed_observer_gains_fail_the_replay() {
    let (mut launch, bag) = decentralized();
    let Estimator::Observer(o) = &mut launch.suite.scenario.estimator else { panic!("decentralized") };
    o.gains.gains.l[0] *= 1.1;
    o.gains.gains.v[0] *= 1.1;
    let report = replay_estimate(&launch.suite, &bag).unwrap();
    assert!(report.topics[0].max_abs_diff > 1e-6, "{report}");
    assert!(!report.within(1e-9));
}

/// The command line: exit 0 and the verdict on the golden bag; a bag that is not there,
/// or that lacks an estimator's topic, is bad input (exit 2) naming the bag and the topic;
/// exit 1 is kept for a real difference.
#[test]
fn replay_estimate_command_line() {
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));
    let run = |launch: &Path, bag: &Path| {
        let out = Command::new(exe).args(["replay-estimate", "--launch"]).arg(launch).arg(bag).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let launch = root().join("nodes/tests/data/noisy_short_launch.yaml");
    let golden = root().join("tests/data/golden/centralized");
    let (code, stdout, stderr) = run(&launch, &golden);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(stdout.contains("reproduces every recorded output"));
    let (code, _, stderr) = run(&launch, Path::new("/nonexistent/bag"));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("/nonexistent/bag"), "{stderr}");
    // The decentralized bag has no coordinator measurements for the centralized estimator.
    let (code, _, stderr) = run(&launch, &root().join("tests/data/golden/decentralized"));
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("/coordinator1/measurements"), "{stderr}");
    assert!(!stderr.contains('\x1b') && !stderr.contains("backtrace"), "{stderr}");
    // The estimator's fault weight doubled: a difference, exit 1.
    let dir = std::env::temp_dir().join(format!("wncs-replay-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let data = root().join("nodes/tests/data");
    let scenario = std::fs::read_to_string(data.join("noisy_short.yaml"))
        .unwrap()
        .replace("../../../params/", &format!("{}/params/", root().display()))
        .replace("fault_weight: 0.1", "fault_weight: 0.2");
    std::fs::write(dir.join("noisy_short.yaml"), scenario).unwrap();
    std::fs::copy(&launch, dir.join("launch.yaml")).unwrap();
    let (code, _, stderr) = run(&dir.join("launch.yaml"), &golden);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(code, Some(1), "{stderr}");
    assert!(stderr.contains("differs from the recording"), "{stderr}");
}
