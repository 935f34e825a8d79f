//! Nodes of a launch in this process: one on its own participant ([`run_node`]), or every
//! node composed on one participant ([`run_composed`]), with the composed suite's start-up
//! watchdog.

use super::Launch;
use crate::intra::IntraProcess;
use crate::node::Outcome;
use crate::runtime::NotReady;
use crate::suite::Role;
use crate::Error;
use crate::{middleware, priority, runtime, security};
use anyhow::{anyhow, Result};
use std::path::Path;
use std::sync::mpsc;
use std::time::{Duration, Instant};

impl Launch {
    /// Puts this process under the launch's realtime priority, if it has one
    /// ([`priority::set_realtime_priority`]): before the node creates its participant.
    fn enter_realtime_priority(&self) -> Result<()> {
        self.realtime_priority.map_or(Ok(()), priority::set_realtime_priority)
    }
}

/// Runs one node of `launch` in this process on its own participant (under `SCHED_FIFO`
/// if the launch asks for a realtime priority).
pub fn run_node(launch: &Launch, role: Role, out: Option<&Path>) -> Result<Outcome, Error> {
    launch.enter_realtime_priority()?;
    let enclave = security::node_enclave(&launch.suite.node_name(role));
    let context = middleware::context(launch.suite.middleware, launch.suite.security.as_ref(), &enclave)?;
    Ok(smol::block_on(crate::node::run(&launch.suite, role, &context, None, launch.supervisor, out))?)
}

/// Runs every node of `launch` in this process (composition), one run per process at a
/// time (the watchdog below reads a process-wide flag), all on one participant as
/// ROS 2 composes nodes in one context (DESIGN.md section 4): the clock on a thread of its
/// own (its realtime pacing sleeps), the others on this one; every thread under
/// `SCHED_FIFO` if the launch asks for a realtime priority. A watchdog exits the process
/// with [`NotReady::EXIT_CODE`] if the clock has not started the run [`WATCHDOG_GRACE`]
/// after the launch file's `ready_timeout_s` (its wait is then blocked: RustDDS's start-up
/// deadlock), so that the launcher ([`super::run_processes`] with
/// [`super::ChildSpec::composed`]) can start it again.
pub fn run_composed(launch: &Launch, out: Option<&Path>) -> Result<Vec<(Role, Outcome)>, Error> {
    let roles = launch.suite.roles();
    // The start-up watchdog: RustDDS's start-up deadlock would hold this process's one
    // participant, the clock's wait for readiness included, for ever.
    runtime::set_started(false);
    let (_running, ended) = mpsc::channel::<()>();
    let within = launch.suite.ready_timeout + WATCHDOG_GRACE;
    std::thread::spawn(move || {
        if watch_start(within, &ended) {
            eprintln!(
                "[launch] the composed suite did not start within {:.0} s and its clock is blocked (RustDDS's \
                 start-up deadlock, see runtime::NotReady): exiting with code {}",
                within.as_secs_f64(),
                NotReady::EXIT_CODE
            );
            std::process::exit(i32::from(NotReady::EXIT_CODE));
        }
    });
    launch.enter_realtime_priority()?;
    let context = middleware::context(launch.suite.middleware, launch.suite.security.as_ref(), security::COMPOSED)?;
    // Intra-process delivery is on DDS only (the launch file refuses it with Zenoh).
    let delivery = context.dds().filter(|_| launch.intra_process).map(IntraProcess::new);
    let intra = delivery.as_ref();
    let outcomes = std::thread::scope(|scope| {
        let clock = scope.spawn(|| {
            let r =
                smol::block_on(crate::node::run(&launch.suite, Role::Clock, &context, intra, launch.supervisor, out));
            if r.is_err() {
                runtime::request_stop();
            }
            r
        });
        let executor = smol::Executor::new();
        let tasks: Vec<_> = roles
            .iter()
            .filter(|&&r| r != Role::Clock)
            .map(|&role| {
                let fut = crate::node::run(&launch.suite, role, &context, intra, launch.supervisor, out);
                (role, fut)
            })
            .collect();
        let results: Vec<(Role, Result<Outcome>)> = smol::block_on(executor.run(async {
            let handles: Vec<_> = tasks
                .into_iter()
                .map(|(role, fut)| {
                    let h = executor.spawn(async move {
                        let r = fut.await;
                        if r.is_err() {
                            runtime::request_stop();
                        }
                        r
                    });
                    (role, h)
                })
                .collect();
            let mut results = Vec::new();
            for (role, h) in handles {
                results.push((role, h.await));
            }
            results
        }));
        let clock = clock.join().map_err(|_| anyhow!("the clock thread panicked"))?;
        let (mut outcomes, mut errors) = (Vec::new(), Vec::new());
        for (role, r) in std::iter::once((Role::Clock, clock)).chain(results) {
            match r {
                Ok(o) => outcomes.push((role, o)),
                Err(e) => errors.push((role, Error::from(e))),
            }
        }
        // A node's failure stops the others, which then end `Stopped`: report the failure.
        match errors.iter().position(|(_, e)| !matches!(e, Error::Stopped)) {
            Some(k) => {
                let (role, e) = errors.swap_remove(k);
                Err(Error::Node { node: launch.suite.node_name(role), source: Box::new(e) })
            }
            None if errors.is_empty() => Ok(outcomes),
            None => Err(Error::Stopped),
        }
    });
    if let Some(d) = &delivery {
        let c = d.counts();
        eprintln!(
            "[launch] intra-process: {} samples handed over in memory, {} of them also published on DDS \
             for readers outside the process (and alarms, always)",
            c.handed(),
            c.published()
        );
    }
    outcomes
}

/// How much longer than the launch file's `ready_timeout_s` [`run_composed`] waits for
/// the run to start before it takes the clock for blocked.
const WATCHDOG_GRACE: Duration = Duration::from_secs(10);

/// Waits until the clock has started the run ([`runtime::started`]) or `ended` is
/// dropped (the composed run is over); `true` if neither came `within`.
pub(super) fn watch_start(within: Duration, ended: &mpsc::Receiver<()>) -> bool {
    let t0 = Instant::now();
    loop {
        match ended.recv_timeout(Duration::from_millis(100)) {
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            _ => return false,
        }
        if runtime::started() {
            return false;
        }
        if t0.elapsed() >= within {
            return true;
        }
    }
}
