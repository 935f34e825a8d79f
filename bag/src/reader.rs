//! [`Reader`]: every message of a bag directory (storage `mcap` or `sqlite3`, one or more
//! files, as listed by `metadata.yaml`) or of a single `.mcap`/`.db3` file, in log-time order.
//!
//! The whole bag is loaded at [`Reader::open`] (the bags of this project are small); messages
//! are then borrowed from the reader.
//!
//! sqlite3 layout (rosbag2 schema version 4, also what rosbags 0.11 writes):
//! `topics(id, name, type, serialization_format[, offered_qos_profiles][, type_description_hash])`,
//! `messages(id, topic_id, timestamp, data)`, optional
//! `message_definitions(topic_type, encoding, encoded_message_definition, ...)`. sqlite3
//! stores a single timestamp, reported as both log and publish time.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use mcap::records::op;

use crate::error::BagError;
use crate::metadata::{self, file_name_of, BagInfo, FileInfo, TopicInfo};
use crate::scan::{self, ChunkError};
use crate::writer::Span;

/// One message, borrowed from its [`Reader`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MessageRef<'a> {
    /// Index into [`Reader::topics`].
    pub topic: usize,
    /// Topic name.
    pub topic_name: &'a str,
    /// Receive time, ns since the epoch (rosbag2's `recv_timestamp`).
    pub log_time_ns: u64,
    /// Send time, ns since the epoch (equal to the log time in sqlite3 bags).
    pub publish_time_ns: u64,
    /// The serialized (CDR) message.
    pub data: &'a [u8],
}

#[derive(Debug)]
struct Stored {
    topic: usize,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// What one MCAP file holds, as a linear scan sees it.
#[derive(Debug, Default)]
pub(crate) struct McapContents {
    pub(crate) schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    pub(crate) channels: BTreeMap<u16, mcap::records::Channel>,
    pub(crate) messages: Vec<(mcap::records::MessageHeader, Vec<u8>)>,
    pub(crate) serialized_metadata: Option<String>,
}

impl McapContents {
    /// Takes one record of the data section (top level or inside a chunk).
    pub(crate) fn take(&mut self, record: mcap::records::Record<'_>) {
        use mcap::records::Record;
        match record {
            Record::Schema { header, data } => {
                self.schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(c) => {
                self.channels.insert(c.id, c);
            }
            Record::Message { header, data } => self.messages.push((header, data.into_owned())),
            Record::Metadata(m) if m.name == "rosbag2" => {
                self.serialized_metadata = m.metadata.get("serialized_metadata").cloned();
            }
            _ => {}
        }
    }

    /// Topic (name, type, schema text, schema encoding, qos, type hash) of a channel.
    pub(crate) fn topic_of(&self, channel: &mcap::records::Channel) -> TopicInfo {
        let (type_name, encoding, schema) = self
            .schemas
            .get(&channel.schema_id)
            .map(|(n, e, d)| (n.clone(), e.clone(), String::from_utf8_lossy(d).into_owned()))
            .unwrap_or_default();
        TopicInfo {
            name: channel.topic.clone(),
            type_name,
            serialization_format: channel.message_encoding.clone(),
            offered_qos_profiles: channel.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
            type_hash: channel.metadata.get("topic_type_hash").cloned().unwrap_or_default(),
            schema,
            schema_encoding: encoding,
            message_count: 0,
        }
    }
}

/// Reads a complete MCAP file (strict: magic at both ends, footer, chunk and summary CRCs).
pub(crate) fn read_mcap(path: &Path) -> Result<McapContents, BagError> {
    let buf = std::fs::read(path).map_err(|e| BagError::io(path, "read", e))?;
    read_mcap_bytes(path, &buf)
}

/// What the strict read tells a user to do about a damaged file.
const RUN_RECOVER: &str = "`wncs bag recover` salvages its intact records";

/// Reads a complete MCAP file held in `buf`: every record of the data section is framed and
/// checked by [`crate::scan`] (lengths against the bytes left, chunk CRCs) before the `mcap`
/// crate parses it, and every message must be on a channel of the data section; the summary
/// section is only checked (its CRC, or with CRC 0 that its records parse), since it repeats
/// the data section's schemas and channels.
///
/// # Errors
/// [`BagError::Corrupt`] naming the file and, on one line, the first record that fails and
/// its byte offset; [`BagError::Unsupported`] for a chunk compression other than zstd.
pub(crate) fn read_mcap_bytes(path: &Path, buf: &[u8]) -> Result<McapContents, BagError> {
    let bad = |what: String| BagError::corrupt(path, what);
    if buf.is_empty() {
        return Err(bad("empty file (0 bytes), not an MCAP file".into()));
    }
    if !buf.starts_with(mcap::MAGIC) {
        return Err(bad("not an MCAP file (bad magic)".into()));
    }
    let mut contents = McapContents::default();
    let mut pos = mcap::MAGIC.len();
    // The data section, up to DataEnd (or a Footer, for a file without DataEnd).
    let summary_start = loop {
        let frame = scan::frame_at(buf, pos).map_err(|e| bad(format!("{}; {RUN_RECOVER}", e.describe(pos))))?;
        match frame.opcode {
            op::DATA_END => break frame.end(),
            op::FOOTER => break frame.start,
            op::CHUNK => {
                let chunk = scan::decode_chunk(frame.body, false).map_err(|e| match e {
                    ChunkError::Unsupported(name) => BagError::Unsupported {
                        path: path.to_path_buf(),
                        what: format!("chunk compression `{name}` (chunk at byte {pos})"),
                    },
                    e => bad(format!("chunk at byte {pos}: {e}; {RUN_RECOVER}")),
                })?;
                let base = pos + scan::FRAME_HEADER;
                for inner in scan::Frames::new(&chunk.records) {
                    let inner = inner.map_err(|(at, e)| bad(format!("chunk at byte {pos}: {}", e.describe(at))))?;
                    if matches!(inner.opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                        let record = scan::parse(&inner, 0)
                            .map_err(|e| bad(format!("chunk at byte {base}, uncompressed records: {e}")))?;
                        contents.take(record);
                    }
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => {
                contents.take(scan::parse(&frame, 0).map_err(bad)?);
            }
            // Header, indexes, attachments, private records: not needed.
            _ => {}
        }
        pos = frame.end();
    };
    if let Some((h, _)) = contents.messages.iter().find(|(h, _)| !contents.channels.contains_key(&h.channel_id)) {
        return Err(bad(format!(
            "message of log time {} on unknown channel {}; {RUN_RECOVER}",
            h.log_time, h.channel_id
        )));
    }
    // The summary section, up to the Footer, which ends the file before the end magic.
    pos = summary_start;
    let mut summary_records = Vec::new();
    let footer = loop {
        let frame = scan::frame_at(buf, pos).map_err(|e| bad(format!("summary: {}", e.describe(pos))))?;
        if frame.opcode == op::FOOTER {
            break frame;
        }
        summary_records.push(frame);
        pos = frame.end();
    };
    if buf.len() - footer.end() != mcap::MAGIC.len() || !buf.ends_with(mcap::MAGIC) {
        return Err(bad(format!(
            "footer at byte {} is not followed by the end magic and the end of the file",
            footer.start
        )));
    }
    let Ok(mcap::records::Record::Footer(f)) = scan::parse(&footer, 0) else {
        return Err(bad(format!("footer at byte {} does not parse", footer.start)));
    };
    if f.summary_crc != 0 {
        // MCAP specification: the CRC of the summary section up to the footer's
        // summary_offset_start field (the footer's opcode and length included).
        let calculated = crc32fast::hash(&buf[summary_start..scan::summary_crc_end(footer.start)]);
        if calculated != f.summary_crc {
            return Err(bad(format!(
                "summary section (bytes {summary_start}..{}) CRC mismatch (stored {:08x}, computed {calculated:08x}); {RUN_RECOVER}",
                footer.end(),
                f.summary_crc
            )));
        }
    } else {
        for frame in &summary_records {
            if frame.opcode != op::ATTACHMENT && scan::opcode_name(frame.opcode).is_some() {
                scan::parse(frame, 0).map_err(|e| bad(format!("summary: {e}")))?;
            }
        }
    }
    Ok(contents)
}

/// The files of a bag and its metadata, if any.
struct Layout {
    storage: String,
    files: Vec<PathBuf>,
    metadata: Option<BagInfo>,
}

fn layout(path: &Path) -> Result<Layout, BagError> {
    if !path.exists() {
        return Err(BagError::NotFound(path.to_path_buf()));
    }
    if path.is_file() {
        let storage = match path.extension().and_then(|e| e.to_str()) {
            Some("mcap") => "mcap",
            Some("db3") => "sqlite3",
            _ => {
                return Err(BagError::Unsupported { path: path.into(), what: "file type (want .mcap or .db3)".into() })
            }
        };
        return Ok(Layout { storage: storage.into(), files: vec![path.to_path_buf()], metadata: None });
    }
    if path.join("metadata.yaml").is_file() {
        let info = metadata::read_metadata(path)?;
        if !info.compression_mode.is_empty() {
            return Err(BagError::Unsupported {
                path: path.into(),
                what: format!("compression_mode `{}`", info.compression_mode),
            });
        }
        let files = listed_files(path, &info)?;
        return Ok(Layout { storage: info.storage_identifier.clone(), files, metadata: Some(info) });
    }
    let files = storage_files(path)?;
    let Some(first) = files.first() else {
        return Err(BagError::corrupt(path, "no metadata.yaml and no .mcap or .db3 file"));
    };
    let storage = if first.extension().is_some_and(|e| e == "db3") { "sqlite3" } else { "mcap" };
    Ok(Layout { storage: storage.into(), files, metadata: None })
}

/// The files `metadata.yaml` lists, each checked to be there and to start (and for MCAP end)
/// as its storage's files do: the magic `\x89MCAP0\r\n` at both ends with a Footer record
/// before the end magic (MCAP specification), or sqlite3's header string `SQLite format 3\0`.
///
/// # Errors
/// [`BagError::NotFound`] naming a missing file, [`BagError::Corrupt`] naming an empty or
/// foreign one, [`BagError::Io`].
fn listed_files(dir: &Path, info: &BagInfo) -> Result<Vec<PathBuf>, BagError> {
    use std::io::{Read as _, Seek as _, SeekFrom};
    const SQLITE_HEADER: &[u8] = b"SQLite format 3\0";
    // Footer record: opcode, length 20, summary_start u64, summary_offset_start u64, crc u32.
    let mut files = Vec::new();
    for f in &info.files {
        let file = dir.join(file_name_of(&f.path));
        let meta = match std::fs::metadata(&file) {
            Ok(m) if m.is_file() => m,
            _ => return Err(BagError::NotFound(file)),
        };
        if meta.len() == 0 {
            return Err(BagError::corrupt(&file, "empty file (0 bytes), listed in metadata.yaml"));
        }
        let mut handle = std::fs::File::open(&file).map_err(|e| BagError::io(&file, "open", e))?;
        let mut head = [0u8; 16];
        let n = handle.read(&mut head).map_err(|e| BagError::io(&file, "read", e))?;
        let head = &head[..n];
        let ok = match info.storage_identifier.as_str() {
            "mcap" => {
                let tail_len = scan::FILE_TAIL;
                let mut tail = vec![0u8; tail_len];
                let long_enough = meta.len() >= (mcap::MAGIC.len() + tail_len) as u64;
                if long_enough {
                    handle.seek(SeekFrom::End(-(tail_len as i64))).map_err(|e| BagError::io(&file, "seek", e))?;
                    handle.read_exact(&mut tail).map_err(|e| BagError::io(&file, "read", e))?;
                }
                if !head.starts_with(mcap::MAGIC) {
                    Err("not an MCAP file (bad magic)")
                } else if !long_enough
                    || !tail.ends_with(mcap::MAGIC)
                    || tail[0] != op::FOOTER
                    || tail[1..9] != 20u64.to_le_bytes()
                {
                    Err("no MCAP footer (a writer that died leaves none: `wncs bag recover` salvages the file)")
                } else {
                    Ok(())
                }
            }
            "sqlite3" if !head.starts_with(SQLITE_HEADER) => Err("not a sqlite3 file (bad header)"),
            _ => Ok(()),
        };
        ok.map_err(|what| BagError::corrupt(&file, what))?;
        files.push(file);
    }
    Ok(files)
}

/// The `.mcap` (or else `.db3`) files of a directory, ordered by their `_<n>` index.
pub(crate) fn storage_files(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
    let entries = std::fs::read_dir(dir).map_err(|e| BagError::io(dir, "read directory", e))?;
    let mut mcap = Vec::new();
    let mut db3 = Vec::new();
    for entry in entries {
        let p = entry.map_err(|e| BagError::io(dir, "read directory", e))?.path();
        match p.extension().and_then(|e| e.to_str()) {
            Some("mcap") => mcap.push(p),
            Some("db3") => db3.push(p),
            _ => {}
        }
    }
    let mut files = if mcap.is_empty() { db3 } else { mcap };
    let index = |p: &PathBuf| {
        p.file_stem()
            .and_then(|s| s.to_str())
            .and_then(|s| s.rsplit('_').next())
            .and_then(|n| n.parse::<u64>().ok())
            .unwrap_or(u64::MAX)
    };
    files.sort_by(|a, b| index(a).cmp(&index(b)).then_with(|| a.cmp(b)));
    Ok(files)
}

/// A whole bag in memory; see the module docs.
#[derive(Debug)]
pub struct Reader {
    info: BagInfo,
    messages: Vec<Stored>,
}

impl Reader {
    /// Opens a bag directory (with or without `metadata.yaml`) or a single `.mcap`/`.db3`.
    ///
    /// # Errors
    /// [`BagError::NotFound`] (the bag, or a file `metadata.yaml` lists),
    /// [`BagError::Unsupported`] (storage, file-level or chunk compression),
    /// [`BagError::Metadata`], [`BagError::Corrupt`] naming a file that is empty, foreign or
    /// damaged (e.g. without footer, as a killed writer leaves it: run [`crate::recover`]),
    /// [`BagError::Sqlite`], [`BagError::Io`].
    pub fn open(path: &Path) -> Result<Reader, BagError> {
        let layout = layout(path)?;
        let mut topics: Vec<TopicInfo> = layout.metadata.as_ref().map(|m| m.topics.clone()).unwrap_or_default();
        for t in &mut topics {
            t.message_count = 0;
        }
        let mut messages = Vec::new();
        let mut files = Vec::new();
        let mut ros_distro = layout.metadata.as_ref().map(|m| m.ros_distro.clone()).unwrap_or_default();
        for file in &layout.files {
            let span = match layout.storage.as_str() {
                "mcap" => load_mcap(file, &mut topics, &mut messages, &mut ros_distro)?,
                "sqlite3" => load_sqlite(file, &mut topics, &mut messages)?,
                other => {
                    return Err(BagError::Unsupported {
                        path: path.to_path_buf(),
                        what: format!("storage_identifier `{other}`"),
                    })
                }
            };
            let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            files.push(FileInfo {
                path: name,
                starting_time_ns: span.start_ns(),
                duration_ns: span.duration_ns(),
                message_count: span.count,
            });
        }
        // Stable: equal log times keep file and write order.
        messages.sort_by_key(|m: &Stored| m.log_time);
        let mut span = Span::default();
        for m in &messages {
            span.add(m.log_time);
        }
        let info = match layout.metadata {
            Some(mut meta) => {
                meta.topics = topics;
                meta
            }
            None => BagInfo {
                path: path.to_path_buf(),
                version: metadata::METADATA_VERSION,
                storage_identifier: layout.storage.clone(),
                ros_distro,
                starting_time_ns: span.start_ns(),
                duration_ns: span.duration_ns(),
                message_count: span.count,
                topics,
                compression_format: String::new(),
                compression_mode: String::new(),
                bag_size: layout.files.iter().map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0)).sum(),
                files,
                custom_data: BTreeMap::new(),
            },
        };
        Ok(Reader { info, messages })
    }

    /// The bag's description: from `metadata.yaml` when there is one (with the topics' schemas
    /// and counts from the storage), else from the storage files.
    pub fn info(&self) -> &BagInfo {
        &self.info
    }

    /// The topics; `message_count` is what the storage holds.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.info.topics
    }

    /// Index of a topic by name.
    pub fn topic_index(&self, name: &str) -> Option<usize> {
        self.info.topics.iter().position(|t| t.name == name)
    }

    /// Every message in log-time order (ties in storage order).
    pub fn messages(&self) -> impl Iterator<Item = MessageRef<'_>> {
        self.messages.iter().map(|m| self.message_ref(m))
    }

    /// The messages of the named topics, in log-time order.
    ///
    /// # Errors
    /// [`BagError::InvalidArgument`] naming a topic the bag does not have.
    pub fn messages_on<'a>(&'a self, topics: &[&str]) -> Result<impl Iterator<Item = MessageRef<'a>> + 'a, BagError> {
        let mut wanted = vec![false; self.info.topics.len()];
        for name in topics {
            let i = self
                .topic_index(name)
                .ok_or_else(|| BagError::InvalidArgument(format!("{}: no topic {name}", self.info.path.display())))?;
            wanted[i] = true;
        }
        Ok(self.messages.iter().filter(move |m| wanted[m.topic]).map(|m| self.message_ref(m)))
    }

    fn message_ref<'a>(&'a self, m: &'a Stored) -> MessageRef<'a> {
        MessageRef {
            topic: m.topic,
            topic_name: &self.info.topics[m.topic].name,
            log_time_ns: m.log_time,
            publish_time_ns: m.publish_time,
            data: &m.data,
        }
    }
}

/// Index of `t.name` in `topics`, adding it, or completing the metadata's entry with what the
/// storage says (the storage's exact QoS text and schema win over `metadata.yaml`).
fn merge_topic(topics: &mut Vec<TopicInfo>, t: TopicInfo) -> usize {
    if let Some(i) = topics.iter().position(|x| x.name == t.name) {
        let x = &mut topics[i];
        for (dst, src) in [
            (&mut x.schema, t.schema),
            (&mut x.schema_encoding, t.schema_encoding),
            (&mut x.type_hash, t.type_hash),
            (&mut x.offered_qos_profiles, t.offered_qos_profiles),
            (&mut x.type_name, t.type_name),
        ] {
            if !src.is_empty() {
                *dst = src;
            }
        }
        return i;
    }
    topics.push(t);
    topics.len() - 1
}

fn load_mcap(
    path: &Path,
    topics: &mut Vec<TopicInfo>,
    out: &mut Vec<Stored>,
    ros_distro: &mut String,
) -> Result<Span, BagError> {
    let contents = read_mcap(path)?;
    let mut index = BTreeMap::new();
    for (id, channel) in &contents.channels {
        index.insert(*id, merge_topic(topics, contents.topic_of(channel)));
    }
    if ros_distro.is_empty() {
        if let Some(raw) = contents.serialized_metadata.as_deref().and_then(metadata::parse_serialized_metadata) {
            *ros_distro = raw.into_info(path.to_path_buf()).ros_distro;
        }
    }
    let mut span = Span::default();
    for (header, data) in contents.messages {
        // read_mcap checked that every message's channel is known.
        let Some(&topic) = index.get(&header.channel_id) else { continue };
        topics[topic].message_count += 1;
        span.add(header.log_time);
        out.push(Stored { topic, log_time: header.log_time, publish_time: header.publish_time, data });
    }
    Ok(span)
}

fn load_sqlite(path: &Path, topics: &mut Vec<TopicInfo>, out: &mut Vec<Stored>) -> Result<Span, BagError> {
    use rusqlite::{Connection, OpenFlags};
    let sql = |e| BagError::Sqlite { path: path.to_path_buf(), source: e };
    let conn = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX)
        .map_err(sql)?;
    let columns = |table: &str| -> Result<Vec<String>, BagError> {
        let mut stmt = conn.prepare(&format!("PRAGMA table_info({table})")).map_err(sql)?;
        let names = stmt.query_map([], |row| row.get::<_, String>(1)).map_err(sql)?;
        names.collect::<Result<Vec<_>, _>>().map_err(sql)
    };
    let topic_cols = columns("topics")?;
    if topic_cols.is_empty() || columns("messages")?.is_empty() {
        return Err(BagError::corrupt(path, "not a rosbag2 sqlite3 file (no topics/messages tables)"));
    }
    let has = |c: &str| topic_cols.iter().any(|x| x == c);
    let qos_col = if has("offered_qos_profiles") { "offered_qos_profiles" } else { "''" };
    let hash_col = if has("type_description_hash") { "type_description_hash" } else { "''" };
    let mut definitions: BTreeMap<String, (String, String)> = BTreeMap::new();
    if !columns("message_definitions")?.is_empty() {
        let mut stmt = conn
            .prepare("SELECT topic_type, encoding, encoded_message_definition FROM message_definitions")
            .map_err(sql)?;
        let rows = stmt
            .query_map([], |r| Ok((r.get::<_, String>(0)?, r.get::<_, String>(1)?, r.get::<_, String>(2)?)))
            .map_err(sql)?;
        for row in rows {
            let (ty, enc, def) = row.map_err(sql)?;
            definitions.insert(ty, (enc, def));
        }
    }
    let mut index = BTreeMap::new();
    {
        let query =
            format!("SELECT id, name, type, serialization_format, {qos_col}, {hash_col} FROM topics ORDER BY id");
        let mut stmt = conn.prepare(&query).map_err(sql)?;
        let rows = stmt
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get::<_, String>(2)?,
                    r.get::<_, String>(3)?,
                    r.get::<_, String>(4)?,
                    r.get::<_, String>(5)?,
                ))
            })
            .map_err(sql)?;
        for row in rows {
            let (id, name, type_name, format, qos, hash) = row.map_err(sql)?;
            let (schema_encoding, schema) = definitions.get(&type_name).cloned().unwrap_or_default();
            let t = TopicInfo {
                name,
                type_name,
                serialization_format: format,
                offered_qos_profiles: qos,
                type_hash: hash,
                schema,
                schema_encoding,
                message_count: 0,
            };
            index.insert(id, merge_topic(topics, t));
        }
    }
    let mut stmt =
        conn.prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY timestamp, id").map_err(sql)?;
    let rows =
        stmt.query_map([], |r| Ok((r.get::<_, i64>(0)?, r.get::<_, i64>(1)?, r.get::<_, Vec<u8>>(2)?))).map_err(sql)?;
    let mut span = Span::default();
    for row in rows {
        let (topic_id, timestamp, data) = row.map_err(sql)?;
        let Some(&topic) = index.get(&topic_id) else {
            return Err(BagError::corrupt(path, format!("message on unknown topic id {topic_id}")));
        };
        let t =
            u64::try_from(timestamp).map_err(|_| BagError::corrupt(path, format!("negative timestamp {timestamp}")))?;
        topics[topic].message_count += 1;
        span.add(t);
        out.push(Stored { topic, log_time: t, publish_time: t, data });
    }
    Ok(span)
}

/// The description of a bag, like `ros2 bag info`: from `metadata.yaml` when the directory
/// has one (after checking that every file it lists is there, not empty, and starts and ends
/// as its storage's files do), else from reading the storage files.
///
/// # Errors
/// As [`Reader::open`]; with `metadata.yaml`, [`BagError::NotFound`] or
/// [`BagError::Corrupt`] naming a listed file that is missing, empty or not of its storage.
pub fn info(path: &Path) -> Result<BagInfo, BagError> {
    if path.is_dir() && path.join("metadata.yaml").is_file() {
        let info = metadata::read_metadata(path)?;
        listed_files(path, &info)?;
        return Ok(info);
    }
    Reader::open(path).map(|r| r.info)
}
