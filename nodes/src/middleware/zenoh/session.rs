//! Zenoh sessions and routers as rmw_zenoh configures them (DESIGN.md section 4).
//!
//! A node's session is a peer that connects to the router of its host,
//! `tcp/127.0.0.1:7447` ([`ROUTER`]), learns the other peers from it (gossip scouting) and
//! then talks to them directly; multicast scouting is off, and with
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` `LOCALHOST` (the default) it listens on loopback only,
//! so nothing leaves the machine. Samples are timestamped, as the cache of a TransientLocal
//! publisher needs ([`super::pubsub`]). `ZENOH_SESSION_CONFIG_URI` names a JSON5 file that
//! replaces this configuration, and `ZENOH_CONFIG_OVERRIDE` (`key=value;...`, JSON5 values)
//! changes entries of either, as in rmw_zenoh.
//!
//! A router ([`open_router`], `wncs-node router`) listens on [`ROUTER`] by default; its
//! configuration comes from `ZENOH_ROUTER_CONFIG_URI`, the same overrides, and the
//! endpoints given on its command line. The launcher starts one in its own process for a
//! run when no router answers on [`ROUTER`] ([`ensure_router`]).

use crate::context::{from_env, DiscoveryRange};
use crate::middleware::Context;
use anyhow::{anyhow, Context as _, Result};
use ros2_client::zenoh::ContextOptions;
use std::net::{SocketAddr, TcpStream};
use std::path::Path;
use std::time::Duration;
use wncs::params::InputError;
use zenoh::{Config, Session, Wait};

/// The address of a host's router, rmw_zenoh's default.
pub const ROUTER: &str = "127.0.0.1:7447";

/// Where a setting came from, for its error: the environment variable or the command-line
/// flag that gave it (a bad one is an [`InputError`], exit 2), or this module.
#[derive(Clone, Copy)]
enum Source<'a> {
    /// An environment variable.
    Environment(&'a str),
    /// A command-line flag.
    Flag(&'a str),
    /// This module's own configuration.
    BuiltIn,
}

impl Source<'_> {
    /// The error `message` of a setting from here.
    fn error(self, message: String) -> anyhow::Error {
        match self {
            Source::Environment(var) => InputError::new(Path::new("(environment)"), var, message).into(),
            Source::Flag(flag) => InputError::new(Path::new("(command line)"), flag, message).into(),
            Source::BuiltIn => anyhow!("the built-in Zenoh configuration: {message}"),
        }
    }
}

/// `value` set at `key` of `config`, or an error naming both and where they came from.
fn set(config: &mut Config, key: &str, value: &str, source: Source) -> Result<()> {
    config.insert_json5(key, value).map_err(|e| source.error(format!("`{key}={value}`: {e}")))
}

/// `ZENOH_CONFIG_OVERRIDE`'s `key=value` entries (`;`-separated, JSON5 values) applied to
/// `config`.
fn apply_overrides(config: &mut Config) -> Result<()> {
    let Ok(overrides) = std::env::var("ZENOH_CONFIG_OVERRIDE") else { return Ok(()) };
    for entry in overrides.split(';').map(str::trim).filter(|e| !e.is_empty()) {
        let source = Source::Environment("ZENOH_CONFIG_OVERRIDE");
        let Some((key, value)) = entry.split_once('=') else {
            return Err(source.error(format!("`{entry}` is not key=value (entries are separated by `;`)")));
        };
        set(config, key.trim(), value.trim(), source)?;
    }
    Ok(())
}

/// The configuration file named by environment variable `var`, if it is set.
fn from_file(var: &str) -> Result<Option<Config>> {
    match std::env::var(var) {
        Ok(path) if !path.trim().is_empty() => Config::from_file(path.trim()).map(Some).map_err(|e| {
            Source::Environment(var).error(format!("cannot load the Zenoh configuration `{}`: {e}", path.trim()))
        }),
        _ => Ok(None),
    }
}

/// The listening address of `range`: loopback for `LOCALHOST`, every interface for
/// `SUBNET`.
fn any_address(range: DiscoveryRange) -> &'static str {
    match range {
        DiscoveryRange::Localhost => "127.0.0.1",
        DiscoveryRange::Subnet => "0.0.0.0",
    }
}

/// A node's session configuration (module docs).
pub fn session_config() -> Result<Config> {
    let (_, range) = from_env()?;
    let mut config = match from_file("ZENOH_SESSION_CONFIG_URI")? {
        Some(c) => c,
        None => {
            let mut c = Config::default();
            let source = Source::BuiltIn;
            set(&mut c, "mode", r#""peer""#, source)?;
            set(&mut c, "connect/endpoints", &format!(r#"["tcp/{ROUTER}"]"#), source)?;
            set(&mut c, "listen/endpoints", &format!(r#"["tcp/{}:0"]"#, any_address(range)), source)?;
            set(&mut c, "scouting/multicast/enabled", "false", source)?;
            set(&mut c, "timestamping/enabled", "true", source)?;
            c
        }
    };
    apply_overrides(&mut config)?;
    Ok(config)
}

/// A ros2-client context on a Zenoh session of [`session_config`], in `ROS_DOMAIN_ID`'s
/// domain (the first component of every key expression).
pub fn context() -> Result<Context> {
    let (domain, _) = from_env()?;
    let options = ContextOptions::new().domain_id(domain).zenoh_config(session_config()?);
    let context = ros2_client::zenoh::Context::with_options(options).context("opening the Zenoh session")?;
    Ok(Context::Zenoh(super::Context::new(context)?))
}

/// A router's configuration: `ZENOH_ROUTER_CONFIG_URI`'s file, or listening on `listen`
/// (default [`ROUTER`], on every interface with `ROS_AUTOMATIC_DISCOVERY_RANGE` `SUBNET`),
/// connecting to `connect` (other routers), then `ZENOH_CONFIG_OVERRIDE`.
pub fn router_config(listen: &[String], connect: &[String]) -> Result<Config> {
    let (_, range) = from_env()?;
    let mut config = match from_file("ZENOH_ROUTER_CONFIG_URI")? {
        Some(c) => c,
        None => {
            let source = Source::BuiltIn;
            let mut c = Config::default();
            set(&mut c, "mode", r#""router""#, source)?;
            set(&mut c, "scouting/multicast/enabled", "false", source)?;
            let port = ROUTER.rsplit(':').next().unwrap_or("7447");
            set(&mut c, "listen/endpoints", &format!(r#"["tcp/{}:{port}"]"#, any_address(range)), source)?;
            c
        }
    };
    let quoted = |endpoints: &[String]| serde_json::to_string(endpoints).unwrap_or_default();
    if !listen.is_empty() {
        set(&mut config, "listen/endpoints", &quoted(listen), Source::Flag("--listen"))?;
    }
    if !connect.is_empty() {
        set(&mut config, "connect/endpoints", &quoted(connect), Source::Flag("--connect"))?;
    }
    apply_overrides(&mut config)?;
    Ok(config)
}

/// A Zenoh router of `config`, running on the zenoh crate's own threads until dropped.
pub fn open_router(config: Config) -> Result<Session> {
    zenoh::open(config).wait().map_err(|e| anyhow!("starting the Zenoh router: {e}"))
}

/// A router for the run's nodes, unless one answers on [`ROUTER`] already or the nodes'
/// sessions are configured otherwise (`ZENOH_SESSION_CONFIG_URI`): `None` then (also when
/// another process took [`ROUTER`] between the look and the start). It listens on
/// [`ROUTER`] only; `ZENOH_ROUTER_CONFIG_URI` and `ZENOH_CONFIG_OVERRIDE` are for
/// `wncs-node router`.
pub fn ensure_router() -> Result<Option<Session>> {
    if std::env::var("ZENOH_SESSION_CONFIG_URI").is_ok_and(|v| !v.trim().is_empty()) {
        return Ok(None);
    }
    let address: SocketAddr = ROUTER.parse().map_err(|e| anyhow!("{ROUTER}: {e}"))?;
    if TcpStream::connect_timeout(&address, Duration::from_millis(200)).is_ok() {
        return Ok(None);
    }
    let mut config = Config::default();
    let source = Source::BuiltIn;
    set(&mut config, "mode", r#""router""#, source)?;
    set(&mut config, "scouting/multicast/enabled", "false", source)?;
    set(&mut config, "listen/endpoints", &format!(r#"["tcp/{ROUTER}"]"#), source)?;
    match open_router(config) {
        Ok(router) => Ok(Some(router)),
        Err(_) if TcpStream::connect_timeout(&address, Duration::from_millis(200)).is_ok() => Ok(None),
        Err(e) => Err(e),
    }
}
