//! Bags written by the Python `rosbags` 0.11.9 package (`tests/data/make_fixtures.py`): mcap
//! storage with zstd chunks and sqlite3 storage, compared with what the script wrote.

use std::path::{Path, PathBuf};

use wncs_bag::{info, Reader};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data").join(name)
}

struct Expected {
    topics: Vec<(String, String, String, String)>,
    messages: Vec<(String, u64, Vec<u8>)>,
}

fn hex(s: &str) -> Vec<u8> {
    (0..s.len()).step_by(2).map(|i| u8::from_str_radix(&s[i..i + 2], 16).expect("hex")).collect()
}

fn expected() -> Expected {
    let text = std::fs::read_to_string(data("rosbags_expected.json")).expect("expected json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("json");
    let s = |x: &serde_json::Value| x.as_str().expect("string").to_owned();
    Expected {
        topics: v["topics"]
            .as_array()
            .expect("topics")
            .iter()
            .map(|t| (s(&t["name"]), s(&t["type"]), s(&t["type_hash"]), s(&t["definition"])))
            .collect(),
        messages: v["messages"]
            .as_array()
            .expect("messages")
            .iter()
            .map(|m| (s(&m["topic"]), m["timestamp"].as_u64().expect("ts"), hex(m["data"].as_str().expect("data"))))
            .collect(),
    }
}

fn check(bag: &Path) {
    let want = expected();
    let r = Reader::open(bag).expect("open rosbags bag");
    assert_eq!(r.topics().len(), want.topics.len());
    for (t, (name, type_name, hash, definition)) in r.topics().iter().zip(&want.topics) {
        assert_eq!(&t.name, name);
        assert_eq!(&t.type_name, type_name);
        assert_eq!(&t.type_hash, hash);
        assert_eq!(&t.schema, definition);
        assert_eq!(t.serialization_format, "cdr");
        assert!(t.offered_qos_profiles.contains("reliability:"), "{}", t.offered_qos_profiles);
        let n = want.messages.iter().filter(|m| &m.0 == name).count() as u64;
        assert_eq!(t.message_count, n);
    }
    let got: Vec<(String, u64, Vec<u8>)> =
        r.messages().map(|m| (m.topic_name.to_owned(), m.log_time_ns, m.data.to_vec())).collect();
    assert_eq!(got, want.messages);
    assert!(r.messages().all(|m| m.publish_time_ns == m.log_time_ns));

    let i = info(bag).expect("info");
    assert_eq!(i.message_count, want.messages.len() as u64);
    assert_eq!(i.ros_distro, "rosbags");
    assert!(i.bag_size > 0);
}

#[test]
fn reads_rosbags_mcap_with_zstd_chunks() {
    check(&data("rosbags_mcap"));
    assert_eq!(info(&data("rosbags_mcap")).expect("info").storage_identifier, "mcap");
}

#[test]
fn reads_rosbags_sqlite3() {
    check(&data("rosbags_sqlite3"));
    assert_eq!(info(&data("rosbags_sqlite3")).expect("info").storage_identifier, "sqlite3");
}

#[test]
fn reads_a_single_rosbags_mcap_file() {
    let r = Reader::open(&data("rosbags_mcap/rosbags_mcap.mcap")).expect("open file");
    assert_eq!(r.messages().count(), expected().messages.len());
    assert_eq!(r.topics()[0].name, "/chatter");
}
