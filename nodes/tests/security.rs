//! DDS Security (wncs_nodes::security, docs/security.md): a secured lockstep run equals the
//! unsecured run bit for bit; forged sensor samples from a participant without credentials,
//! or from one whose enclave may not write the topic, never reach the run; credentials that
//! are from another CA, expired, tampered with or missing stop the node with the file named.

mod common;

use common::{data, forged_bag, Netns};
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::Duration;

fn exe() -> &'static Path {
    Path::new(env!("CARGO_BIN_EXE_wncs-node"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A lockstep launch file `name` in `dir` for nodes/tests/data/noisy_short.yaml, with
/// `extra` appended under `launch:`. Every pair of secured participants authenticates
/// before the suite is ready: with several suites on two cores that took up to a minute
/// here, so the clock waits for two.
fn launch_file(dir: &Path, name: &str, extra: &str) -> PathBuf {
    let file = dir.join(name);
    let scenario = data("noisy_short.yaml");
    let text =
        format!("launch:\n  scenario: {}\n  mode: lockstep\n  ready_timeout_s: 120\n{extra}", scenario.display());
    std::fs::write(&file, text).unwrap();
    file
}

/// The tests that run suites, one at a time (their start-up is CPU-bound).
static ONE_SUITE: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// A keystore `ks` in `dir` with the enclaves of `launch`'s suite, made by the CLI.
fn keystore(dir: &Path, name: &str, launch: &Path) -> PathBuf {
    let ks = dir.join(name);
    for args in [
        vec!["security", "create-keystore", ks.to_str().unwrap()],
        vec!["security", "create-enclaves", ks.to_str().unwrap(), "--launch", launch.to_str().unwrap()],
    ] {
        let o = std::process::Command::new(exe()).args(&args).output().unwrap();
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    ks
}

/// A secured launch file (keystore `ks`, in `dir`) and its keystore.
fn secured(dir: &Path) -> (PathBuf, PathBuf) {
    let file = launch_file(dir, "secured.launch.yaml", "  security:\n    keystore: ks\n");
    (file.clone(), keystore(dir, "ks", &file))
}

/// The trace.csv of `launch` run (with `args`) in `ns`, into `out`.
fn run(ns: &Netns, launch: &Path, out: &Path, args: &[&str]) -> (Vec<u8>, String) {
    let mut all = vec!["launch", launch.to_str().unwrap(), "--out", out.to_str().unwrap(), "--periods", "600"];
    all.extend(args);
    let o = ns.run_launch(exe(), &all, Duration::from_secs(400));
    let log = stderr(&o);
    assert!(o.status.success(), "{all:?}: {log}");
    (std::fs::read(out.join("trace.csv")).unwrap(), log)
}

/// Secured, one process per node and composed with intra-process delivery, the run is the
/// unsecured run bit for bit; every node says which enclave it runs as.
#[test]
fn a_secured_run_equals_the_unsecured_run() {
    let _one = ONE_SUITE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let plain = launch_file(dir.path(), "plain.launch.yaml", "");
    let (file, _) = secured(dir.path());
    let ns = Netns::new();
    let (alone, _) = run(&ns, &plain, &dir.path().join("plain"), &[]);
    let (per_node, log) = run(&ns, &file, &dir.path().join("secured"), &[]);
    assert!(per_node == alone, "the secured run's trace differs from the unsecured run's");
    for node in ["clock", "tank1", "pump2", "coordinator1", "mcu", "supervisor"] {
        assert!(log.contains(&format!("[security] enclave /{node} of ")), "{node}: {log}");
    }
    let (intra, log) = run(&ns, &file, &dir.path().join("intra"), &["--intra-process"]);
    assert!(intra == alone, "the secured intra-process run's trace differs");
    assert!(log.contains("[security] enclave /composed of "), "{log}");
    // Composed over DDS is refused: RustDDS 0.15.1 does not deliver within a secured
    // participant.
    let o = ns.run(exe(), &["launch", file.to_str().unwrap(), "--composed"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--composed: a composed suite under DDS Security needs intra-process delivery"));
}

/// Forged /tank1/level samples played beside a secured run, by a player without
/// credentials and by one holding the `/operator` enclave (which may not write
/// `/tank1/level`), never reach a node: the trace is the trace without the player, and the
/// run isolation of the nodes has nothing to drop (security refused the writer first).
#[test]
fn forged_samples_never_reach_a_secured_run() {
    let _one = ONE_SUITE.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let (file, ks) = secured(dir.path());
    let bag = forged_bag(dir.path(), 60_000);
    let ns = Netns::new();
    let (alone, _) = run(&ns, &file, &dir.path().join("alone"), &[]);

    // No credentials: the player's participant is unauthenticated. At a fifth of the bag's
    // pace (300 s) it outlasts a secured start-up on a loaded machine.
    let mut player = ns
        .command(exe())
        .args(["play", bag.to_str().unwrap(), "--delay", "0.5", "--rate", "0.2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    let (beside, log) = run(&ns, &file, &dir.path().join("beside"), &[]);
    let still_playing = player.try_wait().unwrap().is_none();
    let _ = player.kill();
    let _ = player.wait();
    assert!(still_playing, "the unauthenticated player played through the run");
    assert!(beside == alone, "an unauthenticated writer changed the secured run's trace");
    assert!(!log.contains("dropping samples on /tank1/level"), "its samples reached a node: {log}");

    // The operator's enclave: RustDDS refuses to create the writer.
    let o = ns
        .command(exe())
        .args(["play", bag.to_str().unwrap(), "--delay", "0"])
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", "Enforce")
        .env("ROS_SECURITY_KEYSTORE", &ks)
        .env("ROS_SECURITY_ENCLAVE_OVERRIDE", "/operator")
        .output()
        .unwrap();
    let log = stderr(&o);
    assert!(!o.status.success(), "{log}");
    assert!(log.contains("[security] enclave /operator of "), "{log}");
    assert!(log.contains("not allowed by security") && log.contains("rt/tank1/level"), "{log}");
}

/// `wncs-node node --launch FILE --node NODE` in `ns`: it must exit 2 before it waits for
/// any peer, with `expected` in its message.
fn refused(ns: &Netns, file: &Path, node: &str, expected: &[&str]) {
    let o = ns
        .run_within(exe(), &["node", "--launch", file.to_str().unwrap(), "--node", node], Duration::from_secs(30))
        .unwrap_or_else(|| panic!("{node} waited instead of refusing its credentials"));
    let log = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{node}: {log}");
    for e in expected {
        assert!(log.contains(e), "{node}: `{e}` not in: {log}");
    }
}

/// A certificate from another CA, an expired one, a permissions document changed after
/// signing and a missing key stop their node (exit 2) naming the file; bad ROS_SECURITY_*
/// values name the variable; under Permissive a missing enclave runs without security.
#[test]
fn bad_credentials_are_refused_naming_the_file() {
    use wncs_nodes::security::keystore::{Keystore, Validity};
    use wncs_nodes::security::policy::Grant;
    let dir = tempfile::tempdir().unwrap();
    let (file, ks) = secured(dir.path());
    let other = keystore(dir.path(), "other", &file);
    let enclave = |name: &str| ks.join("enclaves").join(name);
    for f in ["cert.pem", "key.pem"] {
        std::fs::copy(other.join("enclaves/tank1").join(f), enclave("tank1").join(f)).unwrap();
    }
    let launch = wncs_nodes::launch::Launch::load(&file, &Default::default()).unwrap();
    let now = chrono_now();
    let past = Validity { not_before: now - 2 * 86_400, not_after: now - 86_400 };
    let tank2 = launch.suite.role("tank2").unwrap();
    Keystore::open(&ks).unwrap().create_enclave(&Grant::node(&launch.suite, tank2), past).unwrap();
    let permissions = enclave("pump1").join("permissions.p7s");
    let text = std::fs::read_to_string(&permissions).unwrap().replace("rt/pump1/flow", "rt/tank1/level");
    std::fs::write(&permissions, text).unwrap();
    std::fs::remove_file(enclave("mcu").join("key.pem")).unwrap();

    use std::os::unix::fs::PermissionsExt as _;
    let mode = |p: PathBuf| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(enclave("clock").join("key.pem")), 0o600, "a private key is its owner's only");
    assert_eq!(mode(enclave("tank2").join("key.pem")), 0o600, "also when its enclave is made again");
    assert_eq!(mode(ks.join("private/ca.key.pem")), 0o600);
    assert_eq!(mode(ks.join("private")), 0o700);

    let ns = Netns::new();
    refused(&ns, &file, "tank1", &["enclaves/tank1/cert.pem", "is not signed by the identity CA", "another CA"]);
    refused(&ns, &file, "tank2", &["enclaves/tank2/cert.pem", "CN=/tank2 expired on"]);
    refused(&ns, &file, "pump1", &["enclaves/pump1/permissions.p7s", "signature does not verify"]);
    refused(&ns, &file, "mcu", &["enclaves/mcu/key.pem", "enclave /mcu has no"]);
    // The clock's enclave is intact: it gets past its credentials (and waits for peers).
    assert!(ns
        .run_within(exe(), &["node", "--launch", file.to_str().unwrap(), "--node", "clock"], Duration::from_secs(3))
        .is_none());

    let plain = launch_file(dir.path(), "plain.launch.yaml", "");
    for (var, value) in [("ROS_SECURITY_ENABLE", "yes"), ("ROS_SECURITY_STRATEGY", "enforce")] {
        let o = ns
            .command(exe())
            .args(["record", "--launch", plain.to_str().unwrap(), "--out", "/nonexistent/bag", "--duration", "1"])
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_KEYSTORE", &ks)
            .env(var, value)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{var}={value}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("{var}: `{value}` is not")), "{}", stderr(&o));
    }
    std::fs::remove_dir_all(enclave("recorder")).unwrap();
    let permissive =
        launch_file(dir.path(), "permissive.launch.yaml", "  security:\n    keystore: ks\n    strategy: Permissive\n");
    let bag = dir.path().join("bag");
    let o = ns.run(
        exe(),
        &["record", "--launch", permissive.to_str().unwrap(), "--out", bag.to_str().unwrap(), "--duration", "1"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).contains("enclave /recorder has no") && stderr(&o).contains("running without security"));
}

/// Now in Unix seconds.
fn chrono_now() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_secs() as i64
}
