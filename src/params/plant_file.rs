//! Plant files: `kind: coupled_lti` (3.6), `kind: three_tank` (3.17)-(3.18) or
//! `kind: tank_chain` (the `N`-tank chain of [`crate::plant::chain`]).
//! The format is documented in DESIGN.md section 6 and in `params/plants/*.yaml`.

use super::limits::{self, Range};
use super::{matrix, parse_yaml, subsystem_index, InputError, Rows};
use crate::plant::chain::TankChainParams;
use crate::plant::three_tank::{ActuatorFaultEntry, LinearisationPoint, ThreeTankParams};
use crate::plant::{CoupledPlant, Coupling, PlantError, Subsystem};
use nalgebra::{DMatrix, DVector};
use serde::Deserialize;
use std::path::Path;

/// A loaded plant description.
#[derive(Debug, Clone, PartialEq)]
pub enum PlantDescription {
    /// General coupled LTI sub-systems.
    CoupledLti(CoupledPlant),
    /// The three-tank from its physical parameters.
    ThreeTank(ThreeTankParams),
    /// An `N`-tank chain from its physical and sampling parameters.
    TankChain(TankChainParams),
}

impl PlantDescription {
    /// The coupled LTI plant (the three-tank or the chain linearised as configured).
    ///
    /// # Errors
    /// For the three-tank and the chain, a [`PlantError`] from their parameter checks.
    pub fn plant(&self) -> Result<CoupledPlant, PlantError> {
        match self {
            PlantDescription::CoupledLti(p) => Ok(p.clone()),
            PlantDescription::ThreeTank(t) => t.plant(),
            PlantDescription::TankChain(c) => c.plant(),
        }
    }

    /// The `kind` of the file.
    pub fn kind(&self) -> &'static str {
        match self {
            PlantDescription::CoupledLti(_) => "coupled_lti",
            PlantDescription::ThreeTank(_) => "three_tank",
            PlantDescription::TankChain(_) => "tank_chain",
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File<T> {
    plant: T,
}

#[derive(Deserialize)]
struct KindOnly {
    kind: Option<String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CoupledLtiSpec {
    #[allow(dead_code)]
    kind: String,
    subsystems: Vec<SubsystemSpec>,
    #[serde(default)]
    couplings: Vec<CouplingSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SubsystemSpec {
    name: String,
    t_cyc: f64,
    a: Rows,
    #[serde(default)]
    b: Option<Rows>,
    c: Rows,
    #[serde(default)]
    bd: Option<Rows>,
    #[serde(default)]
    ef: Option<Rows>,
    #[serde(default)]
    ff: Option<Rows>,
    #[serde(default)]
    affine: Option<Vec<f64>>,
    #[serde(default)]
    fault_channels: Option<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CouplingSpec {
    to: String,
    from: String,
    a: Rows,
}

fn default_three_tank() -> ThreeTankParams {
    ThreeTankParams::default()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ThreeTankSpec {
    #[allow(dead_code)]
    kind: String,
    #[serde(default = "d_cross_section")]
    cross_section: f64,
    #[serde(default = "d_pipe")]
    pipe_cross_section: f64,
    #[serde(default = "d_coef")]
    outflow_coefficients: [f64; 3],
    #[serde(default = "d_g")]
    g: f64,
    #[serde(default = "d_x0")]
    operating_point: [f64; 3],
    #[serde(default)]
    linearise_at: LinPoint,
    #[serde(default = "d_pump")]
    pump_max: [f64; 2],
    #[serde(default = "d_tcyc")]
    t_cyc: [f64; 3],
    #[serde(default)]
    faults: Option<FaultsSpec>,
}

fn d_cross_section() -> f64 {
    default_three_tank().cross_section
}
fn d_pipe() -> f64 {
    default_three_tank().pipe_cross_section
}
fn d_coef() -> [f64; 3] {
    default_three_tank().outflow_coefficients
}
fn d_g() -> f64 {
    default_three_tank().g
}
fn d_x0() -> [f64; 3] {
    default_three_tank().operating_point
}
fn d_pump() -> [f64; 2] {
    default_three_tank().pump_max
}
fn d_tcyc() -> [f64; 3] {
    default_three_tank().t_cyc
}

/// `kind: tank_chain`: every field but `tanks` and `faults` defaults to
/// [`TankChainParams::new`]'s, `pumps` names tanks (`tank1` .. `tankN`), and faults are
/// modelled only if given (as for the three-tank).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TankChainSpec {
    #[allow(dead_code)]
    kind: String,
    tanks: usize,
    cross_section: Option<f64>,
    pipe_cross_section: Option<f64>,
    pipe_coefficients: Option<Vec<f64>>,
    drain_coefficient: Option<f64>,
    g: Option<f64>,
    levels: Option<[f64; 2]>,
    pumps: Option<Vec<String>>,
    base_cycle: Option<f64>,
    multiples: Option<Vec<usize>>,
    faults: Option<ChainFaultsSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ChainFaultsSpec {
    sensor: Option<SensorFaultSpec>,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum LinPoint {
    #[default]
    OperatingPoint,
    Equilibrium,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultsSpec {
    #[serde(default)]
    sensor: Option<SensorFaultSpec>,
    #[serde(default)]
    actuator: Option<ActuatorFaultSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SensorFaultSpec {
    gain: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ActuatorFaultSpec {
    entry: Entry,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Entry {
    Flow,
    LevelRate,
}

/// Loads a plant file.
///
/// # Errors
/// An [`InputError`] naming the file and field for unreadable files, YAML errors,
/// missing or unknown fields, wrong matrix sizes and invalid parameters.
pub fn load_plant(path: &Path) -> Result<PlantDescription, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::new(path, "(file)", e))?;
    let kind: File<KindOnly> = parse_yaml(path, &text).map_err(|e| {
        if e.field == "(yaml)" {
            e
        } else {
            InputError::new(path, "plant", e.message)
        }
    })?;
    match kind.plant.kind.as_deref() {
        Some("coupled_lti") => {
            let spec: File<CoupledLtiSpec> = parse_yaml(path, &text)?;
            coupled_lti(path, spec.plant).map(PlantDescription::CoupledLti)
        }
        Some("three_tank") => {
            let spec: File<ThreeTankSpec> = parse_yaml(path, &text)?;
            let params = three_tank(spec.plant);
            check_three_tank(path, &params)?;
            params.plant().map_err(|e| plant_error(path, e))?;
            Ok(PlantDescription::ThreeTank(params))
        }
        Some("tank_chain") => {
            let spec: File<TankChainSpec> = parse_yaml(path, &text)?;
            let params = tank_chain(path, spec.plant)?;
            check_tank_chain(path, &params)?;
            params.plant().map_err(|e| plant_error(path, e))?;
            Ok(PlantDescription::TankChain(params))
        }
        Some(other) => Err(InputError::new(path, "plant.kind", format!("unknown kind `{other}`; expected {KINDS}"))),
        None => Err(InputError::new(path, "plant.kind", format!("missing; expected {KINDS}"))),
    }
}

/// The kinds [`load_plant`] reads, for its errors.
const KINDS: &str = "`coupled_lti`, `three_tank` or `tank_chain`";

fn plant_error(path: &Path, e: PlantError) -> InputError {
    let field = format!("plant.{}", e.field());
    let message = e.to_string();
    let message = message.strip_prefix(&format!("{}: ", e.field())).unwrap_or(&message).to_string();
    InputError::new(path, field, message)
}

/// The three-tank's numbers against their [`limits`] (the physics is checked by
/// [`ThreeTankParams::validate`]).
fn check_three_tank(path: &Path, p: &ThreeTankParams) -> Result<(), InputError> {
    let scalars = [
        ("cross_section", limits::CROSS_SECTION, p.cross_section),
        ("pipe_cross_section", limits::PIPE_CROSS_SECTION, p.pipe_cross_section),
        ("g", limits::GRAVITY, p.g),
    ];
    let lists: [(&str, Range, &[f64]); 4] = [
        ("outflow_coefficients", limits::OUTFLOW_COEFFICIENT, &p.outflow_coefficients),
        ("operating_point", limits::LEVEL, &p.operating_point),
        ("pump_max", limits::PUMP_FLOW, &p.pump_max),
        ("t_cyc", limits::SAMPLING_PERIOD, &p.t_cyc),
    ];
    check_numbers(path, &scalars, &lists, p.sensor_fault_gain)
}

/// The chain's numbers against their [`limits`] (the physics is checked by
/// [`TankChainParams::validate`]).
fn check_tank_chain(path: &Path, p: &TankChainParams) -> Result<(), InputError> {
    let scalars = [
        ("cross_section", limits::CROSS_SECTION, p.cross_section),
        ("pipe_cross_section", limits::PIPE_CROSS_SECTION, p.pipe_cross_section),
        ("drain_coefficient", limits::OUTFLOW_COEFFICIENT, p.drain_coefficient),
        ("g", limits::GRAVITY, p.g),
        ("base_cycle", limits::SAMPLING_PERIOD, p.base_cycle),
    ];
    let lists: [(&str, Range, &[f64]); 2] = [
        ("pipe_coefficients", limits::OUTFLOW_COEFFICIENT, &p.pipe_coefficients),
        ("levels", limits::LEVEL, &p.levels),
    ];
    check_numbers(path, &scalars, &lists, p.sensor_fault_gain)
}

/// Checks each scalar `(field, range, value)` as `plant.<field>`, each list's entries as
/// `plant.<field>[k]`, and the sensor fault gain.
fn check_numbers(
    path: &Path,
    scalars: &[(&str, Range, f64)],
    lists: &[(&str, Range, &[f64])],
    sensor_fault_gain: Option<f64>,
) -> Result<(), InputError> {
    for (field, range, v) in scalars {
        range.check(path, &format!("plant.{field}"), *v)?;
    }
    for (field, range, values) in lists {
        range.check_all(path, &format!("plant.{field}"), values)?;
    }
    if let Some(g) = sensor_fault_gain {
        limits::FAULT_GAIN.check(path, "plant.faults.sensor.gain", g)?;
    }
    Ok(())
}

fn three_tank(s: ThreeTankSpec) -> ThreeTankParams {
    let faults = s.faults.unwrap_or(FaultsSpec { sensor: None, actuator: None });
    ThreeTankParams {
        cross_section: s.cross_section,
        pipe_cross_section: s.pipe_cross_section,
        outflow_coefficients: s.outflow_coefficients,
        g: s.g,
        operating_point: s.operating_point,
        linearise_at: match s.linearise_at {
            LinPoint::OperatingPoint => LinearisationPoint::OperatingPoint,
            LinPoint::Equilibrium => LinearisationPoint::Equilibrium,
        },
        pump_max: s.pump_max,
        t_cyc: s.t_cyc,
        sensor_fault_gain: faults.sensor.map(|f| f.gain),
        actuator_faults: faults.actuator.map(|a| match a.entry {
            Entry::Flow => ActuatorFaultEntry::Flow,
            Entry::LevelRate => ActuatorFaultEntry::LevelRate,
        }),
    }
}

fn tank_chain(path: &Path, s: TankChainSpec) -> Result<TankChainParams, InputError> {
    limits::check_count(path, "plant.tanks", s.tanks as u64, 1..=limits::MAX_TANKS, "")?;
    for (k, m) in s.multiples.iter().flatten().enumerate() {
        limits::check_count(path, &format!("plant.multiples[{k}]"), *m as u64, 1..=limits::MAX_MULTIPLE, "")?;
    }
    let d = TankChainParams::new(s.tanks);
    let pumps = match s.pumps {
        Some(names) => {
            names.iter().enumerate().map(|(k, name)| tank_index(path, k, s.tanks, name)).collect::<Result<_, _>>()?
        }
        None => d.pumps,
    };
    Ok(TankChainParams {
        tanks: s.tanks,
        cross_section: s.cross_section.unwrap_or(d.cross_section),
        pipe_cross_section: s.pipe_cross_section.unwrap_or(d.pipe_cross_section),
        pipe_coefficients: s.pipe_coefficients.unwrap_or(d.pipe_coefficients),
        drain_coefficient: s.drain_coefficient.unwrap_or(d.drain_coefficient),
        g: s.g.unwrap_or(d.g),
        levels: s.levels.unwrap_or(d.levels),
        pumps,
        base_cycle: s.base_cycle.unwrap_or(d.base_cycle),
        multiples: s.multiples.unwrap_or(d.multiples),
        sensor_fault_gain: s.faults.and_then(|f| f.sensor).map(|f| f.gain),
    })
}

/// The 0-based index of `tank{k}` in a chain of `tanks`, for `plant.pumps[entry]`.
fn tank_index(path: &Path, entry: usize, tanks: usize, name: &str) -> Result<usize, InputError> {
    match name.strip_prefix("tank").and_then(|k| k.parse::<usize>().ok()) {
        Some(k) if (1..=tanks).contains(&k) && name == format!("tank{k}") => Ok(k - 1),
        _ => Err(InputError::new(
            path,
            format!("plant.pumps[{entry}]"),
            format!("no tank is named `{name}` (the chain has tank1 .. tank{tanks})"),
        )),
    }
}

fn coupled_lti(path: &Path, spec: CoupledLtiSpec) -> Result<CoupledPlant, InputError> {
    let mut subsystems = Vec::with_capacity(spec.subsystems.len());
    for (k, s) in spec.subsystems.iter().enumerate() {
        let field = |name: &str| format!("plant.subsystems[{k}].{name}");
        // The name is the sub-system's node and the first part of its topics.
        let mut chars = s.name.chars();
        if !(chars.next().is_some_and(|c| c.is_ascii_alphabetic())
            && chars.all(|c| c.is_ascii_alphanumeric() || c == '_'))
        {
            return Err(InputError::new(
                path,
                field("name"),
                format!("`{}` is not a ROS name: a letter, then letters, digits or `_`", s.name),
            ));
        }
        limits::SAMPLING_PERIOD.check(path, &field("t_cyc"), s.t_cyc)?;
        let a = matrix(path, &field("a"), &s.a)?;
        let c = matrix(path, &field("c"), &s.c)?;
        let (n, m) = (a.nrows(), c.nrows());
        let opt = |name: &str, rows: &Option<Rows>, default_rows: usize, default_cols: usize| match rows {
            Some(r) => matrix(path, &field(name), r),
            None => Ok(DMatrix::zeros(default_rows, default_cols)),
        };
        let b = opt("b", &s.b, n, 0)?;
        let bd = opt("bd", &s.bd, n, 0)?;
        let n_faults = [&s.ef, &s.ff].iter().find_map(|r| r.as_ref().and_then(|r| r.first().map(Vec::len)));
        let n_faults = n_faults.unwrap_or(0);
        let ef = opt("ef", &s.ef, n, n_faults)?;
        let ff = opt("ff", &s.ff, m, n_faults)?;
        if let Some(affine) = &s.affine {
            limits::MATRIX_ENTRY.check_all(path, &field("affine"), affine)?;
        }
        let affine = s.affine.clone().map_or_else(|| DVector::zeros(n), DVector::from_vec);
        let channels = s
            .fault_channels
            .clone()
            .unwrap_or_else(|| (0..ef.ncols()).map(|c| format!("{}.f{}", s.name, c + 1)).collect());
        subsystems.push(
            Subsystem::new(s.name.clone(), s.t_cyc, a, b, c)
                .with_bd(bd)
                .with_faults(ef, ff, channels)
                .with_affine(affine),
        );
    }
    let names: Vec<String> = spec.subsystems.iter().map(|s| s.name.clone()).collect();
    let mut couplings = Vec::with_capacity(spec.couplings.len());
    for (k, c) in spec.couplings.iter().enumerate() {
        let field = |name: &str| format!("plant.couplings[{k}].{name}");
        couplings.push(Coupling {
            to: subsystem_index(path, &field("to"), &names, &c.to)?,
            from: subsystem_index(path, &field("from"), &names, &c.from)?,
            a: matrix(path, &field("a"), &c.a)?,
        });
    }
    CoupledPlant::new(subsystems, couplings).map_err(|e| plant_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_str(text: &str) -> Result<PlantDescription, InputError> {
        let dir = std::env::temp_dir().join(format!("wncs-plant-{}-{}", std::process::id(), text.len()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.yaml");
        std::fs::write(&path, text).unwrap();
        let r = load_plant(&path);
        std::fs::remove_dir_all(&dir).unwrap();
        r
    }

    const TWO: &str = "plant:\n  kind: coupled_lti\n  subsystems:\n    - {name: s1, t_cyc: 0.008, a: [[-1.0]], b: [[1.0]], c: [[1.0]]}\n    - {name: s2, t_cyc: 0.012, a: [[-2.0, 0.1], [0.0, -1.0]], c: [[1.0, 0.0]]}\n  couplings:\n    - {to: s1, from: s2, a: [[0.1, 0.0]]}\n";

    #[test]
    fn coupled_lti_loads() {
        let PlantDescription::CoupledLti(p) = load_str(TWO).unwrap() else { panic!("kind") };
        assert_eq!(p.len(), 2);
        assert_eq!(p.subsystems()[1].q(), 0);
        assert_eq!(p.coupling(0, 1).unwrap().shape(), (1, 2));
    }

    #[test]
    fn missing_field_is_named() {
        let err = load_str(&TWO.replace(", c: [[1.0, 0.0]]", "")).unwrap_err();
        assert_eq!(err.field, "plant.subsystems[1]");
        assert!(err.message.contains("missing field `c`"), "{err}");
    }

    #[test]
    fn wrong_size_is_named() {
        let err = load_str(&TWO.replace("a: [[0.1, 0.0]]", "a: [[0.1]]")).unwrap_err();
        assert_eq!(err.field, "plant.couplings[0].a");
        let err = load_str(&TWO.replace("b: [[1.0]]", "b: [[1.0], [2.0]]")).unwrap_err();
        assert_eq!(err.field, "plant.subsystems[0].b");
        let err = load_str(&TWO.replace("[[-2.0, 0.1], [0.0, -1.0]]", "[[-2.0, 0.1], [0.0]]")).unwrap_err();
        assert_eq!(err.field, "plant.subsystems[1].a");
        assert!(err.message.contains("row 1 has 1 entries"), "{err}");
    }

    #[test]
    fn a_name_that_is_not_a_ros_name_is_refused() {
        for bad in ["1s", "s-1", "s 1", "\"\""] {
            let e = load_str(&TWO.replacen("name: s1", &format!("name: {bad}"), 1)).unwrap_err();
            assert_eq!(e.field, "plant.subsystems[0].name", "{bad}");
            assert!(e.message.contains("not a ROS name"), "{bad}: {}", e.message);
        }
    }

    #[test]
    fn unknown_names_and_fields_are_named() {
        let err = load_str(&TWO.replace("from: s2", "from: s9")).unwrap_err();
        assert_eq!(err.field, "plant.couplings[0].from");
        let err = load_str(&TWO.replace("t_cyc: 0.008,", "t_cyc: 0.008, tcyc: 1,")).unwrap_err();
        assert_eq!(err.field, "plant.subsystems[0].tcyc");
        assert!(err.message.contains("unknown field `tcyc`"), "{err}");
        let err = load_str("plant:\n  kind: pendulum\n").unwrap_err();
        assert_eq!(err.field, "plant.kind");
    }

    #[test]
    fn three_tank_loads_with_defaults_and_checks_physics() {
        let PlantDescription::ThreeTank(t) = load_str("plant:\n  kind: three_tank\n").unwrap() else { panic!() };
        assert_eq!(t, ThreeTankParams { sensor_fault_gain: None, ..ThreeTankParams::default() });
        let err = load_str("plant:\n  kind: three_tank\n  g: -1\n").unwrap_err();
        assert_eq!(err.field, "plant.g");
        let err = load_str("plant:\n  kind: three_tank\n  operating_point: [0.3, 0.2]\n").unwrap_err();
        assert_eq!(err.field, "plant.operating_point");
    }

    /// The shipped chain file holds the defaults of its `N` (its comments say so) with
    /// sensor faults; a file of `tanks` alone holds them without.
    #[test]
    fn tank_chain_loads_with_defaults() {
        let shipped = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/plants/tank_chain.yaml");
        let PlantDescription::TankChain(c) = load_plant(&shipped).unwrap() else { panic!("kind") };
        assert_eq!(c, TankChainParams::new(6));
        let PlantDescription::TankChain(c) = load_str("plant:\n  kind: tank_chain\n  tanks: 4\n").unwrap() else {
            panic!("kind")
        };
        assert_eq!(c, TankChainParams { sensor_fault_gain: None, ..TankChainParams::new(4) });
        assert_eq!(PlantDescription::TankChain(c).plant().unwrap().len(), 4);
    }

    #[test]
    fn tank_chain_errors_name_the_field() {
        let chain = |rest: &str| load_str(&format!("plant:\n  kind: tank_chain\n{rest}")).unwrap_err();
        let err = chain("  levels: [0.3, 0.2]\n");
        assert_eq!(err.field, "plant");
        assert!(err.message.contains("missing field `tanks`"), "{err}");
        let err = chain("  tanks: 3\n  pumps: [tank1, tank4]\n");
        assert_eq!(err.field, "plant.pumps[1]");
        assert!(err.message.contains("`tank4`"), "{err}");
        assert_eq!(chain("  tanks: 3\n  pumps: [tank2, tank2]\n").field, "plant.pumps[1]");
        assert_eq!(chain("  tanks: 3\n  pumps: [tank01]\n").field, "plant.pumps[0]");
        assert_eq!(chain("  tanks: 3\n  levels: [0.2, 0.3]\n").field, "plant.levels");
        assert_eq!(chain("  tanks: 0\n").field, "plant.tanks");
        assert_eq!(chain("  tanks: 3\n  multiples: [1, 0]\n").field, "plant.multiples[1]");
        assert_eq!(chain("  tanks: 3\n  faults: {actuator: {entry: flow}}\n").field, "plant.faults.actuator");
    }

    #[test]
    fn yaml_syntax_error_has_location() {
        let err = load_str("plant: [\n").unwrap_err();
        assert!(err.message.contains("line"), "{err}");
    }
}
