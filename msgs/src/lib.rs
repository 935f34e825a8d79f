//! `wncs_msgs`: the Rust side of the ROS 2 interface package of the same name
//! (DESIGN.md section 5).
//!
//! The types are generated at build time from `msg/*.msg` and `srv/*.srv` (and, for the
//! standard interfaces the nodes use, from `ros_interfaces/<package>/msg/*.msg`) by
//! `build.rs`, so the interface files are the single source of truth: field names, types
//! and order here are those of the files, which is what makes the CDR bytes match rosidl's.
//! A service `srv/SetFault.srv` becomes [`srv::SetFault`] ([`RosService`]) with the structs
//! `srv::SetFaultRequest` and `srv::SetFaultResponse` (rosidl's `SetFault_Request` and
//! `SetFault_Response`).
//!
//! ```
//! use wncs_msgs::{msg::FaultEstimate, RosMessage};
//! assert_eq!(FaultEstimate::dds_type_name(), "wncs_msgs::msg::dds_::FaultEstimate_");
//! assert!(FaultEstimate::DEFINITION.contains("float64[] estimate"));
//! ```

include!(concat!(env!("OUT_DIR"), "/generated.rs"));

/// What every interface type is: a value the CDR codec writes and reads, shared between
/// threads.
pub trait Payload:
    serde::Serialize + serde::de::DeserializeOwned + Clone + std::fmt::Debug + PartialEq + Default + Send + Sync + 'static
{
}

impl<T> Payload for T where
    T: serde::Serialize
        + serde::de::DeserializeOwned
        + Clone
        + std::fmt::Debug
        + PartialEq
        + Default
        + Send
        + Sync
        + 'static
{
}

/// What every generated message knows about itself.
pub trait RosMessage: Payload {
    /// The interface package, e.g. `wncs_msgs`.
    const PACKAGE: &'static str;
    /// The message name, e.g. `FaultEstimate`.
    const NAME: &'static str;
    /// The `.msg` text, verbatim.
    const DEFINITION: &'static str;
    /// `pkg/msg/Type` of each nested message type, in order of first use.
    const DEPENDENCIES: &'static [&'static str];
    /// `(field name, Rust type)` in declaration order.
    const FIELDS: &'static [(&'static str, &'static str)];
    /// The ROS 2 type description hash of the type (REP 2011, "ROS 2 Interface Hashing
    /// Standard" version 1): `RIHS01_` and 64 lowercase hex digits, the SHA-256 of the JSON
    /// of the type's `type_description_interfaces/msg/TypeDescription` (the type and every
    /// type it references, without default values), computed by `build.rs` exactly as
    /// rosidl_generator_type_description does, so it equals the hash rosidl-built peers
    /// announce in their discovery data (`USER_DATA` `typehash=`) and rosbag2 records.
    const TYPE_HASH: &'static str;

    /// `pkg/msg/Type`, the name ROS 2 tools print.
    fn ros_type_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name rmw implementations register: `pkg::msg::dds_::Type_`.
    fn dds_type_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }
}

/// What every generated service knows about itself (`srv/<Name>.srv`).
///
/// ```
/// use wncs_msgs::{srv::SetFault, type_hash, RosService};
/// assert_eq!(SetFault::ros_type_name(), "wncs_msgs/srv/SetFault");
/// assert_eq!(SetFault::dds_request_type_name(), "wncs_msgs::srv::dds_::SetFault_Request_");
/// assert_eq!(type_hash("wncs_msgs/srv/SetFault_Response"), Some(SetFault::RESPONSE_TYPE_HASH));
/// ```
pub trait RosService {
    /// The request (`<Name>_Request` in ROS 2).
    type Request: Payload;
    /// The response (`<Name>_Response` in ROS 2).
    type Response: Payload;
    /// The interface package, e.g. `wncs_msgs`.
    const PACKAGE: &'static str;
    /// The service name, e.g. `SetFault`.
    const NAME: &'static str;
    /// The `.srv` text, verbatim.
    const DEFINITION: &'static str;
    /// The REP 2011 type hash of the service (as [`RosMessage::TYPE_HASH`]: rosidl hashes
    /// a service as a type with the fields `request_message`, `response_message` and
    /// `event_message`).
    const TYPE_HASH: &'static str;
    /// The type hash of `<Name>_Request`.
    const REQUEST_TYPE_HASH: &'static str;
    /// The type hash of `<Name>_Response`.
    const RESPONSE_TYPE_HASH: &'static str;
    /// The type hash of `<Name>_Event` (what service introspection publishes).
    const EVENT_TYPE_HASH: &'static str;

    /// `pkg/srv/Type`, the name ROS 2 tools print.
    fn ros_type_name() -> String {
        format!("{}/srv/{}", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name of the request: `pkg::srv::dds_::Type_Request_`.
    fn dds_request_type_name() -> String {
        format!("{}::srv::dds_::{}_Request_", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name of the response: `pkg::srv::dds_::Type_Response_`.
    fn dds_response_type_name() -> String {
        format!("{}::srv::dds_::{}_Response_", Self::PACKAGE, Self::NAME)
    }
}

/// The `.msg` text of `pkg/msg/Type`, if the crate has it.
pub fn definition(full_name: &str) -> Option<&'static str> {
    DEFINITIONS.iter().find(|(n, _)| *n == full_name).map(|(_, t)| *t)
}

/// The REP 2011 type hash ([`RosMessage::TYPE_HASH`], `RIHS01_...`) of `pkg/msg/Type`, or
/// of a service `pkg/srv/Type` and its `_Request`, `_Response` and `_Event`
/// ([`RosService`]), if the crate has the type.
///
/// ```
/// use wncs_msgs::{std_msgs::msg::Header, type_hash, RosMessage};
/// assert_eq!(type_hash("std_msgs/msg/Header"), Some(Header::TYPE_HASH));
/// assert!(Header::TYPE_HASH.starts_with("RIHS01_") && Header::TYPE_HASH.len() == 7 + 64);
/// assert_eq!(type_hash("std_msgs/msg/String"), None);
/// ```
pub fn type_hash(full_name: &str) -> Option<&'static str> {
    TYPE_HASHES.iter().find(|(n, _)| *n == full_name).map(|(_, h)| *h)
}

impl builtin_interfaces::msg::Time {
    /// The stamp `ns` nanoseconds after the epoch (the seconds saturate at `i32::MAX`,
    /// the year 2038 of ROS 2's `int32 sec`).
    ///
    /// ```
    /// use wncs_msgs::builtin_interfaces::msg::Time;
    /// assert_eq!(Time::from_nanos(2_500_000_001), Time { sec: 2, nanosec: 500_000_001 });
    /// ```
    pub fn from_nanos(ns: u128) -> Self {
        let sec = i32::try_from(ns / 1_000_000_000).unwrap_or(i32::MAX);
        builtin_interfaces::msg::Time { sec, nanosec: (ns % 1_000_000_000) as u32 }
    }
}

/// Slot time as a ROS 2 stamp: `slot * t_slot` seconds of sim time (DESIGN.md section 3).
pub fn slot_stamp(slot: u64, t_slot: f64) -> builtin_interfaces::msg::Time {
    builtin_interfaces::msg::Time::from_nanos((slot as f64 * t_slot * 1e9).round() as u128)
}

/// A header stamped with slot time.
pub fn slot_header(slot: u64, t_slot: f64, frame_id: &str) -> std_msgs::msg::Header {
    std_msgs::msg::Header { stamp: slot_stamp(slot, t_slot), frame_id: frame_id.to_string() }
}

/// The schema text rosbag2 stores for `pkg/msg/Type` (`ros2msg` encoding): the type's
/// `.msg` text, then every message type it uses, directly or through others (depth first,
/// each once), after a line of 80 `=` and `MSG: pkg/Type`. `None` if the crate lacks one of
/// the types.
///
/// ```
/// let s = wncs_msgs::ros2msg_schema("std_msgs/msg/Header").unwrap();
/// assert!(s.starts_with("builtin_interfaces/Time stamp\n"));
/// assert!(s.contains(&format!("{}\nMSG: builtin_interfaces/Time\nint32 sec\n", "=".repeat(80))));
/// ```
pub fn ros2msg_schema(full_name: &str) -> Option<String> {
    /// `pkg/msg/Type` of the nested message types of the fields of `text` (package `pkg`).
    fn nested(pkg: &str, text: &str) -> Vec<String> {
        text.lines()
            .filter_map(|line| line.split('#').next()?.split_whitespace().next())
            .map(|t| t.split('[').next().unwrap_or(t))
            .filter_map(|t| match t.split_once('/') {
                Some((p, name)) => Some(format!("{p}/msg/{name}")),
                None => t.chars().next().is_some_and(|c| c.is_ascii_uppercase()).then(|| format!("{pkg}/msg/{t}")),
            })
            .collect()
    }
    fn visit(name: &str, seen: &mut Vec<String>) -> Option<()> {
        let pkg = name.split('/').next()?;
        for dep in nested(pkg, definition(name)?) {
            if !seen.contains(&dep) {
                seen.push(dep.clone());
                visit(&dep, seen)?;
            }
        }
        Some(())
    }
    let mut deps = Vec::new();
    visit(full_name, &mut deps)?;
    let mut out = definition(full_name)?.to_string();
    for dep in &deps {
        let short = dep.replace("/msg/", "/");
        out.push_str(&format!("{}\nMSG: {short}\n{}", "=".repeat(80), definition(dep)?));
    }
    Some(out)
}
