//! Damaged and hostile bags: recover keeps every chunk that checks and nothing of one that
//! does not, no byte string makes info, reading or recover panic, errors are one plain line.
//!
//! Every damaged bag is made here from a bag written by this crate's `Writer`, with
//! deterministic damage (a fixed ChaCha8 seed, or proptest's seeded cases).

mod common;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use common::{copy_dir, fresh_dir, payload, spec};
use proptest::prelude::*;
use wncs_bag::{info, recover, BagError, Reader, RecoverStatus, Writer, WriterOptions};

const MAGIC: usize = 8;

/// A finished bag of `n` messages on two topics (log time = index) in chunks of about
/// `chunk_size` bytes; returns the bag directory and its one file.
fn bag(name: &str, n: u64, chunk_size: u64) -> (PathBuf, PathBuf) {
    let dir = fresh_dir(name);
    let mut w = Writer::create(&dir, WriterOptions::default().chunk_size(chunk_size)).expect("create");
    let ids = [w.add_topic(&spec("/y", "p/msg/Y", 5)).expect("y"), w.add_topic(&spec("/u", "p/msg/U", 1)).expect("u")];
    for i in 0..n {
        let t = (i % 2) as usize;
        w.write(ids[t], i, i, &payload(t, i as usize)).expect("write");
    }
    w.finish().expect("finish");
    let file = dir.join(format!("{name}_0.mcap"));
    (dir, file)
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// A top-level record of a healthy file: opcode, start, end.
fn records(buf: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut out = Vec::new();
    let mut pos = MAGIC;
    while pos + 9 <= buf.len() - MAGIC {
        let end = pos + 9 + u64_at(buf, pos + 1) as usize;
        out.push((buf[pos], pos, end));
        pos = end;
    }
    out
}

/// A chunk of a healthy uncompressed file: its byte range, where its records start, and the
/// log times of its messages.
struct ChunkAt {
    start: usize,
    end: usize,
    records_start: usize,
    times: Vec<u64>,
}

fn chunks(buf: &[u8]) -> Vec<ChunkAt> {
    records(buf)
        .into_iter()
        .filter(|(op, _, _)| *op == 0x06)
        .map(|(_, start, end)| {
            let body = start + 9;
            let clen = u32::from_le_bytes(buf[body + 28..body + 32].try_into().expect("4 bytes")) as usize;
            let records_start = body + 32 + clen + 8;
            let mut times = Vec::new();
            let mut pos = records_start;
            while pos < end {
                let len = u64_at(buf, pos + 1) as usize;
                if buf[pos] == 0x05 {
                    times.push(u64_at(buf, pos + 9 + 6));
                }
                pos += 9 + len;
            }
            ChunkAt { start, end, records_start, times }
        })
        .collect()
}

fn times(dir: &Path) -> BTreeSet<u64> {
    Reader::open(dir).expect("recovered bag reads").messages().map(|m| m.log_time_ns).collect()
}

/// Copies the bag, applies `damage` to its file, returns the copy's directory.
fn damaged(dir: &Path, file: &Path, label: &str, damage: impl FnOnce(&mut Vec<u8>)) -> PathBuf {
    let copy = fresh_dir(label);
    copy_dir(dir, &copy);
    let target = copy.join(file.file_name().expect("name"));
    let mut buf = std::fs::read(&target).expect("read");
    damage(&mut buf);
    std::fs::write(&target, &buf).expect("write");
    copy
}

#[test]
fn a_damaged_middle_chunk_loses_its_messages_and_no_others() {
    let (dir, file) = bag("one_chunk_src", 3000, 4096);
    let buf = std::fs::read(&file).expect("read");
    let all = chunks(&buf);
    assert!(all.len() > 20, "only {} chunks", all.len());
    let hit = &all[all.len() / 2];
    assert!(hit.end - hit.records_start > 512);
    let copy = damaged(&dir, &file, "one_chunk", |b| {
        for x in &mut b[hit.records_start + 200..hit.records_start + 456] {
            *x ^= 0xff;
        }
    });
    assert!(Reader::open(&copy).is_err(), "a chunk failing its CRC must not read");
    let report = recover(&copy).expect("recover");
    assert_eq!(report.status, RecoverStatus::Recovered);
    let f = &report.files[0];
    assert_eq!(f.damaged_chunks, 1, "{report}");
    assert!(f.skipped.iter().any(|r| r.start == hit.start as u64 && r.end >= hit.end as u64), "{report}");
    let want: BTreeSet<u64> = all.iter().filter(|c| c.start != hit.start).flat_map(|c| c.times.clone()).collect();
    assert_eq!(times(&copy), want);
    assert_eq!(f.messages, want.len() as u64);
    assert!(report.to_string().contains("1 damaged chunks"), "{report}");
}

#[test]
fn random_flips_lose_only_the_chunks_they_hit() {
    let (dir, file) = bag("flips_src", 30_000, 4096);
    let buf = std::fs::read(&file).expect("read");
    let all = chunks(&buf);
    // 200 flips in the data section, one of them in the first chunk (which holds the
    // schemas and channels: recover then takes them from the intact summary).
    let data_end = records(&buf).iter().find(|r| r.0 == 0x0f).expect("DataEnd").1;
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let mut hits: Vec<usize> = (0..199).map(|_| rng.gen_range(MAGIC..data_end)).collect();
    hits.push(all[0].records_start + 50);
    let copy = damaged(&dir, &file, "flips", |b| {
        for &at in &hits {
            b[at] ^= 1 << (at % 8);
        }
    });
    let report = recover(&copy).expect("recover");
    let untouched: Vec<&ChunkAt> =
        all.iter().filter(|c| !hits.iter().any(|&h| (c.start..c.end).contains(&h))).collect();
    assert!(untouched.len() > all.len() / 4, "{} of {} chunks untouched", untouched.len(), all.len());
    let got = times(&copy);
    for c in &untouched {
        assert!(c.times.iter().all(|t| got.contains(t)), "chunk at byte {} lost: {report}", c.start);
    }
    // Nothing of a chunk whose records were hit (its CRC fails) comes back.
    for c in all.iter().filter(|c| hits.iter().any(|&h| (c.records_start..c.end).contains(&h))) {
        assert!(c.times.iter().all(|t| !got.contains(t)), "chunk at byte {} kept: {report}", c.start);
    }
}

#[test]
fn a_header_of_length_u64_max_is_an_error_and_recovers() {
    let (dir, file) = bag("header_len_src", 400, 2048);
    let copy = damaged(&dir, &file, "header_len", |b| b[MAGIC + 1..MAGIC + 9].fill(0xff));
    let e = Reader::open(&copy).expect_err("damaged header");
    assert!(e.to_string().contains("header_len_src_0.mcap") && e.to_string().contains("byte 8"), "{e}");
    let _ = info(&copy);
    std::fs::remove_file(copy.join("metadata.yaml")).expect("rm");
    assert!(info(&copy).is_err());
    let report = recover(&copy).expect("recover");
    assert_eq!(report.files[0].messages, 400, "{report}");
    assert_eq!(times(&copy).len(), 400);
}

#[test]
fn an_empty_or_missing_file_beside_metadata_yaml_is_an_error_naming_it() {
    let (dir, file) = bag("empty_src", 50, 2048);
    let name = file.file_name().expect("name").to_string_lossy().into_owned();
    let empty = damaged(&dir, &file, "empty_file", Vec::clear);
    for e in [info(&empty).expect_err("empty file"), Reader::open(&empty).expect_err("empty file")] {
        assert!(matches!(&e, BagError::Corrupt { path, .. } if path.ends_with(&name)), "{e}");
        assert!(e.to_string().contains("empty"), "{e}");
    }
    let missing = damaged(&dir, &file, "missing_file", |_| {});
    std::fs::remove_file(missing.join(&name)).expect("rm");
    for e in [info(&missing).expect_err("missing file"), Reader::open(&missing).expect_err("missing file")] {
        assert!(matches!(&e, BagError::NotFound(p) if p.ends_with(&name)), "{e}");
    }
    let foreign = damaged(&dir, &file, "foreign_file", |b| b[..8].copy_from_slice(b"SQLite f"));
    assert!(info(&foreign).expect_err("not mcap").to_string().contains("bad magic"));
    let footerless = damaged(&dir, &file, "footerless_file", |b| b.truncate(b.len() / 2));
    assert!(info(&footerless).expect_err("no footer").to_string().contains("footer"));
}

/// The error, every error in its source chain, one line each, no ANSI escapes, no backtrace.
fn assert_plain(e: &BagError) {
    let mut next: Option<&dyn std::error::Error> = Some(e);
    while let Some(err) = next {
        let text = err.to_string();
        assert!(!text.contains('\x1b') && !text.contains('\n'), "{text:?}");
        assert!(!text.to_lowercase().contains("backtrace"), "{text:?}");
        next = err.source();
    }
}

#[test]
fn a_corrupted_summary_gives_a_plain_one_line_error() {
    let (dir, file) = bag("summary_src", 200, 2048);
    let buf = std::fs::read(&file).expect("read");
    let recs = records(&buf);
    let data_end = recs.iter().find(|r| r.0 == 0x0f).expect("DataEnd").2;
    let channel = *recs.iter().find(|r| r.0 == 0x04 && r.1 >= data_end).expect("summary channel");
    let footer = recs.last().expect("footer").1;
    // A summary Channel record whose topic length overruns it, once with the summary CRC
    // (a CRC mismatch) and once without (the record parser's error).
    let overrun =
        |b: &mut Vec<u8>| b[channel.1 + 9 + 4..channel.1 + 9 + 8].copy_from_slice(&0x7fff_ffffu32.to_le_bytes());
    for (label, zero_crc) in [("summary_crc", false), ("summary_parse", true)] {
        let copy = damaged(&dir, &file, label, |b| {
            overrun(b);
            if zero_crc {
                b[footer + 9 + 16..footer + 9 + 20].fill(0);
            }
        });
        let e = Reader::open(&copy).expect_err("corrupted summary");
        assert_plain(&e);
        assert!(e.to_string().contains("summary"), "{e}");
        let report = recover(&copy).expect("recover");
        assert_eq!(report.files[0].messages, 200);
        assert!(report.files[0].skipped.is_empty(), "{report}");
        assert_eq!(times(&copy).len(), 200);
    }
}

/// A mutation of a file: (kind, a, b), reduced modulo the file's size and records.
type Mutation = (u8, u64, u64);

fn mutate(buf: &mut Vec<u8>, starts: &[usize], (kind, a, b): Mutation) {
    if buf.is_empty() {
        return;
    }
    let at = (a % buf.len() as u64) as usize;
    match kind % 4 {
        0 => buf[at] ^= (b as u8) | 1,
        1 => buf.truncate(at),
        2 => {
            // Splice: a copy of some bytes of the file over another place.
            let len = (b % 512) as usize;
            let from = (b >> 16) as usize % buf.len();
            let piece: Vec<u8> = buf[from..(from + len).min(buf.len())].to_vec();
            let end = (at + piece.len()).min(buf.len());
            buf[at..end].copy_from_slice(&piece[..end - at]);
        }
        _ => {
            // A length field (top level or in a chunk) set to an extreme.
            let start = starts[at % starts.len()];
            let value = [0, 1, u64::MAX, u64::MAX - 8, 1 << 32, buf.len() as u64][(b % 6) as usize];
            if start + 9 <= buf.len() {
                buf[start + 1..start + 9].copy_from_slice(&value.to_le_bytes());
            }
        }
    }
}

fn small_bag() -> &'static (PathBuf, Vec<u8>, Vec<usize>) {
    static BAG: std::sync::OnceLock<(PathBuf, Vec<u8>, Vec<usize>)> = std::sync::OnceLock::new();
    BAG.get_or_init(|| {
        let (dir, file) = bag("prop_src", 40, 300);
        let buf = std::fs::read(&file).expect("read");
        let mut starts: Vec<usize> = records(&buf).iter().map(|r| r.1).collect();
        starts.extend(chunks(&buf).iter().map(|c| c.records_start));
        (dir, buf, starts)
    })
}

/// The rosbags fixture (zstd chunks): its directory, bytes and record starts.
fn zstd_bag() -> &'static (PathBuf, Vec<u8>, Vec<usize>) {
    static BAG: std::sync::OnceLock<(PathBuf, Vec<u8>, Vec<usize>)> = std::sync::OnceLock::new();
    BAG.get_or_init(|| {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/rosbags_mcap");
        let buf = std::fs::read(dir.join("rosbags_mcap.mcap")).expect("read fixture");
        let starts = records(&buf).iter().map(|r| r.1).collect();
        (dir, buf, starts)
    })
}

/// Mutates a copy of `bag`'s file and checks that info, reading every message and recover
/// return (an error or not) and that a bag recover returns Ok for reads.
fn never_panics(
    bag: &(PathBuf, Vec<u8>, Vec<usize>),
    file: &str,
    label: &str,
    mutations: &[Mutation],
    keep_metadata: bool,
) -> Result<(), TestCaseError> {
    let (src, original, starts) = bag;
    let mut buf = original.clone();
    for m in mutations {
        mutate(&mut buf, starts, *m);
    }
    let dir = fresh_dir(label);
    copy_dir(src, &dir);
    std::fs::write(dir.join(file), &buf).expect("write");
    if !keep_metadata {
        std::fs::remove_file(dir.join("metadata.yaml")).expect("rm");
    }
    let _ = info(&dir);
    if let Ok(r) = Reader::open(&dir) {
        let _ = r.messages().map(|m| m.data.len()).sum::<usize>();
    }
    if let Ok(report) = recover(&dir) {
        let r = Reader::open(&dir);
        prop_assert!(r.is_ok(), "recovered bag does not read: {:?}\n{report}", r.err());
        let _ = info(&dir);
    }
    Ok(())
}

fn mutations() -> impl Strategy<Value = Vec<Mutation>> {
    proptest::collection::vec((any::<u8>(), any::<u64>(), any::<u64>()), 1..6)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 64,
        failure_persistence: None,
        rng_seed: proptest::test_runner::RngSeed::Fixed(23),
        ..ProptestConfig::default()
    })]

    #[test]
    fn no_mutation_makes_info_reading_or_recover_panic(mutations in mutations(), keep_metadata in any::<bool>()) {
        never_panics(small_bag(), "prop_src_0.mcap", "prop_case", &mutations, keep_metadata)?;
    }

    #[test]
    fn no_mutation_of_a_zstd_bag_makes_info_reading_or_recover_panic(mutations in mutations(), keep_metadata in any::<bool>()) {
        never_panics(zstd_bag(), "rosbags_mcap.mcap", "prop_zstd_case", &mutations, keep_metadata)?;
    }
}
