//! The middleware under the suite's nodes (DESIGN.md section 4, issue 26): DDS through
//! RustDDS, the default, or Zenoh with rmw_zenoh's wire protocol (key expressions
//! `<domain>/<topic>/<type>/<hash>`, an attachment of sequence number, source timestamp and
//! writer id on every sample, liveliness tokens for the graph): DDS through ros2-client,
//! Zenoh through ros2-client's nodes and [`zenoh`]'s own publishers and subscriptions.
//!
//! [`Middleware`] is chosen per run (`--middleware`, then [`Middleware::from_env`], then
//! the launch file's `middleware`); [`Context`], [`Node`],
//! [`Publisher`] and [`Subscription`] hold the entities of either backend and
//! offer the operations the suite's nodes use, and [`Participants`] says whose a writer is
//! (run isolation). What only DDS has here (DDS Security, the intra-process delivery) is
//! reached through [`Context::dds`] and [`Node::dds_mut`].

#[cfg(feature = "zenoh")]
pub mod zenoh;

use anyhow::{bail, Result};
use ros2_client::dds;
use ros2_client::ros2::LogLevel;
use ros2_client::{Gid, MessageInfo, MessageTypeName, Name, NodeName, NodeOptions, QosProfile};
use ros2_client::{ReadResult, WriteResult};
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use wncs::params::InputError;
use wncs_msgs::RosMessage;

/// The middleware of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Middleware {
    /// DDS (RTPS over UDP, RustDDS): what rclpy and the rosbag2 tools speak by default.
    #[default]
    Dds,
    /// Zenoh, as rmw_zenoh speaks it: peers, and routers for anything past one host.
    Zenoh,
}

impl Middleware {
    /// Its name, as `--middleware` and the launch file's `middleware` key take it.
    pub fn name(self) -> &'static str {
        match self {
            Middleware::Dds => "dds",
            Middleware::Zenoh => "zenoh",
        }
    }

    /// The middleware a ROS 2 user asks for with `RMW_IMPLEMENTATION`: `rmw_zenoh_cpp` is
    /// Zenoh, the DDS implementations (Fast DDS, Cyclone DDS, Connext, GurumDDS) are DDS.
    ///
    /// # Errors
    /// Any other value, named with the ones accepted.
    pub fn from_rmw_implementation(value: &str) -> Result<Self> {
        match value.trim() {
            "rmw_zenoh_cpp" => Ok(Middleware::Zenoh),
            "rmw_fastrtps_cpp"
            | "rmw_fastrtps_dynamic_cpp"
            | "rmw_cyclonedds_cpp"
            | "rmw_connextdds"
            | "rmw_gurumdds_cpp" => Ok(Middleware::Dds),
            other => bail!(
                "RMW_IMPLEMENTATION: `{other}` is not one of rmw_zenoh_cpp (Zenoh) or rmw_fastrtps_cpp, \
                 rmw_fastrtps_dynamic_cpp, rmw_cyclonedds_cpp, rmw_connextdds, rmw_gurumdds_cpp (DDS)"
            ),
        }
    }

    /// The middleware `RMW_IMPLEMENTATION` asks for, if it is set and not empty.
    ///
    /// # Errors
    /// An `RMW_IMPLEMENTATION` that names no middleware ([`Self::from_rmw_implementation`]).
    pub fn from_env() -> Result<Option<Self>> {
        match std::env::var("RMW_IMPLEMENTATION") {
            Ok(v) if !v.trim().is_empty() => Self::from_rmw_implementation(&v).map(Some),
            _ => Ok(None),
        }
    }

    /// `flag` if given, else [`Self::from_env`]'s, else DDS: the middleware of a tool that
    /// has no launch file (the player).
    ///
    /// # Errors
    /// An `RMW_IMPLEMENTATION` that names no middleware.
    pub fn given_or_from_env(flag: Option<Middleware>) -> Result<Self> {
        match flag {
            Some(m) => Ok(m),
            None => Ok(Self::from_env()?.unwrap_or_default()),
        }
    }
}

/// What a build without the `zenoh` cargo feature says when asked for Zenoh.
pub const NOT_BUILT: &str = "middleware zenoh: this wncs-node was built without the `zenoh` cargo feature";

/// The process's context on `middleware`: a DDS participant, secured with the credentials
/// of `enclave` when `security` is given ([`crate::context::secured_context`]), or a
/// Zenoh session ([`zenoh::context`]).
///
/// # Errors
/// A secured Zenoh context (DDS Security secures DDS only), or the context's failure.
pub fn context(middleware: Middleware, security: Option<&crate::security::Security>, enclave: &str) -> Result<Context> {
    match middleware {
        Middleware::Dds => Ok(Context::Dds(crate::context::secured_context(security, enclave)?)),
        Middleware::Zenoh if security.is_some() => Err(InputError::new(
            std::path::Path::new("(environment)"),
            "ROS_SECURITY_ENABLE",
            "DDS Security secures DDS only, not middleware zenoh",
        )
        .into()),
        #[cfg(feature = "zenoh")]
        Middleware::Zenoh => zenoh::context(),
        #[cfg(not(feature = "zenoh"))]
        Middleware::Zenoh => bail!(NOT_BUILT),
    }
}

/// A ROS 2 context: a DDS participant, or a Zenoh session.
#[derive(Clone)]
pub enum Context {
    /// On a DDS participant.
    Dds(dds::Context),
    /// On a Zenoh session.
    #[cfg(feature = "zenoh")]
    Zenoh(zenoh::Context),
}

impl Context {
    /// The middleware it is on.
    pub fn middleware(&self) -> Middleware {
        match self {
            Context::Dds(_) => Middleware::Dds,
            #[cfg(feature = "zenoh")]
            Context::Zenoh(_) => Middleware::Zenoh,
        }
    }

    /// The DDS context, if it is one.
    pub fn dds(&self) -> Option<&dds::Context> {
        match self {
            Context::Dds(c) => Some(c),
            #[cfg(feature = "zenoh")]
            Context::Zenoh(_) => None,
        }
    }

    /// The node `/name` on this context, with `options`.
    pub fn new_node(&self, name: &str, options: NodeOptions) -> Result<Node> {
        let node_name = NodeName::new("/", name).map_err(|e| anyhow::anyhow!("node name {name}: {e:?}"))?;
        Ok(match self {
            Context::Dds(c) => Node::Dds(Box::new(c.new_node(node_name, options)?)),
            #[cfg(feature = "zenoh")]
            Context::Zenoh(c) => Node::Zenoh(Box::new(c.new_node(node_name, options)?)),
        })
    }

    /// Who the context is in the run's roster: the DDS participant's GUID prefix in hex, or
    /// the Zenoh session's id, as [`Participants::of`] names a writer's.
    pub fn participant(&self) -> String {
        match self {
            Context::Dds(c) => {
                use ros2_client::dds::rustdds::RTPSEntity;
                hex(&c.domain_participant().guid().to_bytes()[..12])
            }
            #[cfg(feature = "zenoh")]
            Context::Zenoh(c) => c.session().zid().to_string(),
        }
    }

    /// Whose the writers that samples on this context name are.
    pub fn participants(&self) -> Participants {
        match self {
            Context::Dds(_) => Participants::Dds,
            #[cfg(feature = "zenoh")]
            Context::Zenoh(c) => Participants::Zenoh(std::sync::Arc::clone(c.writers())),
        }
    }

    /// The writers `(topic, writer)` on `topics` that discovery knows: DDS's discovered
    /// writers, or the Zenoh graph's publishers whose tokens are declared.
    pub fn writers_on(&self, topics: &BTreeSet<String>) -> Vec<(String, Gid)> {
        let mut found: Vec<(String, Gid)> = match self {
            Context::Dds(c) => c
                .domain_participant()
                .discovered_writers()
                .iter()
                .filter_map(|w| {
                    let topic = w.publication_topic_data.topic_name.strip_prefix("rt")?;
                    topics.contains(topic).then(|| (topic.to_string(), Gid::from(w.writer_proxy.remote_writer_guid)))
                })
                .collect(),
            #[cfg(feature = "zenoh")]
            Context::Zenoh(c) => c
                .writers()
                .alive()
                .into_iter()
                .filter(|(_, w)| topics.contains(&w.topic))
                .map(|(gid, w)| (w.topic, Gid::from(gid)))
                .collect(),
        };
        found.sort();
        found
    }
}

/// Whose a writer is, as the run's roster names participants ([`Context::participant`]):
/// a DDS writer's GUID begins with its participant's prefix; a Zenoh writer's id is the hash
/// of its liveliness token, which the session's directory of the graph's publishers
/// ([`zenoh::Writers`]) looks up.
#[derive(Clone, Default)]
pub enum Participants {
    /// DDS's GUIDs.
    #[default]
    Dds,
    /// A Zenoh session's directory of the graph's publishers.
    #[cfg(feature = "zenoh")]
    Zenoh(std::sync::Arc<zenoh::Writers>),
}

impl Participants {
    /// The participant (DDS: the GUID prefix, 24 hex digits) or session (Zenoh: its id) of
    /// `writer`; `None` for a Zenoh writer whose token the session has not seen.
    pub fn of(&self, writer: Gid) -> Option<String> {
        match self {
            Participants::Dds => Some(hex(&writer.to_bytes16()[..12])),
            #[cfg(feature = "zenoh")]
            Participants::Zenoh(w) => w.writer(&writer.to_bytes16()).map(|w| w.session),
        }
    }

    /// `writer` as reports name it: its participant, `.`, and the rest of its id (DDS: the
    /// entity id; Zenoh: the writer id, after `?` for a session not known).
    pub fn writer_name(&self, writer: Gid) -> String {
        let bytes = writer.to_bytes16();
        match self {
            Participants::Dds => format!("{}.{}", hex(&bytes[..12]), hex(&bytes[12..])),
            #[cfg(feature = "zenoh")]
            Participants::Zenoh(_) => format!("{}.{}", self.of(writer).unwrap_or_else(|| "?".into()), hex(&bytes)),
        }
    }
}

/// `bytes` in lower-case hex.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// A ROS 2 node of either middleware.
pub enum Node {
    /// On DDS.
    Dds(Box<dds::Node>),
    /// On Zenoh.
    #[cfg(feature = "zenoh")]
    Zenoh(Box<zenoh::Node>),
}

/// `name` as a ROS 2 name, or an error naming it.
fn ros_name(name: &str) -> Result<Name> {
    Name::parse(name).map_err(|e| anyhow::anyhow!("topic name {name}: {e:?}"))
}

impl Node {
    /// The DDS node, if it is one.
    pub fn dds_mut(&mut self) -> Option<&mut dds::Node> {
        match self {
            Node::Dds(n) => Some(n.as_mut()),
            #[cfg(feature = "zenoh")]
            Node::Zenoh(_) => None,
        }
    }

    /// A publisher of `M` on topic `name` with `qos`.
    pub fn create_publisher<M: RosMessage>(&mut self, name: &str, qos: &QosProfile) -> Result<Publisher<M>> {
        Ok(match self {
            Node::Dds(n) => {
                let topic = n.create_topic(&ros_name(name)?, MessageTypeName::new(M::PACKAGE, M::NAME), qos)?;
                Publisher::Dds(n.create_publisher(&topic, Some(qos.clone()))?)
            }
            #[cfg(feature = "zenoh")]
            Node::Zenoh(n) => Publisher::Zenoh(n.create_publisher(name, qos)?),
        })
    }

    /// A subscription of `M` on topic `name` with `qos`.
    pub fn create_subscription<M: RosMessage>(&mut self, name: &str, qos: &QosProfile) -> Result<Subscription<M>> {
        Ok(match self {
            Node::Dds(n) => {
                let topic = n.create_topic(&ros_name(name)?, MessageTypeName::new(M::PACKAGE, M::NAME), qos)?;
                Subscription::Dds(Box::new(n.create_subscription(&topic, Some(qos.clone()))?))
            }
            #[cfg(feature = "zenoh")]
            Node::Zenoh(n) => Subscription::Zenoh(Box::new(n.create_subscription(name, qos)?)),
        })
    }

    /// The writers of topic `name` (a ROS 2 name) the graph knows, this node's own among them.
    pub fn publisher_count(&self, name: &str) -> usize {
        match self {
            Node::Dds(n) => n.publisher_count(name),
            #[cfg(feature = "zenoh")]
            Node::Zenoh(n) => n.publisher_count(name),
        }
    }

    /// The readers of topic `name` the graph knows, this node's own among them.
    pub fn subscription_count(&self, name: &str) -> usize {
        match self {
            Node::Dds(n) => n.subscription_count(name),
            #[cfg(feature = "zenoh")]
            Node::Zenoh(n) => n.ros().subscription_count(name),
        }
    }

    /// Logs `message` at `level` on `/rosout` under the node's name (if the node was made
    /// with rosout enabled).
    pub fn rosout(&self, level: LogLevel, message: &str) {
        match self {
            Node::Dds(n) => {
                use ros2_client::dds::RosoutRaw;
                let now = ros2_client::builtin_interfaces::Time::now();
                n.rosout_raw(now, level, n.base_name(), message, file!(), "<unknown_func>", line!());
            }
            #[cfg(feature = "zenoh")]
            Node::Zenoh(n) => {
                if let Some(logger) = n.ros().logger() {
                    logger.log_at(level, message, file!(), "<unknown_func>", line!());
                }
            }
        }
    }
}

/// A generated service request or response (`wncs_msgs`) as ros2-client's DDS servers send
/// and receive it: its `Message`, which a type of another crate cannot implement here. The
/// CDR bytes are the inner type's.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Wire<T>(pub T);

impl<T: Serialize + serde::de::DeserializeOwned> ros2_client::Message for Wire<T> {}

/// A publisher of either middleware.
pub enum Publisher<M: Serialize> {
    /// On DDS.
    Dds(dds::Publisher<M>),
    /// On Zenoh.
    #[cfg(feature = "zenoh")]
    Zenoh(zenoh::Publisher<M>),
}

impl<M: RosMessage> Publisher<M> {
    /// Publishes `m` (DDS: `WouldBlock` with `m` back while a Reliable reader holds the
    /// writer's history).
    pub fn publish(&self, m: M) -> WriteResult<(), M> {
        match self {
            Publisher::Dds(p) => p.publish(m),
            #[cfg(feature = "zenoh")]
            Publisher::Zenoh(p) => p.publish(m),
        }
    }

    /// Publishes `m`, again for as long as a Reliable reader holds the writer (its history
    /// full of samples that reader has not acknowledged: RustDDS's `WouldBlock` after each
    /// blocking time): a slow reader, of this run or of another one on the domain, slows the
    /// writer but never loses a sample. A stop request ends the wait with the `WouldBlock`.
    pub fn publish_held(&self, mut m: M) -> WriteResult<(), M> {
        loop {
            match self.publish(m) {
                Err(ros2_client::WriteError::WouldBlock { data }) if !crate::runtime::stop_requested() => m = data,
                done => return done,
            }
        }
    }

    /// The writer's id: its DDS GUID, or the XXH3-128 of its Zenoh liveliness key.
    pub fn gid(&self) -> Gid {
        match self {
            Publisher::Dds(p) => p.gid(),
            #[cfg(feature = "zenoh")]
            Publisher::Zenoh(p) => p.gid(),
        }
    }

    /// The readers it has matched: the larger of ros2-client's match count and the graph's
    /// count of the topic's readers (DDS: the match count is exact for peers of other
    /// participants, but not kept for nodes that share one, `--composed`, whose status
    /// events go to whichever node's spinner takes them first; the graph sees those).
    pub fn readers_found(&self, node: &Node, topic: &str) -> usize {
        let matched = match (self, node) {
            (Publisher::Dds(p), Node::Dds(n)) => p.get_subscription_count(n),
            #[cfg(feature = "zenoh")]
            _ => 0,
        };
        matched.max(node.subscription_count(topic))
    }
}

/// A subscription of either middleware.
pub enum Subscription<M> {
    /// On DDS.
    Dds(Box<dds::Subscription<M>>),
    /// On Zenoh.
    #[cfg(feature = "zenoh")]
    Zenoh(Box<zenoh::Subscription<M>>),
}

impl<M: RosMessage> Subscription<M> {
    /// The next sample that has arrived, without waiting.
    pub fn take(&self) -> ReadResult<Option<(M, MessageInfo)>> {
        match self {
            Subscription::Dds(s) => s.take(),
            #[cfg(feature = "zenoh")]
            Subscription::Zenoh(s) => s.take(),
        }
    }

    /// The next sample, when it arrives.
    pub async fn async_take(&self) -> ReadResult<(M, MessageInfo)> {
        match self {
            Subscription::Dds(s) => s.async_take().await,
            #[cfg(feature = "zenoh")]
            Subscription::Zenoh(s) => s.async_take().await,
        }
    }

    /// The writers it has matched, counted as [`Publisher::readers_found`] counts readers.
    pub fn writers_found(&self, node: &Node, topic: &str) -> usize {
        let matched = match (self, node) {
            (Subscription::Dds(s), Node::Dds(n)) => s.get_publisher_count(n),
            #[cfg(feature = "zenoh")]
            _ => 0,
        };
        matched.max(node.publisher_count(topic))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rmw_implementation_names_the_middleware() {
        assert_eq!(Middleware::from_rmw_implementation("rmw_zenoh_cpp").unwrap(), Middleware::Zenoh);
        for dds in ["rmw_fastrtps_cpp", "rmw_cyclonedds_cpp", " rmw_connextdds "] {
            assert_eq!(Middleware::from_rmw_implementation(dds).unwrap(), Middleware::Dds);
        }
        let e = Middleware::from_rmw_implementation("rmw_foo").unwrap_err().to_string();
        assert!(e.contains("RMW_IMPLEMENTATION: `rmw_foo`") && e.contains("rmw_zenoh_cpp"), "{e}");
    }

    /// Services' messages go over the wire as the inner types' CDR bytes.
    #[test]
    fn wire_is_transparent() {
        fn cdr_bytes<T: Serialize>(t: &T) -> Vec<u8> {
            cdr_encoding::to_vec::<T, byteorder::LittleEndian>(t).unwrap()
        }
        let r = wncs_msgs::srv::SetFaultResponse { accepted: true, message: "ok".into() };
        assert_eq!(cdr_bytes(&Wire(r.clone())), cdr_bytes(&r));
    }
}
