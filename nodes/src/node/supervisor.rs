//! `supervisor`: consumes the estimates, raises and clears alarms with persistence,
//! publishes `/diagnostics`, and at the end writes `summary.json`, `trace.csv` and the
//! plots from its own view of the run (DESIGN.md section 6: the same figures as
//! `wncs simulate`, computed by the same function).
//!
//! * Alarm: a channel's estimate beyond its threshold for `persistence_s` of sim time
//!   raises it; back within for as long clears it. Each transition is a FaultAlarm on
//!   `/supervisor/alarm` (TransientLocal).
//! * Diagnostics, once per second of sim time: one status per estimator, OK, WARN (an
//!   alarm is raised), ERROR (the existence conditions failed in the last second), STALE
//!   (no estimate for longer than the liveliness lease of wall time).

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::{topic, Role};
use crate::Mode;
use anyhow::Result;
use std::path::Path;
use std::time::{Duration, Instant};
use wncs::report::summary::{score_injections, summarise, Acted, AlarmRecord, InjectionScore};
use wncs::report::write_outputs;
use wncs::sim::run::Trace;
use wncs_msgs::diagnostic_msgs::msg::{DiagnosticArray, DiagnosticStatus, KeyValue};
use wncs_msgs::msg::{Command, FaultAlarm, FaultEstimate, FaultInjection, Measurement};

/// Alarm thresholds and persistence.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisorSettings {
    /// Threshold on a sensor fault estimate (m).
    pub sensor_threshold: f64,
    /// Threshold on an actuator fault estimate (m^3/s).
    pub actuator_threshold: f64,
    /// Time beyond (or back within) the threshold before an alarm is raised (cleared), s.
    pub persistence_s: f64,
}

impl Default for SupervisorSettings {
    fn default() -> Self {
        SupervisorSettings { sensor_threshold: 0.02, actuator_threshold: 1e-5, persistence_s: 2.0 }
    }
}

/// One channel's alarm state.
#[derive(Debug, Clone, Default)]
struct Alarm {
    raised: bool,
    /// Since when the estimate has been on the other side of the threshold.
    since: Option<f64>,
}

impl Alarm {
    /// Feeds one estimate at time `t`; returns the new state on a transition.
    fn update(&mut self, t: f64, beyond: bool, persistence: f64) -> Option<bool> {
        if beyond == self.raised {
            self.since = None;
            return None;
        }
        let since = *self.since.get_or_insert(t);
        if t - since >= persistence {
            self.raised = beyond;
            self.since = None;
            return Some(beyond);
        }
        None
    }
}

/// Runs the supervisor; `out` receives the summary and plots at the end.
pub async fn run(ctx: &mut NodeCtx<'_>, settings: SupervisorSettings, out: Option<&Path>) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let channels = s.model.plant.fault_channels();
    let mut estimates: In<FaultEstimate> = ctx.subscribe(topic::ESTIMATE)?;
    let mut commands: In<Command> = ctx.subscribe(topic::COMMAND)?;
    let mut levels: Vec<In<Measurement>> = Vec::new();
    for i in 0..3 {
        levels.push(ctx.subscribe(&topic::level(i))?);
    }
    let alarms: Out<FaultAlarm> = ctx.publish(topic::ALARM)?;
    let diagnostics: Out<DiagnosticArray> = ctx.publish(topic::DIAGNOSTICS)?;
    let mut events: Option<In<FaultInjection>> =
        if suite.roles().contains(&Role::Injector) { Some(ctx.subscribe(topic::INJECTION_EVENTS)?) } else { None };
    let mut endpoints: Vec<&dyn Endpoint> = vec![&estimates, &commands, &alarms, &diagnostics];
    endpoints.extend(levels.iter().map(|e| e as &dyn Endpoint));
    if let Some(e) = &events {
        endpoints.push(e);
    }
    ctx.ready(&endpoints).await?;

    let threshold: Vec<f64> = channels
        .iter()
        .map(|c| if c.ends_with(".sensor") { settings.sensor_threshold } else { settings.actuator_threshold })
        .collect();
    let mut state = vec![Alarm::default(); channels.len()];
    let mut trace =
        Trace { channels: channels.clone(), t_period: sched.t_period, max_gamma_used: s.gamma(), ..Default::default() };
    let true_channel = |c: &str, k: u64| -> f64 { s.faults.iter().filter(|f| f.channel == c).map(|f| f.at(k)).sum() };
    let lease = crate::qos::lease(sched.t_period);
    let spp = suite.slots_per_period();
    let diag_every = (1.0 / sched.t_period).round().max(1.0) as u64;
    let mut level = s.initial_levels;
    let mut flow = s.initial_command();
    let mut next_flow: Option<[f64; 2]> = None;
    let mut last_seen = Instant::now();
    let mut stale = false;
    let mut violated_recently = false;
    let mut last: Option<FaultEstimate> = None;
    let mut latency_us: Vec<f64> = Vec::new();
    let mut alarm_log: Vec<AlarmRecord> = Vec::new();
    let mut event_log: Vec<FaultInjection> = Vec::new();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let k = slot / spp;
        let within = (slot % spp) as usize;
        if within == 0 {
            if let Some(f) = next_flow.take() {
                flow = f;
            }
        }
        if let Some(u) = sched.unit_starting_at(within) {
            for &i in &u.subsystems_updated {
                if let Some(v) = levels[i].at(slot, ctx.deadline()).await?.as_ref().and_then(crate::node::tank::value) {
                    level[i] = v;
                }
            }
            // The estimate of this unit; in lockstep a silent estimator is reported STALE
            // after one lease of wall time, and the wait goes on.
            let estimate = loop {
                let deadline = match suite.mode {
                    Mode::Lockstep => Instant::now() + lease,
                    // The end of the chain sensor -> coordinator -> mcu -> here: within the
                    // unit (T_cyc,min).
                    Mode::Realtime => ctx.deadline_slots(sched.slots_per_base as u32).unwrap_or_else(Instant::now),
                };
                match estimates.at(slot, Some(deadline)).await? {
                    Some(e) => break Some(e),
                    None => {
                        if !stale && last_seen.elapsed() >= lease {
                            stale = true;
                            ctx.log("no estimate from mcu within its lease: STALE");
                            diagnostics.send(status(
                                ctx,
                                slot,
                                last.as_ref(),
                                DiagnosticStatus::STALE,
                                "no estimate within the lease",
                            ))?;
                        }
                        if suite.mode == Mode::Realtime {
                            break None;
                        }
                    }
                }
            };
            if suite.mode == Mode::Lockstep && u.j == 0 {
                next_flow = commands.at(slot - within as u64 + spp, None).await?.and_then(|c| flows(&c));
            }
            if let Some(e) = estimate {
                // Sensor to estimate: the level's source timestamp at its tank to the
                // estimate's arrival here (one host, one clock).
                let sensor = u.subsystems_updated.first().and_then(|&i| levels[i].stamp(slot)).and_then(|s| s.sent_ns);
                if let (Some(sent), Some(got)) = (sensor, estimates.stamp(slot)) {
                    latency_us.push((got.arrived_ns - sent) as f64 / 1e3);
                }
                last_seen = Instant::now();
                stale = false;
                let t = k as f64 * sched.t_period + u.offset;
                if !e.conditions_ok {
                    trace.violations += 1;
                    violated_recently = true;
                }
                trace.max_gamma_used = trace.max_gamma_used.max(e.gamma);
                let f_hat: Vec<f64> =
                    (0..channels.len()).map(|c| e.estimate.get(c).copied().unwrap_or(f64::NAN)).collect();
                let fresh: Vec<bool> = (0..channels.len()).map(|c| e.fresh.get(c).copied().unwrap_or(false)).collect();
                for (c, a) in state.iter_mut().enumerate() {
                    if !fresh[c] || !f_hat[c].is_finite() {
                        continue;
                    }
                    if let Some(raised) = a.update(t, f_hat[c].abs() > threshold[c], settings.persistence_s) {
                        alarms.send(FaultAlarm {
                            header: wncs_msgs::slot_header(slot, suite.t_slot(), "supervisor"),
                            slot,
                            source: e.source.clone(),
                            channel: channels[c].clone(),
                            state: if raised { FaultAlarm::RAISED } else { FaultAlarm::CLEARED },
                            estimate: f_hat[c],
                            threshold: threshold[c],
                            persistence_s: settings.persistence_s,
                        })?;
                        ctx.log(&format!(
                            "{} {} at t = {t:.2} s ({:.4})",
                            channels[c],
                            if raised { "RAISED" } else { "cleared" },
                            f_hat[c]
                        ));
                        alarm_log.push(AlarmRecord { t, channel: channels[c].clone(), raised });
                    }
                }
                trace.t.push(t);
                trace.k.push(k);
                trace.j.push(u.j);
                trace.levels.push(level);
                trace.flows.push(flow);
                trace.f_true.push(channels.iter().map(|c| true_channel(c, k)).collect());
                trace.f_hat.push(f_hat);
                trace.fresh.push(fresh);
                last = Some(e);
            }
        }
        if suite.mode == Mode::Realtime {
            commands.poll()?;
            if let Some(c) = commands.take_through(slot + spp).pop() {
                next_flow = flows(&c);
            }
        }
        if let Some(e) = events.as_mut() {
            event_log.extend(e.drain()?);
        }
        if within == 0 && k.is_multiple_of(diag_every) && !stale {
            let raised = state.iter().any(|a| a.raised);
            let (level, message) = match (violated_recently, raised) {
                (true, _) => (DiagnosticStatus::ERROR, "existence conditions violated in the last second"),
                (false, true) => (DiagnosticStatus::WARN, "fault alarm raised"),
                (false, false) => (DiagnosticStatus::OK, "estimating"),
            };
            diagnostics.send(status(ctx, slot, last.as_ref(), level, message))?;
            violated_recently = false;
        }
        ctx.done(slot)?;
        slot += 1;
    }
    // In lockstep the supervisor's waits are leases for STALE, not deadlines: no misses.
    let (est_missed, lev_missed) = match suite.mode {
        Mode::Realtime => (estimates.misses, levels.iter().map(|l| l.misses).sum()),
        Mode::Lockstep => (0, 0),
    };
    let dds = DdsFigures::new(suite.mode, &trace, est_missed, lev_missed, latency_us);
    ctx.log(&dds.line());
    if let Some(e) = events.as_mut() {
        // The last events may still be on their way.
        let until = Instant::now() + Duration::from_millis(300);
        while Instant::now() < until {
            if let Some(ev) = e.next(Duration::from_millis(50)).await? {
                event_log.push(ev);
            }
        }
    }
    let acted = acted(&event_log, suite.t_slot());
    add_injected_truth(&mut trace, &acted, sched);
    let mut summary = summarise(s, &trace);
    if events.is_some() {
        let t_end = suite.end_slot as f64 * suite.t_slot();
        let (scores, false_alarms) = score_injections(s, &trace, &acted, &alarm_log, t_end);
        for sc in &scores {
            ctx.log(&format!(
                "injection {}: {} {} on {}, estimated {}, alarm after {}",
                sc.name,
                sc.kind,
                sc.magnitude,
                sc.topic,
                sc.figures.as_ref().and_then(|f| f.estimated_amplitude).map_or("-".into(), |v| format!("{v:.5}")),
                sc.alarm_delay_s.map_or("-".into(), |v| format!("{v:.2} s"))
            ));
        }
        diagnostics.send(scores_status(ctx, suite.end_slot, &scores, false_alarms))?;
        summary.injections = scores;
        summary.false_alarms = Some(false_alarms);
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(dir)?;
        std::fs::write(dir.join("dds.json"), serde_json::to_string_pretty(&dds)? + "\n")?;
        let files = write_outputs(dir, &summary, &trace)?;
        println!("{}", summary.table().trim_end());
        ctx.log(&format!("wrote {}", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ")));
    }
    ctx.finish().await
}

/// What the supervisor saw of the transport: `dds.json` beside `summary.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct DdsFigures {
    /// Clock mode.
    pub mode: Mode,
    /// Estimates received.
    pub estimates: usize,
    /// Estimates that missed their deadline (realtime) at the supervisor.
    pub estimates_missed: u64,
    /// Level samples that missed their deadline at the supervisor.
    pub levels_missed: u64,
    /// Sensor-to-estimate latency (us): p50, p99, max over the estimates with both stamps.
    pub latency_us: Option<[f64; 3]>,
    /// Samples behind `latency_us`.
    pub latency_samples: usize,
}

impl DdsFigures {
    fn new(mode: Mode, trace: &Trace, estimates_missed: u64, levels_missed: u64, mut latency: Vec<f64>) -> Self {
        latency.sort_by(f64::total_cmp);
        let q = |p: f64| latency[((latency.len() - 1) as f64 * p).round() as usize];
        DdsFigures {
            mode,
            estimates: trace.t.len(),
            estimates_missed,
            levels_missed,
            latency_us: (!latency.is_empty()).then(|| [q(0.5), q(0.99), q(1.0)]),
            latency_samples: latency.len(),
        }
    }

    fn line(&self) -> String {
        let lat =
            self.latency_us.map_or("-".into(), |[a, b, c]| format!("p50 {a:.0} us, p99 {b:.0} us, max {c:.0} us"));
        format!(
            "{} estimates, {} missed their deadline ({} level samples); sensor to estimate {lat}",
            self.estimates, self.estimates_missed, self.levels_missed
        )
    }
}

/// The injection scores of the run as one diagnostic status (published once, at the end).
fn scores_status(ctx: &NodeCtx<'_>, slot: u64, scores: &[InjectionScore], false_alarms: u64) -> DiagnosticArray {
    let opt = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.6}"));
    let mut values = vec![KeyValue { key: "false_alarms".into(), value: false_alarms.to_string() }];
    for s in scores {
        let est = s.figures.as_ref().and_then(|f| f.estimated_amplitude);
        values.extend([
            KeyValue { key: format!("{}.estimated_amplitude", s.name), value: opt(est) },
            KeyValue { key: format!("{}.alarm_delay_s", s.name), value: opt(s.alarm_delay_s) },
            KeyValue { key: format!("{}.max_abs_error", s.name), value: opt(s.max_abs_error) },
        ]);
    }
    let level = if false_alarms > 0 { DiagnosticStatus::WARN } else { DiagnosticStatus::OK };
    DiagnosticArray {
        header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), "supervisor"),
        status: vec![DiagnosticStatus {
            level,
            name: "wncs: fault injection scores".into(),
            message: format!("{} injections scored, {false_alarms} false alarms", scores.len()),
            hardware_id: "fault_injector".into(),
            values,
        }],
    }
}

/// The injections that acted, from their activation and deactivation events.
fn acted(events: &[FaultInjection], t_slot: f64) -> Vec<Acted> {
    let mut out: Vec<Acted> = Vec::new();
    for e in events {
        let spec = crate::node::injector::spec_of(e);
        let t = e.slot as f64 * t_slot;
        match e.action {
            FaultInjection::ACTIVATED => {
                if let Ok(injection) = spec.build() {
                    out.push(Acted { injection, on: t, off: None });
                }
            }
            // The end is the event's slot, whatever the injection's window said.
            FaultInjection::DEACTIVATED => {
                if let Some(a) = out.iter_mut().rev().find(|a| a.injection.name == e.name && a.off.is_none()) {
                    a.off = Some(t.max(a.on));
                }
            }
            _ => {}
        }
    }
    out
}

/// Adds the additive injections' values to the trace's ground truth (`f_true`), over the
/// time each acted (activation to deactivation event). An injection on a command topic
/// acts on the command in force from the period start, so it is evaluated there.
fn add_injected_truth(trace: &mut Trace, acted: &[Acted], sched: &wncs::schedule::Schedule) {
    let spp = sched.slots_per_period() as u64;
    for (step, (k, j)) in trace.k.iter().zip(&trace.j).enumerate() {
        let slot = k * spp + sched.units[*j].first_slot as u64;
        for a in acted {
            let at = if a.injection.topic.ends_with("/command") { k * spp } else { slot };
            let t = at as f64 * sched.t_slot;
            let acting = t >= a.on && a.off.is_none_or(|off| t < off);
            if let (true, Some(c)) = (acting, trace.channels.iter().position(|n| *n == a.injection.channel)) {
                trace.f_true[step][c] += a.injection.truth(at);
            }
        }
    }
}

/// The two pump flows of an MCU command.
fn flows(c: &Command) -> Option<[f64; 2]> {
    match c.values.as_slice() {
        [a, b, ..] if a.is_finite() && b.is_finite() => Some([*a, *b]),
        _ => None,
    }
}

/// The diagnostic status of the MCU's estimator.
fn status(ctx: &NodeCtx<'_>, slot: u64, last: Option<&FaultEstimate>, level: u8, message: &str) -> DiagnosticArray {
    let mut values = Vec::new();
    if let Some(e) = last {
        for (c, v) in e.channels.iter().zip(&e.estimate) {
            values.push(KeyValue { key: c.clone(), value: format!("{v:.6}") });
        }
        values.push(KeyValue { key: "gamma".into(), value: format!("{}", e.gamma) });
        values.push(KeyValue { key: "slot".into(), value: e.slot.to_string() });
    }
    DiagnosticArray {
        header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), "supervisor"),
        status: vec![DiagnosticStatus {
            level,
            name: "wncs: fault estimator (mcu)".into(),
            message: message.into(),
            hardware_id: "mcu".into(),
            values,
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alarms_need_persistence_both_ways() {
        let mut a = Alarm::default();
        assert_eq!(a.update(0.0, true, 2.0), None);
        assert_eq!(a.update(1.0, false, 2.0), None); // a blip resets the count
        assert_eq!(a.update(1.5, true, 2.0), None);
        assert_eq!(a.update(3.4, true, 2.0), None);
        assert_eq!(a.update(3.5, true, 2.0), Some(true));
        assert_eq!(a.update(4.0, false, 2.0), None);
        assert_eq!(a.update(6.0, false, 2.0), Some(false));
    }
}
