//! Zenoh as rmw_zenoh speaks it (DESIGN.md section 4): sessions and routers
//! ([`session`]), the key expressions, liveliness tokens and QoS strings of the graph
//! ([`liveliness`]), the publishers and subscriptions of the data ([`pubsub`]), the
//! service servers ([`service`]) and the graph's publishers by writer id ([`writers`]).
//!
//! ros2-client's Zenoh backend gives each node its liveliness token, its `/rosout` logger
//! and the graph cache the suite counts readers with; writers are counted in [`Writers`],
//! which run isolation asks whose a writer is. The data path is this
//! module's own, on the same session: ros2-client's puts an all-zero placeholder for every
//! type hash that is not in its table (so an rmw_zenoh subscriber, which names the hash in
//! its key, would never match ours), takes no QoS, and queues what arrives in a 256-sample
//! channel that makes the publisher wait when full.

mod liveliness;
mod pubsub;
mod service;
mod session;
mod writers;

pub use pubsub::{Publisher, Subscription};
pub use service::{Call, Server};
pub use session::{context, ensure_router, open_router, router_config, session_config, ROUTER};
pub use writers::{Writer, Writers};

use anyhow::Result;
use liveliness::Owner;
use ros2_client::{NodeName, NodeOptions, QosProfile};
use service::Answering;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use wncs_msgs::{RosMessage, RosService};

/// The first id of this module's entities in a node: above those ros2-client gives the
/// node's own (its rosout logger counts from 0), so no two entities of a node share one.
const FIRST_ENTITY_ID: u64 = 1 << 32;

/// A ros2-client context on a Zenoh session, the number of nodes made on it and the
/// domain's publishers it knows.
#[derive(Clone)]
pub struct Context {
    ros: ros2_client::zenoh::Context,
    nodes: Arc<AtomicU64>,
    writers: Arc<Writers>,
}

impl Context {
    /// The context of ros2-client's `ros`, with its directory of the domain's publishers.
    ///
    /// # Errors
    /// The session refuses the directory's liveliness subscriber.
    fn new(ros: ros2_client::zenoh::Context) -> Result<Self> {
        let writers = Writers::declare(ros.session(), ros.domain_id())?;
        Ok(Context { ros, nodes: Arc::new(AtomicU64::new(0)), writers })
    }

    /// The domain's publishers the session knows, by writer id.
    pub fn writers(&self) -> &Arc<Writers> {
        &self.writers
    }

    /// The session every node of the context is on.
    pub fn session(&self) -> &zenoh::Session {
        self.ros.session()
    }

    /// The node `name` in namespace `/` with `options`.
    ///
    /// Its id in the context is the count of nodes made before it: the id ros2-client gives
    /// it and puts in its liveliness token (`tests/python/test_zenoh.py` checks that every
    /// publisher's token names a node's id), as every node of the context is made here.
    ///
    /// # Errors
    /// ros2-client's failure to make the node.
    pub fn new_node(&self, name: NodeName, options: NodeOptions) -> Result<Node> {
        let node_id = self.nodes.fetch_add(1, Ordering::Relaxed);
        let owner = Owner {
            domain: self.ros.domain_id(),
            zid: self.session().zid().to_string(),
            node_id,
            namespace: name.namespace().to_owned(),
            name: name.base_name().to_owned(),
        };
        let ros = self.ros.new_node(name, options)?;
        Ok(Node {
            ros,
            session: self.session().clone(),
            writers: Arc::clone(&self.writers),
            owner,
            entities: AtomicU64::new(FIRST_ENTITY_ID),
            answering: Vec::new(),
        })
    }
}

/// A node on a Zenoh session: ros2-client's (token, rosout, graph) and this module's
/// publishers, subscriptions and service servers.
pub struct Node {
    ros: ros2_client::zenoh::Node,
    session: zenoh::Session,
    writers: Arc<Writers>,
    owner: Owner,
    entities: AtomicU64,
    /// The services it answers itself ([`Node::serve`]), served while it lives.
    answering: Vec<Answering>,
}

impl Node {
    /// ros2-client's node.
    pub fn ros(&self) -> &ros2_client::zenoh::Node {
        &self.ros
    }

    /// The writers of topic `name` the graph knows ([`Writers::on_topic`]), this node's own
    /// among them.
    pub fn publisher_count(&self, name: &str) -> usize {
        self.writers.on_topic(&Self::qualified(name))
    }

    /// `name` resolved in the node's namespace `/`.
    fn qualified(name: &str) -> String {
        if name.starts_with('/') {
            name.to_owned()
        } else {
            format!("/{name}")
        }
    }

    /// A publisher of `M` on topic `name` with `qos`.
    ///
    /// # Errors
    /// The session refuses it.
    pub fn create_publisher<M: RosMessage>(&self, name: &str, qos: &QosProfile) -> Result<Publisher<M>> {
        let id = self.entities.fetch_add(1, Ordering::Relaxed);
        Publisher::new(&self.session, &self.owner, id, &Self::qualified(name), qos)
    }

    /// A subscription of `M` on topic `name` with `qos`.
    ///
    /// # Errors
    /// The session refuses it.
    pub fn create_subscription<M: RosMessage>(&self, name: &str, qos: &QosProfile) -> Result<Subscription<M>> {
        let id = self.entities.fetch_add(1, Ordering::Relaxed);
        Subscription::new(&self.session, &self.owner, id, &Self::qualified(name), qos)
    }

    /// A server of `S` as `name` whose token announces `qos`.
    ///
    /// # Errors
    /// The session refuses it.
    pub fn create_server<S: RosService>(&self, name: &str, qos: &QosProfile) -> Result<Server<S>> {
        let id = self.entities.fetch_add(1, Ordering::Relaxed);
        Server::new(&self.session, &self.owner, id, &Self::qualified(name), qos)
    }

    /// Serves `S` as `name` (its token announcing `qos`) for as long as the node lives,
    /// answering each request with `answer` as it arrives ([`Answering`]).
    ///
    /// # Errors
    /// The session refuses it.
    pub fn serve<S: RosService>(
        &mut self,
        name: &str,
        qos: &QosProfile,
        answer: impl Fn(S::Request) -> S::Response + Send + Sync + 'static,
    ) -> Result<()> {
        let id = self.entities.fetch_add(1, Ordering::Relaxed);
        let server = Answering::new::<S>(&self.session, &self.owner, id, &Self::qualified(name), qos, answer)?;
        self.answering.push(server);
        Ok(())
    }
}
