//! The launcher starts a suite again when its clock found nodes not ready
//! (`runtime::NotReady`, RustDDS's start-up deadlock): tested with a stand-in for
//! `wncs-node` whose clock gives up on the first start and whose nodes stop on SIGTERM;
//! and the real clock gives up when its peers never appear.

mod common;

use common::data;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wncs_nodes::launch::{run_processes, ChildSpec, Launch, Overrides};
use wncs_nodes::runtime::NotReady;

/// A stand-in `wncs-node`: every invocation appends its node name (`composed` for the
/// composed suite) to `starts`, and its count there is its attempt. In the first `fail`
/// attempts the clock, or the composed suite, exits with `NotReady::EXIT_CODE` and every
/// other node waits for SIGTERM from the launcher; after them every node exits 0.
fn stand_in(dir: &Path, fail: usize) -> PathBuf {
    let exe = dir.join("wncs-node");
    let starts = dir.join("starts");
    let script = format!(
        "#!/bin/sh\n\
         case \"$1\" in composed) node=composed ;; *) node=$(echo \"$@\" | sed 's/.*--node \\([^ ]*\\).*/\\1/') ;; esac\n\
         echo \"$node\" >> {starts}\n\
         attempt=$(grep -c \"^$node\\$\" {starts})\n\
         if [ \"$attempt\" -gt {fail} ]; then exit 0; fi\n\
         if [ \"$node\" = clock ] || [ \"$node\" = composed ]; then echo 'the suite was not ready after 60.0 s: coordinator1' >&2; exit {code}; fi\n\
         trap 'exit 143' TERM\n\
         while :; do sleep 0.05; done\n",
        starts = starts.display(),
        fail = fail,
        code = NotReady::EXIT_CODE,
    );
    std::fs::write(&exe, script).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&exe, std::fs::Permissions::from_mode(0o755)).unwrap();
    exe
}

fn starts(dir: &Path, node: &str) -> usize {
    std::fs::read_to_string(dir.join("starts")).unwrap().lines().filter(|l| *l == node).count()
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wncs-restart-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `run_processes` on a short launch with the stand-in that fails `fail` starts: its
/// directory (with `starts`) and the failed nodes.
fn launch_with_stand_in(name: &str, fail: usize, keep_going: bool) -> (PathBuf, Vec<String>) {
    let dir = tempdir(name);
    let exe = stand_in(&dir, fail);
    let launch = Launch::load(&data("decentralized_short_launch.yaml"), &Overrides::default()).unwrap();
    let failed = run_processes(&exe, &ChildSpec::per_node(&launch, None), keep_going).unwrap();
    (dir, failed)
}

/// One failed start: every node is stopped and started again, and the run succeeds.
#[test]
fn a_suite_whose_nodes_were_not_ready_is_started_again() {
    let (dir, failed) = launch_with_stand_in("once", 1, false);
    assert!(failed.is_empty(), "failed: {failed:?}");
    assert_eq!(starts(&dir, "clock"), 2, "started twice");
    assert_eq!(starts(&dir, "supervisor"), 2, "every node started twice");
}

/// Composed, the launcher runs the suite as one child (`wncs-node composed`), and a child
/// that exits with `NotReady::EXIT_CODE` (its clock gave up, or its start-up watchdog took
/// the clock for blocked) is started again.
#[test]
fn a_composed_suite_that_did_not_start_is_started_again() {
    let dir = tempdir("composed");
    let exe = stand_in(&dir, 1);
    let o = Overrides { intra_process: true, ..Default::default() };
    let launch = Launch::load(&data("decentralized_short_launch.yaml"), &o).unwrap();
    let children = ChildSpec::composed(&launch, Some(&dir));
    let args: Vec<String> = children[0].args.iter().map(|a| a.to_string_lossy().into_owned()).collect();
    assert_eq!(args[..3], ["composed".to_string(), "--launch".into(), launch.file.display().to_string()]);
    assert!(args.ends_with(&["--out".into(), dir.display().to_string(), "--intra-process".into()]), "{args:?}");
    let failed = run_processes(&exe, &children, false).unwrap();
    assert!(failed.is_empty(), "failed: {failed:?}");
    assert_eq!(starts(&dir, "composed"), 2, "started twice");
}

/// The composed start-up watchdog's wiring, with the real `wncs-node composed`: with
/// `ready_timeout_s: 4` it takes the clock for blocked 14 s after the nodes began to start,
/// and a start delay of 15 s keeps the first slot until after that. The clock marks the run
/// started when every node is ready, before the delay, so the run ends well; a watchdog
/// that missed the mark (not reset, not set, set after the delay) would exit 3 at 14 s.
#[test]
fn a_composed_run_in_its_start_delay_is_not_taken_for_blocked() {
    let ns = common::Netns::new();
    let dir = tempdir("watchdog");
    let file = dir.join("launch.yaml");
    let scenario = data("noisy_short.yaml");
    std::fs::write(&file, format!("launch:\n  scenario: {}\n  ready_timeout_s: 4\n", scenario.display())).unwrap();
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));
    let args = ["composed", "--launch", file.to_str().unwrap(), "--periods", "20", "--start-delay", "15"];
    let t0 = Instant::now();
    let out = ns.run_within(exe, &args, Duration::from_secs(120)).expect("the run ends (within 120 s)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(!stderr.contains("did not start within"), "{stderr}");
    assert!(t0.elapsed() >= Duration::from_secs(15), "the start delay was kept");
}

/// A composed run whose node fails names that node, not the clock that the failure
/// stopped: the supervisor cannot create its output directory (under a regular file),
/// which it finds out before the run, while the clock waits for every node to be ready.
#[test]
fn a_failed_composed_run_names_the_node_that_failed() {
    let ns = common::Netns::new();
    let dir = tempdir("failed");
    let blocker = dir.join("a-file");
    std::fs::write(&blocker, "").unwrap();
    let out = blocker.join("out");
    let launch = data("noisy_short_launch.yaml");
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));
    let args = ["launch", launch.to_str().unwrap(), "--composed", "--periods", "5", "--out", out.to_str().unwrap()];
    let run = ns.run_within(exe, &args, Duration::from_secs(120)).expect("the run ends (within 120 s)");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("[composed] wncs-node: node supervisor: --out"), "{stderr}");
    assert!(stderr.contains("creating the directory"), "{stderr}");
    assert!(stderr.contains("[supervisor] ERROR: failed: --out"), "the failure is logged at ERROR: {stderr}");
    assert!(!stderr.contains("node clock"), "{stderr}");
    assert!(stderr.contains("the composed suite died"), "{stderr}");
}

/// A suite that never starts is given up after three starts, with the clock failed.
#[test]
fn a_suite_that_never_starts_is_given_up_after_three_starts() {
    let (dir, failed) = launch_with_stand_in("never", 10, true);
    assert!(failed.contains(&"clock".to_string()), "failed: {failed:?}");
    assert_eq!(starts(&dir, "clock"), 3);
}

/// The real clock alone in a network namespace: its peers never match `/tdma/ack` and
/// `/tdma/slot` (as when their participants deadlock at start-up, or were never found:
/// docs/nodes-notes.md), and it gives up after the launch file's `ready_timeout_s` (11 s)
/// with `NotReady::EXIT_CODE`, naming the topics short of peers. Its `lo` has no MULTICAST
/// flag (Linux's default), so its "still waiting" line (after 10 s) says what that limits.
#[test]
fn a_clock_whose_peers_never_match_gives_up_after_the_ready_timeout() {
    let ns = common::Netns::new();
    let s = std::process::Command::new("ip").args(["-n", &ns.name, "link", "set", "lo", "multicast", "off"]).status();
    assert!(s.is_ok_and(|s| s.success()), "ip link set lo multicast off");
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));
    let launch = data("lonely_clock_launch.yaml");
    let t0 = Instant::now();
    let out = ns
        .run_within(exe, &["node", "--launch", launch.to_str().unwrap(), "--node", "clock"], Duration::from_secs(90))
        .expect("the clock ends by itself (within 90 s)");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(i32::from(NotReady::EXIT_CODE)), "{stderr}");
    assert!(stderr.contains("the suite was not ready after"), "{stderr}");
    assert!(stderr.contains("/tdma/ack (0/9)") && stderr.contains("/tdma/slot (0/9)"), "{stderr}");
    assert!(stderr.contains("lo has no MULTICAST flag"), "{stderr}");
    // The 11 s of the launch file, not the default 60 s.
    assert!(t0.elapsed() < Duration::from_secs(30), "gave up after {:?}", t0.elapsed());
}

/// `ready_timeout_s` outside 1..=3600 s is refused, naming the field.
#[test]
fn a_ready_timeout_out_of_range_is_refused() {
    let dir = tempdir("timeout");
    let file = dir.join("launch.yaml");
    let scenario = data("decentralized_short.yaml");
    std::fs::write(&file, format!("launch:\n  scenario: {}\n  ready_timeout_s: 0\n", scenario.display())).unwrap();
    let e = Launch::load(&file, &Overrides::default()).unwrap_err().to_string();
    assert!(e.contains("launch.ready_timeout_s") && e.contains(file.to_str().unwrap()), "{e}");
}
