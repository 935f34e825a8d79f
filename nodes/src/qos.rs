//! QoS from the TDMA schedule: the one function that says how every topic of the suite is
//! offered (DESIGN.md section 4).
//!
//! * Sensor, coupling and command topics are BestEffort, KeepLast(1), with deadline and
//!   lifespan equal to the publisher's `T_cyc` in `realtime` mode: a sample older than
//!   its cycle is worthless, and a missing one is a lost packet that the slot watchdog
//!   hands to the estimator's loss handling (RustDDS does not enforce Deadline itself).
//! * In `lockstep` mode the same topics are Reliable with a history that covers the
//!   clock's window: a lockstep run is deterministic only if nothing is lost, and
//!   wall-clock deadlines mean nothing when slots run faster than real time.
//! * Estimates, state broadcasts and diagnostics are Reliable; alarms are Reliable and
//!   TransientLocal, so a supervisor dashboard that joins late sees the current alarms.
//! * The nodes' acks and the clock's roster of the run (`/tdma/run`) are Reliable and
//!   TransientLocal, and so are the clock's ticks in `lockstep`: a node that starts after
//!   the clock still gets the latest tick.
//! * In `realtime` the ticks (one beacon per period) are BestEffort, KeepLast(1): a node
//!   keeps its slots on its own clock from the earliest beacon it has seen, so the next
//!   beacon makes good a lost one. A Reliable reader would hold every later beacon until
//!   the lost one is repaired (RustDDS repairs on its heartbeat, 100 ms).
//!
//! Liveliness is Automatic with a lease of [`lease`] (three periods, at least 1 s), the
//! time after which the supervisor calls a silent estimator STALE.

use crate::Mode;
use ros2_client::qos::{Durability, History, Liveliness, Reliability, WhenFull};
use ros2_client::QosProfile;
use std::time::Duration;

/// What a topic carries, as far as its QoS is concerned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TopicClass {
    /// A sampled value or a physical exchange with period `t_cyc` (s): sensor levels,
    /// tank coupling levels, pump flows, coordinator packets, commands.
    Periodic {
        /// The publisher's cycle time (s).
        t_cyc: f64,
    },
    /// Fault and state estimates, diagnostics.
    Estimate,
    /// Alarms: the latest state matters to late joiners.
    Alarm,
    /// The clock's slot ticks (its beacon).
    Tick,
    /// The nodes' acknowledgements to the clock, and the clock's roster of the run.
    Ack,
}

/// History that covers the lockstep clock's window of two periods with room to spare.
pub(crate) const LOCKSTEP_DEPTH: usize = 4096;

/// The liveliness lease for a schedule with period `t_period` (s).
pub fn lease(t_period: f64) -> Duration {
    Duration::from_secs_f64((3.0 * t_period).max(1.0))
}

/// What a subscription of the suite requests: the writer's profile without deadline and
/// liveliness lease. A reader requesting them would refuse writers that offer none (rclpy's
/// defaults) as incompatible; the slot watchdog and the supervisor's lease do that job.
pub fn reader(q: QosProfile) -> QosProfile {
    q.deadline(None).lifespan(None).liveliness_lease(None)
}

/// The QoS of a topic of `class` in `mode` for a schedule with period `t_period` (s).
pub fn qos(class: TopicClass, mode: Mode, t_period: f64) -> QosProfile {
    let reliable = Reliability::Reliable { when_full: WhenFull::DEFAULT };
    let deep = History::KeepLast { depth: LOCKSTEP_DEPTH };
    let base = QosProfile::publisher_default()
        .liveliness(Liveliness::Automatic)
        .liveliness_lease(Some(lease(t_period)))
        .durability(Durability::Volatile);
    match (class, mode) {
        (TopicClass::Periodic { t_cyc }, Mode::Realtime) => base
            .reliability(Reliability::BestEffort)
            .history(History::KeepLast { depth: 1 })
            .deadline(Some(Duration::from_secs_f64(t_cyc)))
            .lifespan(Some(Duration::from_secs_f64(t_cyc))),
        (TopicClass::Periodic { .. }, Mode::Lockstep) | (TopicClass::Estimate, _) => {
            base.reliability(reliable).history(deep)
        }
        (TopicClass::Alarm, _) => {
            base.reliability(reliable).durability(Durability::TransientLocal).history(History::KeepLast { depth: 100 })
        }
        (TopicClass::Tick, Mode::Realtime) => {
            base.reliability(Reliability::BestEffort).history(History::KeepLast { depth: 1 })
        }
        (TopicClass::Tick, Mode::Lockstep) | (TopicClass::Ack, _) => {
            base.reliability(reliable).durability(Durability::TransientLocal).history(deep)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_topics_follow_the_cycle_in_realtime() {
        let q = qos(TopicClass::Periodic { t_cyc: 0.008 }, Mode::Realtime, 0.024);
        assert_eq!(q.reliability, Reliability::BestEffort);
        assert_eq!(q.history, History::KeepLast { depth: 1 });
        assert_eq!(q.deadline, Some(Duration::from_millis(8)));
        assert_eq!(q.lifespan, Some(Duration::from_millis(8)));
        let lockstep = qos(TopicClass::Periodic { t_cyc: 0.008 }, Mode::Lockstep, 0.024);
        assert!(matches!(lockstep.reliability, Reliability::Reliable { .. }));
        assert_eq!(lockstep.deadline, None);
    }

    #[test]
    fn readers_request_no_deadline_or_lease() {
        let r = reader(qos(TopicClass::Periodic { t_cyc: 0.008 }, Mode::Realtime, 0.024));
        assert_eq!((r.deadline, r.lifespan, r.liveliness_lease), (None, None, None));
        assert_eq!(r.reliability, Reliability::BestEffort);
    }

    #[test]
    fn realtime_ticks_are_best_effort_and_acks_reliable() {
        let tick = qos(TopicClass::Tick, Mode::Realtime, 0.024);
        assert_eq!(tick.reliability, Reliability::BestEffort);
        assert_eq!(tick.history, History::KeepLast { depth: 1 });
        let latched = qos(TopicClass::Tick, Mode::Lockstep, 0.024);
        assert!(matches!(latched.reliability, Reliability::Reliable { .. }));
        assert_eq!(latched.durability, Durability::TransientLocal);
        for mode in [Mode::Realtime, Mode::Lockstep] {
            let ack = qos(TopicClass::Ack, mode, 0.024);
            assert!(matches!(ack.reliability, Reliability::Reliable { .. }));
            assert_eq!(ack.durability, Durability::TransientLocal);
        }
    }

    #[test]
    fn alarms_are_latched() {
        let q = qos(TopicClass::Alarm, Mode::Realtime, 0.024);
        assert!(matches!(q.reliability, Reliability::Reliable { .. }));
        assert_eq!(q.durability, Durability::TransientLocal);
        assert_eq!(lease(0.024), Duration::from_secs(1));
        assert_eq!(q.liveliness_lease, Some(Duration::from_secs(1)));
    }
}
