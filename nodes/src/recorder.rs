//! `recorder`: records the topics of a suite into a rosbag2 bag ([`wncs_bag::Writer`]:
//! MCAP + `metadata.yaml`), like `ros2 bag record`.
//!
//! The recorder is a passive participant: it subscribes with the suite's QoS for each topic
//! (so it matches reliable and best-effort writers alike, and gets TransientLocal history)
//! and takes no part in the lockstep slot discipline; start the suite with a start delay
//! (`--start-delay`) so that the recorder has matched every writer before the first slot.
//! The topics are those of the suite of a launch file (DESIGN.md section 4), selected by
//! regular expressions; each message is stored as CDR (encapsulation `00 01 00 00`, little
//! endian) with its receive time as log time and its source timestamp as publish time,
//! the `.msg` schema with its dependencies, the type hash (RIHS01) and the offered QoS.
//!
//! Durability: the bag is flushed every [`FLUSH_EVERY`], so a recorder killed with SIGKILL
//! loses less than the last 100 ms (`wncs bag recover` salvages the rest; measured in
//! tests/python/test_bag.py); SIGINT/SIGTERM close it cleanly.

use crate::middleware::{self, Node, Subscription};
use crate::qos;
use crate::suite::{topic, Suite};
use crate::Error;
use anyhow::{anyhow, Context as _, Result};
use ros2_client::qos::History;
use ros2_client::ros2::LogLevel;
use ros2_client::NodeOptions;
use std::time::{Duration, Instant};
use wncs_bag::{ChannelId, QosProfile as BagQos, Reliability, TopicSpec, Writer, WriterOptions};
use wncs_msgs::{msg, RosMessage};

/// How often the recorder hands what it has to the OS: half the 100 ms a killed recorder
/// may lose, the other half for a drain of a busy loop.
pub const FLUSH_EVERY: Duration = Duration::from_millis(50);

/// What to record.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Topics whose name matches any of these (all topics if empty).
    pub topics: Vec<regex::Regex>,
    /// Split into a new file at this size (bytes).
    pub max_bag_size: Option<u64>,
    /// Stop after this long (wall clock); `None`: until SIGINT/SIGTERM.
    pub duration: Option<Duration>,
}

/// One recorded topic: its subscription and its channel in the bag.
trait Recording {
    /// Writes every message received so far; returns how many.
    fn drain(&mut self, bag: &mut Writer) -> Result<u64>;
}

struct Typed<M: RosMessage> {
    topic: String,
    subscription: Subscription<M>,
    channel: ChannelId,
}

impl<M: RosMessage> Recording for Typed<M> {
    fn drain(&mut self, bag: &mut Writer) -> Result<u64> {
        let mut n = 0;
        while let Some((m, info)) = self.subscription.take().map_err(|e| anyhow!("reading {}: {e:?}", self.topic))? {
            let log_time = u64::try_from(crate::runtime::wall_clock_ns()).unwrap_or(0);
            let publish_time =
                info.source_timestamp().map_or(log_time, |t| (t.to_nanos()).try_into().unwrap_or(log_time));
            bag.write(self.channel, log_time, publish_time, &crate::cdr::encode(&self.topic, &m)?)?;
            n += 1;
        }
        Ok(n)
    }
}

/// The topics of `suite` (every topic a node reads, and those only outside tools read), in
/// name order.
pub fn catalogue(suite: &Suite) -> Vec<String> {
    let mut topics: Vec<String> = suite.roles().iter().flat_map(|&r| suite.subscriptions(r)).collect();
    topics.extend(
        [topic::ALARM, topic::DIAGNOSTICS, topic::CLOCK, topic::SLOT, topic::INJECTION_EVENTS].map(String::from),
    );
    topics.sort();
    topics.dedup();
    topics
}

/// The offered QoS of `class` as rosbag2 writes it in the bag.
fn bag_qos(reliable: bool, depth: u64) -> String {
    let rel = if reliable { Reliability::Reliable } else { Reliability::BestEffort };
    wncs_bag::render_qos_profiles(&[BagQos::keep_last(depth, rel)])
}

struct Recorder<'a> {
    node: &'a mut Node,
    suite: &'a Suite,
    bag: Writer,
    recordings: Vec<Box<dyn Recording>>,
}

impl Recorder<'_> {
    fn add<M: RosMessage>(&mut self, name: &str) -> Result<()> {
        let q = qos::qos(self.suite.class(name), self.suite.mode, self.suite.t_period());
        // The reader keeps what it receives until the recorder takes it, whatever history
        // the writers keep (realtime samples and ticks are KeepLast(1)).
        let deep = qos::reader(q.clone()).history(History::KeepLast { depth: qos::LOCKSTEP_DEPTH });
        let subscription = crate::runtime::when_not_full(|| self.node.create_subscription::<M>(name, &deep))
            .with_context(|| format!("recorder: subscription {name}"))?;
        let reliable = matches!(q.reliability, ros2_client::qos::Reliability::Reliable { .. });
        let type_name = M::ros_type_name();
        let spec = TopicSpec {
            name: name.to_string(),
            schema: wncs_msgs::ros2msg_schema(&type_name).unwrap_or_else(|| M::DEFINITION.to_string()),
            type_name,
            type_hash: M::TYPE_HASH.to_string(),
            offered_qos_profiles: bag_qos(reliable, qos::LOCKSTEP_DEPTH as u64),
        };
        let channel = self.bag.add_topic(&spec)?;
        self.recordings.push(Box::new(Typed { topic: name.to_string(), subscription, channel }));
        Ok(())
    }

    /// Subscribes `name` with the type the suite's contract gives it.
    fn add_by_name(&mut self, name: &str) -> Result<()> {
        let base = name.strip_suffix("_raw").unwrap_or(name);
        match base {
            topic::ALARM => self.add::<msg::FaultAlarm>(name),
            topic::DIAGNOSTICS => self.add::<wncs_msgs::diagnostic_msgs::msg::DiagnosticArray>(name),
            topic::CLOCK => self.add::<wncs_msgs::rosgraph_msgs::msg::Clock>(name),
            topic::SLOT => self.add::<msg::SlotTick>(name),
            topic::ACK => self.add::<msg::SlotAck>(name),
            topic::INJECTION_COMMAND | topic::INJECTION_EVENTS => self.add::<msg::FaultInjection>(name),
            t if t.starts_with("/fe/") => self.add::<msg::FaultEstimate>(name),
            t if t.ends_with("/state") => self.add::<msg::StateEstimate>(name),
            t if t.ends_with("/command") => self.add::<msg::Command>(name),
            _ => self.add::<msg::Measurement>(name),
        }
    }
}

/// Records `suite`'s topics selected by `options` into a new bag at `out` until the
/// duration is over or SIGINT/SIGTERM ([`crate::runtime::stop_requested`]); returns the
/// bag's summary.
///
/// # Errors
/// [`Error::Input`]: the bag directory exists or cannot be created (`--out`), no topic of
/// the suite matches the selection (`--topic`). [`Error::Internal`]: DDS errors, writing.
pub fn record(suite: &Suite, out: &std::path::Path, options: &RecordOptions) -> Result<wncs_bag::BagInfo, Error> {
    // The selection first: a bad one leaves neither a bag directory nor a participant behind.
    let selected: Vec<String> = catalogue(suite)
        .into_iter()
        .filter(|t| options.topics.is_empty() || options.topics.iter().any(|r| r.is_match(t)))
        .collect();
    if selected.is_empty() {
        return Err(Error::flag("--topic", "no topic of the suite matches the selection"));
    }
    let context = middleware::context(suite.middleware, suite.security.as_ref(), crate::security::RECORDER)?;
    let mut node =
        context.new_node("recorder", NodeOptions::new().enable_rosout(true)).context("creating the recorder node")?;
    let bag = Writer::create(out, WriterOptions::default().max_bag_size(options.max_bag_size))
        .map_err(|e| Error::flag("--out", e))?;
    let mut rec = Recorder { node: &mut node, suite, bag, recordings: Vec::new() };
    for t in &selected {
        rec.add_by_name(t)?;
    }
    let say = |node: &Node, m: &str| crate::log::emit(node, "recorder", &suite.log_levels, LogLevel::Info, m);
    say(rec.node, &format!("recording {} topics into {}", selected.len(), out.display()));
    let started = Instant::now();
    let mut last_flush = Instant::now();
    let mut total = 0;
    loop {
        for r in &mut rec.recordings {
            total += r.drain(&mut rec.bag)?;
        }
        if last_flush.elapsed() >= FLUSH_EVERY {
            rec.bag.flush().map_err(anyhow::Error::from)?;
            last_flush = Instant::now();
        }
        let over = options.duration.is_some_and(|d| started.elapsed() >= d);
        if over || crate::runtime::stop_requested() {
            break;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let info = rec.bag.finish().map_err(anyhow::Error::from)?;
    say(rec.node, &format!("{total} messages in {}", out.display()));
    Ok(info)
}
