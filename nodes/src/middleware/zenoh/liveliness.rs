//! The names rmw_zenoh gives a topic's data and its entities (rmw_zenoh `docs/design.md`,
//! "Topic and service name mapping" and "Graph cache"): the key expression the samples
//! travel on, the liveliness token each publisher and subscription declares for the graph,
//! with the compact QoS string in its last chunk, and the writer id hashed from that token.

use ros2_client::qos::{Durability, History, Liveliness, Reliability};
use ros2_client::QosProfile;
use std::time::Duration;

/// The kind of an entity, its liveliness token's fifth chunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `MP`: a publisher.
    Publisher,
    /// `MS`: a subscription.
    Subscription,
    /// `SS`: a service server.
    ServiceServer,
}

impl Kind {
    fn code(self) -> &'static str {
        match self {
            Kind::Publisher => "MP",
            Kind::Subscription => "MS",
            Kind::ServiceServer => "SS",
        }
    }
}

/// A name as a single key chunk: `/` becomes `%`, and the empty name is `%`.
fn mangle(name: &str) -> String {
    if name.is_empty() {
        "%".into()
    } else {
        name.replace('/', "%")
    }
}

/// The key expression of topic `topic` (a ROS 2 name) of type `dds_type`
/// (`pkg::msg::dds_::Type_`) with type hash `hash` in domain `domain`:
/// `<domain>/<topic without its outer slashes>/<type>/<hash>`.
pub fn topic_key(domain: u16, topic: &str, dds_type: &str, hash: &str) -> String {
    format!("{domain}/{}/{dds_type}/{hash}", topic.trim_matches('/'))
}

/// Who declares a token: the session, the node's id in it and the node's name.
#[derive(Debug, Clone)]
pub struct Owner {
    /// The ROS domain, the token's second chunk.
    pub domain: u16,
    /// The Zenoh session id (hex).
    pub zid: String,
    /// The node's id in its context.
    pub node_id: u64,
    /// The node's namespace (`/` for the root).
    pub namespace: String,
    /// The node's base name.
    pub name: String,
}

/// The liveliness token of entity `entity_id` of `owner`, a `kind` on `topic` of type
/// `dds_type` with hash `hash` and `qos`:
/// `@ros2_lv/<domain>/<zid>/<node>/<entity>/<MP|MS>/<enclave>/<namespace>/<node name>/<topic>/<type>/<hash>/<qos>`,
/// the enclave empty (`%`), the names mangled.
pub fn entity_token(
    owner: &Owner,
    entity_id: u64,
    kind: Kind,
    topic: &str,
    dds_type: &str,
    hash: &str,
    qos: &QosProfile,
) -> String {
    format!(
        "@ros2_lv/{}/{}/{}/{entity_id}/{}/%/{}/{}/{}/{dds_type}/{hash}/{}",
        owner.domain,
        owner.zid,
        owner.node_id,
        kind.code(),
        mangle(&owner.namespace),
        mangle(&owner.name),
        mangle(topic),
        qos_string(qos)
    )
}

/// The session (`zid`, hex) and topic (a ROS 2 name) of the publisher whose liveliness
/// token is `token` ([`entity_token`]'s form, from any rmw_zenoh node); `None` for a token
/// of any other entity.
pub fn publisher_of(token: &str) -> Option<(String, String)> {
    let chunks: Vec<&str> = token.split('/').collect();
    match chunks.as_slice() {
        ["@ros2_lv", _domain, zid, _node, _entity, "MP", _enclave, _namespace, _name, topic, ..] => {
            Some(((*zid).to_owned(), format!("/{}", topic.replace('%', "/").trim_start_matches('/'))))
        }
        _ => None,
    }
}

/// The writer id rmw_zenoh gives an entity: the XXH3-128 of its liveliness token, low 64
/// bits first, each half little endian.
pub fn gid(token: &str) -> [u8; 16] {
    xxhash_rust::xxh3::xxh3_128(token.as_bytes()).to_le_bytes()
}

/// `qos` as rmw_zenoh's `qos_to_keyexpr` writes it:
/// `<reliability>:<durability>:<history>,<depth>:<deadline s>,<ns>:<lifespan s>,<ns>:<liveliness>,<lease s>,<ns>`,
/// each field empty where it equals `rmw_qos_profile_default` (Reliable, Volatile,
/// KeepLast, no deadline, lifespan or lease, Automatic) and the depth always written;
/// policies as the numbers of `rmw_qos_policy_*_t`.
pub fn qos_string(qos: &QosProfile) -> String {
    let reliability = match qos.reliability {
        Reliability::Reliable { .. } => "",
        Reliability::BestEffort => "2",
    };
    let durability = match qos.durability {
        Durability::Volatile => "",
        Durability::TransientLocal => "1",
    };
    let (history, depth) = match qos.history {
        History::KeepLast { depth } => ("", depth),
        History::KeepAll => ("2", 0),
    };
    let liveliness = match qos.liveliness {
        Liveliness::Automatic => "",
        Liveliness::ManualByTopic => "3",
    };
    format!(
        "{reliability}:{durability}:{history},{depth}:{}:{}:{liveliness},{}",
        duration(qos.deadline),
        duration(qos.lifespan),
        duration(qos.liveliness_lease)
    )
}

/// `<s>,<ns>` of a duration, each empty where zero (an unset duration is zero in rmw).
fn duration(d: Option<Duration>) -> String {
    let d = d.unwrap_or_default();
    let part = |v: u64| if v == 0 { String::new() } else { v.to_string() };
    format!("{},{}", part(d.as_secs()), part(u64::from(d.subsec_nanos())))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn owner() -> Owner {
        Owner { domain: 7, zid: "a1b2".into(), node_id: 3, namespace: "/".into(), name: "mcu".into() }
    }

    #[test]
    fn keys_and_tokens_are_rmw_zenohs() {
        let hash = "RIHS01_00ff";
        assert_eq!(
            topic_key(7, "/fe/mcu/estimate", "wncs_msgs::msg::dds_::FaultEstimate_", hash),
            "7/fe/mcu/estimate/wncs_msgs::msg::dds_::FaultEstimate_/RIHS01_00ff"
        );
        let q = QosProfile::publisher_default().history(History::KeepLast { depth: 7 });
        let token = entity_token(&owner(), 9, Kind::Publisher, "/fe/mcu/estimate", "T_", hash, &q);
        assert_eq!(token, "@ros2_lv/7/a1b2/3/9/MP/%/%/mcu/%fe%mcu%estimate/T_/RIHS01_00ff/::,7:,:,:,,");
        assert_ne!(gid(&token), gid(&token.replace("MP", "MS")));
        assert_eq!(publisher_of(&token), Some(("a1b2".into(), "/fe/mcu/estimate".into())));
        assert_eq!(publisher_of(&token.replace("/MP/", "/MS/")), None);
        assert_eq!(publisher_of("@ros2_lv/7/a1b2/3"), None, "a node's token");
    }

    #[test]
    fn qos_strings_write_what_differs_from_the_rmw_default() {
        let sensor = QosProfile::publisher_default()
            .reliability(Reliability::BestEffort)
            .history(History::KeepLast { depth: 1 })
            .deadline(Some(Duration::from_millis(50)))
            .lifespan(Some(Duration::from_secs_f64(1.25)))
            .liveliness(Liveliness::Automatic)
            .liveliness_lease(Some(Duration::from_secs(3)));
        assert_eq!(qos_string(&sensor), "2::,1:,50000000:1,250000000:,3,");
        let latched = QosProfile::publisher_default().durability(Durability::TransientLocal).history(History::KeepAll);
        assert!(qos_string(&latched).starts_with(":1:2,0:"), "{}", qos_string(&latched));
    }
}
