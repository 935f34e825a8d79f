//! [`recover`]: make a bag whose writer died (SIGKILL, power loss) readable again.
//!
//! A killed [`crate::Writer`] leaves its last `.mcap` file without summary, footer and end
//! magic, maybe with a torn last record and an unfinished chunk (a Chunk record whose length
//! is still the placeholder `u64::MAX` the mcap crate writes before streaming the records),
//! and no `metadata.yaml`. MCAP records are `opcode: u8, length: u64 LE, body`, so a linear
//! scan finds every complete record; inside an unfinished *uncompressed* chunk the records are
//! laid out the same way and every complete one is salvaged too (this crate writes
//! uncompressed chunks for that reason). From an unfinished compressed chunk nothing is
//! salvaged. Each damaged file is rewritten as a valid MCAP (temporary file, fsync, rename
//! over the original) and `metadata.yaml` is written from what was salvaged.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use mcap::records::{op, Record};

use crate::error::BagError;
use crate::metadata::{self, file_name_of, write_metadata_atomic, BagInfo, FileInfo, TopicInfo, METADATA_VERSION};
use crate::reader::{read_mcap_bytes, storage_files, McapContents};
use crate::writer::{finish_mcap, mcap_options, Span};

/// Whether [`recover`] had anything to do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecoverStatus {
    /// Every file had its footer and `metadata.yaml` was present: nothing was changed.
    Healthy,
    /// At least one file was rewritten or `metadata.yaml` was (re)written.
    Recovered,
}

impl fmt::Display for RecoverStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RecoverStatus::Healthy => "healthy, nothing changed",
            RecoverStatus::Recovered => "recovered",
        })
    }
}

/// What happened to one storage file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FileRecovery {
    /// The file.
    pub path: PathBuf,
    /// `false` if the file was rewritten.
    pub healthy: bool,
    /// Messages in the file now.
    pub messages: u64,
    /// Bytes after the last intact record (the torn tail), 0 for a healthy file.
    pub bytes_dropped: u64,
    /// Messages dropped because their channel record was lost.
    pub messages_dropped: u64,
    /// Why the scan stopped (e.g. "record 0x05 at byte 1234 torn"), for a damaged file.
    pub damage: Option<String>,
}

/// The outcome of [`recover`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverReport {
    /// The bag directory.
    pub dir: PathBuf,
    /// Whether anything changed.
    pub status: RecoverStatus,
    /// Per file, in bag order.
    pub files: Vec<FileRecovery>,
    /// Messages in the recovered bag per topic name.
    pub messages_per_topic: BTreeMap<String, u64>,
    /// Sum of [`FileRecovery::bytes_dropped`].
    pub bytes_dropped: u64,
    /// Whether `metadata.yaml` was written.
    pub wrote_metadata: bool,
}

impl fmt::Display for RecoverReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}: {}", self.dir.display(), self.status)?;
        for file in &self.files {
            let name = file.path.file_name().map(|n| n.to_string_lossy()).unwrap_or_default();
            if file.healthy {
                writeln!(f, "  {name}: intact, {} messages", file.messages)?;
            } else {
                writeln!(
                    f,
                    "  {name}: rewritten, {} messages salvaged, {} bytes dropped ({})",
                    file.messages,
                    file.bytes_dropped,
                    file.damage.as_deref().unwrap_or("no footer")
                )?;
            }
        }
        for (topic, n) in &self.messages_per_topic {
            writeln!(f, "  {topic}: {n} messages")?;
        }
        if self.wrote_metadata {
            writeln!(f, "  wrote metadata.yaml")?;
        }
        Ok(())
    }
}

/// What a linear scan of a damaged file got.
struct Salvage {
    contents: McapContents,
    /// Offset just past the last intact record.
    good_end: usize,
    damage: Option<String>,
}

fn u64_at(buf: &[u8], at: usize) -> Option<u64> {
    buf.get(at..at.checked_add(8)?).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes)
}

fn u32_at(buf: &[u8], at: usize) -> Option<u32> {
    buf.get(at..at.checked_add(4)?).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes)
}

/// Scans the records of `buf` (absolute offset `base`), top level or inside a chunk.
fn scan(buf: &[u8], base: usize, s: &mut Salvage, top: bool) {
    let mut pos = 0;
    loop {
        if pos == buf.len() {
            if top {
                s.damage.get_or_insert_with(|| format!("file ends at byte {} without footer", base + pos));
            }
            return;
        }
        let (Some(&opcode), Some(len)) = (buf.get(pos), u64_at(buf, pos + 1)) else {
            s.damage = Some(format!("torn record header at byte {}", base + pos));
            return;
        };
        let body_start = pos + 9;
        let avail = (buf.len() - body_start) as u64;
        if len > avail {
            if top && opcode == op::CHUNK {
                partial_chunk(&buf[body_start..], base + body_start, s);
                s.damage = Some(format!(
                    "unfinished chunk at byte {} ({})",
                    base + pos,
                    s.damage.take().unwrap_or_else(|| "all its records intact".into())
                ));
            } else {
                s.damage = Some(format!(
                    "record 0x{opcode:02x} at byte {} torn ({len} bytes announced, {avail} present)",
                    base + pos
                ));
            }
            return;
        }
        let next = body_start + len as usize;
        let body = &buf[body_start..next];
        match opcode {
            op::FOOTER | op::DATA_END if top => {
                s.good_end = base + next;
                s.damage.get_or_insert_with(|| format!("summary after byte {} unreadable", base + next));
                return;
            }
            op::CHUNK if top => {
                let ok = match mcap::parse_record(opcode, body) {
                    Ok(Record::Chunk { header, data }) => match mcap::read::ChunkReader::new(header, &data) {
                        Ok(records) => {
                            let mut ok = true;
                            for record in records {
                                match record {
                                    Ok(r) => s.contents.take(r),
                                    Err(_) => {
                                        ok = false;
                                        break;
                                    }
                                }
                            }
                            ok
                        }
                        Err(_) => false,
                    },
                    _ => false,
                };
                if !ok {
                    s.damage = Some(format!("chunk at byte {} does not decode", base + pos));
                    return;
                }
            }
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => match mcap::parse_record(opcode, body) {
                Ok(r) => s.contents.take(r),
                Err(_) => {
                    s.damage = Some(format!("record 0x{opcode:02x} at byte {} does not parse", base + pos));
                    return;
                }
            },
            // Header, indexes, statistics, attachments: rebuilt by the writer or not kept.
            _ => {}
        }
        pos = next;
        s.good_end = base + pos;
    }
}

/// The records of a Chunk record cut short: header `message_start_time u64,
/// message_end_time u64, uncompressed_size u64, uncompressed_crc u32, compression
/// (u32 length + bytes), records_size u64`, then the records.
fn partial_chunk(body: &[u8], base: usize, s: &mut Salvage) {
    let Some(clen) = u32_at(body, 28) else {
        s.damage = Some("torn chunk header".into());
        return;
    };
    let name_end = 32 + clen as usize;
    let Some(compression) = body.get(32..name_end) else {
        s.damage = Some("torn chunk header".into());
        return;
    };
    if !compression.is_empty() {
        s.damage = Some(format!("{} compressed, nothing salvaged from it", String::from_utf8_lossy(compression)));
        return;
    }
    let Some(records_size) = u64_at(body, name_end) else {
        s.damage = Some("torn chunk header".into());
        return;
    };
    let data = &body[name_end + 8..];
    let data = match usize::try_from(records_size) {
        Ok(n) if n <= data.len() => &data[..n],
        _ => data,
    };
    scan(data, base + name_end + 8, s, false);
}

/// Scans a damaged file. An empty file or a cut magic (killed before the first flush) is an
/// empty recording; anything else without the MCAP magic is an error.
fn salvage(path: &Path, buf: &[u8]) -> Result<Salvage, BagError> {
    let mut s = Salvage { contents: McapContents::default(), good_end: 0, damage: None };
    if buf.len() < mcap::MAGIC.len() && mcap::MAGIC.starts_with(buf) {
        s.damage = Some(format!("{} bytes, no MCAP header", buf.len()));
        return Ok(s);
    }
    if !buf.starts_with(mcap::MAGIC) {
        return Err(BagError::corrupt(path, "not an MCAP file (bad magic), nothing to recover"));
    }
    s.good_end = mcap::MAGIC.len();
    scan(&buf[mcap::MAGIC.len()..], mcap::MAGIC.len(), &mut s, true);
    Ok(s)
}

/// Rewrites `path` with `contents` (temporary file, fsync, rename); returns the messages
/// written and those dropped for want of their channel.
fn rewrite(path: &Path, contents: &McapContents, info: &BagInfo) -> Result<(u64, u64), BagError> {
    let mut tmp_name = path.file_name().unwrap_or_default().to_os_string();
    tmp_name.push(".recover-tmp");
    let tmp = path.with_file_name(tmp_name);
    let file = File::create(&tmp).map_err(|e| BagError::io(&tmp, "create", e))?;
    let err = |e| BagError::mcap(&tmp, e);
    let mut w = mcap_options(crate::WriterOptions::default().chunk_size).create(BufWriter::new(file)).map_err(err)?;
    for (id, (name, encoding, data)) in &contents.schemas {
        w.add_schema_with_id(*id, name, encoding, data).map_err(err)?;
    }
    for (id, c) in &contents.channels {
        let schema = if contents.schemas.contains_key(&c.schema_id) { c.schema_id } else { 0 };
        w.add_channel_with_id(*id, schema, &c.topic, &c.message_encoding, &c.metadata).map_err(err)?;
    }
    let (mut written, mut dropped) = (0, 0);
    for (header, data) in &contents.messages {
        if contents.channels.contains_key(&header.channel_id) {
            w.write_to_known_channel(header, data).map_err(err)?;
            written += 1;
        } else {
            dropped += 1;
        }
    }
    finish_mcap(&tmp, &mut w, info)?;
    let file = w.into_inner().into_inner().map_err(|e| BagError::io(&tmp, "write", e.into_error()))?;
    file.sync_all().map_err(|e| BagError::io(&tmp, "sync", e))?;
    std::fs::rename(&tmp, path).map_err(|e| BagError::io(path, "rename", e))?;
    Ok((written, dropped))
}

/// Salvages a bag directory with MCAP storage; see the module docs. A healthy bag is left
/// untouched ([`RecoverStatus::Healthy`]).
///
/// # Errors
/// [`BagError::NotFound`] for a missing directory, [`BagError::Unsupported`] for a file or a
/// sqlite3 bag (sqlite3 is transactional: nothing to salvage), [`BagError::Corrupt`] naming a
/// file that is not MCAP at all, [`BagError::Io`]/[`BagError::Mcap`] when rewriting fails.
pub fn recover(dir: &Path) -> Result<RecoverReport, BagError> {
    if !dir.exists() {
        return Err(BagError::NotFound(dir.to_path_buf()));
    }
    if !dir.is_dir() {
        return Err(BagError::Unsupported {
            path: dir.into(),
            what: "recover of a single file (give the bag directory)".into(),
        });
    }
    let existing = metadata::read_metadata(dir).ok();
    let paths: Vec<PathBuf> = match &existing {
        Some(m) if m.storage_identifier != "mcap" => {
            return Err(BagError::Unsupported {
                path: dir.into(),
                what: format!("recover of storage `{}`", m.storage_identifier),
            })
        }
        Some(m) => m.files.iter().map(|f| dir.join(file_name_of(&f.path))).filter(|p| p.is_file()).collect(),
        None => storage_files(dir)?,
    };
    if paths.is_empty() {
        return Err(BagError::corrupt(dir, "no .mcap file to recover"));
    }
    if let Some(p) = paths.iter().find(|p| p.extension().is_some_and(|e| e != "mcap")) {
        return Err(BagError::Unsupported {
            path: p.clone(),
            what: "recover of sqlite3 storage (transactional)".into(),
        });
    }

    // Scan everything first: the rewritten files carry the whole bag's metadata record.
    let mut scanned = Vec::new();
    for path in &paths {
        let buf = std::fs::read(path).map_err(|e| BagError::io(path, "read", e))?;
        let intact = buf.ends_with(mcap::MAGIC) && mcap::read::footer(&buf).is_ok();
        match read_mcap_bytes(path, &buf) {
            Ok(contents) if intact => scanned.push((path.clone(), contents, None)),
            _ => {
                let s = salvage(path, &buf)?;
                let dropped = (buf.len() - s.good_end.min(buf.len())) as u64;
                scanned.push((path.clone(), s.contents, Some((dropped, s.damage))));
            }
        }
    }
    let all_intact = scanned.iter().all(|(_, _, d)| d.is_none());

    let mut topics: Vec<TopicInfo> = Vec::new();
    let mut files = Vec::new();
    let mut total = Span::default();
    let mut ros_distro = existing.as_ref().map(|m| m.ros_distro.clone()).unwrap_or_default();
    for (path, contents, _) in &scanned {
        let mut by_channel = BTreeMap::new();
        for (id, c) in &contents.channels {
            let t = contents.topic_of(c);
            let i = match topics.iter().position(|x| x.name == t.name) {
                Some(i) => i,
                None => {
                    topics.push(t);
                    topics.len() - 1
                }
            };
            by_channel.insert(*id, i);
        }
        let mut span = Span::default();
        for (h, _) in &contents.messages {
            if let Some(&i) = by_channel.get(&h.channel_id) {
                topics[i].message_count += 1;
                span.add(h.log_time);
                total.add(h.log_time);
            }
        }
        if ros_distro.is_empty() {
            if let Some(raw) = contents.serialized_metadata.as_deref().and_then(metadata::parse_serialized_metadata) {
                ros_distro = raw.into_info(path.clone()).ros_distro;
            }
        }
        files.push(FileInfo {
            path: path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            starting_time_ns: span.start_ns(),
            duration_ns: span.duration_ns(),
            message_count: span.count,
        });
    }
    let mut info = BagInfo {
        path: dir.to_path_buf(),
        version: METADATA_VERSION,
        storage_identifier: "mcap".into(),
        ros_distro,
        starting_time_ns: total.start_ns(),
        duration_ns: total.duration_ns(),
        message_count: total.count,
        topics,
        compression_format: String::new(),
        compression_mode: String::new(),
        files,
        custom_data: existing.as_ref().map(|m| m.custom_data.clone()).unwrap_or_default(),
        bag_size: 0,
    };

    let mut report_files = Vec::new();
    for ((path, contents, damage), file) in scanned.iter().zip(&info.files) {
        let (healthy, messages_dropped, bytes_dropped, damage) = match damage {
            None => (true, 0, 0, None),
            Some((bytes, what)) => {
                let (_, dropped) = rewrite(path, contents, &info)?;
                (false, dropped, *bytes, what.clone())
            }
        };
        report_files.push(FileRecovery {
            path: path.clone(),
            healthy,
            messages: file.message_count,
            bytes_dropped,
            messages_dropped,
            damage,
        });
    }
    let wrote_metadata = !all_intact || existing.is_none();
    if wrote_metadata {
        info.bag_size = paths.iter().map(|p| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0)).sum();
        write_metadata_atomic(dir, &info)?;
    }
    Ok(RecoverReport {
        dir: dir.to_path_buf(),
        status: if wrote_metadata { RecoverStatus::Recovered } else { RecoverStatus::Healthy },
        messages_per_topic: info.topics.iter().map(|t| (t.name.clone(), t.message_count)).collect(),
        bytes_dropped: report_files.iter().map(|f| f.bytes_dropped).sum(),
        files: report_files,
        wrote_metadata,
    })
}
