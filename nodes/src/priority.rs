//! Realtime scheduling of a node process (`--realtime-priority N`, `realtime_priority: N`
//! in a launch file), set up as the ROS 2 realtime demos set up theirs (ros2/demos'
//! pendulum_control with rttest): every thread of the process runs under `SCHED_FIFO` at
//! priority `N` and its memory is locked (`mlockall`), so that in realtime mode a node
//! whose sample is due is not kept waiting behind time-shared work or a page fault.
//!
//! [`set_realtime_priority`] changes the calling thread before the node creates its DDS
//! participant, so every thread created afterwards (RustDDS's event loop, the composed
//! suite's clock) inherits the policy. It needs root (CAP_SYS_NICE and CAP_IPC_LOCK) or an
//! `rtprio` limit of at least `N` and a large enough `memlock` limit (limits.conf); the
//! error names the call the system refused. Linux's RT throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) still leaves the rest of the
//! machine a share of every second.

use anyhow::{anyhow, Result};

/// The `SCHED_FIFO` priorities a user may ask for (Linux's range).
pub const PRIORITIES: std::ops::RangeInclusive<u8> = 1..=99;

/// Puts the calling thread (and every thread it creates from now on) under `SCHED_FIFO` at
/// `priority` and locks the process's memory, present and future.
///
/// # Errors
/// If `priority` is outside [`PRIORITIES`], or the system refuses `sched_setscheduler`
/// or `mlockall` (the message says which and why).
pub fn set_realtime_priority(priority: u8) -> Result<()> {
    if !PRIORITIES.contains(&priority) {
        return Err(anyhow!("realtime priority {priority} is outside SCHED_FIFO's 1..=99"));
    }
    let param = libc::sched_param { sched_priority: i32::from(priority) };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(anyhow!(
            "realtime priority {priority}: sched_setscheduler(SCHED_FIFO) refused: {e} (needs root, or an rtprio \
             limit of at least {priority})"
        ));
    }
    // SAFETY: mlockall takes flags only.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(anyhow!(
            "realtime priority {priority}: mlockall refused: {e} (needs root, or a memlock limit above the \
             process's size)"
        ));
    }
    Ok(())
}

/// The calling thread's `SCHED_FIFO` priority, `None` if it is time-shared (or under
/// another policy): what a run's `dds.json` reports as `realtime_priority`.
pub fn realtime_priority() -> Option<i32> {
    // SAFETY: no arguments beyond the calling thread's pid 0.
    if unsafe { libc::sched_getscheduler(0) } != libc::SCHED_FIFO {
        return None;
    }
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid out-parameter.
    (unsafe { libc::sched_getparam(0, &mut param) } == 0).then_some(param.sched_priority)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A priority outside 1..=99 is refused before any system call; a thread the test
    /// did not change is time-shared.
    #[test]
    fn range_and_default() {
        for p in [0, 100, 255] {
            let e = set_realtime_priority(p).unwrap_err().to_string();
            assert!(e.contains("outside SCHED_FIFO's 1..=99"), "{e}");
        }
        let other = std::thread::spawn(realtime_priority).join().unwrap();
        assert_eq!(other, None);
    }

    /// On a thread of its own (the policy stays there): the priority set is the one read
    /// back, and a thread it creates inherits it. Without the privilege the error names
    /// the refused call.
    #[test]
    fn set_then_read_back_and_inherit() {
        let (own, child) = std::thread::spawn(|| match set_realtime_priority(7) {
            Ok(()) => (realtime_priority(), std::thread::spawn(realtime_priority).join().unwrap()),
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains("sched_setscheduler") || e.contains("mlockall"), "{e}");
                (Some(7), Some(7))
            }
        })
        .join()
        .unwrap();
        assert_eq!((own, child), (Some(7), Some(7)));
    }
}
