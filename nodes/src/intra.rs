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
//!   probe, `wncs bag record`) is on its topic. The process's lookout thread looks the
//!   readers up every [`REMOTE_CHECK`] (never on the send path), so a reader that joins
//!   gets the topic's samples from at most that long after its discovery on, as a
//!   Volatile reader would; while one listens, a sample costs its DDS write as well (and
//!   RustDDS also delivers that copy to the process's own readers, which drop it);
//! * alarms (TransientLocal: their history is for late joiners) always go to DDS too. The
//!   other TransientLocal topics, the clock's lockstep ticks and the nodes'
//!   acknowledgements, do not: their DDS history holds only what was written while an
//!   outside reader listened, so a late joiner gets no tick or an old one (the nodes of the
//!   process get every tick from the queues);
//! * a subscription drops the DDS copies of samples written by the process's own writers
//!   of its topic, which the queue has delivered, and takes samples of outside writers (an
//!   rclpy injection command) from DDS as before.
//!
//! A queue keeps what the subscription's QoS history keeps: KeepLast(n) drops the oldest
//! sample when full, as a DDS reader cache does (lockstep's window never fills its 4096).
//! Late joiners of the process itself cannot happen: every node subscribes before it
//! reports ready, and the clock starts the run only when every node has.

use anyhow::{anyhow, Result};
use ros2_client::dds::rustdds::{DomainParticipant, RTPSEntity, GUID};
use ros2_client::dds::Context;
use ros2_client::{Gid, MessageInfo};
use smol::channel::{Receiver, Sender, TrySendError};
use std::any::Any;
use std::collections::{HashMap, HashSet};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock, RwLock};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How often the lookout looks for readers of other participants on the process's
/// topics.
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

    /// Puts `m`, sent at `sent_ns`, into every subscription's queue; returns how many
    /// took it. The queue of a subscription that is gone (only `oldest` still holds it)
    /// is dropped.
    fn hand(&self, m: &M, sent_ns: i64) -> usize {
        let Ok(mut readers) = self.readers.lock() else { return 0 };
        readers.retain(|q| q.tx.receiver_count() > 1);
        for q in readers.iter() {
            let mut sample = (m.clone(), sent_ns);
            // KeepLast: a full queue drops its oldest sample.
            while let Err(TrySendError::Full(back)) = q.tx.try_send(sample) {
                let _ = q.oldest.try_recv();
                sample = back;
            }
        }
        readers.len()
    }
}

/// What the process knows of one topic whatever its message type: its DDS name, the
/// process's DDS writers on it and whether a reader of another participant is on it.
#[derive(Default)]
struct Shared {
    /// The DDS topic name (`rt/...`), once a writer has registered.
    dds_name: OnceLock<String>,
    /// The GUIDs of the process's DDS writers on the topic.
    writers: RwLock<Vec<GUID>>,
    /// Whether a reader of another participant is on the topic (the lookout's last look).
    outside: AtomicBool,
}

/// One topic of the process: its shared facts and its typed queues.
struct Entry {
    shared: Arc<Shared>,
    queues: Arc<dyn Any + Send + Sync>,
}

/// The topics of a process, each with its message type.
#[derive(Default)]
struct Topics(Mutex<HashMap<String, Entry>>);

impl Topics {
    /// The facts and queues of `topic`, carrying `M`: an error if the process uses the
    /// topic with another type.
    fn queues<M: Send + 'static>(&self, topic: &str) -> Result<(Arc<Shared>, Arc<Queues<M>>)> {
        let mut topics = self.0.lock().map_err(|_| anyhow!("intra-process topics: lock poisoned"))?;
        let entry = topics.entry(topic.to_string()).or_insert_with(|| Entry {
            shared: Arc::default(),
            queues: Arc::new(Queues::<M> { topic: topic.to_string(), readers: Mutex::new(Vec::new()) }),
        });
        let queues = entry
            .queues
            .clone()
            .downcast::<Queues<M>>()
            .map_err(|_| anyhow!("{topic}: published or subscribed with two message types in one process"))?;
        Ok((entry.shared.clone(), queues))
    }

    /// Marks each topic as read from outside or not, from the DDS names of the topics
    /// that readers of other participants are on.
    fn mark_outside(&self, read_outside: &HashSet<String>) {
        let Ok(topics) = self.0.lock() else { return };
        for e in topics.values() {
            let outside = e.shared.dds_name.get().is_some_and(|n| read_outside.contains(n));
            e.shared.outside.store(outside, Ordering::Relaxed);
        }
    }
}

/// How many samples the process's writers handed over, and how many of them they also
/// published on DDS for readers outside the process.
#[derive(Debug, Default)]
pub struct Counts {
    handed: AtomicU64,
    published: AtomicU64,
}

impl Counts {
    /// Samples handed to at least one queue of the process.
    pub fn handed(&self) -> u64 {
        self.handed.load(Ordering::Relaxed)
    }

    /// Samples also published on DDS because a reader outside the process was on their
    /// topic (alarms, which always are, not counted).
    pub fn published(&self) -> u64 {
        self.published.load(Ordering::Relaxed)
    }
}

/// The in-memory delivery of one composed process, with its lookout thread (stopped when
/// this is dropped).
pub struct IntraProcess {
    topics: Arc<Topics>,
    counts: Arc<Counts>,
    stop: Arc<AtomicBool>,
    lookout: Option<JoinHandle<()>>,
}

impl IntraProcess {
    /// The delivery between the nodes on `context` (the process's one participant).
    pub fn new(context: &Context) -> Self {
        let topics = Arc::new(Topics::default());
        let stop = Arc::new(AtomicBool::new(false));
        let participant = context.domain_participant();
        let lookout = {
            let (topics, stop) = (topics.clone(), stop.clone());
            std::thread::spawn(move || look_out(&participant, &topics, &stop))
        };
        IntraProcess { topics, counts: Arc::default(), stop, lookout: Some(lookout) }
    }

    /// What the process's writers have handed over and published so far.
    pub fn counts(&self) -> &Counts {
        &self.counts
    }

    /// The end of the DDS writer `writer` on `topic` (a ROS 2 name, `rt<topic>` on DDS),
    /// `always_dds` for topics whose DDS history late joiners need.
    pub fn writer<M: Send + 'static>(&self, topic: &str, writer: Gid, always_dds: bool) -> Result<IntraWriter<M>> {
        let (shared, queues) = self.topics.queues(topic)?;
        shared.dds_name.get_or_init(|| format!("rt{topic}"));
        let poisoned = || anyhow!("{topic}: intra-process topic: lock poisoned");
        shared.writers.write().map_err(|_| poisoned())?.push(GUID::from(writer));
        Ok(IntraWriter { queues, shared, counts: self.counts.clone(), always_dds })
    }

    /// A subscription's end on `topic`, keeping `depth` samples (`None`: all).
    pub fn reader<M: Clone + Send + 'static>(&self, topic: &str, depth: Option<usize>) -> Result<IntraReader<M>> {
        let (shared, queues) = self.topics.queues::<M>(topic)?;
        Ok(IntraReader { queue: queues.subscribe(depth)?, shared })
    }
}

impl Drop for IntraProcess {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.lookout.take() {
            let _ = t.join();
        }
    }
}

/// The lookout: every [`REMOTE_CHECK`] until `stop`, which of the process's topics a
/// reader of another participant is on (the participant's discovered readers, its own
/// among them, told apart by their GUID prefix).
fn look_out(participant: &DomainParticipant, topics: &Topics, stop: &AtomicBool) {
    let own = participant.guid().prefix;
    while !stop.load(Ordering::Relaxed) {
        let read_outside: HashSet<String> = participant
            .discovered_readers()
            .into_iter()
            .filter(|r| r.reader_proxy.remote_reader_guid.prefix != own)
            .map(|r| r.subscription_topic_data.topic_name)
            .collect();
        topics.mark_outside(&read_outside);
        let next = Instant::now() + REMOTE_CHECK;
        while !stop.load(Ordering::Relaxed) && Instant::now() < next {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// A writer's end: hands each sample to the process's subscriptions of its topic and
/// says whether DDS needs it as well.
pub struct IntraWriter<M> {
    queues: Arc<Queues<M>>,
    shared: Arc<Shared>,
    counts: Arc<Counts>,
    always_dds: bool,
}

impl<M: Clone> IntraWriter<M> {
    /// Hands `m` to every subscription of the process; returns it back when DDS needs it
    /// too (a reader of another participant, or a topic that always goes to DDS).
    pub fn hand(&self, m: M) -> Option<M> {
        if self.queues.hand(&m, crate::runtime::wall_clock_ns()) > 0 {
            self.counts.handed.fetch_add(1, Ordering::Relaxed);
        }
        let outside = self.shared.outside.load(Ordering::Relaxed);
        if outside {
            self.counts.published.fetch_add(1, Ordering::Relaxed);
        }
        (self.always_dds || outside).then_some(m)
    }
}

/// A subscription's end: the samples the process's writers handed over.
pub struct IntraReader<M> {
    queue: Receiver<Handed<M>>,
    shared: Arc<Shared>,
}

impl<M> IntraReader<M> {
    /// The next handed-over sample, waiting for it (for ever if none comes).
    pub async fn recv(&self) -> Handed<M> {
        match self.queue.recv().await {
            Ok(h) => h,
            // Not while the process's topics hold the sending end; never ready, not busy.
            Err(_) => std::future::pending().await,
        }
    }

    /// A handed-over sample if one is there, without waiting.
    pub fn try_recv(&self) -> Option<Handed<M>> {
        self.queue.try_recv().ok()
    }

    /// Whether a DDS sample was written by one of the process's own writers of the topic,
    /// so that the queue has already delivered it.
    pub fn is_own(&self, info: &MessageInfo) -> bool {
        let writer = GUID::from(info.publisher_gid());
        self.shared.writers.read().is_ok_and(|w| w.contains(&writer))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_subscription_gets_each_sample_in_order() {
        let topics = Topics::default();
        let (_, q) = topics.queues::<u32>("/a").unwrap();
        let (r1, r2) = (q.subscribe(None).unwrap(), q.subscribe(Some(8)).unwrap());
        for m in 0..5 {
            assert_eq!(topics.queues::<u32>("/a").unwrap().1.hand(&m, 100 + i64::from(m)), 2);
        }
        for r in [r1, r2] {
            let got: Vec<_> = std::iter::from_fn(|| r.try_recv().ok()).collect();
            assert_eq!(got, (0..5).map(|m| (m, 100 + i64::from(m))).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_full_keep_last_queue_drops_its_oldest_sample() {
        let topics = Topics::default();
        let (_, q) = topics.queues::<u32>("/a").unwrap();
        let r = q.subscribe(Some(2)).unwrap();
        for m in 0..5 {
            q.hand(&m, 0);
        }
        let got: Vec<_> = std::iter::from_fn(|| r.try_recv().ok()).map(|(m, _)| m).collect();
        assert_eq!(got, [3, 4]);
    }

    #[test]
    fn a_gone_subscription_takes_nothing() {
        let topics = Topics::default();
        let (_, q) = topics.queues::<u32>("/a").unwrap();
        let kept = q.subscribe(Some(4)).unwrap();
        drop(q.subscribe(Some(4)).unwrap());
        assert_eq!(q.hand(&7, 0), 1);
        assert_eq!(kept.try_recv().unwrap(), (7, 0));
        assert_eq!(q.readers.lock().unwrap().len(), 1);
    }

    #[test]
    fn topics_are_marked_by_their_outside_readers() {
        let topics = Topics::default();
        for (topic, dds) in [("/a", "rt/a"), ("/b", "rt/b")] {
            let (shared, _) = topics.queues::<u32>(topic).unwrap();
            shared.dds_name.set(dds.to_string()).unwrap();
        }
        let (unnamed, _) = topics.queues::<u32>("/c").unwrap();
        topics.mark_outside(&HashSet::from(["rt/b".to_string(), "rt/c".to_string()]));
        let outside = |t: &str| topics.queues::<u32>(t).unwrap().0.outside.load(Ordering::Relaxed);
        assert!(!outside("/a") && outside("/b"));
        // No writer of the process, no DDS name: nothing to publish there.
        assert!(!unnamed.outside.load(Ordering::Relaxed));
        topics.mark_outside(&HashSet::new());
        assert!(!outside("/b"));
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
