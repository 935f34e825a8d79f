//! Recording throughput of [`wncs_bag::Writer`] for small messages, and reading back:
//! `cargo bench -p wncs_bag --bench throughput` prints a table (BENCHMARKS.md).
//!
//! Each case writes `N` CDR-sized messages of `size` bytes over `topics` topics into a
//! fresh bag in the system's temporary directory, flushing every 50 000 messages (what the
//! recorder's 50 ms flush does at 1 M messages/s), then finishes the bag; the read case opens
//! it and iterates every message.

use std::time::Instant;
use wncs_bag::{QosProfile, Reader, Reliability, TopicSpec, Writer, WriterOptions};

const N: u64 = 1_000_000;

fn case(size: usize, topics: usize) -> (f64, f64, f64) {
    let dir = std::env::temp_dir().join(format!("wncs-bag-bench-{}-{size}-{topics}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let started = Instant::now();
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("a fresh bag");
    let qos = wncs_bag::render_qos_profiles(&[QosProfile::keep_last(10, Reliability::Reliable)]);
    let channels: Vec<_> = (0..topics)
        .map(|t| {
            w.add_topic(&TopicSpec {
                name: format!("/bench/t{t}"),
                type_name: "std_msgs/msg/ByteMultiArray".into(),
                schema: String::new(),
                type_hash: String::new(),
                offered_qos_profiles: qos.clone(),
            })
            .expect("a topic")
        })
        .collect();
    let mut data = vec![0u8; size];
    data[1] = 1;
    for i in 0..N {
        w.write(channels[i as usize % topics], i * 1000, i * 1000, &data).expect("write");
        if i % 50_000 == 49_999 {
            w.flush().expect("flush");
        }
    }
    let info = w.finish().expect("finish");
    let write_s = started.elapsed().as_secs_f64();
    let started = Instant::now();
    let r = Reader::open(&dir).expect("open");
    let read = r.messages().count() as u64;
    let read_s = started.elapsed().as_secs_f64();
    assert_eq!(read, N);
    let mb = info.bag_size as f64 / 1e6;
    let _ = std::fs::remove_dir_all(&dir);
    (N as f64 / write_s, N as f64 / read_s, mb)
}

fn main() {
    println!("{:>8} {:>7} {:>16} {:>16} {:>10}", "bytes", "topics", "write msg/s", "read msg/s", "bag MB");
    for (size, topics) in [(16, 1), (64, 1), (64, 20), (256, 20)] {
        let (w, r, mb) = case(size, topics);
        println!("{size:>8} {topics:>7} {w:>16.0} {r:>16.0} {mb:>10.1}");
    }
}
