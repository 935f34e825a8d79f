//! The suite of a scenario: which nodes run, what each publishes and subscribes (the
//! topic names of DESIGN.md section 4 are the contract), and so how many readers every
//! publisher must have matched before a lockstep run may start.
//!
//! The plant side is a node per tank and per pump for a tank plant, or a node per
//! sub-system of a `coupled_lti` plant (named as the plant file names it: topics
//! `/<name>/output`, `/<name>/coupling`, `/<name>/input`). Two architectures, chosen by the
//! scenario's estimator: the centralized suite (a coordinator and the MCU with a
//! Krein-space estimator) and the decentralized one (`Estimator::Observer`: one control
//! station `cs{i}` per sub-system, no coordinator, no MCU).

use crate::qos::TopicClass;
use crate::Mode;
use std::ops::Range;
use wncs::sim::scenario::{Estimator, Physics, Scenario};

/// One node of a suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// The TDMA master.
    Clock,
    /// Tank `i` (0-based) with its level sensor.
    Tank(usize),
    /// Sub-system `i` (0-based) of a `coupled_lti` plant with its sensors and actuators,
    /// named as the plant file names it.
    Subsystem(usize),
    /// Pump `p` (0-based, in input order: `u_p`; for the three-tank pump `p` feeds tank
    /// `p`).
    Pump(usize),
    /// The network gateway that applies the scheduler model (3.23) to the sensors'
    /// samples and relays the MCU's commands to the pumps.
    Coordinator,
    /// The main control unit: PI and centralized estimator.
    Mcu,
    /// Control station `i` (0-based) of the decentralized architecture: its own sensor,
    /// its observer (5.2)/(5.11) and, for a tank with a pump, its PI loop.
    Cs(usize),
    /// The supervisor: alarms, diagnostics, summary.
    Supervisor,
    /// The topic-level fault injector: proxies `<topic>_raw` to `<topic>`.
    Injector,
    /// The bridge to an external plant ([`crate::external`]): samples the user's sensor
    /// topics at the TDMA instants, sends the commands to the user's actuator topics.
    External,
}

/// Topic names.
pub mod topic {
    /// A tank's sampled level (Measurement).
    pub fn level(i: usize) -> String {
        format!("/tank{}/level", i + 1)
    }
    /// A tank's true level, sent to its neighbours every slot (Measurement).
    pub fn coupling(i: usize) -> String {
        format!("/tank{}/coupling", i + 1)
    }
    /// A pump's delivered flow, once per period (Measurement).
    pub fn flow(i: usize) -> String {
        format!("/pump{}/flow", i + 1)
    }
    /// A pump's command (Command).
    pub fn pump_command(i: usize) -> String {
        format!("/pump{}/command", i + 1)
    }
    /// A `coupled_lti` sub-system's sampled outputs (Measurement).
    pub fn output(name: &str) -> String {
        format!("/{name}/output")
    }
    /// A `coupled_lti` sub-system's state at its sampling instants, for its neighbours
    /// (Measurement).
    pub fn state_coupling(name: &str) -> String {
        format!("/{name}/coupling")
    }
    /// A `coupled_lti` sub-system's inputs (Command).
    pub fn input(name: &str) -> String {
        format!("/{name}/input")
    }
    /// The coordinator's delivered samples `y_s(k, j)` (Measurement).
    pub const MEASUREMENTS: &str = "/coordinator1/measurements";
    /// The MCU's command (Command).
    pub const COMMAND: &str = "/mcu/command";
    /// An external plant's inputs in force from each period's start, as the bridge read them
    /// (Command; with `control: false`).
    pub const MEASURED_INPUTS: &str = "/external_plant/inputs";
    /// The centralized estimate (FaultEstimate).
    pub const ESTIMATE: &str = "/fe/mcu/estimate";
    /// Control station `i`'s broadcast of its samples (StateEstimate).
    pub fn cs_state(i: usize) -> String {
        format!("/cs{}/state", i + 1)
    }
    /// Control station `i`'s estimate of its own fault channels (FaultEstimate).
    pub fn cs_estimate(i: usize) -> String {
        format!("/fe/cs{}/estimate", i + 1)
    }
    /// Alarms (FaultAlarm).
    pub const ALARM: &str = "/supervisor/alarm";
    /// Diagnostics (diagnostic_msgs/DiagnosticArray).
    pub const DIAGNOSTICS: &str = "/diagnostics";
    /// Slot ticks (SlotTick).
    pub const SLOT: &str = "/tdma/slot";
    /// Acknowledgements (SlotAck).
    pub const ACK: &str = "/tdma/ack";
    /// The run's id and members (RunMembers), from the clock before the first slot.
    pub const RUN: &str = "/tdma/run";
    /// Sim time (rosgraph_msgs/Clock).
    pub const CLOCK: &str = "/clock";
    /// Live fault injections (FaultInjection SET/CLEAR).
    pub const INJECTION_COMMAND: &str = "/fault_injection/command";
    /// Activations and deactivations with the ground truth (FaultInjection).
    pub const INJECTION_EVENTS: &str = "/fault_injection/events";
    /// The topic a producer writes when `topic` is proxied by the fault injector.
    pub fn raw(topic: &str) -> String {
        format!("{topic}_raw")
    }
}

/// Where commands reach the plant: a pump, or a sub-system of a `coupled_lti` plant.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Actuator {
    /// The command topic (`/pump{p}/command`, `/<name>/input`).
    pub topic: String,
    /// The sub-system it drives.
    pub subsystem: usize,
    /// Its inputs, as indices into the plant's inputs (the `subsystem` field of its
    /// Command is the first).
    pub inputs: Range<usize>,
}

/// A scenario's suite in a mode.
#[derive(Debug, Clone)]
pub struct Suite {
    /// The scenario every node loads.
    pub scenario: Scenario,
    /// Clock mode.
    pub mode: Mode,
    /// The run ends after this many slots.
    pub end_slot: u64,
    /// How long the clock waits, once every node is ready, before the first slot (time
    /// for outside tools such as rclpy probes or a recorder to attach).
    pub start_delay: std::time::Duration,
    /// How long the clock waits for every node to be ready before it gives up
    /// ([`crate::runtime::NotReady`]; the launcher then starts the suite again).
    pub ready_timeout: std::time::Duration,
    /// Topics the fault injector proxies (their producers write `<topic>_raw`).
    pub proxied: Vec<String>,
    /// The injections the fault injector starts with.
    pub injections: Vec<wncs::sim::injection::Injection>,
    /// The nodes' log thresholds ([`crate::log`]).
    pub log_levels: crate::log::LogLevels,
    /// The plant is not ours: its sensors and actuators are the user's topics.
    pub external: Option<crate::external::ExternalPlant>,
    /// The run's id ([`crate::runtime::Members`]): every node of the run has the same.
    pub run_id: String,
    /// The clock starts the run even if writers not of the run are on its topics (their
    /// samples are dropped).
    pub allow_foreign_writers: bool,
    /// DDS Security of the run's participants ([`crate::security`]), if secured.
    pub security: Option<crate::security::Security>,
    /// The middleware of the run's nodes ([`crate::middleware`]).
    pub middleware: crate::middleware::Middleware,
    roles: Vec<Role>,
}

impl Suite {
    /// The suite of `scenario` for `periods` periods: a node per tank and per pump (or
    /// per sub-system of a `coupled_lti` plant), and centralized (coordinator, MCU) or, for
    /// the decentralized observer, one control station per sub-system.
    pub fn new(mut scenario: Scenario, mode: Mode, periods: u64) -> Self {
        scenario.periods = periods;
        let tanks = scenario.model.plant.len();
        let mut roles = vec![Role::Clock];
        match &scenario.physics {
            Physics::Tanks { tanks: t, .. } => {
                roles.extend((0..tanks).map(Role::Tank));
                roles.extend((0..t.pumps()).map(Role::Pump));
            }
            Physics::Lti => roles.extend((0..tanks).map(Role::Subsystem)),
        }
        if matches!(scenario.estimator, Estimator::Observer(_)) {
            roles.extend((0..tanks).map(Role::Cs));
        } else {
            roles.extend([Role::Coordinator, Role::Mcu]);
        }
        roles.push(Role::Supervisor);
        let end_slot = periods * scenario.model.schedule.slots_per_period() as u64;
        Suite {
            scenario,
            mode,
            end_slot,
            start_delay: std::time::Duration::ZERO,
            ready_timeout: std::time::Duration::from_secs(60),
            proxied: Vec::new(),
            injections: Vec::new(),
            log_levels: Default::default(),
            external: None,
            run_id: String::new(),
            allow_foreign_writers: false,
            security: None,
            middleware: crate::middleware::Middleware::Dds,
            roles,
        }
    }

    /// The suite on an external plant: the bridge to the user's topics instead of the
    /// plant's nodes.
    pub fn with_external(mut self, plant: crate::external::ExternalPlant) -> Self {
        self.roles.retain(|r| !matches!(r, Role::Tank(_) | Role::Pump(_) | Role::Subsystem(_)));
        self.roles.insert(1, Role::External);
        self.external = Some(plant);
        self
    }

    /// Adds the fault injector, proxying `topics`, starting with `injections`.
    pub fn with_injector(mut self, topics: Vec<String>, injections: Vec<wncs::sim::injection::Injection>) -> Self {
        if !self.roles.contains(&Role::Injector) {
            self.roles.push(Role::Injector);
        }
        self.proxied = topics;
        self.injections = injections;
        self
    }

    /// The topic `role` writes for the suite topic `name`: `<name>_raw` when the fault
    /// injector proxies it (the launcher's remapping), else `name`.
    pub fn published_as(&self, role: Role, name: &str) -> String {
        if role != Role::Injector && self.proxied.iter().any(|t| t == name) {
            topic::raw(name)
        } else {
            name.to_string()
        }
    }

    /// Whether the fault injector can proxy `name`: a Measurement or Command topic that
    /// some node of the suite reads.
    pub fn proxiable(&self, name: &str) -> bool {
        let data = name.ends_with("/level")
            || name.ends_with("/output")
            || name.ends_with("/coupling")
            || name.ends_with("/flow")
            || name.ends_with("/command")
            || name.ends_with("/input")
            || name == topic::MEASUREMENTS;
        data && self.readers(name) > 0
    }

    /// Whether `name` carries commands (Command): the MCU's or an actuator's, which act from
    /// the start of the period after they are sent.
    pub fn is_command_topic(&self, name: &str) -> bool {
        name == topic::COMMAND || self.actuators().iter().any(|a| a.topic == name)
    }

    /// The topic sub-system `i`'s sensors publish their samples on (Measurement):
    /// `/tank{i}/level`, or `/<name>/output`.
    pub fn output_topic(&self, i: usize) -> String {
        match self.scenario.physics {
            Physics::Tanks { .. } => topic::level(i),
            Physics::Lti => topic::output(&self.subsystem_name(i)),
        }
    }

    /// The topic sub-system `i` gives its neighbours its state on (Measurement).
    pub fn coupling_topic(&self, i: usize) -> String {
        match self.scenario.physics {
            Physics::Tanks { .. } => topic::coupling(i),
            Physics::Lti => topic::state_coupling(&self.subsystem_name(i)),
        }
    }

    /// The actuators, in input order: one per pump, or one per sub-system with inputs.
    pub fn actuators(&self) -> Vec<Actuator> {
        match &self.scenario.physics {
            Physics::Tanks { tanks, .. } => (tanks.network.pumps.iter().enumerate())
                .map(|(p, spec)| Actuator { topic: topic::pump_command(p), subsystem: spec.tank, inputs: p..p + 1 })
                .collect(),
            Physics::Lti => {
                let p = self.scenario.plant();
                (0..self.tanks())
                    .map(|i| (i, p.inputs_of(i)))
                    .filter(|(_, inputs)| !inputs.is_empty())
                    .map(|(i, inputs)| Actuator { topic: topic::input(&self.subsystem_name(i)), subsystem: i, inputs })
                    .collect()
            }
        }
    }

    /// The actuator of sub-system `i`, if it has one (a tank's pump).
    pub fn actuator_of(&self, i: usize) -> Option<Actuator> {
        self.actuators().into_iter().find(|a| a.subsystem == i)
    }

    /// The sub-systems whose state sub-system `i`'s dynamics read: a tank's neighbours, or
    /// the `from` of every coupling into `i`.
    pub fn neighbours(&self, i: usize) -> Vec<usize> {
        match &self.scenario.physics {
            Physics::Tanks { tanks, .. } => tanks.network.neighbours(i),
            Physics::Lti => {
                self.scenario.model.plant.couplings().iter().filter(|c| c.to == i).map(|c| c.from).collect()
            }
        }
    }

    fn subsystem_name(&self, i: usize) -> String {
        self.scenario.model.plant.subsystems()[i].name.clone()
    }

    /// The node name of `role`: `tank1`, `pump2`, `coordinator1`, ..., and for a sub-system
    /// of a `coupled_lti` plant its name in the plant file.
    pub fn node_name(&self, role: Role) -> String {
        match role {
            Role::Clock => "clock".into(),
            Role::Tank(i) => format!("tank{}", i + 1),
            Role::Subsystem(i) => self.subsystem_name(i),
            Role::Pump(i) => format!("pump{}", i + 1),
            Role::Coordinator => "coordinator1".into(),
            Role::Mcu => "mcu".into(),
            Role::Cs(i) => format!("cs{}", i + 1),
            Role::Supervisor => "supervisor".into(),
            Role::Injector => "fault_injector".into(),
            Role::External => "external_plant".into(),
        }
    }

    /// The node called `name`, if the suite has one.
    pub fn role(&self, name: &str) -> Option<Role> {
        self.roles.iter().copied().find(|&r| self.node_name(r) == name)
    }

    /// Number of tanks.
    pub fn tanks(&self) -> usize {
        self.scenario.model.plant.len()
    }

    /// The pump that feeds tank `i`, if it has one.
    pub fn pump_of(&self, i: usize) -> Option<usize> {
        self.scenario.tanks().and_then(|t| t.network.pump_of(i))
    }

    /// Whether this is the decentralized suite (control stations, no MCU).
    pub fn decentralized(&self) -> bool {
        self.roles.iter().any(|r| matches!(r, Role::Cs(_)))
    }

    /// The estimators of the suite: (source node, estimate topic), in the order of the
    /// fault channels they estimate (`/fe/mcu/estimate`, or `/fe/cs{i}/estimate`).
    pub fn estimators(&self) -> Vec<(String, String)> {
        if self.decentralized() {
            (0..self.tanks()).map(|i| (self.node_name(Role::Cs(i)), topic::cs_estimate(i))).collect()
        } else {
            vec![(self.node_name(Role::Mcu), topic::ESTIMATE.into())]
        }
    }

    /// The command topics the supervisor reads the inputs from: the MCU's (every input)
    /// or each actuator's own.
    pub fn command_topics(&self) -> Vec<String> {
        if self.measured_inputs() {
            vec![topic::MEASURED_INPUTS.into()]
        } else if self.decentralized() {
            self.actuators().into_iter().map(|a| a.topic).collect()
        } else {
            vec![topic::COMMAND.into()]
        }
    }

    /// Whether the plant's inputs are measured (an external plant another controller
    /// drives): the estimators then take them from [`topic::MEASURED_INPUTS`].
    pub fn measured_inputs(&self) -> bool {
        self.external.as_ref().is_some_and(|e| !e.control)
    }

    /// Every node, the clock first.
    pub fn roles(&self) -> &[Role] {
        &self.roles
    }

    /// Slots per period.
    pub fn slots_per_period(&self) -> u64 {
        self.scenario.model.schedule.slots_per_period() as u64
    }

    /// Period length (s).
    pub fn t_period(&self) -> f64 {
        self.scenario.model.schedule.t_period
    }

    /// Slot length (s).
    pub fn t_slot(&self) -> f64 {
        self.scenario.model.schedule.t_slot
    }

    /// The topics `role` subscribes to (the clock's ticks not included).
    pub fn subscriptions(&self, role: Role) -> Vec<String> {
        match role {
            Role::Clock => vec![topic::ACK.into()],
            Role::Tank(i) => {
                let mut t: Vec<String> = self.neighbours(i).into_iter().map(topic::coupling).collect();
                t.extend(self.pump_of(i).map(topic::flow));
                t
            }
            Role::Pump(i) => vec![topic::pump_command(i)],
            Role::Subsystem(i) => {
                let mut t: Vec<String> = self.neighbours(i).into_iter().map(|j| self.coupling_topic(j)).collect();
                t.extend(self.actuator_of(i).map(|a| a.topic));
                t
            }
            Role::Coordinator => {
                let mut t: Vec<String> = (0..self.tanks()).map(|i| self.output_topic(i)).collect();
                t.push(topic::COMMAND.into());
                t
            }
            Role::Mcu => {
                let mut t = vec![topic::MEASUREMENTS.to_string()];
                t.extend(self.measured_inputs().then(|| topic::MEASURED_INPUTS.to_string()));
                t
            }
            Role::Cs(i) => {
                let mut t = vec![self.output_topic(i)];
                t.extend((0..self.tanks()).filter(|&l| l != i).map(topic::cs_state));
                t.extend(self.measured_inputs().then(|| topic::MEASURED_INPUTS.to_string()));
                t
            }
            Role::Supervisor => {
                let mut t: Vec<String> = self.estimators().into_iter().map(|(_, t)| t).collect();
                t.extend(self.command_topics());
                t.extend((0..self.tanks()).map(|i| self.output_topic(i)));
                if self.roles.contains(&Role::Injector) {
                    t.push(topic::INJECTION_EVENTS.into());
                }
                t
            }
            Role::Injector => {
                let mut t: Vec<String> = self.proxied.iter().map(|p| topic::raw(p)).collect();
                t.push(topic::INJECTION_COMMAND.into());
                t
            }
            // The user's topics are not the suite's.
            Role::External if self.measured_inputs() => Vec::new(),
            Role::External => self.actuators().into_iter().map(|a| a.topic).collect(),
        }
    }

    /// The suite topics `role` publishes (before the fault injector's remapping,
    /// [`Suite::published_as`]): the inverse of [`Suite::subscriptions`], from which the DDS
    /// Security permissions are written ([`crate::security`]). Every node but the clock
    /// also acknowledges its slots on [`topic::ACK`].
    pub fn publications(&self, role: Role) -> Vec<String> {
        let mut t: Vec<String> = match role {
            Role::Clock => vec![topic::SLOT.into(), topic::RUN.into(), topic::CLOCK.into()],
            Role::Tank(i) => vec![topic::level(i), topic::coupling(i)],
            Role::Pump(p) => vec![topic::flow(p)],
            Role::Subsystem(i) => vec![self.output_topic(i), self.coupling_topic(i)],
            Role::Coordinator => {
                let mut t = vec![topic::MEASUREMENTS.to_string()];
                t.extend(self.actuators().into_iter().map(|a| a.topic));
                t
            }
            Role::Mcu => vec![topic::ESTIMATE.into(), topic::COMMAND.into()],
            Role::Cs(i) => {
                let mut t = vec![topic::cs_state(i), topic::cs_estimate(i)];
                t.extend(self.actuator_of(i).map(|a| a.topic));
                t
            }
            Role::Supervisor => vec![topic::ALARM.into(), topic::DIAGNOSTICS.into()],
            Role::Injector => {
                let mut t = self.proxied.clone();
                t.push(topic::INJECTION_EVENTS.into());
                t
            }
            Role::External => {
                let mut t: Vec<String> = (0..self.tanks()).map(|i| self.output_topic(i)).collect();
                t.extend(self.measured_inputs().then(|| topic::MEASURED_INPUTS.to_string()));
                t.push(topic::DIAGNOSTICS.into());
                t
            }
        };
        if role != Role::Clock {
            t.push(topic::ACK.into());
        }
        t
    }

    /// How many nodes of the suite read `topic`: a publisher waits for that many matched
    /// readers before it reports ready, so no lockstep sample goes to a reader that is
    /// not there yet.
    pub fn readers(&self, topic: &str) -> usize {
        let mut n = self.roles.iter().filter(|&&r| self.subscriptions(r).iter().any(|t| t == topic)).count();
        if topic == topic::INJECTION_COMMAND {
            n = 0; // written by outside tools, read by the injector
        }
        if topic == topic::SLOT || topic == topic::RUN {
            n = self.roles.len() - 1;
        }
        n
    }

    /// Whether the suite's readers of `topic` take samples from writers outside the run:
    /// only on `/fault_injection/command`, the operators' (every other topic the suite
    /// reads is written by its own nodes, [`crate::runtime::Members`]).
    pub fn open_to_outside_writers(&self, topic: &str) -> bool {
        topic == topic::INJECTION_COMMAND
    }

    /// The topics the suite's nodes read that only the run's own nodes may write: the
    /// clock checks them for writers of other runs before it starts.
    pub fn run_topics(&self) -> std::collections::BTreeSet<String> {
        let mut t: std::collections::BTreeSet<String> =
            self.roles.iter().flat_map(|&r| self.subscriptions(r)).collect();
        t.extend([topic::SLOT.to_string(), topic::RUN.to_string()]);
        t.retain(|t| !self.open_to_outside_writers(t));
        t
    }

    /// How many nodes of the suite publish `topic` (every node acknowledges to the clock;
    /// the supervisor and an external plant's bridge report on `/diagnostics`; every other
    /// topic has one publisher).
    pub fn writers(&self, topic: &str) -> usize {
        match topic {
            topic::ACK => self.roles.len() - 1,
            topic::INJECTION_COMMAND => 0, // outside tools, if any
            topic::DIAGNOSTICS => 1 + usize::from(self.roles.contains(&Role::External)),
            _ => 1,
        }
    }

    /// The QoS class of a topic of this suite.
    pub fn class(&self, topic: &str) -> TopicClass {
        let schedule = &self.scenario.model.schedule;
        let t_cyc_of = |i: usize| schedule.subsystems.get(i).map_or(schedule.t_period, |s| s.t_cyc);
        let tank =
            |name: &str| -> Option<usize> { name.strip_prefix("/tank")?.split('/').next()?.parse::<usize>().ok() };
        let topic = topic.strip_suffix("_raw").unwrap_or(topic);
        // A `coupled_lti` sub-system's samples and state: at its own rate.
        let sampled = |t: &str| -> Option<usize> {
            let (name, kind) = t.strip_prefix('/')?.split_once('/')?;
            let i = self.scenario.model.plant.index_of(name)?;
            (matches!(self.scenario.physics, Physics::Lti) && (kind == "output" || kind == "coupling")).then_some(i)
        };
        match topic {
            topic::ALARM | topic::INJECTION_EVENTS => TopicClass::Alarm,
            topic::INJECTION_COMMAND => TopicClass::Estimate,
            topic::SLOT => TopicClass::Tick,
            topic::ACK | topic::RUN => TopicClass::Ack,
            topic::ESTIMATE | topic::DIAGNOSTICS => TopicClass::Estimate,
            // Estimates and the stations' state broadcasts: Reliable (qos.rs).
            t if t.starts_with("/fe/") || (t.starts_with("/cs") && t.ends_with("/state")) => TopicClass::Estimate,
            topic::MEASUREMENTS => TopicClass::Periodic { t_cyc: schedule.t_cyc_min },
            t if sampled(t).is_some() => TopicClass::Periodic { t_cyc: sampled(t).map_or(schedule.t_period, t_cyc_of) },
            t if t.ends_with("/coupling") => TopicClass::Periodic { t_cyc: self.t_slot() },
            t => match tank(t) {
                Some(i) => TopicClass::Periodic { t_cyc: t_cyc_of(i - 1) },
                None => TopicClass::Periodic { t_cyc: schedule.t_period },
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use wncs::params::load_scenario;

    fn suite(file: &str) -> Suite {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(file);
        Suite::new(load_scenario(&file, Default::default()).unwrap(), Mode::Lockstep, 10)
    }

    /// Every topic a node reads has as many writers in [`Suite::publications`] as
    /// [`Suite::writers`] says (the injector's `_raw` inputs included), and every topic a
    /// node writes has a reader or is one the suite publishes for outside tools.
    #[test]
    fn publications_are_the_inverse_of_subscriptions() {
        let outside = [topic::CLOCK, topic::ALARM, topic::DIAGNOSTICS, topic::INJECTION_EVENTS];
        for file in ["decentralized_short.yaml", "noisy_short.yaml"] {
            for injected in [false, true] {
                let mut s = suite(file);
                if injected {
                    let proxied = vec![s.output_topic(0), s.coupling_topic(1)];
                    s = s.with_injector(proxied, Vec::new());
                }
                let s = &s;
                let written: Vec<String> = (s.roles().iter())
                    .flat_map(|&r| s.publications(r).into_iter().map(move |t| s.published_as(r, &t)))
                    .collect();
                for &r in s.roles() {
                    for t in s.subscriptions(r).iter().filter(|t| *t != topic::INJECTION_COMMAND) {
                        let n = written.iter().filter(|w| *w == t).count();
                        let expected = if t.ends_with("_raw") { 1 } else { s.writers(t) };
                        assert_eq!(n, expected, "{file}: {t}, read by {}", s.node_name(r));
                    }
                }
                for t in &written {
                    let read = s.roles().iter().any(|&r| s.subscriptions(r).contains(t));
                    assert!(
                        read || outside.contains(&t.as_str()) || *t == topic::SLOT || *t == topic::RUN,
                        "{file}: {t}"
                    );
                }
            }
        }
    }

    #[test]
    fn the_observer_runs_the_decentralized_suite() {
        let d = suite("decentralized_short.yaml");
        let names: Vec<String> = d.roles().iter().map(|&r| d.node_name(r)).collect();
        assert_eq!(names, ["clock", "tank1", "tank2", "tank3", "pump1", "pump2", "cs1", "cs2", "cs3", "supervisor"]);
        assert!(d.roles().iter().all(|&r| d.role(&d.node_name(r)) == Some(r)));
        assert_eq!(d.role("tank4"), None);
        assert_eq!(d.subscriptions(Role::Cs(1)), ["/tank2/level", "/cs1/state", "/cs3/state"]);
        assert_eq!(d.readers("/cs1/state"), 2);
        assert_eq!(d.readers("/fe/cs3/estimate"), 1);
        assert_eq!(d.readers("/pump1/command"), 2); // the pump and the supervisor
        assert_eq!(d.readers("/tank3/level"), 2); // cs3 and the supervisor
        assert_eq!(d.class("/cs2/state"), TopicClass::Estimate);
        assert_eq!(d.class("/fe/cs2/estimate"), TopicClass::Estimate);
        let c = suite("noisy_short.yaml");
        assert!(!c.decentralized() && c.roles().contains(&Role::Mcu));
        assert_eq!(c.estimators(), [("mcu".to_string(), "/fe/mcu/estimate".to_string())]);
        assert_eq!(c.readers("/pump1/command"), 1);
    }
}
