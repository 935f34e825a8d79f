//! Bad input exits 2 from every `wncs-node` subcommand, with a message naming the flag or
//! file and what it accepts (DESIGN.md section 6; `wncs_nodes::Error::exit_code`).
//!
//! Every run is in a private network namespace and under a time limit: all but the last
//! test's cases fail before the process creates a DDS participant, and a regression that
//! let one through would start a suite, which must neither reach the host's network nor
//! hang the test.

mod common;

use common::{data, Netns};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Runs `wncs-node args` in `ns` and checks exit code 2 and that stderr holds each of
/// `names` (the flag or file, and the accepted range where there is one).
fn rejects(ns: &Netns, args: &[&str], names: &[&str]) {
    rejects_in(ns, &[], args, names);
}

/// [`rejects`] with the environment variables `vars` (`NAME=VALUE`) set.
fn rejects_in(ns: &Netns, vars: &[&str], args: &[&str], names: &[&str]) {
    let line = cat(&cat(vars, &[env!("CARGO_BIN_EXE_wncs-node")]), args);
    let out =
        ns.run_within(Path::new("env"), &line, Duration::from_secs(120)).unwrap_or_else(|| panic!("{line:?} hung"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    for name in names {
        assert!(stderr.contains(name), "{args:?}: no `{name}` in: {stderr}");
    }
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
}

/// `base` followed by `extra`.
fn cat<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
    [base, extra].concat()
}

/// A launch file that parses, and a bag that plays.
fn launch() -> String {
    data("noisy_short_launch.yaml").display().to_string()
}

fn bag() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/golden/centralized").display().to_string()
}

/// A launch file that does not parse, in `dir`.
fn garbage(dir: &Path) -> String {
    let file = dir.join("garbage.yaml");
    std::fs::write(&file, "launch: [not, a, launch, block\n").unwrap();
    file.display().to_string()
}

/// The flags every suite-running subcommand takes, each out of its range (`prefix` selects
/// the subcommand and its launch file).
fn run_flags(ns: &Netns, prefix: &[&str]) {
    for p in ["0", "100"] {
        rejects(ns, &cat(prefix, &["--realtime-priority", p]), &["--realtime-priority", "1..=99"]);
    }
    for d in ["--start-delay=-1", "--start-delay=nan", "--start-delay=1e9"] {
        rejects(ns, &cat(prefix, &[d]), &["--start-delay", "[0, 3600]"]);
    }
    rejects(ns, &cat(prefix, &["--periods", "0"]), &["--periods", "1..=1314000000"]);
    rejects(ns, &cat(prefix, &["--periods", "99999999999999"]), &["--periods", "1..=1314000000"]);
    rejects(ns, &cat(prefix, &["--periods", "many"]), &["--periods"]);
    rejects(ns, &cat(prefix, &["--mode", "fast"]), &["--mode", "lockstep, realtime"]);
    let levels = "debug, info, warn, error or fatal";
    rejects(ns, &cat(prefix, &["--ros-args", "--log-level", "loud"]), &["--ros-args", levels]);
    rejects(ns, &cat(prefix, &["--ros-args", "--log-level", "mcu:=loud"]), &["--ros-args", levels]);
    rejects(ns, &cat(prefix, &["--ros-args", "--remap", "a:=b"]), &["--ros-args", "--remap", "--params-file"]);
    rejects(ns, &cat(prefix, &["--ros-args", "--params-file", "no_such_params.yaml"]), &["no_such_params.yaml"]);
    rejects(ns, &cat(prefix, &["--ros-args", "-p"]), &["--ros-args", "-p needs"]);
}

#[test]
fn launch_rejects_bad_flags_and_files() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let l = launch();
    run_flags(&ns, &["launch", &l]);
    run_flags(&ns, &["launch", &l, "--list-nodes"]);
    run_flags(&ns, &["launch", &l, "--composed"]);
    rejects(&ns, &["launch", "/nonexistent/launch.yaml"], &["/nonexistent/launch.yaml", "(file)"]);
    let g = garbage(dir.path());
    rejects(&ns, &["launch", &g], &[&g]);
}

#[test]
fn node_and_composed_reject_bad_flags_and_files() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let l = launch();
    run_flags(&ns, &["node", "--launch", &l, "--node", "clock"]);
    run_flags(&ns, &["composed", "--launch", &l]);
    rejects(&ns, &["node", "--launch", &l, "--node", "nosuch"], &["--node", "nosuch"]);
    let g = garbage(dir.path());
    rejects(&ns, &["node", "--launch", &g, "--node", "clock"], &[&g]);
    rejects(&ns, &["composed", "--launch", "/nonexistent/launch.yaml"], &["/nonexistent/launch.yaml", "(file)"]);
}

/// The middleware's inputs: an `RMW_IMPLEMENTATION` that names none, Zenoh with
/// intra-process delivery, Zenoh configurations the sessions or the router cannot take.
#[test]
fn middleware_choices_and_zenoh_configurations_found_bad_exit_2() {
    let ns = Netns::new();
    let l = launch();
    let zenoh = ["launch", &l, "--middleware", "zenoh"];
    rejects_in(
        &ns,
        &["RMW_IMPLEMENTATION=rmw_foo"],
        &["launch", &l],
        &["RMW_IMPLEMENTATION", "rmw_foo", "rmw_zenoh_cpp"],
    );
    rejects_in(&ns, &["RMW_IMPLEMENTATION=rmw_foo"], &["play", &bag()], &["RMW_IMPLEMENTATION", "rmw_foo"]);
    rejects(&ns, &cat(&zenoh, &["--intra-process"]), &["--intra-process", "zenoh"]);
    rejects_in(&ns, &["ZENOH_CONFIG_OVERRIDE=nonsense"], &zenoh, &["ZENOH_CONFIG_OVERRIDE", "key=value"]);
    rejects_in(&ns, &["ZENOH_CONFIG_OVERRIDE=mode=nonsense"], &zenoh, &["ZENOH_CONFIG_OVERRIDE", "mode"]);
    rejects_in(
        &ns,
        &["ZENOH_SESSION_CONFIG_URI=/nonexistent.json5"],
        &zenoh,
        &["ZENOH_SESSION_CONFIG_URI", "/nonexistent.json5"],
    );
    rejects(&ns, &["router", "--listen", "bogus"], &["--listen", "bogus"]);
}

#[test]
fn demo_rejects_bad_flags() {
    let ns = Netns::new();
    run_flags(&ns, &["demo"]);
}

#[test]
fn record_rejects_bad_flags_and_files() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let l = launch();
    let out = dir.path().join("bag").display().to_string();
    let record = ["record", "--launch", &l, "--out", &out];
    rejects(&ns, &cat(&record, &["--max-bag-size", "0"]), &["--max-bag-size", "> 0"]);
    rejects(&ns, &cat(&record, &["--max-bag-size=-5"]), &["--max-bag-size"]);
    rejects(&ns, &cat(&record, &["--topic", "("]), &["--topic", "regex parse error"]);
    rejects(&ns, &cat(&record, &["--duration", "0"]), &["--duration", "> 0"]);
    rejects(&ns, &cat(&record, &["--mode", "fast"]), &["--mode", "lockstep, realtime"]);
    rejects(&ns, &["record", "--launch", "/nonexistent/launch.yaml", "--out", &out], &["/nonexistent/launch.yaml"]);
    let g = garbage(dir.path());
    rejects(&ns, &["record", "--launch", &g, "--out", &out], &[&g]);
    assert!(!Path::new(&out).exists(), "no bag is created for bad input");
}

#[test]
fn play_rejects_bad_flags_and_bags() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let b = bag();
    let play = ["play", &b];
    for c in ["0", "nan", "inf", "-5"] {
        rejects(&ns, &cat(&play, &[&format!("--clock={c}")]), &["--clock", "> 0 Hz"]);
    }
    for r in ["0", "nan", "-1"] {
        rejects(&ns, &cat(&play, &[&format!("--rate={r}")]), &["--rate", "> 0"]);
    }
    rejects(&ns, &cat(&play, &["--delay=-1"]), &["--delay", ">= 0"]);
    rejects(&ns, &cat(&play, &["--remap", "/a=/b"]), &["--remap", "/from:=/to"]);
    rejects(&ns, &cat(&play, &["--remap", "a:=b"]), &["--remap", "/from:=/to"]);
    rejects(&ns, &cat(&play, &["--topic", "[z-a]"]), &["--topic", "regex parse error"]);
    rejects(&ns, &["play", "/nonexistent/bag"], &["/nonexistent/bag", "(bag)"]);
    let g = garbage(dir.path());
    rejects(&ns, &["play", &g], &[&g, "(bag)"]);
}

#[test]
fn replay_estimate_rejects_bad_flags_and_files() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let (l, b) = (launch(), bag());
    for t in ["-1", "nan"] {
        rejects(&ns, &["replay-estimate", "--launch", &l, &b, &format!("--tolerance={t}")], &["--tolerance", ">= 0"]);
    }
    rejects(&ns, &["replay-estimate", "--launch", &l, &b, "--tolerance", "tight"], &["--tolerance"]);
    rejects(&ns, &["replay-estimate", "--launch", &l, "/nonexistent/bag"], &["/nonexistent/bag", "(bag)"]);
    let g = garbage(dir.path());
    rejects(&ns, &["replay-estimate", "--launch", &g, &b], &[&g]);
}

/// Input found once the recorder or the player has its participant: in the namespace.
#[test]
fn bags_and_selections_found_bad_on_dds_exit_2() {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let (l, b) = (launch(), bag());
    let existing: PathBuf = dir.path().join("existing");
    std::fs::create_dir(&existing).unwrap();
    let e = existing.display().to_string();
    rejects(&ns, &["record", "--launch", &l, "--out", &e], &["--out", &e, "already exists"]);
    let out = dir.path().join("bag").display().to_string();
    rejects(
        &ns,
        &["record", "--launch", &l, "--out", &out, "--topic", "^/nothing$"],
        &["--topic", "no topic of the suite matches"],
    );
    assert!(!Path::new(&out).exists(), "a refused selection leaves no bag directory behind");
    rejects(&ns, &["play", &b, "--topic", "^/nothing$", "--delay", "0"], &["--topic", "no topic to play"]);
    let damaged = damaged_bag(dir.path());
    rejects(&ns, &["play", &damaged, "--delay", "0"], &[&damaged, "/tank1/level", "not a wncs_msgs/msg/Measurement"]);
}

/// A bag in `dir` whose one message on `/tank1/level` is not a Measurement.
fn damaged_bag(dir: &Path) -> String {
    let path = dir.join("damaged");
    let mut bag = wncs_bag::Writer::create(&path, wncs_bag::WriterOptions::default()).unwrap();
    let spec = wncs_bag::TopicSpec {
        name: "/tank1/level".into(),
        type_name: "wncs_msgs/msg/Measurement".into(),
        schema: String::new(),
        type_hash: String::new(),
        offered_qos_profiles: String::new(),
    };
    let channel = bag.add_topic(&spec).unwrap();
    bag.write(channel, 1, 1, &[0, 1, 0, 0, 7]).unwrap();
    bag.finish().unwrap();
    path.display().to_string()
}

/// `estimate`: a bad `--fault`, a launch file without an external plant, a bag that is not
/// there, a fault on a channel the plant does not have: exit 2, naming what is wrong.
#[test]
fn estimate_exits_2_on_bad_input() {
    let ns = Netns::new();
    let external = Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_scripts/external_three_tank.yaml");
    let external = external.display().to_string();
    let base = ["estimate", "--bag", "/nonexistent/bag", "--launch"];
    rejects(&ns, &cat(&base, &[&external, "--fault", "tank2.sensor=0.05"]), &["--fault", "CHANNEL=VALUE@START..END"]);
    rejects(&ns, &cat(&base, &[&launch()]), &["launch.plant", "external"]);
    rejects(&ns, &cat(&base, &[&external]), &["/nonexistent/bag"]);
    let golden = ["estimate", "--bag", &bag(), "--launch", &external];
    rejects(&ns, &golden, &["/plant/tank1/level", "no such topic"]);
}
