//! [`recover`]: make a bag whose writer died (SIGKILL, power loss), or whose files were
//! damaged, readable again.
//!
//! A killed [`crate::Writer`] leaves its last `.mcap` file without summary, footer and end
//! magic, maybe with a torn last record and an unfinished chunk (a Chunk record whose length
//! is still the placeholder `u64::MAX` the mcap crate writes before streaming the records),
//! and no `metadata.yaml`. MCAP records are `opcode: u8, length: u64 LE, body`, so a linear
//! scan finds every complete record; inside an unfinished (or cut) *uncompressed* chunk the
//! records are laid out the same way and every complete one that checks is salvaged too
//! (this crate writes uncompressed chunks for that reason). From an unfinished compressed
//! chunk nothing is salvaged.
//!
//! What is kept: the records of a chunk whose CRC holds; of a chunk without CRC (0), or an
//! unfinished one, only records that are complete Schema, Channel or Message records that
//! parse, messages on a channel known by then whose CDR data starts with a CDR encapsulation
//! header (their content is not checked against the schema); top-level records of a file
//! without chunks that parse and are followed by a plausible record. After a damaged record
//! or chunk the scan moves forward byte by byte to the next offset where a chunk decodes and
//! checks (or the `rosbag2` Metadata record, a DataEnd the footer points after, the footer),
//! so every intact chunk after the damage is kept; the bytes passed over are reported
//! ([`FileRecovery::skipped`]). Schemas and channels also come from the summary section when
//! its CRC holds. Each damaged file is rewritten as a valid MCAP (temporary file, fsync,
//! rename over the original) and `metadata.yaml` is written from what was salvaged.

use std::collections::BTreeMap;
use std::fmt;
use std::fs::File;
use std::io::BufWriter;
use std::ops::Range;
use std::path::{Path, PathBuf};

use mcap::records::{op, Record};

use crate::error::BagError;
use crate::metadata::{self, file_name_of, write_metadata_atomic, BagInfo, FileInfo, TopicInfo, METADATA_VERSION};
use crate::reader::{read_mcap_bytes, storage_files, McapContents};
use crate::scan::{self, ChunkCrc, Frame, FrameError};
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
    /// Bytes of the data section not salvaged (sum of [`FileRecovery::skipped`]), 0 for a
    /// healthy file. The summary section is rebuilt, not salvaged, and not counted.
    pub bytes_dropped: u64,
    /// The byte ranges of the original file whose records were not salvaged, in file order:
    /// damaged chunks and records, bytes between them and the next record that checks, the
    /// torn tail.
    pub skipped: Vec<Range<u64>>,
    /// Chunk records found whose CRC failed or whose records did not check (their messages
    /// are in no salvaged file).
    pub damaged_chunks: u64,
    /// Messages dropped because their channel record was lost.
    pub messages_dropped: u64,
    /// What was wrong, in file order ("chunk at byte 1234 (bytes 1234..5678): CRC
    /// mismatch ...; file ends at byte 9999 without footer"), for a damaged file.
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
                    "  {name}: rewritten, {} messages salvaged, {} bytes dropped in {} ranges, {} damaged chunks ({})",
                    file.messages,
                    file.bytes_dropped,
                    file.skipped.len(),
                    file.damaged_chunks,
                    file.damage.as_deref().unwrap_or("no footer")
                )?;
                const SHOWN: usize = 8;
                for r in file.skipped.iter().take(SHOWN) {
                    writeln!(f, "    skipped bytes {}..{} ({} bytes)", r.start, r.end, r.end - r.start)?;
                }
                if file.skipped.len() > SHOWN {
                    writeln!(f, "    and {} more ranges", file.skipped.len() - SHOWN)?;
                }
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

/// What a scan of a damaged file got.
#[derive(Default)]
struct Salvage {
    contents: McapContents,
    /// Byte ranges not salvaged, in file order.
    skipped: Vec<Range<u64>>,
    /// Chunk records found whose CRC or records failed.
    damaged_chunks: u64,
    /// What was wrong, in file order.
    notes: Vec<String>,
    /// Whether the file keeps its records in chunks (then a top-level Message is damage).
    chunked: bool,
}

impl Salvage {
    fn skip(&mut self, from: usize, to: usize) {
        if to > from {
            self.skipped.push(from as u64..to as u64);
        }
    }
}

/// What one step of the scan found at an offset.
enum Step {
    /// A record kept (or not needed); the next one starts here.
    Next(usize),
    /// DataEnd or Footer: the data section ends; the summary is rebuilt, not read.
    End,
    /// The record here is damaged.
    Damaged(String),
    /// An unfinished chunk whose records were salvaged up to this offset.
    SalvagedTo(usize, String),
}

/// Whether a record could start at `pos`: the end of the file, a torn header at the end, a
/// specification (or private) opcode whose length fits, or a specification opcode whose
/// length runs past the end of the file.
fn plausible_at(buf: &[u8], pos: usize) -> bool {
    match scan::frame_at(buf, pos) {
        Ok(frame) => scan::opcode_is_valid(frame.opcode),
        Err(FrameError::TornHeader { .. }) => true,
        // A record cut short by the end of the file (the writer died), or a damaged length.
        Err(FrameError::TooLong { opcode, .. }) => scan::opcode_name(opcode).is_some(),
    }
}

/// The records of a finished chunk that may be kept: all of them if its CRC holds; for a
/// chunk without CRC (0) all of them only if every one is a complete Schema, Channel or
/// Message record that parses and every message is on a channel known by then whose CDR
/// messages start with a CDR encapsulation header; else why not.
fn chunk_records<'a>(chunk: &'a scan::Chunk<'_>, contents: &McapContents) -> Result<Vec<Record<'a>>, String> {
    let checked = chunk.crc == ChunkCrc::Holds;
    let mut cdr: BTreeMap<u16, bool> =
        contents.channels.iter().map(|(id, c)| (*id, c.message_encoding == "cdr")).collect();
    let mut records = Vec::new();
    for inner in scan::Frames::new(&chunk.records) {
        let inner = inner.map_err(|(at, e)| format!("its records: {}", e.describe(at)))?;
        match inner.opcode {
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                let record = scan::parse(&inner, 0).map_err(|e| format!("its records: {e}"))?;
                if !checked {
                    match &record {
                        Record::Channel(c) => {
                            cdr.insert(c.id, c.message_encoding == "cdr");
                        }
                        Record::Message { header, data } => match cdr.get(&header.channel_id) {
                            None => {
                                return Err(format!("no CRC, and a message on unknown channel {}", header.channel_id))
                            }
                            Some(true) if !scan::cdr_header_plausible(data) => {
                                return Err(format!("no CRC, and a message at byte {} is not CDR", inner.start))
                            }
                            _ => {}
                        },
                        _ => {}
                    }
                }
                records.push(record);
            }
            other if !checked => {
                return Err(format!("no CRC, and its records hold a {}", scan::record_label(other)));
            }
            _ => {}
        }
    }
    Ok(records)
}

/// A finished chunk at `frame`, decoded and checked ([`chunk_records`]); `exact` as in
/// [`scan::decode_chunk`].
fn check_chunk<'a>(frame: &Frame<'a>, exact: bool) -> Result<scan::Chunk<'a>, String> {
    scan::decode_chunk(frame.body, exact).map_err(|e| e.to_string())
}

/// Whether the scan may resume at `pos` after damage: a chunk that decodes and checks (its
/// records ending the record exactly), a chunk still being written, the `rosbag2` Metadata
/// record, a DataEnd that the file's footer points after, or the footer itself; in a file
/// without chunks also a Schema, Channel or Message record that parses, followed by two
/// plausible records.
fn resumes_at(buf: &[u8], pos: usize, s: &Salvage) -> bool {
    let frame = match scan::frame_at(buf, pos) {
        Ok(frame) => frame,
        Err(FrameError::TooLong { opcode: op::CHUNK, announced: u64::MAX, .. }) => {
            return unfinished_chunk_header(&buf[pos + scan::FRAME_HEADER..]).is_ok()
        }
        Err(_) => return false,
    };
    match frame.opcode {
        op::CHUNK => check_chunk(&frame, true).is_ok_and(|c| chunk_records(&c, &s.contents).is_ok()),
        op::FOOTER => {
            frame.body.len() == 20 && buf.len() - frame.end() == mcap::MAGIC.len() && buf.ends_with(mcap::MAGIC)
        }
        op::DATA_END => {
            frame.body.len() == 4
                && footer_summary_start(buf).is_some_and(|start| {
                    start == frame.end() as u64 || (start == 0 && buf.len() - scan::FILE_TAIL == frame.end())
                })
        }
        op::METADATA => {
            matches!(scan::parse(&frame, 0), Ok(Record::Metadata(m)) if m.name == "rosbag2")
                && plausible_at(buf, frame.end())
        }
        op::SCHEMA | op::CHANNEL | op::MESSAGE if !s.chunked => {
            let ok = match scan::parse(&frame, 0) {
                Ok(Record::Message { header, .. }) => s.contents.channels.contains_key(&header.channel_id),
                Ok(_) => true,
                Err(_) => false,
            };
            ok && plausible_at(buf, frame.end())
                && scan::frame_at(buf, frame.end()).is_ok_and(|next| plausible_at(buf, next.end()))
        }
        _ => false,
    }
}

/// `summary_start` of a Footer record ending the file just before the end magic.
fn footer_summary_start(buf: &[u8]) -> Option<u64> {
    let at = buf.len().checked_sub(scan::FILE_TAIL)?;
    let frame = scan::frame_at(buf, at).ok()?;
    if frame.opcode != op::FOOTER || frame.body.len() != 20 || !buf.ends_with(mcap::MAGIC) {
        return None;
    }
    u64_at(frame.body, 0)
}

fn u64_at(buf: &[u8], at: usize) -> Option<u64> {
    buf.get(at..at.checked_add(8)?).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes)
}

fn u32_at(buf: &[u8], at: usize) -> Option<u32> {
    buf.get(at..at.checked_add(4)?).and_then(|b| b.try_into().ok()).map(u32::from_le_bytes)
}

/// The records of a chunk the writer had not finished (its length still the placeholder
/// `u64::MAX`), from its body to the end of the file: header `message_start_time u64,
/// message_end_time u64, uncompressed_size u64, uncompressed_crc u32, compression (u32
/// length + bytes), records_size u64`, then the records. Only an uncompressed chunk's records
/// can be had.
fn unfinished_chunk_header(body: &[u8]) -> Result<(usize, &[u8]), String> {
    let torn = || "torn chunk header".to_owned();
    let clen = u32_at(body, 28).ok_or_else(torn)?;
    let name_end = 32usize.checked_add(clen as usize).ok_or_else(torn)?;
    let compression = body.get(32..name_end).ok_or_else(torn)?;
    if !compression.is_empty() {
        return Err(format!("{} compressed, nothing salvaged from it", String::from_utf8_lossy(compression)));
    }
    let records_size = u64_at(body, name_end).ok_or_else(torn)?;
    let start = name_end + 8;
    let data = &body[start..];
    let data = match usize::try_from(records_size) {
        Ok(n) if n <= data.len() => &data[..n],
        _ => data,
    };
    Ok((start, data))
}

/// Salvages the complete records of an unfinished chunk at `pos`, one by one as for a chunk
/// without CRC ([`chunk_records`]), stopping at the first that is torn or fails.
fn unfinished_chunk(buf: &[u8], pos: usize, s: &mut Salvage) -> Step {
    let body_start = pos + scan::FRAME_HEADER;
    let (start, data) = match unfinished_chunk_header(&buf[body_start..]) {
        Ok(x) => x,
        Err(why) => return Step::Damaged(format!("unfinished chunk at byte {pos}: {why}")),
    };
    let base = body_start + start;
    let mut end = base;
    let mut why = None;
    for inner in scan::Frames::new(data) {
        let inner = match inner {
            Ok(f) => f,
            Err((at, e)) => {
                why = Some(e.describe(base + at));
                break;
            }
        };
        if !matches!(inner.opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            why = Some(format!("{} at byte {} in a chunk", scan::record_label(inner.opcode), base + inner.start));
            break;
        }
        let record = match scan::parse(&inner, base) {
            Ok(r) => r,
            Err(e) => {
                why = Some(e);
                break;
            }
        };
        if let Record::Message { header, data } = &record {
            match s.contents.channels.get(&header.channel_id) {
                None => {
                    why = Some(format!("message at byte {} on unknown channel", base + inner.start));
                    break;
                }
                Some(c) if c.message_encoding == "cdr" && !scan::cdr_header_plausible(data) => {
                    why = Some(format!("message at byte {} is not CDR", base + inner.start));
                    break;
                }
                _ => {}
            }
        }
        s.contents.take(record);
        end = base + inner.end();
    }
    s.chunked = true;
    let why = why.unwrap_or_else(|| "all its records intact".into());
    Step::SalvagedTo(end, format!("unfinished chunk at byte {pos} ({why})"))
}

/// A chunk at `pos` whose length field is wrong but whose header, records and CRC (not 0)
/// are intact: its header read from the bytes after the length field, to the end of the
/// file. Returns the chunk and the offset just past its records.
fn chunk_by_its_header(buf: &[u8], pos: usize) -> Option<(scan::Chunk<'_>, usize)> {
    let rest = buf.get(pos + scan::FRAME_HEADER..)?;
    let Ok(Record::Chunk { header, data }) = mcap::parse_record(op::CHUNK, rest) else { return None };
    if header.uncompressed_crc == 0 {
        return None;
    }
    let end = data.as_ptr() as usize - rest.as_ptr() as usize + data.len();
    let chunk = scan::decode_chunk(&rest[..end], true).ok()?;
    Some((chunk, pos + scan::FRAME_HEADER + end))
}

/// Takes the records of a chunk that checks; returns the offset the next record starts at.
fn take_chunk(
    buf: &[u8],
    chunk: &scan::Chunk<'_>,
    body_start: usize,
    end: usize,
    s: &mut Salvage,
) -> Result<usize, String> {
    let records = chunk_records(chunk, &s.contents)?;
    for r in records {
        s.contents.take(r);
    }
    s.chunked = true;
    // Padding after the records is allowed, but a wrong length that still fits the file
    // would skip what follows: prefer the end of the records when a record starts there.
    let records_end = body_start + chunk.records_end;
    Ok(if records_end != end && !plausible_at(buf, end) && plausible_at(buf, records_end) { records_end } else { end })
}

/// The record at `pos`, kept if it checks; see [`recover`].
fn step(buf: &[u8], pos: usize, s: &mut Salvage) -> Step {
    let frame = match scan::frame_at(buf, pos) {
        Ok(frame) => frame,
        Err(FrameError::TooLong { opcode: op::CHUNK, .. }) => {
            if let Some((chunk, end)) = chunk_by_its_header(buf, pos) {
                if let Ok(next) = take_chunk(buf, &chunk, pos + scan::FRAME_HEADER, end, s) {
                    s.notes.push(format!("chunk at byte {pos}: length field damaged, records intact (CRC holds)"));
                    return Step::Next(next);
                }
            }
            // Unfinished (the writer died) or cut short.
            return unfinished_chunk(buf, pos, s);
        }
        Err(e) => return Step::Damaged(e.describe(pos)),
    };
    match frame.opcode {
        op::DATA_END | op::FOOTER => Step::End,
        op::CHUNK => {
            let body_start = pos + scan::FRAME_HEADER;
            let checked = match scan::decode_chunk(frame.body, false) {
                Ok(chunk) => take_chunk(buf, &chunk, body_start, frame.end(), s),
                Err(e @ scan::ChunkError::Header(_)) => match chunk_by_its_header(buf, pos) {
                    Some((chunk, end)) => take_chunk(buf, &chunk, body_start, end, s).inspect(|_| {
                        s.notes.push(format!("chunk at byte {pos}: length field damaged, records intact (CRC holds)"));
                    }),
                    None => Err(e.to_string()),
                },
                Err(e) => Err(e.to_string()),
            };
            match checked {
                Ok(next) => Step::Next(next),
                Err(why) => {
                    s.damaged_chunks += 1;
                    Step::Damaged(format!("chunk at byte {pos} (bytes {pos}..{}): {why}", frame.end()))
                }
            }
        }
        op::MESSAGE if s.chunked => Step::Damaged(format!("Message record at byte {pos} outside a chunk")),
        opcode if !scan::opcode_is_valid(opcode) => {
            Step::Damaged(format!("unknown opcode 0x{opcode:02x} at byte {pos}"))
        }
        opcode => {
            let record = match opcode {
                op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => match scan::parse(&frame, 0) {
                    Ok(r) => Some(r),
                    Err(e) => return Step::Damaged(e),
                },
                _ => None,
            };
            // A length that fits but is wrong lands the next record in the middle of data.
            if !plausible_at(buf, frame.end()) {
                return Step::Damaged(format!(
                    "{} at byte {pos} is followed by no plausible record at byte {}",
                    scan::record_label(opcode),
                    frame.end()
                ));
            }
            if let Some(r) = record {
                s.contents.take(r);
            }
            Step::Next(frame.end())
        }
    }
}

/// Takes the schemas and channels of the summary section (which repeats the data section's,
/// MCAP specification "Summary Section") when the footer ends the file and the summary's CRC
/// (not 0) holds, so that messages whose channel record was in a damaged chunk are kept.
fn preload_summary(buf: &[u8], s: &mut Salvage) {
    let Some(start) = footer_summary_start(buf).and_then(|v| usize::try_from(v).ok()) else { return };
    let footer = buf.len() - scan::FILE_TAIL;
    let Some(crc) = u32_at(buf, scan::summary_crc_end(footer)) else { return };
    if start < mcap::MAGIC.len() || start > footer || crc == 0 {
        return;
    }
    if crc32fast::hash(&buf[start..scan::summary_crc_end(footer)]) != crc {
        return;
    }
    for frame in scan::Frames::new(&buf[start..footer]) {
        let Ok(frame) = frame else { return };
        if matches!(frame.opcode, op::SCHEMA | op::CHANNEL) {
            if let Ok(record) = scan::parse(&frame, start) {
                s.contents.take(record);
            }
        }
    }
}

/// Scans a damaged file, resuming after each damaged stretch at the next offset where
/// [`resumes_at`] holds. An empty file or a cut magic (killed before the first flush) is an
/// empty recording; anything else without the MCAP magic is an error.
fn salvage(path: &Path, buf: &[u8]) -> Result<Salvage, BagError> {
    let mut s = Salvage::default();
    if buf.len() < mcap::MAGIC.len() && mcap::MAGIC.starts_with(buf) {
        s.notes.push(format!("{} bytes, no MCAP header", buf.len()));
        return Ok(s);
    }
    if !buf.starts_with(mcap::MAGIC) {
        return Err(BagError::corrupt(path, "not an MCAP file (bad magic), nothing to recover"));
    }
    preload_summary(buf, &mut s);
    let mut pos = mcap::MAGIC.len();
    // Writers that chunk put the first chunk right after the Header.
    if let Ok(header) = scan::frame_at(buf, pos).map(|f| f.end()) {
        s.chunked = buf.get(header) == Some(&op::CHUNK);
    }
    let mut damaged_from: Option<usize> = None;
    let mut ended = false;
    while pos < buf.len() {
        if let Some(from) = damaged_from {
            if !resumes_at(buf, pos, &s) {
                pos += 1;
                continue;
            }
            s.skip(from, pos);
            damaged_from = None;
        }
        match step(buf, pos, &mut s) {
            Step::Next(next) => pos = next,
            Step::End => {
                ended = true;
                break;
            }
            Step::Damaged(why) => {
                s.notes.push(why);
                damaged_from = Some(pos);
                pos += 1;
            }
            Step::SalvagedTo(end, why) => {
                s.notes.push(why);
                damaged_from = Some(end);
                pos = end;
            }
        }
    }
    if let Some(from) = damaged_from {
        s.skip(from, buf.len());
    }
    if !ended {
        s.notes.push(format!("file ends at byte {} without footer", buf.len()));
    }
    Ok(s)
}

/// The first few notes of a scan and how many more, on one line.
fn summarize(notes: &[String]) -> String {
    const SHOWN: usize = 4;
    let mut text = notes.iter().take(SHOWN).cloned().collect::<Vec<_>>().join("; ");
    if notes.len() > SHOWN {
        text.push_str(&format!("; and {} more", notes.len() - SHOWN));
    }
    text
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
    // Schema id 0 means "no schema" (MCAP specification): such a record is not kept.
    for (id, (name, encoding, data)) in contents.schemas.iter().filter(|(id, _)| **id != 0) {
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

/// The MCAP files of bag `dir`: those its metadata lists (`existing`), or every storage
/// file of the directory when the metadata is missing or unreadable.
///
/// # Errors
/// As [`recover`]: another storage, no file, or a sqlite3 file.
fn mcap_files(dir: &Path, existing: Option<&BagInfo>) -> Result<Vec<PathBuf>, BagError> {
    let paths: Vec<PathBuf> = match existing {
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
    Ok(paths)
}

/// One file's contents: read strictly if it is intact, else salvaged (with the salvage's
/// record of what was skipped).
///
/// # Errors
/// An unreadable file, or one that is not MCAP at all.
fn scan(path: &Path) -> Result<(PathBuf, McapContents, Option<Salvage>), BagError> {
    let buf = std::fs::read(path).map_err(|e| BagError::io(path, "read", e))?;
    match read_mcap_bytes(path, &buf) {
        Ok(contents) => Ok((path.to_path_buf(), contents, None)),
        Err(strict) => {
            let mut s = salvage(path, &buf)?;
            if s.notes.is_empty() {
                // The data section is intact; the summary is what failed.
                s.notes.push(match strict {
                    BagError::Corrupt { what, .. } => what,
                    other => other.to_string(),
                });
            }
            let contents = std::mem::take(&mut s.contents);
            Ok((path.to_path_buf(), contents, Some(s)))
        }
    }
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
    let paths = mcap_files(dir, existing.as_ref())?;
    // Scan everything first: the rewritten files carry the whole bag's metadata record.
    let scanned = paths.iter().map(|p| scan(p)).collect::<Result<Vec<_>, _>>()?;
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
        let mut report = FileRecovery {
            path: path.clone(),
            healthy: true,
            messages: file.message_count,
            bytes_dropped: 0,
            skipped: Vec::new(),
            damaged_chunks: 0,
            messages_dropped: 0,
            damage: None,
        };
        if let Some(s) = damage {
            let (_, dropped) = rewrite(path, contents, &info)?;
            report.healthy = false;
            report.messages_dropped = dropped;
            report.bytes_dropped = s.skipped.iter().map(|r| r.end - r.start).sum();
            report.skipped = s.skipped.clone();
            report.damaged_chunks = s.damaged_chunks;
            report.damage = Some(summarize(&s.notes));
        }
        report_files.push(report);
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
