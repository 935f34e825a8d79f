//! What the DDS benches share: their own network namespace ([`netns`]), and a node with one
//! publisher and its subscriptions, all with a coupling topic's QoS.

mod netns;

pub use netns::in_network_namespace;

use anyhow::{bail, Context as _, Result};
use ros2_client::{NodeOptions, QosProfile};
use std::time::{Duration, Instant};
use wncs_msgs::msg::Measurement;
use wncs_nodes::middleware::{Context, Node, Publisher, Subscription};
use wncs_nodes::qos::{self, TopicClass};
use wncs_nodes::Mode;

/// The three-tank's period (s), for the QoS functions.
pub const T_PERIOD: f64 = 0.024;

/// The QoS the suite gives a coupling topic (`/tank{i}/coupling`, one sample per 1 ms slot)
/// in `mode`.
pub fn coupling_qos(mode: Mode) -> QosProfile {
    qos::qos(TopicClass::Periodic { t_cyc: 0.001 }, mode, T_PERIOD)
}

/// A node on `context`'s participant, with a publisher on `out` and a subscription on
/// each of `inputs`, all with QoS `q` (the subscriptions without deadline and lease,
/// [`qos::reader`]).
pub struct End {
    pub node: Node,
    pub publisher: Publisher<Measurement>,
    pub subscriptions: Vec<Subscription<Measurement>>,
    out: String,
    inputs: Vec<String>,
}

impl End {
    pub fn new(context: &Context, name: &str, out: &str, inputs: &[String], q: &QosProfile) -> Result<End> {
        let mut node = context.new_node(name, NodeOptions::new()).with_context(|| format!("creating node {name}"))?;
        // On DDS the spinner keeps the node's view of matched peers current.
        if let Some(dds) = node.dds_mut() {
            let spinner = dds.spinner().with_context(|| format!("{name}: spinner"))?;
            smol::spawn(async move {
                let _ = spinner.spin().await;
            })
            .detach();
        }
        let publisher = node.create_publisher(out, q).with_context(|| format!("{name}: publisher"))?;
        let subscriptions = inputs
            .iter()
            .map(|t| node.create_subscription(t, &qos::reader(q.clone())))
            .collect::<Result<Vec<_>>>()
            .with_context(|| format!("{name}: subscription"))?;
        Ok(End { node, publisher, subscriptions, out: out.to_string(), inputs: inputs.to_vec() })
    }

    /// The readers the publisher has found and the writers each subscription has found, as
    /// the suite counts them ([`Publisher::readers_found`]; for nodes that share a participant
    /// these are discovered endpoints, which the writer's event loop adds to its matched
    /// readers a moment later).
    fn found(&self) -> (usize, Vec<usize>) {
        let readers = self.publisher.readers_found(&self.node, &self.out);
        let writers =
            self.subscriptions.iter().zip(&self.inputs).map(|(s, t)| s.writers_found(&self.node, t)).collect();
        (readers, writers)
    }

    /// Waits (up to `limit`) until the publisher has found `readers` subscriptions and
    /// every subscription its publisher.
    pub fn matched(&self, readers: usize, limit: Duration) -> Result<()> {
        let started = Instant::now();
        loop {
            let (readers_matched, writers) = self.found();
            if readers_matched >= readers && !writers.contains(&0) {
                return Ok(());
            }
            if started.elapsed() > limit {
                bail!(
                    "no match within {limit:?}: {readers_matched} of {readers} readers, writers per input {writers:?}"
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// The sample of slot (or sequence number) `slot`: a coupling level as a tank node sends it.
pub fn sample(slot: u64, frame: &str) -> Measurement {
    Measurement {
        header: wncs_msgs::slot_header(slot, 1e-3, frame),
        slot,
        subsystem: 0,
        values: vec![0.4],
        valid: vec![true],
    }
}
