//! [`BagError`]: every failure of this crate, naming the file and what is wrong with it.

use std::path::PathBuf;

/// What went wrong, and in which file.
///
/// Every variant that concerns a file carries its path, so a CLI can print the error alone
/// (`{:#}`) and the user knows which file to look at.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum BagError {
    /// A file system operation failed (`op` says which: "create", "read", "rename", ...).
    #[error("{op} {}: {source}", path.display())]
    Io {
        /// The file or directory operated on.
        path: PathBuf,
        /// The operation, for the message.
        op: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// `Writer::create` refuses to write into an existing path, like `ros2 bag record -o`.
    #[error("{}: already exists, not overwriting", .0.display())]
    AlreadyExists(PathBuf),
    /// The bag directory or file does not exist.
    #[error("{}: no such bag directory or file", .0.display())]
    NotFound(PathBuf),
    /// The MCAP library failed on a file (writing, or rewriting in [`crate::recover`]); files
    /// that do not read give [`BagError::Corrupt`]. The message is the library's on one line
    /// (its record parse errors carry a coloured multi-line backtrace, left out); the error
    /// itself is in `error`, not exposed as [`std::error::Error::source`] so that printing the
    /// chain does not print that backtrace.
    #[error("{}: MCAP: {}", path.display(), crate::scan::plain_mcap_error(error))]
    Mcap {
        /// The `.mcap` file.
        path: PathBuf,
        /// The MCAP library's error.
        error: mcap::McapError,
    },
    /// A file is not what it should be (empty, foreign, cut short, a record that does not fit
    /// or parse, a CRC mismatch); `what` says where and how, on one line.
    #[error("{}: {what}", path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// What is wrong, with byte offsets where they help.
        what: String,
    },
    /// `metadata.yaml` (or the MCAP `rosbag2` metadata) does not parse or lacks a field.
    #[error("{}: bad rosbag2 metadata: {what}", path.display())]
    Metadata {
        /// The metadata file.
        path: PathBuf,
        /// The YAML error or the missing field.
        what: String,
    },
    /// A sqlite3 bag file could not be queried.
    #[error("{}: sqlite3: {source}", path.display())]
    Sqlite {
        /// The `.db3` file.
        path: PathBuf,
        /// The sqlite error.
        source: rusqlite::Error,
    },
    /// A storage or compression this crate does not read (e.g. storage `foo`, or rosbag2's
    /// file-level compression `compression_mode: FILE`).
    #[error("{}: unsupported {what}", path.display())]
    Unsupported {
        /// The bag or file.
        path: PathBuf,
        /// What is unsupported, e.g. "storage_identifier `foo`".
        what: String,
    },
    /// A caller error: unknown channel, duplicate topic, bad option, unknown topic name.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
}

impl BagError {
    /// An [`BagError::Io`] for `path`.
    pub(crate) fn io(path: impl Into<PathBuf>, op: &'static str, source: std::io::Error) -> Self {
        BagError::Io { path: path.into(), op, source }
    }

    /// A [`BagError::Mcap`] for `path`.
    pub(crate) fn mcap(path: impl Into<PathBuf>, error: mcap::McapError) -> Self {
        BagError::Mcap { path: path.into(), error }
    }

    /// A [`BagError::Corrupt`] for `path`.
    pub(crate) fn corrupt(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        BagError::Corrupt { path: path.into(), what: what.into() }
    }

    /// A [`BagError::Metadata`] for `path`.
    pub(crate) fn metadata(path: impl Into<PathBuf>, what: impl Into<String>) -> Self {
        BagError::Metadata { path: path.into(), what: what.into() }
    }
}
