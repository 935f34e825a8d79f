//! `wncs estimate --bag BAG --launch FILE`: the estimators of an external-plant launch file
//! ([`crate::external`]) on a rosbag2 bag of the user's own topics (mcap or sqlite3, as
//! rosbag2 or the Python `rosbags` package write them), without DDS.
//!
//! The run starts at the first instant every mapped sensor topic has a message and lasts
//! the whole periods the bag covers after it. At each TDMA sampling instant of the run, on
//! the bag's log times, a sub-system's output rows read the newest message of their topics
//! (older than `max_age_s`: a lost sample, reading 6); at each period's start the inputs in
//! force are the newest values on the input topics (the plant's inputs are measured here,
//! not commanded; before the first one, the scenario's initial command). The estimators
//! and the controllers then run as in `wncs simulate` ([`wncs::sim::run::run_on`]), and
//! the outputs are a run's: `summary.json`, `trace.csv`, the plots. The faults a user
//! states (a YAML file, or `--fault` on the command line) are the ground truth the
//! summary scores against (`"ground_truth": "stated"`); without them the trace's true
//! faults are NaN (`"none"`).

use crate::external::{ExternalPlant, Mapping, TopicType};
use crate::launch::{Launch, Overrides};
use crate::Error;
use std::path::Path;
use wncs::params::{read_yaml, stated_faults, InputError, StatedFault};
use wncs::report::summary::Summary;
use wncs::sim::run::{run_on, Samples};
use wncs::sim::scenario::Scenario;
use wncs::sim::trace::Trace;
use wncs_bag::Reader;
use wncs_msgs::sensor_msgs::msg::{FluidPressure, Range};
use wncs_msgs::std_msgs::msg::{Float64, Float64MultiArray};

/// One mapped topic's values in the model's units, by log time (ns), oldest first.
type Series = Vec<(u64, f64)>;

/// The values of `mapping`'s topic in `bag` (file `path`), in the model's units; a command
/// topic's are `(value - offset) / scale`.
///
/// # Errors
/// An [`InputError`] naming the bag and the topic: not in the bag, of another type, or a
/// message that does not decode as that type.
fn series(bag: &Reader, path: &Path, mapping: &Mapping, command: bool) -> Result<Series, InputError> {
    let topic = &mapping.topic;
    let bad = |message: String| InputError::new(path, topic, message);
    let info = bag
        .topics()
        .iter()
        .find(|t| t.name == *topic)
        .ok_or_else(|| bad("the bag has no such topic, which the launch file maps".into()))?;
    if info.type_name != mapping.kind.name() {
        return Err(bad(format!(
            "recorded as {}, mapped as {} in the launch file",
            info.type_name,
            mapping.kind.name()
        )));
    }
    let mut out = Vec::with_capacity(info.message_count as usize);
    for m in bag.messages_on(&[topic]).map_err(|e| bad(e.to_string()))? {
        let decode_err = |e: anyhow::Error| bad(format!("{e:#}"));
        let raw = match mapping.kind {
            TopicType::Float64 => Some(crate::cdr::decode::<Float64>(topic, m.data).map_err(decode_err)?.data),
            TopicType::Float64MultiArray(n) => {
                crate::cdr::decode::<Float64MultiArray>(topic, m.data).map_err(decode_err)?.data.get(n).copied()
            }
            TopicType::FluidPressure => {
                Some(crate::cdr::decode::<FluidPressure>(topic, m.data).map_err(decode_err)?.fluid_pressure)
            }
            TopicType::Range => Some(f64::from(crate::cdr::decode::<Range>(topic, m.data).map_err(decode_err)?.range)),
        };
        let value = raw.filter(|v| v.is_finite()).map(|v| {
            if command {
                (v - mapping.offset) / mapping.scale
            } else {
                mapping.scale * v + mapping.offset
            }
        });
        out.extend(value.map(|v| (m.log_time_ns, v)));
    }
    Ok(out)
}

/// The newest value of `series` at or before `t` (ns), with its time.
fn newest(series: &Series, t: u64) -> Option<(u64, f64)> {
    let n = series.partition_point(|(at, _)| *at <= t);
    n.checked_sub(1).map(|k| series[k])
}

/// A plant recorded in a bag, as a run's [`Samples`].
struct Recorded {
    /// Per output row of the model: its values and their maximum age (ns).
    outputs: Vec<(Series, u64)>,
    /// Per sub-system: the index of its first output row.
    first_row: Vec<usize>,
    /// Per input: its values.
    inputs: Vec<Series>,
    /// The run's start (ns, log time), and a period and each unit's offset in ns.
    t0: u64,
    t_period_ns: f64,
    offsets_ns: Vec<f64>,
    /// The newest reading of every output row (the trace's `x` columns).
    last: Vec<f64>,
    initial_command: Vec<f64>,
    truth_stated: bool,
}

impl Recorded {
    fn at(&self, k: u64, j: usize) -> u64 {
        self.t0 + (k as f64 * self.t_period_ns + self.offsets_ns[j]).round() as u64
    }
}

impl Samples for Recorded {
    fn sample(&mut self, _s: &Scenario, (k, j, _): (u64, usize, u64), rows: &[(usize, usize)]) -> Vec<f64> {
        let t = self.at(k, j);
        rows.iter()
            .map(|&(i, r)| {
                let row = self.first_row[i] + r;
                let (series, max_age) = &self.outputs[row];
                let v = newest(series, t).filter(|(at, _)| t - at <= *max_age).map(|(_, v)| v);
                if let Some(v) = v {
                    self.last[row] = v;
                }
                v.unwrap_or(f64::NAN)
            })
            .collect()
    }

    fn outputs(&self) -> Vec<f64> {
        self.last.clone()
    }

    fn step(&mut self, _k: u64, _dt: f64) {}

    fn apply(&mut self, _command: Vec<f64>) {}

    fn measured_inputs(&self, k: u64) -> Option<Vec<f64>> {
        let t = self.at(k, 0);
        Some(
            self.inputs
                .iter()
                .zip(&self.initial_command)
                .map(|(series, &u0)| newest(series, t).map_or(u0, |(_, v)| v))
                .collect(),
        )
    }

    fn true_faults(&self, s: &Scenario, channels: &[String], k: u64) -> Vec<f64> {
        if self.truth_stated {
            s.true_faults(channels, k)
        } else {
            vec![f64::NAN; channels.len()]
        }
    }
}

/// The ground truth file of `--truth`: `faults: [{channel, value, start_s, end_s}]`.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct TruthFile {
    faults: Vec<StatedFault>,
}

/// A `--fault CHANNEL=VALUE@START..END` (seconds from the run's start).
///
/// # Errors
/// [`Error::Input`] naming `--fault` and the accepted form.
pub fn parse_fault(flag: &str) -> Result<StatedFault, Error> {
    let form = || {
        Error::flag(
            "--fault",
            format!("`{flag}`: expected CHANNEL=VALUE@START..END (seconds), e.g. tank2.sensor=0.05@20..45"),
        )
    };
    let (channel, rest) = flag.split_once('=').ok_or_else(form)?;
    let (value, window) = rest.split_once('@').ok_or_else(form)?;
    let (start, end) = window.split_once("..").ok_or_else(form)?;
    let number = |s: &str| s.trim().parse::<f64>().map_err(|_| form());
    Ok(StatedFault {
        channel: channel.trim().into(),
        value: number(value)?,
        start_s: number(start)?,
        end_s: number(end)?,
    })
}

/// What `estimate` needs besides the bag and the launch file.
#[derive(Debug, Clone, Default)]
pub struct Truth<'a> {
    /// A ground-truth file.
    pub file: Option<&'a Path>,
    /// Faults stated on the command line.
    pub faults: Vec<StatedFault>,
}

/// Runs the estimators of the external-plant launch file `launch` on `bag`; the outputs go
/// to `out` if given. Returns the summary and the files written.
///
/// # Errors
/// [`Error::Input`] for a launch file without an external plant, a bag that cannot be read
/// or lacks a mapped topic (or has it with another type), a bag too short for one period,
/// or a bad ground truth; [`Error::Internal`] if the outputs cannot be written.
pub fn estimate(
    bag_path: &Path,
    launch: &Path,
    truth: &Truth<'_>,
    out: Option<&Path>,
) -> Result<(Summary, Vec<std::path::PathBuf>), Error> {
    let overrides = Overrides { mode: Some(crate::Mode::Realtime), ..Overrides::default() };
    let l = Launch::load(launch, &overrides)?;
    let plant: ExternalPlant = l.suite.external.clone().ok_or_else(|| {
        InputError::new(
            launch,
            "launch.plant",
            "`wncs estimate --bag` runs an external plant's launch file (`plant: external:`)",
        )
    })?;
    let mut s = l.suite.scenario.clone();
    let bag = Reader::open(bag_path).map_err(|e| InputError::new(bag_path, "(bag)", e))?;
    let outputs = plant
        .outputs
        .iter()
        .map(|o| Ok((series(&bag, bag_path, &o.mapping, false)?, (o.max_age_s * 1e9).round() as u64)))
        .collect::<Result<Vec<_>, InputError>>()?;
    let inputs = plant.inputs.iter().map(|m| series(&bag, bag_path, m, true)).collect::<Result<Vec<_>, _>>()?;
    let first = |(series, _): &(Series, u64)| series.first().map(|(t, _)| *t);
    let t0 = outputs.iter().map(first).collect::<Option<Vec<u64>>>().and_then(|t| t.into_iter().max());
    let t_end = outputs.iter().filter_map(|(series, _)| series.last().map(|(t, _)| *t)).max();
    let sched = &s.model.schedule;
    let (Some(t0), Some(t_end)) = (t0, t_end) else {
        return Err(InputError::new(bag_path, "(bag)", "a mapped sensor topic has no finite value").into());
    };
    let periods = ((t_end - t0) as f64 / (sched.t_period * 1e9)).floor() as u64;
    if periods == 0 {
        return Err(InputError::new(
            bag_path,
            "(bag)",
            format!("shorter than one period ({} s) after every sensor's first message", sched.t_period),
        )
        .into());
    }
    s.periods = wncs::params::limits::check_periods(bag_path, "(bag)", periods, sched.slots_per_period())?;
    s.random_loss.probability = 0.0;
    let mut stated = Vec::new();
    if let Some(file) = truth.file {
        let t: TruthFile = read_yaml(file)?;
        stated.extend(stated_faults(file, "faults", &s, &t.faults)?);
    }
    stated.extend(stated_faults(Path::new("(command line)"), "--fault", &s, &truth.faults)?);
    s.faults = stated;
    let mut recorded = Recorded {
        outputs,
        inputs,
        t0,
        t_period_ns: sched.t_period * 1e9,
        offsets_ns: sched.units.iter().map(|u| u.offset * 1e9).collect(),
        first_row: s.model.plant.offsets(|x| x.m()),
        last: s.initial_outputs(),
        initial_command: s.initial_command.clone(),
        truth_stated: !s.faults.is_empty(),
    };
    // A long bag's rows go to a spill file beside the outputs, as the supervisor's do.
    let trace = match out {
        Some(dir) => std::fs::create_dir_all(dir)
            .and_then(|()| Trace::spilled(&s, dir))
            .map_err(|e| Error::Internal(anyhow::anyhow!("--out {}: the trace's spill file: {e}", dir.display())))?,
        None => Trace::of(&s),
    };
    let trace = run_on(&s, &mut recorded, trace, |_| {});
    let mut summary = wncs::report::summary::summarise(&s, &trace);
    summary.ground_truth = if recorded.truth_stated { "stated" } else { "none" };
    let files = match out {
        Some(dir) => wncs::report::write_outputs(dir, &summary, &trace).map_err(|e| Error::Internal(e.into()))?,
        None => Vec::new(),
    };
    Ok((summary, files))
}
