//! Scenario files (`params/scenarios/*.yaml`): the `scenario:` section of one closed-loop
//! run ([`crate::sim::scenario::Scenario`]). Paths inside a scenario are relative to the
//! scenario file; an `observer` scenario takes its gains from the `design:` section of the
//! same file ([`super::load_design_scenario`]).

use super::limits::{self, Range};
use super::lti_scenario::{self, InputSpec};
use super::{load_design_scenario, load_model, read_yaml, InputError, PlantDescription};
use crate::estimate::krein::Horizon;
use crate::estimate::krein_augmented::FaultModel;
use crate::estimate::EstimatorKind;
use crate::model::Model;
use crate::plant::operating_point::OperatingPoint;
use crate::plant::tanks::TankPlant;
use crate::sim::controller::{InputLaw, IntegralForm, PiSettings};
use crate::sim::faults::{Fault, FaultTarget, Shape};
use crate::sim::mcu::EstimatorConfig;
use crate::sim::network::RandomLoss;
use crate::sim::scenario::{Estimator, Overrides, Physics, Scenario};
use crate::sim::station::ObserverConfig;
use crate::sim::tank::{Noise, PlantKind};
use nalgebra::DVector;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    scenario: Spec,
    /// The observer's design (read by [`load_design_scenario`]).
    #[serde(default, rename = "design")]
    _design: Option<serde::de::IgnoredAny>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    #[serde(default)]
    name: Option<String>,
    plant: PathBuf,
    #[serde(default)]
    schedule: Option<PathBuf>,
    periods: u64,
    #[serde(default)]
    plant_model: Option<PlantModel>,
    #[serde(default)]
    initial_levels: Option<Vec<f64>>,
    #[serde(default)]
    warmup_s: f64,
    #[serde(default)]
    controller: Option<ControllerSpec>,
    /// Which of the two estimator blocks runs.
    estimator: EstimatorKind,
    #[serde(default)]
    krein: Option<EstimatorSpec>,
    #[serde(default)]
    krein_augmented: Option<EstimatorSpec>,
    #[serde(default)]
    observer: Option<ObserverSpec>,
    #[serde(default)]
    estimator_initial_levels: Option<Vec<f64>>,
    /// `coupled_lti`: the state of each sub-system at the start ([`lti_scenario`]).
    #[serde(default)]
    initial_state: Option<BTreeMap<String, Vec<f64>>>,
    /// `coupled_lti`: the estimators' initial state.
    #[serde(default)]
    estimator_initial_state: Option<BTreeMap<String, Vec<f64>>>,
    /// `coupled_lti`: the law of each input.
    #[serde(default)]
    inputs: Option<Vec<InputSpec>>,
    #[serde(default)]
    noise: Option<NoiseSpec>,
    #[serde(default)]
    random_loss: Option<LossSpec>,
    #[serde(default)]
    faults: Vec<FaultSpec>,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum PlantModel {
    #[default]
    Nonlinear,
    Linear,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ControllerSpec {
    kp: f64,
    ki: f64,
    #[serde(default)]
    integral: Integral,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Integral {
    #[default]
    PerSecond,
    PerUpdate,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum HorizonSpec {
    #[default]
    Continuous,
    ResetPerPeriod,
}

fn one() -> f64 {
    1.0
}

#[derive(Deserialize, Clone)]
#[serde(deny_unknown_fields)]
struct EstimatorSpec {
    gamma: f64,
    #[serde(default)]
    horizon: HorizonSpec,
    #[serde(default = "one")]
    pi0: f64,
    #[serde(default = "one")]
    pi0_fault: f64,
    #[serde(default)]
    fault_weight: Option<f64>,
    #[serde(default = "one")]
    fault_leak: f64,
    #[serde(default = "one")]
    process_weight: f64,
    #[serde(default = "one")]
    measurement_weight: f64,
    #[serde(default)]
    relinearise: Option<f64>,
}

/// `scenario.observer`: settings of the decentralized observer beyond its design.
#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ObserverSpec {
    #[serde(default)]
    relinearise: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct NoiseSpec {
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    process_std: f64,
    #[serde(default)]
    measurement_std: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LossSpec {
    probability: f64,
    #[serde(default)]
    seed: u64,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum ShapeSpec {
    Step,
    Ramp,
    Intermittent,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultSpec {
    channel: String,
    #[serde(default = "step")]
    shape: ShapeSpec,
    value: f64,
    start_period: u64,
    end_period: u64,
    #[serde(default)]
    on_periods: Option<u64>,
    #[serde(default)]
    off_periods: Option<u64>,
}

fn step() -> ShapeSpec {
    ShapeSpec::Step
}

fn check(path: &Path, field: &str, ok: bool, message: &str) -> Result<(), InputError> {
    if ok {
        Ok(())
    } else {
        Err(InputError::new(path, field, message))
    }
}

/// The centralized estimator of block `scenario.<kind>`.
fn centralized(
    path: &Path,
    kind: EstimatorKind,
    e: Option<&EstimatorSpec>,
    initial_states: Option<Vec<DVector<f64>>>,
) -> Result<EstimatorConfig, InputError> {
    let block = kind.name();
    let e = e.ok_or_else(|| {
        InputError::new(path, format!("scenario.{block}"), "missing: the settings of the chosen estimator")
    })?;
    let field = |name: &str| format!("scenario.{block}.{name}");
    limits::GAMMA.check(path, &field("gamma"), e.gamma)?;
    limits::PI0.check(path, &field("pi0"), e.pi0)?;
    limits::PI0.check(path, &field("pi0_fault"), e.pi0_fault)?;
    limits::FAULT_LEAK.check(path, &field("fault_leak"), e.fault_leak)?;
    let weight =
        limits::WEIGHT.check(path, &field("fault_weight"), e.fault_weight.unwrap_or(FaultModel::default().weight))?;
    limits::WEIGHT.check(path, &field("process_weight"), e.process_weight)?;
    limits::WEIGHT.check(path, &field("measurement_weight"), e.measurement_weight)?;
    if let Some(t) = e.relinearise {
        limits::RELINEARISE.check(path, &field("relinearise"), t)?;
    }
    Ok(EstimatorConfig {
        kind,
        gamma: e.gamma,
        horizon: match e.horizon {
            HorizonSpec::Continuous => Horizon::Continuous,
            HorizonSpec::ResetPerPeriod => Horizon::ResetPerPeriod,
        },
        pi0: e.pi0,
        pi0_fault: e.pi0_fault,
        fault: FaultModel { weight, leak: e.fault_leak },
        initial_states,
        process_weight: e.process_weight,
        measurement_weight: e.measurement_weight,
        relinearise: e.relinearise,
    })
}

/// The observer of the file's `design:` section, on the scenario's plant and schedule.
fn observer(
    path: &Path,
    (plant_file, schedule_file): (&Path, Option<&Path>),
    printed_gains: bool,
    initial_states: Option<Vec<DVector<f64>>>,
    spec: Option<&ObserverSpec>,
) -> Result<ObserverConfig, InputError> {
    let relinearise = spec.and_then(|o| o.relinearise);
    if let Some(t) = relinearise {
        limits::RELINEARISE.check(path, "scenario.observer.relinearise", t)?;
    }
    let design = load_design_scenario(path)?;
    let same = |a: &Path, b: &Path| a == b || a.canonicalize().ok().is_some_and(|a| b.canonicalize().ok() == Some(a));
    let same_schedule = match (schedule_file, design.schedule_file.as_deref()) {
        (Some(a), Some(b)) => same(a, b),
        (a, b) => a.is_none() && b.is_none(),
    };
    if !same(plant_file, &design.plant_file) || !same_schedule {
        return Err(InputError::new(
            path,
            "scenario.plant",
            "the observer runs the design's model: `scenario.plant` and `scenario.schedule` must name the files of \
             `design.plant` and `design.schedule`",
        ));
    }
    let gains = if printed_gains { design.printed_gains() } else { design.gains() }
        .map_err(|e| InputError::new(path, "design", format!("no observer gains: {e}")))?;
    let method = if printed_gains { "printed" } else { design.method.name() };
    Ok(ObserverConfig { design, gains, method, initial_states, relinearise })
}

/// Where the fault on `channel` acts: a tank's sensor or pump, or a channel of a
/// `coupled_lti` plant by its name in the plant file.
fn fault_target(path: &Path, field: String, channel: &str, s: &Scenario) -> Result<FaultTarget, InputError> {
    let Some(tanks) = s.tanks() else {
        let channels = s.model.plant.fault_channels();
        return channels.iter().position(|c| c == channel).map(FaultTarget::Channel).ok_or_else(|| {
            InputError::new(
                path,
                field,
                format!("unknown channel `{channel}`; the plant's fault channels are {channels:?}"),
            )
        });
    };
    FaultTarget::parse(channel, &tanks.network).ok_or_else(|| {
        let pumped: Vec<String> = tanks.network.pumps.iter().map(|p| format!("tank{}", p.tank + 1)).collect();
        InputError::new(
            path,
            field,
            format!(
                "unknown channel `{channel}`; use tank1..{}.sensor or {}.actuator (the tanks with a pump)",
                tanks.tanks(),
                pumped.join("|")
            ),
        )
    })
}

/// The faults `specs` (`scenario.faults`, or `list` of another file) of scenario `s`,
/// each on one of its channels with its window inside the run, its value within the range
/// of its kind and its shape complete.
fn faults(path: &Path, list: &str, specs: &[FaultSpec], s: &Scenario) -> Result<Vec<Fault>, InputError> {
    let periods = s.periods;
    let mut faults = Vec::with_capacity(specs.len());
    for (k, f) in specs.iter().enumerate() {
        let field = |name: &str| format!("{list}[{k}].{name}");
        let target = fault_target(path, field("channel"), &f.channel, s)?;
        check(path, &field("end_period"), f.end_period >= f.start_period, "must be >= start_period")?;
        check(
            path,
            &field("end_period"),
            f.end_period < periods,
            &format!("the window must end inside the run of {} periods (end_period <= {})", periods, periods - 1),
        )?;
        let values = match target {
            FaultTarget::Sensor(_) => limits::SENSOR_FAULT,
            FaultTarget::Actuator(_) => limits::ACTUATOR_FAULT,
            FaultTarget::Channel(_) => limits::CHANNEL_FAULT,
        };
        values.check(path, &field("value"), f.value)?;
        let shape = match f.shape {
            ShapeSpec::Step => Shape::Step,
            ShapeSpec::Ramp => Shape::Ramp,
            ShapeSpec::Intermittent => {
                let periods = |name: &str, v: Option<u64>| match v {
                    None => Err(InputError::new(path, field(name), "needed for `intermittent`")),
                    Some(0) => Err(InputError::new(path, field(name), "must be at least 1 period")),
                    Some(n) => Ok(n),
                };
                Shape::Intermittent {
                    on: periods("on_periods", f.on_periods)?,
                    off: periods("off_periods", f.off_periods)?,
                }
            }
        };
        faults.push(Fault {
            channel: f.channel.clone(),
            target,
            shape,
            value: f.value,
            start: f.start_period,
            end: f.end_period,
        });
    }
    Ok(faults)
}

/// The PI settings of `scenario.controller`.
fn controller(path: &Path, c: &ControllerSpec) -> Result<PiSettings, InputError> {
    Ok(PiSettings {
        kp: limits::PI_GAIN.check(path, "scenario.controller.kp", c.kp)?,
        ki: limits::PI_GAIN.check(path, "scenario.controller.ki", c.ki)?,
        integral: match c.integral {
            Integral::PerSecond => IntegralForm::PerSecond,
            Integral::PerUpdate => IntegralForm::PerUpdate,
        },
    })
}

/// What the plant's kind gives a scenario: its physics, operating point, input laws and
/// initial states, and the estimators' initial states if the file gives them.
struct PlantSide {
    physics: Physics,
    point: OperatingPoint,
    inputs: Vec<InputLaw>,
    initial_command: Vec<f64>,
    initial_states: Vec<DVector<f64>>,
    estimator_states: Option<Vec<DVector<f64>>>,
}

/// Refuses the fields of the other plant kind: `fields` are `(name, given)`.
fn refuse(path: &Path, fields: &[(&str, bool)], why: &str) -> Result<(), InputError> {
    match fields.iter().find(|(_, given)| *given) {
        Some((name, _)) => Err(InputError::new(path, format!("scenario.{name}"), why)),
        None => Ok(()),
    }
}

/// A tank plant's side: its levels, its pumps driven by the PI of `scenario.controller`
/// (or the thesis's) at their operating point.
fn tank_side(
    path: &Path,
    s: &Spec,
    tanks: TankPlant,
    three_tank: Option<crate::plant::three_tank::ThreeTankParams>,
) -> Result<PlantSide, InputError> {
    refuse(
        path,
        &[
            ("initial_state", s.initial_state.is_some()),
            ("estimator_initial_state", s.estimator_initial_state.is_some()),
            ("inputs", s.inputs.is_some()),
        ],
        "for a `coupled_lti` plant; a tank plant has `initial_levels`, `estimator_initial_levels` and `controller`",
    )?;
    let initial_levels = s.initial_levels.clone().unwrap_or_else(|| tanks.rest_levels.clone());
    for (field, levels) in [
        ("scenario.initial_levels", Some(&initial_levels)),
        ("scenario.estimator_initial_levels", s.estimator_initial_levels.as_ref()),
    ] {
        if let Some(l) = levels {
            let n = tanks.tanks();
            check(path, field, l.len() == n, &format!("needs {n} levels, one per tank; got {}", l.len()))?;
            limits::LEVEL.check_all(path, field, l)?;
        }
    }
    let as_states = |l: &[f64]| l.iter().map(|&x| DVector::from_element(1, x)).collect::<Vec<_>>();
    let settings = s.controller.as_ref().map_or(Ok(PiSettings::default()), |c| controller(path, c))?;
    Ok(PlantSide {
        point: tanks.operating_point(),
        inputs: InputLaw::tank_loops(settings, &tanks),
        initial_command: tanks.rest_flows.clone(),
        initial_states: as_states(&initial_levels),
        estimator_states: s.estimator_initial_levels.as_deref().map(as_states),
        physics: Physics::Tanks {
            tanks: Box::new(tanks),
            three_tank,
            kind: match s.plant_model.unwrap_or_default() {
                PlantModel::Nonlinear => PlantKind::Nonlinear,
                PlantModel::Linear => PlantKind::Linear,
            },
        },
    })
}

/// A `coupled_lti` plant's side: the plant itself at its zero point, its inputs' laws
/// and initial states ([`lti_scenario`]).
fn lti_side(path: &Path, s: &Spec, model: &Model) -> Result<PlantSide, InputError> {
    refuse(
        path,
        &[
            ("initial_levels", s.initial_levels.is_some()),
            ("estimator_initial_levels", s.estimator_initial_levels.is_some()),
            ("controller", s.controller.is_some()),
            ("plant_model", s.plant_model.is_some()),
        ],
        "for a tank plant; a `coupled_lti` plant has `initial_state`, `estimator_initial_state` and `inputs`",
    )?;
    let plant = &model.plant;
    let none = BTreeMap::new();
    let initial_states =
        lti_scenario::states(path, "scenario.initial_state", plant, s.initial_state.as_ref().unwrap_or(&none))?;
    let estimator_states = s
        .estimator_initial_state
        .as_ref()
        .map(|given| lti_scenario::states(path, "scenario.estimator_initial_state", plant, given))
        .transpose()?;
    let side = lti_scenario::side(path, plant, s.inputs.as_deref().unwrap_or_default(), initial_states)?;
    Ok(PlantSide {
        physics: Physics::Lti,
        point: OperatingPoint::zero(plant),
        inputs: side.inputs,
        initial_command: side.initial_command,
        initial_states: side.initial_states,
        estimator_states,
    })
}

/// Loads a scenario and builds its models; `overrides` are the command line's choices.
/// An `observer` scenario solves its design here (seconds for the reformulated LMIs).
///
/// # Errors
/// An [`InputError`] naming the scenario file (or the plant/schedule file it refers to)
/// and the field, for every invalid entry, a chosen estimator without its block, or an
/// observer design without gains.
pub fn load_scenario(path: &Path, overrides: Overrides) -> Result<Scenario, InputError> {
    let spec: File = read_yaml(path)?;
    let s = spec.scenario;
    let dir = path.parent().unwrap_or(Path::new("."));
    let plant_file = dir.join(&s.plant);
    let schedule_file = s.schedule.as_ref().map(|f| dir.join(f));
    let (description, model) = load_model(&plant_file, schedule_file.as_deref())?;
    limits::check_periods(path, "scenario.periods", s.periods, model.schedule.slots_per_period())?;
    let side = match &description {
        PlantDescription::ThreeTank(p) => tank_side(path, &s, p.tank_plant(), Some(p.clone()))?,
        PlantDescription::TankChain(c) => tank_side(path, &s, c.tank_plant(), None)?,
        PlantDescription::CoupledLti(_) => lti_side(path, &s, &model)?,
    };
    let kind = overrides.estimator.unwrap_or(s.estimator);
    let estimator = match kind {
        EstimatorKind::Krein => {
            Estimator::Krein(centralized(path, kind, s.krein.as_ref(), side.estimator_states.clone())?)
        }
        EstimatorKind::KreinAugmented => {
            Estimator::Krein(centralized(path, kind, s.krein_augmented.as_ref(), side.estimator_states.clone())?)
        }
        EstimatorKind::Observer => Estimator::Observer(Box::new(observer(
            path,
            (&plant_file, schedule_file.as_deref()),
            overrides.printed_gains,
            side.estimator_states.clone(),
            s.observer.as_ref(),
        )?)),
    };
    let relinearise = match &estimator {
        Estimator::Krein(e) => e.relinearise.map(|_| format!("scenario.{}.relinearise", e.kind.name())),
        Estimator::Observer(o) => o.relinearise.map(|_| "scenario.observer.relinearise".to_string()),
    };
    if let (Some(field), false) = (relinearise, matches!(description, PlantDescription::ThreeTank(_))) {
        return Err(InputError::new(path, field, "re-linearisation is implemented for the three-tank only"));
    }
    let noise = s.noise.as_ref().map_or(Noise { seed: 0, process_std: 0.0, measurement_std: 0.0 }, |n| Noise {
        seed: n.seed,
        process_std: n.process_std,
        measurement_std: n.measurement_std,
    });
    limits::PROCESS_STD.check(path, "scenario.noise.process_std", noise.process_std)?;
    limits::MEASUREMENT_STD.check(path, "scenario.noise.measurement_std", noise.measurement_std)?;
    let random_loss = s
        .random_loss
        .as_ref()
        .map_or(RandomLoss { probability: 0.0, seed: 0 }, |l| RandomLoss { probability: l.probability, seed: l.seed });
    limits::LOSS_PROBABILITY.check(path, "scenario.random_loss.probability", random_loss.probability)?;
    let duration = s.periods as f64 * model.schedule.t_period;
    let warmup = Range::below(0.0, duration, "s (the run's length)").check(path, "scenario.warmup_s", s.warmup_s)?;
    let mut scenario = Scenario {
        name: s
            .name
            .clone()
            .unwrap_or_else(|| path.file_stem().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()),
        file: path.to_path_buf(),
        physics: side.physics,
        model,
        point: side.point,
        inputs: side.inputs,
        initial_command: side.initial_command,
        periods: s.periods,
        initial_states: side.initial_states,
        estimator,
        noise,
        random_loss,
        faults: Vec::new(),
        warmup,
    };
    scenario.faults = faults(path, "scenario.faults", &s.faults, &scenario)?;
    Ok(scenario)
}

/// One fault a user states for a plant that is not ours (the ground truth of `wncs
/// estimate --bag`): a step of `value` on `channel` from `start_s` to `end_s`, seconds
/// from the run's start.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatedFault {
    /// The channel.
    pub channel: String,
    /// Its value (the channel's units).
    pub value: f64,
    /// Start (s).
    pub start_s: f64,
    /// End (s).
    pub end_s: f64,
}

/// The faults `stated` (entries of `list` in `source`: a file, or a command-line flag) as
/// faults of scenario `s`: periods `round(start_s / T)` to `round(end_s / T) - 1`, a window
/// that runs past the run's end cut at its last period; channel and value checked as a
/// scenario's `faults` are.
///
/// # Errors
/// An [`InputError`] naming `source` and the entry's field.
pub fn stated_faults(
    source: &Path,
    list: &str,
    s: &Scenario,
    stated: &[StatedFault],
) -> Result<Vec<Fault>, InputError> {
    let t = s.model.schedule.t_period;
    let duration = s.periods as f64 * t;
    let mut specs = Vec::with_capacity(stated.len());
    for (k, f) in stated.iter().enumerate() {
        let field = |name: &str| format!("{list}[{k}].{name}");
        let start = Range::below(0.0, duration, "s (the run's length)").check(source, &field("start_s"), f.start_s)?;
        let end = Range::above(start, 1e9, "s (after start_s)").check(source, &field("end_s"), f.end_s)?;
        let start_period = ((start / t).round() as u64).min(s.periods - 1);
        let end_period = ((end / t).round() as u64).saturating_sub(1).clamp(start_period, s.periods - 1);
        specs.push(FaultSpec {
            channel: f.channel.clone(),
            shape: ShapeSpec::Step,
            value: f.value,
            start_period,
            end_period,
            on_periods: None,
            off_periods: None,
        });
    }
    faults(source, list, &specs, s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stated(channel: &str, start_s: f64, end_s: f64) -> StatedFault {
        StatedFault { channel: channel.into(), value: 0.05, start_s, end_s }
    }

    /// A stated fault's seconds become whole periods; one past the run's end is cut at its
    /// last period; an empty or inverted window, a start after the run and an unknown
    /// channel are refused naming the field the user wrote.
    #[test]
    fn stated_faults_map_seconds_to_periods() {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/example_1_centralized.yaml");
        let s = load_scenario(&file, Overrides::default()).unwrap(); // 6000 periods of 24 ms
        let flag = Path::new("(command line)");
        let f = stated_faults(flag, "--fault", &s, &[stated("s1.sensor", 24.0, 48.0)]).unwrap();
        assert_eq!((f[0].start, f[0].end, f[0].value), (1000, 1999, 0.05));
        let cut = stated_faults(flag, "--fault", &s, &[stated("s2.actuator", 100.0, 1e6)]).unwrap();
        assert_eq!((cut[0].start, cut[0].end), (4167, 5999));
        for (bad, field) in [
            (stated("s1.sensor", 10.0, 10.0), "--fault[0].end_s"),
            (stated("s1.sensor", 0.0, 0.0), "--fault[0].end_s"),
            (stated("s1.sensor", 150.0, 160.0), "--fault[0].start_s"),
            (stated("s9.sensor", 1.0, 2.0), "--fault[0].channel"),
        ] {
            let e = stated_faults(flag, "--fault", &s, &[bad]).unwrap_err();
            assert_eq!(e.field, field, "{e}");
        }
    }
}
