//! `supervisor`: consumes the estimates, raises and clears alarms with persistence,
//! publishes `/diagnostics`, and at the end writes `summary.json`, `trace.csv` and the
//! plots from its own view of the run (DESIGN.md section 6: the same figures as
//! `wncs simulate`, computed by the same function).
//!
//! * Alarm: a channel's estimate beyond its threshold for `persistence_s` of sim time
//!   raises it; back within for as long clears it. Each transition is a FaultAlarm on
//!   `/supervisor/alarm` (TransientLocal).
//! * Estimators: `/fe/mcu/estimate` (centralized) or `/fe/cs{i}/estimate`, one per tank
//!   (decentralized). Each unit gives one trace row: every estimator's channels from its
//!   estimate of that unit, in the plant's channel order (sub-system order), as
//!   `wncs simulate` builds its row; the pump flows come from `/mcu/command` or
//!   `/pump{i}/command`.
//! * Diagnostics, once per second of sim time: one status per estimator (named after its
//!   node), OK, WARN (an alarm on one of its channels is raised), ERROR (the existence
//!   conditions failed in the last second; for the observer: its design is not
//!   verified; or its estimate diverged), STALE (no estimate from it for longer than the
//!   liveliness lease of wall time; each estimator has its own); its values are the last
//!   estimate per channel, `gamma`, `slot` and, in realtime, `deadline_misses` so far.

use crate::runtime::{Endpoint, In, NodeCtx, Out, Params, Value};
use crate::suite::{topic, Role};
use crate::Mode;
use anyhow::{Context as _, Result};
use ros2_client::ros2::LogLevel;
use std::path::Path;
use std::time::{Duration, Instant};
use wncs::estimate::EstimatorKind;
use wncs::params::limits;
use wncs::plant::FaultEntry;
use wncs::report::summary::{
    score_injections, summarise, Acted, AlarmRecord, DdsFigures, EstimatorHealth, InjectionScore, Latencies, Summary,
};
use wncs::report::write_outputs;
use wncs::schedule::ArithmeticUnit;
use wncs::sim::scenario::Scenario;
use wncs::sim::trace::{any_diverged, Trace, TraceRow, DIVERGED};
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

impl SupervisorSettings {
    /// Declares the settings as the supervisor's parameters, writable while it runs,
    /// within the launch file's ranges (`limits::ALARM_THRESHOLD`, `limits::PERSISTENCE`).
    pub fn declare(&self, params: &Params) {
        let declare = |name: &str, v: f64, hi: f64, description: &str| {
            params.declare(name, Value::Double(v), description, Some((0.0, hi)), false)
        };
        let (threshold, persistence) = (limits::ALARM_THRESHOLD.max, limits::PERSISTENCE.max);
        declare("sensor_threshold", self.sensor_threshold, threshold, "Alarm threshold on a sensor fault estimate (m)");
        declare(
            "actuator_threshold",
            self.actuator_threshold,
            threshold,
            "Alarm threshold on an actuator fault estimate (m^3/s)",
        );
        declare(
            "persistence_s",
            self.persistence_s,
            persistence,
            "Time beyond (or back within) the threshold before an alarm is raised (cleared), s of plant time",
        );
    }

    /// The settings as the supervisor's parameters `params` hold them.
    pub fn from_params(params: &Params) -> Self {
        let mut s = SupervisorSettings::default();
        for (name, field) in [
            ("sensor_threshold", &mut s.sensor_threshold),
            ("actuator_threshold", &mut s.actuator_threshold),
            ("persistence_s", &mut s.persistence_s),
        ] {
            if let Some(Value::Double(v)) = params.get(name) {
                *field = v;
            }
        }
        s
    }
}

/// The alarm threshold of each fault channel of scenario `s` under `settings`.
fn thresholds(s: &Scenario, settings: &SupervisorSettings) -> Vec<f64> {
    (s.model.plant.fault_entries().iter())
        .map(|e| match e {
            FaultEntry::Sensor => settings.sensor_threshold,
            FaultEntry::Actuator => settings.actuator_threshold,
        })
        .collect()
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

/// One estimator of the suite as the supervisor follows it: `mcu`, or a control station
/// `cs{i}`, each with its own lease.
struct Source {
    /// The node that estimates.
    name: String,
    input: In<FaultEstimate>,
    last_seen: Instant,
    stale: bool,
    violated_recently: bool,
    /// A fresh estimate of it has diverged ([`any_diverged`]): ERROR on `/diagnostics`
    /// from then on.
    diverged: bool,
    /// It was STALE at some time of the run.
    went_stale: bool,
    /// Periods in which at least one unit had no estimate from it.
    periods_missed: u64,
    last_missed_period: Option<u64>,
    last: Option<FaultEstimate>,
}

/// Runs the supervisor; `out` receives the summary and plots at the end.
pub async fn run(ctx: &mut NodeCtx<'_>, settings: SupervisorSettings, out: Option<&Path>) -> Result<()> {
    // The output directory before the run, not after it: a bad `--out` costs no run.
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).with_context(|| format!("--out {}: creating the directory", dir.display()))?;
    }
    let mut sup = Supervisor::start(ctx, settings, out).await?;
    // The run until the clock ends it, or until it is stopped or fails: then the results
    // so far are written all the same, marked incomplete.
    let ended: Result<()> = async {
        let mut slot = 0;
        while ctx.begin(slot).await? {
            sup.slot(ctx, slot).await?;
            ctx.done(slot)?;
            slot += 1;
        }
        Ok(())
    }
    .await;
    sup.finish(ctx, out, &ended).await?;
    ended?;
    ctx.finish().await
}

/// The supervisor during a run: its endpoints, the estimators it follows, and what it has
/// gathered of the run so far.
struct Supervisor {
    settings: SupervisorSettings,
    /// The plant's fault channels, and the alarm threshold and state of each.
    channels: Vec<String>,
    threshold: Vec<f64>,
    state: Vec<Alarm>,
    /// Whether an estimate's `conditions_ok: false` is a step violating (4.26), counted in
    /// the trace (the Krein estimators), or the design's verification (the observer).
    steps_have_conditions: bool,
    sources: Vec<Source>,
    commands: Vec<In<Command>>,
    levels: Vec<In<Measurement>>,
    alarms: Out<FaultAlarm>,
    diagnostics: Out<DiagnosticArray>,
    /// The fault injector's activations and deactivations, when the suite has one.
    events: Option<In<FaultInjection>>,
    trace: Trace,
    /// An estimator silent for longer than this (wall time) is STALE.
    lease: Duration,
    /// Periods between two diagnostics (one second of sim time).
    diag_every: u64,
    /// The plant's levels and the pump flows in force, as the supervisor last heard them,
    /// and the flows of the next period.
    level: Vec<f64>,
    flow: Vec<f64>,
    next_flow: Vec<Option<f64>>,
    latency: Latencies,
    alarm_log: Vec<AlarmRecord>,
    event_log: Vec<FaultInjection>,
    /// Units with no estimate from any estimator.
    units_missed: u64,
}

impl Supervisor {
    /// Subscribes the estimates, commands, levels and injection events, publishes alarms and
    /// diagnostics, waits until they have matched, and starts the trace (spilled beside the
    /// outputs in `out`).
    async fn start(ctx: &mut NodeCtx<'_>, settings: SupervisorSettings, out: Option<&Path>) -> Result<Supervisor> {
        let suite = ctx.suite;
        let s = &suite.scenario;
        let sched = &s.model.schedule;
        let channels = s.model.plant.fault_channels();
        let mut sources: Vec<Source> = Vec::new();
        for (name, t) in suite.estimators() {
            let input = ctx.subscribe(&t)?;
            sources.push(Source {
                name,
                input,
                last_seen: Instant::now(),
                stale: false,
                violated_recently: false,
                diverged: false,
                went_stale: false,
                periods_missed: 0,
                last_missed_period: None,
                last: None,
            });
        }
        let mut commands: Vec<In<Command>> = Vec::new();
        for t in suite.command_topics() {
            commands.push(ctx.subscribe(&t)?);
        }
        let mut levels: Vec<In<Measurement>> = Vec::new();
        for i in 0..suite.tanks() {
            levels.push(ctx.subscribe(&suite.output_topic(i))?);
        }
        let alarms: Out<FaultAlarm> = ctx.publish(topic::ALARM)?;
        let diagnostics: Out<DiagnosticArray> = ctx.publish(topic::DIAGNOSTICS)?;
        let events: Option<In<FaultInjection>> =
            if suite.roles().contains(&Role::Injector) { Some(ctx.subscribe(topic::INJECTION_EVENTS)?) } else { None };
        let mut endpoints: Vec<&dyn Endpoint> = vec![&alarms, &diagnostics];
        endpoints.extend(sources.iter().map(|e| &e.input as &dyn Endpoint));
        endpoints.extend(commands.iter().map(|e| e as &dyn Endpoint));
        endpoints.extend(levels.iter().map(|e| e as &dyn Endpoint));
        if let Some(e) = &events {
            endpoints.push(e);
        }
        ctx.ready(&endpoints).await?;

        let threshold = thresholds(s, &settings);
        let state = vec![Alarm::default(); channels.len()];
        // A run may last days: the rows go to a spill file beside the outputs as they come.
        let trace = match out {
            Some(dir) => {
                Trace::spilled(s, dir).with_context(|| format!("--out {}: the trace's spill file", dir.display()))?
            }
            None => Trace::of(s),
        };
        let flow = s.initial_command.clone();
        Ok(Supervisor {
            settings,
            threshold,
            state,
            steps_have_conditions: s.estimator_kind() != EstimatorKind::Observer,
            sources,
            commands,
            levels,
            alarms,
            diagnostics,
            events,
            trace,
            lease: crate::qos::lease(sched.t_period),
            diag_every: (1.0 / sched.t_period).round().max(1.0) as u64,
            level: s.initial_outputs(),
            next_flow: vec![None; flow.len()],
            flow,
            latency: Latencies::default(),
            alarm_log: Vec::new(),
            event_log: Vec::new(),
            units_missed: 0,
            channels,
        })
    }

    /// Slot `slot`: the flows of a new period, the unit starting in it, the commands (in
    /// realtime), the injection events, and the diagnostics at the start of every
    /// `diag_every`-th period.
    async fn slot(&mut self, ctx: &mut NodeCtx<'_>, slot: u64) -> Result<()> {
        self.take_parameters(ctx, slot);
        let suite = ctx.suite;
        let spp = suite.slots_per_period();
        let k = slot / spp;
        let within = (slot % spp) as usize;
        if within == 0 {
            for (f, next) in self.flow.iter_mut().zip(self.next_flow.iter_mut()) {
                if let Some(v) = next.take() {
                    *f = v;
                }
            }
        }
        if within == 0 && suite.measured_inputs() {
            // An external plant another controller drives: the inputs in force from this
            // period's start, as the bridge measured them (one topic, all inputs).
            let n = self.flow.len();
            if let Some(u) = super::command_values(ctx, &mut self.commands[0], slot, n).await? {
                self.flow = u;
            }
        }
        if let Some(u) = suite.scenario.model.schedule.unit_starting_at(within) {
            self.unit(ctx, slot, u).await?;
        }
        if suite.mode == Mode::Realtime && !suite.measured_inputs() {
            for c in self.commands.iter_mut() {
                c.poll()?;
                if let Some(c) = c.take_through(slot + spp).pop() {
                    set_flows(&mut self.next_flow, &c);
                }
            }
        }
        if let Some(e) = self.events.as_mut() {
            self.event_log.extend(e.drain()?);
        }
        if within == 0 && k.is_multiple_of(self.diag_every) {
            self.publish_diagnostics(ctx, slot)?;
        }
        Ok(())
    }

    /// Unit `u`, starting at `slot`: the levels it updates, every estimator's estimate of
    /// it, the next period's commands (lockstep, at the period's first unit), and a trace
    /// row with the alarms it raises or clears if any estimate came.
    async fn unit(&mut self, ctx: &mut NodeCtx<'_>, slot: u64, u: &ArithmeticUnit) -> Result<()> {
        let suite = ctx.suite;
        let spp = suite.slots_per_period();
        let within = (slot % spp) as usize;
        let rows = suite.scenario.model.plant.offsets(|x| x.m());
        for &i in &u.subsystems_updated {
            let m = self.levels[i].at(slot, ctx.sample_deadline(u, i)).await?;
            for (level, v) in self.level[rows[i]..rows[i + 1]]
                .iter_mut()
                .zip(crate::node::readings(m.as_ref(), rows[i + 1] - rows[i]))
            {
                if let Some(v) = v {
                    *level = v;
                }
            }
        }
        let got = self.estimates(ctx, slot, u).await?;
        if suite.mode == Mode::Lockstep && u.j == 0 {
            for c in self.commands.iter_mut() {
                if let Some(c) = c.at(slot - within as u64 + spp, None).await? {
                    set_flows(&mut self.next_flow, &c);
                }
            }
        }
        if got.iter().all(Option::is_none) {
            self.units_missed += 1;
        } else {
            self.record_latency(slot, u, &got);
            self.push_row(ctx, slot, u, got)?;
        }
        Ok(())
    }

    /// The estimates of unit `u`, one per estimator; in lockstep a silent estimator is
    /// reported STALE after one lease of wall time, and the wait goes on.
    async fn estimates(
        &mut self,
        ctx: &NodeCtx<'_>,
        slot: u64,
        u: &ArithmeticUnit,
    ) -> Result<Vec<Option<FaultEstimate>>> {
        let suite = ctx.suite;
        let sched = &suite.scenario.model.schedule;
        let k = slot / suite.slots_per_period();
        let lease = self.lease;
        let mut got: Vec<Option<FaultEstimate>> = Vec::with_capacity(self.sources.len());
        for src in self.sources.iter_mut() {
            let estimate = loop {
                let deadline = match suite.mode {
                    Mode::Lockstep => Instant::now() + lease,
                    // The end of the chain sensor -> coordinator -> mcu (or sensor -> cs
                    // -> the other stations -> cs) -> here: one slot after the
                    // estimator's step is due (the end of the command slot), and not
                    // before the unit's T_cyc,min.
                    Mode::Realtime => {
                        let due = u.command_slot().map_or(0, |t| t + 2 - u.first_slot);
                        ctx.deadline_slots(due.max(sched.slots_per_base) as u32).unwrap_or_else(Instant::now)
                    }
                };
                match src.input.at(slot, Some(deadline)).await? {
                    Some(e) => break Some(e),
                    None => {
                        if !src.stale && src.last_seen.elapsed() >= lease {
                            src.stale = true;
                            src.went_stale = true;
                            ctx.warn(&format!("no estimate from {} within its lease: STALE", src.name));
                            self.diagnostics.send(DiagnosticArray {
                                header: wncs_msgs::slot_header(slot, suite.t_slot(), "supervisor"),
                                status: vec![status(
                                    &src.name,
                                    src.last.as_ref(),
                                    DiagnosticStatus::STALE,
                                    "no estimate within the lease",
                                )],
                            })?;
                        }
                        if suite.mode == Mode::Realtime {
                            break None;
                        }
                    }
                }
            };
            if estimate.is_none() && src.last_missed_period != Some(k) {
                src.last_missed_period = Some(k);
                src.periods_missed += 1;
            }
            got.push(estimate);
        }
        Ok(got)
    }

    /// Sensor to estimate: the level's source timestamp at its tank to the arrival here of
    /// the unit's last estimate (one host, one clock).
    fn record_latency(&mut self, slot: u64, u: &ArithmeticUnit, got: &[Option<FaultEstimate>]) {
        let sensor = u.subsystems_updated.first().and_then(|&i| self.levels[i].stamp(slot)).and_then(|s| s.sent_ns);
        let arrived = self
            .sources
            .iter()
            .zip(got)
            .filter(|(_, e)| e.is_some())
            .filter_map(|(src, _)| src.input.stamp(slot))
            .map(|s| s.arrived_ns)
            .max();
        if let (Some(sent), Some(got)) = (sensor, arrived) {
            self.latency.record(got.checked_sub(sent).and_then(|ns| u64::try_from(ns).ok()).unwrap_or(0));
        }
    }

    /// The trace row of unit `u` from the estimates `got`, each estimator's channels from
    /// its estimate and a channel of an estimator that did not report held at its last
    /// value (not fresh), and the alarms the row raises or clears.
    fn push_row(
        &mut self,
        ctx: &NodeCtx<'_>,
        slot: u64,
        u: &ArithmeticUnit,
        got: Vec<Option<FaultEstimate>>,
    ) -> Result<()> {
        let s = &ctx.suite.scenario;
        let k = slot / ctx.suite.slots_per_period();
        let t = k as f64 * s.model.schedule.t_period + u.offset;
        let channels = &self.channels;
        let trace = &mut self.trace;
        let mut f_hat: Vec<f64> = trace.last().map_or_else(|| vec![f64::NAN; channels.len()], |r| r.f_hat.clone());
        let mut fresh = vec![false; channels.len()];
        let mut from: Vec<Option<String>> = vec![None; channels.len()];
        let mut violated = false;
        for (src, e) in self.sources.iter_mut().zip(got) {
            let Some(e) = e else { continue };
            src.last_seen = Instant::now();
            src.stale = false;
            if !e.conditions_ok {
                src.violated_recently = true;
                // The observer's flag is its design's verification, not a step's
                // condition: the in-process run counts no violating steps for it.
                violated |= self.steps_have_conditions;
            }
            if !src.diverged && any_diverged(&e.estimate, &e.fresh) {
                src.diverged = true;
                ctx.error(&format!("the estimate of {} diverged at t = {t:.2} s: {:?}", src.name, e.estimate));
            }
            trace.max_gamma_used = trace.max_gamma_used.max(e.gamma);
            for (n, c) in channel_indices(&e, channels) {
                f_hat[c] = e.estimate.get(n).copied().unwrap_or(f64::NAN);
                fresh[c] = e.fresh.get(n).copied().unwrap_or(false);
                from[c] = Some(e.source.clone());
            }
            src.last = Some(e);
        }
        if violated {
            trace.violations += 1;
        }
        self.raise_and_clear(ctx, slot, t, &f_hat, &fresh, &from)?;
        self.trace.push(TraceRow {
            t,
            k,
            j: u.j,
            levels: self.level.clone(),
            flows: self.flow.clone(),
            // An external plant with no faults stated: the truth is unknown.
            f_true: match (&ctx.suite.external, s.faults.is_empty()) {
                (Some(_), true) => vec![f64::NAN; self.channels.len()],
                _ => s.true_faults(&self.channels, k),
            },
            f_hat,
            fresh,
        });
        Ok(())
    }

    /// Takes the thresholds and persistence set through the parameter services since the
    /// last slot: they apply from this slot's estimates on, and are logged.
    fn take_parameters(&mut self, ctx: &NodeCtx<'_>, slot: u64) {
        let changes = ctx.params.take_changes();
        if changes.is_empty() {
            return;
        }
        for (name, value) in changes {
            let Value::Double(v) = value else { continue };
            match name.as_str() {
                "sensor_threshold" => self.settings.sensor_threshold = v,
                "actuator_threshold" => self.settings.actuator_threshold = v,
                "persistence_s" => self.settings.persistence_s = v,
                _ => continue,
            }
            ctx.info(&format!("parameter {name} = {v} from slot {slot} on"));
        }
        self.threshold = thresholds(&ctx.suite.scenario, &self.settings);
    }

    /// Feeds the fresh finite estimates `f_hat` of time `t` to each channel's alarm, and
    /// publishes and logs each transition (`from`: the estimator of each channel's value).
    fn raise_and_clear(
        &mut self,
        ctx: &NodeCtx<'_>,
        slot: u64,
        t: f64,
        f_hat: &[f64],
        fresh: &[bool],
        from: &[Option<String>],
    ) -> Result<()> {
        let persistence_s = self.settings.persistence_s;
        for (c, a) in self.state.iter_mut().enumerate() {
            if !fresh[c] || !f_hat[c].is_finite() {
                continue;
            }
            if let Some(raised) = a.update(t, f_hat[c].abs() > self.threshold[c], persistence_s) {
                self.alarms.send(FaultAlarm {
                    header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), "supervisor"),
                    slot,
                    source: from[c].clone().unwrap_or_default(),
                    channel: self.channels[c].clone(),
                    state: if raised { FaultAlarm::RAISED } else { FaultAlarm::CLEARED },
                    estimate: f_hat[c],
                    threshold: self.threshold[c],
                    persistence_s,
                })?;
                // A raised alarm is the warning the suite exists for; its clearing is news.
                ctx.log(
                    if raised { LogLevel::Warn } else { LogLevel::Info },
                    &format!(
                        "{} {} at t = {t:.2} s ({:.4})",
                        self.channels[c],
                        if raised { "RAISED" } else { "cleared" },
                        f_hat[c]
                    ),
                );
                self.alarm_log.push(AlarmRecord { t, channel: self.channels[c].clone(), raised });
            }
        }
        Ok(())
    }

    /// One status per estimator that is not STALE on `/diagnostics`: ERROR if its estimate
    /// diverged or its conditions failed since the last diagnostics, WARN if an alarm is
    /// raised on one of its channels, else OK; in realtime with its deadline misses.
    fn publish_diagnostics(&mut self, ctx: &NodeCtx<'_>, slot: u64) -> Result<()> {
        let suite = ctx.suite;
        let (channels, state) = (&self.channels, &self.state);
        let status: Vec<DiagnosticStatus> = self
            .sources
            .iter_mut()
            .filter(|src| !src.stale)
            .map(|src| {
                let own = |c: &usize| src.last.as_ref().is_none_or(|e| e.channels.contains(&channels[*c]));
                let raised = state.iter().enumerate().any(|(c, a)| a.raised && own(&c));
                let diverged_message = format!("the estimate diverged (non-finite or beyond {DIVERGED:e})");
                let (level, message) = match (src.violated_recently, raised) {
                    _ if src.diverged => (DiagnosticStatus::ERROR, diverged_message.as_str()),
                    (true, _) if suite.decentralized() => {
                        (DiagnosticStatus::ERROR, "the observer design is not verified (rho >= 1 or l2 gain > gamma)")
                    }
                    (true, _) => (DiagnosticStatus::ERROR, "existence conditions violated in the last second"),
                    (false, true) => (DiagnosticStatus::WARN, "fault alarm raised"),
                    (false, false) => (DiagnosticStatus::OK, "estimating"),
                };
                src.violated_recently = false;
                let mut st = status(&src.name, src.last.as_ref(), level, message);
                if suite.mode == Mode::Realtime {
                    // Its estimates that missed their deadline so far.
                    let misses = src.input.misses.to_string();
                    st.values.push(KeyValue { key: "deadline_misses".into(), value: misses });
                }
                st
            })
            .collect();
        if !status.is_empty() {
            self.diagnostics
                .send(DiagnosticArray { header: wncs_msgs::slot_header(slot, suite.t_slot(), "supervisor"), status })?;
        }
        Ok(())
    }

    /// After the run (`ended`: how it ended): the DDS figures, the summary with every
    /// estimator's health and the injections' scores, and, with `out`, `dds.json`,
    /// `summary.json`, `trace.csv` and the plots.
    async fn finish(mut self, ctx: &NodeCtx<'_>, out: Option<&Path>, ended: &Result<()>) -> Result<()> {
        let dds = self.dds_figures(ctx);
        ctx.info(&dds.line());
        if let (Some(e), true) = (self.events.as_mut(), ended.is_ok()) {
            // The last events may still be on their way.
            let until = Instant::now() + Duration::from_millis(300);
            while Instant::now() < until {
                if let Some(ev) = e.next(Duration::from_millis(50)).await? {
                    self.event_log.push(ev);
                }
            }
        }
        let summary = self.summary(ctx, &dds, ended)?;
        if let Some(dir) = out {
            self.write(ctx, dir, &dds, &summary, ended)?;
        }
        Ok(())
    }

    /// The figures of the run's transport: rows, misses (realtime only: in lockstep the
    /// supervisor's waits are leases for STALE, not deadlines), sensor-to-estimate latency.
    fn dds_figures(&self, ctx: &NodeCtx<'_>) -> DdsFigures {
        let suite = ctx.suite;
        let (est_missed, lev_missed) = match suite.mode {
            Mode::Realtime => (self.units_missed, self.levels.iter().map(|l| l.misses).sum()),
            Mode::Lockstep => (0, 0),
        };
        if suite.mode == Mode::Realtime && self.sources.len() > 1 {
            let per: Vec<String> = self.sources.iter().map(|s| format!("{} {}", s.name, s.input.misses)).collect();
            ctx.warn(&format!("estimates that missed their deadline per estimator: {}", per.join(", ")));
        }
        let transport = if ctx.intra_process() { "intra-process" } else { ctx.context.middleware().name() };
        DdsFigures {
            realtime_priority: crate::priority::realtime_priority(),
            ..DdsFigures::new(suite.mode.name(), transport, self.trace.len(), est_missed, lev_missed, &self.latency)
        }
    }

    /// The run's summary: the figures of the trace (with the injections' ground truth
    /// added), the transport's, each estimator's health, incomplete if the run `ended`
    /// early, and with a fault injector the injections' scores (also on `/diagnostics`
    /// after a complete run).
    fn summary(&mut self, ctx: &NodeCtx<'_>, dds: &DdsFigures, ended: &Result<()>) -> Result<Summary> {
        let suite = ctx.suite;
        let s = &suite.scenario;
        let acted = acted(&self.event_log, suite.t_slot());
        if !acted.is_empty() {
            add_injected_truth(&mut self.trace, &acted, &s.model.schedule, |t| suite.is_command_topic(t))
                .context("the trace's spill file")?;
        }
        let trace = &self.trace;
        let mut summary = summarise(s, trace);
        if suite.external.is_some() {
            summary.ground_truth = if s.faults.is_empty() { "none" } else { "stated" };
        }
        summary.dds = Some(dds.clone());
        summary.set_health(
            self.sources
                .iter()
                .map(|src| EstimatorHealth {
                    estimator: src.name.clone(),
                    // In lockstep the run waits for every estimate, so a STALE spell that ended
                    // lost nothing (a loaded machine); one that lasted to the end is a dead node.
                    went_stale: match suite.mode {
                        Mode::Realtime => src.went_stale,
                        Mode::Lockstep => src.stale,
                    },
                    periods_missed: src.periods_missed,
                    diverged: src.diverged,
                })
                .collect(),
        );
        if let Err(e) = ended {
            summary.set_incomplete(trace.last().map(|r| r.k), format!("{e:#}"));
        }
        if self.events.is_some() {
            // An injection still acting at the end acted until the run's end, or, for a run
            // that ended early, until its last row.
            let t_end = match (ended, trace.last()) {
                (Err(_), Some(last)) => last.t,
                _ => suite.end_slot as f64 * suite.t_slot(),
            };
            let (scores, false_alarms) = score_injections(s, trace, &acted, &self.alarm_log, t_end);
            for sc in &scores {
                ctx.info(&format!(
                    "injection {}: {} {} on {}, estimated {}, alarm after {}",
                    sc.name,
                    sc.kind,
                    sc.magnitude,
                    sc.topic,
                    sc.figures.as_ref().and_then(|f| f.estimated_amplitude).map_or("-".into(), |v| format!("{v:.5}")),
                    sc.alarm_delay_s.map_or("-".into(), |v| format!("{v:.2} s"))
                ));
            }
            if ended.is_ok() {
                self.diagnostics.send(scores_status(ctx, suite.end_slot, &scores, false_alarms))?;
            }
            summary.injections = scores;
            summary.false_alarms = Some(false_alarms);
        }
        Ok(summary)
    }

    /// Writes `dds.json`, then the summary, trace and plots ([`write_outputs`]) into `dir`,
    /// prints the summary's table and logs the files written.
    fn write(
        &self,
        ctx: &NodeCtx<'_>,
        dir: &Path,
        dds: &DdsFigures,
        summary: &Summary,
        ended: &Result<()>,
    ) -> Result<()> {
        std::fs::write(dir.join("dds.json"), serde_json::to_string_pretty(dds)? + "\n")
            .with_context(|| format!("writing {}", dir.join("dds.json").display()))?;
        ctx.debug(&format!("writing the results of {} trace rows into {}", self.trace.len(), dir.display()));
        let files = write_outputs(dir, summary, &self.trace)?;
        println!("{}", summary.table().trim_end());
        let files = files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>().join(", ");
        match ended {
            Ok(()) => ctx.info(&format!("wrote {files}")),
            Err(_) => ctx.error(&format!(
                "the run ended early (after period {}): wrote the results so far, marked incomplete: {files}",
                self.trace.last().map_or("none".into(), |r| r.k.to_string())
            )),
        }
        Ok(())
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
            KeyValue {
                key: format!("{}.max_abs_error", s.name),
                value: opt(s.figures.as_ref().and_then(|f| f.max_abs_error)),
            },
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

/// The injections that acted, from their activation and deactivation events, ordered by
/// activation time and name: the events of one slot arrive in any order, the summary's
/// `injections` (and the sum of their ground truths) must not depend on it.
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
    out.sort_by(|a, b| a.on.total_cmp(&b.on).then_with(|| a.injection.name.cmp(&b.injection.name)));
    out
}

/// Adds the additive injections' values to the trace's ground truth (`f_true`), over the
/// time each acted (activation to deactivation event). An injection on a topic of pump
/// commands (`is_command`) acts on the command in force from the period start, so it is
/// evaluated there.
fn add_injected_truth(
    trace: &mut Trace,
    acted: &[Acted],
    sched: &wncs::schedule::Schedule,
    is_command: impl Fn(&str) -> bool,
) -> std::io::Result<()> {
    let spp = sched.slots_per_period() as u64;
    let channels: Vec<Option<usize>> =
        acted.iter().map(|a| trace.channels.iter().position(|n| *n == a.injection.channel)).collect();
    trace.change_rows(|row| {
        let slot = row.k * spp + sched.units[row.j].first_slot as u64;
        for (a, c) in acted.iter().zip(&channels) {
            let at = if is_command(&a.injection.topic) { row.k * spp } else { slot };
            let t = at as f64 * sched.t_slot;
            let acting = t >= a.on && a.off.is_none_or(|off| t < off);
            if let (true, Some(c)) = (acting, c) {
                row.f_true[*c] += a.injection.truth(at);
            }
        }
    })
}

/// Takes the pump flows of a command (`/mcu/command`: every pump's, `/pump{p}/command`:
/// its own, from input `subsystem` on) as the flows in force from the next period, if every
/// value is finite.
fn set_flows(next: &mut [Option<f64>], c: &Command) {
    if c.values.iter().all(|v| v.is_finite()) {
        for (n, v) in c.values.iter().enumerate() {
            if let Some(slot) = next.get_mut(c.subsystem as usize + n) {
                *slot = Some(*v);
            }
        }
    }
}

/// Where the channels of estimate `e` go in the supervisor's `channels`: (index in `e`,
/// index in `channels`), by name; by position for an estimate that names no channels (an
/// estimate of none, as a station's whose sub-system has no fault channel, goes nowhere).
fn channel_indices(e: &FaultEstimate, channels: &[String]) -> Vec<(usize, usize)> {
    if e.channels.is_empty() {
        return (0..channels.len().min(e.estimate.len())).map(|c| (c, c)).collect();
    }
    e.channels
        .iter()
        .enumerate()
        .filter_map(|(n, name)| channels.iter().position(|c| c == name).map(|c| (n, c)))
        .collect()
}

/// The diagnostic status of the estimator of node `source` (`mcu`, `cs1`, ...): named
/// after it, so a user sees which one fell silent.
fn status(source: &str, last: Option<&FaultEstimate>, level: u8, message: &str) -> DiagnosticStatus {
    let mut values = Vec::new();
    if let Some(e) = last {
        for (c, v) in e.channels.iter().zip(&e.estimate) {
            values.push(KeyValue { key: c.clone(), value: format!("{v:.6}") });
        }
        values.push(KeyValue { key: "gamma".into(), value: format!("{}", e.gamma) });
        values.push(KeyValue { key: "slot".into(), value: e.slot.to_string() });
    }
    DiagnosticStatus {
        level,
        name: format!("wncs: fault estimator ({source})"),
        message: message.into(),
        hardware_id: source.into(),
        values,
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
