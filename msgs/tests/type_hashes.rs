//! `RosMessage::TYPE_HASH` of every generated type against the REP 2011 hashes rosidl
//! (rosidl_generator_type_description) computed for the same types: the fixture
//! `tests/data/type_hashes.json`, made from the rosidl build of `msgs/` and the ROS 2
//! wheels' type descriptions by `tests/data/make_type_hashes.py` (and checked against a
//! fresh rosidl build by `tests/python/test_msgs.py`). Services included: their hashes are of
//! rosidl's service description, with the request, response and event messages it derives.

use std::collections::BTreeMap;

use wncs_msgs::{type_hash, RosMessage, RosService, DEFINITIONS, SERVICES, TYPE_HASHES};

/// The fixture: `pkg/msg/Type` -> `RIHS01_...`.
fn rosidl_hashes() -> BTreeMap<String, String> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/type_hashes.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// `TYPE_HASHES` is made of the `TYPE_HASH` consts of the generated types, so this covers
/// every one of them.
#[test]
fn every_type_hash_is_rosidls() {
    let expected = rosidl_hashes();
    let mut wrong = Vec::new();
    for (name, hash) in TYPE_HASHES {
        match expected.get(*name) {
            Some(e) if e == hash => {}
            e => wrong.push(format!("{name}: generated {hash}, rosidl {e:?}")),
        }
    }
    assert!(wrong.is_empty(), "type hashes differ from rosidl's:\n{}", wrong.join("\n"));
}

/// The fixture lists exactly the generated types: none is missing (and so unchecked), none
/// is stale. A service counts as itself, its request, its response and its event.
#[test]
fn the_fixture_covers_every_generated_type() {
    let fixture: Vec<String> = rosidl_hashes().into_keys().collect();
    let mut generated: Vec<String> = DEFINITIONS.iter().map(|(n, _)| n.to_string()).collect();
    for (service, _) in SERVICES {
        generated.extend(["", "_Request", "_Response", "_Event"].map(|part| format!("{service}{part}")));
    }
    generated.sort();
    let mut hashed: Vec<String> = TYPE_HASHES.iter().map(|(n, _)| n.to_string()).collect();
    hashed.sort();
    assert_eq!(hashed, generated, "TYPE_HASHES and DEFINITIONS list different types");
    assert_eq!(fixture, generated, "tests/data/type_hashes.json (rerun make_type_hashes.py)");
    assert!(generated.len() >= 26, "{}", generated.len());
}

/// Each service's consts are the ones the registry and `type_hash()` give.
#[test]
fn service_consts_and_lookup() {
    fn check<S: RosService>() {
        let name = S::ros_type_name();
        let parts = [
            ("", S::TYPE_HASH),
            ("_Request", S::REQUEST_TYPE_HASH),
            ("_Response", S::RESPONSE_TYPE_HASH),
            ("_Event", S::EVENT_TYPE_HASH),
        ];
        for (part, hash) in parts {
            assert_eq!(type_hash(&format!("{name}{part}")), Some(hash), "{name}{part}");
        }
        assert!(SERVICES.contains(&(name.as_str(), S::DEFINITION)), "{name}");
    }
    check::<wncs_msgs::srv::ListFaults>();
    check::<wncs_msgs::srv::SetFault>();
    check::<wncs_msgs::srv::ClearFault>();
}

/// The trait const, the registry and `type_hash()` agree, and the format is REP 2011's.
#[test]
fn trait_consts_and_lookup() {
    fn check<M: RosMessage>() {
        let name = M::ros_type_name();
        assert_eq!(type_hash(&name), Some(M::TYPE_HASH), "{name}");
        let hex = M::TYPE_HASH.strip_prefix("RIHS01_").unwrap_or_else(|| panic!("{name}: {}", M::TYPE_HASH));
        assert!(hex.len() == 64 && hex.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)), "{hex}");
    }
    check::<wncs_msgs::msg::FaultEstimate>();
    check::<wncs_msgs::msg::SlotTick>();
    check::<wncs_msgs::std_msgs::msg::Header>();
    check::<wncs_msgs::builtin_interfaces::msg::Time>();
    check::<wncs_msgs::rosgraph_msgs::msg::Clock>();
    check::<wncs_msgs::diagnostic_msgs::msg::DiagnosticArray>();
    assert_eq!(type_hash("wncs_msgs/msg/NoSuchType"), None);
    // The well-known value of std_msgs/msg/Header (ROS 2 Iron and later).
    assert_eq!(
        wncs_msgs::std_msgs::msg::Header::TYPE_HASH,
        "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01"
    );
}
