//! Run isolation (DESIGN.md section 3, `wncs_nodes::runtime::Members`): a run's nodes take
//! samples only from the writers of their own run. Two suites on one domain run as if
//! alone, or the second refuses to start naming the foreign writer; forged samples played
//! from a bag beside a run are dropped and counted, and the run's trace is unchanged. The
//! refusal and the forged samples are checked over Zenoh too.

mod common;

use common::{data, forged_bag, Netns};
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::time::Duration;

fn exe() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_wncs-node"))
}

/// A launch file in `dir` for the scenario `scenario` of nodes/tests/data whose clock gives
/// up on nodes not ready after 5 s: a start caught by RustDDS's start-up deadlock
/// (docs/nodes-notes.md) is then started again within seconds, while the other suite still
/// runs.
fn launch_file(dir: &Path, scenario: &str) -> PathBuf {
    let file = dir.join(format!("{scenario}.launch.yaml"));
    let text = format!("launch:\n  scenario: {}\n  mode: lockstep\n  ready_timeout_s: 5\n", data(scenario).display());
    std::fs::write(&file, text).unwrap();
    file
}

/// `wncs-node SUBCOMMAND FILE --out DIR ARGS` in `ns`, started (its stderr piped).
fn start(ns: &Netns, command: &[&str], file: &Path, out: &Path, args: &[&str]) -> Child {
    ns.command(exe())
        .args(command)
        .args([file.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("ip netns exec runs")
}

const LAUNCH: &[&str] = &["launch"];
const COMPOSED: &[&str] = &["composed", "--launch"];

/// Waits for `child` (at most `limit`; killed after that and the test fails).
fn wait(child: Child, limit: Duration) -> Output {
    let (tx, rx) = std::sync::mpsc::channel();
    let pid = child.id();
    std::thread::spawn(move || tx.send(child.wait_with_output().expect("the launch's output")));
    rx.recv_timeout(limit).unwrap_or_else(|_| {
        let _ = std::process::Command::new("kill").args(["-KILL", &pid.to_string()]).status();
        panic!("a launch still running after {limit:?}")
    })
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The trace of the run that wrote `out`.
fn trace(out: &Path) -> Vec<u8> {
    std::fs::read(out.join("trace.csv")).unwrap_or_else(|e| panic!("{}: {e}", out.display()))
}

/// The trace of `scenario` run alone (launched, with `args`) in a namespace of its own.
fn solo(scenario: &str, args: &[&str]) -> Vec<u8> {
    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let file = launch_file(dir.path(), scenario);
    let run = wait(start(&ns, LAUNCH, &file, &dir.path().join("out"), args), Duration::from_secs(300));
    assert!(run.status.success(), "{scenario} alone: {}", stderr(&run));
    trace(&dir.path().join("out"))
}

/// Long enough (7 s alone in lockstep here, more beside another suite) for the two suites
/// to overlap.
const PERIODS: &[&str] = &["--periods", "1500"];

/// The centralized suite (one process per node) and the decentralized one (composed) at
/// once on one domain, both allowing foreign writers: each drops the other's samples,
/// counts and names them, and writes the trace it writes alone.
#[test]
fn two_suites_on_one_domain_run_as_if_alone() {
    let a_alone = std::thread::spawn(|| solo("noisy_short.yaml", PERIODS));
    let b_alone = solo("decentralized_short.yaml", &[PERIODS, &["--composed"]].concat());
    let a_alone = a_alone.join().unwrap();

    let ns = Netns::new();
    let dir = tempfile::tempdir().unwrap();
    let (a_file, b_file) =
        (launch_file(dir.path(), "noisy_short.yaml"), launch_file(dir.path(), "decentralized_short.yaml"));
    let (a_out, b_out) = (dir.path().join("a"), dir.path().join("b"));
    let allow = ["--allow-foreign-writers"];
    let a = start(&ns, LAUNCH, &a_file, &a_out, &[PERIODS, &allow].concat());
    let b = start(&ns, LAUNCH, &b_file, &b_out, &[PERIODS, &allow, &["--composed"]].concat());
    let (a, b) = (wait(a, Duration::from_secs(600)), wait(b, Duration::from_secs(600)));
    let (a_log, b_log) = (stderr(&a), stderr(&b));
    assert!(a.status.success(), "{a_log}");
    assert!(b.status.success(), "{b_log}");
    assert!(trace(&a_out) == a_alone, "the centralized trace changed beside the decentralized suite");
    assert!(trace(&b_out) == b_alone, "the decentralized trace changed beside the centralized suite");
    // Both suites' nodes read /tank1/level: each dropped the other's, named and counted.
    for log in [&a_log, &b_log] {
        assert!(log.contains("dropping samples on /tank1/level from writer "), "{log}");
        assert!(log.contains("dropped samples of writers not of run `"), "{log}");
    }
}

/// A router of its own in `ns` (`wncs-node router`), for the Zenoh runs of a test: the
/// launcher's would stop with the run that started it. Killed on drop.
struct Router(Child);

impl Router {
    /// Started, once it listens on 7447 (`ss` in the namespace; at most 60 s).
    fn start(ns: &Netns) -> Router {
        let router = ns.command(exe()).arg("router").stdout(Stdio::null()).stderr(Stdio::null()).spawn();
        let router = Router(router.expect("ip netns exec runs"));
        let end = std::time::Instant::now() + Duration::from_secs(60);
        let ss = ["netns", "exec", &ns.name, "ss", "-Htln", "sport", "=", ":7447"];
        let listening = || std::process::Command::new("ip").args(ss).output().is_ok_and(|o| !o.stdout.is_empty());
        while !listening() {
            assert!(std::time::Instant::now() < end, "the router did not listen on 7447 within 60 s");
            std::thread::sleep(Duration::from_millis(100));
        }
        router
    }
}

impl Drop for Router {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A suite started while another one runs on the domain over `middleware` refuses to
/// start (exit 2), naming a topic and the foreign writer; the first runs on and writes the
/// trace it writes alone.
fn second_suite_refused(middleware: &str) {
    let alone = std::thread::spawn(|| solo("noisy_short.yaml", PERIODS));
    let ns = Netns::new();
    let _router = (middleware == "zenoh").then(|| Router::start(&ns));
    let over = ["--middleware", middleware];
    let dir = tempfile::tempdir().unwrap();
    let (first_file, second_file) =
        (launch_file(dir.path(), "noisy_short.yaml"), launch_file(dir.path(), "decentralized_short.yaml"));
    let first = start(&ns, LAUNCH, &first_file, &dir.path().join("first"), &[PERIODS, &over].concat());
    std::thread::sleep(Duration::from_secs(5));
    // The composed suite straight (no launcher that would start it again), started once
    // more if RustDDS's start-up deadlock holds it (exit 3).
    let mut second = None;
    for _ in 0..3 {
        let run = wait(start(&ns, COMPOSED, &second_file, &dir.path().join("second"), &over), Duration::from_secs(120));
        if run.status.code() != Some(3) {
            second = Some(run);
            break;
        }
    }
    let second = second.expect("the second suite got past its start-up in three tries");
    let log = stderr(&second);
    assert_eq!(second.status.code(), Some(2), "{log}");
    assert!(log.contains("not started: its topics have writers that are not of this run"), "{log}");
    // A DDS writer is named by its participant's GUID prefix (RustDDS's begin with 01), a
    // Zenoh one by its session, known from the writer's liveliness token.
    let named = if middleware == "zenoh" {
        !log.contains(" (writer ?.") && log.contains(" (writer ")
    } else {
        log.contains(" (writer 01")
    };
    assert!(named, "the foreign writer is named: {log}");
    assert!(log.contains("--allow-foreign-writers"), "{log}");
    let first = wait(first, Duration::from_secs(300));
    assert!(first.status.success(), "{}", stderr(&first));
    assert!(trace(&dir.path().join("first")) == alone.join().unwrap(), "the first suite's trace changed");
}

#[test]
fn a_second_suite_is_refused_while_the_first_runs() {
    second_suite_refused("dds");
}

/// Over Zenoh a writer is known by the liveliness token its id hashes, which names its
/// session: the clock finds the other suite's writers there.
#[test]
fn a_second_suite_is_refused_while_the_first_runs_over_zenoh() {
    second_suite_refused("zenoh");
}

/// Forged sensor samples played from a bag over `middleware` beside a lockstep run (the
/// player starts first and plays through the run: 3 minutes of samples, the run alone takes
/// seconds) are dropped, named and counted: the trace is `alone`, the trace of the run
/// without the player.
fn forged_samples_dropped(middleware: &str, alone: &[u8]) {
    let ns = Netns::new();
    let _router = (middleware == "zenoh").then(|| Router::start(&ns));
    let over = ["--middleware", middleware];
    let dir = tempfile::tempdir().unwrap();
    let file = launch_file(dir.path(), "noisy_short.yaml");
    let bag = forged_bag(dir.path(), 180_000);
    let player_log = dir.path().join("player.log");
    let mut player = ns
        .command(exe())
        .args(["play", bag.to_str().unwrap(), "--delay", "0.5"])
        .args(over)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&player_log).unwrap())
        .spawn()
        .expect("ip netns exec runs");
    std::thread::sleep(Duration::from_secs(1));
    let out = dir.path().join("out");
    let run = wait(
        start(&ns, LAUNCH, &file, &out, &[&["--allow-foreign-writers"][..], &over].concat()),
        Duration::from_secs(300),
    );
    let still_playing = player.try_wait().unwrap().is_none();
    let _ = player.kill();
    let _ = player.wait();
    let log = stderr(&run);
    assert!(run.status.success(), "{log}");
    let played = std::fs::read_to_string(&player_log).unwrap_or_default();
    assert!(still_playing, "the player played through the run over {middleware}: {played}");
    assert!(trace(&out) == alone, "the forged samples changed the trace over {middleware}");
    assert!(log.contains("dropping samples on /tank1/level from writer "), "{log}");
    assert!(!log.contains("from writer ?."), "the player's session is known: {log}");
    let counted = log
        .lines()
        .filter(|l| l.contains("dropped samples of writers not of run `"))
        .filter_map(|l| l.split(": ").last()?.split(" on /tank1/level").next()?.parse::<u64>().ok())
        .max();
    assert!(counted.is_some_and(|n| n > 0), "a count of dropped /tank1/level samples: {log}");
}

/// Over DDS and over Zenoh (a lockstep trace is the same over both, `lockstep.rs`).
#[test]
fn forged_samples_from_a_bag_are_dropped_and_the_run_is_unchanged() {
    let alone = solo("noisy_short.yaml", &[]);
    forged_samples_dropped("zenoh", &alone);
    forged_samples_dropped("dds", &alone);
}
