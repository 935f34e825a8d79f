//! The `wncs model` command: the JSON contract of DESIGN.md section 6, and exit code 2
//! with a message naming the file and field for bad input (never a panic).

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

const PLANT: &str = "params/plants/three_tank.yaml";

fn wncs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_wncs"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run wncs")
}

fn json(args: &[&str]) -> Value {
    let out = wncs(args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("valid JSON")
}

/// A file in a fresh temporary directory, removed on drop.
struct TempFile(PathBuf);

impl TempFile {
    fn to_str(&self) -> Option<&str> {
        self.0.to_str()
    }
}

impl std::ops::Deref for TempFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if let Some(dir) = self.0.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

fn temp_file(name: &str, text: &str) -> TempFile {
    static N: AtomicUsize = AtomicUsize::new(0);
    let dir =
        std::env::temp_dir().join(format!("wncs-cli-{}-{}", std::process::id(), N.fetch_add(1, Ordering::SeqCst)));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    TempFile(path)
}

/// Runs `wncs model` on bad input: exit code 2, stderr naming `file` and `field`.
fn rejects(args: &[&str], file: &Path, field: &str, phrase: &str) {
    let out = wncs(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {err}");
    assert!(err.contains(&file.display().to_string()), "no file name in: {err}");
    assert!(err.contains(field), "no field `{field}` in: {err}");
    assert!(err.contains(phrase), "no `{phrase}` in: {err}");
}

#[test]
fn model_json_has_the_contract_keys() {
    let v = json(&["model", "--params", PLANT, "--schedule", "params/schedules/sampling.yaml", "--json"]);
    let scalars = v["scalars"].as_object().expect("scalars");
    let keys = [
        "a_d11", "a_d22", "a_d33", "a_d13", "a_d23", "a_d311", "a_d312", "a_d313", "a_d321", "a_d322", "b_d1", "b_d2",
        "b_dd1", "b_dd2", "b_dd3",
    ];
    assert_eq!(scalars.len(), keys.len());
    for k in keys {
        assert!(scalars[k].is_f64(), "{k}");
    }
    assert!((scalars["b_d1"].as_f64().unwrap() - 0.5195).abs() < 0.5e-4);
    assert_eq!(v["theta"], 4);
    assert!((v["t_period"].as_f64().unwrap() - 0.024).abs() < 1e-15);
    let offsets: Vec<f64> = v["units"].as_array().unwrap().iter().map(|u| u["offset"].as_f64().unwrap()).collect();
    assert_eq!(offsets.iter().map(|o| (o * 1e3).round()).collect::<Vec<_>>(), [0.0, 8.0, 12.0, 16.0]);
    assert_eq!(v["units"][0]["subsystems_updated"], serde_json::json!(["tank1", "tank2", "tank3"]));
    for key in ["a", "b", "bd", "c"] {
        assert_eq!(v["lifted"][key].as_array().unwrap().len(), 4, "lifted.{key}");
    }
    for key in ["a", "b", "bd", "c", "dd", "ef", "ff"] {
        assert_eq!(v["integrated"][key].as_array().unwrap().len(), 4, "integrated.{key}");
    }
    // A(3) row 6 of (3.21): [A_d311, A_d321, A_d33, A_d312, A_d322, A_d313].
    let row = &v["lifted"]["a"][3][5];
    assert_eq!(row[2], scalars["a_d33"]);
    assert_eq!(row[0], scalars["a_d311"]);
    // Integrated state: 6 plant + 5 scheduler rows; y_s has 3 rows in unit 0, 1 after.
    assert_eq!(v["integrated"]["a"][0].as_array().unwrap().len(), 11);
    let ys_rows: Vec<usize> = (0..4).map(|j| v["integrated"]["c"][j].as_array().unwrap().len()).collect();
    assert_eq!(ys_rows, [3, 1, 1, 1]);
}

#[test]
fn delay_and_loss_schedules_change_the_outputs() {
    let v = json(&["model", "--params", PLANT, "--schedule", "params/schedules/delay.yaml", "--json"]);
    let ys_rows: Vec<usize> = (0..4).map(|j| v["integrated"]["c"][j].as_array().unwrap().len()).collect();
    assert_eq!(ys_rows, [2, 2, 1, 1]);
    // Reading 5: the delayed y3 delivered at unit 1 carries f3.
    assert_eq!(v["integrated"]["ff"][1][1], serde_json::json!([0.0, 0.0, 2.5]));
    let v = json(&["model", "--params", PLANT, "--schedule", "params/schedules/packet_loss.yaml", "--json"]);
    let ys_rows: Vec<usize> = (0..4).map(|j| v["integrated"]["c"][j].as_array().unwrap().len()).collect();
    assert_eq!(ys_rows, [3, 0, 1, 1]);
}

#[test]
fn coupled_lti_file_and_summary() {
    let out = wncs(&["model", "--params", "params/plants/example_1.yaml"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("theta = 4"), "{text}");
    let v = json(&["model", "--params", "params/plants/example_1.yaml", "--json"]);
    assert!(v["scalars"].is_null());
    // n = 2 states x 3 samples + 1 x 2 + 1 x 1.
    assert_eq!(v["lifted"]["a"][0].as_array().unwrap().len(), 9);
}

/// The six-tank chain: rates 1, 2, 3 cycled (theta = 6 units at T_base = 7 ms), a lifted
/// state of each tank's 6 / l samples, every level sensor a fault channel.
#[test]
fn tank_chain_file() {
    let v = json(&["model", "--params", "params/plants/tank_chain.yaml", "--json"]);
    assert_eq!(v["plant"]["kind"], "tank_chain");
    assert_eq!(v["plant"]["subsystems"].as_array().unwrap().len(), 6);
    assert_eq!(v["plant"]["fault_channels"][5], "tank6.sensor");
    assert_eq!((v["theta"].as_u64(), v["t_period"].as_f64()), (Some(6), Some(0.042)));
    assert_eq!(v["lifted"]["a"][0].as_array().unwrap().len(), 2 * (6 + 3 + 2));
    let f = temp_file("chain.yaml", "plant:\n  kind: tank_chain\n  tanks: 3\n  pumps: [tank1, tank9]\n");
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.pumps[1]", "`tank9`");
}

const LTI: &str = "plant:\n  kind: coupled_lti\n  subsystems:\n    - {name: s1, t_cyc: 0.008, a: [[-1.0]], b: [[1.0]], c: [[1.0]]}\n    - {name: s2, t_cyc: 0.012, a: [[-2.0]], c: [[1.0]]}\n  couplings:\n    - {to: s1, from: s2, a: [[0.1]]}\n";

#[test]
fn missing_field_exits_2() {
    let f = temp_file("missing.yaml", &LTI.replace(", c: [[1.0]]}\n  couplings", "}\n  couplings"));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.subsystems[1]", "missing field `c`");
}

#[test]
fn wrong_matrix_size_exits_2() {
    let f = temp_file("size.yaml", &LTI.replace("b: [[1.0]]", "b: [[1.0], [0.0]]"));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.subsystems[0].b", "expected 1x1");
}

#[test]
fn non_integer_rate_ratio_exits_2() {
    let f = temp_file("rate.yaml", &LTI.replace("t_cyc: 0.012", "t_cyc: 0.0125"));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "t_slot", "sub-system `s2`: T_cyc = 0.0125 s");
    let f = temp_file("incommensurate.yaml", &LTI.replace("t_cyc: 0.008", "t_cyc: 9.973").replace("0.012", "10.009"));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "t_slot", "choose rates with a smaller LCM");
}

#[test]
fn infeasible_slots_exit_2() {
    let s = temp_file("slots.yaml", "schedule:\n  t_slot: 0.002\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.t_slot", "need 4 slots but T_cyc,min holds 2");
    let s = temp_file("cri.yaml", "schedule:\n  subsystems:\n    tank3: {t_cri: 0.02}\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.subsystems.tank3.t_cri", "exceeds its critical sampling time");
    let s = temp_file("tx.yaml", "schedule:\n  max_transmission_time: 0.0015\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.max_transmission_time", "shorter than the maximum transmission time");
}

#[test]
fn bad_schedule_entries_exit_2() {
    let s =
        temp_file("delay.yaml", "schedule:\n  scheduler:\n    delays:\n      - {subsystem: tank9, unit: 0, tau: 1}\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.scheduler.delays[0].subsystem", "no sub-system is named `tank9`");
    let s = temp_file("loss.yaml", "schedule:\n  scheduler:\n    losses:\n      - {subsystem: tank3, unit: 2}\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.scheduler.losses[0]", "not sampled at unit 2");
    let s = temp_file("typo.yaml", "schedule:\n  tslot: 0.001\n");
    let args = ["model", "--params", PLANT, "--schedule", s.to_str().unwrap()];
    rejects(&args, &s, "schedule.tslot", "unknown field");
}

#[test]
fn unreadable_and_malformed_files_exit_2() {
    let missing = Path::new("no/such/plant.yaml");
    rejects(&["model", "--params", "no/such/plant.yaml"], missing, "(file)", "No such file");
    let f = temp_file("syntax.yaml", "plant:\n  kind: 'three_tank\n");
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant", "unexpected end of stream at line 3");
    let f = temp_file("physics.yaml", "plant:\n  kind: three_tank\n  operating_point: [0.2, 0.3, 0.25]\n");
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.operating_point", "x1 > x3 > x2 > 0");
    let f = temp_file("shape.yaml", "plant: [1, 2]\n");
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant", "invalid type: sequence");
}

#[test]
fn simulate_writes_summary_and_trace() {
    let dir = temp_file("keep", "");
    let out = dir.parent().unwrap().join("run");
    let o = wncs(&[
        "simulate",
        "--scenario",
        "params/scenarios/centralized_sampling.yaml",
        "--out",
        out.to_str().unwrap(),
        "--periods",
        "9500",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    for key in ["scenario", "estimator", "gamma", "conditions_ok", "faults"] {
        assert!(!v[key].is_null(), "summary.{key}");
    }
    assert_eq!(v["estimator"], "krein_augmented");
    let f = &v["faults"][0];
    for key in [
        "channel",
        "injected",
        "estimated_amplitude",
        "rise_amplitude",
        "fall_amplitude",
        "fault_free_mean",
        "fault_free_std",
        "detection_delay_s",
        "settling_time_s",
    ] {
        assert!(f.get(key).is_some(), "faults[0].{key}");
    }
    let csv = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(csv.starts_with("t,k,j,x1,x2,x3,u1,u2,f_tank1.sensor,fhat_tank1.sensor"), "{}", &csv[..80]);
    assert_eq!(csv.lines().count(), 1 + 9500 * 4);
}

#[test]
fn gamma_min_of_the_scenario_estimator() {
    let v = json(&[
        "gamma-min",
        "--scenario",
        "params/scenarios/centralized_sampling.yaml",
        "--estimator",
        "krein",
        "--periods",
        "50",
        "--json",
    ]);
    // reset_per_period: the first period decides (tests/krein.rs pins 0.624671).
    assert!((v["gamma_min"].as_f64().unwrap() - 0.624671).abs() < 1e-6, "{v}");
    assert_eq!(v["fails_below"]["condition"], "xi_negative");
}

#[test]
fn bad_scenario_exits_2() {
    let f = temp_file("scenario.yaml", "scenario:\n  plant: ../nowhere.yaml\n  periods: 10\n  estimator: krein\n");
    rejects(
        &["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"],
        Path::new("nowhere.yaml"),
        "(file)",
        "No such file",
    );
    let text = std::fs::read_to_string("params/scenarios/centralized_sampling.yaml")
        .unwrap()
        .replace("../", &format!("{}/params/", env!("CARGO_MANIFEST_DIR")))
        .replace("channel: tank2.sensor", "channel: tank4.sensor");
    let f = temp_file("scenario.yaml", &text);
    rejects(&["gamma-min", "--scenario", f.to_str().unwrap()], &f, "scenario.faults[1].channel", "unknown channel");
    let text = text
        .replace("channel: tank4.sensor", "channel: tank2.sensor")
        .replace("relinearise: null", "relinearise: -0.1");
    let f = temp_file("scenario.yaml", &text);
    rejects(
        &["gamma-min", "--scenario", f.to_str().unwrap()],
        &f,
        "scenario.krein_augmented.relinearise",
        "must be within (0, 10] m; got -0.1",
    );
    let text = std::fs::read_to_string("params/scenarios/decentralized_sensor_shared.yaml")
        .unwrap()
        .replace("../", &format!("{}/params/", env!("CARGO_MANIFEST_DIR")))
        .replace("observer: {relinearise: null}", "observer: {relinearise: 0.0}");
    let f = temp_file("scenario.yaml", &text);
    rejects(
        &["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"],
        &f,
        "scenario.observer.relinearise",
        "must be within (0, 10] m; got 0",
    );
}

/// Issue 23's probes of extreme values: each one is refused with exit 2, naming the file,
/// the field and the accepted range (before, several ran to a summary of NaN rows and a
/// plot that never finished, or aborted allocating the trace).
#[test]
fn extreme_scenario_values_exit_2_naming_field_and_range() {
    let params = format!("{}/params/", env!("CARGO_MANIFEST_DIR"));
    let read =
        |name: &str| std::fs::read_to_string(format!("params/scenarios/{name}.yaml")).unwrap().replace("../", &params);
    let centralized = read("demo");
    let decentralized = read("decentralized_sensor_shared");
    let cases: [(&str, &str, &str, &str, &str); 14] = [
        ("demo", "process_std: 1.0e-4", "process_std: .inf", "scenario.noise.process_std", "[0, 1] m/sqrt(s); got inf"),
        ("demo", "measurement_std: 5.0e-4", "measurement_std: 1e308", "scenario.noise.measurement_std", "got 1e308"),
        ("demo", "value: 0.07", "value: 1e308", "scenario.faults[0].value", "[-10, 10] m; got 1e308"),
        ("decentralized", "value: 0.07", "value: 1e308", "scenario.faults[0].value", "[-10, 10] m"),
        (
            "demo",
            "warmup_s: 20 ",
            "initial_levels: [1e308, 0.2, 0.2]\n  warmup_s: 20 ",
            "scenario.initial_levels[0]",
            "[0, 10] m",
        ),
        (
            "demo",
            "warmup_s: 20 ",
            "initial_levels: [0.3, 1000, 0.2]\n  warmup_s: 20 ",
            "scenario.initial_levels[1]",
            "got 1000",
        ),
        ("demo", "periods: 5000 ", "periods: 1000000000000 ", "scenario.periods", "1..=1314000000"),
        ("demo", "kp: 5.0e-4", "kp: .nan", "scenario.controller.kp", "got NaN"),
        ("demo", "warmup_s: 20 ", "warmup_s: .nan ", "scenario.warmup_s", "[0, 120) s"),
        ("demo", "warmup_s: 20 ", "warmup_s: -100 ", "scenario.warmup_s", "got -100"),
        (
            "demo",
            "start_period: 1000, end_period: 3250",
            "start_period: 6000, end_period: 7000",
            "scenario.faults[0].end_period",
            "end_period <= 4999",
        ),
        (
            "demo",
            "value: 0.07, start",
            "value: 0.07, shape: intermittent, on_periods: 0, off_periods: 3, start",
            "scenario.faults[0].on_periods",
            "at least 1",
        ),
        ("demo", "gamma: 300.0", "gamma: 1.0e-300", "scenario.krein_augmented.gamma", "[1e-6, 1e9]; got 1e-300"),
        ("decentralized", "gamma: null", "gamma: 1.0e-300", "design.gamma", "[1e-6, 1e9]; got 1e-300"),
    ];
    for (base, from, to, field, phrase) in cases {
        let text = if base == "demo" { &centralized } else { &decentralized };
        assert!(text.contains(from), "{base} has no `{from}`");
        let f = temp_file("scenario.yaml", &text.replacen(from, to, 1));
        rejects(&["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"], &f, field, phrase);
    }
    let demo = temp_file("scenario.yaml", &centralized);
    let args = ["simulate", "--scenario", demo.to_str().unwrap(), "--out", "/tmp/x", "--periods", "1000000000000"];
    rejects(&args, &demo, "--periods", "1..=1314000000");
}

/// A `coupled_lti` scenario's own fields (issue 20): each bad one exits 2 naming the file,
/// the field and what is accepted. An unstable sub-system needs a PI loop; the file of
/// the other plant kind's fields is refused.
#[test]
fn bad_coupled_lti_scenarios_exit_2_naming_file_and_field() {
    let params = format!("{}/params/", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string("params/scenarios/example_1_centralized.yaml").unwrap().replace("../", &params);
    let pi = "{subsystem: s1, pi: {output: 0, setpoint: 1.0, kp: 1.0, ki: 1.0, min: -5.0, max: 5.0}}";
    let cases: [(&str, &str, &str, &str); 8] = [
        ("output: 0, setpoint: 1.0", "output: 1, setpoint: 1.0", "scenario.inputs[0].pi.output", "accepted: 0..=0"),
        ("{subsystem: s1, pi", "{subsystem: s1, input: 1, pi", "scenario.inputs[0].input", "accepted: 0..=0"),
        ("{subsystem: s1, pi", "{subsystem: s9, pi", "scenario.inputs[0].subsystem", "no sub-system is named `s9`"),
        ("ki: 1.0, min", "ki: .nan, min", "scenario.inputs[0].pi.ki", "got NaN"),
        (
            "{from_period: 0, value: 0.4}",
            "{from_period: 5, value: 0.4}",
            "scenario.inputs[1].steps[0].from_period",
            "period 0",
        ),
        ("channel: s1.sensor", "channel: s3.sensor", "scenario.faults[0].channel", "[\"s1.sensor\", \"s2.actuator\"]"),
        (
            "  warmup_s: 10",
            "  controller: {kp: 1.0, ki: 1.0}\n  warmup_s: 10",
            "scenario.controller",
            "for a tank plant",
        ),
        ("initial_state: {s1: [0.0, 0.0]", "initial_state: {s1: [0.0]", "scenario.initial_state.s1", "needs 2 values"),
    ];
    for (from, to, field, phrase) in cases {
        assert!(text.contains(from), "no `{from}`");
        let f = temp_file("scenario.yaml", &text.replacen(from, to, 1));
        rejects(&["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"], &f, field, phrase);
    }
    // An unstable s1 (A_11 = [[0.1, 0.2], [0, -0.5]]) open loop, then with its PI.
    let plant = std::fs::read_to_string("params/plants/example_1.yaml").unwrap().replace("[[-1.0, 0.2]", "[[0.1, 0.2]");
    let plant = temp_file("plant.yaml", &plant);
    let unstable = text.replace(&format!("{params}plants/example_1.yaml"), plant.to_str().unwrap());
    let f = temp_file("scenario.yaml", &unstable.replacen(pi, "{subsystem: s1, constant: 0.0}", 1));
    let args = ["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"];
    rejects(&args, &f, "scenario.inputs", "sub-system `s1` is unstable (A_ii has an eigenvalue with real part 1e-1");
    let f = temp_file("scenario.yaml", &unstable);
    let out = wncs(&[
        "simulate",
        "--scenario",
        f.to_str().unwrap(),
        "--periods",
        "100",
        "--out",
        f.with_extension("").to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    // A tank scenario with a `coupled_lti` field.
    let demo = std::fs::read_to_string("params/scenarios/demo.yaml").unwrap().replace("../", &params);
    let f = temp_file("scenario.yaml", &demo.replacen("  warmup_s: 20 ", "  inputs: []\n  warmup_s: 20 ", 1));
    rejects(&["simulate", "--scenario", f.to_str().unwrap(), "--out", "/tmp/x"], &f, "scenario.inputs", "coupled_lti");
}

/// A `--periods` that cuts a fault window off is a warning naming the fault, not an
/// error: the shorter run is written.
#[test]
fn a_shorter_run_warns_of_the_faults_it_cuts_off() {
    let dir = temp_file("keep", "");
    let out_dir = dir.parent().unwrap();
    let out = wncs(&[
        "simulate",
        "--scenario",
        "params/scenarios/demo.yaml",
        "--out",
        out_dir.to_str().unwrap(),
        "--periods",
        "1200",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("warning: params/scenarios/demo.yaml: --periods = 1200 cuts off the fault on tank1.sensor (periods 1000..=3250)"), "{err}");
    assert!(!err.contains("tank1.sensor (periods 1600"), "{err}");
    assert_eq!(err.matches("cuts off").count(), 3, "{err}");
    let summary: Value = serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["complete"], true);
    assert_eq!(summary["diverged_at_s"], Value::Null);
}

/// Plant and schedule numbers are checked against their ranges too.
#[test]
fn extreme_plant_and_schedule_values_exit_2() {
    let plant = std::fs::read_to_string(PLANT).unwrap();
    let f = temp_file("plant.yaml", &plant.replacen("g: 9.81", "g: .inf", 1));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.g", "(0, 100] m/s^2; got inf");
    let lti = "plant:\n  kind: coupled_lti\n  subsystems:\n    - {name: s1, t_cyc: 0.008, a: [[-1.0, 1e300]], b: [[1.0]], c: [[1.0, 0.0]]}\n";
    let f = temp_file("plant.yaml", lti);
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.subsystems[0].a[0][1]", "got 1e300");
    let f = temp_file("plant.yaml", &lti.replace("t_cyc: 0.008", "t_cyc: .nan").replace("1e300", "0.0"));
    rejects(&["model", "--params", f.to_str().unwrap()], &f, "plant.subsystems[0].t_cyc", "(0, 3600] s");
    let sched = temp_file("schedule.yaml", "schedule:\n  t_slot: -0.001\n");
    rejects(
        &["model", "--params", PLANT, "--schedule", sched.to_str().unwrap()],
        &sched,
        "schedule.t_slot",
        "(0, 1] s",
    );
}

/// An output directory that cannot be created is bad input like any other: exit 2, naming it.
#[test]
fn uncreatable_out_dir_exits_2() {
    let blocker = temp_file("a_file", "not a directory");
    let out = blocker.join("out");
    let scenario = "params/scenarios/centralized_sampling.yaml";
    rejects(
        &["simulate", "--scenario", scenario, "--periods", "10", "--out", out.to_str().unwrap()],
        &out,
        "(--out)",
        "cannot create it",
    );
}
