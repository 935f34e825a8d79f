//! `external_plant`: the bridge between the suite and a plant that is not ours
//! ([`crate::external`]), in realtime mode.
//!
//! Every slot it takes what arrived on the user's sensor topics (the newest value of each,
//! with its arrival time). At each sampling slot of sub-system `i` it publishes the
//! readings of its output rows on the suite's `/tank{i}/level` (or `/<name>/output`),
//! as a sensor node would: a row whose newest value is older than its `max_age_s` is not
//! valid, so the coordinator (or the station) loses that sample (reading 6). At the first
//! slot it writes the initial command to the user's actuator topics, then each command of
//! the suite's actuator topics from the slot it is in force; with `control: false` it reads
//! those topics instead and publishes, at each period's start, the inputs in force (the
//! newest of each; the initial command before any) on `/external_plant/inputs` for the
//! estimators. Once a second it publishes on
//! `/diagnostics` the age of every sensor topic (WARN while one is stale) with the samples
//! it lost.

use crate::external::{ExternalPlant, Mapping, TopicType};
use crate::middleware::{Publisher, Subscription};
use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::{anyhow, Result};
use std::time::Instant;
use wncs_msgs::diagnostic_msgs::msg::{DiagnosticArray, DiagnosticStatus, KeyValue};
use wncs_msgs::msg::{Command, Measurement};
use wncs_msgs::sensor_msgs::msg::{FluidPressure, Range};
use wncs_msgs::std_msgs::msg::{Float64, Float64MultiArray};

/// A reader of one sensor topic of its type.
enum Reader {
    Float64(Subscription<Float64>),
    MultiArray(Subscription<Float64MultiArray>, usize),
    FluidPressure(Subscription<FluidPressure>),
    Range(Subscription<Range>),
}

/// Takes every message that has arrived on `s`, mapping each to its value.
fn newest<M: wncs_msgs::RosMessage>(
    s: &Subscription<M>,
    topic: &str,
    value: impl Fn(&M) -> Option<f64>,
) -> Result<Option<f64>> {
    let mut last = None;
    while let Some((m, _)) = s.take().map_err(|e| anyhow!("reading {topic}: {e:?}"))? {
        last = value(&m).or(last);
    }
    Ok(last)
}

/// One topic read: its reader, its mapping, its newest reading and when it came, and the
/// samples lost to it being stale (a sensor's).
struct Sensor {
    reader: Reader,
    mapping: Mapping,
    max_age_s: f64,
    /// An input topic: its value is `scale * u + offset`.
    command: bool,
    newest: Option<(f64, Instant)>,
    lost: u64,
}

impl Sensor {
    fn new(ctx: &mut NodeCtx<'_>, mapping: &Mapping, max_age_s: f64, command: bool) -> Result<Sensor> {
        let t = &mapping.topic;
        let reader = match mapping.kind {
            TopicType::Float64 => Reader::Float64(ctx.subscribe_outside(t)?),
            TopicType::Float64MultiArray(n) => Reader::MultiArray(ctx.subscribe_outside(t)?, n),
            TopicType::FluidPressure => Reader::FluidPressure(ctx.subscribe_outside(t)?),
            TopicType::Range => Reader::Range(ctx.subscribe_outside(t)?),
        };
        Ok(Sensor { reader, mapping: mapping.clone(), max_age_s, command, newest: None, lost: 0 })
    }

    /// Takes what arrived: the newest finite value, in the model's units, with its time.
    fn poll(&mut self, now: Instant) -> Result<()> {
        let t = &self.mapping.topic;
        let raw = match &self.reader {
            Reader::Float64(s) => newest(s, t, |m| Some(m.data))?,
            Reader::MultiArray(s, n) => newest(s, t, |m| m.data.get(*n).copied())?,
            Reader::FluidPressure(s) => newest(s, t, |m| Some(m.fluid_pressure))?,
            Reader::Range(s) => newest(s, t, |m| Some(f64::from(m.range)))?,
        };
        if let Some(v) = raw.filter(|v| v.is_finite()) {
            let (scale, offset) = (self.mapping.scale, self.mapping.offset);
            let value = if self.command { (v - offset) / scale } else { scale * v + offset };
            self.newest = Some((value, now));
        }
        Ok(())
    }

    /// The reading at `now` if it is fresh; a stale or missing one counts as lost.
    fn reading(&mut self, now: Instant) -> Option<f64> {
        let fresh = self.newest.filter(|(_, at)| now.duration_since(*at).as_secs_f64() <= self.max_age_s);
        if fresh.is_none() {
            self.lost += 1;
        }
        fresh.map(|(v, _)| v)
    }

    /// Its status on `/diagnostics`: OK while fresh, WARN while stale or silent.
    fn status(&self, now: Instant) -> DiagnosticStatus {
        let age = self.newest.map(|(_, at)| now.duration_since(at).as_secs_f64());
        let (level, message) = match age {
            Some(a) if a <= self.max_age_s => (DiagnosticStatus::OK, format!("fresh ({:.0} ms old)", a * 1e3)),
            Some(a) => (DiagnosticStatus::WARN, format!("stale: no message for {a:.2} s")),
            None => (DiagnosticStatus::WARN, "no message yet".to_string()),
        };
        DiagnosticStatus {
            level,
            name: format!("wncs: external sensor {}", self.mapping.topic),
            message,
            hardware_id: self.mapping.topic.clone(),
            values: vec![
                KeyValue { key: "type".into(), value: self.mapping.kind.name().into() },
                KeyValue { key: "samples_lost".into(), value: self.lost.to_string() },
            ],
        }
    }
}

/// Runs the bridge.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let plant: &ExternalPlant = suite.external.as_ref().ok_or_else(|| anyhow!("the suite has no external plant"))?;
    let sched = &s.model.schedule;
    let rows = s.model.plant.offsets(|x| x.m());
    let mut sensors: Vec<Sensor> =
        plant.outputs.iter().map(|o| Sensor::new(ctx, &o.mapping, o.max_age_s, false)).collect::<Result<_>>()?;
    // Another controller drives the plant: its inputs are read (no age limit: an input holds).
    let mut read_inputs: Vec<Sensor> = match plant.control {
        true => Vec::new(),
        false => plant.inputs.iter().map(|m| Sensor::new(ctx, m, f64::INFINITY, true)).collect::<Result<_>>()?,
    };
    let measured: Option<Out<Command>> = (!plant.control).then(|| ctx.publish(topic::MEASURED_INPUTS)).transpose()?;
    let outputs: Vec<Out<Measurement>> =
        (0..s.model.plant.len()).map(|i| ctx.publish(&suite.output_topic(i))).collect::<Result<_>>()?;
    // The commands to send out (none when another controller drives the plant).
    let mut commands: Vec<In<Command>> = match plant.control {
        true => suite.actuators().iter().map(|a| ctx.subscribe(&a.topic)).collect::<Result<_>>()?,
        false => Vec::new(),
    };
    let writers: Vec<(Publisher<Float64>, &Mapping)> = plant
        .inputs
        .iter()
        .filter(|_| plant.control)
        .map(|m| Ok((ctx.publish_outside::<Float64>(&m.topic)?, m)))
        .collect::<Result<_>>()?;
    let diagnostics: Out<DiagnosticArray> = ctx.publish(topic::DIAGNOSTICS)?;
    let mut endpoints: Vec<&dyn Endpoint> = outputs.iter().map(|e| e as &dyn Endpoint).collect();
    endpoints.extend(commands.iter().map(|e| e as &dyn Endpoint));
    endpoints.push(&diagnostics);
    endpoints.extend(measured.iter().map(|e| e as &dyn Endpoint));
    ctx.ready(&endpoints).await?;
    let send = |input: usize, u: f64| -> Result<()> {
        let (w, m) = &writers[input];
        w.publish(Float64 { data: m.scale * u + m.offset }).map_err(|e| anyhow!("publishing on {}: {e:?}", m.topic))
    };
    let spp = suite.slots_per_period();
    let diag_every = (1.0 / suite.t_slot()).round().max(1.0) as u64;
    let mut pending: Vec<Command> = Vec::new();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let now = Instant::now();
        if slot == 0 && plant.control {
            for (input, &u) in s.initial_command.iter().enumerate() {
                send(input, u)?;
            }
        }
        if let (Some(out), 0) = (&measured, slot % spp) {
            for input in read_inputs.iter_mut() {
                input.poll(now)?;
            }
            let values = read_inputs.iter().zip(&s.initial_command).map(|(i, &u0)| i.newest.map_or(u0, |(v, _)| v));
            out.send(Command {
                header: wncs_msgs::slot_header(slot, suite.t_slot(), &ctx.name),
                slot,
                apply_from_slot: slot,
                subsystem: 0,
                values: values.collect(),
            })?;
        }
        for c in commands.iter_mut() {
            c.poll()?;
            pending.extend(c.take_through(u64::MAX));
        }
        for c in pending.extract_if(.., |c| c.apply_from_slot <= slot) {
            for (n, &u) in c.values.iter().enumerate().filter(|(_, u)| u.is_finite()) {
                if let Some(input) = Some(c.subsystem as usize + n).filter(|&k| k < writers.len()) {
                    send(input, u)?;
                }
            }
        }
        for sensor in sensors.iter_mut() {
            sensor.poll(now)?;
        }
        if let Some(u) = sched.unit_starting_at((slot % spp) as usize) {
            for &i in &u.subsystems_updated {
                let readings: Vec<Option<f64>> =
                    sensors[rows[i]..rows[i + 1]].iter_mut().map(|x| x.reading(now)).collect();
                outputs[i].send(Measurement {
                    header: wncs_msgs::slot_header(slot, suite.t_slot(), &ctx.name),
                    slot,
                    subsystem: i as u32,
                    values: readings.iter().map(|v| v.unwrap_or(0.0)).collect(),
                    valid: readings.iter().map(Option::is_some).collect(),
                })?;
            }
        }
        if slot.is_multiple_of(diag_every) {
            diagnostics.send(DiagnosticArray {
                header: wncs_msgs::slot_header(slot, suite.t_slot(), &ctx.name),
                status: sensors.iter().map(|x| x.status(now)).collect(),
            })?;
        }
        ctx.done(slot)?;
        slot += 1;
    }
    let lost: Vec<String> =
        sensors.iter().filter(|x| x.lost > 0).map(|x| format!("{} {}", x.mapping.topic, x.lost)).collect();
    if !lost.is_empty() {
        ctx.warn(&format!("samples lost to stale sensor topics: {}", lost.join(", ")));
    }
    ctx.finish().await
}
