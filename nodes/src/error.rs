//! [`Error`]: why an entry point of the node suite failed, and the exit code of each kind
//! (DESIGN.md section 6; `wncs-node` exits with [`Error::exit_code`]).
//!
//! | kind | exit code |
//! | --- | --- |
//! | [`Error::Input`]: a bad flag, launch file, file it names, or bag | 2 |
//! | [`Error::Refused`]: the clock found writers of another run on the run's topics | 2 |
//! | [`Error::NotReady`]: the suite did not start (the launcher starts it again) | 3 |
//! | [`Error::Stopped`]: SIGINT/SIGTERM | 130 |
//! | [`Error::NodesFailed`], [`Error::ReplayDiffers`], [`Error::Internal`] | 1 |
//! | [`Error::Node`]: a node of a composed suite failed | its error's |
//!
//! Inside the crate the nodes pass [`anyhow::Error`] along: their waits raise [`Stopped`],
//! the clock raises [`NotReady`] and the loaders [`InputError`] into it. The entry points
//! turn it into an [`Error`] with [`From<anyhow::Error>`], which gives each of these its
//! own variant and everything else [`Error::Internal`].

use crate::runtime::{NotReady, Refused, Stopped};
use std::path::PathBuf;
use wncs::params::InputError;

/// Why an entry point of the node suite failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Bad input: a command-line flag (file `(command line)`), a launch file or a file it
    /// names, or a bag; the message names the file, the field or flag, and what it accepts.
    #[error(transparent)]
    Input(#[from] InputError),
    /// The clock did not start the run: writers of another run are on its topics, or
    /// two nodes of one name report for it ([`Refused`]; the launcher does not start it
    /// again).
    #[error(transparent)]
    Refused(#[from] Refused),
    /// Stopped by SIGINT/SIGTERM ([`Stopped`]).
    #[error("stopped")]
    Stopped,
    /// The clock found the suite not ready within the launch file's `ready_timeout_s`: the
    /// suite did not start, and the launcher starts it again.
    #[error(transparent)]
    NotReady(#[from] NotReady),
    /// A node of a composed suite failed (the nodes its failure stopped are not reported).
    #[error("node {node}: {source}")]
    Node {
        /// The node's name.
        node: String,
        /// Its error.
        source: Box<Error>,
    },
    /// The launcher's child processes that failed (a node, or the composed suite), the
    /// first one first.
    #[error("node(s) failed: {}", .0.join(", "))]
    NodesFailed(Vec<String>),
    /// A replay's outputs differ from the recorded ones by more than the tolerance, or
    /// some have no counterpart.
    #[error("replay of {} differs from the recording (tolerance {tolerance:e})", bag.display())]
    ReplayDiffers {
        /// The bag replayed.
        bag: PathBuf,
        /// The largest absolute difference accepted.
        tolerance: f64,
    },
    /// Anything else (DDS, the file system, a node that failed), with its causes.
    #[error("{0:#}")]
    Internal(anyhow::Error),
}

impl Error {
    /// The exit code of a bad flag or file.
    pub const INPUT_EXIT_CODE: u8 = 2;
    /// The exit code of a process stopped by SIGINT/SIGTERM (128 + SIGINT, as shells say).
    pub const STOPPED_EXIT_CODE: u8 = 130;
    /// The exit code of everything else that fails.
    pub const FAILED_EXIT_CODE: u8 = 1;

    /// The process's exit code for this error: 2 bad input, 3 ([`NotReady::EXIT_CODE`]) the
    /// suite not ready, 130 stopped, 1 anything else; a composed node's, its error's.
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::Input(_) | Error::Refused(_) => Self::INPUT_EXIT_CODE,
            Error::Stopped => Self::STOPPED_EXIT_CODE,
            Error::NotReady(_) => NotReady::EXIT_CODE,
            Error::Node { source, .. } => source.exit_code(),
            Error::NodesFailed(_) | Error::ReplayDiffers { .. } | Error::Internal(_) => Self::FAILED_EXIT_CODE,
        }
    }

    /// An [`InputError`] about the command-line flag `flag`.
    pub fn flag(flag: &str, message: impl std::fmt::Display) -> Error {
        Error::Input(InputError::new(std::path::Path::new("(command line)"), flag, message))
    }
}

impl From<Stopped> for Error {
    fn from(_: Stopped) -> Self {
        Error::Stopped
    }
}

/// The kinds raised inside the crate, recovered from the [`anyhow::Error`] that carried
/// them (they are raised where the failure is found and passed on without context); the
/// rest is [`Error::Internal`].
impl From<anyhow::Error> for Error {
    fn from(e: anyhow::Error) -> Self {
        if e.is::<Stopped>() {
            return Error::Stopped;
        }
        let e = match e.downcast::<Error>() {
            Ok(typed) => return typed,
            Err(e) => e,
        };
        let e = match e.downcast::<NotReady>() {
            Ok(not_ready) => return Error::NotReady(not_ready),
            Err(e) => e,
        };
        let e = match e.downcast::<Refused>() {
            Ok(refused) => return Error::Refused(refused),
            Err(e) => e,
        };
        match e.downcast::<InputError>() {
            Ok(input) => Error::Input(input),
            Err(e) => Error::Internal(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;
    use std::time::Duration;

    /// Each kind carried by anyhow comes back as its variant with its exit code; a composed
    /// node's failure keeps its node's name and its error's code.
    #[test]
    fn kinds_come_back_with_their_exit_codes() {
        let input = InputError::new(Path::new("launch.yaml"), "launch.mode", "unknown variant");
        let not_ready = NotReady { after: Duration::from_secs(11), missing: vec!["/tdma/ack (0/9)".into()] };
        let cases: [(anyhow::Error, u8); 6] = [
            (input.clone().into(), 2),
            (Refused::twin_node("r", "tank1", "01", "02").into(), 2),
            (not_ready.clone().into(), 3),
            (Stopped.into(), 130),
            (anyhow::Error::from(Stopped).context("node mcu"), 130),
            (anyhow::anyhow!("publishing on /mcu/command: closed"), 1),
        ];
        for (e, code) in cases {
            let text = format!("{e:#}");
            let typed = Error::from(e);
            assert_eq!(typed.exit_code(), code, "{text}");
            if code != 130 {
                assert_eq!(typed.to_string(), text, "the message is the anyhow chain's");
            }
        }
        let node = Error::Node { node: "clock".into(), source: Box::new(Error::NotReady(not_ready)) };
        assert_eq!(node.exit_code(), 3);
        assert!(node.to_string().starts_with("node clock: the suite was not ready after 11.0 s"), "{node}");
        assert_eq!(Error::from(anyhow::Error::from(Error::Input(input))).exit_code(), 2);
        let failed = anyhow::anyhow!("refused").context("creating node mcu");
        assert_eq!(Error::from(failed).to_string(), "creating node mcu: refused");
    }
}
