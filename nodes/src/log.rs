//! Log levels of the suite's nodes, as ROS 2 has them: every line goes to `/rosout` with
//! its level and the node's name (and to stderr, prefixed with the name), and lines below
//! the node's threshold are dropped. The thresholds come from
//! `--ros-args --log-level [NODE:=]LEVEL` (rcl's syntax: a bare level for every node, the
//! last one given for a node winning), default INFO.

use crate::middleware::Node;
use ros2_client::ros2::LogLevel;
use std::collections::BTreeMap;

/// A threshold per node, and one for the nodes not named.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogLevels {
    default: LogLevel,
    nodes: BTreeMap<String, LogLevel>,
}

impl Default for LogLevels {
    fn default() -> Self {
        LogLevels { default: LogLevel::Info, nodes: BTreeMap::new() }
    }
}

/// `debug`, `info`, `warn`, `error` or `fatal`, in any case (rcl's names).
fn parse_level(s: &str) -> Option<LogLevel> {
    match s.to_ascii_lowercase().as_str() {
        "debug" => Some(LogLevel::Debug),
        "info" => Some(LogLevel::Info),
        "warn" => Some(LogLevel::Warn),
        "error" => Some(LogLevel::Error),
        "fatal" => Some(LogLevel::Fatal),
        _ => None,
    }
}

/// Logs `message` of node `name` at `level` to `/rosout` (`node`'s rosout writer, with
/// the node's name and the level) and to stderr (`[name] message`, the level before the
/// message unless INFO), unless `levels` puts the node's threshold above `level`.
pub fn emit(node: &Node, name: &str, levels: &LogLevels, level: LogLevel, message: &str) {
    if !levels.keeps(name, level) {
        return;
    }
    match level {
        LogLevel::Info => eprintln!("[{name}] {message}"),
        other => eprintln!("[{name}] {}: {message}", level_name(other).to_ascii_uppercase()),
    }
    node.rosout(level, message);
}

/// rcl's name of `level`.
pub fn level_name(level: LogLevel) -> &'static str {
    match level {
        LogLevel::Debug => "debug",
        LogLevel::Info => "info",
        LogLevel::Warn => "warn",
        LogLevel::Error => "error",
        LogLevel::Fatal => "fatal",
    }
}

impl LogLevels {
    /// The thresholds of a `--ros-args` list: `--log-level LEVEL` for every node,
    /// `--log-level NODE:=LEVEL` for one; later entries win.
    ///
    /// # Errors
    /// What is wrong, naming the argument and what is accepted: an unknown level, a
    /// `--log-level` without its value, or another ROS argument (parameter arguments are
    /// taken out before, [`crate::launch::ros_params::RosParams::from_ros_args`]).
    pub fn from_ros_args(args: &[String]) -> Result<Self, String> {
        let mut levels = LogLevels::default();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            if a != "--log-level" {
                return Err(format!(
                    "`{a}` is not supported; the ROS arguments taken are --log-level [NODE:=]LEVEL, \
                     --params-file FILE and -p [NODE:]NAME:=VALUE"
                ));
            }
            let v = it.next().ok_or("--log-level needs a value: [NODE:=]LEVEL")?;
            let (node, level) = match v.split_once(":=") {
                Some((node, level)) => (Some(node), level),
                None => (None, v.as_str()),
            };
            let level = parse_level(level)
                .ok_or_else(|| format!("--log-level {v}: the level must be debug, info, warn, error or fatal"))?;
            match node {
                Some(n) => {
                    levels.nodes.insert(n.to_string(), level);
                }
                None => {
                    levels.default = level;
                    levels.nodes.clear();
                }
            }
        }
        Ok(levels)
    }

    /// The threshold of node `name`.
    pub fn of(&self, name: &str) -> LogLevel {
        self.nodes.get(name).copied().unwrap_or(self.default)
    }

    /// Whether a line at `level` of node `name` is kept.
    pub fn keeps(&self, name: &str, level: LogLevel) -> bool {
        level as u8 >= self.of(name) as u8
    }

    /// The thresholds as `--ros-args` for a child process (none when every node is at the
    /// default INFO).
    pub fn to_ros_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if self.default != LogLevel::Info {
            args.extend(["--log-level".to_string(), level_name(self.default).to_string()]);
        }
        for (node, level) in &self.nodes {
            args.extend(["--log-level".to_string(), format!("{node}:={}", level_name(*level))]);
        }
        if !args.is_empty() {
            args.insert(0, "--ros-args".into());
        }
        args
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn levels_follow_rcl_syntax() {
        let l = LogLevels::from_ros_args(&args("--log-level WARN --log-level supervisor:=debug")).unwrap();
        assert_eq!((l.of("clock"), l.of("supervisor")), (LogLevel::Warn, LogLevel::Debug));
        assert!(!l.keeps("clock", LogLevel::Info) && l.keeps("clock", LogLevel::Error));
        assert!(l.keeps("supervisor", LogLevel::Debug));
        assert_eq!(l.to_ros_args(), args("--ros-args --log-level warn --log-level supervisor:=debug"));
        assert_eq!(LogLevels::from_ros_args(&l.to_ros_args()[1..]).unwrap(), l);
        assert!(LogLevels::default().to_ros_args().is_empty());
        // A bare level after a per-node one applies to every node, as in rcl.
        let l = LogLevels::from_ros_args(&args("--log-level mcu:=error --log-level debug")).unwrap();
        assert_eq!(l.of("mcu"), LogLevel::Debug);
    }

    #[test]
    fn bad_ros_args_say_what_is_accepted() {
        let e = LogLevels::from_ros_args(&args("--log-level loud")).unwrap_err();
        assert!(e.contains("debug, info, warn, error or fatal"), "{e}");
        assert!(LogLevels::from_ros_args(&args("--log-level")).unwrap_err().contains("needs a value"));
        let e = LogLevels::from_ros_args(&args("--remap a:=b")).unwrap_err();
        assert!(e.contains("--remap") && e.contains("--log-level") && e.contains("-p [NODE:]"), "{e}");
    }
}
