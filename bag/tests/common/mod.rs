//! Shared helpers of the integration tests.
// Each test crate uses a different subset of the helpers.
#![allow(dead_code)]

use std::path::PathBuf;

use wncs_bag::{render_qos_profiles, QosProfile, Reliability, TopicSpec};

/// A fresh (non-existing) path under cargo's per-target temp dir.
pub fn fresh_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("wncs_bag_tests").join(name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).expect("clean old test dir");
    }
    std::fs::create_dir_all(dir.parent().expect("has parent")).expect("create test root");
    dir
}

/// A topic spec with a two-part ros2msg schema and a real-looking hash.
pub fn spec(name: &str, type_name: &str, depth: u64) -> TopicSpec {
    TopicSpec {
        name: name.to_owned(),
        type_name: type_name.to_owned(),
        schema: format!(
            "std_msgs/Header header\nfloat64 value\n{}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n",
            "=".repeat(80)
        ),
        type_hash: format!("RIHS01_{}", "ab".repeat(32)),
        offered_qos_profiles: render_qos_profiles(&[QosProfile::keep_last(depth, Reliability::Reliable)]),
    }
}

/// Deterministic payload of message `i` on topic `t`: a CDR header and varying bytes.
pub fn payload(t: usize, i: usize) -> Vec<u8> {
    let mut v = vec![0x00, 0x01, 0x00, 0x00];
    v.extend((0..(8 + (i * 7 + t * 3) % 40)).map(|k| (k * 31 + i * 7 + t) as u8));
    v
}

/// Copies every file of `src` into the fresh directory `dst`.
pub fn copy_dir(src: &std::path::Path, dst: &std::path::Path) {
    std::fs::create_dir_all(dst).expect("create copy");
    for e in std::fs::read_dir(src).expect("read src") {
        let p = e.expect("entry").path();
        std::fs::copy(&p, dst.join(p.file_name().expect("name"))).expect("copy file");
    }
}
