//! The process's stop and start flags, and the errors a node's waits end with: [`Stopped`]
//! (SIGINT/SIGTERM) and [`NotReady`] (the suite did not start), whose exit codes are 130
//! and 3 (DESIGN.md section 6, [`crate::Error`]).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

static STOP: AtomicBool = AtomicBool::new(false);
static STARTED: AtomicBool = AtomicBool::new(false);

/// Asks every node of the process to stop at its next wait (SIGINT/SIGTERM).
pub fn request_stop() {
    STOP.store(true, Ordering::SeqCst);
}

/// Whether a stop was requested.
pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// Whether the clock of this process has found every node ready and started the run
/// (what the composed start-up watchdog of [`crate::launch::run_composed`] waits for).
pub fn started() -> bool {
    STARTED.load(Ordering::SeqCst)
}

/// Records whether the run has started ([`started`]).
pub(crate) fn set_started(started: bool) {
    STARTED.store(started, Ordering::SeqCst);
}

/// The error a wait returns when the process was asked to stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped;

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stopped by a signal")
    }
}

impl std::error::Error for Stopped {}

/// The clock's error when the suite was not ready within the launch file's
/// `ready_timeout_s`: some node never matched the clock's topics or never reported ready.
/// The suite did not start, and nothing of the run has happened yet. A node process exits
/// with [`NotReady::EXIT_CODE`] on it, and the launcher starts the suite again
/// ([`crate::launch::run_processes`]): a node whose participant deadlocked at start-up
/// (RustDDS 0.15.1, docs/nodes-notes.md) never becomes ready, nor one beyond the 12
/// participants that loopback discovery reaches without multicast ([`crate::context`]). A
/// composed suite shares one participant, whose deadlock holds the clock as well: there
/// the start-up watchdog of [`crate::launch::run_composed`] exits the process with this
/// code when the run has not started `ready_timeout_s` + 10 s after its nodes began to
/// start, and the launcher, which runs the composed suite as its child (`wncs-node
/// composed`), starts it again.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotReady {
    /// How long the clock waited.
    pub after: Duration,
    /// What was missing: the clock's endpoints still short of peers (`topic (have/want)`),
    /// or the nodes that never reported ready.
    pub missing: Vec<String>,
}

impl NotReady {
    /// The exit code of a node process whose clock gave up waiting for the others.
    pub const EXIT_CODE: u8 = 3;
}

impl std::fmt::Display for NotReady {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "the suite was not ready after {:.1} s: {}", self.after.as_secs_f64(), self.missing.join(", "))
    }
}

impl std::error::Error for NotReady {}

/// How often a blocked wait looks at the stop flag.
pub(super) const POLL: Duration = Duration::from_millis(100);
