//! Service servers on a Zenoh session as rmw_zenoh serves them (rmw_zenoh `docs/design.md`,
//! "Service servers"): a complete queryable on the service's key
//! (`<domain>/<service>/<pkg>::srv::dds_::<Type>_/<service type hash>`), each query a
//! request (its CDR payload, its attachment the client's sequence number, time and id),
//! each answer a reply on the same key whose attachment echoes the client's sequence number
//! and id, so the client matches it to its call.

use super::liveliness::{self, Kind, Owner};
use super::pubsub::{now_ns, Attachment};
use crate::cdr;
use anyhow::{anyhow, Result};
use ros2_client::QosProfile;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex, PoisonError};
use wncs_msgs::RosService;
use zenoh::liveliness::LivelinessToken;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

/// A request taken from a server, to be answered with [`Server::reply`].
pub struct Call {
    query: Query,
    attachment: Attachment,
}

/// A server of service `S` on a Zenoh session.
pub struct Server<S: RosService> {
    queries: Arc<Mutex<VecDeque<Query>>>,
    _queryable: Queryable<()>,
    _token: LivelinessToken,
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
        let dds_type = format!("{}::srv::dds_::{}_", S::PACKAGE, S::NAME);
        let key = liveliness::topic_key(owner.domain, name, &dds_type, S::TYPE_HASH);
        let token = liveliness::entity_token(owner, entity_id, Kind::ServiceServer, name, &dds_type, S::TYPE_HASH, qos);
        let queries = Arc::new(Mutex::new(VecDeque::new()));
        let arrivals = Arc::clone(&queries);
        let queryable = session
            .declare_queryable(key)
            .complete(true)
            .callback(move |q| arrivals.lock().unwrap_or_else(PoisonError::into_inner).push_back(q))
            .wait()
            .map_err(|e| anyhow!("service {name}: {e}"))?;
        let token = session.liveliness().declare_token(token).wait().map_err(|e| anyhow!("service {name}: {e}"))?;
        Ok(Server {
            queries,
            _queryable: queryable,
            _token: token,
            name: name.to_owned(),
            service: std::marker::PhantomData,
        })
    }

    /// The oldest request that has arrived, decoded; `Some(Err)` for one that is no request
    /// of `S` (no payload, no attachment, not the request's CDR), which is dropped.
    pub fn take(&self) -> Option<Result<(S::Request, Call)>> {
        let query = self.queries.lock().unwrap_or_else(PoisonError::into_inner).pop_front()?;
        let request = (|| {
            let attachment = query.attachment().and_then(Attachment::from_bytes).ok_or_else(|| {
                anyhow!("{}: a request without rmw_zenoh's attachment (sequence number, time, client id)", self.name)
            })?;
            let payload = query.payload().ok_or_else(|| anyhow!("{}: a request without a payload", self.name))?;
            let ty = format!("{}/srv/{}_Request", S::PACKAGE, S::NAME);
            let request = cdr::decode_as::<S::Request>(&self.name, &ty, &payload.to_bytes())?;
            Ok((request, attachment))
        })();
        Some(request.map(|(request, attachment)| (request, Call { query, attachment })))
    }

    /// Answers `call` with `response`.
    ///
    /// # Errors
    /// The reply cannot be encoded or sent (the client has gone).
    pub fn reply(&self, call: Call, response: &S::Response) -> Result<()> {
        let payload = cdr::encode(&self.name, response)?;
        let attachment = Attachment { source_ns: now_ns(), ..call.attachment };
        call.query
            .reply(call.query.key_expr().clone(), payload)
            .attachment(attachment.to_bytes())
            .wait()
            .map_err(|e| anyhow!("{}: replying: {e}", self.name))
    }
}
