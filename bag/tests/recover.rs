//! Recovery after a killed writer: every message flushed before the cut comes back, the
//! recovered bag reads, a healthy bag is left alone, garbage gives errors (never panics).

mod common;

use std::path::{Path, PathBuf};

use common::{copy_dir, fresh_dir, payload, spec};
use wncs_bag::{read_metadata, recover, BagError, Reader, RecoverStatus, Writer, WriterOptions};

const N: usize = 300;
const K: usize = 25;

struct Killed {
    dir: PathBuf,
    file: PathBuf,
    /// (file length after the flush, messages written before it), one per flush.
    flushes: Vec<(u64, usize)>,
    written: Vec<(String, u64, Vec<u8>)>,
}

/// Writes N messages on two topics, flushing every K, then "dies": the writer is forgotten,
/// so no footer, no metadata.yaml, and whatever sat in its buffer is lost, as on SIGKILL.
fn killed_bag(name: &str) -> Killed {
    let dir = fresh_dir(name);
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    let ids = [w.add_topic(&spec("/y", "p/msg/Y", 5)).expect("y"), w.add_topic(&spec("/u", "p/msg/U", 1)).expect("u")];
    let file = dir.join(format!("{name}_0.mcap"));
    let mut flushes = Vec::new();
    let mut written = Vec::new();
    for i in 0..N {
        let t = i % 2;
        let time = 1_000 + i as u64;
        let data = payload(t, i);
        w.write(ids[t], time, time, &data).expect("write");
        written.push((["/y", "/u"][t].to_owned(), time, data));
        if (i + 1) % K == 0 {
            w.flush().expect("flush");
            flushes.push((std::fs::metadata(&file).expect("stat").len(), i + 1));
        }
    }
    std::mem::forget(w);
    Killed { dir, file, flushes, written }
}

fn read_all(dir: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let r = Reader::open(dir).expect("recovered bag opens");
    r.messages().map(|m| (m.topic_name.to_owned(), m.log_time_ns, m.data.to_vec())).collect()
}

/// Cuts a copy of the killed bag at `cut` bytes, recovers it, checks the flushed prefix.
fn cut_and_recover(k: &Killed, label: &str, cut: u64) -> usize {
    let dir = fresh_dir(&format!("cut_{label}"));
    copy_dir(&k.dir, &dir);
    let file = dir.join(k.file.file_name().expect("name"));
    let f = std::fs::OpenOptions::new().write(true).open(&file).expect("open copy");
    f.set_len(cut).expect("truncate");
    drop(f);
    let report = recover(&dir).expect("recover");
    assert_eq!(report.status, RecoverStatus::Recovered);
    assert!(report.wrote_metadata);
    let flushed = k.flushes.iter().filter(|(len, _)| *len <= cut).map(|(_, n)| *n).max().unwrap_or(0);
    let got = read_all(&dir);
    assert!(got.len() >= flushed, "cut {cut}: {} recovered < {flushed} flushed", got.len());
    assert_eq!(got[..], k.written[..got.len()], "cut {cut}: recovered messages differ");
    let total: u64 = report.messages_per_topic.values().sum();
    assert_eq!(total as usize, got.len());
    assert_eq!(read_metadata(&dir).expect("metadata").message_count as usize, got.len());
    // Recovering again finds a healthy bag and changes nothing.
    let before = std::fs::read(&file).expect("read");
    assert_eq!(recover(&dir).expect("again").status, RecoverStatus::Healthy);
    assert_eq!(std::fs::read(&file).expect("read"), before);
    got.len()
}

#[test]
fn every_flushed_message_survives_a_cut() {
    let k = killed_bag("killed");
    assert!(!k.dir.join("metadata.yaml").exists());
    assert!(Reader::open(&k.dir).is_err(), "a footerless file must not read as complete");
    let on_disk = std::fs::metadata(&k.file).expect("stat").len();
    let (f3, _) = k.flushes[3];
    let (f4, _) = k.flushes[4];
    // Right after a flush, and the whole file as the kill left it.
    cut_and_recover(&k, "after_flush", f3);
    let all = cut_and_recover(&k, "as_killed", on_disk);
    assert!(all >= k.flushes.last().expect("flushes").1);
    // A few bytes into the next chunk's header / first record.
    cut_and_recover(&k, "mid_record", f3 + 13);
    cut_and_recover(&k, "mid_header", f3 + 40);
    // Half-way through a chunk that was on disk: its intact records are salvaged too.
    let mid = cut_and_recover(&k, "mid_chunk", (f3 + f4) / 2);
    assert!(mid > k.flushes[3].1, "records of the unfinished chunk were not salvaged");
    // Inside the MCAP header: an empty but valid bag.
    assert_eq!(cut_and_recover(&k, "in_header", 12), 0);
    assert_eq!(cut_and_recover(&k, "empty", 0), 0);
}

#[test]
fn healthy_bag_is_left_alone() {
    let dir = fresh_dir("healthy");
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    let a = w.add_topic(&spec("/a", "p/msg/A", 1)).expect("a");
    for i in 0..20u64 {
        w.write(a, i, i, &payload(0, i as usize)).expect("write");
    }
    w.finish().expect("finish");
    let mcap = std::fs::read(dir.join("healthy_0.mcap")).expect("read");
    let yaml = std::fs::read(dir.join("metadata.yaml")).expect("read");
    let report = recover(&dir).expect("recover");
    assert_eq!(report.status, RecoverStatus::Healthy);
    assert!(!report.wrote_metadata);
    assert_eq!(report.bytes_dropped, 0);
    assert_eq!(report.messages_per_topic.get("/a"), Some(&20));
    assert!(report.to_string().contains("healthy, nothing changed"));
    assert_eq!(std::fs::read(dir.join("healthy_0.mcap")).expect("read"), mcap);
    assert_eq!(std::fs::read(dir.join("metadata.yaml")).expect("read"), yaml);
}

#[test]
fn killed_split_bag_keeps_its_closed_files() {
    let dir = fresh_dir("killed_split");
    let mut w = Writer::create(&dir, WriterOptions::default().max_bag_size(Some(3000))).expect("create");
    let a = w.add_topic(&spec("/a", "p/msg/A", 1)).expect("a");
    let mut written = Vec::new();
    for i in 0..200usize {
        let data = payload(0, i);
        w.write(a, i as u64, i as u64, &data).expect("write");
        written.push(data);
        if i % 10 == 9 {
            w.flush().expect("flush");
        }
    }
    std::mem::forget(w);
    let report = recover(&dir).expect("recover");
    assert!(report.files.len() >= 3);
    assert!(report.files[..report.files.len() - 1].iter().all(|f| f.healthy));
    assert!(!report.files.last().expect("last").healthy);
    let r = Reader::open(&dir).expect("open");
    let got: Vec<Vec<u8>> = r.messages().map(|m| m.data.to_vec()).collect();
    assert!(got.len() >= 200, "only {} of 200 flushed messages", got.len());
    assert_eq!(got, written[..got.len()]);
}

#[test]
fn garbage_gives_errors_naming_the_file() {
    assert!(matches!(recover(Path::new("/nonexistent/bag")), Err(BagError::NotFound(_))));
    assert!(matches!(Reader::open(Path::new("/nonexistent/bag")), Err(BagError::NotFound(_))));
    assert!(matches!(wncs_bag::info(Path::new("/nonexistent/bag")), Err(BagError::NotFound(_))));

    let dir = fresh_dir("garbage");
    std::fs::create_dir_all(&dir).expect("mkdir");
    let junk = dir.join("garbage_0.mcap");
    let bytes: Vec<u8> = (0..5000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8).collect();
    std::fs::write(&junk, &bytes).expect("write");
    let e = recover(&dir).expect_err("random bytes");
    assert!(matches!(&e, BagError::Corrupt { path, .. } if *path == junk), "{e}");
    let e = Reader::open(&dir).expect_err("random bytes");
    assert!(e.to_string().contains("garbage_0.mcap"), "{e}");

    let db = dir.join("x.db3");
    std::fs::write(&db, &bytes).expect("write");
    let e = Reader::open(&db).expect_err("random sqlite");
    assert!(e.to_string().contains("x.db3"), "{e}");

    std::fs::write(dir.join("metadata.yaml"), "rosbag2_bagfile_information: [1, 2").expect("write");
    assert!(matches!(wncs_bag::info(&dir), Err(BagError::Metadata { .. })));
}

#[test]
fn truncation_at_any_offset_never_panics() {
    let dir = fresh_dir("every_offset_src");
    let mut w = Writer::create(&dir, WriterOptions::default().chunk_size(300)).expect("create");
    let a = w.add_topic(&spec("/a", "p/msg/A", 1)).expect("a");
    for i in 0..30u64 {
        w.write(a, i, i, &payload(0, i as usize)).expect("write");
    }
    w.finish().expect("finish");
    let full = std::fs::read(dir.join("every_offset_src_0.mcap")).expect("read");
    let work = fresh_dir("every_offset");
    std::fs::create_dir_all(&work).expect("mkdir");
    let file = work.join("every_offset_0.mcap");
    let mut last = 0;
    for cut in (0..full.len()).step_by(11) {
        std::fs::write(&file, &full[..cut]).expect("write");
        let _ = std::fs::remove_file(work.join("metadata.yaml"));
        let _ = Reader::open(&file);
        let report = recover(&work).expect("prefix of a valid MCAP is recoverable");
        let n = Reader::open(&work).expect("recovered reads").messages().count();
        assert!(n >= last || cut < 20, "cut {cut}: {n} < {last}");
        assert_eq!(report.messages_per_topic.values().sum::<u64>() as usize, n);
        last = n;
    }
    assert_eq!(last, 30);
}
