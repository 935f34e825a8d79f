//! [`NodeCtx`]: a node of the suite, its endpoints on the suite's topics with the QoS the
//! schedule gives them ([`crate::qos`], DESIGN.md section 4), and its wait until they have
//! matched their peers. Its slot discipline is in `slot.rs`.

use super::endpoint::{when_not_full, Endpoint, In, Out};
use super::members::Members;
use super::params::Params;
use super::stop::{stop_requested, NotReady, Stopped};
use crate::intra::IntraProcess;
use crate::middleware::{Context, Node, Publisher, Subscription};
use crate::qos;
use crate::qos::TopicClass;
use crate::suite::{topic, Role, Suite};
use anyhow::{anyhow, Context as _, Result};
use ros2_client::qos::{History, Reliability, WhenFull};
use ros2_client::ros2::LogLevel;
use ros2_client::{NodeOptions, QosProfile};
use smol::Timer;
use std::sync::Arc;
use std::time::{Duration, Instant};
use wncs_msgs::msg::{RunMembers, SlotAck, SlotTick};
use wncs_msgs::RosMessage;

/// A publisher of `M` on `name` with `qos`, on `node` (of the suite's node `owner`).
fn publisher_of<M: RosMessage>(node: &mut Node, owner: &str, name: &str, qos: &QosProfile) -> Result<Publisher<M>> {
    when_not_full(|| node.create_publisher(name, qos)).with_context(|| format!("{owner}: publisher {name}"))
}

/// A subscription of `M` on `name` with `qos`, on `node` (of the suite's node `owner`).
fn subscription_of<M: RosMessage>(
    node: &mut Node,
    owner: &str,
    name: &str,
    qos: &QosProfile,
) -> Result<Subscription<M>> {
    when_not_full(|| node.create_subscription(name, qos)).with_context(|| format!("{owner}: subscription {name}"))
}

/// A node of the suite: its ROS 2 node, the clock's ticks and its acks.
pub struct NodeCtx<'a> {
    /// The suite.
    pub suite: &'a Suite,
    /// The role.
    pub role: Role,
    /// The node name ([`Suite::node_name`]).
    pub name: String,
    /// The ROS 2 node.
    pub node: Node,
    /// Its context (the process's DDS participant or Zenoh session).
    pub context: Context,
    /// The run's members, whose writers alone the node's readers admit.
    pub members: Arc<Members>,
    /// The node's ROS 2 parameters, served under its name.
    pub params: Arc<Params>,
    /// The process's intra-process delivery, if it has one ([`crate::intra`]).
    pub(super) intra: Option<&'a IntraProcess>,
    /// The node again on an unsecured participant of its own, in a secured suite, for
    /// the monitoring topics it publishes ([`crate::security::mirrored`]).
    mirror: Option<Node>,
    /// The clock's roster of the run (every node but the clock).
    roster: Option<In<RunMembers>>,
    pub(super) ticks: Option<In<SlotTick>>,
    pub(super) acks: Option<Out<SlotAck>>,
    pub(super) horizon: u64,
    pub(super) clock_progress: u64,
    /// Realtime: the wall-clock start of slot 0, from the first tick.
    pub(super) slot0_at: Option<Instant>,
    /// The slot [`NodeCtx::begin`] last allowed.
    pub(super) current: u64,
}

impl<'a> NodeCtx<'a> {
    /// The node of `role` on `context` with its parameters `params` served; on DDS with its
    /// spinner running on smol's global executor (it answers graph queries); its suite
    /// topics go through `intra` between the nodes of the process when given.
    pub fn new(
        suite: &'a Suite,
        role: Role,
        context: &Context,
        intra: Option<&'a IntraProcess>,
        params: Params,
    ) -> Result<Self> {
        let name = suite.node_name(role);
        let options = NodeOptions::new().enable_rosout(true).start_parameter_services(false);
        let mut node = context.new_node(&name, options).with_context(|| format!("creating node {name}"))?;
        let params = Arc::new(params);
        params.serve(&mut node, context, &name)?;
        if let Some(dds_node) = node.dds_mut() {
            let spinner = dds_node.spinner().with_context(|| format!("{name}: spinner"))?;
            smol::spawn(async move {
                let _ = spinner.spin().await;
            })
            .detach();
        }
        let mut ctx = NodeCtx {
            suite,
            role,
            name,
            node,
            context: context.clone(),
            members: Arc::new(Members::new(context.participants())),
            params,
            intra,
            mirror: None,
            roster: None,
            ticks: None,
            acks: None,
            horizon: 0,
            clock_progress: 0,
            slot0_at: None,
            current: 0,
        };
        if role != Role::Clock {
            ctx.roster = Some(ctx.subscribe(topic::RUN)?);
            ctx.ticks = Some(ctx.subscribe(topic::SLOT)?);
            ctx.acks = Some(ctx.publish(topic::ACK)?);
        }
        Ok(ctx)
    }

    /// The node's participant as the roster names it ([`Context::participant`]).
    pub fn participant(&self) -> String {
        self.context.participant()
    }

    /// Whether the node's suite topics go through the process's intra-process delivery.
    pub fn intra_process(&self) -> bool {
        self.intra.is_some()
    }

    /// The suite's QoS for topic `name`.
    fn qos_of(&self, name: &str) -> QosProfile {
        qos::qos(self.suite.class(name), self.suite.mode, self.suite.t_period())
    }

    /// A publisher on `name` with the suite's QoS for it (on `<name>_raw` when the fault
    /// injector proxies `name`).
    pub fn publish<M: RosMessage>(&mut self, name: &str) -> Result<Out<M>> {
        let name = &self.suite.published_as(self.role, name);
        let qos = self.qos_of(name);
        let publisher = publisher_of::<M>(&mut self.node, &self.name, name, &qos)?;
        // Alarms' history is for late joiners (TransientLocal): always on DDS as well.
        let always_dds = self.suite.class(name) == TopicClass::Alarm;
        let intra = self.intra.map(|i| i.writer(name, publisher.gid(), always_dds)).transpose()?;
        let mirror = match self.suite.security.is_some() && crate::security::mirrored(name) {
            true => Some(self.mirror_publisher::<M>(name)?),
            false => None,
        };
        Ok(Out::new(publisher, name.to_string(), self.suite.readers(name), intra).mirrored_on(mirror))
    }

    /// A publisher on `name`, with the suite's QoS for it, on the node's unsecured
    /// participant (made with the first one).
    fn mirror_publisher<M: RosMessage>(&mut self, name: &str) -> Result<Publisher<M>> {
        if self.mirror.is_none() {
            let options = NodeOptions::new().start_parameter_services(false);
            let node = Context::Dds(crate::context::context()?)
                .new_node(&self.name, options)
                .with_context(|| format!("creating node {} on its unsecured participant", self.name))?;
            self.mirror = Some(node);
        }
        let qos = self.qos_of(name);
        let node = self.mirror.as_mut().ok_or_else(|| anyhow!("{}: no unsecured participant", self.name))?;
        publisher_of::<M>(node, &self.name, name, &qos).context("on the unsecured participant")
    }

    /// A subscription on `name` with the suite's QoS for it.
    pub fn subscribe<M: RosMessage>(&mut self, name: &str) -> Result<In<M>> {
        let q = qos::reader(self.qos_of(name));
        // The queue before the DDS reader: a reader the graph shows has its queue.
        let depth = match q.history {
            ros2_client::qos::History::KeepLast { depth } => Some(depth.max(1)),
            ros2_client::qos::History::KeepAll => None,
        };
        let intra = self.intra.map(|i| i.reader(name, depth)).transpose()?;
        let subscription = subscription_of::<M>(&mut self.node, &self.name, name, &q)?;
        // The roster is taken by its run id; the operators' topic is open to them.
        let by_member = name != topic::RUN && !self.suite.open_to_outside_writers(name);
        let members = by_member.then(|| Arc::clone(&self.members));
        Ok(In::new(subscription, intra, name.to_string(), self.suite.writers(name), members))
    }

    /// A reader of `name`, a topic outside the suite (an external plant's), with ROS 2's
    /// usual QoS but best effort, so that it matches reliable and best-effort writers alike.
    pub fn subscribe_outside<M: RosMessage>(&mut self, name: &str) -> Result<Subscription<M>> {
        let qos = QosProfile::publisher_default().reliability(Reliability::BestEffort);
        subscription_of::<M>(&mut self.node, &self.name, name, &qos)
    }

    /// A writer of `name`, a topic outside the suite (an external plant's), with ROS 2's
    /// default QoS (reliable, volatile, the last 10), which every usual reader matches.
    pub fn publish_outside<M: RosMessage>(&mut self, name: &str) -> Result<Publisher<M>> {
        let qos = QosProfile::publisher_default()
            .reliability(Reliability::Reliable { when_full: WhenFull::DEFAULT })
            .history(History::KeepLast { depth: 10 });
        publisher_of::<M>(&mut self.node, &self.name, name, &qos)
    }

    /// Waits until every endpoint has matched the peers the suite expects (so that no
    /// lockstep sample is sent before its readers exist), then tells the clock.
    pub async fn ready(&mut self, endpoints: &[&dyn Endpoint]) -> Result<()> {
        self.ready_by(endpoints, None).await
    }

    /// [`Self::ready`], giving up at `deadline` with [`NotReady`] naming the endpoints
    /// still short of peers (the clock's wait: a node whose participant deadlocked at
    /// start-up never matches them).
    pub async fn ready_by(&mut self, endpoints: &[&dyn Endpoint], deadline: Option<Instant>) -> Result<()> {
        let started = Instant::now();
        let mut warned = false;
        loop {
            let mut own: Vec<&dyn Endpoint> = endpoints.to_vec();
            if let (Some(r), Some(t), Some(a)) = (&self.roster, &self.ticks, &self.acks) {
                own.extend([r as &dyn Endpoint, t, a]);
            }
            let missing: Vec<String> = own
                .iter()
                .map(|e| e.matching(&self.node))
                .filter(|(_, have, want)| have < want)
                .map(|(t, have, want)| format!("{t} ({have}/{want})"))
                .collect();
            if missing.is_empty() {
                break;
            }
            if stop_requested() {
                return Err(Stopped.into());
            }
            if deadline.is_some_and(|d| Instant::now() >= d) {
                return Err(NotReady { after: started.elapsed(), missing }.into());
            }
            if !warned && started.elapsed() > Duration::from_secs(10) {
                let mut line = format!("still waiting for peers: {}", missing.join(", "));
                if let Some(hint) = crate::context::loopback_multicast_hint() {
                    line += &format!(" ({hint})");
                }
                self.warn(&line);
                warned = true;
            }
            Timer::after(Duration::from_millis(10)).await;
        }
        let endpoints = endpoints.len();
        self.debug(&format!(
            "ready after {:.2} s: its {endpoints} endpoints matched their peers",
            started.elapsed().as_secs_f64()
        ));
        self.ack(0)?;
        if self.roster.is_some() {
            self.await_roster().await?;
            // A second report of slot 0: this node holds the roster (the clock waits for it,
            // so that no node of a realtime run starts late).
            self.ack(0)?;
        }
        Ok(())
    }

    /// Waits for the clock's roster of this run (of the run id of the suite) and admits
    /// from then on only its participants' writers ([`Members`]); the clock has none to wait
    /// for. Rosters of other runs are skipped.
    async fn await_roster(&mut self) -> Result<()> {
        let Some(mut roster) = self.roster.take() else { return Ok(()) };
        let started = Instant::now();
        let mut warned = false;
        while !self.members.known() {
            if stop_requested() {
                return Err(Stopped.into());
            }
            if let Some(r) = roster.next(Duration::from_millis(100)).await? {
                if r.run_id == self.suite.run_id {
                    self.members.set(r.participants);
                }
            }
            if !warned && started.elapsed() > Duration::from_secs(10) {
                self.warn(&format!("still waiting for the clock's roster of run `{}`", self.suite.run_id));
                warned = true;
            }
        }
        self.roster = Some(roster);
        Ok(())
    }

    /// Logs at WARN each writer not of the run a reader of this node has dropped samples
    /// from since the last call, naming topic and writer ([`Members::first_drops`]).
    pub fn report_foreign_writers(&self) {
        for (topic, writer) in self.members.first_drops() {
            self.warn(&format!(
                "dropping samples on {topic} from writer {writer}: not a writer of run `{}`",
                self.suite.run_id
            ));
        }
    }

    /// Logs at WARN how many samples the node dropped from writers not of the run, per
    /// topic and writer (at the end of its run; nothing if none).
    pub fn report_dropped(&self) {
        let dropped = self.members.dropped();
        if !dropped.is_empty() {
            let list: Vec<String> = dropped.iter().map(|((t, w), n)| format!("{n} on {t} from {w}")).collect();
            self.warn(&format!("dropped samples of writers not of run `{}`: {}", self.suite.run_id, list.join(", ")));
        }
    }

    /// Logs `message` at `level` to `/rosout` (with the node's name) and to stderr
    /// (prefixed with it), unless the node's threshold ([`crate::log`]) is above `level`.
    pub fn log(&self, level: LogLevel, message: &str) {
        crate::log::emit(&self.node, &self.name, &self.suite.log_levels, level, message);
    }

    /// [`NodeCtx::log`] at DEBUG.
    pub fn debug(&self, message: &str) {
        self.log(LogLevel::Debug, message);
    }

    /// [`NodeCtx::log`] at INFO.
    pub fn info(&self, message: &str) {
        self.log(LogLevel::Info, message);
    }

    /// [`NodeCtx::log`] at WARN: a sample or a peer the node went without, a request it
    /// refused.
    pub fn warn(&self, message: &str) {
        self.log(LogLevel::Warn, message);
    }

    /// [`NodeCtx::log`] at ERROR: a failure (a diverged estimate, results not written).
    pub fn error(&self, message: &str) {
        self.log(LogLevel::Error, message);
    }
}
