//! The DDS participant of a process, scoped as ROS 2 scopes it (DESIGN.md section 4).
//!
//! `ROS_DOMAIN_ID` selects the domain (default 0; ros2-client's `Context::new()` ignores
//! it, so the participant is built here). `ROS_AUTOMATIC_DISCOVERY_RANGE` follows ROS 2:
//! `LOCALHOST` (the default) joins multicast and advertises locators on 127.0.0.1 only, so
//! no run sends discovery traffic beyond the machine; `SUBNET` is the opt-in for
//! multi-host runs; `OFF` is treated as `LOCALHOST` (RustDDS still needs same-host
//! discovery to find the suite's own participants).
//!
//! On loopback, multicast works only if `lo` has the MULTICAST flag, which Linux does not
//! set by default. Without it RustDDS 0.15.1 announces each participant by unicast to the
//! well-known ports of participant ids 0..12 only (its `SPDP_LOCALHOST_PEER_COUNT`), so on
//! one host at most 12 participants find each other, counting every DDS participant
//! (rclpy's too): the suite's 9-11 nodes, one participant each, with a recorder and an
//! rclpy tool can make 13 (a composed suite is one participant), and a node that got id
//! 12 or above may wait for peers for ever (docs/nodes-notes.md).
//! `ip link set lo multicast on` lifts the limit; the network namespaces of the tests,
//! benches and scripts set it, and [`loopback_multicast_hint`] says so when a node waits
//! for peers.

use crate::security::{self, Security};
use anyhow::{bail, Context as _, Result};
use ros2_client::dds::rustdds::DomainParticipantBuilder;
use ros2_client::dds::Context;
use std::net::{IpAddr, Ipv4Addr};

/// Discovery scope of `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// This machine only (loopback).
    Localhost,
    /// Every interface.
    Subnet,
}

/// The domain and range from the environment, with errors naming the variable.
pub fn from_env() -> Result<(u16, DiscoveryRange)> {
    let domain = match std::env::var("ROS_DOMAIN_ID") {
        Ok(v) if !v.trim().is_empty() => match v.trim().parse::<u16>() {
            Ok(d) if d <= 232 => d,
            _ => bail!("ROS_DOMAIN_ID: `{v}` is not a domain id (0..=232)"),
        },
        _ => 0,
    };
    let range = match std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").as_deref().map(str::trim) {
        Err(_) | Ok("") | Ok("LOCALHOST") | Ok("OFF") | Ok("SYSTEM_DEFAULT") => DiscoveryRange::Localhost,
        Ok("SUBNET") => DiscoveryRange::Subnet,
        Ok(v) => bail!("ROS_AUTOMATIC_DISCOVERY_RANGE: `{v}` is not one of LOCALHOST, SUBNET, OFF, SYSTEM_DEFAULT"),
    };
    Ok((domain, range))
}

/// How long after its start a participant has sent its first SPDP announcement:
/// RustDDS 0.15.1 sends it 100 ms after the discovery thread starts, and this leaves
/// 200 ms for a busy host.
///
/// Endpoints created earlier are announced (SEDP) to peers that do not know the
/// participant yet. Fast DDS 3.2 (rclpy's, in the pip wheels) acknowledges those
/// announcements and then drops them, so an rclpy process that is already running when
/// a node starts never sees that node's first writers: its `ros_discovery_info` writer,
/// hence its name in `get_node_names()`, its `/rosout` and its `/parameter_events`.
/// Seen in 3 of 3 suite starts without the wait (3-5 of 10 nodes missing), in none of
/// 6 with it (docs/nodes-notes.md, "Node graph").
const FIRST_ANNOUNCEMENT: std::time::Duration = std::time::Duration::from_millis(300);

/// A ros2-client context on its own participant, scoped by the environment, without
/// security.
pub fn context() -> Result<Context> {
    secured_context(None, "/")
}

/// A ros2-client context on its own participant, scoped by the environment, secured
/// with the credentials of its enclave when `security` is given ([`security::configure`];
/// `enclave` is its own, which `ROS_SECURITY_ENCLAVE_OVERRIDE` overrides).
pub fn secured_context(security: Option<&Security>, enclave: &str) -> Result<Context> {
    let (domain, range) = from_env()?;
    let mut builder = DomainParticipantBuilder::new(domain);
    if range == DiscoveryRange::Localhost {
        builder = builder.with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)]);
    }
    if let Some(s) = security {
        let enclave = s.enclave(enclave);
        builder = security::configure(builder, s, enclave)?;
    }
    let participant = builder.build().with_context(|| format!("creating the DDS participant in domain {domain}"))?;
    // ros2-client creates its first writers (ros_discovery_info, /parameter_events,
    // /rosout) with the context: wait until the participant has announced itself.
    std::thread::sleep(FIRST_ANNOUNCEMENT);
    Context::from_domain_participant(participant).context("creating the ROS 2 context")
}

/// `lo`'s MULTICAST flag (`IFF_MULTICAST`) as `/sys/class/net/lo/flags` reports it.
const IFF_MULTICAST: u32 = 0x1000;

/// A hint for a node still waiting for peers when discovery is `LOCALHOST` and `lo` lacks
/// the MULTICAST flag (module docs: then at most 12 participants of this host find each
/// other); `None` when that is not the case or the flag cannot be read.
pub fn loopback_multicast_hint() -> Option<&'static str> {
    if !matches!(from_env(), Ok((_, DiscoveryRange::Localhost))) {
        return None;
    }
    let flags = std::fs::read_to_string("/sys/class/net/lo/flags").ok()?;
    let flags = u32::from_str_radix(flags.trim().strip_prefix("0x")?, 16).ok()?;
    (flags & IFF_MULTICAST == 0).then_some(
        "lo has no MULTICAST flag, so RustDDS finds at most 12 participants on this host \
         (`ip link set lo multicast on` lifts that; see wncs_nodes::context)",
    )
}
