//! Writes a small bag for `tests/data/check_with_rosbags.py`:
//! `cargo run -p wncs_bag --example write_bag -- DIR` (DIR must not exist).
//!
//! Two topics, 40 messages each, split into several files: `/chatter` (`std_msgs/msg/String`,
//! data `hello <i>`) and `/estimate` (`wncs_msgs/msg/Scalar`, `float64 value` = `i / 4`).

use std::path::PathBuf;
use std::process::ExitCode;

use wncs_bag::{render_qos_profiles, QosProfile, Reliability, TopicSpec, Writer, WriterOptions};

fn run(dir: PathBuf) -> Result<(), wncs_bag::BagError> {
    let qos = render_qos_profiles(&[QosProfile::keep_last(10, Reliability::Reliable)]);
    let mut w = Writer::create(&dir, WriterOptions::default().max_bag_size(Some(2048)))?;
    let chatter = w.add_topic(&TopicSpec {
        name: "/chatter".into(),
        type_name: "std_msgs/msg/String".into(),
        schema: "string data\n".into(),
        type_hash: "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18".into(),
        offered_qos_profiles: qos.clone(),
    })?;
    let estimate = w.add_topic(&TopicSpec {
        name: "/estimate".into(),
        type_name: "wncs_msgs/msg/Scalar".into(),
        schema: "float64 value\n".into(),
        type_hash: String::new(),
        offered_qos_profiles: qos,
    })?;
    for i in 0..40u64 {
        let t = 1_700_000_000_000_000_000 + i * 10_000_000;
        // CDR little endian: encapsulation header, then the fields.
        let text = format!("hello {i}");
        let mut s = vec![0, 1, 0, 0];
        s.extend(((text.len() + 1) as u32).to_le_bytes());
        s.extend(text.as_bytes());
        s.push(0);
        w.write(chatter, t, t, &s)?;
        let mut e = vec![0, 1, 0, 0];
        e.extend((i as f64 / 4.0).to_le_bytes());
        w.write(estimate, t + 1, t, &e)?;
    }
    let info = w.finish()?;
    println!("{info}");
    Ok(())
}

fn main() -> ExitCode {
    let Some(dir) = std::env::args_os().nth(1) else {
        eprintln!("usage: write_bag DIR");
        return ExitCode::from(2);
    };
    match run(PathBuf::from(dir)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
