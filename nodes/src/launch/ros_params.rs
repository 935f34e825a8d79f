//! Parameter overrides as ROS 2 gives them: `--ros-args --params-file F.yaml` (the
//! `ros__parameters` layout: a node's name, with or without its leading `/`, or `/**` for
//! every node, then `ros__parameters:` and the values, nested maps joined with `.`) and
//! `-p [NODE:]NAME:=VALUE`; a launch file's `parameters: FILE` comes first. Later entries
//! win; every `-p` comes after every file, as in rcl.
//!
//! [`super::Launch::load`] applies them to the declared parameters of the suite's nodes
//! ([`crate::node::parameters`]): a name no node declares, a node the suite does not have,
//! a value of another type or out of range, or a new value for a read-only parameter is an
//! [`InputError`] naming the file (or `-p`) and the key.

use crate::runtime::Value;
use std::path::{Path, PathBuf};
use wncs::params::{read_yaml, InputError};

/// Where an override was given: a parameter file, or a `-p` on the command line.
#[derive(Debug, Clone, PartialEq)]
pub enum Source {
    File(PathBuf),
    CommandLine,
}

/// One parameter override.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The node it is for; `None`: every node (`/**`, or a `-p` without `NODE:`).
    pub node: Option<String>,
    pub name: String,
    pub value: Value,
    pub source: Source,
    /// The key as the source spells it (`supervisor.ros__parameters.sensor_threshold`).
    pub key: String,
}

impl Override {
    /// The error `message` about this override, naming its source and key.
    pub fn error(&self, message: impl std::fmt::Display) -> InputError {
        match &self.source {
            Source::File(f) => InputError::new(f, &self.key, message),
            Source::CommandLine => InputError::new(Path::new("(command line)"), format!("-p {}", self.key), message),
        }
    }

    /// Whether it applies to node `name`.
    pub fn is_for(&self, name: &str) -> bool {
        self.node.as_deref().is_none_or(|n| n == name)
    }
}

/// The overrides of a run, in the order they apply.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosParams {
    /// `--params-file` files, in order (absolute, for the launcher's children).
    pub files: Vec<PathBuf>,
    /// `-p` arguments as given.
    pub params: Vec<String>,
}

impl RosParams {
    /// Takes `--params-file FILE` and `-p`/`--param [NODE:]NAME:=VALUE` out of a
    /// `--ros-args` list; the rest of it. Files are made absolute.
    ///
    /// # Errors
    /// An option without its value.
    pub fn from_ros_args(args: &[String]) -> Result<(RosParams, Vec<String>), String> {
        let mut params = RosParams::default();
        let mut rest = Vec::new();
        let mut it = args.iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--params-file" => {
                    let f = it.next().ok_or("--params-file needs a file")?;
                    params.files.push(std::path::absolute(f).map_err(|e| format!("--params-file {f}: {e}"))?);
                }
                "-p" | "--param" => {
                    params.params.push(it.next().ok_or(format!("{a} needs [NODE:]NAME:=VALUE"))?.clone())
                }
                _ => rest.push(a.clone()),
            }
        }
        Ok((params, rest))
    }

    /// The overrides of `launch_file`'s `parameters:` file (if any), then of the
    /// `--params-file` files, then of the `-p` arguments.
    ///
    /// # Errors
    /// [`InputError`] naming the file and key (or the `-p`) of the first bad entry.
    pub fn overrides(&self, launch_file: Option<&Path>) -> Result<Vec<Override>, InputError> {
        let mut all = Vec::new();
        for f in launch_file.into_iter().chain(self.files.iter().map(PathBuf::as_path)) {
            all.extend(read_file(f)?);
        }
        for p in &self.params {
            all.push(parse_param(p)?);
        }
        Ok(all)
    }

    /// As `--ros-args` entries for a child process.
    pub fn to_ros_args(&self) -> Vec<String> {
        let files = self.files.iter().flat_map(|f| ["--params-file".to_string(), f.display().to_string()]);
        files.chain(self.params.iter().flat_map(|p| ["-p".to_string(), p.clone()])).collect()
    }
}

/// The overrides of parameter file `file`.
///
/// # Errors
/// [`InputError`] naming `file` and the key that is not of the layout or not a value.
pub fn read_file(file: &Path) -> Result<Vec<Override>, InputError> {
    let doc: serde_json::Value = read_yaml(file)?;
    let bad = |key: &str, m: &str| InputError::new(file, key, m);
    let nodes = doc
        .as_object()
        .ok_or_else(|| bad("(yaml)", "a parameter file maps node names (or /**) to `ros__parameters`"))?;
    let mut out = Vec::new();
    for (node_key, body) in nodes {
        let node = match node_key.as_str() {
            "/**" => None,
            n => Some(n.strip_prefix('/').unwrap_or(n).to_string()),
        };
        let params = body
            .as_object()
            .and_then(|b| b.get("ros__parameters"))
            .filter(|_| body.as_object().is_some_and(|b| b.len() == 1))
            .ok_or_else(|| bad(node_key, "holds `ros__parameters:` and nothing else"))?;
        let prefix = format!("{node_key}.ros__parameters");
        flatten(params, "", &mut |name, v| {
            let key = format!("{prefix}.{name}");
            let value = value_of(v).map_err(|m| InputError::new(file, &key, m))?;
            out.push(Override { node: node.clone(), name, value, source: Source::File(file.to_path_buf()), key });
            Ok(())
        })
        .map_err(|e: InputError| e)?;
    }
    Ok(out)
}

/// Calls `each` with every leaf of `v` and its name (`a.b.c` for nested maps).
fn flatten(
    v: &serde_json::Value,
    prefix: &str,
    each: &mut dyn FnMut(String, &serde_json::Value) -> Result<(), InputError>,
) -> Result<(), InputError> {
    match v.as_object() {
        Some(map) => {
            for (k, child) in map {
                let name = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(child, &name, each)?;
            }
            Ok(())
        }
        None => each(prefix.to_string(), v),
    }
}

/// A YAML value as a parameter value: a bool, an integer, a double, a string or a list of
/// strings.
fn value_of(v: &serde_json::Value) -> Result<Value, String> {
    use serde_json::Value as J;
    match v {
        J::Bool(b) => Ok(Value::Bool(*b)),
        J::Number(n) => match n.as_i64() {
            Some(i) if !n.is_f64() => Ok(Value::Integer(i)),
            _ => n.as_f64().map(Value::Double).ok_or_else(|| format!("{n} is not a parameter value")),
        },
        J::String(s) => Ok(Value::Text(s.clone())),
        J::Array(a) => a
            .iter()
            .map(|e| {
                e.as_str().map(str::to_string).ok_or_else(|| format!("{e} in a list: only lists of strings are taken"))
            })
            .collect::<Result<_, _>>()
            .map(Value::Texts),
        J::Null => Err("has no value".into()),
        J::Object(_) => unreachable!("flattened"),
    }
}

/// `[NODE:]NAME:=VALUE` as an override; the value reads as rcl reads it for the types
/// taken here: `true`/`false`, a number (with a `.` or an exponent: a double), a list
/// `["a", "b"]`, else a string.
///
/// # Errors
/// [`InputError`] naming the `-p` when it is not of that form.
pub fn parse_param(arg: &str) -> Result<Override, InputError> {
    let bad = |m: &str| InputError::new(Path::new("(command line)"), format!("-p {arg}"), m);
    let (target, text) = arg.split_once(":=").ok_or_else(|| bad("is not [NODE:]NAME:=VALUE"))?;
    let (node, name) = match target.split_once(':') {
        Some((n, p)) => (Some(n.strip_prefix('/').unwrap_or(n).to_string()), p),
        None => (None, target),
    };
    if name.is_empty() || node.as_deref() == Some("") {
        return Err(bad("is not [NODE:]NAME:=VALUE"));
    }
    let value = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(v) => value_of(&v).map_err(|m| bad(&m))?,
        Err(_) => Value::Text(text.to_string()),
    };
    Ok(Override { node, name: name.to_string(), value, source: Source::CommandLine, key: arg.to_string() })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn file(text: &str) -> (tempfile::TempDir, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("p.yaml");
        std::fs::write(&f, text).unwrap();
        (dir, f)
    }

    #[test]
    fn a_file_in_the_ros_layout_gives_one_override_per_leaf() {
        let (_d, f) = file(
            "/supervisor:\n  ros__parameters:\n    sensor_threshold: 0.01\n    persistence_s: 2.0\n\
             /**:\n  ros__parameters:\n    noise:\n      seed: 7\n    use_sim_time: false\n",
        );
        let o = read_file(&f).unwrap();
        let got: Vec<_> = o.iter().map(|o| (o.node.clone(), o.name.as_str(), o.value.clone())).collect();
        assert!(got.contains(&(Some("supervisor".into()), "sensor_threshold", Value::Double(0.01))));
        assert!(got.contains(&(None, "noise.seed", Value::Integer(7))));
        assert!(got.contains(&(None, "use_sim_time", Value::Bool(false))));
        let seed = o.iter().find(|o| o.name == "noise.seed").unwrap();
        assert_eq!(seed.key, "/**.ros__parameters.noise.seed");
        assert!(seed.is_for("tank1") && o[0].is_for("supervisor"));
    }

    #[test]
    fn a_file_not_in_the_layout_is_refused_with_the_key() {
        let (_d, f) = file("supervisor:\n  sensor_threshold: 0.01\n");
        let e = read_file(&f).unwrap_err().to_string();
        assert!(e.contains("supervisor") && e.contains("ros__parameters"), "{e}");
        let (_d, f) = file("supervisor:\n  ros__parameters:\n    t: [1, 2]\n");
        let e = read_file(&f).unwrap_err().to_string();
        assert!(e.contains("supervisor.ros__parameters.t") && e.contains("lists of strings"), "{e}");
    }

    #[test]
    fn dash_p_reads_node_name_and_value() {
        let o = parse_param("supervisor:sensor_threshold:=0.005").unwrap();
        assert_eq!(
            (o.node.as_deref(), o.name.as_str(), o.value),
            (Some("supervisor"), "sensor_threshold", Value::Double(0.005))
        );
        assert_eq!(parse_param("periods:=600").unwrap().value, Value::Integer(600));
        assert_eq!(parse_param("mode:=lockstep").unwrap().value, Value::Text("lockstep".into()));
        let e = parse_param("sensor_threshold=0.1").unwrap_err().to_string();
        assert!(e.contains("-p sensor_threshold=0.1") && e.contains("NAME:=VALUE"), "{e}");
    }

    #[test]
    fn files_then_dash_p_and_back_to_ros_args() {
        let (_d, f) = file("/supervisor:\n  ros__parameters:\n    sensor_threshold: 0.01\n");
        let r = RosParams { files: vec![f.clone()], params: vec!["supervisor:sensor_threshold:=0.03".into()] };
        let o = r.overrides(None).unwrap();
        assert_eq!(o.iter().map(|o| o.value.clone()).collect::<Vec<_>>(), [Value::Double(0.01), Value::Double(0.03)]);
        assert_eq!(
            r.to_ros_args(),
            ["--params-file", f.to_str().unwrap(), "-p", "supervisor:sensor_threshold:=0.03"].map(String::from)
        );
    }
}
