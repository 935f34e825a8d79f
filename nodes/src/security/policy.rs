//! The two access-control documents of DDS Security 1.1 (section 9.4.1.2-3) for a suite,
//! written from its topic table ([`Suite::publications`], [`Suite::subscriptions`]).
//!
//! - The **governance** is one for the keystore: the monitoring topics (`/diagnostics`,
//!   `/supervisor/alarm`, `/fe/*/estimate`, `/rosout`, `/parameter_events`, the sim time
//!   `/clock` and the ROS graph's `ros_discovery_info`) are readable by any participant, authenticated or not, in
//!   plaintext, so plain rclpy tools still watch a secured suite; writing them takes a
//!   permission. Every other topic (sensor, coupling, command, flow, tick/ack, injection
//!   and the services) is discovered on the secure builtin endpoints and needs a
//!   permission to read and to write, its data and submessages encrypted (AES-GCM).
//! - The **permissions** of an enclave: the DDS topics it may publish and subscribe, all
//!   else denied. A node of the suite may publish exactly its outputs (on `<topic>_raw`
//!   where the fault injector proxies the topic: the injector alone writes the topic
//!   itself) and subscribe its inputs, with the ROS 2 plumbing every node has (graph,
//!   `/rosout`, `/parameter_events`, its own services). `/operator` may write
//!   `/fault_injection/command` and call every node's services; `/recorder` may read
//!   everything and write nothing but the plumbing.
//!
//! ROS 2 names a topic `/a/b` `rt/a/b` on DDS, a service `/n/s` `rq/n/sRequest` and
//! `rr/n/sReply`. The expressions are globs (RustDDS matches them with the `glob` crate,
//! whose `*` also spans `/`).

use super::{COMPOSED, OPERATOR, RECORDER};
use crate::suite::{topic, Role, Suite};
use std::collections::BTreeSet;
use std::fmt::Write as _;

/// The topics readable without authentication (DDS names).
const MONITORING: [&str; 7] = [
    "rt/diagnostics",
    "rt/supervisor/alarm",
    "rt/fe/*/estimate",
    "rt/rosout",
    "rt/parameter_events",
    "rt/clock",
    "ros_discovery_info",
];

/// What every ROS 2 node publishes besides its topics: the graph, its log, its parameter
/// events.
const PLUMBING_PUBLISH: [&str; 3] = ["ros_discovery_info", "rt/rosout", "rt/parameter_events"];

/// The DDS name of ROS topic `name` (`/a/b` -> `rt/a/b`).
pub fn dds_topic(name: &str) -> String {
    format!("rt/{}", name.trim_start_matches('/'))
}

/// An enclave's grant: what its participant may publish and subscribe (DDS names or
/// globs).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grant {
    /// The enclave's path, e.g. `/tank1`; its certificate's subject is `CN=<path>`.
    pub enclave: String,
    /// DDS topics it may write.
    pub publish: BTreeSet<String>,
    /// DDS topics it may read.
    pub subscribe: BTreeSet<String>,
}

impl Grant {
    fn new(enclave: &str) -> Grant {
        Grant {
            enclave: enclave.into(),
            publish: PLUMBING_PUBLISH.iter().map(|t| t.to_string()).collect(),
            // The graph, and the sim time ros2-client's spinner follows.
            subscribe: ["ros_discovery_info".to_string(), "rt/clock".to_string()].into(),
        }
    }

    /// The grant of the node `role` of `suite`, enclave `/<node name>`.
    pub fn node(suite: &Suite, role: Role) -> Grant {
        let name = suite.node_name(role);
        let mut g = Grant::new(&super::node_enclave(&name));
        g.add_node(suite, role);
        g
    }

    fn add_node(&mut self, suite: &Suite, role: Role) {
        let name = suite.node_name(role);
        self.publish.extend(suite.publications(role).iter().map(|t| dds_topic(&suite.published_as(role, t))));
        self.subscribe.extend(suite.subscriptions(role).iter().map(|t| dds_topic(t)));
        if role != Role::Clock {
            self.subscribe.extend([dds_topic(topic::SLOT), dds_topic(topic::RUN)]);
        }
        // Its parameter services (and the injector's own): requests in, replies out.
        self.subscribe.insert(format!("rq/{name}/*"));
        self.publish.insert(format!("rr/{name}/*"));
    }

    /// Every node of `suite` on one participant ([`COMPOSED`]).
    pub fn composed(suite: &Suite) -> Grant {
        let mut g = Grant::new(COMPOSED);
        for &role in suite.roles() {
            g.add_node(suite, role);
        }
        g
    }

    /// The operator's tools ([`OPERATOR`]): injection commands, every service, the
    /// injector's events.
    pub fn operator() -> Grant {
        let mut g = Grant::new(OPERATOR);
        g.publish.extend([dds_topic(topic::INJECTION_COMMAND), "rq/*".into()]);
        g.subscribe.extend([dds_topic(topic::INJECTION_EVENTS), "rr/*".into()]);
        g
    }

    /// The recorder ([`RECORDER`]): reads every topic.
    pub fn recorder() -> Grant {
        let mut g = Grant::new(RECORDER);
        g.subscribe.insert("rt/*".into());
        g
    }

    /// Every enclave of `suite`: a node's each, the composed suite's, the operator's and
    /// the recorder's.
    pub fn all(suite: &Suite) -> Vec<Grant> {
        let mut all: Vec<Grant> = suite.roles().iter().map(|&r| Grant::node(suite, r)).collect();
        all.extend([Grant::composed(suite), Grant::operator(), Grant::recorder()]);
        all
    }

    /// The permissions document of this grant, valid from `not_before` to `not_after`
    /// (`YYYY-MM-DDTHH:MM:SS`, UTC) on every domain (0-232).
    pub fn permissions_xml(&self, not_before: &str, not_after: &str) -> String {
        let topics = |set: &BTreeSet<String>| {
            set.iter().fold(String::new(), |mut s, t| {
                let _ = writeln!(s, "            <topic>{t}</topic>");
                s
            })
        };
        format!(
            r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-Security/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{enclave}">
      <subject_name>CN={enclave}</subject_name>
      <validity>
        <not_before>{not_before}</not_before>
        <not_after>{not_after}</not_after>
      </validity>
      <allow_rule>
        <domains>
          <id_range><min>0</min><max>232</max></id_range>
        </domains>
        <publish>
          <topics>
{publish}          </topics>
        </publish>
        <subscribe>
          <topics>
{subscribe}          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#,
            enclave = self.enclave,
            publish = topics(&self.publish),
            subscribe = topics(&self.subscribe),
        )
    }
}

/// The keystore's governance document (module docs): monitoring open to read, everything
/// else access-controlled and encrypted.
///
/// Protected topics are encrypted at the submessage level (`metadata_protection_kind`
/// ENCRYPT: each DATA, HEARTBEAT and ACKNACK is wrapped whole, payload included, in
/// SEC_PREFIX/SEC_BODY/SEC_POSTFIX), not at the payload level: with
/// `data_protection_kind` ENCRYPT, RustDDS 0.15.1 participants fail to decode each
/// other's payloads ("ring ... 'Unspecified' error") and no sample arrives
/// (docs/security.md, "Measured").
pub fn governance_xml() -> String {
    let rule = |expression: &str, protected: bool| {
        let (flag, kind) = if protected { ("true", "ENCRYPT") } else { ("false", "NONE") };
        format!(
            r#"        <topic_rule>
          <topic_expression>{expression}</topic_expression>
          <enable_discovery_protection>{flag}</enable_discovery_protection>
          <enable_liveliness_protection>{flag}</enable_liveliness_protection>
          <enable_read_access_control>{flag}</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>{kind}</metadata_protection_kind>
          <data_protection_kind>NONE</data_protection_kind>
        </topic_rule>
"#
        )
    };
    let mut rules: String = MONITORING.iter().map(|t| rule(t, false)).collect();
    rules.push_str(&rule("*", true));
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id_range><min>0</min><max>232</max></id_range>
      </domains>
      <allow_unauthenticated_participants>true</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
{rules}      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Mode;
    use std::path::Path;
    use wncs::params::load_scenario;

    fn suite() -> Suite {
        let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/noisy_short.yaml");
        let s = Suite::new(load_scenario(&file, Default::default()).unwrap(), Mode::Lockstep, 10);
        s.with_injector(vec!["/tank1/level".into()], Vec::new())
    }

    /// A proxied topic: its producer may write only `<topic>_raw`, the injector alone the
    /// topic; nobody else writes either, and the readers of the topic may read it.
    #[test]
    fn the_injector_alone_writes_a_proxied_topic() {
        let s = suite();
        let grants: Vec<Grant> = s.roles().iter().map(|&r| Grant::node(&s, r)).collect();
        let writers =
            |t: &str| grants.iter().filter(|g| g.publish.contains(t)).map(|g| g.enclave.as_str()).collect::<Vec<_>>();
        assert_eq!(writers("rt/tank1/level"), ["/fault_injector"]);
        assert_eq!(writers("rt/tank1/level_raw"), ["/tank1"]);
        assert_eq!(writers("rt/pump1/command"), ["/coordinator1"]);
        assert_eq!(writers("rt/fault_injection/command"), Vec::<&str>::new());
        let tank1 = &grants[1];
        assert_eq!(tank1.enclave, "/tank1");
        // The thesis's three tanks in a row 1-3-2: tank 1's one neighbour is tank 3.
        assert!(
            tank1.subscribe.contains("rt/tank3/coupling") && tank1.subscribe.contains("rt/pump1/flow"),
            "{tank1:?}"
        );
        assert!(!tank1.subscribe.contains("rt/tank2/coupling"), "tank 2 is not tank 1's neighbour");
        assert!(tank1.subscribe.contains("rq/tank1/*") && tank1.publish.contains("rr/tank1/*"));
        let injector = grants.iter().find(|g| g.enclave == "/fault_injector").unwrap();
        assert!(
            injector.subscribe.contains("rt/fault_injection/command")
                && injector.subscribe.contains("rt/tank1/level_raw")
        );
    }

    #[test]
    fn operator_and_recorder() {
        let (o, r) = (Grant::operator(), Grant::recorder());
        assert!(o.publish.contains("rt/fault_injection/command") && o.publish.contains("rq/*"));
        assert!(!o.publish.iter().any(|t| t.contains("level")));
        assert!(r.subscribe.contains("rt/*"));
        assert_eq!(r.publish, Grant::new(RECORDER).publish, "the recorder writes nothing but the plumbing");
        let all = Grant::all(&suite());
        assert_eq!(all.len(), suite().roles().len() + 3);
        let composed = all.iter().find(|g| g.enclave == COMPOSED).unwrap();
        assert!(all
            .iter()
            .all(|g| g.enclave == OPERATOR || g.enclave == RECORDER || g.publish.is_subset(&composed.publish)));
    }

    /// The monitoring rules come first (the first matching rule applies) and leave reading
    /// open; the catch-all protects everything else.
    #[test]
    fn governance_opens_monitoring_only() {
        let g = governance_xml();
        let catch_all = g.find("<topic_expression>*</topic_expression>").unwrap();
        for t in MONITORING {
            let at = g.find(&format!("<topic_expression>{t}</topic_expression>")).unwrap();
            assert!(at < catch_all, "{t}");
        }
        let tail = &g[catch_all..];
        assert!(
            tail.contains("<enable_read_access_control>true") && tail.contains("<metadata_protection_kind>ENCRYPT")
        );
        assert_eq!(g.matches("<enable_write_access_control>true").count(), MONITORING.len() + 1);
    }
}
