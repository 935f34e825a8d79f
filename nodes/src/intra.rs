//! Intra-process delivery between the nodes of one composed process, as rclcpp's
//! `use_intra_process_comms` delivers between components of one container.
//!
//! With `--intra-process` (launch file: `intra_process: true`, which needs `composed`) a
//! message a node publishes on a suite topic goes to the other nodes of the process as a
//! value, through an in-memory queue per subscription, instead of through the DDS
//! participant: no serialisation, no trip through RustDDS's event loop and loopback UDP.
//! The DDS side stays whole, so outside tools see the same suite:
//!
//! * every endpoint is still created on DDS, so the ROS graph (rclpy's `get_node_names`,
//!   `ros2 topic info`) and the start-up's matching see what they see without it;
//! * a writer also publishes on DDS while some reader of another participant (an rclpy
//!   probe, `wncs bag record`) is on its topic, looked up at most every
//!   [`REMOTE_CHECK`]; a reader that joins sees the topic's samples from then on, as a
//!   Volatile reader would;
//! * alarms (TransientLocal, the history a late joiner asks for) always go to DDS too;
//! * a subscription drops the DDS copies of samples its own participant wrote, which it
//!   already had from the queue, and takes samples of outside writers (an rclpy injection
//!   command) from DDS as before.
//!
//! A queue keeps what the subscription's QoS history keeps: KeepLast(n) drops the oldest
//! sample when full, as a DDS reader cache does (lockstep's window never fills its 4096).
//! Late joiners of the process itself cannot happen: every node subscribes before it
//! reports ready, and the clock starts the run only when every node has.

use anyhow::{anyhow, Result};
use ros2_client::dds::rustdds::{RTPSEntity, TopicDescription, GUID};
use ros2_client::{Context, MessageInfo};
use smol::channel::{Receiver, Sender, TrySendError};
use std::any::Any;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// How often a writer looks for readers of other participants on its topic.
pub const REMOTE_CHECK: Duration = Duration::from_millis(100);

/// A sample handed over in memory, with its send time (wall-clock ns since the epoch, as
/// a DDS source timestamp).
pub type Handed<M> = (M, i64);

/// One subscription's queue, as its writers see it.
struct Queue<M> {
    /// Where samples go in.
    tx: Sender<Handed<M>>,
    /// Where a full KeepLast queue drops its oldest sample.
    oldest: Receiver<Handed<M>>,
}

/// The queues of one topic: one per subscription of the process.
struct Queues<M> {
    topic: String,
    readers: Mutex<Vec<Queue<M>>>,
}

impl<M: Clone> Queues<M> {
    /// A new subscription's queue, keeping `depth` samples (`None`: all).
    fn subscribe(&self, depth: Option<usize>) -> Result<Receiver<Handed<M>>> {
        let (tx, rx) = match depth {
            Some(n) => smol::channel::bounded(n.max(1)),
            None => smol::channel::unbounded(),
        };
        let mut readers =
            self.readers.lock().map_err(|_| anyhow!("{}: intra-process queues: lock poisoned", self.topic))?;
        readers.push(Queue { tx, oldest: rx.clone() });
        Ok(rx)
    }

    /// Puts `m`, sent at `sent_ns`, into every subscription's queue.
    fn hand(&self, m: &M, sent_ns: i64) {
        let Ok(readers) = self.readers.lock() else { return };
        for q in readers.iter() {
            let mut sample = (m.clone(), sent_ns);
            // KeepLast: a full queue drops its oldest sample; a closed one (its node has
            // ended) takes nothing.
            while let Err(TrySendError::Full(back)) = q.tx.try_send(sample) {
                let _ = q.oldest.try_recv();
                sample = back;
            }
        }
    }
}

/// The topics of a process, each with its message type.
#[derive(Default)]
struct Topics(Mutex<HashMap<String, Arc<dyn Any + Send + Sync>>>);

impl Topics {
    /// The queues of `topic`, carrying `M`: an error if the process uses the topic with
    /// another type.
    fn queues<M: Send + 'static>(&self, topic: &str) -> Result<Arc<Queues<M>>> {
        let mut topics = self.0.lock().map_err(|_| anyhow!("intra-process topics: lock poisoned"))?;
        let entry = topics
            .entry(topic.to_string())
            .or_insert_with(|| {
                Arc::new(Queues::<M> { topic: topic.to_string(), readers: Mutex::new(Vec::new()) })
                    as Arc<dyn Any + Send + Sync>
            })
            .clone();
        entry
            .downcast::<Queues<M>>()
            .map_err(|_| anyhow!("{topic}: published or subscribed with two message types in one process"))
    }
}

/// The in-memory delivery of one composed process.
pub struct IntraProcess {
    context: Context,
    participant: GUID,
    started: Instant,
    topics: Topics,
}

impl IntraProcess {
    /// The delivery between the nodes on `context` (the process's one participant).
    pub fn new(context: &Context) -> Self {
        IntraProcess {
            context: context.clone(),
            participant: context.domain_participant().guid(),
            started: Instant::now(),
            topics: Topics::default(),
        }
    }

    /// A writer's end on `topic`, `always_dds` for topics whose DDS history late joiners
    /// need.
    pub fn writer<M: Send + 'static>(
        &self,
        topic: &str,
        dds: &ros2_client::dds::rustdds::Topic,
        always_dds: bool,
    ) -> Result<IntraWriter<M>> {
        Ok(IntraWriter {
            queues: self.topics.queues(topic)?,
            dds_topic: dds.name(),
            context: self.context.clone(),
            participant: self.participant,
            started: self.started,
            always_dds,
            checked_at_ns: AtomicU64::new(u64::MAX),
            remote: AtomicBool::new(false),
        })
    }

    /// A subscription's end on `topic`, keeping `depth` samples (`None`: all).
    pub fn reader<M: Clone + Send + 'static>(&self, topic: &str, depth: Option<usize>) -> Result<IntraReader<M>> {
        Ok(IntraReader { queue: self.topics.queues::<M>(topic)?.subscribe(depth)?, participant: self.participant })
    }
}

/// A writer's end: hands each sample to the process's subscriptions of its topic and
/// says whether DDS needs it as well.
pub struct IntraWriter<M> {
    queues: Arc<Queues<M>>,
    dds_topic: String,
    context: Context,
    participant: GUID,
    started: Instant,
    always_dds: bool,
    /// When readers of other participants were last looked up (ns since `started`;
    /// `u64::MAX`: never).
    checked_at_ns: AtomicU64,
    remote: AtomicBool,
}

impl<M: Clone> IntraWriter<M> {
    /// Hands `m` to every subscription of the process; returns it back when DDS needs it
    /// too (a reader of another participant, or a topic that always goes to DDS).
    pub fn hand(&self, m: M) -> Option<M> {
        let sent_ns = SystemTime::now().duration_since(UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64);
        self.queues.hand(&m, sent_ns);
        (self.always_dds || self.remote_readers()).then_some(m)
    }

    /// Whether a reader of another participant is on the topic, looked up at most every
    /// [`REMOTE_CHECK`].
    fn remote_readers(&self) -> bool {
        let now = self.started.elapsed().as_nanos() as u64;
        let last = self.checked_at_ns.load(Ordering::Relaxed);
        if last == u64::MAX || now.saturating_sub(last) >= REMOTE_CHECK.as_nanos() as u64 {
            let remote = self.context.domain_participant().discovered_readers().iter().any(|r| {
                r.subscription_topic_data.topic_name == self.dds_topic
                    && r.reader_proxy.remote_reader_guid.prefix != self.participant.prefix
            });
            self.remote.store(remote, Ordering::Relaxed);
            self.checked_at_ns.store(now, Ordering::Relaxed);
        }
        self.remote.load(Ordering::Relaxed)
    }
}

/// A subscription's end: the samples the process's writers handed over.
pub struct IntraReader<M> {
    queue: Receiver<Handed<M>>,
    participant: GUID,
}

impl<M> IntraReader<M> {
    /// The next handed-over sample, waiting for it (never, if every writer has gone).
    pub async fn recv(&self) -> Option<Handed<M>> {
        self.queue.recv().await.ok()
    }

    /// A handed-over sample if one is there, without waiting.
    pub fn try_recv(&self) -> Option<Handed<M>> {
        self.queue.try_recv().ok()
    }

    /// Whether a DDS sample was written by this process's participant, so that the
    /// queue has already delivered it.
    pub fn is_own(&self, info: &MessageInfo) -> bool {
        GUID::from(info.publisher_gid()).prefix == self.participant.prefix
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_subscription_gets_each_sample_in_order() {
        let topics = Topics::default();
        let q = topics.queues::<u32>("/a").unwrap();
        let (r1, r2) = (q.subscribe(None).unwrap(), q.subscribe(Some(8)).unwrap());
        for m in 0..5 {
            topics.queues::<u32>("/a").unwrap().hand(&m, 100 + i64::from(m));
        }
        for r in [r1, r2] {
            let got: Vec<_> = std::iter::from_fn(|| r.try_recv().ok()).collect();
            assert_eq!(got, (0..5).map(|m| (m, 100 + i64::from(m))).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_full_keep_last_queue_drops_its_oldest_sample() {
        let topics = Topics::default();
        let q = topics.queues::<u32>("/a").unwrap();
        let r = q.subscribe(Some(2)).unwrap();
        for m in 0..5 {
            q.hand(&m, 0);
        }
        let got: Vec<_> = std::iter::from_fn(|| r.try_recv().ok()).map(|(m, _)| m).collect();
        assert_eq!(got, [3, 4]);
    }

    #[test]
    fn a_topic_keeps_its_message_type() {
        let topics = Topics::default();
        topics.queues::<u32>("/a").unwrap();
        let e = topics.queues::<String>("/a").err().unwrap().to_string();
        assert!(e.contains("/a") && e.contains("two message types"), "{e}");
        assert!(topics.queues::<String>("/b").is_ok());
    }
}
