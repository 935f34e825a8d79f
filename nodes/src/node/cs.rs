//! `cs{i}`: control station `i` of the decentralized architecture (Chapter 5, Fig. 5.1),
//! running the library's [`Station`] (its own sensor link, its observer (5.2)/(5.11) and
//! the laws of its sub-system's inputs: for a tank with a pump, its PI loop), wired as
//! `wncs simulate` wires the stations.
//!
//! At every arithmetic unit `j`:
//! 1. if sensor `i` samples at `j`, the station reads `/tank{i}/level` (`/<name>/output`
//!    for a `coupled_lti` sub-system; in realtime by the end of the sample's TDMA slot, a
//!    sample missing then is lost), [`Station::measure`]s it, and publishes its samples and
//!    residuals ([`Broadcast`]) on `/cs{i}/state`; at unit 0 a station whose sub-system has
//!    inputs publishes the command for the next period on its actuator's topic
//!    (`/pump{p}/command`, `/<name>/input`; `apply_from_slot` = the next period's first
//!    slot, as the coordinator relays the MCU's command in the centralized suite);
//! 2. it collects the other stations' `/cs{l}/state` of the same slot (lockstep: waits;
//!    realtime: until the end of the unit's command slot, as the MCU waits for its
//!    packet), [`Station::update`]s and publishes `/fe/cs{i}/estimate`.
//!
//! A state that did not come (realtime) or does not fit the plant (wrong sub-system or
//! lengths, non-finite values) is not received: each of that station's samples is then
//! held at its last received estimate with a zero residual (nothing is learnt from it, as
//! from a lost sample, [`wncs::estimate::observer::StationObserver::measure`]). So the
//! observer's step always finds every sample it reads and never panics. In lockstep every
//! state comes, and the estimates equal the in-process run's.
//!
//! The estimate's `gamma` is the design's `γ` and `conditions_ok` its verification as the
//! summary states it: spectral radius of the error monodromy below 1 and the exact l2
//! gain within `γ`.

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::{anyhow, bail, Result};
use wncs::estimate::observer::Broadcast;
use wncs::periodic::lifting::BufferEntry;
use wncs::sim::scenario::{Estimator, Scenario};
use wncs::sim::station::Station;
use wncs_msgs::msg::{Command, FaultEstimate, Measurement, StateEstimate};

/// Control station `i` at the level of messages: its level in, state (and at unit 0 the
/// command) out; the other stations' states in, estimate out. The node runs it on what
/// arrives, `wncs bag replay-estimate` on what a bag recorded.
pub struct CsUnit {
    i: usize,
    name: String,
    station: Station,
    held: Held,
    channels: Vec<String>,
    outputs: usize,
    /// The first of the sub-system's inputs (a tank's pump), if it has any.
    pump: Option<usize>,
    /// Rows of the sub-system's output.
    rows: usize,
    gamma: f64,
    conditions_ok: bool,
    spp: u64,
    t_slot: f64,
    /// States of station `l` that did not fit (rejected), per `l`.
    pub rejected: Vec<u64>,
}

impl CsUnit {
    /// Station `i` of scenario `s`.
    ///
    /// # Errors
    /// If the scenario runs a centralized estimator, `i` is not a sub-system, or the
    /// observer design does not fit the scenario's model.
    pub fn new(s: &Scenario, i: usize) -> Result<Self> {
        let name = format!("cs{}", i + 1);
        let Estimator::Observer(o) = &s.estimator else {
            bail!("{name} runs the decentralized observer; scenario `{}` runs a centralized estimator", s.name);
        };
        let plant = &s.model.plant;
        let n = plant.len();
        if i >= n {
            bail!("{name}: the plant has {n} sub-systems");
        }
        let offsets = plant.offsets(|x| x.s());
        // The stations of every sub-system: this one runs, the others give the initial
        // estimates a missing broadcast is held at.
        let mut stations = s.stations(o).map_err(|e| anyhow!("{name}: {e}"))?;
        let initial: Vec<Vec<Broadcast>> = stations.iter().map(|cs| cs.clone().measure(0, 0, None).1).collect();
        let held = Held::new(s, initial)?;
        let station = stations.swap_remove(i);
        let gamma = s.gamma();
        let v = o.gains.verification;
        Ok(CsUnit {
            i,
            pump: Some(s.plant().inputs_of(i)).filter(|r| !r.is_empty()).map(|r| r.start),
            rows: plant.subsystems()[i].m(),
            station,
            held,
            channels: plant.fault_channels()[offsets[i]..offsets[i + 1]].to_vec(),
            outputs: plant.subsystems()[i].c.nrows(),
            gamma,
            conditions_ok: v.spectral_radius < 1.0 && (gamma.is_nan() || v.l2_gain <= gamma),
            spp: s.model.schedule.slots_per_period() as u64,
            t_slot: s.model.schedule.t_slot,
            rejected: vec![0; n],
            name,
        })
    }

    /// Phase 1 of unit `j` starting at `slot`: the station's level message (`None`: not
    /// there, or the sensor does not sample at `j`): its state and, at unit 0 with a
    /// pump, the command for the next period.
    pub fn measure(&mut self, slot: u64, j: usize, level: Option<&Measurement>) -> (StateEstimate, Option<Command>) {
        let y: Option<Vec<f64>> = crate::node::readings(level, self.rows).into_iter().collect();
        let (command, sent) = self.station.measure(slot / self.spp, j, y.as_deref());
        let header = wncs_msgs::slot_header(slot, self.t_slot, &self.name);
        let command = command.zip(self.pump).map(|(c, p)| Command {
            header: header.clone(),
            slot,
            apply_from_slot: slot - slot % self.spp + self.spp,
            subsystem: p as u32,
            values: c,
        });
        (state_message(header, slot, self.i, self.outputs, &sent), command)
    }

    /// Phase 2 of unit `j` starting at `slot`: the other stations' states `(l, message)`
    /// (`None`: did not come; one that does not fit is rejected and, the first time,
    /// said so in `log`; either is held): the estimate.
    pub fn update(
        &mut self,
        slot: u64,
        j: usize,
        others: &[(usize, Option<&StateEstimate>)],
        mut log: impl FnMut(&str),
    ) -> FaultEstimate {
        let mut received = Vec::new();
        for &(l, m) in others {
            let got = m.and_then(|m| match self.held.parse(m, l) {
                Ok(b) => Some(b),
                Err(e) => {
                    if self.rejected[l] == 0 {
                        log(&format!("{} at slot {slot}: {e}; held (logged once)", topic::cs_state(l)));
                    }
                    self.rejected[l] += 1;
                    None
                }
            });
            received.extend(self.held.complete(j, l, got));
        }
        let step = self.station.update(&received);
        FaultEstimate {
            header: wncs_msgs::slot_header(slot, self.t_slot, &self.name),
            slot,
            source: self.name.clone(),
            estimator: "observer".into(),
            channels: self.channels.clone(),
            fresh: vec![step.fresh; step.f_hat.len()],
            estimate: step.f_hat,
            gamma: self.gamma,
            conditions_ok: self.conditions_ok,
        }
    }
}

/// Runs control station `i`.
pub async fn run(ctx: &mut NodeCtx<'_>, i: usize) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let n = s.model.plant.len();
    let mut cs = CsUnit::new(s, i)?;
    let mut level: In<Measurement> = ctx.subscribe(&suite.output_topic(i))?;
    let mut others: Vec<(usize, In<StateEstimate>)> = Vec::new();
    for l in (0..n).filter(|&l| l != i) {
        others.push((l, ctx.subscribe(&topic::cs_state(l))?));
    }
    let state: Out<StateEstimate> = ctx.publish(&topic::cs_state(i))?;
    let estimate: Out<FaultEstimate> = ctx.publish(&topic::cs_estimate(i))?;
    let pump: Option<Out<Command>> = suite.actuator_of(i).map(|a| ctx.publish(&a.topic)).transpose()?;
    let mut measured: Option<In<Command>> =
        suite.measured_inputs().then(|| ctx.subscribe(topic::MEASURED_INPUTS)).transpose()?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&level, &state, &estimate];
    endpoints.extend(others.iter().map(|(_, e)| e as &dyn Endpoint));
    endpoints.extend(measured.iter().map(|e| e as &dyn Endpoint));
    if let Some(p) = &pump {
        endpoints.push(p);
    }
    ctx.ready(&endpoints).await?;

    let spp = suite.slots_per_period();
    let own = s.plant().inputs_of(i);
    let mut slot = 0;
    while ctx.begin(slot).await? {
        if let (Some(m), 0) = (measured.as_mut(), slot % spp) {
            if let Some(u) = super::command_values(ctx, m, slot, s.initial_command.len()).await? {
                cs.station.set_inputs(&u[own.clone()]);
            }
        }
        if let Some(u) = sched.unit_starting_at((slot % spp) as usize) {
            let y =
                if u.subsystems_updated.contains(&i) { level.at(slot, ctx.sample_deadline(u, i)).await? } else { None };
            let (st, command) = cs.measure(slot, u.j, y.as_ref());
            state.send(st)?;
            if let (Some(c), Some(p)) = (command, &pump) {
                p.send(c)?;
            }
            // Other station -> its state -> here: two hops within the unit, due by the end
            // of its command slot, as the MCU's chain sensor -> coordinator -> MCU.
            let deadline = ctx.step_deadline(u);
            let mut got = Vec::with_capacity(others.len());
            for (l, input) in &mut others {
                got.push((*l, input.at(slot, deadline).await?));
            }
            let view: Vec<(usize, Option<&StateEstimate>)> = got.iter().map(|(l, m)| (*l, m.as_ref())).collect();
            estimate.send(cs.update(slot, u.j, &view, |msg| ctx.warn(msg)))?;
        }
        ctx.done(slot)?;
        slot += 1;
    }
    let missed: Vec<String> = others
        .iter()
        .filter(|(l, input)| input.misses + cs.rejected[*l] > 0)
        .map(|(l, input)| format!("{}: {} missed, {} rejected", topic::cs_state(*l), input.misses, cs.rejected[*l]))
        .collect();
    if !missed.is_empty() {
        ctx.warn(&format!("held the states of other stations: {}", missed.join("; ")));
    }
    if let Some(n) = cs.station.relinearisations() {
        ctx.info(&format!("re-linearised the observer's model {n} times"));
    }
    ctx.finish().await
}

/// The message of a station's broadcast at `slot`: its samples in buffer order, `x̂` and
/// residual flattened sample after sample (an unmeasured residual as zeros).
/// `p` is the sub-system's number of outputs.
pub fn state_message(
    header: wncs_msgs::std_msgs::msg::Header,
    slot: u64,
    i: usize,
    p: usize,
    sent: &[Broadcast],
) -> StateEstimate {
    let mut m = StateEstimate { header, slot, subsystem: i as u32, ..Default::default() };
    for b in sent {
        m.sample_unit.push(b.entry.unit as u32);
        m.previous_period.push(b.entry.previous_period);
        m.measured.push(b.r.is_some());
        m.x_hat.extend(b.x.iter());
        match &b.r {
            Some(r) => m.residual.extend(r.iter()),
            None => m.residual.extend(std::iter::repeat_n(0.0, p)),
        }
    }
    m
}

/// What a station knows of the others: the buffer layout of every unit, the size of their
/// samples and the last broadcast received from each (to hold when one does not come).
struct Held {
    layout: Vec<Vec<BufferEntry>>,
    /// Per sub-system: a zero state and a zero residual of its size (vectors to fill: the
    /// node crate builds its vectors from these, it has no linear algebra of its own).
    zero_x: Vec<Broadcast>,
    zero_r: Vec<Broadcast>,
    last: Vec<Vec<Broadcast>>,
}

impl Held {
    /// From the stations' broadcasts at unit 0 before any sample (the initial estimates).
    fn new(s: &Scenario, initial: Vec<Vec<Broadcast>>) -> Result<Self> {
        let subs = s.model.plant.subsystems();
        let mut zero_x = Vec::new();
        let mut zero_r = Vec::new();
        for (l, b) in initial.iter().enumerate() {
            let with_r = b.iter().find(|b| b.r.is_some());
            let (Some(first), Some(with_r)) = (b.first(), with_r) else {
                bail!("sub-system {l} has no measured sample in the buffer of unit 0");
            };
            let mut x = first.clone();
            x.x.fill(0.0);
            x.r = None;
            let mut r = with_r.clone();
            r.x.fill(0.0);
            if let Some(v) = r.r.as_mut() {
                v.fill(0.0);
            }
            if x.x.len() != subs[l].n() || r.r.as_ref().map(|r| r.len()) != Some(subs[l].c.nrows()) {
                bail!("sub-system {l}: the observer's samples do not have the plant's sizes");
            }
            zero_x.push(x);
            zero_r.push(r);
        }
        Ok(Held { layout: s.model.lifted.layout.clone(), zero_x, zero_r, last: initial })
    }

    /// The broadcast of station `l` in `m`, if it fits: the sub-system, one unit,
    /// period flag and measured flag per sample, `n_l` state and `p_l` residual values
    /// per sample, all finite.
    fn parse(&self, m: &StateEstimate, l: usize) -> Result<Vec<Broadcast>, String> {
        let (n, p) = (self.zero_x[l].x.len(), self.zero_r[l].r.as_ref().map_or(0, |r| r.len()));
        let count = m.sample_unit.len();
        if m.subsystem as usize != l {
            return Err(format!("sub-system {} instead of {l}", m.subsystem));
        }
        if m.previous_period.len() != count
            || m.measured.len() != count
            || m.x_hat.len() != count * n
            || m.residual.len() != count * p
        {
            return Err(format!(
                "{count} samples with {} period flags, {} measured flags, {} states and {} residuals \
                 (expected {n} and {p} per sample)",
                m.previous_period.len(),
                m.measured.len(),
                m.x_hat.len(),
                m.residual.len()
            ));
        }
        if !m.x_hat.iter().chain(&m.residual).all(|v| v.is_finite()) {
            return Err("non-finite values".into());
        }
        Ok((0..count)
            .map(|k| {
                let mut b = self.zero_x[l].clone();
                b.entry = BufferEntry {
                    subsystem: l,
                    unit: m.sample_unit[k] as usize,
                    previous_period: m.previous_period[k],
                };
                b.x.iter_mut().zip(&m.x_hat[k * n..(k + 1) * n]).for_each(|(d, v)| *d = *v);
                if m.measured[k] {
                    let mut r = self.zero_r[l].r.clone().unwrap_or_else(|| b.x.clone());
                    r.iter_mut().zip(&m.residual[k * p..(k + 1) * p]).for_each(|(d, v)| *d = *v);
                    b.r = Some(r);
                }
                b
            })
            .collect())
    }

    /// Station `l`'s samples of unit `j` as the update reads them: every entry of the
    /// buffer layout that belongs to `l`, from `got` where it has it (an unmeasured
    /// residual as zero), else held at the last received estimate of that sample (or of
    /// the newest sample of `l`) with a zero residual.
    fn complete(&mut self, j: usize, l: usize, got: Option<Vec<Broadcast>>) -> Vec<Broadcast> {
        let mut got = got.unwrap_or_default();
        let zero_r = self.zero_r[l].r.clone();
        let last = &self.last[l];
        let out: Vec<Broadcast> = self.layout[j]
            .iter()
            .filter(|e| e.subsystem == l)
            .map(|e| match got.iter().position(|b| b.entry == *e) {
                Some(k) => {
                    let mut b = got.swap_remove(k);
                    if b.r.is_none() {
                        b.r = zero_r.clone();
                    }
                    b
                }
                None => {
                    let from = last
                        .iter()
                        .find(|b| b.entry == *e)
                        .or_else(|| last.iter().find(|b| b.entry.unit == e.unit))
                        .or_else(|| last.iter().max_by_key(|b| (!b.entry.previous_period, b.entry.unit)))
                        .unwrap_or(&self.zero_x[l]);
                    Broadcast { entry: *e, x: from.x.clone(), r: zero_r.clone() }
                }
            })
            .collect();
        self.last[l] = out.clone();
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use wncs::params::load_scenario;

    fn scenario() -> Scenario {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/decentralized_short.yaml");
        load_scenario(&file, Default::default()).unwrap()
    }

    /// The stations of `s` over `units` units on made-up samples (some lost), exchanging
    /// their broadcasts directly (`via_messages` false, as `wncs simulate` does) or
    /// through `StateEstimate` messages and [`Held`], where `lost(unit, from, to)` drops one.
    fn run(
        s: &Scenario,
        units: usize,
        via_messages: bool,
        lost: impl Fn(usize, usize, usize) -> bool,
    ) -> Vec<Vec<f64>> {
        let Estimator::Observer(o) = &s.estimator else { panic!("an observer scenario") };
        let mut stations = s.stations(o).unwrap();
        let initial: Vec<Vec<Broadcast>> = stations.iter().map(|cs| cs.clone().measure(0, 0, None).1).collect();
        let mut held: Vec<Held> = (0..3).map(|_| Held::new(s, initial.clone()).unwrap()).collect();
        let theta = s.model.schedule.theta();
        let mut out = Vec::new();
        for step in 0..units {
            let j = step % theta;
            let updated = &s.model.schedule.units[j].subsystems_updated;
            let sent: Vec<Vec<Broadcast>> = stations
                .iter_mut()
                .enumerate()
                .map(|(i, cs)| {
                    let y = (updated.contains(&i) && step % 11 != 5)
                        .then(|| s.initial_levels()[i] + 0.01 * (step as f64 * 0.1 + i as f64).sin());
                    cs.measure((step / theta) as u64, j, y.as_ref().map(std::slice::from_ref)).1
                })
                .collect();
            let messages: Vec<StateEstimate> =
                sent.iter().enumerate().map(|(i, b)| state_message(Default::default(), step as u64, i, 1, b)).collect();
            let mut row = Vec::new();
            for (i, cs) in stations.iter_mut().enumerate() {
                let mut received = Vec::new();
                for l in (0..3).filter(|&l| l != i) {
                    if via_messages {
                        let got = (!lost(step, l, i)).then(|| held[i].parse(&messages[l], l).unwrap());
                        received.extend(held[i].complete(j, l, got));
                    } else {
                        received.extend(sent[l].iter().cloned());
                    }
                }
                row.extend(cs.update(&received).f_hat);
            }
            out.push(row);
        }
        out
    }

    /// The message carries a broadcast faithfully: the stations exchanging messages
    /// estimate exactly as those exchanging the library's broadcasts.
    #[test]
    fn messages_carry_the_broadcasts_exactly() {
        let s = scenario();
        let direct = run(&s, 400, false, |_, _, _| false);
        let messages = run(&s, 400, true, |_, _, _| false);
        assert_eq!(direct, messages);
        assert!(direct.iter().flatten().any(|&f| f != 0.0));
    }

    /// Missing states (realtime) are held: no panic, finite estimates, and a different
    /// run from the complete exchange.
    #[test]
    fn missing_states_are_held() {
        let s = scenario();
        let complete = run(&s, 400, true, |_, _, _| false);
        let holey = run(&s, 400, true, |step, from, to| (step + from + 2 * to) % 5 == 0 || step == 0);
        assert!(holey.iter().flatten().all(|f| f.is_finite()));
        assert_ne!(complete, holey);
        let all_lost = run(&s, 100, true, |_, _, _| true);
        assert!(all_lost.iter().flatten().all(|f| f.is_finite()));
    }

    /// A state that does not fit the plant is rejected, with the reason.
    #[test]
    fn malformed_states_are_rejected() {
        let s = scenario();
        let Estimator::Observer(o) = &s.estimator else { panic!("an observer scenario") };
        let initial: Vec<Vec<Broadcast>> =
            s.stations(o).unwrap().iter_mut().map(|cs| cs.measure(0, 0, None).1).collect();
        let held = Held::new(&s, initial.clone()).unwrap();
        let good = state_message(Default::default(), 0, 1, 1, &initial[1]);
        assert_eq!(held.parse(&good, 1).unwrap(), initial[1]);
        assert!(held.parse(&good, 2).unwrap_err().contains("sub-system 1 instead of 2"));
        let mut short = good.clone();
        short.x_hat.pop();
        assert!(held.parse(&short, 1).is_err());
        let mut nan = good.clone();
        nan.residual[0] = f64::NAN;
        assert!(held.parse(&nan, 1).unwrap_err().contains("non-finite"));
    }
}
