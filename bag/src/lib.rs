//! rosbag2 bags without ROS or DDS: write, read, describe and recover them.
//!
//! - [`Writer`] records a bag directory as `ros2 bag record -s mcap` does: `<dir>/<dir>_<i>.mcap`
//!   (split by size), MCAP profile `ros2`, schemas `ros2msg`, messages `cdr`, channel metadata
//!   `offered_qos_profiles` and `topic_type_hash`, the `rosbag2` Metadata record and
//!   `metadata.yaml` version 9 (written atomically).
//! - [`Reader`] reads such bags, bags of real rosbag2, and bags of the Python `rosbags`
//!   package (0.11.9) with `mcap` or `sqlite3` storage, directory or single file, in log-time
//!   order.
//! - [`info`] gives what `ros2 bag info` prints ([`BagInfo`]'s `Display`).
//! - [`recover`] salvages a bag whose writer was killed (no footer, torn tail, no
//!   `metadata.yaml`) or whose files were damaged (it resynchronises after a damaged chunk
//!   and keeps every chunk whose CRC holds).
//!
//! No byte string makes reading, [`info`] or [`recover`] panic: record lengths are checked
//! against the bytes present before the `mcap` crate parses a record (the crate's streaming
//! readers index by the length fields as they stand), and errors are one line, naming the
//! file and the byte offset.
//!
//! Compression: this crate writes uncompressed chunks (so an unfinished chunk can be
//! salvaged record by record, and writing costs no CPU on a 2-core machine). For reading it
//! builds `mcap` with its `zstd` feature only: rosbags' `CompressionMode.STORAGE` and
//! rosbag2's `zstd_*` storage presets compress chunks with zstd. `lz4` chunks (another
//! rosbag2 MCAP option) give [`BagError::Unsupported`] naming the chunk;
//! rosbag2's file-level compression (`compression_mode: FILE`, `*.mcap.zstd`) gives
//! [`BagError::Unsupported`].
//!
//! Facts this relies on (measured on this machine, see `shared/research/rosbag.md`): rosbags
//! requires `metadata.yaml` for a directory bag and reads version 9; mcap 0.26 writes a wrong
//! DataEnd CRC when chunk CRCs are off but the data-section CRC is on, so all CRCs stay on.
#![warn(missing_docs)]

mod error;
mod metadata;
mod qos;
mod reader;
mod recover;
mod scan;
mod writer;

pub use error::BagError;
pub use metadata::{read_metadata, render_metadata_yaml, BagInfo, FileInfo, TopicInfo, METADATA_VERSION};
pub use qos::{render_qos_profiles, Durability, History, Liveliness, QosDuration, QosProfile, Reliability};
pub use reader::{info, MessageRef, Reader};
pub use recover::{recover, FileRecovery, RecoverReport, RecoverStatus};
pub use writer::{ChannelId, TopicSpec, Writer, WriterOptions};
