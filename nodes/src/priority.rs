//! Realtime scheduling of a node process (`--realtime-priority N`, `realtime_priority: N`
//! in a launch file), set up as the ROS 2 realtime demos set up theirs (ros2/demos'
//! pendulum_control with rttest): every thread of the process runs under `SCHED_FIFO` at
//! priority `N` and its memory is locked (`mlockall`), so that in realtime mode a node
//! whose sample is due is not kept waiting behind time-shared work or a page fault.
//!
//! [`set_realtime_priority`] runs before the node creates its DDS participant. It puts
//! every thread the process already has under the policy (the signal handler's, the BLAS
//! pool's, the composed suite's watchdog), and every thread created afterwards (RustDDS's
//! event loop, the composed suite's clock) inherits it. It needs root with CAP_SYS_NICE
//! and CAP_IPC_LOCK (a container may drop them) and a realtime budget in the cgroup, or an
//! `rtprio` limit of at least `N` and a large enough `memlock` limit (limits.conf); the
//! error names the call the system refused. Linux's RT throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) still leaves the rest of the
//! machine a share of every second. Linux only, as the rest of the suite's process
//! handling.

use anyhow::{anyhow, Context as _, Result};

/// The `SCHED_FIFO` priorities a user may ask for (Linux's range).
pub const PRIORITIES: std::ops::RangeInclusive<u8> = 1..=99;

/// What to say when the system refuses the policy.
const NEEDS: &str = "needs root with CAP_SYS_NICE and CAP_IPC_LOCK and a realtime budget in its cgroup, or rtprio \
                     and memlock limits";

/// The ids of the process's threads.
fn threads() -> Result<Vec<libc::pid_t>> {
    let dir = std::fs::read_dir("/proc/self/task").context("listing /proc/self/task")?;
    Ok(dir.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok()).collect())
}

/// Puts every thread of the process, and every thread it creates from now on, under
/// `SCHED_FIFO` at `priority`, and locks the process's memory, present and future.
///
/// # Errors
/// If `priority` is outside [`PRIORITIES`], or the system refuses `sched_setscheduler`
/// or `mlockall` (the message says which and why).
pub fn set_realtime_priority(priority: u8) -> Result<()> {
    if !PRIORITIES.contains(&priority) {
        return Err(anyhow!("realtime priority {priority} is outside SCHED_FIFO's 1..=99"));
    }
    let param = libc::sched_param { sched_priority: i32::from(priority) };
    for tid in threads()? {
        // SAFETY: `param` is a valid sched_param; `tid` is a thread of this process (one
        // that ended meanwhile gives ESRCH, which is not an error here).
        if unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) } != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::ESRCH) {
                return Err(anyhow!(
                    "realtime priority {priority}: sched_setscheduler(SCHED_FIFO) refused: {e} ({NEEDS})"
                ));
            }
        }
    }
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(anyhow!("realtime priority {priority}: mlockall refused: {e} ({NEEDS})"));
    }
    Ok(())
}

/// Thread `tid`'s `SCHED_FIFO` priority (0: the calling thread), `None` if it is
/// time-shared or under another policy.
fn thread_realtime_priority(tid: libc::pid_t) -> Option<i32> {
    // SAFETY: no pointers; an unknown `tid` gives -1.
    if unsafe { libc::sched_getscheduler(tid) } & !libc::SCHED_RESET_ON_FORK != libc::SCHED_FIFO {
        return None;
    }
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid out-parameter.
    (unsafe { libc::sched_getparam(tid, &mut param) } == 0).then_some(param.sched_priority)
}

/// The `SCHED_FIFO` priority every thread of the process runs at (the lowest, if they
/// differ), `None` if any thread is time-shared: what a run's `dds.json` reports as
/// `realtime_priority`, read by the supervisor at the end of the run, when RustDDS's
/// threads and (composed) every node's exist.
pub fn realtime_priority() -> Option<i32> {
    let tids = threads().ok()?;
    tids.iter().map(|&t| thread_realtime_priority(t)).min().flatten()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A priority outside 1..=99 is refused before any system call.
    #[test]
    fn out_of_range_is_refused() {
        for p in [0, 100, 255] {
            let e = set_realtime_priority(p).unwrap_err().to_string();
            assert!(e.contains("outside SCHED_FIFO's 1..=99"), "{e}");
        }
    }

    /// In a process of its own (the policy is process-wide): the priority set is the one
    /// read back for every thread, those that existed before and one created after.
    /// Without the privilege the error names the refused call, and the test says it
    /// checked only that.
    #[test]
    fn every_thread_gets_the_priority() {
        const CHILD: &str = "WNCS_PRIORITY_TEST_CHILD";
        if std::env::var_os(CHILD).is_some() {
            let (stop, stopped) = std::sync::mpsc::channel::<()>();
            let before = std::thread::spawn(move || stopped.recv());
            assert_eq!(realtime_priority(), None, "a time-shared process reads as None");
            match set_realtime_priority(7) {
                Ok(()) => {
                    let after = std::thread::spawn(|| thread_realtime_priority(0)).join().unwrap();
                    assert_eq!((realtime_priority(), after), (Some(7), Some(7)));
                    println!("checked: priority 7");
                }
                Err(e) => {
                    let e = e.to_string();
                    assert!(e.contains("sched_setscheduler") || e.contains("mlockall"), "{e}");
                    println!("skipped: {e}");
                }
            }
            stop.send(()).unwrap();
            before.join().unwrap().unwrap();
            return;
        }
        let exe = std::env::current_exe().unwrap();
        let out = std::process::Command::new(exe)
            .args(["--exact", "priority::tests::every_thread_gets_the_priority", "--nocapture"])
            .env(CHILD, "1")
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{log}{}", String::from_utf8_lossy(&out.stderr));
        assert!(log.contains("checked: priority 7") || log.contains("skipped:"), "{log}");
        if log.contains("skipped:") {
            eprintln!("priority: SCHED_FIFO refused here, only the error was checked");
        }
    }
}
