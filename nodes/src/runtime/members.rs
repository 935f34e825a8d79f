//! Run isolation (DESIGN.md section 3): which writers the nodes of a run accept samples
//! from, so that a second suite on the domain, a bag player or a forger cannot change a run.
//!
//! A run has an id: the launcher's (random), or the launch file's `run_id`. Every node
//! acknowledges to the clock with it ([`wncs_msgs::msg::SlotAck::run_id`]). The clock takes the
//! DDS participant of each acknowledgement of its own run, publishes them on `/tdma/run`
//! ([`wncs_msgs::msg::RunMembers`]), and every node waits for that roster before its first
//! slot ([`super::NodeCtx::ready`]). From then on [`In`](super::In) admits a sample on a suite
//! topic only if its writer belongs to one of those participants; any other is dropped,
//! counted per topic and writer, and reported at WARN when its writer is first seen and at
//! the end of the run. Nothing about the writers changes, so outside readers (rclpy, the
//! recorder) see every suite alike; `/fault_injection/command` stays open to outside tools.

use crate::middleware::Participants;
use ros2_client::Gid;
use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, OnceLock};

/// The participants of a run and what a node dropped from writers outside them.
#[derive(Default)]
pub struct Members {
    /// Whose the writers are.
    participants: Participants,
    /// The run's participants, as [`Participants::of`] names them, once the roster has come.
    roster: OnceLock<BTreeSet<String>>,
    /// The writers found to be of the run: a writer's participant never changes, so each
    /// later sample of theirs is admitted by one look-up, without naming the participant.
    admitted: Mutex<HashSet<Gid>>,
    /// Samples dropped per writer (its GUID) and topic.
    dropped: Mutex<BTreeMap<Gid, BTreeMap<String, Drops>>>,
    /// Whether a writer was dropped from for the first time since [`Members::first_drops`].
    news: AtomicBool,
}

/// The samples of one writer dropped on one topic.
#[derive(Debug, Default)]
struct Drops {
    count: u64,
    /// Whether [`Members::first_drops`] has named the pair.
    reported: bool,
}

impl Members {
    /// The members of a run whose writers `participants` says the participants of, before
    /// its roster has come.
    pub fn new(participants: Participants) -> Self {
        Members { participants, ..Members::default() }
    }

    /// The participant of `writer` ([`Participants::of`]).
    pub fn participant_of(&self, writer: Gid) -> Option<String> {
        self.participants.of(writer)
    }

    /// `writer` as reports name it ([`Participants::writer_name`]).
    pub fn writer_name(&self, writer: Gid) -> String {
        self.participants.writer_name(writer)
    }

    /// Sets the run's participants, as [`crate::middleware::Context::participant`] names
    /// them (the first roster counts, later ones are ignored).
    pub fn set(&self, participants: impl IntoIterator<Item = String>) {
        let _ = self.roster.set(participants.into_iter().collect());
    }

    /// Whether the roster has come.
    pub fn known(&self) -> bool {
        self.roster.get().is_some()
    }

    /// Whether `writer` belongs to one of the run's participants (`false` before the roster).
    pub fn includes(&self, writer: Gid) -> bool {
        let Some(roster) = self.roster.get() else { return false };
        let mut admitted = self.admitted.lock().unwrap_or_else(|e| e.into_inner());
        if admitted.contains(&writer) {
            return true;
        }
        let member = self.participant_of(writer).is_some_and(|p| roster.contains(&p));
        if member {
            admitted.insert(writer);
        }
        member
    }

    /// Whether a sample on `topic` by `writer` is admitted: always before the roster has
    /// come (a node reads its inputs only after it, [`super::NodeCtx::ready`]), afterwards
    /// only from the run's participants. A dropped sample is counted.
    pub fn admits(&self, topic: &str, writer: Gid) -> bool {
        if !self.known() || self.includes(writer) {
            return true;
        }
        let mut dropped = self.dropped.lock().unwrap_or_else(|e| e.into_inner());
        let topics = dropped.entry(writer).or_default();
        match topics.get_mut(topic) {
            Some(d) => d.count += 1,
            None => {
                topics.insert(topic.to_string(), Drops { count: 1, reported: false });
                self.news.store(true, Ordering::Release);
            }
        }
        false
    }

    /// The (topic, writer) pairs dropped from for the first time since the last call
    /// (cheap when there are none: one atomic load).
    pub fn first_drops(&self) -> Vec<(String, String)> {
        if !self.news.swap(false, Ordering::AcqRel) {
            return Vec::new();
        }
        let mut dropped = self.dropped.lock().unwrap_or_else(|e| e.into_inner());
        let mut firsts = Vec::new();
        for (writer, topics) in dropped.iter_mut() {
            for (topic, d) in topics.iter_mut().filter(|(_, d)| !d.reported) {
                d.reported = true;
                firsts.push((topic.clone(), self.writer_name(*writer)));
            }
        }
        firsts.sort();
        firsts
    }

    /// Every (topic, writer) dropped from, with the number of samples.
    pub fn dropped(&self) -> Vec<((String, String), u64)> {
        let dropped = self.dropped.lock().unwrap_or_else(|e| e.into_inner());
        let mut all: Vec<((String, String), u64)> = dropped
            .iter()
            .flat_map(|(writer, topics)| {
                topics.iter().map(|(topic, d)| ((topic.clone(), self.writer_name(*writer)), d.count))
            })
            .collect();
        all.sort();
        all
    }
}

/// Why the clock refuses to start a run (exit code 2, [`crate::Error::Refused`]): writers of
/// another run on its topics, or two nodes of one name reporting for it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct Refused(pub String);

impl Refused {
    /// Writers `(topic, writer)` of other participants on the run's topics.
    pub fn foreign_writers(run_id: &str, writers: &[(String, String)]) -> Self {
        let list: Vec<String> = writers.iter().map(|(t, w)| format!("{t} (writer {w})")).collect();
        Refused(format!(
            "run `{run_id}` not started: its topics have writers that are not of this run: {}. Another suite or \
             tool writes on this ROS domain (a process killed less than a minute ago stays listed until its \
             discovery lease ends): give this run its own ROS_DOMAIN_ID, or pass --allow-foreign-writers to run \
             beside them (their samples are then dropped and counted)",
            list.join(", ")
        ))
    }

    /// Two participants `a` and `b` report node `node` for the run.
    pub fn twin_node(run_id: &str, node: &str, a: &str, b: &str) -> Self {
        Refused(format!(
            "run `{run_id}` not started: two nodes `{node}` report for it (participants {a} and {b}): another suite \
             with the same run id is on this ROS domain; give each suite its own run id (--run-id, launch.run_id) \
             or ROS_DOMAIN_ID"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn writer(participant: u8, entity: u8) -> Gid {
        let mut bytes = [participant; 16];
        bytes[12..].copy_from_slice(&[0, 0, entity, 0x02]);
        Gid::from(bytes)
    }

    /// Before the roster every sample is admitted; after it only the run's participants'
    /// samples, the others counted per topic and writer and reported once as new.
    #[test]
    fn only_the_runs_participants_are_admitted_once_the_roster_has_come() {
        let m = Members::default();
        assert!(m.admits("/tank1/level", writer(9, 1)));
        assert!(m.dropped().is_empty());
        m.set([m.participant_of(writer(1, 0)).unwrap(), "not a participant".into()]);
        assert!(m.known());
        assert!(m.admits("/tank1/level", writer(1, 3)));
        assert!(m.admits("/tank1/coupling", writer(1, 3)), "a member's later samples too");
        assert!(!m.admits("/tank1/level", writer(9, 1)));
        assert!(!m.admits("/tank1/level", writer(9, 1)));
        assert!(!m.admits("/tdma/slot", writer(9, 2)));
        let firsts = m.first_drops();
        assert_eq!(firsts.len(), 2);
        assert_eq!(firsts[0].0, "/tank1/level");
        assert_eq!(firsts[0].1, "090909090909090909090909.00000102");
        assert!(m.first_drops().is_empty(), "reported once");
        assert!(!m.admits("/tank1/level", writer(9, 1)));
        assert!(m.first_drops().is_empty(), "a writer already reported is not new");
        let counts: Vec<u64> = m.dropped().into_iter().map(|(_, n)| n).collect();
        assert_eq!(counts, [3, 1]);
    }
}
