//! [`Writer`]: a rosbag2 bag directory with MCAP storage, as `ros2 bag record -s mcap` makes.
//!
//! Layout (rosbag2 `rosbag2_storage_mcap`): files `<dir>/<dirname>_<i>.mcap`, MCAP profile
//! `ros2`; one schema per type (`name` = type, encoding `ros2msg`, data = the `.msg` text then
//! each dependency after a line of 80 `=` and `MSG: pkg/Type`); one channel per topic
//! (encoding `cdr`, metadata `offered_qos_profiles` and `topic_type_hash`), repeated in every
//! split file; a Metadata record `rosbag2` with `serialized_metadata`; then `metadata.yaml`
//! (version 9) beside the files.
//!
//! Chunks are written uncompressed and streamed to the file as messages arrive, so
//! [`crate::recover`] can salvage every complete message of an unfinished chunk. Chunk and
//! data-section CRCs stay on: mcap 0.26 writes a wrong DataEnd CRC with
//! `calculate_chunk_crcs(false)` and the default data-section CRC.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use crate::error::BagError;
use crate::metadata::{
    render_serialized_metadata, write_metadata_atomic, BagInfo, FileInfo, TopicInfo, METADATA_VERSION,
};

/// MCAP profile rosbag2 writes.
pub(crate) const PROFILE: &str = "ros2";
/// MCAP library string of files this crate writes.
pub(crate) const LIBRARY: &str = concat!("wncs_bag ", env!("CARGO_PKG_VERSION"));

/// A topic to record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSpec {
    /// Topic name, e.g. `/estimate`.
    pub name: String,
    /// ROS type, e.g. `wncs_msgs/msg/FaultEstimate`.
    pub type_name: String,
    /// ros2msg text: the type's `.msg` text, then for each dependency a line of 80 `=`,
    /// `MSG: pkg/Type` and its text (rosbag2's format; empty if unknown).
    pub schema: String,
    /// `RIHS01_<64 hex>` or empty.
    pub type_hash: String,
    /// Offered QoS profiles as rosbag2 v9 YAML text (see [`crate::render_qos_profiles`]),
    /// empty if none.
    pub offered_qos_profiles: String,
}

/// A topic's handle for [`Writer::write`], valid across file splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(usize);

/// Options of [`Writer::create`]. Build with [`WriterOptions::default`] and the setters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct WriterOptions {
    /// Start a new file before a message once the current one holds at least this many bytes
    /// (rosbag2's `max_bagfile_size`); `None` (default): one file.
    pub max_bag_size: Option<u64>,
    /// Target uncompressed chunk size in bytes; default 786 432 (768 KiB, rosbag2's MCAP
    /// default). [`Writer::flush`] also ends the current chunk.
    pub chunk_size: u64,
    /// `ros_distro` recorded in `metadata.yaml`; default `kilted`.
    pub ros_distro: String,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions { max_bag_size: None, chunk_size: 786_432, ros_distro: "kilted".to_owned() }
    }
}

impl WriterOptions {
    /// Sets [`WriterOptions::max_bag_size`].
    pub fn max_bag_size(mut self, bytes: Option<u64>) -> Self {
        self.max_bag_size = bytes;
        self
    }

    /// Sets [`WriterOptions::chunk_size`].
    pub fn chunk_size(mut self, bytes: u64) -> Self {
        self.chunk_size = bytes;
        self
    }

    /// Sets [`WriterOptions::ros_distro`].
    pub fn ros_distro(mut self, distro: impl Into<String>) -> Self {
        self.ros_distro = distro.into();
        self
    }

    /// Rejects a zero chunk size or split size and an empty distro name.
    ///
    /// # Errors
    /// [`BagError::InvalidArgument`] naming the field.
    pub fn validate(&self) -> Result<(), BagError> {
        if self.chunk_size == 0 {
            return Err(BagError::InvalidArgument("chunk_size must be > 0".into()));
        }
        if self.max_bag_size == Some(0) {
            return Err(BagError::InvalidArgument("max_bag_size must be > 0 (or None)".into()));
        }
        if self.ros_distro.is_empty() {
            return Err(BagError::InvalidArgument("ros_distro must not be empty".into()));
        }
        Ok(())
    }
}

/// A file handle that counts the bytes in the file, shared with the [`Writer`] while the
/// MCAP writer owns the handle.
struct CountingFile {
    inner: BufWriter<File>,
    pos: u64,
    end: Arc<AtomicU64>,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.end.fetch_max(self.pos, Ordering::Relaxed);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for CountingFile {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(pos)?;
        Ok(self.pos)
    }
}

/// Running time bounds and count.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Span {
    pub(crate) start: Option<u64>,
    pub(crate) end: u64,
    pub(crate) count: u64,
}

impl Span {
    pub(crate) fn add(&mut self, t: u64) {
        self.start = Some(self.start.map_or(t, |s| s.min(t)));
        self.end = self.end.max(t);
        self.count += 1;
    }

    pub(crate) fn start_ns(&self) -> u64 {
        self.start.unwrap_or(0)
    }

    pub(crate) fn duration_ns(&self) -> u64 {
        self.start.map_or(0, |s| self.end - s)
    }
}

/// The MCAP writer options of every file this crate writes (also used by `recover`).
pub(crate) fn mcap_options(chunk_size: u64) -> mcap::WriteOptions {
    mcap::WriteOptions::new().profile(PROFILE).library(LIBRARY).compression(None).chunk_size(Some(chunk_size))
}

/// The channel metadata rosbag2 writes for a topic.
pub(crate) fn channel_metadata(qos: &str, type_hash: &str) -> BTreeMap<String, String> {
    BTreeMap::from([
        ("offered_qos_profiles".to_owned(), qos.to_owned()),
        ("topic_type_hash".to_owned(), type_hash.to_owned()),
    ])
}

/// Writes `info` as the `rosbag2` Metadata record, then the summary and footer.
pub(crate) fn finish_mcap<W: Write + Seek>(
    path: &Path,
    mcap: &mut mcap::Writer<W>,
    info: &BagInfo,
) -> Result<(), BagError> {
    let record = mcap::records::Metadata {
        name: "rosbag2".to_owned(),
        metadata: BTreeMap::from([("serialized_metadata".to_owned(), render_serialized_metadata(info))]),
    };
    mcap.write_metadata(&record).map_err(|e| BagError::mcap(path, e))?;
    mcap.finish().map_err(|e| BagError::mcap(path, e))?;
    Ok(())
}

struct OpenFile {
    name: String,
    path: PathBuf,
    mcap: mcap::Writer<CountingFile>,
    size: Arc<AtomicU64>,
    /// MCAP channel id of each topic, by topic index.
    channels: Vec<u16>,
    span: Span,
}

struct TopicState {
    spec: TopicSpec,
    count: u64,
}

/// Writes one bag directory; see the module docs for the layout.
///
/// Call [`Writer::finish`]; dropping an unfinished writer finishes it best-effort, ignoring
/// errors.
pub struct Writer {
    dir: PathBuf,
    stem: String,
    options: WriterOptions,
    topics: Vec<TopicState>,
    current: Option<OpenFile>,
    files: Vec<FileInfo>,
    span: Span,
    sequence: u32,
    finished: bool,
}

impl Writer {
    /// Creates the bag directory `dir` (its parents too) and its first file
    /// `<dirname>_0.mcap`.
    ///
    /// # Errors
    /// [`BagError::AlreadyExists`] if `dir` exists (like `ros2 bag record -o`),
    /// [`BagError::InvalidArgument`] for bad options or a non-UTF-8 name, [`BagError::Io`].
    pub fn create(dir: &Path, options: WriterOptions) -> Result<Writer, BagError> {
        options.validate()?;
        if dir.exists() {
            return Err(BagError::AlreadyExists(dir.to_path_buf()));
        }
        let stem = dir
            .file_name()
            .and_then(|s| s.to_str())
            .ok_or_else(|| BagError::InvalidArgument(format!("{}: bag name must be UTF-8", dir.display())))?
            .to_owned();
        if let Some(parent) = dir.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(parent).map_err(|e| BagError::io(parent, "create directory", e))?;
        }
        std::fs::create_dir(dir).map_err(|e| match e.kind() {
            std::io::ErrorKind::AlreadyExists => BagError::AlreadyExists(dir.to_path_buf()),
            _ => BagError::io(dir, "create directory", e),
        })?;
        let mut writer = Writer {
            dir: dir.to_path_buf(),
            stem,
            options,
            topics: Vec::new(),
            current: None,
            files: Vec::new(),
            span: Span::default(),
            sequence: 0,
            finished: false,
        };
        writer.open_file()?;
        Ok(writer)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    fn open_file(&mut self) -> Result<(), BagError> {
        let name = format!("{}_{}.mcap", self.stem, self.files.len());
        let path = self.dir.join(&name);
        let file =
            File::options().write(true).create_new(true).open(&path).map_err(|e| BagError::io(&path, "create", e))?;
        let size = Arc::new(AtomicU64::new(0));
        let sink = CountingFile { inner: BufWriter::new(file), pos: 0, end: Arc::clone(&size) };
        let mcap = mcap_options(self.options.chunk_size).create(sink).map_err(|e| BagError::mcap(&path, e))?;
        let mut open = OpenFile { name, path, mcap, size, channels: Vec::new(), span: Span::default() };
        for t in &self.topics {
            let id = add_channel(&mut open, &t.spec)?;
            open.channels.push(id);
        }
        self.current = Some(open);
        Ok(())
    }

    /// Registers a topic (in the current file and every later one).
    ///
    /// # Errors
    /// [`BagError::InvalidArgument`] for an empty or duplicate name, or QoS text that is not
    /// a YAML sequence; [`BagError::Mcap`] if the file cannot take it.
    pub fn add_topic(&mut self, spec: &TopicSpec) -> Result<ChannelId, BagError> {
        if spec.name.is_empty() || spec.type_name.is_empty() {
            return Err(BagError::InvalidArgument("topic name and type must not be empty".into()));
        }
        if self.topics.iter().any(|t| t.spec.name == spec.name) {
            return Err(BagError::InvalidArgument(format!("topic {} added twice", spec.name)));
        }
        if !spec.offered_qos_profiles.trim().is_empty() {
            match serde_norway::from_str::<serde_norway::Value>(&spec.offered_qos_profiles) {
                Ok(serde_norway::Value::Sequence(_)) => {}
                _ => {
                    return Err(BagError::InvalidArgument(format!(
                        "topic {}: offered_qos_profiles is not a YAML sequence",
                        spec.name
                    )))
                }
            }
        }
        let open = self.current_file()?;
        let id = add_channel(open, spec)?;
        open.channels.push(id);
        self.topics.push(TopicState { spec: spec.clone(), count: 0 });
        Ok(ChannelId(self.topics.len() - 1))
    }

    fn current_file(&mut self) -> Result<&mut OpenFile, BagError> {
        match self.current.as_mut() {
            Some(f) => Ok(f),
            None => Err(BagError::InvalidArgument(format!("{}: writer already finished", self.dir.display()))),
        }
    }

    /// Appends one serialized (CDR) message. Splits into a new file first when
    /// [`WriterOptions::max_bag_size`] is reached.
    ///
    /// # Errors
    /// [`BagError::InvalidArgument`] for a foreign channel, [`BagError::Mcap`]/[`BagError::Io`].
    pub fn write(
        &mut self,
        channel: ChannelId,
        log_time_ns: u64,
        publish_time_ns: u64,
        data: &[u8],
    ) -> Result<(), BagError> {
        if channel.0 >= self.topics.len() {
            return Err(BagError::InvalidArgument(format!("unknown channel {}", channel.0)));
        }
        if let Some(max) = self.options.max_bag_size {
            let full = self.current.as_ref().is_some_and(|f| f.span.count > 0 && f.size.load(Ordering::Relaxed) >= max);
            if full {
                self.close_file()?;
                self.open_file()?;
            }
        }
        let sequence = self.sequence;
        let open = self.current_file()?;
        let header = mcap::records::MessageHeader {
            channel_id: open.channels[channel.0],
            sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        open.mcap.write_to_known_channel(&header, data).map_err(|e| BagError::mcap(&open.path, e))?;
        open.span.add(log_time_ns);
        self.sequence = self.sequence.wrapping_add(1);
        self.topics[channel.0].count += 1;
        self.span.add(log_time_ns);
        Ok(())
    }

    /// Ends the current chunk and hands every byte written so far to the OS, so a SIGKILL of
    /// this process loses nothing written before the call ([`crate::recover`] gets it back).
    /// It does not fsync: a power loss may lose what the OS had not yet written; `finish`
    /// fsyncs.
    ///
    /// # Errors
    /// [`BagError::Mcap`] naming the file.
    pub fn flush(&mut self) -> Result<(), BagError> {
        let open = self.current_file()?;
        open.mcap.flush().map_err(|e| BagError::mcap(&open.path, e))
    }

    /// The bag as it stands, with the files closed so far plus `current`.
    fn info(&self, current: Option<&FileInfo>) -> BagInfo {
        let files: Vec<FileInfo> = self.files.iter().chain(current).cloned().collect();
        let bag_size =
            files.iter().map(|f| std::fs::metadata(self.dir.join(&f.path)).map(|m| m.len()).unwrap_or(0)).sum();
        BagInfo {
            path: self.dir.clone(),
            version: METADATA_VERSION,
            storage_identifier: "mcap".to_owned(),
            ros_distro: self.options.ros_distro.clone(),
            starting_time_ns: self.span.start_ns(),
            duration_ns: self.span.duration_ns(),
            message_count: self.span.count,
            topics: self
                .topics
                .iter()
                .map(|t| TopicInfo {
                    name: t.spec.name.clone(),
                    type_name: t.spec.type_name.clone(),
                    serialization_format: "cdr".to_owned(),
                    offered_qos_profiles: t.spec.offered_qos_profiles.clone(),
                    type_hash: t.spec.type_hash.clone(),
                    schema: t.spec.schema.clone(),
                    schema_encoding: "ros2msg".to_owned(),
                    message_count: t.count,
                })
                .collect(),
            compression_format: String::new(),
            compression_mode: String::new(),
            files,
            custom_data: BTreeMap::new(),
            bag_size,
        }
    }

    /// Writes the `rosbag2` metadata record and the footer of the current file, fsyncs it.
    fn close_file(&mut self) -> Result<(), BagError> {
        let Some(mut open) = self.current.take() else { return Ok(()) };
        let file_info = FileInfo {
            path: open.name.clone(),
            starting_time_ns: open.span.start_ns(),
            duration_ns: open.span.duration_ns(),
            message_count: open.span.count,
        };
        let info = self.info(Some(&file_info));
        finish_mcap(&open.path, &mut open.mcap, &info)?;
        let sink = open.mcap.into_inner();
        let file = sink.inner.into_inner().map_err(|e| BagError::io(&open.path, "write", e.into_error()))?;
        file.sync_all().map_err(|e| BagError::io(&open.path, "sync", e))?;
        self.files.push(file_info);
        Ok(())
    }

    fn finish_inner(&mut self) -> Result<BagInfo, BagError> {
        self.finished = true;
        self.close_file()?;
        let info = self.info(None);
        write_metadata_atomic(&self.dir, &info)?;
        Ok(info)
    }

    /// Finishes the last file and writes `metadata.yaml` (atomically), returning the bag's
    /// description.
    ///
    /// # Errors
    /// [`BagError::Mcap`] or [`BagError::Io`] naming the file.
    pub fn finish(mut self) -> Result<BagInfo, BagError> {
        self.finish_inner()
    }
}

fn add_channel(open: &mut OpenFile, spec: &TopicSpec) -> Result<u16, BagError> {
    let schema_id = open
        .mcap
        .add_schema(&spec.type_name, "ros2msg", spec.schema.as_bytes())
        .map_err(|e| BagError::mcap(&open.path, e))?;
    open.mcap
        .add_channel(schema_id, &spec.name, "cdr", &channel_metadata(&spec.offered_qos_profiles, &spec.type_hash))
        .map_err(|e| BagError::mcap(&open.path, e))
}

impl Drop for Writer {
    fn drop(&mut self) {
        if !self.finished {
            let _ = self.finish_inner();
        }
    }
}
