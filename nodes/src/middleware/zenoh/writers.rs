//! The publishers a session knows from the graph, by writer id: the Zenoh half of run
//! isolation (DESIGN.md section 3, [`crate::runtime::Members`]).
//!
//! A Zenoh sample names its writer only by the id in its attachment, the XXH3-128 of the
//! writer's liveliness token ([`liveliness::gid`]), which does not say whose session it is
//! on. The token itself does: [`Writers`] subscribes to the domain's publisher tokens (with
//! their history, so those declared before it come too) and keeps, for each writer id, the
//! session and topic its token names. A writer whose token is withdrawn is no longer
//! counted on its topic but stays known, so that its last samples, read after it left, are
//! still admitted as its own.
//!
//! The suite counts a subscription's writers here ([`Writers::on_topic`]), so a node is
//! ready only once this directory knows the writers it reads: the roster comes after, and
//! the first sample a node admits by it after that.

use super::liveliness;
use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard, OnceLock, PoisonError, Weak};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

/// A publisher as its liveliness token names it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Writer {
    /// Its session's id (hex), as [`crate::middleware::Context::participant`] names a session.
    pub session: String,
    /// Its topic.
    pub topic: String,
    /// Whether its token is still declared.
    alive: bool,
}

/// The domain's publishers by writer id, from their liveliness tokens.
#[derive(Default)]
pub struct Writers {
    known: Mutex<HashMap<[u8; 16], Writer>>,
    /// The liveliness subscriber that feeds it ([`Writers::declare`]).
    subscriber: OnceLock<zenoh::pubsub::Subscriber<()>>,
}

impl Writers {
    /// The directory of domain `domain`'s publishers on `session`, kept up to date from
    /// the liveliness tokens of its graph for as long as it lives.
    ///
    /// # Errors
    /// The session refuses the liveliness subscriber.
    pub fn declare(session: &Session, domain: u16) -> anyhow::Result<Arc<Self>> {
        let writers = Arc::new(Writers::default());
        let directory: Weak<Writers> = Arc::downgrade(&writers);
        let subscriber = session
            .liveliness()
            .declare_subscriber(format!("@ros2_lv/{domain}/**"))
            .history(true)
            .callback(move |sample: Sample| {
                if let Some(w) = directory.upgrade() {
                    w.note(sample.key_expr().as_str(), sample.kind());
                }
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to the graph's publishers: {e}"))?;
        let _ = writers.subscriber.set(subscriber);
        Ok(writers)
    }

    /// Records the publisher token `token` as declared (`Put`) or withdrawn (`Delete`);
    /// tokens of other entities are ignored.
    fn note(&self, token: &str, kind: SampleKind) {
        let Some((session, topic)) = liveliness::publisher_of(token) else { return };
        let alive = kind == SampleKind::Put;
        self.lock().insert(liveliness::gid(token), Writer { session, topic, alive });
    }

    fn lock(&self) -> MutexGuard<'_, HashMap<[u8; 16], Writer>> {
        self.known.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The publisher of writer id `gid`, if its token has been seen.
    pub fn writer(&self, gid: &[u8; 16]) -> Option<Writer> {
        self.lock().get(gid).cloned()
    }

    /// The publishers of topic `topic` whose tokens are declared.
    pub fn on_topic(&self, topic: &str) -> usize {
        self.lock().values().filter(|w| w.alive && w.topic == topic).count()
    }

    /// Every publisher whose token is declared, with its writer id.
    pub fn alive(&self) -> Vec<([u8; 16], Writer)> {
        self.lock().iter().filter(|(_, w)| w.alive).map(|(g, w)| (*g, w.clone())).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_withdrawn_writer_stays_known_but_is_no_longer_counted() {
        let writers = Writers::default();
        let token = "@ros2_lv/0/a1b2/3/9/MP/%/%/mcu/%fe%mcu%estimate/T_/RIHS01_00ff/::,7:,:,:,,";
        writers.note(token, SampleKind::Put);
        writers.note(&token.replace("/MP/", "/MS/"), SampleKind::Put);
        let gid = liveliness::gid(token);
        let writer = writers.writer(&gid).expect("the publisher is known");
        assert_eq!((writer.session.as_str(), writer.topic.as_str()), ("a1b2", "/fe/mcu/estimate"));
        assert_eq!(writers.on_topic("/fe/mcu/estimate"), 1, "a subscription is not a writer");
        assert_eq!(writers.alive().len(), 1);
        writers.note(token, SampleKind::Delete);
        assert_eq!(writers.writer(&gid).map(|w| w.session), Some("a1b2".into()), "still known");
        assert_eq!(writers.on_topic("/fe/mcu/estimate"), 0);
        assert!(writers.alive().is_empty());
    }
}
