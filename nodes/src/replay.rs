//! Replay of a recorded run into fresh estimators, without DDS (`wncs bag replay-estimate`):
//! the regression harness for estimator changes.
//!
//! The estimators' inputs are read from the bag, fed slot by slot from slot 0 into the
//! same message-level steps the nodes run ([`McuUnit`], [`CsUnit`]), and every output is
//! compared with the recorded one of the same slot ([`replay_estimate`]). A node's output
//! is a pure function of its parameters and its inputs ordered by slot (DESIGN.md section
//! 3), so a lockstep recording replays exactly: the largest difference is 0.0. A realtime
//! recording replays exactly too unless an input reached the recorder but missed the
//! estimator's deadline (the bag cannot tell).

use crate::node::cs::CsUnit;
use crate::node::mcu::McuUnit;
use crate::suite::{topic, Suite};
use crate::Error;
use anyhow::Result;
use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;
use wncs::params::InputError;
use wncs::sim::scenario::Estimator;
use wncs_bag::Reader;
use wncs_msgs::msg::{Command, FaultEstimate, Measurement, StateEstimate};
use wncs_msgs::RosMessage;

/// How one output topic compares.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicDiff {
    /// The topic.
    pub topic: String,
    /// Messages compared (recorded and regenerated for the same slot).
    pub compared: u64,
    /// Largest absolute difference of a value (`inf`: a value finite in one and not in
    /// the other, or a flag that differs).
    pub max_abs_diff: f64,
    /// The slot of the largest difference.
    pub worst_slot: Option<u64>,
    /// Recorded messages the replay did not produce, and the other way round.
    pub unmatched: u64,
}

/// The comparison of a replay with its bag.
#[derive(Debug, Clone, PartialEq)]
pub struct ReplayReport {
    /// One entry per output topic.
    pub topics: Vec<TopicDiff>,
}

impl ReplayReport {
    /// Whether every output matched within `tolerance` and none was unmatched.
    pub fn within(&self, tolerance: f64) -> bool {
        self.topics.iter().all(|t| t.unmatched == 0 && t.compared > 0 && t.max_abs_diff <= tolerance)
    }
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{:<28} {:>9} {:>14} {:>12} {:>10}", "topic", "compared", "max |diff|", "worst slot", "unmatched")?;
        for t in &self.topics {
            let worst = t.worst_slot.map_or_else(|| "-".to_string(), |s| s.to_string());
            writeln!(
                f,
                "{:<28} {:>9} {:>14.6e} {:>12} {:>10}",
                t.topic, t.compared, t.max_abs_diff, worst, t.unmatched
            )?;
        }
        Ok(())
    }
}

/// A bag being replayed: its reader and where it is, for the errors.
struct Bag<'a> {
    reader: Reader,
    path: &'a Path,
}

impl Bag<'_> {
    /// The messages of `topic` in the bag, by slot (the last one of a slot wins).
    ///
    /// # Errors
    /// An [`InputError`] naming the bag and the topic: the bag has no such topic, or a
    /// message on it is not of the topic's type.
    fn by_slot<M: RosMessage>(&self, topic: &str, slot: impl Fn(&M) -> u64) -> Result<BTreeMap<u64, M>, InputError> {
        let bad = |message: String| InputError::new(self.path, topic, message);
        let mut out = BTreeMap::new();
        for m in self.reader.messages_on(&[topic]).map_err(|e| bad(format!("the bag has no such topic ({e})")))? {
            let msg: M = crate::cdr::decode(topic, m.data).map_err(|e| bad(format!("{e:#}")))?;
            out.insert(slot(&msg), msg);
        }
        Ok(out)
    }
}

/// Accumulates the differences of one topic.
struct Compare {
    diff: TopicDiff,
}

impl Compare {
    fn new(topic: &str) -> Self {
        Compare {
            diff: TopicDiff { topic: topic.into(), compared: 0, max_abs_diff: 0.0, worst_slot: None, unmatched: 0 },
        }
    }

    fn values(&mut self, slot: u64, a: &[f64], b: &[f64], flags_equal: bool) {
        let mut d: f64 = if a.len() == b.len() && flags_equal { 0.0 } else { f64::INFINITY };
        for (x, y) in a.iter().zip(b) {
            let e = match (x.is_finite(), y.is_finite()) {
                (true, true) => (x - y).abs(),
                (false, false) if x == y || (x.is_nan() && y.is_nan()) => 0.0,
                _ => f64::INFINITY,
            };
            d = d.max(e);
        }
        self.diff.compared += 1;
        if d > self.diff.max_abs_diff {
            self.diff.max_abs_diff = d;
            self.diff.worst_slot = Some(slot);
        }
    }
}

/// The recorded messages of one output topic, compared with the regenerated ones as they
/// come.
struct Output<M> {
    recorded: BTreeMap<u64, M>,
    cmp: Compare,
}

impl<M: RosMessage> Output<M> {
    fn read(bag: &Bag, topic: &str, slot: impl Fn(&M) -> u64) -> Result<Self, InputError> {
        Ok(Output { recorded: bag.by_slot(topic, slot)?, cmp: Compare::new(topic) })
    }

    /// Compares the regenerated `m` of `slot` with the recorded one: `values` gives the
    /// numbers of a message and whether its flags (everything else) are those of the
    /// other.
    fn check(&mut self, slot: u64, m: &M, values: impl Fn(&M, &M) -> (Vec<f64>, Vec<f64>, bool)) {
        match self.recorded.remove(&slot) {
            Some(r) => {
                let (a, b, flags) = values(&r, m);
                self.cmp.values(slot, &a, &b, flags);
            }
            None => self.cmp.diff.unmatched += 1,
        }
    }

    /// The comparison, counting recorded messages up to `last` that were not regenerated.
    fn finish(mut self, last: u64) -> TopicDiff {
        self.cmp.diff.unmatched += self.recorded.range(..=last).count() as u64;
        self.cmp.diff
    }
}

fn estimate_values(r: &FaultEstimate, e: &FaultEstimate) -> (Vec<f64>, Vec<f64>, bool) {
    let flags = r.fresh == e.fresh && r.conditions_ok == e.conditions_ok && r.channels == e.channels;
    let with_gamma = |m: &FaultEstimate| m.estimate.iter().copied().chain([m.gamma]).collect();
    (with_gamma(r), with_gamma(e), flags)
}

fn command_values(r: &Command, c: &Command) -> (Vec<f64>, Vec<f64>, bool) {
    (r.values.clone(), c.values.clone(), r.apply_from_slot == c.apply_from_slot && r.subsystem == c.subsystem)
}

fn state_values(r: &StateEstimate, m: &StateEstimate) -> (Vec<f64>, Vec<f64>, bool) {
    let flags = r.subsystem == m.subsystem
        && r.sample_unit == m.sample_unit
        && r.previous_period == m.previous_period
        && r.measured == m.measured;
    let numbers = |m: &StateEstimate| m.x_hat.iter().chain(&m.residual).copied().collect();
    (numbers(r), numbers(m), flags)
}

/// Replays the bag at `path`, recorded from `suite`, into fresh estimators and compares.
/// Centralized: the MCU on `/coordinator1/measurements`, compared on `/fe/mcu/estimate` and
/// `/mcu/command`. Decentralized: each control station on its `/tank{i}/level` and the
/// other stations' recorded `/cs{l}/state` (what it received), compared on its
/// `/cs{i}/state`, `/fe/cs{i}/estimate` and `/pump{i}/command`.
///
/// # Errors
/// [`Error::Input`] naming the bag (and the topic): the bag cannot be read, lacks the
/// estimators' input or output topics, or holds a message that is not of its topic's
/// type. A difference is not an error: it is in the report.
pub fn replay_estimate(suite: &Suite, path: &Path) -> Result<ReplayReport, Error> {
    let reader = Reader::open(path).map_err(|e| InputError::new(path, "(bag)", e))?;
    let bag = Bag { reader, path };
    let report = match &suite.scenario.estimator {
        Estimator::Krein(_) => centralized(suite, &bag),
        Estimator::Observer(_) => decentralized(suite, &bag),
    };
    Ok(report?)
}

/// The last slot with a recorded estimate among `outputs` (one per estimator), which the
/// replay runs the estimators up to. A recording of the suite has an estimate at every
/// unit; one whose estimates cover less than half of the units up to their last slot (a
/// damaged or foreign bag: a slot of 2^64 - 1 would replay for ever) is refused.
fn last_slot<M>(bag: &Bag, suite: &Suite, outputs: &[&Output<M>], topic: &str) -> Result<u64, InputError> {
    let last = outputs
        .iter()
        .filter_map(|o| o.recorded.keys().next_back().copied())
        .max()
        .ok_or_else(|| InputError::new(bag.path, topic, "no recorded estimate"))?;
    let per_unit = suite.slots_per_period() / suite.scenario.model.schedule.theta() as u64;
    let units = last / per_unit.max(1) + 1;
    let recorded = outputs.iter().map(|o| o.recorded.len() as u64).max().unwrap_or(0);
    if recorded.saturating_mul(2) < units {
        return Err(InputError::new(
            bag.path,
            topic,
            format!("the estimates end at slot {last} but only {recorded} of its {units} units have one"),
        ));
    }
    Ok(last)
}

fn centralized(suite: &Suite, bag: &Bag) -> Result<ReplayReport> {
    let s = &suite.scenario;
    let spp = suite.slots_per_period();
    let inputs: BTreeMap<u64, Measurement> = bag.by_slot(topic::MEASUREMENTS, |m: &Measurement| m.slot)?;
    let mut est = Output::read(bag, topic::ESTIMATE, |m: &FaultEstimate| m.slot)?;
    let mut cmd = Output::read(bag, topic::COMMAND, |m: &Command| m.slot)?;
    let last = last_slot(bag, suite, &[&est], topic::ESTIMATE)?;
    let mut mcu = McuUnit::new(s)?;
    for slot in 0..=last {
        let Some(u) = s.model.schedule.unit_starting_at((slot % spp) as usize) else { continue };
        let (e, c) = mcu.unit(slot, u.j, inputs.get(&slot), |_| {});
        est.check(slot, &e, estimate_values);
        if let Some(c) = c {
            cmd.check(slot, &c, command_values);
        }
    }
    Ok(ReplayReport { topics: vec![est.finish(last), cmd.finish(last)] })
}

fn decentralized(suite: &Suite, bag: &Bag) -> Result<ReplayReport> {
    let s = &suite.scenario;
    let spp = suite.slots_per_period();
    let n = s.model.plant.len();
    let mut levels = Vec::new();
    let mut received: Vec<BTreeMap<u64, StateEstimate>> = Vec::new();
    let (mut states, mut estimates, mut commands) = (Vec::new(), Vec::new(), Vec::new());
    let mut stations = Vec::new();
    for i in 0..n {
        levels.push(bag.by_slot(&suite.output_topic(i), |m: &Measurement| m.slot)?);
        received.push(bag.by_slot(&topic::cs_state(i), |m: &StateEstimate| m.slot)?);
        states.push(Output::read(bag, &topic::cs_state(i), |m: &StateEstimate| m.slot)?);
        estimates.push(Output::read(bag, &topic::cs_estimate(i), |m: &FaultEstimate| m.slot)?);
        let cs = CsUnit::new(s, i)?;
        commands.push(match suite.actuator_of(i) {
            Some(a) => Some(Output::read(bag, &a.topic, |m: &Command| m.slot)?),
            None => None,
        });
        stations.push(cs);
    }
    let last = last_slot(bag, suite, &estimates.iter().collect::<Vec<_>>(), "/fe/cs*/estimate")?;
    for slot in 0..=last {
        let Some(u) = s.model.schedule.unit_starting_at((slot % spp) as usize) else { continue };
        for (i, cs) in stations.iter_mut().enumerate() {
            let y = if u.subsystems_updated.contains(&i) { levels[i].get(&slot) } else { None };
            let (st, c) = cs.measure(slot, u.j, y);
            states[i].check(slot, &st, state_values);
            if let (Some(c), Some(out)) = (c, commands[i].as_mut()) {
                out.check(slot, &c, command_values);
            }
        }
        for (i, cs) in stations.iter_mut().enumerate() {
            let others: Vec<(usize, Option<&StateEstimate>)> =
                (0..n).filter(|&l| l != i).map(|l| (l, received[l].get(&slot))).collect();
            let e = cs.update(slot, u.j, &others, |_| {});
            estimates[i].check(slot, &e, estimate_values);
        }
    }
    let mut topics: Vec<TopicDiff> = estimates.into_iter().map(|o| o.finish(last)).collect();
    topics.extend(states.into_iter().map(|o| o.finish(last)));
    topics.extend(commands.into_iter().flatten().map(|o| o.finish(last)));
    Ok(ReplayReport { topics })
}
