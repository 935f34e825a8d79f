//! The launch file's checks, the composed start-up watchdog and the children's arguments.

use super::compose::watch_start;
use super::{composed_args, node_args, Launch, Overrides};
use crate::runtime;
use crate::suite::Role;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

fn launch_file(name: &str, body: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("wncs-launch-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/noisy_short.yaml");
    let file = dir.join("launch.yaml");
    std::fs::write(&file, format!("launch:\n  scenario: {}\n{body}", scenario.display())).unwrap();
    file
}

/// The composed start-up watchdog fires when the run neither started nor ended in
/// time, and not when either came.
#[test]
fn the_start_watchdog_fires_only_when_nothing_came() {
    runtime::set_started(false);
    let (running, ended) = mpsc::channel::<()>();
    let t0 = Instant::now();
    assert!(watch_start(Duration::from_millis(300), &ended));
    assert!(t0.elapsed() >= Duration::from_millis(300));
    runtime::set_started(true);
    assert!(!watch_start(Duration::from_secs(60), &ended));
    runtime::set_started(false);
    drop(running);
    assert!(!watch_start(Duration::from_secs(60), &ended));
}

/// Intra-process delivery is between nodes of one process: a launch file asking for it
/// one process per node is refused, naming the field; the command line's
/// `--intra-process` composes.
#[test]
fn intra_process_needs_composition() {
    let file = launch_file("intra", "  intra_process: true\n");
    let e = Launch::load(&file, &Overrides::default()).unwrap_err().to_string();
    assert!(e.contains("launch.intra_process") && e.contains(file.to_str().unwrap()), "{e}");
    let l = Launch::load(&file, &Overrides { composed: true, ..Default::default() }).unwrap();
    assert!(l.composed && l.intra_process);
    let plain = launch_file("plain", "");
    let l = Launch::load(&plain, &Overrides { intra_process: true, ..Default::default() }).unwrap();
    assert!(l.composed && l.intra_process);
    let l = Launch::load(&plain, &Overrides::default()).unwrap();
    assert!(!l.composed && !l.intra_process);
}

/// A realtime priority from the file or the command line (which wins) reaches every
/// process's arguments; one outside SCHED_FIFO's 1..=99 is refused, naming the field.
#[test]
fn realtime_priority_is_checked_and_passed_on() {
    for bad in ["0", "100", "300", "-1"] {
        let file = launch_file(&format!("prio{bad}"), &format!("  realtime_priority: {bad}\n"));
        let e = Launch::load(&file, &Overrides::default()).unwrap_err().to_string();
        assert!(e.contains("realtime_priority") && e.contains(file.to_str().unwrap()), "{bad}: {e}");
    }
    let file = launch_file("prio", "  realtime_priority: 20\n");
    let args = |l: &Launch| {
        let a: Vec<String> = node_args(l, Role::Mcu, None).iter().map(|a| a.to_string_lossy().into()).collect();
        let c: Vec<String> = composed_args(l, None).iter().map(|a| a.to_string_lossy().into()).collect();
        (a.join(" "), c.join(" "))
    };
    let l = Launch::load(&file, &Overrides::default()).unwrap();
    assert_eq!(l.realtime_priority, Some(20));
    let (node, composed) = args(&l);
    assert!(node.contains("--realtime-priority 20") && composed.contains("--realtime-priority 20"), "{node}");
    let l = Launch::load(&file, &Overrides { realtime_priority: Some(5), ..Default::default() }).unwrap();
    assert!(args(&l).0.contains("--realtime-priority 5"));
    let l = Launch::load(&launch_file("noprio", ""), &Overrides::default()).unwrap();
    assert_eq!(l.realtime_priority, None);
    assert!(!args(&l).0.contains("--realtime-priority") && !args(&l).1.contains("--realtime-priority"));
}

/// A `coupled_lti` plant's sub-systems are nodes named as the plant names them: the
/// suite of Example 1 runs s1..s3 with their topics, and a sub-system named like another
/// node of the suite is refused, naming the launch file.
#[test]
fn subsystem_nodes_take_the_plants_names() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let l = Launch::load(&data.join("example_1_short_launch.yaml"), &Overrides::default()).unwrap();
    let names: Vec<String> = l.suite.roles().iter().map(|&r| l.suite.node_name(r)).collect();
    assert_eq!(names, ["clock", "s1", "s2", "s3", "coordinator1", "mcu", "supervisor"]);
    assert_eq!(l.suite.subscriptions(Role::Subsystem(1)), ["/s1/coupling", "/s3/coupling", "/s2/input"]);
    assert_eq!(l.suite.subscriptions(Role::Subsystem(2)), ["/s1/coupling", "/s2/coupling"]);
    assert_eq!(l.suite.readers("/s1/output"), 2); // the coordinator and the supervisor
    assert!(l.suite.is_command_topic("/s2/input") && !l.suite.is_command_topic("/s3/input"));

    let dir = std::env::temp_dir().join(format!("wncs-launch-clash-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let plant = std::fs::read_to_string(data.join("../../../params/plants/example_1.yaml")).unwrap();
    std::fs::write(dir.join("plant.yaml"), plant.replace("s3", "mcu")).unwrap();
    let scenario = std::fs::read_to_string(data.join("example_1_short.yaml")).unwrap();
    std::fs::write(dir.join("scenario.yaml"), scenario.replace("../../../params/plants/example_1.yaml", "plant.yaml"))
        .unwrap();
    std::fs::write(dir.join("launch.yaml"), "launch:\n  scenario: scenario.yaml\n").unwrap();
    let e = Launch::load(&dir.join("launch.yaml"), &Overrides::default()).unwrap_err();
    assert_eq!(e.field, "launch.scenario", "{e}");
    assert!(e.message.contains("`mcu`"), "{e}");
}

/// An external plant's launch file: every bad mapping is refused naming the launch file and
/// the field (an unsupported type, a scale of 0 or NaN, an index where none applies, an
/// output or input without a topic, lockstep mode).
#[test]
fn bad_external_plants_are_refused_naming_the_field() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let shipped = std::fs::read_to_string(root.join("launch_scripts/external_three_tank.yaml")).unwrap();
    let text = shipped.replace("../params/", &format!("{}/params/", root.display()));
    let dir = std::env::temp_dir().join(format!("wncs-launch-external-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let load = |text: &str| {
        let file = dir.join("launch.yaml");
        std::fs::write(&file, text).unwrap();
        Launch::load(&file, &Overrides::default())
    };
    let l = load(&text).unwrap();
    let names: Vec<String> = l.suite.roles().iter().map(|&r| l.suite.node_name(r)).collect();
    assert_eq!(names, ["clock", "external_plant", "coordinator1", "mcu", "supervisor"]);
    assert_eq!(l.suite.external.as_ref().unwrap().outputs[2].max_age_s, 0.024);
    assert_eq!(l.suite.subscriptions(Role::External), ["/pump1/command", "/pump2/command"]);
    // Another controller drives it: the estimators read the inputs the bridge measured.
    let monitor = load(&text.replace("    external:\n", "    external:\n      control: false\n")).unwrap();
    assert!(monitor.suite.measured_inputs() && monitor.suite.subscriptions(Role::External).is_empty());
    assert_eq!(monitor.suite.subscriptions(Role::Mcu), ["/coordinator1/measurements", "/external_plant/inputs"]);
    assert_eq!(monitor.suite.command_topics(), ["/external_plant/inputs"]);
    let level2 = "{subsystem: tank2, topic: /plant/tank2/level, type: std_msgs/msg/Float64}";
    let cases: [(&str, &str, &str, &str); 8] = [
        (level2, "{subsystem: tank2, topic: /p, type: std_msgs/msg/Int32}", "outputs[1].type", "not supported"),
        (level2, "{subsystem: tank2, topic: /p, type: std_msgs/msg/Float64, scale: 0}", "outputs[1].scale", "non-zero"),
        (level2, "{subsystem: tank2, topic: /p, type: std_msgs/msg/Float64, scale: .nan}", "outputs[1].scale", "NaN"),
        (
            level2,
            "{subsystem: tank2, topic: /p, type: sensor_msgs/msg/Range, index: 2}",
            "outputs[1].index",
            "only for",
        ),
        (level2, "{subsystem: tank2, topic: /p, type: std_msgs/msg/Float64MultiArray}", "outputs[1].index", "needed"),
        (level2, "{subsystem: tank1, topic: /p, type: std_msgs/msg/Float64}", "outputs[1].row", "mapped twice"),
        (
            "        - {subsystem: tank2, topic: /plant/pump2, type: std_msgs/msg/Float64}\n",
            "",
            "inputs",
            "input 0 of `tank2`",
        ),
        ("mode: realtime", "mode: lockstep", "launch.mode", "realtime` mode only"),
    ];
    for (from, to, field, phrase) in cases {
        assert!(text.contains(from), "no `{from}`");
        let e = load(&text.replacen(from, to, 1)).unwrap_err();
        assert!(e.field.ends_with(field), "{from} -> {to}: {e}");
        assert!(e.message.contains(phrase), "{from} -> {to}: {e}");
        assert!(e.file.ends_with("launch.yaml"), "{e}");
    }
}

/// The shipped ROS 2 parameter files hold the values of the launch files they name, so a run
/// given both has the launch file's supervisor settings, and its children get the files.
#[test]
fn the_shipped_parameter_files_agree_with_their_launch_files() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    for (launch, params) in [
        ("centralized", "centralized"),
        ("decentralized", "centralized"),
        ("demo", "centralized"),
        ("injection", "centralized"),
        ("tank_chain", "centralized"),
        ("example_1", "example_1"),
    ] {
        let file = root.join(format!("launch_scripts/{launch}.yaml"));
        let plain = Launch::load(&file, &Overrides::default()).unwrap();
        let ros_params = super::ros_params::RosParams {
            files: vec![root.join(format!("params/ros/{params}.yaml"))],
            params: vec![],
        };
        let given = Launch::load(&file, &Overrides { ros_params, ..Overrides::default() }).unwrap();
        assert_eq!(plain.supervisor, given.supervisor, "{launch}");
        // Applied, not ignored: a `-p` after the file changes the setting.
        let mut ros_params = given.ros_params.clone();
        ros_params.params.push("supervisor:persistence_s:=7.5".into());
        let changed = Launch::load(&file, &Overrides { ros_params, ..Overrides::default() }).unwrap();
        assert_eq!(changed.supervisor.persistence_s, 7.5, "{launch}");
        let args: Vec<String> =
            node_args(&given, Role::Supervisor, None).iter().map(|a| a.to_string_lossy().into()).collect();
        assert!(
            args.windows(2).any(|w| w[0] == "--params-file" && w[1].ends_with(&format!("{params}.yaml"))),
            "{args:?}"
        );
    }
}
