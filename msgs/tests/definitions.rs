//! The generated types against their `.msg` files and the rosidl package description.

use wncs_msgs::msg::{FaultAlarm, FaultEstimate, Measurement};
use wncs_msgs::{definition, RosMessage, DEFINITIONS, SERVICES};

/// Every nested type a message names is itself generated, so a schema with its full
/// dependency text (rosbag2, issue 7) can always be assembled.
#[test]
fn every_dependency_is_defined() {
    fn check<M: RosMessage>() {
        for d in M::DEPENDENCIES {
            assert!(definition(d).is_some(), "{} uses {d}, which has no definition", M::ros_type_name());
        }
    }
    check::<FaultEstimate>();
    check::<wncs_msgs::diagnostic_msgs::msg::DiagnosticArray>();
    check::<wncs_msgs::rosgraph_msgs::msg::Clock>();
    assert!(DEFINITIONS.len() >= 14, "{}", DEFINITIONS.len());
}

/// Field names and order follow the file (what rosidl's CDR layout depends on).
#[test]
fn fields_follow_the_msg_file() {
    let names: Vec<&str> = FaultEstimate::FIELDS.iter().map(|f| f.0).collect();
    assert_eq!(
        names,
        ["header", "slot", "source", "estimator", "channels", "estimate", "fresh", "gamma", "conditions_ok"]
    );
    assert_eq!(Measurement::FIELDS[3], ("values", "Vec<f64>"));
    assert_eq!(FaultAlarm::RAISED, 1);
}

/// `CMakeLists.txt` hands rosidl exactly the files the crate is generated from.
#[test]
fn cmake_lists_every_msg_and_srv_file() {
    let root = env!("CARGO_MANIFEST_DIR");
    let cmake = std::fs::read_to_string(format!("{root}/CMakeLists.txt")).unwrap();
    for (kind, registry) in [("msg", DEFINITIONS), ("srv", SERVICES)] {
        let mut listed: Vec<String> = cmake
            .lines()
            .filter_map(|l| l.trim().strip_prefix(&format!("\"{kind}/"))?.strip_suffix(&format!(".{kind}\"")))
            .map(String::from)
            .collect();
        let prefix = format!("wncs_msgs/{kind}/");
        let mut generated: Vec<String> =
            registry.iter().filter_map(|(n, _)| n.strip_prefix(&prefix).map(String::from)).collect();
        listed.sort();
        generated.sort();
        assert_eq!(listed, generated, "{kind}");
    }
}

/// A service's request and response follow the two halves of its `.srv` file; a request
/// without fields has rosidl's member for it (one byte in CDR, as rclpy sends it).
#[test]
fn services_follow_the_srv_file() {
    use wncs_msgs::srv::{
        ClearFaultResponse, ListFaultsRequest, ListFaultsResponse, SetFaultRequest, SetFaultResponse,
    };
    let _ = ListFaultsRequest { structure_needs_at_least_one_member: 0 };
    let _ = ListFaultsResponse { faults: Vec::new(), active: Vec::new() };
    let _ = SetFaultRequest { fault: wncs_msgs::msg::FaultInjection::default() };
    let _ = SetFaultResponse { accepted: false, message: String::new() };
    let _ = ClearFaultResponse { cleared: 0, message: String::new() };
    let (_, text) = SERVICES.iter().find(|(n, _)| *n == "wncs_msgs/srv/SetFault").unwrap();
    assert!(text.contains("FaultInjection fault") && text.contains("\n---\n"), "{text}");
}

/// Slot stamps are exact in integer nanoseconds for 1 ms slots.
#[test]
fn slot_stamps() {
    let t = wncs_msgs::slot_stamp(480_001, 0.001);
    assert_eq!((t.sec, t.nanosec), (480, 1_000_000));
}
