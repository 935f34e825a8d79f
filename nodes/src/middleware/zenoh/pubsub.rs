//! Publishers and subscriptions on a Zenoh session as rmw_zenoh makes them (rmw_zenoh
//! `docs/design.md`, "Publishers", "Subscriptions", "Quality of Service").
//!
//! * A sample is the message's CDR ([`crate::cdr`]) `put` on the topic's key
//!   ([`liveliness::topic_key`]) with the message type's own REP-2011 hash
//!   (`RosMessage::TYPE_HASH`), so a subscriber of rmw_zenoh, which names the hash in its
//!   key, receives it. It carries rmw_zenoh's attachment: the sequence number, the source
//!   time (ns) and the writer id ([`liveliness::gid`]), 33 bytes in zenoh-ext's
//!   serialization.
//! * QoS: a Reliable publisher blocks when a link's queue is full, a BestEffort one drops
//!   (rmw_zenoh blocks only for Reliable KeepAll; a lockstep run must lose no sample, and its
//!   topics are Reliable KeepLast). TransientLocal is zenoh-ext's advanced publisher with a
//!   cache of the history's depth, found by the advanced subscriber's history query, as in
//!   rmw_zenoh.
//! * A subscription keeps what arrives in a queue of the history's depth that drops the
//!   oldest sample when full (KeepLast), or grows (KeepAll). Zenoh delivers on its own
//!   threads, and to a subscription of the publisher's own session on the publisher's
//!   thread, so a full queue must never wait for its reader: a reader of the same thread
//!   would then never come.

use super::liveliness::{self, Kind, Owner};
use crate::cdr;
use crate::runtime::wall_clock_ns;
use ros2_client::qos::{Durability, History, Reliability};
use ros2_client::{Gid, MessageInfo, QosProfile, ROSTime, ReadError, ReadResult, WriteError, WriteResult};
use std::collections::VecDeque;
use std::future::poll_fn;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicI64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::task::{Poll, Waker};
use wncs_msgs::RosMessage;
use zenoh::handlers::Callback;
use zenoh::liveliness::LivelinessToken;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};
use zenoh_ext::{
    AdvancedPublisher, AdvancedPublisherBuilderExt, AdvancedSubscriber, AdvancedSubscriberBuilderExt, CacheConfig,
    HistoryConfig, ZDeserializer, ZSerializer,
};

/// The number of samples a history keeps: its depth for KeepLast, `None` (no bound) for
/// KeepAll.
fn depth(history: History) -> Option<usize> {
    match history {
        History::KeepLast { depth } => Some(depth.max(1)),
        History::KeepAll => None,
    }
}

/// rmw_zenoh's attachment: sequence number, source time (ns since the epoch), writer id.
/// A service call's carries the client's, and its reply echoes them ([`super::service`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Attachment {
    pub(super) sequence: i64,
    pub(super) source_ns: i64,
    pub(super) gid: [u8; 16],
}

impl Attachment {
    pub(super) fn to_bytes(self) -> zenoh::bytes::ZBytes {
        let mut s = ZSerializer::new();
        s.serialize(self.sequence);
        s.serialize(self.source_ns);
        s.serialize(self.gid);
        s.finish()
    }

    /// The attachment in `bytes`, if they are a well-formed one.
    pub(super) fn from_bytes(bytes: &zenoh::bytes::ZBytes) -> Option<Self> {
        let mut d = ZDeserializer::new(bytes);
        Some(Attachment {
            sequence: d.deserialize().ok()?,
            source_ns: d.deserialize().ok()?,
            gid: d.deserialize().ok()?,
        })
    }
}

/// An entity's liveliness token on `session`, declared now.
pub(super) fn declare_token(session: &Session, token: &str) -> anyhow::Result<LivelinessToken> {
    session.liveliness().declare_token(token).wait().map_err(|e| anyhow::anyhow!("declaring {token}: {e}"))
}

/// A publisher of `M` on a Zenoh session.
pub struct Publisher<M> {
    publisher: AdvancedPublisher<'static>,
    gid: [u8; 16],
    sequence: AtomicI64,
    _token: LivelinessToken,
    topic: String,
    message: PhantomData<fn(M)>,
}

impl<M: RosMessage> Publisher<M> {
    /// A publisher on `topic` with `qos`, entity `entity_id` of `owner`, on `session`.
    ///
    /// # Errors
    /// The session refuses the publisher or its token.
    pub fn new(
        session: &Session,
        owner: &Owner,
        entity_id: u64,
        topic: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Self> {
        let dds_type = M::dds_type_name();
        let key = liveliness::topic_key(owner.domain, topic, &dds_type, M::TYPE_HASH);
        let token = liveliness::entity_token(owner, entity_id, Kind::Publisher, topic, &dds_type, M::TYPE_HASH, qos);
        let (reliability, congestion) = match qos.reliability {
            Reliability::Reliable { .. } => (zenoh::qos::Reliability::Reliable, CongestionControl::Block),
            Reliability::BestEffort => (zenoh::qos::Reliability::BestEffort, CongestionControl::Drop),
        };
        let builder = session.declare_publisher(key).reliability(reliability).congestion_control(congestion);
        let builder = match qos.durability {
            Durability::Volatile => builder.advanced(),
            Durability::TransientLocal => builder
                .cache(CacheConfig::default().max_samples(depth(qos.history).unwrap_or(usize::MAX)))
                .publisher_detection(),
        };
        let publisher = builder.wait().map_err(|e| anyhow::anyhow!("publisher of {topic}: {e}"))?;
        Ok(Publisher {
            publisher,
            gid: liveliness::gid(&token),
            sequence: AtomicI64::new(0),
            _token: declare_token(session, &token)?,
            topic: topic.to_owned(),
            message: PhantomData,
        })
    }

    /// Puts `m` (the first sequence number is 1, as rmw_zenoh's).
    pub fn publish(&self, m: M) -> WriteResult<(), M> {
        let payload = match cdr::encode(&self.topic, &m) {
            Ok(p) => p,
            Err(e) => return Err(WriteError::Serialization { reason: e.to_string(), data: m }),
        };
        let sequence = self.sequence.fetch_add(1, Ordering::Relaxed) + 1;
        let attachment = Attachment { sequence, source_ns: wall_clock_ns(), gid: self.gid };
        self.publisher
            .put(payload)
            .attachment(attachment.to_bytes())
            .wait()
            .map_err(|e| WriteError::Middleware { reason: format!("{}: {e}", self.topic), data: m })
    }

    /// The writer id, as its samples' attachments carry it.
    pub fn gid(&self) -> Gid {
        Gid::from(self.gid)
    }
}

/// A sample as it arrived: the payload, the attachment if any, the arrival time.
struct Arrived {
    payload: Vec<u8>,
    attachment: Option<Attachment>,
    received_ns: i64,
}

/// What a subscription has received and not yet taken, and the task waiting for more.
struct Queue {
    samples: VecDeque<Arrived>,
    depth: Option<usize>,
    waiting: Option<Waker>,
}

/// A subscription of `M` on a Zenoh session.
pub struct Subscription<M> {
    queue: Arc<Mutex<Queue>>,
    _subscriber: AdvancedSubscriber<()>,
    _token: LivelinessToken,
    topic: String,
    message: PhantomData<fn() -> M>,
}

impl<M: RosMessage> Subscription<M> {
    /// A subscription of `topic` with `qos`, entity `entity_id` of `owner`, on `session`.
    ///
    /// # Errors
    /// The session refuses the subscriber or its token.
    pub fn new(
        session: &Session,
        owner: &Owner,
        entity_id: u64,
        topic: &str,
        qos: &QosProfile,
    ) -> anyhow::Result<Self> {
        let dds_type = M::dds_type_name();
        let key = liveliness::topic_key(owner.domain, topic, &dds_type, M::TYPE_HASH);
        let token = liveliness::entity_token(owner, entity_id, Kind::Subscription, topic, &dds_type, M::TYPE_HASH, qos);
        let queue = Arc::new(Mutex::new(Queue { samples: VecDeque::new(), depth: depth(qos.history), waiting: None }));
        let arrivals = Arc::clone(&queue);
        let callback = Callback::from(move |sample: Sample| {
            let arrived = Arrived {
                payload: sample.payload().to_bytes().into_owned(),
                attachment: sample.attachment().and_then(Attachment::from_bytes),
                received_ns: wall_clock_ns(),
            };
            let waiting = {
                let mut q = arrivals.lock().unwrap_or_else(PoisonError::into_inner);
                if q.depth.is_some_and(|d| q.samples.len() >= d) {
                    q.samples.pop_front();
                }
                q.samples.push_back(arrived);
                q.waiting.take()
            };
            if let Some(w) = waiting {
                w.wake();
            }
        });
        let builder = session.declare_subscriber(key).with(callback);
        let builder = match qos.durability {
            Durability::Volatile => builder.advanced(),
            Durability::TransientLocal => builder.history(
                HistoryConfig::default().detect_late_publishers().max_samples(depth(qos.history).unwrap_or(usize::MAX)),
            ),
        };
        let subscriber = builder.wait().map_err(|e| anyhow::anyhow!("subscription of {topic}: {e}"))?;
        Ok(Subscription {
            queue,
            _subscriber: subscriber,
            _token: declare_token(session, &token)?,
            topic: topic.to_owned(),
            message: PhantomData,
        })
    }

    /// `arrived` decoded, with its writer, sequence number and times.
    fn decode(&self, arrived: Arrived) -> ReadResult<(M, MessageInfo)> {
        let m = cdr::decode::<M>(&self.topic, &arrived.payload)
            .map_err(|e| ReadError::Deserialization { reason: format!("{e:#}") })?;
        let a = arrived.attachment;
        let info = MessageInfo::new(
            Some(ROSTime::from_nanos(arrived.received_ns)),
            a.map(|a| ROSTime::from_nanos(a.source_ns)),
            a.map_or(0, |a| a.sequence),
            a.map_or(Gid::ZERO, |a| Gid::from(a.gid)),
            None,
        );
        Ok((m, info))
    }

    /// The oldest sample kept, without waiting.
    pub fn take(&self) -> ReadResult<Option<(M, MessageInfo)>> {
        let next = self.queue.lock().unwrap_or_else(PoisonError::into_inner).samples.pop_front();
        next.map(|a| self.decode(a)).transpose()
    }

    /// The oldest sample kept, when there is one (one task at a time waits on a
    /// subscription).
    pub async fn async_take(&self) -> ReadResult<(M, MessageInfo)> {
        let arrived = poll_fn(|cx| {
            let mut q = self.queue.lock().unwrap_or_else(PoisonError::into_inner);
            match q.samples.pop_front() {
                Some(a) => Poll::Ready(a),
                None => {
                    q.waiting = Some(cx.waker().clone());
                    Poll::Pending
                }
            }
        })
        .await;
        self.decode(arrived)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_attachment_is_rmw_zenohs_33_bytes() {
        let a = Attachment { sequence: 5, source_ns: 1_700_000_000_000_000_000, gid: [7; 16] };
        let bytes = a.to_bytes().to_bytes().into_owned();
        let mut expected = 5i64.to_le_bytes().to_vec();
        expected.extend(1_700_000_000_000_000_000i64.to_le_bytes());
        expected.push(16);
        expected.extend([7; 16]);
        assert_eq!(bytes, expected);
    }

    #[test]
    fn a_keep_last_history_keeps_its_depth_and_keep_all_everything() {
        assert_eq!(depth(History::KeepLast { depth: 4 }), Some(4));
        assert_eq!(depth(History::KeepLast { depth: 0 }), Some(1));
        assert_eq!(depth(History::KeepAll), None);
    }
}
