//! Typed endpoints on the suite's topics: [`Out`] publishes, [`In`] reads by slot (DESIGN.md
//! section 3; the slot watchdog's wait for a sample, which enforces the deadline RustDDS
//! does not, section 4, is [`In::at`] with a deadline), and [`Endpoint`] says whether each
//! has matched the peers the suite expects.

use super::members::Members;
use super::stop::{stop_requested, Stopped, POLL};
use crate::intra::{IntraReader, IntraWriter};
use crate::middleware::{Node, Publisher, Subscription};
use anyhow::{anyhow, Result};
use ros2_client::Gid;
use serde::Serialize;
use smol::Timer;
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::{Duration, Instant};
use wncs_msgs::msg::{Command, FaultEstimate, Measurement, SlotAck, SlotTick, StateEstimate};
use wncs_msgs::RosMessage;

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

/// The run's roster comes before its first slot.
impl Slotted for wncs_msgs::msg::RunMembers {
    fn belongs_to(&self) -> u64 {
        0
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
    /// The same topic on the node's unsecured participant, for the unauthenticated
    /// readers of a monitoring topic in a secured suite ([`crate::security::mirrored`]).
    mirror: Option<Publisher<M>>,
}

impl<M: Serialize> Out<M> {
    /// A publisher on `topic` that the suite gives `readers` readers.
    pub(super) fn new(publisher: Publisher<M>, topic: String, readers: usize, intra: Option<IntraWriter<M>>) -> Self {
        Out { publisher, topic, readers, intra, mirror: None }
    }

    /// Also publishes every message on `mirror`.
    pub(super) fn mirrored_on(self, mirror: Option<Publisher<M>>) -> Self {
        Out { mirror, ..self }
    }
}

impl<M: RosMessage> Out<M> {
    /// Publishes `m`: on DDS, or with intra-process delivery to the process's
    /// subscriptions and on DDS only when an outside reader needs it.
    pub fn send(&self, m: M) -> Result<()> {
        if let Some(mirror) = &self.mirror {
            self.publish_held(mirror, m.clone())?;
        }
        let m = match &self.intra {
            Some(w) => match w.hand(m) {
                Some(m) => m,
                None => return Ok(()),
            },
            None => m,
        };
        self.publish_held(&self.publisher, m)
    }

    /// Publishes `m` on `publisher`, waiting for a slow Reliable reader
    /// ([`Publisher::publish_held`]): it slows the run but never loses a sample.
    fn publish_held(&self, publisher: &Publisher<M>, m: M) -> Result<()> {
        publisher.publish_held(m).map_err(|e| anyhow!("publishing on {}: {e:?}", self.topic))
    }
}

/// Wall-clock nanoseconds since the epoch (0 before it), the time base of [`Stamp`] and of
/// the middleware's source and arrival times.
pub(crate) fn wall_clock_ns() -> i64 {
    let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    i64::try_from(since.as_nanos()).unwrap_or(i64::MAX)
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
    /// The run's members, whose writers alone are admitted (none: a topic open to outside
    /// writers, or one whose messages are checked by their run id).
    members: Option<Arc<Members>>,
    pending: BTreeMap<u64, M>,
    stamps: BTreeMap<u64, Stamp>,
    /// Messages [`In::at`] gave up on at their deadline (the slot watchdog's count).
    pub misses: u64,
}

impl<M> In<M> {
    /// A subscription on `topic` that the suite gives `writers` writers, admitting only the
    /// writers of `members` if given, nothing buffered.
    pub(super) fn new(
        subscription: Subscription<M>,
        intra: Option<IntraReader<M>>,
        topic: String,
        writers: usize,
        members: Option<Arc<Members>>,
    ) -> Self {
        In {
            subscription,
            intra,
            topic,
            writers,
            members,
            pending: BTreeMap::new(),
            stamps: BTreeMap::new(),
            misses: 0,
        }
    }
}

impl<M: RosMessage + Slotted> In<M> {
    /// The next message as it arrives, or `None` after `timeout`.
    pub async fn next(&mut self, timeout: Duration) -> Result<Option<M>> {
        if let Some((_, m)) = self.pending.pop_first() {
            return Ok(Some(m));
        }
        Ok(self.receive(timeout).await?.map(|(m, _)| m))
    }

    /// The next message as it arrives with its writer (`None`: handed over in the
    /// process), or `None` after `timeout`; for a reader that buffers nothing by slot (the
    /// clock's acknowledgements).
    pub async fn next_from(&mut self, timeout: Duration) -> Result<Option<(M, Option<Gid>)>> {
        self.receive(timeout).await
    }

    async fn receive(&mut self, timeout: Duration) -> Result<Option<(M, Option<Gid>)>> {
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
                    return Ok(Some((m, None)));
                }
                Got::Dds(Ok((m, info))) => {
                    if let Some(m) = self.accept_dds(m, &info) {
                        return Ok(Some((m, Some(info.publisher_gid()))));
                    }
                }
                Got::Dds(Err(e)) => return Err(anyhow!("reading {}: {e:?}", self.topic)),
                Got::Nothing => return Ok(None),
            }
        }
    }

    /// A sample taken from DDS, recorded; `None` for the DDS copy of a sample the
    /// intra-process queue has delivered, and for one by a writer not of the run (counted
    /// by [`Members::admits`]).
    fn accept_dds(&mut self, m: M, info: &ros2_client::MessageInfo) -> Option<M> {
        if self.intra.as_ref().is_some_and(|r| r.is_own(info)) {
            return None;
        }
        if self.members.as_ref().is_some_and(|v| !v.admits(&self.topic, info.publisher_gid())) {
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
            if let Some((m, _)) = self.receive(wait).await? {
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

/// `create()` of an endpoint, again while a DDS one fails with "sending on a full channel":
/// its participant's event loop takes new endpoints through a bounded channel, which a
/// composed suite of a hundred nodes creating its endpoints at once can fill
/// (docs/nodes-notes.md). The failed endpoint is dropped, which removes it from discovery
/// again. Up to 2 s in 10 ms steps, at start-up only.
pub(crate) fn when_not_full<T, E: std::fmt::Display>(mut create: impl FnMut() -> Result<T, E>) -> Result<T, E> {
    for _ in 0..200 {
        match create() {
            Err(e) if e.to_string().contains("full channel") => std::thread::sleep(Duration::from_millis(10)),
            done => return done,
        }
    }
    create()
}

impl<M: RosMessage + Send + Sync> Endpoint for Out<M> {
    fn matching(&self, node: &Node) -> (&str, usize, usize) {
        (&self.topic, self.publisher.readers_found(node, &self.topic), self.readers)
    }
}

impl<M: RosMessage + Send + Sync> Endpoint for In<M> {
    fn matching(&self, node: &Node) -> (&str, usize, usize) {
        (&self.topic, self.subscription.writers_found(node, &self.topic), self.writers)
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
