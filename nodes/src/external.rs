//! An external plant: a plant that is not ours (a robot, a rig, another simulator) whose
//! sensors and actuators are the user's own ROS 2 topics. A launch file declares it
//! (`plant: external:`) with the plant file's model of it: each measured output row and
//! each input of the model maps to a user topic of a supported type, with a scale and an
//! offset.
//!
//! ```yaml
//! plant:
//!   external:
//!     outputs:                     # every output row of the plant file, once
//!       - {subsystem: tank1, topic: /rig/level1, type: std_msgs/msg/Float64}
//!       - {subsystem: tank2, topic: /rig/levels, type: std_msgs/msg/Float64MultiArray, index: 1}
//!       - {subsystem: tank3, topic: /rig/sonar, type: sensor_msgs/msg/Range, scale: -1.0, offset: 0.6}
//!     inputs:                      # every input of the plant file, once
//!       - {subsystem: tank1, topic: /rig/pump1, type: std_msgs/msg/Float64}
//! ```
//!
//! Live (`wncs launch`, realtime) the controllers' commands go out on the input topics
//! (`control: true`, the default); with `control: false` another controller drives the
//! plant, and the bridge reads the inputs from those topics instead and hands the
//! estimators the inputs in force at each period's start (`/external_plant/inputs`). On a
//! bag (`wncs estimate --bag`) the inputs are read from them, as the estimators' known
//! input.
//!
//! A reading is `scale * value + offset` in the model's units (the value: `data`,
//! `data[index]`, `fluid_pressure` or `range`); a command `u` goes out as `scale * u +
//! offset`. An output's reading older than `max_age_s` (default: its sub-system's
//! `T_cyc`) at a sampling instant is a lost sample (reading 6).

use serde::Deserialize;
use std::path::Path;
use wncs::params::{limits, InputError};
use wncs::plant::CoupledPlant;

/// The message types an external plant's topics may have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopicType {
    /// `std_msgs/msg/Float64`: `data`.
    Float64,
    /// `std_msgs/msg/Float64MultiArray`: `data[index]`.
    Float64MultiArray(usize),
    /// `sensor_msgs/msg/FluidPressure`: `fluid_pressure` (Pa).
    FluidPressure,
    /// `sensor_msgs/msg/Range`: `range` (m).
    Range,
}

impl TopicType {
    /// The ROS 2 type name.
    pub fn name(self) -> &'static str {
        match self {
            TopicType::Float64 => "std_msgs/msg/Float64",
            TopicType::Float64MultiArray(_) => "std_msgs/msg/Float64MultiArray",
            TopicType::FluidPressure => "sensor_msgs/msg/FluidPressure",
            TopicType::Range => "sensor_msgs/msg/Range",
        }
    }
}

/// One user topic and how its value maps to the model.
#[derive(Debug, Clone, PartialEq)]
pub struct Mapping {
    /// The topic.
    pub topic: String,
    /// Its type.
    pub kind: TopicType,
    /// `model = scale * value + offset` (a command: `value = scale * u + offset`).
    pub scale: f64,
    /// See `scale`.
    pub offset: f64,
}

/// A measured output row of the model read from a user topic.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputMap {
    /// The topic.
    pub mapping: Mapping,
    /// A reading older than this (s) at a sampling instant is a lost sample.
    pub max_age_s: f64,
}

/// The external plant of a launch file.
#[derive(Debug, Clone, PartialEq)]
pub struct ExternalPlant {
    /// Per output row of the model, in row order (sub-system by sub-system).
    pub outputs: Vec<OutputMap>,
    /// Per input of the model, in input order: its topic.
    pub inputs: Vec<Mapping>,
    /// The suite's controllers drive the inputs (else they are read, and the estimators
    /// take them as their known input).
    pub control: bool,
}

/// `launch.plant` of a launch file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct PlantSpec {
    external: ExternalSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ExternalSpec {
    outputs: Vec<TopicSpec>,
    #[serde(default)]
    inputs: Vec<TopicSpec>,
    #[serde(default = "yes")]
    control: bool,
}

fn yes() -> bool {
    true
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TopicSpec {
    subsystem: String,
    /// An output's row of `y_i`, or an input's column of `B_i`.
    #[serde(default, alias = "input")]
    row: usize,
    topic: String,
    #[serde(rename = "type")]
    kind: String,
    #[serde(default)]
    index: Option<usize>,
    #[serde(default = "one")]
    scale: f64,
    #[serde(default)]
    offset: f64,
    #[serde(default)]
    max_age_s: Option<f64>,
}

/// The accepted types, for the messages.
const TYPES: &str =
    "std_msgs/msg/Float64, std_msgs/msg/Float64MultiArray (with `index`), sensor_msgs/msg/FluidPressure, sensor_msgs/msg/Range";

impl PlantSpec {
    /// The external plant of `file`'s `launch.plant`, on the model `plant`: every output
    /// row and every input mapped once, each topic's type supported, its scale finite and
    /// non-zero.
    ///
    /// # Errors
    /// An [`InputError`] naming `file` and the field.
    pub(crate) fn load(&self, file: &Path, plant: &CoupledPlant) -> Result<ExternalPlant, InputError> {
        let e = &self.external;
        let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
        let rows = plant.offsets(|s| s.m());
        let cols = plant.offsets(|s| s.q());
        let mut outputs: Vec<Option<OutputMap>> = vec![None; rows[plant.len()]];
        for (k, t) in e.outputs.iter().enumerate() {
            let field = |name: &str| format!("launch.plant.external.outputs[{k}].{name}");
            let (i, mapping) = topic(file, &field, t, plant)?;
            let m = plant.subsystems()[i].m();
            if t.row >= m {
                return Err(InputError::new(
                    file,
                    field("row"),
                    format!("`{}` has {m} output row(s): accepted 0..={}", t.subsystem, m.saturating_sub(1)),
                ));
            }
            let t_cyc = plant.subsystems()[i].t_cyc;
            let max_age_s = match t.max_age_s {
                Some(a) => limits::SAMPLING_PERIOD.check(file, &field("max_age_s"), a)?,
                None => t_cyc,
            };
            let slot = &mut outputs[rows[i] + t.row];
            if slot.is_some() {
                return Err(InputError::new(
                    file,
                    field("row"),
                    format!("row {} of `{}` is mapped twice", t.row, t.subsystem),
                ));
            }
            *slot = Some(OutputMap { mapping, max_age_s });
        }
        let outputs = outputs
            .into_iter()
            .enumerate()
            .map(|(r, o)| {
                o.ok_or_else(|| {
                    let i = rows.iter().rposition(|&start| start <= r).unwrap_or(0);
                    InputError::new(
                        file,
                        "launch.plant.external.outputs",
                        format!("row {} of `{}` has no topic: every measured output needs one", r - rows[i], names[i]),
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        let mut inputs: Vec<Option<Mapping>> = vec![None; cols[plant.len()]];
        for (k, t) in e.inputs.iter().enumerate() {
            let field = |name: &str| format!("launch.plant.external.inputs[{k}].{name}");
            let (i, mapping) = topic(file, &field, t, plant)?;
            if mapping.kind != TopicType::Float64 {
                return Err(InputError::new(file, field("type"), "an input goes out as std_msgs/msg/Float64"));
            }
            let q = plant.subsystems()[i].q();
            if t.row >= q {
                return Err(InputError::new(
                    file,
                    field("input"),
                    match q {
                        0 => format!("`{}` has no input", t.subsystem),
                        _ => format!("`{}` has {q} input(s): accepted 0..={}", t.subsystem, q - 1),
                    },
                ));
            }
            let slot = &mut inputs[cols[i] + t.row];
            if slot.is_some() {
                return Err(InputError::new(
                    file,
                    field("input"),
                    format!("input {} of `{}` is mapped twice", t.row, t.subsystem),
                ));
            }
            *slot = Some(mapping);
        }
        if let Some(missing) = inputs.iter().position(Option::is_none) {
            let i = cols.iter().rposition(|&start| start <= missing).unwrap_or(0);
            return Err(InputError::new(
                file,
                "launch.plant.external.inputs",
                format!(
                    "input {} of `{}` has no topic: every input needs one (the commands go out there, and the \
                     estimators read the inputs from there in a bag)",
                    missing - cols[i],
                    names[i]
                ),
            ));
        }
        Ok(ExternalPlant { outputs, inputs: inputs.into_iter().flatten().collect(), control: e.control })
    }
}

/// The sub-system and mapping of one topic entry.
fn topic(
    file: &Path,
    field: &dyn Fn(&str) -> String,
    t: &TopicSpec,
    plant: &CoupledPlant,
) -> Result<(usize, Mapping), InputError> {
    let i = plant.index_of(&t.subsystem).ok_or_else(|| {
        let names: Vec<&str> = plant.subsystems().iter().map(|s| s.name.as_str()).collect();
        let message = format!("no sub-system is named `{}` (the plant has {names:?})", t.subsystem);
        InputError::new(file, field("subsystem"), message)
    })?;
    if ros2_client::Name::parse(&t.topic).is_err() || !t.topic.starts_with('/') {
        return Err(InputError::new(file, field("topic"), format!("`{}` is not an absolute ROS topic name", t.topic)));
    }
    let kind = match (t.kind.as_str(), t.index) {
        ("std_msgs/msg/Float64", None) => TopicType::Float64,
        ("std_msgs/msg/Float64MultiArray", Some(n)) => TopicType::Float64MultiArray(n),
        ("std_msgs/msg/Float64MultiArray", None) => {
            return Err(InputError::new(file, field("index"), "needed for std_msgs/msg/Float64MultiArray"))
        }
        ("sensor_msgs/msg/FluidPressure", None) => TopicType::FluidPressure,
        ("sensor_msgs/msg/Range", None) => TopicType::Range,
        ("std_msgs/msg/Float64" | "sensor_msgs/msg/FluidPressure" | "sensor_msgs/msg/Range", Some(_)) => {
            return Err(InputError::new(file, field("index"), "only for std_msgs/msg/Float64MultiArray"))
        }
        (other, _) => {
            return Err(InputError::new(file, field("type"), format!("`{other}` is not supported; accepted: {TYPES}")))
        }
    };
    if t.scale == 0.0 || !t.scale.is_finite() {
        return Err(InputError::new(file, field("scale"), format!("must be finite and non-zero; got {}", t.scale)));
    }
    limits::LTI_VALUE.check(file, &field("scale"), t.scale)?;
    limits::LTI_VALUE.check(file, &field("offset"), t.offset)?;
    Ok((i, Mapping { topic: t.topic.clone(), kind, scale: t.scale, offset: t.offset }))
}
