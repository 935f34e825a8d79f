//! QoS profiles as rosbag2 stores them (metadata version 9).
//!
//! rosbag2 (`rosbag2_storage/src/rosbag2_storage/qos.cpp`, `serialize_rclcpp_qos_vector`)
//! writes the offered QoS profiles of a topic as a YAML sequence of maps, the policies as the
//! lower-case names of `rmw_qos_*_policy_to_str` from version 9 on (integers before), the
//! durations as `{sec, nsec}`; the text goes into the MCAP channel metadata key
//! `offered_qos_profiles`, and the same sequence (as YAML, not as a string) into
//! `metadata.yaml`. [`render_qos_profiles`] produces that text the way yaml-cpp's emitter does.

use std::fmt::Write as _;

/// `rmw_qos_history_policy_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum History {
    /// `system_default`.
    SystemDefault,
    /// `keep_last`: keep `depth` samples.
    KeepLast,
    /// `keep_all`.
    KeepAll,
    /// `unknown`.
    Unknown,
}

/// `rmw_qos_reliability_policy_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reliability {
    /// `system_default`.
    SystemDefault,
    /// `reliable`.
    Reliable,
    /// `best_effort`.
    BestEffort,
    /// `unknown`.
    Unknown,
    /// `best_available`.
    BestAvailable,
}

/// `rmw_qos_durability_policy_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Durability {
    /// `system_default`.
    SystemDefault,
    /// `transient_local`.
    TransientLocal,
    /// `volatile`.
    Volatile,
    /// `unknown`.
    Unknown,
    /// `best_available`.
    BestAvailable,
}

/// `rmw_qos_liveliness_policy_t`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveliness {
    /// `system_default`.
    SystemDefault,
    /// `automatic`.
    Automatic,
    /// `manual_by_topic`.
    ManualByTopic,
    /// `unknown`.
    Unknown,
    /// `best_available`.
    BestAvailable,
}

impl History {
    fn as_str(self) -> &'static str {
        match self {
            History::SystemDefault => "system_default",
            History::KeepLast => "keep_last",
            History::KeepAll => "keep_all",
            History::Unknown => "unknown",
        }
    }
}

impl Reliability {
    fn as_str(self) -> &'static str {
        match self {
            Reliability::SystemDefault => "system_default",
            Reliability::Reliable => "reliable",
            Reliability::BestEffort => "best_effort",
            Reliability::Unknown => "unknown",
            Reliability::BestAvailable => "best_available",
        }
    }
}

impl Durability {
    fn as_str(self) -> &'static str {
        match self {
            Durability::SystemDefault => "system_default",
            Durability::TransientLocal => "transient_local",
            Durability::Volatile => "volatile",
            Durability::Unknown => "unknown",
            Durability::BestAvailable => "best_available",
        }
    }
}

impl Liveliness {
    fn as_str(self) -> &'static str {
        match self {
            Liveliness::SystemDefault => "system_default",
            Liveliness::Automatic => "automatic",
            Liveliness::ManualByTopic => "manual_by_topic",
            Liveliness::Unknown => "unknown",
            Liveliness::BestAvailable => "best_available",
        }
    }
}

/// `rmw_time_t`: seconds and nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QosDuration {
    /// Seconds.
    pub sec: u64,
    /// Nanoseconds.
    pub nsec: u64,
}

impl QosDuration {
    /// `RMW_DURATION_INFINITE` as rosbag2 records it: `{sec: 9223372036, nsec: 854775807}`.
    pub const INFINITE: QosDuration = QosDuration { sec: 9_223_372_036, nsec: 854_775_807 };
    /// `RMW_DURATION_UNSPECIFIED`: `{sec: 0, nsec: 0}`.
    pub const UNSPECIFIED: QosDuration = QosDuration { sec: 0, nsec: 0 };
}

/// One offered QoS profile, the fields of `rmw_qos_profile_t` that rosbag2 records.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QosProfile {
    /// History policy.
    pub history: History,
    /// Depth (for `keep_last`).
    pub depth: u64,
    /// Reliability policy.
    pub reliability: Reliability,
    /// Durability policy.
    pub durability: Durability,
    /// Deadline.
    pub deadline: QosDuration,
    /// Lifespan.
    pub lifespan: QosDuration,
    /// Liveliness policy.
    pub liveliness: Liveliness,
    /// Liveliness lease duration.
    pub liveliness_lease_duration: QosDuration,
    /// `avoid_ros_namespace_conventions`.
    pub avoid_ros_namespace_conventions: bool,
}

impl QosProfile {
    /// A publisher's profile as an rmw layer reports it for `keep_last(depth)`, volatile,
    /// automatic liveliness, infinite deadline/lifespan/lease (what rosbag2 records for an
    /// rclcpp publisher with default QoS apart from reliability).
    pub fn keep_last(depth: u64, reliability: Reliability) -> Self {
        QosProfile {
            history: History::KeepLast,
            depth,
            reliability,
            durability: Durability::Volatile,
            deadline: QosDuration::INFINITE,
            lifespan: QosDuration::INFINITE,
            liveliness: Liveliness::Automatic,
            liveliness_lease_duration: QosDuration::INFINITE,
            avoid_ros_namespace_conventions: false,
        }
    }
}

/// The offered QoS profiles as rosbag2 v9 serialises them (yaml-cpp block style, keys in
/// rosbag2's order, no trailing newline); `""` for an empty list, as rosbag2 stores no
/// profiles.
///
/// ```
/// use wncs_bag::{render_qos_profiles, QosProfile, Reliability};
/// let text = render_qos_profiles(&[QosProfile::keep_last(10, Reliability::Reliable)]);
/// assert!(text.starts_with("- history: keep_last\n  depth: 10\n  reliability: reliable\n"));
/// assert!(text.ends_with("  avoid_ros_namespace_conventions: false"));
/// ```
pub fn render_qos_profiles(profiles: &[QosProfile]) -> String {
    let mut out = String::new();
    for p in profiles {
        let duration = |out: &mut String, key: &str, d: QosDuration| {
            let _ = write!(out, "\n  {key}:\n    sec: {}\n    nsec: {}", d.sec, d.nsec);
        };
        if !out.is_empty() {
            out.push('\n');
        }
        let _ = write!(
            out,
            "- history: {}\n  depth: {}\n  reliability: {}\n  durability: {}",
            p.history.as_str(),
            p.depth,
            p.reliability.as_str(),
            p.durability.as_str()
        );
        duration(&mut out, "deadline", p.deadline);
        duration(&mut out, "lifespan", p.lifespan);
        let _ = write!(out, "\n  liveliness: {}", p.liveliness.as_str());
        duration(&mut out, "liveliness_lease_duration", p.liveliness_lease_duration);
        let _ = write!(out, "\n  avoid_ros_namespace_conventions: {}", p.avoid_ros_namespace_conventions);
    }
    out
}
