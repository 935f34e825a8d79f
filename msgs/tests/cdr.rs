//! The generated types encode to the very CDR bytes that rclpy's rosidl-generated
//! `wncs_msgs/msg/FaultEstimate` decodes: `tests/python/data/fault_estimate.cdr` is written
//! by the Python tests (`tests/python/test_msgs.py`, which checks that rclpy reads it back
//! to the values in the `.json` beside it), with the padding bytes zero as RustDDS writes
//! them.

use byteorder::LittleEndian;
use wncs_msgs::builtin_interfaces::msg::Time;
use wncs_msgs::msg::FaultEstimate;
use wncs_msgs::std_msgs::msg::Header;

#[test]
fn fault_estimate_matches_the_rclpy_fixture() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/python/data/fault_estimate.cdr");
    let fixture = std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let m = FaultEstimate {
        header: Header { stamp: Time { sec: 7, nanosec: 125 }, frame_id: "mcu".into() },
        slot: 42,
        source: "mcu".into(),
        estimator: "krein".into(),
        channels: vec!["tank1.sensor".into(), "pump2.actuator".into()],
        estimate: vec![0.01, -0.5],
        fresh: vec![true, false],
        gamma: 1.5,
        conditions_ok: true,
    };
    // The encapsulation header CDR_LE, then the body.
    assert_eq!(&fixture[..4], &[0, 1, 0, 0]);
    let body = cdr_encoding::to_vec::<_, LittleEndian>(&m).unwrap();
    assert_eq!(body, &fixture[4..], "CDR of FaultEstimate differs from rosidl's");
    let (back, used) = cdr_encoding::from_bytes::<FaultEstimate, LittleEndian>(&fixture[4..]).unwrap();
    assert_eq!(back, m);
    assert_eq!(used, fixture.len() - 4);
}
