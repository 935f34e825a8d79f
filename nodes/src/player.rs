//! `player`: publishes the messages of a bag on DDS (`wncs bag play`), like `ros2 bag play`.
//!
//! Messages go out in log-time order, paced by their log times divided by the rate factor;
//! with `clock` the player also publishes `/clock` (rosgraph_msgs/Clock) with the bag's
//! time, for `use_sim_time` tools. Topics are selected by regular expressions and renamed
//! by `from:=to` remappings. Every type of `wncs_msgs` and the standard types the suite uses
//! can be played (the payload is decoded and published typed); a topic of another type is
//! skipped with a warning. Publishers are Reliable, volatile, with a deep history.

use crate::middleware::{self, Middleware, Node, Publisher};
use crate::qos::{self, TopicClass};
use crate::Error;
use crate::Mode;
use anyhow::{anyhow, Context as _, Result};
use ros2_client::ros2::LogLevel;
use ros2_client::NodeOptions;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use wncs::params::InputError;
use wncs_bag::Reader;
use wncs_msgs::builtin_interfaces::msg::Time;
use wncs_msgs::{diagnostic_msgs, msg, rosgraph_msgs, RosMessage};

/// How to play.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Topics whose name matches any of these (all if empty).
    pub topics: Vec<regex::Regex>,
    /// `(from, to)`: publish the bag's topic `from` as `to`.
    pub remap: Vec<(String, String)>,
    /// Speed factor (2: twice as fast as recorded).
    pub rate: f64,
    /// Publish `/clock` at this rate (Hz) with the bag's time.
    pub clock: Option<f64>,
    /// Wait this long after creating the publishers (discovery) before the first message.
    pub delay: Duration,
    /// The middleware to play on.
    pub middleware: Middleware,
}

/// What a play did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PlayReport {
    /// Messages published per (published) topic.
    pub published: BTreeMap<String, u64>,
    /// Topics skipped: `(topic, type)` of a type the player does not know.
    pub skipped: Vec<(String, String)>,
}

/// A typed publisher fed with CDR payloads.
trait Playing {
    /// Publishes the payload `data`; a payload not of the topic's type is an [`InputError`]
    /// naming the bag and its topic.
    fn publish(&self, data: &[u8]) -> Result<()>;
}

struct Typed<M: RosMessage> {
    /// The bag and its topic played, for the errors.
    bag: PathBuf,
    from: String,
    /// The topic published.
    topic: String,
    publisher: Publisher<M>,
}

impl<M: RosMessage> Playing for Typed<M> {
    fn publish(&self, data: &[u8]) -> Result<()> {
        let m: M = crate::cdr::decode(&self.topic, data)
            .map_err(|e| InputError::new(&self.bag, &self.from, format!("{e:#}")))?;
        // A slow Reliable reader slows the play, as it slows a run; it does not end it.
        self.publisher.publish_held(m).map_err(|e| anyhow!("publishing on {}: {e:?}", self.topic))
    }
}

/// A Reliable, volatile, deep publisher of `M` on `topic`.
fn typed_publisher<M: RosMessage>(node: &mut Node, topic: &str) -> Result<Publisher<M>> {
    let q = qos::qos(TopicClass::Estimate, Mode::Lockstep, 1.0);
    node.create_publisher::<M>(topic, &q).with_context(|| format!("player: publisher {topic}"))
}

/// Where a topic of a bag is played.
struct Route<'a> {
    /// The bag, and the topic of it played.
    bag: &'a Path,
    from: &'a str,
    /// The topic published.
    to: &'a str,
}

fn publisher<M: RosMessage>(node: &mut Node, route: &Route) -> Result<Box<dyn Playing>> {
    Ok(Box::new(Typed {
        bag: route.bag.to_path_buf(),
        from: route.from.to_string(),
        topic: route.to.to_string(),
        publisher: typed_publisher::<M>(node, route.to)?,
    }))
}

/// A publisher of `route` for messages of `type_name`, if the player knows the type.
fn publisher_for(node: &mut Node, route: &Route, type_name: &str) -> Result<Option<Box<dyn Playing>>> {
    Ok(Some(match type_name {
        "wncs_msgs/msg/Measurement" => publisher::<msg::Measurement>(node, route)?,
        "wncs_msgs/msg/Command" => publisher::<msg::Command>(node, route)?,
        "wncs_msgs/msg/StateEstimate" => publisher::<msg::StateEstimate>(node, route)?,
        "wncs_msgs/msg/FaultEstimate" => publisher::<msg::FaultEstimate>(node, route)?,
        "wncs_msgs/msg/FaultAlarm" => publisher::<msg::FaultAlarm>(node, route)?,
        "wncs_msgs/msg/FaultInjection" => publisher::<msg::FaultInjection>(node, route)?,
        "wncs_msgs/msg/SlotTick" => publisher::<msg::SlotTick>(node, route)?,
        "wncs_msgs/msg/SlotAck" => publisher::<msg::SlotAck>(node, route)?,
        "rosgraph_msgs/msg/Clock" => publisher::<rosgraph_msgs::msg::Clock>(node, route)?,
        "diagnostic_msgs/msg/DiagnosticArray" => publisher::<diagnostic_msgs::msg::DiagnosticArray>(node, route)?,
        _ => return Ok(None),
    }))
}

/// Plays the bag at `path` (a directory or one file; mcap or sqlite3) with `options`,
/// until its end or SIGINT/SIGTERM ([`crate::runtime::stop_requested`]).
///
/// # Errors
/// [`Error::Input`]: the bag cannot be read, or has no topic to play (of those `--topic`
/// selects, of a type the player knows); a rate or clock rate that is not > 0.
/// A payload that is not of its topic's type is [`Error::Input`] too. [`Error::Internal`]:
/// DDS errors.
pub fn play(path: &Path, options: &PlayOptions) -> Result<PlayReport, Error> {
    if !(options.rate.is_finite() && options.rate > 0.0) {
        return Err(Error::flag("--rate", "must be > 0"));
    }
    let bag = Reader::open(path).map_err(|e| InputError::new(path, "(bag)", e))?;
    let security = crate::security::Security::resolve(None)?;
    let context = middleware::context(options.middleware, security.as_ref(), crate::security::OPERATOR)?;
    let mut node =
        context.new_node("player", NodeOptions::new().enable_rosout(true)).context("creating the player node")?;
    let mut report = PlayReport::default();
    let mut publishers: BTreeMap<usize, (String, Box<dyn Playing>)> = BTreeMap::new();
    for (index, t) in bag.topics().iter().enumerate() {
        if !(options.topics.is_empty() || options.topics.iter().any(|r| r.is_match(&t.name))) {
            continue;
        }
        let name = options.remap.iter().find(|(from, _)| *from == t.name).map_or(t.name.clone(), |(_, to)| to.clone());
        match publisher_for(&mut node, &Route { bag: path, from: &t.name, to: &name }, &t.type_name)? {
            Some(p) => {
                publishers.insert(index, (name, p));
            }
            None => {
                let m = format!("skipping {} of type {}: not a type the player knows", t.name, t.type_name);
                crate::log::emit(&node, "player", &Default::default(), LogLevel::Warn, &m);
                report.skipped.push((t.name.clone(), t.type_name.clone()));
            }
        }
    }
    if publishers.is_empty() {
        let field = if options.topics.is_empty() { "(bag)" } else { "--topic" };
        return Err(InputError::new(path, field, "no topic to play").into());
    }
    let clock = match options.clock {
        Some(hz) if hz.is_finite() && hz > 0.0 => Some((
            Duration::from_secs_f64(1.0 / hz),
            typed_publisher::<rosgraph_msgs::msg::Clock>(&mut node, "/clock")?,
        )),
        Some(_) => return Err(Error::flag("--clock", "must be > 0 Hz")),
        None => None,
    };
    std::thread::sleep(options.delay);
    let t0 = bag.info().starting_time_ns;
    let started = Instant::now();
    let mut next_clock = started;
    let bag_time = |elapsed: Duration| t0 + (elapsed.as_secs_f64() * options.rate * 1e9) as u64;
    for m in bag.messages() {
        let Some((name, p)) = publishers.get(&m.topic) else { continue };
        let due = started + Duration::from_secs_f64(m.log_time_ns.saturating_sub(t0) as f64 / 1e9 / options.rate);
        loop {
            let now = Instant::now();
            if let Some((every, c)) = &clock {
                if now >= next_clock {
                    let t = bag_time(now - started);
                    c.publish_held(rosgraph_msgs::msg::Clock { clock: Time::from_nanos(t.into()) })
                        .map_err(|e| anyhow!("publishing on /clock: {e:?}"))?;
                    next_clock += *every;
                }
            }
            if now >= due || crate::runtime::stop_requested() {
                break;
            }
            let wake = clock.as_ref().map_or(due, |_| due.min(next_clock));
            std::thread::sleep(wake.saturating_duration_since(now).min(Duration::from_millis(10)));
        }
        if crate::runtime::stop_requested() {
            break;
        }
        p.publish(m.data)?;
        *report.published.entry(name.clone()).or_default() += 1;
    }
    // Reliable writers: give the last messages time to reach their readers.
    std::thread::sleep(Duration::from_millis(500));
    Ok(report)
}
