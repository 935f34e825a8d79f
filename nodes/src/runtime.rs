//! What every node shares: typed endpoints on the suite's topics, the slot discipline of
//! the clock (DESIGN.md section 3) and the slot watchdog.
//!
//! A node runs slot by slot. [`NodeCtx::begin`] waits until the clock allows slot `s`:
//! in `lockstep` until the tick's horizon passes `s`, in `realtime` until the wall-clock
//! start of `s`, slot 0's time taken from the earliest of the clock's beacons (one tick
//! per period) the node has read. Inputs are read by slot with [`In::at`]: in `lockstep`
//! it waits for exactly the message of that slot, so a node's output is a pure function of its inputs ordered
//! by slot and a run over DDS equals the in-process co-simulation; in `realtime` it waits
//! until the deadline the TDMA schedule gives the sample ([`NodeCtx::deadline_end_of`]) and
//! returns `None` for a sample that did not come: that is the watchdog, and the estimator
//! treats the sample as lost.

use crate::intra::{IntraProcess, IntraReader, IntraWriter};
use crate::qos::TopicClass;
use crate::suite::{topic, Role, Suite};
use crate::{qos, Mode};
use anyhow::{anyhow, Context as _, Result};
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, Publisher, Subscription};
use serde::Serialize;
use smol::Timer;
use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use wncs::schedule::ArithmeticUnit;
use wncs_msgs::msg::{Command, FaultEstimate, Measurement, SlotAck, SlotTick, StateEstimate};
use wncs_msgs::RosMessage;

static STOP: AtomicBool = AtomicBool::new(false);
static STARTED: AtomicBool = AtomicBool::new(false);

/// Asks every node of the process to stop at its next wait (SIGINT/SIGTERM).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was requested.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Whether the clock of this process has found every node ready and started the run
/// (what the composed start-up watchdog of [`crate::launch::run_composed`] waits for).
pub fn started() -> bool {
    STARTED.load(Ordering::SeqCst)
}

/// Records whether the run has started ([`started`]).
pub(crate) fn set_started(started: bool) {
    STARTED.store(started, Ordering::SeqCst);
}

/// The error a wait returns when the process was asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped;

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stopped by a signal")
    }
}

impl std::error::Error for Stopped {}

/// The clock's error when the suite was not ready within the launch file's
/// `ready_timeout_s`: some node never matched the clock's topics or never reported ready.
/// The suite did not start, and nothing of the run has happened yet. A node process exits
/// with [`NotReady::EXIT_CODE`] on it, and the launcher starts the suite again
/// ([`crate::launch::run_processes`]): RustDDS 0.15.1 (the newest release)
/// can deadlock while a participant creates its endpoints (its discovery thread holds the discovery
/// database's lock while it blocks on a full channel to the event loop, which waits for
/// that lock; fixed upstream in Atostek/RustDDS#440, not released), and such a node never
/// becomes ready. A node beyond the 12 participants that loopback discovery reaches
/// without multicast ([`crate::context`]) is not found either. A composed suite shares
/// one participant, whose deadlock holds the clock as well: there the start-up watchdog of
/// [`crate::launch::run_composed`] exits the process with this code when the run has not
/// started `ready_timeout_s` + 10 s after its nodes began to start, and the launcher, which runs the
/// composed suite as its child (`wncs-node composed`), starts it again.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotReady {
    /// How long the clock waited.
    pub after: Duration,
    /// What was missing: the clock's endpoints still short of peers (`topic (have/want)`),
    /// or the nodes that never reported ready.
    pub missing: Vec<String>,
}

impl NotReady {
    /// The exit code of a node process whose clock gave up waiting for the others.
    pub const EXIT_CODE: u8 = 3;
}

impl std::fmt::Display for NotReady {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the suite was not ready after {:.1} s: {}", self.after.as_secs_f64(), self.missing.join(", "))
    }
}

impl std::error::Error for NotReady {}

/// How often a blocked wait looks at the stop flag.
const POLL: Duration = Duration::from_millis(100);

/// Messages that carry their TDMA slot.
pub trait Slotted {
    /// The slot the message belongs to (the key of [`In::at`]).
    fn belongs_to(&self) -> u64;
}

macro_rules! slotted {
    ($($t:ty),*) => {$(impl Slotted for $t { fn belongs_to(&self) -> u64 { self.slot } })*};
}
slotted!(Measurement, FaultEstimate, StateEstimate, SlotTick);

/// A command belongs to the slot from which it is in force.
impl Slotted for Command {
    fn belongs_to(&self) -> u64 {
        self.apply_from_slot
    }
}

/// An injection command or event belongs to its window's first slot.
impl Slotted for wncs_msgs::msg::FaultInjection {
    fn belongs_to(&self) -> u64 {
        self.start_slot
    }
}

impl Slotted for SlotAck {
    fn belongs_to(&self) -> u64 {
        self.completed
    }
}

/// A publisher on a suite topic that knows how many readers the suite has for it.
pub struct Out<M: Serialize> {
    publisher: Publisher<M>,
    topic: String,
    readers: usize,
    /// Intra-process delivery ([`crate::intra`]), when the process has it.
    intra: Option<IntraWriter<M>>,
}

impl<M: RosMessage> Out<M> {
    /// Publishes `m`: on DDS, or with intra-process delivery to the process's
    /// subscriptions and on DDS only when an outside reader needs it.
    pub fn send(&self, m: M) -> Result<()> {
        let m = match &self.intra {
            Some(w) => match w.hand(m) {
                Some(m) => m,
                None => return Ok(()),
            },
            None => m,
        };
        self.publisher.publish(m).map_err(|e| anyhow!("publishing on {}: {e:?}", self.topic))
    }
}

/// Wall-clock nanoseconds since the epoch (0 before it), the time base of [`Stamp`].
pub(crate) fn wall_clock_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

/// When a message was sent and when it arrived: wall-clock nanoseconds since the epoch
/// (the writer's DDS source timestamp, or its hand-over time with intra-process delivery,
/// and this reader's clock: the same clock on one host).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stamp {
    /// Arrival at this reader.
    pub arrived_ns: i64,
    /// The writer's source timestamp (or hand-over time).
    pub sent_ns: Option<i64>,
}

/// How many slots of [`Stamp`]s a reader keeps.
const STAMPS_KEPT: u64 = 4096;

/// A subscription on a suite topic with a per-slot buffer.
pub struct In<M> {
    subscription: Subscription<M>,
    /// Intra-process delivery ([`crate::intra`]), when the process has it.
    intra: Option<IntraReader<M>>,
    topic: String,
    writers: usize,
    pending: BTreeMap<u64, M>,
    stamps: BTreeMap<u64, Stamp>,
    /// Messages [`In::at`] gave up on at their deadline (the slot watchdog's count).
    pub misses: u64,
}

impl<M: RosMessage + Slotted> In<M> {
    /// The next message as it arrives, or `None` after `timeout`.
    pub async fn next(&mut self, timeout: Duration) -> Result<Option<M>> {
        if let Some((_, m)) = self.pending.pop_first() {
            return Ok(Some(m));
        }
        self.receive(timeout).await
    }

    async fn receive(&mut self, timeout: Duration) -> Result<Option<M>> {
        enum Got<M> {
            Dds(ros2_client::ReadResult<(M, ros2_client::MessageInfo)>),
            Handed(crate::intra::Handed<M>),
            Nothing,
        }
        let end = Instant::now() + timeout;
        loop {
            if Instant::now() >= end {
                return Ok(None);
            }
            let take = async { Got::Dds(self.subscription.async_take().await) };
            let handed = async {
                match &self.intra {
                    Some(r) => Got::Handed(r.recv().await),
                    None => std::future::pending().await,
                }
            };
            let timer = async {
                Timer::at(end).await;
                Got::Nothing
            };
            match smol::future::or(handed, smol::future::or(take, timer)).await {
                Got::Handed((m, sent_ns)) => {
                    self.record(&m, Some(sent_ns));
                    return Ok(Some(m));
                }
                Got::Dds(Ok((m, info))) => {
                    if let Some(m) = self.accept_dds(m, &info) {
                        return Ok(Some(m));
                    }
                }
                Got::Dds(Err(e)) => return Err(anyhow!("reading {}: {e:?}", self.topic)),
                Got::Nothing => return Ok(None),
            }
        }
    }

    /// A sample taken from DDS, recorded; `None` for the DDS copy of a sample the
    /// intra-process queue has delivered.
    fn accept_dds(&mut self, m: M, info: &ros2_client::MessageInfo) -> Option<M> {
        if self.intra.as_ref().is_some_and(|r| r.is_own(info)) {
            return None;
        }
        self.record(&m, info.source_timestamp().map(|t| t.to_nanos()));
        Some(m)
    }

    fn record(&mut self, m: &M, sent_ns: Option<i64>) {
        let slot = m.belongs_to();
        self.stamps.insert(slot, Stamp { arrived_ns: wall_clock_ns(), sent_ns });
        if let Some((&newest, _)) = self.stamps.last_key_value() {
            self.stamps = self.stamps.split_off(&newest.saturating_sub(STAMPS_KEPT));
        }
    }

    /// The topic read.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// When the message of `slot` was sent and arrived (kept for the last 4096 slots).
    pub fn stamp(&self, slot: u64) -> Option<Stamp> {
        self.stamps.get(&slot).copied()
    }

    /// Every message that has already arrived, without waiting: those handed over in the
    /// process in their order, then those from DDS in theirs.
    pub fn drain(&mut self) -> Result<Vec<M>> {
        let mut all = Vec::new();
        while let Some((m, sent_ns)) = self.intra.as_ref().and_then(IntraReader::try_recv) {
            self.record(&m, Some(sent_ns));
            all.push(m);
        }
        while let Some((m, info)) = self.subscription.take().map_err(|e| anyhow!("reading {}: {e:?}", self.topic))? {
            all.extend(self.accept_dds(m, &info));
        }
        Ok(all)
    }

    /// Moves every message that has already arrived into the per-slot buffer (one per
    /// slot: a topic with a single writer), without waiting.
    pub fn poll(&mut self) -> Result<()> {
        for m in self.drain()? {
            self.pending.insert(m.belongs_to(), m);
        }
        Ok(())
    }

    /// Takes the buffered messages of slots up to `slot`, oldest first.
    pub fn take_through(&mut self, slot: u64) -> Vec<M> {
        let later = match slot.checked_add(1) {
            Some(next) => self.pending.split_off(&next),
            None => BTreeMap::new(),
        };
        std::mem::replace(&mut self.pending, later).into_values().collect()
    }

    /// The message of `slot`. Without a deadline it waits until it comes (lockstep);
    /// with one it returns `None` if it has not come by then (the slot watchdog).
    /// Messages of earlier slots are dropped; later ones are kept for later calls.
    pub async fn at(&mut self, slot: u64, deadline: Option<Instant>) -> Result<Option<M>> {
        loop {
            while let Some(entry) = self.pending.first_entry() {
                if *entry.key() >= slot {
                    break;
                }
                entry.remove();
            }
            if let Some(m) = self.pending.remove(&slot) {
                return Ok(Some(m));
            }
            if stop_requested() {
                return Err(Stopped.into());
            }
            let wait = match deadline {
                Some(d) => match d.checked_duration_since(Instant::now()) {
                    Some(left) if !left.is_zero() => left.min(POLL),
                    _ => {
                        self.misses += 1;
                        return Ok(None);
                    }
                },
                None => POLL,
            };
            if let Some(m) = self.receive(wait).await? {
                let s = m.belongs_to();
                if s >= slot {
                    self.pending.insert(s, m);
                }
            }
        }
    }
}

/// Something whose DDS matches the suite can check before a run starts.
pub trait Endpoint: Sync {
    /// Topic, matched peers and peers the suite expects.
    fn matching(&self, node: &Node) -> (&str, usize, usize);
}

/// The readers `publisher` of `node` on `topic` has found: the larger of ros2-client's
/// match count and the ROS graph's count of the topic's readers. The match count is exact
/// for peers of other participants; for nodes that share a participant (`--composed`) it
/// is not kept (the participant's status events go to whichever node's spinner takes them
/// first), and only the graph's count, which holds every endpoint discovered, sees them.
pub fn readers_found<M: Serialize>(publisher: &Publisher<M>, node: &Node, topic: &str) -> usize {
    publisher.get_subscription_count(node).max(node.subscription_count(topic))
}

/// The writers `subscription` of `node` on `topic` has found, counted as
/// [`readers_found`] counts readers.
pub fn writers_found<M: 'static>(subscription: &Subscription<M>, node: &Node, topic: &str) -> usize {
    subscription.get_publisher_count(node).max(node.publisher_count(topic))
}

/// `create()` of a DDS endpoint, again while it fails because its participant's event loop
/// is not taking new endpoints yet. RustDDS 0.15 hands a new reader (writer) to that loop
/// through a channel of 100 (10) places and fails the creation with "sending on a full
/// channel" when they are taken: a composed suite of a hundred nodes creating its endpoints
/// at once while the loop is busy with discovery meets it (seen at 102 nodes). The failed
/// endpoint is dropped, which removes it from discovery again. Up to 2 s in 10 ms steps,
/// at start-up only.
pub(crate) fn when_not_full<T, E: std::fmt::Display>(mut create: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    for _ in 0..200 {
        match create() {
            Err(e) if e.to_string().contains("full channel") => std::thread::sleep(Duration::from_millis(10)),
            done => return done,
        }
    }
    create()
}

impl<M: Serialize + Send + Sync> Endpoint for Out<M> {
    fn matching(&self, node: &Node) -> (&str, usize, usize) {
        (&self.topic, readers_found(&self.publisher, node, &self.topic), self.readers)
    }
}

impl<M: Send + Sync + 'static> Endpoint for In<M> {
    fn matching(&self, node: &Node) -> (&str, usize, usize) {
        (&self.topic, writers_found(&self.subscription, node, &self.topic), self.writers)
    }
}

/// A node of the suite: its ROS 2 node, the clock's ticks and its acks.
pub struct NodeCtx<'a> {
    /// The suite.
    pub suite: &'a Suite,
    /// The role.
    pub role: Role,
    /// The ROS 2 node.
    pub node: Node,
    /// The process's intra-process delivery, if it has one ([`crate::intra`]).
    intra: Option<&'a IntraProcess>,
    ticks: Option<In<SlotTick>>,
    acks: Option<Out<SlotAck>>,
    horizon: u64,
    clock_progress: u64,
    /// Realtime: the wall-clock start of slot 0, from the first tick.
    slot0_at: Option<Instant>,
    /// The slot [`NodeCtx::begin`] last allowed.
    current: u64,
}

impl<'a> NodeCtx<'a> {
    /// The node of `role` on `context`, with its spinner running on smol's global
    /// executor (it answers graph queries and parameter services); its suite topics go
    /// through `intra` between the nodes of the process when given.
    pub fn new(
        suite: &'a Suite,
        role: Role,
        context: &ros2_client::Context,
        intra: Option<&'a IntraProcess>,
    ) -> Result<Self> {
        let name = role.name();
        let mut node = context
            .new_node(
                NodeName::new("/", &name).map_err(|e| anyhow!("node name {name}: {e:?}"))?,
                NodeOptions::new().enable_rosout(true),
            )
            .with_context(|| format!("creating node {name}"))?;
        let spinner = node.spinner().with_context(|| format!("{name}: spinner"))?;
        smol::spawn(async move {
            let _ = spinner.spin().await;
        })
        .detach();
        let mut ctx = NodeCtx {
            suite,
            role,
            node,
            intra,
            ticks: None,
            acks: None,
            horizon: 0,
            clock_progress: 0,
            slot0_at: None,
            current: 0,
        };
        if role != Role::Clock {
            ctx.ticks = Some(ctx.subscribe(topic::SLOT)?);
            ctx.acks = Some(ctx.publish(topic::ACK)?);
        }
        Ok(ctx)
    }

    /// Whether the node's suite topics go through the process's intra-process delivery.
    pub fn intra_process(&self) -> bool {
        self.intra.is_some()
    }

    /// The suite's QoS for topic `name`.
    fn qos_of(&self, name: &str) -> ros2_client::QosProfile {
        qos::qos(self.suite.class(name), self.suite.mode, self.suite.t_period())
    }

    fn topic<M: RosMessage>(&self, name: &str) -> Result<ros2_client::dds::rustdds::Topic> {
        let qos = self.qos_of(name);
        let ros_name = Name::parse(name).map_err(|e| anyhow!("topic name {name}: {e:?}"))?;
        self.node
            .create_topic(&ros_name, MessageTypeName::new(M::PACKAGE, M::NAME), &qos)
            .with_context(|| format!("{}: topic {name}", self.role.name()))
    }

    /// A publisher on `name` with the suite's QoS for it (on `<name>_raw` when the fault
    /// injector proxies `name`).
    pub fn publish<M: RosMessage>(&mut self, name: &str) -> Result<Out<M>> {
        let name = &self.suite.published_as(self.role, name);
        let t = self.topic::<M>(name)?;
        let publisher = when_not_full(|| self.node.create_publisher(&t, None))
            .with_context(|| format!("{}: publisher {name}", self.role.name()))?;
        // Alarms' history is for late joiners (TransientLocal): always on DDS as well.
        let always_dds = self.suite.class(name) == TopicClass::Alarm;
        let intra = self.intra.map(|i| i.writer(name, &t, publisher.guid(), always_dds)).transpose()?;
        Ok(Out { publisher, topic: name.to_string(), readers: self.suite.readers(name), intra })
    }

    /// A subscription on `name` with the suite's QoS for it.
    pub fn subscribe<M: RosMessage>(&mut self, name: &str) -> Result<In<M>> {
        let t = self.topic::<M>(name)?;
        let q = qos::reader(self.qos_of(name));
        // The queue before the DDS reader: a reader the graph shows has its queue.
        let depth = match q.history {
            ros2_client::qos::History::KeepLast { depth } => Some(depth.max(1)),
            ros2_client::qos::History::KeepAll => None,
        };
        let intra = self.intra.map(|i| i.reader(name, depth)).transpose()?;
        let subscription = when_not_full(|| self.node.create_subscription(&t, Some(q.clone())))
            .with_context(|| format!("{}: subscription {name}", self.role.name()))?;
        Ok(In {
            subscription,
            intra,
            topic: name.to_string(),
            writers: self.suite.writers(name),
            pending: BTreeMap::new(),
            stamps: BTreeMap::new(),
            misses: 0,
        })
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
            if let (Some(t), Some(a)) = (&self.ticks, &self.acks) {
                own.push(t);
                own.push(a);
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
                self.log(&line);
                warned = true;
            }
            Timer::after(Duration::from_millis(10)).await;
        }
        self.ack(0)
    }

    /// Reports progress: every slot below `completed` is done.
    pub fn ack(&self, completed: u64) -> Result<()> {
        match &self.acks {
            Some(a) => a.send(SlotAck {
                header: wncs_msgs::slot_header(completed, self.suite.t_slot(), &self.role.name()),
                node: self.role.name(),
                completed,
            }),
            None => Ok(()),
        }
    }

    /// Waits until the clock allows slot `s`. Returns `false` when the run is over.
    pub async fn begin(&mut self, s: u64) -> Result<bool> {
        if s >= self.suite.end_slot {
            return Ok(false);
        }
        let realtime = self.suite.mode == Mode::Realtime;
        loop {
            if realtime {
                // At each slot's start the beacons that came meanwhile (read within a slot
                // of their arrival, so the earliest estimate of slot 0 improves).
                self.drain_ticks()?;
            }
            if let (true, Some(slot0)) = (realtime, self.slot0_at) {
                // Between beacons every node keeps the slots on its own clock.
                let start = slot0 + Duration::from_secs_f64(s as f64 * self.suite.t_slot());
                while Instant::now() < start {
                    if stop_requested() {
                        return Err(Stopped.into());
                    }
                    Timer::at(start.min(Instant::now() + POLL)).await;
                }
                self.current = s;
                return Ok(true);
            }
            if !realtime && self.horizon > s {
                self.current = s;
                return Ok(true);
            }
            if stop_requested() {
                return Err(Stopped.into());
            }
            let ticks = self.ticks.as_mut().ok_or_else(|| anyhow!("the clock does not wait for ticks"))?;
            let first = ticks.next(POLL).await?;
            let mut queued = first.into_iter().collect::<Vec<_>>();
            queued.extend(ticks.drain()?);
            for t in queued {
                self.tick(&t);
            }
        }
    }

    /// Takes in a tick of this run's clock (a tick of another run, with another end, is
    /// ignored). Realtime: the wall-clock time of slot 0 follows from the beacons, each
    /// giving the time it is read minus its slot's offset; a beacon can only be read late,
    /// so the earliest of them is kept (a node whose first beacon was delayed catches up
    /// at a later one, read within a slot of its arrival by [`NodeCtx::begin`]). A node
    /// that falls behind has deadlines of the slots it works on, not of the tick it
    /// happened to read last.
    fn tick(&mut self, t: &SlotTick) {
        if t.end_slot != self.suite.end_slot || t.slot > self.suite.end_slot {
            return;
        }
        self.horizon = self.horizon.max(t.horizon.min(self.suite.end_slot));
        self.clock_progress = self.clock_progress.max(t.slot);
        if t.slot < self.suite.end_slot {
            let since = Duration::from_secs_f64(t.slot as f64 * self.suite.t_slot());
            if let Some(at) = Instant::now().checked_sub(since) {
                self.slot0_at = Some(self.slot0_at.map_or(at, |s| s.min(at)));
            }
        }
    }

    /// The deadline of an input of the current slot: none in lockstep, the end of the
    /// slot in realtime.
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline_slots(1)
    }

    /// The deadline `n` slots after the start of the current slot (realtime; none in
    /// lockstep), for inputs that come down a chain of nodes within the unit.
    pub fn deadline_slots(&self, n: u32) -> Option<Instant> {
        let start = self.slot0_at? + Duration::from_secs_f64(self.current as f64 * self.suite.t_slot());
        (self.suite.mode == Mode::Realtime).then(|| start + Duration::from_secs_f64(n as f64 * self.suite.t_slot()))
    }

    /// The deadline of a transmission the schedule puts in slot `within` of the current
    /// slot's period: the end of that slot in realtime, none in lockstep. With
    /// [`wncs::schedule::ArithmeticUnit::delivery_slot`] a sample is due at the end of its
    /// own TDMA slot (tank 3's level in unit 0 of Fig. 3.8 at 3 ms, not at 1 ms).
    pub fn deadline_end_of(&self, within: usize) -> Option<Instant> {
        let period_start = self.current - self.current % self.suite.slots_per_period();
        let end = period_start + within as u64 + 1;
        let t = Duration::from_secs_f64(end as f64 * self.suite.t_slot());
        (self.suite.mode == Mode::Realtime).then_some(self.slot0_at? + t)
    }

    /// The deadline of sub-system `i`'s sample of unit `u` (realtime; none in lockstep): the
    /// end of its TDMA slot ([`wncs::schedule::ArithmeticUnit::delivery_slot`]), or of the
    /// current slot if the schedule gives it none.
    pub fn sample_deadline(&self, u: &ArithmeticUnit, i: usize) -> Option<Instant> {
        u.delivery_slot(i).map_or(self.deadline(), |t| self.deadline_end_of(t))
    }

    /// The deadline of what an estimator's step on unit `u` reads (realtime; none in
    /// lockstep): the end of the unit's command slot, by which the step is due, or two slots
    /// after the unit's start if it has none.
    pub fn step_deadline(&self, u: &ArithmeticUnit) -> Option<Instant> {
        u.command_slot().map_or(self.deadline_slots(2), |t| self.deadline_end_of(t))
    }

    /// Marks slot `s` done; acknowledges at the end of every period and of the run.
    pub fn done(&self, s: u64) -> Result<()> {
        let completed = s + 1;
        if completed.is_multiple_of(self.suite.slots_per_period()) || completed == self.suite.end_slot {
            self.ack(completed)?;
        }
        Ok(())
    }

    /// Without waiting: whether the clock has reported the end of the run (for nodes that
    /// forward as messages arrive instead of following the slots).
    pub fn run_over(&mut self) -> Result<bool> {
        if stop_requested() {
            return Err(Stopped.into());
        }
        self.drain_ticks()?;
        Ok(self.clock_progress >= self.suite.end_slot)
    }

    /// Takes in every tick that has already arrived, without waiting.
    fn drain_ticks(&mut self) -> Result<()> {
        if let Some(ticks) = self.ticks.as_mut() {
            for t in ticks.drain()? {
                self.tick(&t);
            }
        }
        Ok(())
    }

    /// After the last slot: waits (up to 10 s) until the clock reports that every node
    /// has finished, so that this node's last messages are delivered before it leaves.
    pub async fn finish(&mut self) -> Result<()> {
        let end = self.suite.end_slot;
        let started = Instant::now();
        while self.clock_progress < end && started.elapsed() < Duration::from_secs(10) && !stop_requested() {
            let Some(ticks) = self.ticks.as_mut() else { break };
            if let Some(t) = ticks.next(POLL).await? {
                self.tick(&t);
            }
        }
        Ok(())
    }

    /// Logs to stderr and `/rosout`.
    pub fn log(&self, message: &str) {
        eprintln!("[{}] {message}", self.role.name());
        ros2_client::rosout!(self.node, ros2_client::ros2::LogLevel::Info, "{}", message);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A creation refused for a full channel is made again until the channel has room;
    /// any other error is returned at once.
    #[test]
    fn endpoints_wait_for_room_in_the_event_loop() {
        let mut calls = 0;
        let made = when_not_full(|| {
            calls += 1;
            if calls < 3 {
                Err("create failed, poisoned: Cannot add DataReader. Error: sending on a full channel")
            } else {
                Ok(calls)
            }
        });
        assert_eq!(made, Ok(3));
        let mut calls = 0;
        let refused: Result<(), &str> = when_not_full(|| {
            calls += 1;
            Err("topic kind")
        });
        assert_eq!((refused, calls), (Err("topic kind"), 1));
    }
}
