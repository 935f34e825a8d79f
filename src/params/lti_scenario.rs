//! The parts of a scenario file (`scenario:`) that only a `coupled_lti` plant has: the
//! initial state of each sub-system and the law of each input (a PI loop on one of its
//! sub-system's outputs, or an open-loop profile). A tank plant has its levels, pumps and
//! PI settings instead (`initial_levels`, `controller`).
//!
//! ```yaml
//! initial_state: {s1: [0.1, 0.0]}          # per sub-system; zero where not given
//! inputs:                                   # per input; constant 0 where not given
//!   - {subsystem: s1, pi: {output: 0, setpoint: 0.5, kp: 1.0, ki: 2.0, min: -5, max: 5}}
//!   - {subsystem: s2, steps: [{from_period: 0, value: 0.2}, {from_period: 500, value: 0.4}]}
//! ```

use super::limits::{self, Range};
use super::{subsystem_index, InputError};
use crate::plant::CoupledPlant;
use crate::sim::controller::{InputLaw, IntegralForm, PiSettings};
use nalgebra::DVector;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

/// `scenario.inputs[k]`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct InputSpec {
    subsystem: String,
    #[serde(default)]
    input: usize,
    #[serde(default)]
    pi: Option<PiSpec>,
    #[serde(default)]
    steps: Option<Vec<StepSpec>>,
    #[serde(default)]
    constant: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PiSpec {
    output: usize,
    setpoint: f64,
    kp: f64,
    ki: f64,
    #[serde(default)]
    min: Option<f64>,
    #[serde(default)]
    max: Option<f64>,
    #[serde(default)]
    u0: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StepSpec {
    from_period: u64,
    value: f64,
}

/// What the `coupled_lti` parts of a scenario give the run.
pub(super) struct LtiSide {
    /// Per input: its law.
    pub inputs: Vec<InputLaw>,
    /// Per input: the command in force at the start.
    pub initial_command: Vec<f64>,
    /// Per sub-system: its state at the start.
    pub initial_states: Vec<DVector<f64>>,
}

/// The states of `field` (`scenario.initial_state`, `scenario.estimator_initial_state`),
/// one per sub-system of `plant` by name, zero where not given.
pub(super) fn states(
    path: &Path,
    field: &str,
    plant: &CoupledPlant,
    given: &BTreeMap<String, Vec<f64>>,
) -> Result<Vec<DVector<f64>>, InputError> {
    let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
    let mut states: Vec<DVector<f64>> = plant.subsystems().iter().map(|s| DVector::zeros(s.n())).collect();
    for (name, x) in given {
        let field = format!("{field}.{name}");
        let i = subsystem_index(path, &field, &names, name)?;
        let n = states[i].len();
        if x.len() != n {
            return Err(InputError::new(path, field, format!("needs {n} values (n_i of `{name}`); got {}", x.len())));
        }
        limits::LTI_VALUE.check_all(path, &field, x)?;
        states[i] = DVector::from_column_slice(x);
    }
    Ok(states)
}

/// The law of every input of `plant` from `scenario.inputs` (constant 0 where none is
/// given). An unstable sub-system (an eigenvalue of `A_ii` with real part >= 0) must have
/// a PI on one of its inputs.
pub(super) fn side(
    path: &Path,
    plant: &CoupledPlant,
    specs: &[InputSpec],
    initial_states: Vec<DVector<f64>>,
) -> Result<LtiSide, InputError> {
    let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
    let offsets = plant.offsets(|s| s.q());
    let total = offsets[plant.len()];
    let mut inputs: Vec<Option<InputLaw>> = vec![None; total];
    let mut initial_command = vec![0.0; total];
    for (k, spec) in specs.iter().enumerate() {
        let field = |name: &str| format!("scenario.inputs[{k}].{name}");
        let i = subsystem_index(path, &field("subsystem"), &names, &spec.subsystem)?;
        let sub = &plant.subsystems()[i];
        if spec.input >= sub.q() {
            let accepted =
                if sub.q() == 0 { "none: its B has no columns".to_string() } else { format!("0..={}", sub.q() - 1) };
            return Err(InputError::new(
                path,
                field("input"),
                format!("`{}` has no input {}; accepted: {accepted}", spec.subsystem, spec.input),
            ));
        }
        let index = offsets[i] + spec.input;
        if inputs[index].is_some() {
            return Err(InputError::new(
                path,
                field("input"),
                format!("input {} of `{}` is driven twice", spec.input, spec.subsystem),
            ));
        }
        let (law, u0) = law(path, &field, (i, sub.m()), spec)?;
        inputs[index] = Some(law);
        initial_command[index] = u0;
    }
    for (i, sub) in plant.subsystems().iter().enumerate() {
        let growth = sub.a.complex_eigenvalues().iter().map(|z| z.re).fold(f64::NEG_INFINITY, f64::max);
        let closed = inputs[offsets[i]..offsets[i + 1]].iter().any(|l| matches!(l, Some(InputLaw::Pi { .. })));
        if growth >= 0.0 && !closed {
            return Err(InputError::new(
                path,
                "scenario.inputs",
                format!(
                    "sub-system `{}` is unstable (A_ii has an eigenvalue with real part {growth:e} >= 0) and no PI \
                     loop drives it: add `{{subsystem: {}, pi: {{...}}}}`",
                    sub.name, sub.name
                ),
            ));
        }
    }
    let inputs = inputs.into_iter().map(|l| l.unwrap_or(InputLaw::Profile(vec![(0, 0.0)]))).collect();
    Ok(LtiSide { inputs, initial_command, initial_states })
}

/// One input's law and its command at the start, from exactly one of `pi`, `steps` and
/// `constant`.
fn law(
    path: &Path,
    field: &dyn Fn(&str) -> String,
    (i, outputs): (usize, usize),
    spec: &InputSpec,
) -> Result<(InputLaw, f64), InputError> {
    match (&spec.pi, &spec.steps, spec.constant) {
        (Some(pi), None, None) => {
            if pi.output >= outputs {
                return Err(InputError::new(
                    path,
                    field("pi.output"),
                    format!("`{}` has no output row {}; accepted: 0..={}", spec.subsystem, pi.output, outputs - 1),
                ));
            }
            let value = |name: &str, v: f64| limits::LTI_VALUE.check(path, &field(&format!("pi.{name}")), v);
            let (min, max) = (pi.min.unwrap_or(f64::NEG_INFINITY), pi.max.unwrap_or(f64::INFINITY));
            if let Some(v) = pi.min {
                value("min", v)?;
            }
            if let Some(v) = pi.max {
                value("max", v)?;
            }
            let u0 = Range::closed(min, max, "(within min..max)").check(path, &field("pi.u0"), value("u0", pi.u0)?)?;
            let law = InputLaw::Pi {
                settings: PiSettings {
                    kp: limits::LTI_PI_GAIN.check(path, &field("pi.kp"), pi.kp)?,
                    ki: limits::LTI_PI_GAIN.check(path, &field("pi.ki"), pi.ki)?,
                    integral: IntegralForm::PerSecond,
                },
                subsystem: i,
                row: pi.output,
                setpoint: value("setpoint", pi.setpoint)?,
                limits: (min, max),
            };
            Ok((law, u0))
        }
        (None, Some(steps), None) => {
            let mut profile = Vec::with_capacity(steps.len());
            for (s, step) in steps.iter().enumerate() {
                let f = field(&format!("steps[{s}]"));
                let first = profile.last().map_or(0, |&(p, _): &(u64, f64)| p + 1);
                if (s == 0 && step.from_period != 0) || step.from_period < first {
                    let what = if s == 0 {
                        "the first step starts at period 0".to_string()
                    } else {
                        format!("steps in period order: from_period >= {first}")
                    };
                    return Err(InputError::new(path, format!("{f}.from_period"), what));
                }
                profile.push((step.from_period, limits::LTI_VALUE.check(path, &format!("{f}.value"), step.value)?));
            }
            let u0 = profile
                .first()
                .map(|&(_, v)| v)
                .ok_or_else(|| InputError::new(path, field("steps"), "needs at least one step"))?;
            Ok((InputLaw::Profile(profile), u0))
        }
        (None, None, Some(v)) => {
            let v = limits::LTI_VALUE.check(path, &field("constant"), v)?;
            Ok((InputLaw::Profile(vec![(0, v)]), v))
        }
        _ => Err(InputError::new(path, field("subsystem"), "give exactly one of `pi`, `steps` and `constant`")),
    }
}
