//! `wncs design --scenario FILE --json` (DESIGN.md section 6): the JSON keys of the contract,
//! and exit code 2 naming the field for a bad scenario.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn wncs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wncs")).args(args).output().expect("wncs runs")
}

/// A design scenario in a fresh directory under the target's tmp dir, with absolute plant and
/// schedule paths.
fn scenario(name: &str, body: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli_design");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(format!("{name}.yaml"));
    let plants = root().join("params/plants");
    let schedule = root().join("params/schedules/sampling.yaml");
    let text = format!(
        "design:\n  plant: {}\n  schedule: {}\n{body}",
        plants.join("three_tank.yaml").display(),
        schedule.display()
    );
    std::fs::write(&path, text).unwrap();
    path
}

const KEYS: [&str; 10] =
    ["status", "gamma", "l", "v", "spectral_radius", "l2_gain", "worst_margin", "feasp_t", "solve_seconds", "error"];

/// The thesis's printed gains (Section 6.3.1) through the CLI: exit 0, every key of the
/// contract, and the exact l2 gain of tests/design.rs (37983, relative 1e-3) beside the
/// claimed 3.18.
#[test]
fn design_json_has_the_contract_keys() {
    let path = scenario("printed", "  residuals: non_shared\n  method: printed\n");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in KEYS {
        assert!(v.get(key).is_some(), "key `{key}` missing: {v}");
    }
    assert_eq!(v["status"], "printed");
    assert_eq!(v["l"].as_array().map(Vec::len), Some(4), "L(j) for j = 0..3");
    let l2 = v["l2_gain"].as_f64().unwrap();
    assert!((l2 - 37983.0).abs() < 1e-3 * 37983.0, "l2 gain {l2}");
}

/// The literal Theorem 2 through the CLI: `status` infeasible and `feasp_t` > 0 (measured
/// 0.3656 in tests/design.rs).
#[test]
fn design_literal_reports_infeasible_with_feasp_t() {
    let path = scenario("literal", "  residuals: non_shared\n  method: literal\n");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["status"], "infeasible", "{v}");
    assert!(v["feasp_t"].as_f64().unwrap() > 0.0, "{v}");
}

/// A bad value exits 2 and the message names the file and the field.
#[test]
fn design_bad_scenario_exits_2_naming_the_field() {
    let path = scenario("bad_gamma", "  residuals: non_shared\n  method: reformulated\n  gamma: -1.0\n");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("design.gamma") && err.contains("bad_gamma.yaml"), "{err}");
    let path = scenario("bad_key", "  residuals: sometimes\n  method: reformulated\n");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("design.residuals"));
}

/// `method: structured` through the CLI on a chain of three tanks (sensor faults, shared
/// residuals): exit 0, `method` structured, status feasible with the exact l2 gain at most
/// gamma, and PSD cones split by the chordal decomposition (more than the six LMIs, none
/// larger than 18 rows); `--verbose` prints their orders. `lyapunov` without `structured`
/// exits 2 naming the field.
#[test]
fn design_structured_on_a_chain() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("cli_design");
    std::fs::create_dir_all(&dir).unwrap();
    let plant = dir.join("chain3.yaml");
    std::fs::write(&plant, "plant:\n  kind: tank_chain\n  tanks: 3\n  faults:\n    sensor: {gain: 2.5}\n").unwrap();
    let file = |name: &str, method: &str| {
        let path = dir.join(format!("{name}.yaml"));
        let text = format!("design:\n  plant: {}\n  residuals: shared\n{method}", plant.display());
        std::fs::write(&path, text).unwrap();
        path
    };
    let path = file("structured", "  method: structured\n  lyapunov: block_diagonal\n");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap(), "--json"]);
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((&v["method"], &v["status"]), (&Value::from("structured"), &Value::from("feasible")), "{v}");
    let (gamma, l2) = (v["gamma"].as_f64().unwrap(), v["l2_gain"].as_f64().unwrap());
    assert!(l2 <= gamma && v["spectral_radius"].as_f64().unwrap() < 1.0, "{v}");
    let cones: Vec<u64> = v["psd_cones"].as_array().unwrap().iter().map(|c| c.as_u64().unwrap()).collect();
    assert!(cones.len() > 6 && cones[0] <= 18, "{cones:?}");
    let out = wncs(&["design", "--scenario", path.to_str().unwrap(), "--verbose"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("structured design") && text.contains("PSD cones: "), "{text}");
    let bad = file("lyapunov_without_structured", "  method: reformulated\n  lyapunov: coupled\n");
    let out = wncs(&["design", "--scenario", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("design.lyapunov"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
