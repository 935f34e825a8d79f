//! Write a bag with this crate, read it back: exact bytes, times, topics, metadata.yaml.

mod common;

use common::{fresh_dir, payload, spec};
use wncs_bag::{info, read_metadata, BagError, Reader, TopicSpec, Writer, WriterOptions};

const T0: u64 = 1_700_000_000_000_000_000;

/// Writes `n` messages round-robin on three topics; returns (topic, log, publish, data) in
/// write order.
fn write_three_topics(w: &mut Writer, n: usize) -> Vec<(usize, u64, u64, Vec<u8>)> {
    let specs: Vec<TopicSpec> = vec![
        spec("/estimate", "wncs_msgs/msg/FaultEstimate", 10),
        spec("/y", "wncs_msgs/msg/Measurement", 5),
        spec("/u", "wncs_msgs/msg/Command", 1),
    ];
    let ids: Vec<_> = specs.iter().map(|s| w.add_topic(s).expect("add topic")).collect();
    let mut written = Vec::new();
    for i in 0..n {
        let t = i % 3;
        let log = T0 + (i as u64) * 1_000_000;
        let publish = log - 250_000;
        let data = payload(t, i);
        w.write(ids[t], log, publish, &data).expect("write");
        written.push((t, log, publish, data));
    }
    written
}

#[test]
fn round_trip_exact_bytes_and_times() {
    let dir = fresh_dir("round_trip");
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    let written = write_three_topics(&mut w, 90);
    let info = w.finish().expect("finish");
    assert_eq!(info.message_count, 90);
    assert!(dir.join("round_trip_0.mcap").is_file());

    let r = Reader::open(&dir).expect("open");
    let names: Vec<&str> = r.topics().iter().map(|t| t.name.as_str()).collect();
    assert_eq!(names, ["/estimate", "/y", "/u"]);
    let s = spec("/y", "wncs_msgs/msg/Measurement", 5);
    let y = &r.topics()[1];
    assert_eq!(y.type_name, s.type_name);
    assert_eq!(y.schema, s.schema);
    assert_eq!(y.schema_encoding, "ros2msg");
    assert_eq!(y.type_hash, s.type_hash);
    assert_eq!(y.offered_qos_profiles, s.offered_qos_profiles);
    assert_eq!(y.message_count, 30);

    let read: Vec<_> = r.messages().map(|m| (m.topic, m.log_time_ns, m.publish_time_ns, m.data.to_vec())).collect();
    assert_eq!(read, written);
}

#[test]
fn messages_come_in_log_time_order_and_by_topic() {
    let dir = fresh_dir("order");
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    let a = w.add_topic(&spec("/a", "p/msg/A", 1)).expect("a");
    let b = w.add_topic(&spec("/b", "p/msg/B", 1)).expect("b");
    // Written out of order across topics (a late-arriving /b message).
    w.write(a, 30, 30, b"a30").expect("w");
    w.write(b, 10, 10, b"b10").expect("w");
    w.write(a, 20, 20, b"a20").expect("w");
    w.finish().expect("finish");
    let r = Reader::open(&dir).expect("open");
    let times: Vec<u64> = r.messages().map(|m| m.log_time_ns).collect();
    assert_eq!(times, [10, 20, 30]);
    let only_a: Vec<&[u8]> = r.messages_on(&["/a"]).expect("select").map(|m| m.data).collect();
    assert_eq!(only_a, [b"a20".as_slice(), b"a30".as_slice()]);
    assert!(matches!(r.messages_on(&["/nope"]).err(), Some(BagError::InvalidArgument(_))));
}

#[test]
fn metadata_yaml_parses_back_with_exact_counts_and_times() {
    let dir = fresh_dir("metadata");
    let mut w = Writer::create(&dir, WriterOptions::default().ros_distro("kilted")).expect("create");
    write_three_topics(&mut w, 10);
    w.finish().expect("finish");

    let m = read_metadata(&dir).expect("metadata");
    assert_eq!(m.version, 9);
    assert_eq!(m.storage_identifier, "mcap");
    assert_eq!(m.ros_distro, "kilted");
    assert_eq!(m.message_count, 10);
    assert_eq!(m.starting_time_ns, T0);
    assert_eq!(m.duration_ns, 9_000_000);
    let counts: Vec<(String, u64)> = m.topics.iter().map(|t| (t.name.clone(), t.message_count)).collect();
    assert_eq!(counts, [("/estimate".to_owned(), 4), ("/y".to_owned(), 3), ("/u".to_owned(), 3)]);
    assert_eq!(m.topics[0].type_hash, format!("RIHS01_{}", "ab".repeat(32)));
    assert_eq!(m.files.len(), 1);
    assert_eq!(m.files[0].path, "metadata_0.mcap");
    assert_eq!((m.files[0].starting_time_ns, m.files[0].duration_ns, m.files[0].message_count), (T0, 9_000_000, 10));

    // The raw YAML has rosbag2 v9's shape: QoS as a sequence, hash, empty compression.
    let text = std::fs::read_to_string(dir.join("metadata.yaml")).expect("read");
    let v: serde_norway::Value = serde_norway::from_str(&text).expect("yaml");
    let b = &v["rosbag2_bagfile_information"];
    let qos = &b["topics_with_message_count"][0]["topic_metadata"]["offered_qos_profiles"];
    assert_eq!(qos[0]["history"].as_str(), Some("keep_last"));
    assert_eq!(qos[0]["depth"].as_u64(), Some(10));
    assert_eq!(qos[0]["deadline"]["sec"].as_u64(), Some(9_223_372_036));
    assert_eq!(b["compression_format"].as_str(), Some(""));
    assert_eq!(b["relative_file_paths"][0].as_str(), Some("metadata_0.mcap"));
    assert!(!dir.join("metadata.yaml.tmp").exists());
    // yaml-cpp's layout: sequences indented two past their key.
    assert!(text.starts_with("\nrosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n"), "{text}");
    assert!(
        text.contains("\n        offered_qos_profiles:\n          - history: keep_last\n            depth: 10\n"),
        "{text}"
    );
    assert!(text.contains("\n  relative_file_paths:\n    - metadata_0.mcap\n"), "{text}");
    assert!(text.ends_with("\n  custom_data: ~\n  ros_distro: kilted\n"), "{text}");
}

#[test]
fn split_by_size_lists_every_file_and_reads_back_in_order() {
    let dir = fresh_dir("split");
    let opts = WriterOptions::default().max_bag_size(Some(4096)).chunk_size(1024);
    let mut w = Writer::create(&dir, opts).expect("create");
    let written = write_three_topics(&mut w, 300);
    let info = w.finish().expect("finish");
    assert!(info.files.len() >= 3, "only {} files", info.files.len());

    let m = read_metadata(&dir).expect("metadata");
    let mut on_disk: Vec<String> = std::fs::read_dir(&dir)
        .expect("ls")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".mcap"))
        .collect();
    on_disk.sort_by_key(|n| n.trim_start_matches("split_").trim_end_matches(".mcap").parse::<u32>().unwrap_or(0));
    let listed: Vec<String> = m.files.iter().map(|f| f.path.clone()).collect();
    assert_eq!(listed, on_disk);
    assert_eq!(m.files.iter().map(|f| f.message_count).sum::<u64>(), 300);
    for f in &m.files {
        let single = Reader::open(&dir.join(&f.path)).expect("open one file");
        assert_eq!(single.messages().count() as u64, f.message_count);
        assert_eq!(single.info().starting_time_ns, f.starting_time_ns);
    }
    // The split happens before the first message past the limit; a closed file then adds its
    // summary (schemas, channels, indexes) and the `rosbag2` metadata record, a few KiB here.
    for f in &m.files[..m.files.len() - 1] {
        let size = std::fs::metadata(dir.join(&f.path)).expect("stat").len();
        assert!(size > 4096 && size < 4096 + 8192, "{} is {size} bytes", f.path);
    }

    let r = Reader::open(&dir).expect("open");
    let read: Vec<_> = r.messages().map(|m| (m.topic, m.log_time_ns, m.publish_time_ns, m.data.to_vec())).collect();
    assert_eq!(read, written);
}

#[test]
fn info_display_is_ros2_bag_info_like() {
    let dir = fresh_dir("info");
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    write_three_topics(&mut w, 6);
    w.finish().expect("finish");
    let text = info(&dir).expect("info").to_string();
    assert!(text.contains("Files:             info_0.mcap\n"), "{text}");
    assert!(text.contains("Storage id:        mcap\n"), "{text}");
    assert!(text.contains("ROS Distro:        kilted\n"), "{text}");
    assert!(text.contains("Duration:          0.005000000s\n"), "{text}");
    assert!(text.contains("Start:             Nov 14 2023 22:13:20.000000000 (1700000000.000000000)\n"), "{text}");
    assert!(text.contains("Messages:          6\n"), "{text}");
    assert!(
        text.contains("Topic information: Topic: /estimate | Type: wncs_msgs/msg/FaultEstimate | Count: 2 | Serialization Format: cdr\n"),
        "{text}"
    );
    assert!(text.contains("                   Topic: /u | Type: wncs_msgs/msg/Command | Count: 2 |"), "{text}");
}

#[test]
fn create_refuses_an_existing_directory() {
    let dir = fresh_dir("exists");
    std::fs::create_dir_all(&dir).expect("mkdir");
    assert!(matches!(Writer::create(&dir, WriterOptions::default()), Err(BagError::AlreadyExists(p)) if p == dir));
}

#[test]
fn bad_arguments_are_errors() {
    let dir = fresh_dir("bad_args");
    assert!(matches!(Writer::create(&dir, WriterOptions::default().chunk_size(0)), Err(BagError::InvalidArgument(_))));
    let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
    let a = w.add_topic(&spec("/a", "p/msg/A", 1)).expect("a");
    assert!(matches!(w.add_topic(&spec("/a", "p/msg/A", 1)), Err(BagError::InvalidArgument(_))));
    let mut bad_qos = spec("/b", "p/msg/B", 1);
    bad_qos.offered_qos_profiles = "history: 1".into();
    assert!(matches!(w.add_topic(&bad_qos), Err(BagError::InvalidArgument(_))));
    w.write(a, 1, 1, b"x").expect("write");
    w.finish().expect("finish");
}

#[test]
fn drop_without_finish_still_writes_a_readable_bag() {
    let dir = fresh_dir("dropped");
    {
        let mut w = Writer::create(&dir, WriterOptions::default()).expect("create");
        write_three_topics(&mut w, 12);
    }
    let r = Reader::open(&dir).expect("open");
    assert_eq!(r.messages().count(), 12);
    assert_eq!(read_metadata(&dir).expect("metadata").message_count, 12);
}
