//! `fault_injector`: proxies every configured topic (`<topic>_raw` in, `<topic>` out) and
//! applies the active injections ([`wncs::sim::injection`]) to each message by its slot.
//!
//! Injections come from the launch file's fault file and live from
//! `/fault_injection/command` (FaultInjection SET replaces by name, CLEAR removes by name
//! or, with an empty name, all). Every activation and deactivation, at the first message
//! of the proxied topic inside (past) the window, is published on
//! `/fault_injection/events` with the injection's fields and the slot: the ground truth
//! the supervisor scores against.
//!
//! The injector forwards as messages arrive and so never holds the clock back: it reports
//! the whole run done once it is ready. In lockstep a live command acts from the first
//! message of its window not yet forwarded; send it with `start_slot` ahead of the run
//! and the run stays deterministic (the event says from which slot it acted).

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::Result;
use std::time::{Duration, Instant};
use wncs::sim::injection::{Injection, InjectionSpec, Packet, Proxy};
use wncs_msgs::msg::{Command, FaultInjection, Measurement};

/// A proxied message type.
trait Proxied: wncs_msgs::RosMessage + crate::runtime::Slotted {
    fn packet(&self, unit: usize) -> Packet;
    fn with(&self, p: &Packet) -> Self;
}

impl Proxied for Measurement {
    fn packet(&self, unit: usize) -> Packet {
        let valid = (0..self.values.len()).map(|i| self.valid.get(i).copied().unwrap_or(true)).collect();
        Packet { slot: self.slot, unit, values: self.values.clone(), valid }
    }
    fn with(&self, p: &Packet) -> Self {
        Measurement { values: p.values.clone(), valid: p.valid.clone(), ..self.clone() }
    }
}

/// A command counts from the slot it is in force (an actuator fault's window is the time
/// the pump runs with it). It has no validity flags: a lost command carries no finite
/// value, which a pump ignores (it holds the last one).
impl Proxied for Command {
    fn packet(&self, unit: usize) -> Packet {
        Packet { slot: self.apply_from_slot, unit, values: self.values.clone(), valid: vec![true; self.values.len()] }
    }
    fn with(&self, p: &Packet) -> Self {
        let values = p.values.iter().zip(&p.valid).map(|(v, ok)| if *ok { *v } else { f64::NAN }).collect();
        Command { values, ..self.clone() }
    }
}

/// One proxied topic.
struct Link<M: Proxied> {
    topic: String,
    input: In<M>,
    output: Out<M>,
    proxy: Proxy,
    /// The message held for a reorder and since when (wall time).
    held: Option<(M, Instant)>,
    /// How long a reorder holds a message at most: the topic's cycle.
    hold_limit: Duration,
}

/// Activation bookkeeping of one injection.
struct Live {
    injection: Injection,
    activated: bool,
    deactivated: bool,
    cleared: bool,
}

impl Live {
    fn new(injection: Injection) -> Self {
        Live { injection, activated: false, deactivated: false, cleared: false }
    }
}

fn event(ctx: &NodeCtx<'_>, action: u8, i: &Injection, slot: u64) -> FaultInjection {
    FaultInjection {
        header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), "fault_injector"),
        action,
        name: i.name.clone(),
        topic: i.topic.clone(),
        channel: i.channel.clone(),
        kind: i.kind.name().into(),
        magnitude: i.magnitude,
        pattern: match &i.kind {
            wncs::sim::injection::Kind::DropPattern(p) => p.clone(),
            _ => Vec::new(),
        },
        start_slot: i.start_slot,
        end_slot: if i.end_slot == u64::MAX { 0 } else { i.end_slot },
        slot,
    }
}

impl<M: Proxied> Link<M> {
    /// The link of proxied topic `t`, the `n`-th of the suite.
    fn new(ctx: &mut NodeCtx<'_>, n: usize, t: &str) -> Result<Self> {
        let suite = ctx.suite;
        let hold_limit = match suite.class(t) {
            crate::qos::TopicClass::Periodic { t_cyc } => Duration::from_secs_f64(t_cyc),
            _ => Duration::from_secs_f64(suite.t_period()),
        };
        Ok(Link {
            topic: t.to_string(),
            input: ctx.subscribe(&topic::raw(t))?,
            output: ctx.publish(t)?,
            proxy: Proxy::new(suite.scenario.noise.seed.wrapping_add(1000 + n as u64)),
            held: None,
            hold_limit,
        })
    }

    /// Forwards what has arrived; returns whether anything did.
    fn pump(&mut self, ctx: &NodeCtx<'_>, live: &mut [Live], events: &Out<FaultInjection>) -> Result<bool> {
        let sched = &ctx.suite.scenario.model.schedule;
        let spp = ctx.suite.slots_per_period();
        let arrived = self.input.drain()?;
        for m in &arrived {
            let within = (m.belongs_to() % spp) as usize;
            let unit = sched.units.iter().rposition(|u| u.first_slot <= within).unwrap_or(0);
            let slot = m.belongs_to();
            for l in live.iter_mut().filter(|l| l.injection.topic == self.topic) {
                if !l.activated && !l.cleared && l.injection.active(slot) {
                    l.activated = true;
                    events.send(event(ctx, FaultInjection::ACTIVATED, &l.injection, slot))?;
                } else if l.activated && !l.deactivated && (l.cleared || slot >= l.injection.end_slot) {
                    // The event's slot is when it stopped acting (a clear ends it early).
                    l.deactivated = true;
                    events.send(event(ctx, FaultInjection::DEACTIVATED, &l.injection, slot))?;
                }
            }
            let active: Vec<&Injection> =
                live.iter().filter(|l| l.injection.topic == self.topic && !l.cleared).map(|l| &l.injection).collect();
            let out = self.proxy.apply(&active, m.packet(unit));
            for p in &out {
                let original = match &self.held {
                    Some((h, _)) if h.belongs_to() == p.slot && p.slot != slot => h.clone(),
                    _ => m.clone(),
                };
                self.output.send(original.with(p))?;
            }
            if self.proxy.holds() && !out.iter().any(|p| p.slot == slot) {
                self.held = Some((m.clone(), Instant::now()));
            } else if !self.proxy.holds() {
                self.held = None;
            }
        }
        if let Some((m, since)) = &self.held {
            if since.elapsed() >= self.hold_limit {
                if let Some(p) = self.proxy.take_held() {
                    self.output.send(m.with(&p))?;
                }
                self.held = None;
            }
        }
        Ok(!arrived.is_empty())
    }
}

/// Runs the fault injector.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let mut measurements: Vec<Link<Measurement>> = Vec::new();
    let mut commands: Vec<Link<Command>> = Vec::new();
    for (n, t) in suite.proxied.iter().enumerate() {
        if t.ends_with("/command") {
            commands.push(Link::new(ctx, n, t)?);
        } else {
            measurements.push(Link::new(ctx, n, t)?);
        }
    }
    let mut control: In<FaultInjection> = ctx.subscribe(topic::INJECTION_COMMAND)?;
    let events: Out<FaultInjection> = ctx.publish(topic::INJECTION_EVENTS)?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&control, &events];
    for l in &measurements {
        endpoints.extend([&l.input as &dyn Endpoint, &l.output]);
    }
    for l in &commands {
        endpoints.extend([&l.input as &dyn Endpoint, &l.output]);
    }
    ctx.ready(&endpoints).await?;
    ctx.ack(suite.end_slot)?;
    let mut live: Vec<Live> = suite.injections.iter().cloned().map(Live::new).collect();
    loop {
        for c in control.drain()? {
            apply_command(ctx, &mut live, &c);
        }
        let mut busy = false;
        for l in &mut measurements {
            busy |= l.pump(ctx, &mut live, &events)?;
        }
        for l in &mut commands {
            busy |= l.pump(ctx, &mut live, &events)?;
        }
        let holding = measurements.iter().any(|l| l.held.is_some()) || commands.iter().any(|l| l.held.is_some());
        if !busy && !holding && ctx.run_over()? {
            break;
        }
        if !busy {
            smol::Timer::after(Duration::from_micros(200)).await;
        }
    }
    Ok(())
}

/// The injection a FaultInjection message describes (a SET command or an event).
pub(crate) fn spec_of(c: &FaultInjection) -> InjectionSpec {
    InjectionSpec {
        name: c.name.clone(),
        topic: c.topic.clone(),
        channel: c.channel.clone(),
        kind: c.kind.clone(),
        magnitude: c.magnitude,
        pattern: c.pattern.clone(),
        start_slot: c.start_slot,
        end_slot: c.end_slot,
    }
}

/// SET or CLEAR from `/fault_injection/command`.
fn apply_command(ctx: &NodeCtx<'_>, live: &mut Vec<Live>, c: &FaultInjection) {
    match c.action {
        FaultInjection::SET => {
            let spec = spec_of(c);
            let theta = ctx.suite.scenario.model.schedule.theta();
            match spec.build() {
                Ok(i) if !c.pattern.is_empty() && c.pattern.len() != theta => ctx.log(&format!(
                    "{}: {}: the pattern needs {theta} entries, one per TDMA unit: ignored",
                    topic::INJECTION_COMMAND,
                    i.name
                )),
                Ok(i) if ctx.suite.proxied.contains(&i.topic) => {
                    ctx.log(&format!(
                        "SET {} on {} ({} {}) slots {}..{}",
                        i.name,
                        i.topic,
                        i.kind.name(),
                        i.magnitude,
                        i.start_slot,
                        c.end_slot
                    ));
                    // A replaced injection stops acting now: cleared, its deactivation
                    // event goes out with the next message of its topic.
                    for l in live.iter_mut().filter(|l| l.injection.name == i.name) {
                        l.cleared = true;
                    }
                    live.push(Live::new(i));
                }
                Ok(i) => ctx.log(&format!(
                    "{}: {} is not a proxied topic (proxied: {:?})",
                    topic::INJECTION_COMMAND,
                    i.topic,
                    ctx.suite.proxied
                )),
                Err((field, m)) => ctx.log(&format!("{}: {field}: {m}: ignored", topic::INJECTION_COMMAND)),
            }
        }
        FaultInjection::CLEAR => {
            for l in live.iter_mut().filter(|l| c.name.is_empty() || l.injection.name == c.name) {
                // Ends at the next message; the deactivation event names its slot.
                l.cleared = true;
            }
            ctx.log(&format!("CLEAR {}", if c.name.is_empty() { "all" } else { &c.name }));
        }
        a => ctx.log(&format!("{}: action {a} is not SET or CLEAR: ignored", topic::INJECTION_COMMAND)),
    }
}
