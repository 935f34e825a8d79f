//! CDR payloads as rosbag2 stores them: the 4-byte encapsulation header (`00 01 00 00`:
//! CDR, little endian) and the body RustDDS and rclpy write (`msgs/tests/cdr.rs` checks the
//! bytes against rclpy's).

use anyhow::{anyhow, bail, Result};
use byteorder::LittleEndian;
use wncs_msgs::{Payload, RosMessage};

/// `m` (a message, or a service's request or response) as a CDR payload.
///
/// # Errors
/// A message the encoder rejects (it does not happen for the generated types).
pub fn encode<M: Payload>(topic: &str, m: &M) -> Result<Vec<u8>> {
    let mut data = vec![0, 1, 0, 0];
    data.extend(cdr_encoding::to_vec::<M, LittleEndian>(m).map_err(|e| anyhow!("encoding {topic}: {e}"))?);
    Ok(data)
}

/// A CDR payload of `topic` as `M`.
///
/// # Errors
/// Not a little-endian CDR payload, or not an `M`.
pub fn decode<M: RosMessage>(topic: &str, data: &[u8]) -> Result<M> {
    decode_as(topic, &M::ros_type_name(), data)
}

/// A CDR payload of `topic` as `M`, a service's request or response of ROS 2 type `ty`.
///
/// # Errors
/// Not a little-endian CDR payload, or not an `M`.
pub fn decode_as<M: Payload>(topic: &str, ty: &str, data: &[u8]) -> Result<M> {
    match data {
        [0, 1, _, _, body @ ..] => cdr_encoding::from_bytes::<M, LittleEndian>(body)
            .map(|(m, _)| m)
            .map_err(|e| anyhow!("{topic}: not a {ty}: {e}")),
        [0, 0, _, _, ..] => bail!("{topic}: big-endian CDR is not supported"),
        _ => bail!("{topic}: not a CDR payload"),
    }
}
