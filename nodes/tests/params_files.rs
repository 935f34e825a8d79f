//! ROS 2 parameter files and `-p` (issue 24, item 2): a launch whose supervisor settings
//! come from a `ros__parameters` file runs exactly as the launch file that states them,
//! `-p` wins over the file, and a bad entry exits 2 naming the file and the key. Runs in
//! private network namespaces.

mod common;

use common::{data, Netns};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn exe() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_wncs-node"))
}

/// A launch file of the short noisy scenario in `dir`: with `supervisor` as its block, or
/// none and `parameters` as its parameter file.
fn launch_file(dir: &Path, name: &str, supervisor: Option<&str>, parameters: Option<&Path>) -> PathBuf {
    let mut text = format!("launch:\n  scenario: {}\n  mode: lockstep\n", data("noisy_short.yaml").display());
    if let Some(s) = supervisor {
        text += &format!("  supervisor: {s}\n");
    }
    if let Some(p) = parameters {
        text += &format!("  parameters: {}\n", p.display());
    }
    let f = dir.join(name);
    std::fs::write(&f, text).unwrap();
    f
}

/// The run's trace and the supervisor's alarm lines.
fn run(ns: &Netns, launch: &Path, out: &Path, extra: &[&str]) -> (Vec<u8>, Vec<String>) {
    let args = [&["launch", launch.to_str().unwrap(), "--out", out.to_str().unwrap(), "--composed"], extra].concat();
    let o = ns.run_launch(exe(), &args, Duration::from_secs(300));
    let log = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{args:?}: {log}");
    let alarms = log.lines().filter(|l| l.contains(" RAISED at ") || l.contains(" cleared at ")).map(String::from);
    (std::fs::read(out.join("trace.csv")).unwrap(), alarms.collect())
}

#[test]
fn a_parameter_file_run_equals_the_launch_file_run_and_dash_p_wins() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let stated = launch_file(
        d,
        "stated.yaml",
        Some("{sensor_threshold: 0.03, actuator_threshold: 1.0e-5, persistence_s: 1.0}"),
        None,
    );
    let params = d.join("ros.yaml");
    std::fs::write(
        &params,
        "/supervisor:\n  ros__parameters:\n    sensor_threshold: 0.03\n    persistence_s: 1.0\n\
         /**:\n  ros__parameters:\n    use_sim_time: false\n",
    )
    .unwrap();
    let from_file = launch_file(d, "from_file.yaml", None, Some(&params));
    let (trace_a, alarms_a) = run(&ns, &stated, &d.join("a"), &[]);
    let (trace_b, alarms_b) = run(&ns, &from_file, &d.join("b"), &[]);
    assert_eq!(trace_a, trace_b, "the traces differ");
    assert!(alarms_a.iter().any(|l| l.contains("tank1.sensor RAISED")), "{alarms_a:?}");
    assert_eq!(alarms_a, alarms_b);
    // -p after the file: at 0.5 m nothing of the run's 7 cm faults is alarmed.
    let (trace_c, alarms_c) =
        run(&ns, &from_file, &d.join("c"), &["--ros-args", "-p", "supervisor:sensor_threshold:=0.5"]);
    assert_eq!(trace_a, trace_c, "the threshold changed the estimates");
    assert!(alarms_c.iter().all(|l| !l.contains(".sensor RAISED")), "{alarms_c:?}");
}

/// `wncs-node launch` with `extra` exits 2, its stderr holding each of `names`.
fn rejects(ns: &Netns, launch: &Path, extra: &[&str], names: &[&str]) {
    let args = [&["launch", launch.to_str().unwrap()], extra].concat();
    let out = ns.run_within(exe(), &args, Duration::from_secs(120)).unwrap_or_else(|| panic!("{args:?} hung"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    for name in names {
        assert!(stderr.contains(name), "{args:?}: no `{name}` in: {stderr}");
    }
}

#[test]
fn bad_parameter_entries_exit_2_naming_file_and_key() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let launch = launch_file(d, "plain.yaml", None, None);
    let file = |name: &str, text: &str| {
        let f = d.join(name);
        std::fs::write(&f, text).unwrap();
        f
    };
    let unknown = file("unknown.yaml", "/supervisor:\n  ros__parameters:\n    sensor_treshold: 0.01\n");
    let u = unknown.to_str().unwrap();
    rejects(
        &ns,
        &launch,
        &["--ros-args", "--params-file", u],
        &[u, "/supervisor.ros__parameters.sensor_treshold", "not declared"],
    );
    let typed = file("typed.yaml", "/supervisor:\n  ros__parameters:\n    persistence_s: 2\n");
    let t = typed.to_str().unwrap();
    rejects(&ns, &launch, &["--ros-args", "--params-file", t], &[t, "persistence_s", "is of type double, not integer"]);
    let fixed = file("fixed.yaml", "/tank1:\n  ros__parameters:\n    noise:\n      seed: 4\n");
    let f = fixed.to_str().unwrap();
    rejects(
        &ns,
        &launch,
        &["--ros-args", "--params-file", f],
        &[f, "/tank1.ros__parameters.noise.seed", "read-only", "3"],
    );
    let stranger = file("stranger.yaml", "/tank9:\n  ros__parameters:\n    use_sim_time: false\n");
    rejects(&ns, &launch, &["--ros-args", "--params-file", stranger.to_str().unwrap()], &["no node `tank9`", "tank1"]);
    rejects(
        &ns,
        &launch,
        &["--ros-args", "-p", "supervisor:sensor_threshold:=-1.0"],
        &["-p supervisor:sensor_threshold:=-1.0", "must be in [0,"],
    );
    rejects(&ns, &launch, &["--ros-args", "-p", "sensor_threshold=1"], &["NAME:=VALUE"]);
    let layout = file("layout.yaml", "supervisor:\n  sensor_threshold: 0.01\n");
    rejects(&ns, &launch, &["--ros-args", "--params-file", layout.to_str().unwrap()], &["ros__parameters"]);
}
