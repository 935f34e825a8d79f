//! `metadata.yaml`: rosbag2's bag description (version 9), written and parsed, and
//! [`BagInfo`], its in-memory form with a `ros2 bag info` [`Display`](std::fmt::Display).
//!
//! rosbag2 (`rosbag2_storage/include/rosbag2_storage/yaml.hpp`) emits, through yaml-cpp, the
//! map `rosbag2_bagfile_information` with the keys in this order: `version`,
//! `storage_identifier`, `duration{nanoseconds}`, `starting_time{nanoseconds_since_epoch}`,
//! `message_count`, `topics_with_message_count[{topic_metadata{name, type,
//! serialization_format, offered_qos_profiles, type_description_hash}, message_count}]`,
//! `compression_format`, `compression_mode`, `relative_file_paths`, `files[{path,
//! starting_time, duration, message_count}]`, `custom_data`, `ros_distro`. From version 9 on
//! `offered_qos_profiles` is a YAML sequence (before, a string holding YAML). The MCAP storage
//! plugin stores the same map, without the outer key, in the file's Metadata record `rosbag2`
//! under `serialized_metadata`.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::error::BagError;

/// The rosbag2 metadata version this crate writes (Jazzy and later).
pub const METADATA_VERSION: u32 = 9;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic name, e.g. `/estimate`.
    pub name: String,
    /// ROS type, e.g. `wncs_msgs/msg/FaultEstimate`.
    pub type_name: String,
    /// `cdr` for ROS 2.
    pub serialization_format: String,
    /// The offered QoS profiles as YAML text (rosbag2 v9 form; empty if none recorded).
    pub offered_qos_profiles: String,
    /// `RIHS01_<64 hex>` or empty.
    pub type_hash: String,
    /// The message definition (MCAP schema data or sqlite3 `message_definitions`), empty when
    /// only `metadata.yaml` was read.
    pub schema: String,
    /// Encoding of [`TopicInfo::schema`]: `ros2msg`, `ros2idl`, or empty.
    pub schema_encoding: String,
    /// Messages on this topic.
    pub message_count: u64,
}

/// One storage file of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileInfo {
    /// Path relative to the bag directory, e.g. `run_0.mcap`.
    pub path: String,
    /// Log time of the earliest message, ns since the epoch (0 if none).
    pub starting_time_ns: u64,
    /// Latest minus earliest log time, ns.
    pub duration_ns: u64,
    /// Messages in the file.
    pub message_count: u64,
}

/// A bag as `metadata.yaml` describes it, plus its size on disk.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagInfo {
    /// The bag directory (or the single storage file).
    pub path: PathBuf,
    /// rosbag2 metadata version.
    pub version: u32,
    /// `mcap` or `sqlite3`.
    pub storage_identifier: String,
    /// ROS distribution that wrote the bag (`rosbags` for the Python package).
    pub ros_distro: String,
    /// Earliest log time, ns since the epoch.
    pub starting_time_ns: u64,
    /// Latest minus earliest log time, ns.
    pub duration_ns: u64,
    /// Messages in the bag.
    pub message_count: u64,
    /// Topics in rosbag2's order.
    pub topics: Vec<TopicInfo>,
    /// rosbag2 `compression_format` (`""` for none).
    pub compression_format: String,
    /// rosbag2 `compression_mode` (`""` for none).
    pub compression_mode: String,
    /// Storage files in order.
    pub files: Vec<FileInfo>,
    /// rosbag2 `custom_data`.
    pub custom_data: BTreeMap<String, String>,
    /// Sum of the storage files' sizes in bytes.
    pub bag_size: u64,
}

impl BagInfo {
    /// Latest log time, ns since the epoch.
    pub fn end_time_ns(&self) -> u64 {
        self.starting_time_ns.saturating_add(self.duration_ns)
    }
}

/// A YAML scalar: plain when that reads back as the same string, double-quoted otherwise.
fn scalar(s: &str) -> String {
    let plain_ok = !s.is_empty()
        && s.chars().all(|c| c.is_ascii_alphanumeric() || "_/.-".contains(c))
        && !s.starts_with(['-', '.'])
        && s.parse::<f64>().is_err()
        && !matches!(
            s.to_ascii_lowercase().as_str(),
            "true" | "false" | "yes" | "no" | "on" | "off" | "null" | "y" | "n" | "~"
        );
    if plain_ok {
        return s.to_owned();
    }
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            // YAML 1.2's printable set (section 5.1) leaves out C0 and C1 controls, DEL,
            // U+FFFE and U+FFFF, and YAML 1.1 breaks lines at U+0085, U+2028 and U+2029:
            // all are written as escapes, as is a byte order mark.
            c if (c as u32) < 0x20 || ('\u{7f}'..='\u{9f}').contains(&c) => {
                out.push_str(&format!("\\x{:02x}", c as u32))
            }
            c @ ('\u{2028}' | '\u{2029}' | '\u{feff}' | '\u{fffe}' | '\u{ffff}') => {
                out.push_str(&format!("\\u{:04x}", c as u32))
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// The QoS YAML text as a value of the key `offered_qos_profiles` at `indent` spaces: the
/// caller's block sequence shifted right (which keeps its meaning), `[]` when empty or not a
/// YAML sequence (text salvaged from a damaged file may be anything).
fn qos_node(text: &str, indent: usize) -> String {
    let text = text.trim_end();
    let sequence = matches!(serde_norway::from_str::<serde_norway::Value>(text), Ok(serde_norway::Value::Sequence(_)));
    if text.trim().is_empty() || !sequence {
        return " []".to_owned();
    }
    let pad = " ".repeat(indent);
    let mut out = String::new();
    for line in text.lines() {
        out.push('\n');
        if !line.is_empty() {
            out.push_str(&pad);
            out.push_str(line);
        }
    }
    out
}

/// The body of `rosbag2_bagfile_information` in rosbag2's key order, every line indented by
/// `base` spaces.
fn render_body(info: &BagInfo, base: usize) -> String {
    let p = " ".repeat(base);
    let mut s = String::new();
    let mut line = |text: String| {
        s.push_str(&p);
        s.push_str(&text);
        s.push('\n');
    };
    line(format!("version: {}", info.version));
    line(format!("storage_identifier: {}", scalar(&info.storage_identifier)));
    line("duration:".into());
    line(format!("  nanoseconds: {}", info.duration_ns));
    line("starting_time:".into());
    line(format!("  nanoseconds_since_epoch: {}", info.starting_time_ns));
    line(format!("message_count: {}", info.message_count));
    if info.topics.is_empty() {
        line("topics_with_message_count: []".into());
    } else {
        line("topics_with_message_count:".into());
    }
    for t in &info.topics {
        line("  - topic_metadata:".into());
        line(format!("      name: {}", scalar(&t.name)));
        line(format!("      type: {}", scalar(&t.type_name)));
        line(format!("      serialization_format: {}", scalar(&t.serialization_format)));
        line(format!("      offered_qos_profiles:{}", qos_node(&t.offered_qos_profiles, base + 8)));
        line(format!("      type_description_hash: {}", scalar(&t.type_hash)));
        line(format!("    message_count: {}", t.message_count));
    }
    line(format!("compression_format: {}", scalar(&info.compression_format)));
    line(format!("compression_mode: {}", scalar(&info.compression_mode)));
    if info.files.is_empty() {
        line("relative_file_paths: []".into());
        line("files: []".into());
    } else {
        line("relative_file_paths:".into());
        for f in &info.files {
            line(format!("  - {}", scalar(&f.path)));
        }
        line("files:".into());
        for f in &info.files {
            line(format!("  - path: {}", scalar(&f.path)));
            line("    starting_time:".into());
            line(format!("      nanoseconds_since_epoch: {}", f.starting_time_ns));
            line("    duration:".into());
            line(format!("      nanoseconds: {}", f.duration_ns));
            line(format!("    message_count: {}", f.message_count));
        }
    }
    if info.custom_data.is_empty() {
        line("custom_data: ~".into());
    } else {
        line("custom_data:".into());
        for (k, v) in &info.custom_data {
            line(format!("  {}: {}", scalar(k), scalar(v)));
        }
    }
    line(format!("ros_distro: {}", scalar(&info.ros_distro)));
    s
}

/// `metadata.yaml` text for `info` (rosbag2 v9, yaml-cpp layout, leading blank line as
/// rosbag2's emitter writes it).
pub fn render_metadata_yaml(info: &BagInfo) -> String {
    format!("\nrosbag2_bagfile_information:\n{}", render_body(info, 2))
}

/// The MCAP `rosbag2` Metadata record's `serialized_metadata` value: the same map without
/// the outer key.
pub(crate) fn render_serialized_metadata(info: &BagInfo) -> String {
    render_body(info, 0)
}

#[derive(Deserialize)]
struct RawFile {
    rosbag2_bagfile_information: RawInfo,
}

#[derive(Deserialize)]
struct RawNanos {
    nanoseconds: u64,
}

#[derive(Deserialize)]
struct RawEpoch {
    nanoseconds_since_epoch: u64,
}

#[derive(Deserialize)]
pub(crate) struct RawInfo {
    version: u32,
    storage_identifier: String,
    duration: RawNanos,
    starting_time: RawEpoch,
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Vec<RawTopicCount>,
    #[serde(default)]
    compression_format: Option<String>,
    #[serde(default)]
    compression_mode: Option<String>,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    files: Vec<RawFileInfo>,
    #[serde(default)]
    custom_data: Option<BTreeMap<String, String>>,
    #[serde(default)]
    ros_distro: Option<String>,
}

#[derive(Deserialize)]
struct RawTopicCount {
    topic_metadata: RawTopic,
    message_count: u64,
}

#[derive(Deserialize)]
struct RawTopic {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
    serialization_format: String,
    #[serde(default)]
    offered_qos_profiles: serde_norway::Value,
    #[serde(default)]
    type_description_hash: Option<String>,
}

#[derive(Deserialize)]
struct RawFileInfo {
    path: String,
    starting_time: RawEpoch,
    duration: RawNanos,
    message_count: u64,
}

/// `offered_qos_profiles` as text: v4-v8 store a string, v9 a sequence (rendered back to
/// YAML text here, so its layout may differ from the writer's).
fn qos_text(value: &serde_norway::Value) -> String {
    match value {
        serde_norway::Value::Null => String::new(),
        serde_norway::Value::String(s) => s.clone(),
        serde_norway::Value::Sequence(seq) if seq.is_empty() => String::new(),
        other => serde_norway::to_string(other).map(|s| s.trim_end().to_owned()).unwrap_or_default(),
    }
}

impl RawInfo {
    /// Into a [`BagInfo`]; file sizes are filled in by the caller.
    pub(crate) fn into_info(self, path: PathBuf) -> BagInfo {
        let files = if self.files.is_empty() {
            // Versions before 5 list only the paths.
            self.relative_file_paths
                .iter()
                .map(|p| FileInfo { path: p.clone(), starting_time_ns: 0, duration_ns: 0, message_count: 0 })
                .collect()
        } else {
            self.files
                .into_iter()
                .map(|f| FileInfo {
                    path: f.path,
                    starting_time_ns: f.starting_time.nanoseconds_since_epoch,
                    duration_ns: f.duration.nanoseconds,
                    message_count: f.message_count,
                })
                .collect()
        };
        BagInfo {
            path,
            version: self.version,
            storage_identifier: self.storage_identifier,
            ros_distro: self.ros_distro.unwrap_or_default(),
            starting_time_ns: self.starting_time.nanoseconds_since_epoch,
            duration_ns: self.duration.nanoseconds,
            message_count: self.message_count,
            topics: self
                .topics_with_message_count
                .into_iter()
                .map(|t| TopicInfo {
                    offered_qos_profiles: qos_text(&t.topic_metadata.offered_qos_profiles),
                    name: t.topic_metadata.name,
                    type_name: t.topic_metadata.type_name,
                    serialization_format: t.topic_metadata.serialization_format,
                    type_hash: t.topic_metadata.type_description_hash.unwrap_or_default(),
                    schema: String::new(),
                    schema_encoding: String::new(),
                    message_count: t.message_count,
                })
                .collect(),
            compression_format: self.compression_format.unwrap_or_default(),
            compression_mode: self.compression_mode.unwrap_or_default(),
            files,
            custom_data: self.custom_data.unwrap_or_default(),
            bag_size: 0,
        }
    }
}

/// Parses the `serialized_metadata` text of an MCAP `rosbag2` record (no outer key).
pub(crate) fn parse_serialized_metadata(text: &str) -> Option<RawInfo> {
    serde_norway::from_str(text).ok()
}

/// Reads `dir/metadata.yaml`; `bag_size` is the sum of the listed files' sizes (missing files
/// count 0).
///
/// # Errors
/// [`BagError::Io`] if unreadable, [`BagError::Metadata`] if it does not parse as rosbag2
/// metadata.
pub fn read_metadata(dir: &Path) -> Result<BagInfo, BagError> {
    let path = dir.join("metadata.yaml");
    let text = std::fs::read_to_string(&path).map_err(|e| BagError::io(&path, "read", e))?;
    let raw: RawFile = serde_norway::from_str(&text).map_err(|e| BagError::metadata(&path, e.to_string()))?;
    let mut info = raw.rosbag2_bagfile_information.into_info(dir.to_path_buf());
    info.bag_size = info
        .files
        .iter()
        .map(|f| std::fs::metadata(dir.join(file_name_of(&f.path))).map(|m| m.len()).unwrap_or(0))
        .sum();
    Ok(info)
}

/// The last component of a `relative_file_paths` entry (rosbag2 and rosbags resolve them
/// inside the bag directory).
pub(crate) fn file_name_of(relative: &str) -> &str {
    relative.rsplit(['/', '\\']).next().unwrap_or(relative)
}

/// Writes `dir/metadata.yaml` atomically: a temporary file, fsync, rename.
///
/// # Errors
/// [`BagError::Io`] naming the temporary or final file.
pub(crate) fn write_metadata_atomic(dir: &Path, info: &BagInfo) -> Result<(), BagError> {
    use std::io::Write as _;
    let tmp = dir.join("metadata.yaml.tmp");
    let dst = dir.join("metadata.yaml");
    let mut f = std::fs::File::create(&tmp).map_err(|e| BagError::io(&tmp, "create", e))?;
    f.write_all(render_metadata_yaml(info).as_bytes()).map_err(|e| BagError::io(&tmp, "write", e))?;
    f.sync_all().map_err(|e| BagError::io(&tmp, "sync", e))?;
    drop(f);
    std::fs::rename(&tmp, &dst).map_err(|e| BagError::io(&dst, "rename", e))
}

/// rosbag2's `format_file_size`: B without decimals, KiB..TiB with one.
fn format_size(bytes: u64) -> String {
    const UNITS: [&str; 5] = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut size = bytes as f64;
    let mut i = 0;
    while size >= 1024.0 && i < UNITS.len() - 1 {
        size /= 1024.0;
        i += 1;
    }
    if i == 0 {
        format!("{bytes} B")
    } else {
        format!("{size:.1} {}", UNITS[i])
    }
}

/// `Mon dd YYYY HH:MM:SS.nnnnnnnnn (sec.nsec)` in UTC (rosbag2 prints local time).
fn format_time(ns: u64) -> String {
    const MONTHS: [&str; 12] = ["Jan", "Feb", "Mar", "Apr", "May", "Jun", "Jul", "Aug", "Sep", "Oct", "Nov", "Dec"];
    let secs = ns / 1_000_000_000;
    let nanos = ns % 1_000_000_000;
    let days = secs / 86_400;
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days, for days since 1970-01-01 (non-negative here).
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{} {:>2} {} {:02}:{:02}:{:02}.{:09} ({}.{:09})",
        MONTHS[(month - 1) as usize],
        day,
        year,
        rem / 3600,
        rem % 3600 / 60,
        rem % 60,
        nanos,
        secs,
        nanos
    )
}

impl fmt::Display for BagInfo {
    /// The layout of `ros2 bag info` (times in UTC).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let pad = " ".repeat(19);
        writeln!(f)?;
        for (i, file) in self.files.iter().enumerate() {
            if i == 0 {
                writeln!(f, "Files:             {}", file.path)?;
            } else {
                writeln!(f, "{pad}{}", file.path)?;
            }
        }
        if self.files.is_empty() {
            writeln!(f, "Files:")?;
        }
        writeln!(f, "Bag size:          {}", format_size(self.bag_size))?;
        writeln!(f, "Storage id:        {}", self.storage_identifier)?;
        writeln!(f, "ROS Distro:        {}", self.ros_distro)?;
        writeln!(
            f,
            "Duration:          {}.{:09}s",
            self.duration_ns / 1_000_000_000,
            self.duration_ns % 1_000_000_000
        )?;
        writeln!(f, "Start:             {}", format_time(self.starting_time_ns))?;
        writeln!(f, "End:               {}", format_time(self.end_time_ns()))?;
        writeln!(f, "Messages:          {}", self.message_count)?;
        write!(f, "Topic information: ")?;
        if self.topics.is_empty() {
            writeln!(f)?;
        }
        for (i, t) in self.topics.iter().enumerate() {
            if i > 0 {
                write!(f, "{pad}")?;
            }
            writeln!(
                f,
                "Topic: {} | Type: {} | Count: {} | Serialization Format: {}",
                t.name, t.type_name, t.message_count, t.serialization_format
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_quotes_what_yaml_would_misread() {
        assert_eq!(scalar("/chatter"), "/chatter");
        assert_eq!(scalar(""), "\"\"");
        assert_eq!(scalar("true"), "\"true\"");
        assert_eq!(scalar("12"), "\"12\"");
        assert_eq!(scalar("a: b"), "\"a: b\"");
    }

    #[test]
    fn time_format_matches_a_known_date() {
        // 2023-11-14T22:13:20Z
        assert_eq!(format_time(1_700_000_000_000_000_001), "Nov 14 2023 22:13:20.000000001 (1700000000.000000001)");
    }

    #[test]
    fn size_format_is_rosbag2s() {
        assert_eq!(format_size(512), "512 B");
        assert_eq!(format_size(4403), "4.3 KiB");
        assert_eq!(format_size(3 * 1024 * 1024), "3.0 MiB");
    }
}
