//! Service servers on a Zenoh session as rmw_zenoh serves them (rmw_zenoh `docs/design.md`,
//! "Service servers"): a complete queryable on the service's key
//! (`<domain>/<service>/<pkg>::srv::dds_::<Type>_/<service type hash>`), each query a
//! request (its CDR payload, its attachment the client's sequence number, time and id),
//! each answer a reply on the same key whose attachment echoes the client's sequence number
//! and id, so the client matches it to its call.
//!
//! A [`Server`] queues the requests for its node's loop to answer (the injector's services,
//! answered between slots); an [`Answering`] server answers each one as it arrives, on
//! Zenoh's thread (the parameter services, which only read and set the node's parameters).

use super::liveliness::{self, Kind, Owner};
use super::pubsub::{declare_token, Attachment};
use crate::cdr;
use crate::runtime::wall_clock_ns;
use anyhow::{anyhow, Result};
use ros2_client::QosProfile;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use wncs_msgs::RosService;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

/// A service's queryable and liveliness token: what keeps it served.
struct Endpoint {
    _queryable: Queryable<()>,
    _token: LivelinessToken,
}

impl Endpoint {
    /// Serves `S` as `name` (a ROS 2 name), entity `entity_id` of `owner`, on `session`,
    /// handing each query to `on_query`; `qos` is what its token announces.
    fn new<S: RosService>(
        session: &Session,
        owner: &Owner,
        entity_id: u64,
        name: &str,
        qos: &QosProfile,
        on_query: impl Fn(Query) + Send + Sync + 'static,
    ) -> Result<Self> {
        let dds_type = format!("{}::srv::dds_::{}_", S::PACKAGE, S::NAME);
        let key = liveliness::topic_key(owner.domain, name, &dds_type, S::TYPE_HASH);
        let token = liveliness::entity_token(owner, entity_id, Kind::ServiceServer, name, &dds_type, S::TYPE_HASH, qos);
        let queryable = session
            .declare_queryable(key)
            .complete(true)
            .callback(on_query)
            .wait()
            .map_err(|e| anyhow!("service {name}: {e}"))?;
        Ok(Endpoint { _queryable: queryable, _token: declare_token(session, &token)? })
    }
}

/// `query` as a request of `S` to the service `name`, with the client's attachment.
///
/// # Errors
/// No payload, no attachment, or not the request's CDR.
fn request_of<S: RosService>(name: &str, query: &Query) -> Result<(S::Request, Attachment)> {
    let attachment = query.attachment().and_then(Attachment::from_bytes).ok_or_else(|| {
        anyhow!("{name}: a request without rmw_zenoh's attachment (sequence number, time, client id)")
    })?;
    let payload = query.payload().ok_or_else(|| anyhow!("{name}: a request without a payload"))?;
    let ty = format!("{}/srv/{}_Request", S::PACKAGE, S::NAME);
    Ok((cdr::decode_as::<S::Request>(name, &ty, &payload.to_bytes())?, attachment))
}

/// Answers `query` (of the client of `attachment`) to the service `name` with `response`.
///
/// # Errors
/// The reply cannot be encoded or sent (the client has gone).
fn reply<S: RosService>(name: &str, query: &Query, attachment: Attachment, response: &S::Response) -> Result<()> {
    let payload = cdr::encode(name, response)?;
    let attachment = Attachment { source_ns: wall_clock_ns(), ..attachment };
    query
        .reply(query.key_expr().clone(), payload)
        .attachment(attachment.to_bytes())
        .wait()
        .map_err(|e| anyhow!("{name}: replying: {e}"))
}

/// A request taken from a [`Server`], to be answered with [`Server::reply`].
pub struct Call {
    query: Query,
    attachment: Attachment,
}

/// A server of service `S` whose requests wait in a queue for [`Server::take`].
pub struct Server<S: RosService> {
    queries: Arc<Mutex<VecDeque<Query>>>,
    _endpoint: Endpoint,
    name: String,
    service: std::marker::PhantomData<fn(S)>,
}

impl<S: RosService> Server<S> {
    /// A server of `S` as `name` (a ROS 2 name), entity `entity_id` of `owner`, on `session`;
    /// `qos` is what its token announces.
    ///
    /// # Errors
    /// The session refuses the queryable or its token.
    pub fn new(session: &Session, owner: &Owner, entity_id: u64, name: &str, qos: &QosProfile) -> Result<Self> {
        let queries = Arc::new(Mutex::new(VecDeque::new()));
        let arrivals = Arc::clone(&queries);
        let endpoint = Endpoint::new::<S>(session, owner, entity_id, name, qos, move |q| {
            arrivals.lock().unwrap_or_else(PoisonError::into_inner).push_back(q);
        })?;
        Ok(Server { queries, _endpoint: endpoint, name: name.to_owned(), service: std::marker::PhantomData })
    }

    /// The oldest request that has arrived, decoded; `Some(Err)` for one that is no request
    /// of `S` (no payload, no attachment, not the request's CDR), which is dropped.
    pub fn take(&self) -> Option<Result<(S::Request, Call)>> {
        let query = self.queries.lock().unwrap_or_else(PoisonError::into_inner).pop_front()?;
        Some(request_of::<S>(&self.name, &query).map(|(request, attachment)| (request, Call { query, attachment })))
    }

    /// Answers `call` with `response`.
    ///
    /// # Errors
    /// The reply cannot be encoded or sent (the client has gone).
    pub fn reply(&self, call: Call, response: &S::Response) -> Result<()> {
        reply::<S>(&self.name, &call.query, call.attachment, response)
    }
}

/// A server that answers each request as it arrives, on the session's thread.
pub struct Answering {
    _endpoint: Endpoint,
}

impl Answering {
    /// Serves `S` as `name` as [`Server::new`] does, answering each request with `answer`.
    /// A query that is no request of `S`, or whose reply cannot be sent, gets no answer (the
    /// client times out, as a DDS client of a request it could not send).
    ///
    /// # Errors
    /// The session refuses the queryable or its token.
    pub fn new<S: RosService>(
        session: &Session,
        owner: &Owner,
        entity_id: u64,
        name: &str,
        qos: &QosProfile,
        answer: impl Fn(S::Request) -> S::Response + Send + Sync + 'static,
    ) -> Result<Self> {
        let service = name.to_owned();
        let endpoint = Endpoint::new::<S>(session, owner, entity_id, name, qos, move |query| {
            if let Ok((request, attachment)) = request_of::<S>(&service, &query) {
                let _ = reply::<S>(&service, &query, attachment, &answer(request));
            }
        })?;
        Ok(Answering { _endpoint: endpoint })
    }
}
