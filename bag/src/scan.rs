//! MCAP record framing checked against the bytes present, chunk decoding with its CRC, and
//! plain one-line texts for `mcap` errors.
//!
//! An MCAP file is the magic, then records `opcode: u8, length: u64 LE, body`, then the magic
//! (MCAP specification, "Records"). Every length here is checked against what is left of the
//! buffer before a body is handed to [`mcap::parse_record`], and chunks are decompressed and
//! CRC-checked here, so the `mcap` crate only ever parses one complete record body. (Its
//! streaming readers trust the lengths: see `panic_free` in `tests/hostile.rs`.) Attachment
//! bodies are never parsed: this crate does not use them, and `parse_record` slices an
//! attachment body shorter than its header plus CRC out of bounds.

/// The most bytes a compressed chunk may claim to hold (writers chunk at a few MiB): a
/// header claiming more is damage or a decompression bomb, not a chunk to inflate.
const MAX_UNCOMPRESSED_CHUNK: u64 = 1 << 30;

use std::borrow::Cow;
use std::io::Read as _;

use mcap::records::{op, Record};

/// Opcode and length in front of every record body.
pub(crate) const FRAME_HEADER: usize = 9;

/// A Footer record: its frame header and its body (summary start, summary offset start,
/// summary CRC, 8 + 8 + 4 bytes).
pub(crate) const FOOTER_RECORD: usize = FRAME_HEADER + 20;

/// The footer record and the closing magic: the last bytes of every finished MCAP file.
pub(crate) const FILE_TAIL: usize = FOOTER_RECORD + mcap::MAGIC.len();

/// The end of the summary CRC's span for a footer record at `footer`: the summary and the
/// footer up to its CRC field.
pub(crate) fn summary_crc_end(footer: usize) -> usize {
    footer + FRAME_HEADER + 16
}

/// The name of an opcode of the MCAP specification (0x01..=0x0f), `None` for any other.
pub(crate) fn opcode_name(opcode: u8) -> Option<&'static str> {
    Some(match opcode {
        op::HEADER => "Header",
        op::FOOTER => "Footer",
        op::SCHEMA => "Schema",
        op::CHANNEL => "Channel",
        op::MESSAGE => "Message",
        op::CHUNK => "Chunk",
        op::MESSAGE_INDEX => "MessageIndex",
        op::CHUNK_INDEX => "ChunkIndex",
        op::ATTACHMENT => "Attachment",
        op::ATTACHMENT_INDEX => "AttachmentIndex",
        op::STATISTICS => "Statistics",
        op::METADATA => "Metadata",
        op::METADATA_INDEX => "MetadataIndex",
        op::SUMMARY_OFFSET => "SummaryOffset",
        op::DATA_END => "DataEnd",
        _ => return None,
    })
}

/// An opcode a writer may use: one of the specification's, or a private one (>= 0x80).
pub(crate) fn opcode_is_valid(opcode: u8) -> bool {
    opcode_name(opcode).is_some() || opcode >= 0x80
}

/// `Chunk record (0x06)` or `record 0x42`, for messages.
pub(crate) fn record_label(opcode: u8) -> String {
    match opcode_name(opcode) {
        Some(name) => format!("{name} record (0x{opcode:02x})"),
        None => format!("record 0x{opcode:02x}"),
    }
}

/// One record whose body lies wholly inside the buffer.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame<'a> {
    pub(crate) opcode: u8,
    /// Offset of the opcode in the buffer.
    pub(crate) start: usize,
    pub(crate) body: &'a [u8],
}

impl Frame<'_> {
    /// Offset just past the body.
    pub(crate) fn end(&self) -> usize {
        self.start + FRAME_HEADER + self.body.len()
    }
}

/// Why no record could be framed at an offset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum FrameError {
    /// Fewer than 9 bytes left (`available` of them).
    TornHeader { available: usize },
    /// The length field says more than the buffer holds after the header.
    TooLong { opcode: u8, announced: u64, available: u64 },
}

impl FrameError {
    /// A one-line description, `at` being the absolute offset of the record.
    pub(crate) fn describe(&self, at: usize) -> String {
        match *self {
            FrameError::TornHeader { available } => {
                format!("torn record header at byte {at} ({available} of 9 bytes present)")
            }
            FrameError::TooLong { opcode, announced, available } => {
                format!("{} at byte {at} announces {announced} bytes, {available} present", record_label(opcode))
            }
        }
    }
}

/// The record starting at `pos` of `buf`.
pub(crate) fn frame_at(buf: &[u8], pos: usize) -> Result<Frame<'_>, FrameError> {
    let rest = buf.get(pos..).unwrap_or_default();
    let Some((header, body)) = rest.split_first_chunk::<FRAME_HEADER>() else {
        return Err(FrameError::TornHeader { available: rest.len() });
    };
    let opcode = header[0];
    let mut len = [0; 8];
    len.copy_from_slice(&header[1..]);
    let announced = u64::from_le_bytes(len);
    match usize::try_from(announced) {
        Ok(n) if n <= body.len() => Ok(Frame { opcode, start: pos, body: &body[..n] }),
        _ => Err(FrameError::TooLong { opcode, announced, available: body.len() as u64 }),
    }
}

/// Parses a framed record with the `mcap` crate; attachments are refused (see the module
/// docs). The error says which record, where, and why, on one line.
pub(crate) fn parse<'a>(frame: &Frame<'a>, base: usize) -> Result<Record<'a>, String> {
    let at = base + frame.start;
    if frame.opcode == op::ATTACHMENT {
        return Err(format!("{} at byte {at} is not read by this crate", record_label(frame.opcode)));
    }
    mcap::parse_record(frame.opcode, frame.body)
        .map_err(|e| format!("{} at byte {at} does not parse: {}", record_label(frame.opcode), plain_mcap_error(&e)))
}

/// The text of an `mcap` error on one line, without the ANSI-coloured backtrace that its
/// `binrw` parse errors carry in their `Display`.
pub(crate) fn plain_mcap_error(e: &mcap::McapError) -> String {
    let text = match e {
        mcap::McapError::Parse(b) => match b.root_cause().to_string() {
            t if t.is_empty() => e.to_string(),
            t => t,
        },
        other => other.to_string(),
    };
    one_line(&text)
}

/// The first line of `text` without ANSI escape sequences (CSI `ESC [ ... final byte`).
pub(crate) fn one_line(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        match c {
            '\x1b' => {
                if chars.next() == Some('[') {
                    for c in chars.by_ref() {
                        if ('@'..='~').contains(&c) {
                            break;
                        }
                    }
                }
            }
            '\n' | '\r' => break,
            c => out.push(c),
        }
    }
    out.trim().to_owned()
}

/// How a chunk's records were checked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ChunkCrc {
    /// The chunk's `uncompressed_crc` matches its records.
    Holds,
    /// The chunk has no CRC (0): its records need other checks.
    Absent,
}

/// Why a chunk's records cannot be had.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum ChunkError {
    /// The chunk header does not parse, or its sizes do not fit the record.
    Header(String),
    /// A compression this crate does not read.
    Unsupported(String),
    /// The compressed records do not decompress to `uncompressed_size` bytes.
    Decompress(String),
    /// The records do not match the chunk's CRC.
    Crc { saved: u32, calculated: u32 },
}

impl std::fmt::Display for ChunkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ChunkError::Header(what) => write!(f, "bad chunk header: {what}"),
            ChunkError::Unsupported(name) => write!(f, "chunk compression `{name}` not supported"),
            ChunkError::Decompress(what) => write!(f, "records do not decompress: {what}"),
            ChunkError::Crc { saved, calculated } => {
                write!(f, "CRC mismatch (stored {saved:08x}, computed {calculated:08x})")
            }
        }
    }
}

/// A chunk's uncompressed records, and whether its CRC vouches for them.
pub(crate) struct Chunk<'a> {
    /// Offset in the record body just past the (compressed) records.
    pub(crate) records_end: usize,
    pub(crate) records: Cow<'a, [u8]>,
    pub(crate) crc: ChunkCrc,
}

/// Parses a Chunk record body, decompresses its records (none or zstd) and checks the CRC.
/// With `exact`, the records must end exactly at the end of the body (no padding), a
/// stricter test used when looking for the next chunk in damaged bytes.
pub(crate) fn decode_chunk(body: &[u8], exact: bool) -> Result<Chunk<'_>, ChunkError> {
    let (header, data) = match mcap::parse_record(op::CHUNK, body) {
        Ok(Record::Chunk { header, data: Cow::Borrowed(data) }) => (header, data),
        Ok(_) => return Err(ChunkError::Header("not a chunk".into())),
        Err(e) => return Err(ChunkError::Header(plain_mcap_error(&e))),
    };
    let data_end = data.as_ptr() as usize - body.as_ptr() as usize + data.len();
    if exact && data_end != body.len() {
        return Err(ChunkError::Header("records do not end the record".into()));
    }
    let records: Cow<'_, [u8]> = match header.compression.as_str() {
        "" => Cow::Borrowed(data),
        "zstd" => {
            let mut out = Vec::new();
            let limit = header.uncompressed_size;
            if limit > MAX_UNCOMPRESSED_CHUNK {
                return Err(ChunkError::Decompress(format!(
                    "the header says {limit} bytes uncompressed, more than the {MAX_UNCOMPRESSED_CHUNK} a chunk may hold"
                )));
            }
            let decoder = zstd::stream::read::Decoder::with_buffer(data)
                .map_err(|e| ChunkError::Decompress(one_line(&e.to_string())))?;
            decoder
                .take(limit.saturating_add(1))
                .read_to_end(&mut out)
                .map_err(|e| ChunkError::Decompress(one_line(&e.to_string())))?;
            if out.len() as u64 != limit {
                return Err(ChunkError::Decompress(format!("{} bytes or more, header says {limit}", out.len())));
            }
            Cow::Owned(out)
        }
        other => return Err(ChunkError::Unsupported(other.to_owned())),
    };
    let crc = if header.uncompressed_crc == 0 {
        ChunkCrc::Absent
    } else {
        let calculated = crc32fast::hash(&records);
        if calculated != header.uncompressed_crc {
            return Err(ChunkError::Crc { saved: header.uncompressed_crc, calculated });
        }
        ChunkCrc::Holds
    };
    Ok(Chunk { records_end: data_end, records, crc })
}

/// The records of a chunk, or of any buffer holding records back to back, as frames; a
/// record that does not fit ends the iteration with its error and offset.
pub(crate) struct Frames<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Frames<'a> {
    pub(crate) fn new(buf: &'a [u8]) -> Self {
        Frames { buf, pos: 0 }
    }
}

impl<'a> Iterator for Frames<'a> {
    type Item = Result<Frame<'a>, (usize, FrameError)>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.pos >= self.buf.len() {
            return None;
        }
        match frame_at(self.buf, self.pos) {
            Ok(frame) => {
                self.pos = frame.end();
                Some(Ok(frame))
            }
            Err(e) => {
                let at = self.pos;
                self.pos = self.buf.len();
                Some(Err((at, e)))
            }
        }
    }
}

/// Whether `data` starts like a CDR-serialized ROS 2 message: a 4-byte encapsulation
/// header whose representation identifier is one of the OMG DDS-XTypes 1.3 ids 0x0000..=0x000b
/// (plain, parameter-list and XCDR2 CDR, big or little endian).
pub(crate) fn cdr_header_plausible(data: &[u8]) -> bool {
    data.len() >= 4 && data[0] == 0 && data[1] <= 0x0b
}
