//! Partial results (issue 23): a run whose node dies, or that is stopped, still writes
//! `summary.json` (marked `complete: false`, with the last period, the reason and the node
//! that failed) and the trace so far; the launcher names only the node that died.

mod common;

use common::{data, read_trace, Netns};
use serde_json::Value;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("wncs-partial-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Starts `wncs-node args` in `ns` with its stderr in `log`.
fn start(ns: &Netns, args: &[&str], log: &Path) -> Child {
    let exe = Path::new(env!("CARGO_BIN_EXE_wncs-node"));
    let err = std::fs::File::create(log).unwrap();
    ns.command(exe).args(args).stdout(Stdio::null()).stderr(err).spawn().expect("ip netns exec runs")
}

/// Waits until `log` contains `phrase` (the run is under way), at most `limit`.
fn wait_for(log: &Path, phrase: &str, limit: Duration) -> String {
    let t0 = Instant::now();
    loop {
        let mut text = String::new();
        std::fs::File::open(log).unwrap().read_to_string(&mut text).unwrap();
        if text.contains(phrase) {
            return text;
        }
        assert!(t0.elapsed() < limit, "no `{phrase}` within {limit:?}:\n{text}");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The pid of the process in `ns` whose command line holds `--node NAME`.
fn node_pid(ns: &Netns, name: &str) -> i32 {
    let pids = std::process::Command::new("ip").args(["netns", "pids", &ns.name]).output().unwrap();
    String::from_utf8_lossy(&pids.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse::<i32>().ok())
        .find(|p| {
            std::fs::read(format!("/proc/{p}/cmdline")).is_ok_and(|c| {
                c.split(|b| *b == 0).collect::<Vec<_>>().windows(2).any(|w| w == [b"--node", name.as_bytes()])
            })
        })
        .unwrap_or_else(|| panic!("no process runs node {name}"))
}

/// The launcher's pid: the process of `ns` whose command line is `wncs-node launch ...`
/// (it runs under `ip netns exec`, which does not pass a signal on).
fn launcher_pid(ns: &Netns) -> i32 {
    let pids = std::process::Command::new("ip").args(["netns", "pids", &ns.name]).output().unwrap();
    String::from_utf8_lossy(&pids.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse::<i32>().ok())
        .find(|p| {
            std::fs::read(format!("/proc/{p}/cmdline")).is_ok_and(|c| c.split(|b| *b == 0).nth(1) == Some(b"launch"))
        })
        .expect("the launcher's pid")
}

/// Ends `child` within `limit` (killing it otherwise), with its exit code.
fn wait(mut child: Child, limit: Duration) -> Option<i32> {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        if let Some(status) = child.try_wait().unwrap() {
            return status.code();
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = child.kill();
    panic!("the launch did not end within {limit:?}");
}

fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).unwrap()
}

/// One process per node, lockstep: tank2 is killed mid-run. The launcher names tank2
/// alone (not the eight nodes it then stopped), and the supervisor's results so far are
/// written, marked incomplete with tank2 as the node that failed.
#[test]
fn a_node_that_dies_mid_run_leaves_partial_results_naming_it() {
    let ns = Netns::new();
    let dir = tempdir("died");
    let (out, log) = (dir.join("out"), dir.join("launch.log"));
    let launch = data("noisy_short_launch.yaml");
    let args = ["launch", launch.to_str().unwrap(), "--periods", "1000000", "--out", out.to_str().unwrap()];
    let child = start(&ns, &args, &log);
    // tank1's fault starts at period 40: its alarm says the run is under way.
    wait_for(&log, "tank1.sensor RAISED", Duration::from_secs(120));
    // SAFETY: kill(2) on a pid read from the namespace's process list.
    assert_eq!(unsafe { libc::kill(node_pid(&ns, "tank2"), libc::SIGKILL) }, 0);
    let code = wait(child, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("[launch] node tank2 died"), "{text}");
    assert!(text.contains("node(s) failed: tank2\n") || text.ends_with("node(s) failed: tank2"), "{text}");
    assert_eq!(text.matches(" died (").count(), 1, "only tank2 died: {text}");
    assert!(text.contains("the results so far, marked incomplete"), "{text}");
    let s = summary(&out);
    assert_eq!(s["complete"], false, "{s}");
    assert_eq!(s["failed_node"], "tank2");
    assert_eq!(s["reason"], "node tank2 died");
    let last = s["last_period"].as_u64().expect("a last period");
    assert!((40..1_000_000).contains(&last), "{last}");
    let (_, rows) = read_trace(&out.join("trace.csv"));
    assert_eq!(rows.last().unwrap()[1] as u64, last, "the trace so far ends at the last period");
    assert!(s["faults"][0]["detection_delay_s"].is_number(), "figures over the trace so far: {s}");
}

/// Composed, stopped by SIGINT: exit 130, the results so far marked incomplete with the
/// reason, and no node named as failed.
#[test]
fn a_stopped_run_writes_the_results_so_far() {
    let ns = Netns::new();
    let dir = tempdir("stopped");
    let (out, log) = (dir.join("out"), dir.join("launch.log"));
    let launch = data("noisy_short_launch.yaml");
    let args =
        ["launch", launch.to_str().unwrap(), "--composed", "--periods", "1000000", "--out", out.to_str().unwrap()];
    let child = start(&ns, &args, &log);
    wait_for(&log, "tank1.sensor RAISED", Duration::from_secs(120));
    // SAFETY: kill(2) on a pid read from the namespace's process list.
    assert_eq!(unsafe { libc::kill(launcher_pid(&ns), libc::SIGINT) }, 0);
    let code = wait(child, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(code, Some(130), "{text}");
    let s = summary(&out);
    assert_eq!(s["complete"], false, "{s}");
    assert_eq!(s["reason"], "stopped by a signal", "{s}");
    assert!(s.get("failed_node").is_none(), "{s}");
    assert!(s["last_period"].as_u64().is_some_and(|k| k >= 40), "{s}");
}

/// Realtime with `--keep-going`, the MCU killed: the run goes on without it and, stopped,
/// its summary says the estimator went STALE and missed periods, and is not
/// `conditions_ok` (before: `conditions_ok: true`, only `estimates_missed` showed it).
#[test]
fn a_dead_estimator_in_realtime_fails_the_conditions() {
    let ns = Netns::new();
    let dir = tempdir("realtime");
    let (out, log) = (dir.join("out"), dir.join("launch.log"));
    let launch = data("noisy_short_launch.yaml");
    let args = [
        "launch",
        launch.to_str().unwrap(),
        "--mode",
        "realtime",
        "--keep-going",
        "--periods",
        "100000",
        "--out",
        out.to_str().unwrap(),
    ];
    let child = start(&ns, &args, &log);
    wait_for(&log, "tank1.sensor RAISED", Duration::from_secs(120));
    // SAFETY: kill(2) on a pid read from the namespace's process list.
    assert_eq!(unsafe { libc::kill(node_pid(&ns, "mcu"), libc::SIGKILL) }, 0);
    wait_for(&log, "STALE", Duration::from_secs(30));
    std::thread::sleep(Duration::from_secs(2));
    // SAFETY: as above; the launcher is the namespace's `wncs-node launch` process.
    assert_eq!(unsafe { libc::kill(launcher_pid(&ns), libc::SIGINT) }, 0);
    let code = wait(child, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(code, Some(1), "{text}");
    let s = summary(&out);
    assert_eq!((s["complete"].clone(), s["failed_node"].clone()), (false.into(), "mcu".into()), "{s}");
    assert_eq!(s["conditions_ok"], false, "{s}");
    let mcu = &s["estimators"][0];
    assert_eq!(mcu["estimator"], "mcu", "{s}");
    assert_eq!(mcu["went_stale"], true, "{s}");
    assert!(mcu["periods_missed"].as_u64().is_some_and(|n| n > 10), "{s}");
}
