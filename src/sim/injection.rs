//! Topic-level fault injection: what the `fault_injector` node does to the messages of a
//! proxied topic (`<topic>_raw` in, `<topic>` out), in slot time.
//!
//! A fault file (`params/faults/*.yaml`) or a live command names the topic, the kind, the
//! magnitude and the window `[start_slot, end_slot)`:
//!
//! | kind | effect on a message of slot `s` in the window | magnitude |
//! | --- | --- | --- |
//! | `bias` | every value `+ m` (a sensor bias, an actuator bias on a command topic) | SI units |
//! | `drift` | `+ m (s - start) / (end - start)`: a ramp reaching `m` at the end | SI units |
//! | `stuck` | the values of the first message in the window, from then on | unused |
//! | `scale` | every value `* m` | factor |
//! | `noise` | `+ m N(0, 1)` per value (a noise burst; seeded) | std, SI units |
//! | `loss_of_effectiveness` | every value `* (1 - m)` (on a command topic) | fraction |
//! | `drop` | the message is lost with probability `m` (seeded) | probability |
//! | `drop_pattern` | lost where `pattern[j]` is 1 for the message's TDMA unit `j` | unused |
//! | `delay` | the values of the message `m` messages earlier, on time: a stale sample | messages |
//! | `duplicate` | sent twice | unused |
//! | `reorder` | swapped with the next message (or released by [`Proxy::take_held`]) | unused |
//!
//! A lost message is forwarded as an empty packet (every `valid` flag false), so a node
//! that waits for the message of its slot (lockstep) learns at once that it is lost,
//! and treats it as the estimator treats any lost sample (reading 6). The injector's
//! state per topic is [`Proxy`]; it is a pure function of the messages and the set of
//! injections, so lockstep runs with injections stay deterministic.

use crate::params::limits;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::collections::VecDeque;

/// What an injection does.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Kind {
    /// Add the magnitude.
    Bias,
    /// Add a ramp from 0 to the magnitude over the window.
    Drift,
    /// Repeat the first message of the window.
    Stuck,
    /// Multiply by the magnitude.
    Scale,
    /// Add Gaussian noise of std `magnitude`.
    Noise,
    /// Multiply by `1 - magnitude`.
    LossOfEffectiveness,
    /// Lose with probability `magnitude`.
    Drop,
    /// Lose where the pattern over the TDMA units is 1.
    DropPattern(Vec<u8>),
    /// Deliver the values of `magnitude` messages earlier.
    Delay,
    /// Send twice.
    Duplicate,
    /// Swap with the next message.
    Reorder,
}

impl Kind {
    /// The kind named `name` (`drop_pattern` takes its pattern separately).
    pub fn parse(name: &str, pattern: &[u8]) -> Option<Kind> {
        Some(match name {
            "bias" => Kind::Bias,
            "drift" => Kind::Drift,
            "stuck" => Kind::Stuck,
            "scale" => Kind::Scale,
            "noise" => Kind::Noise,
            "loss_of_effectiveness" => Kind::LossOfEffectiveness,
            "drop" => Kind::Drop,
            "drop_pattern" => Kind::DropPattern(pattern.to_vec()),
            "delay" => Kind::Delay,
            "duplicate" => Kind::Duplicate,
            "reorder" => Kind::Reorder,
            _ => return None,
        })
    }

    /// The name used in files and messages.
    pub fn name(&self) -> &'static str {
        match self {
            Kind::Bias => "bias",
            Kind::Drift => "drift",
            Kind::Stuck => "stuck",
            Kind::Scale => "scale",
            Kind::Noise => "noise",
            Kind::LossOfEffectiveness => "loss_of_effectiveness",
            Kind::Drop => "drop",
            Kind::DropPattern(_) => "drop_pattern",
            Kind::Delay => "delay",
            Kind::Duplicate => "duplicate",
            Kind::Reorder => "reorder",
        }
    }

    /// Whether the fault is one of the value's (the ground truth of an estimated fault
    /// channel is then its value added to the signal).
    pub fn is_additive(&self) -> bool {
        matches!(self, Kind::Bias | Kind::Drift)
    }
}

/// One injection.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Injection {
    /// Identifier (a later SET with the same name replaces it).
    pub name: String,
    /// The proxied topic, e.g. `/tank2/level`.
    pub topic: String,
    /// The fault channel it realises, e.g. `tank2.sensor` (empty: none).
    pub channel: String,
    /// What it does.
    pub kind: Kind,
    /// Its size (see the module table).
    pub magnitude: f64,
    /// First slot.
    pub start_slot: u64,
    /// First slot after the window (`u64::MAX`: until cleared).
    pub end_slot: u64,
}

impl Injection {
    /// Whether slot `s` is in the window.
    pub fn active(&self, s: u64) -> bool {
        (self.start_slot..self.end_slot).contains(&s)
    }

    /// The additive ground truth at slot `s` (bias and drift; 0 outside the window and
    /// for other kinds).
    pub fn truth(&self, s: u64) -> f64 {
        if !self.active(s) {
            return 0.0;
        }
        match self.kind {
            Kind::Bias => self.magnitude,
            Kind::Drift => {
                let span = self.end_slot.saturating_sub(self.start_slot).max(1) as f64;
                self.magnitude * (s - self.start_slot) as f64 / span
            }
            _ => 0.0,
        }
    }
}

/// A message as the injector sees it: its slot, TDMA unit and values.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    /// Slot.
    pub slot: u64,
    /// TDMA unit of the slot.
    pub unit: usize,
    /// Values (SI units).
    pub values: Vec<f64>,
    /// Per value: delivered (false: lost).
    pub valid: Vec<bool>,
}

impl Packet {
    fn lose(&mut self) {
        self.valid.iter_mut().for_each(|v| *v = false);
    }
}

/// The injector's state for one proxied topic.
#[derive(Debug, Clone)]
pub struct Proxy {
    rng: ChaCha8Rng,
    history: VecDeque<Packet>,
    held: Option<Packet>,
    stuck: Vec<(String, Vec<f64>)>,
}

impl Proxy {
    /// A proxy whose random faults draw from `seed`.
    pub fn new(seed: u64) -> Self {
        Proxy { rng: ChaCha8Rng::seed_from_u64(seed), history: VecDeque::new(), held: None, stuck: Vec::new() }
    }

    /// Applies the active `injections` to `p`; returns the packets to forward, in order
    /// (none: held for a reorder; two: a duplicate or a released reorder).
    pub fn apply(&mut self, injections: &[&Injection], mut p: Packet) -> Vec<Packet> {
        let raw = p.clone();
        let mut copies = 1;
        let mut reorder = false;
        let slot = p.slot;
        for inj in injections.iter().filter(|i| i.active(slot)) {
            let m = inj.magnitude;
            match &inj.kind {
                Kind::Bias | Kind::Drift => {
                    let add = inj.truth(slot);
                    p.values.iter_mut().for_each(|v| *v += add);
                }
                Kind::Scale => p.values.iter_mut().for_each(|v| *v *= m),
                Kind::LossOfEffectiveness => p.values.iter_mut().for_each(|v| *v *= 1.0 - m),
                Kind::Noise => {
                    for v in &mut p.values {
                        let n: f64 = StandardNormal.sample(&mut self.rng);
                        *v += m * n;
                    }
                }
                Kind::Stuck => {
                    // Keyed by name and window: a new injection of the same name freezes anew.
                    let id = format!("{}@{}", inj.name, inj.start_slot);
                    let frozen = match self.stuck.iter().find(|(n, _)| *n == id) {
                        Some((_, v)) => v.clone(),
                        None => {
                            self.stuck.push((id, p.values.clone()));
                            p.values.clone()
                        }
                    };
                    p.values = frozen;
                }
                Kind::Delay => {
                    let n = m.max(0.0).round() as usize;
                    match self.history.get(n.saturating_sub(1)) {
                        Some(old) if n > 0 => {
                            p.values = old.values.clone();
                            p.valid = old.valid.clone();
                        }
                        Some(_) => {}
                        None => p.lose(),
                    }
                }
                Kind::Drop => {
                    if self.rng.gen::<f64>() < m {
                        p.lose();
                    }
                }
                Kind::DropPattern(pattern) => {
                    if pattern.get(p.unit % pattern.len().max(1)).copied().unwrap_or(0) != 0 {
                        p.lose();
                    }
                }
                Kind::Duplicate => copies = 2,
                Kind::Reorder => reorder = true,
            }
        }
        // A value pushed out of range (a huge scale or noise) is a lost sample, never a
        // non-finite one handed on to an estimator.
        for (v, ok) in p.values.iter().zip(p.valid.iter_mut()) {
            if !v.is_finite() {
                *ok = false;
            }
        }
        self.history.push_front(raw);
        self.history.truncate(64);
        let mut out = Vec::new();
        if reorder && self.held.is_none() {
            self.held = Some(p);
            return out;
        }
        out.extend(std::iter::repeat_n(p, copies));
        if let Some(h) = self.held.take() {
            out.push(h);
        }
        out
    }

    /// Whether a message is held back for a reorder.
    pub fn holds(&self) -> bool {
        self.held.is_some()
    }

    /// Releases the message held for a reorder. The injector calls it when the next
    /// message does not come in time: in a closed loop the next sample may depend on the
    /// held one (the command of the next period needs this period's samples), and a
    /// lockstep run would wait forever.
    pub fn take_held(&mut self) -> Option<Packet> {
        self.held.take()
    }
}

/// One entry of a fault file (or the fields of a live FaultInjection command).
#[derive(Debug, Clone, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InjectionSpec {
    /// Identifier.
    pub name: String,
    /// Proxied topic.
    pub topic: String,
    /// Fault channel realised (optional).
    #[serde(default)]
    pub channel: String,
    /// Kind name (module table).
    pub kind: String,
    /// Magnitude.
    #[serde(default)]
    pub magnitude: f64,
    /// For `drop_pattern`: 0/1 per TDMA unit.
    #[serde(default)]
    pub pattern: Vec<u8>,
    /// First slot.
    pub start_slot: u64,
    /// First slot after the window (absent or 0: until cleared).
    #[serde(default)]
    pub end_slot: u64,
}

impl InjectionSpec {
    /// The injection, or what is wrong with the entry (the field named).
    pub fn build(&self) -> Result<Injection, (&'static str, String)> {
        let kind = Kind::parse(&self.kind, &self.pattern).ok_or(("kind", format!("unknown kind `{}`", self.kind)))?;
        if !self.topic.starts_with('/') {
            return Err(("topic", format!("`{}` is not an absolute topic name", self.topic)));
        }
        limits::INJECTION_MAGNITUDE.accept(self.magnitude).map_err(|m| ("magnitude", m))?;
        let probability = matches!(kind, Kind::Drop | Kind::LossOfEffectiveness);
        if probability && !(0.0..=1.0).contains(&self.magnitude) {
            return Err(("magnitude", format!("must be within 0..=1 for `{}`", self.kind)));
        }
        if matches!(kind, Kind::Delay) && !(self.magnitude >= 0.0 && self.magnitude <= 64.0) {
            return Err(("magnitude", "a delay of 0..=64 messages".into()));
        }
        if matches!(kind, Kind::DropPattern(ref p) if p.is_empty() || p.iter().any(|&b| b > 1)) {
            return Err(("pattern", "a non-empty list of 0 and 1".into()));
        }
        if self.end_slot == 0 && matches!(kind, Kind::Drift) {
            return Err(("end_slot", "a drift needs an end: it reaches its magnitude there".into()));
        }
        let end_slot = if self.end_slot == 0 { u64::MAX } else { self.end_slot };
        if end_slot <= self.start_slot {
            return Err(("end_slot", "must be after start_slot".into()));
        }
        Ok(Injection {
            name: self.name.clone(),
            topic: self.topic.clone(),
            channel: self.channel.clone(),
            kind,
            magnitude: self.magnitude,
            start_slot: self.start_slot,
            end_slot,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inj(kind: Kind, m: f64) -> Injection {
        Injection {
            name: "f".into(),
            topic: "/tank2/level".into(),
            channel: "tank2.sensor".into(),
            kind,
            magnitude: m,
            start_slot: 10,
            end_slot: 20,
        }
    }

    fn packet(slot: u64, v: f64) -> Packet {
        Packet { slot, unit: (slot % 4) as usize, values: vec![v], valid: vec![true] }
    }

    fn run(i: &Injection, slots: impl Iterator<Item = u64>) -> Vec<Packet> {
        let mut proxy = Proxy::new(1);
        slots.flat_map(|s| proxy.apply(&[i], packet(s, s as f64))).collect()
    }

    #[test]
    fn value_faults_act_exactly_in_their_window() {
        let out = run(&inj(Kind::Bias, 0.5), 8..22);
        let v: Vec<f64> = out.iter().map(|p| p.values[0]).collect();
        assert_eq!(v[..2], [8.0, 9.0]);
        assert!(v[2..12].iter().zip(10..20).all(|(v, s)| *v == s as f64 + 0.5));
        assert_eq!(v[12..], [20.0, 21.0]);
        let drift = run(&inj(Kind::Drift, 1.0), 10..20);
        assert_eq!(drift[5].values[0], 15.0 + 0.5);
        let stuck = run(&inj(Kind::Stuck, 0.0), 9..21);
        let v: Vec<f64> = stuck.iter().map(|p| p.values[0]).collect();
        assert_eq!(v, [9.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 20.0]);
        assert_eq!(run(&inj(Kind::Scale, 2.0), 12..13)[0].values[0], 24.0);
        assert_eq!(run(&inj(Kind::LossOfEffectiveness, 0.25), 12..13)[0].values[0], 9.0);
    }

    #[test]
    fn communication_faults() {
        let lost = |out: &[Packet]| out.iter().filter(|p| !p.valid[0]).map(|p| p.slot).collect::<Vec<_>>();
        // A 0-1 pattern over the units: units 1 and 3 lost inside the window.
        let out = run(&inj(Kind::DropPattern(vec![0, 1, 0, 1]), 0.0), 8..22);
        assert_eq!(lost(&out), [11, 13, 15, 17, 19]);
        // Bernoulli 0.5: about half of the window lost, nothing outside it.
        let out = run(&Injection { end_slot: 10_010, ..inj(Kind::Drop, 0.5) }, 0..10_020);
        let l = lost(&out);
        assert!(l.iter().all(|s| (10..10_010).contains(s)));
        assert!((l.len() as f64 - 5000.0).abs() < 200.0, "{}", l.len());
        // Delay by 2 messages: the values of two messages earlier, on time.
        let out = run(&inj(Kind::Delay, 2.0), 8..13);
        let v: Vec<(u64, f64)> = out.iter().map(|p| (p.slot, p.values[0])).collect();
        assert_eq!(v, [(8, 8.0), (9, 9.0), (10, 8.0), (11, 9.0), (12, 10.0)]);
        // Duplicate and reorder.
        let out = run(&inj(Kind::Duplicate, 0.0), 9..11);
        assert_eq!(out.iter().map(|p| p.slot).collect::<Vec<_>>(), [9, 10, 10]);
        let out = run(&inj(Kind::Reorder, 0.0), 9..14);
        assert_eq!(out.iter().map(|p| p.slot).collect::<Vec<_>>(), [9, 11, 10, 13, 12]);
    }

    #[test]
    fn bad_entries_name_their_field() {
        let spec = |kind: &str, m: f64, end: u64| InjectionSpec {
            name: "x".into(),
            topic: "/tank1/level".into(),
            channel: String::new(),
            kind: kind.into(),
            magnitude: m,
            pattern: vec![],
            start_slot: 10,
            end_slot: end,
        };
        assert_eq!(spec("bogus", 0.0, 0).build().unwrap_err().0, "kind");
        assert_eq!(spec("drop", 1.5, 0).build().unwrap_err().0, "magnitude");
        assert_eq!(spec("bias", 1.0, 5).build().unwrap_err().0, "end_slot");
        assert_eq!(spec("drop_pattern", 0.0, 0).build().unwrap_err().0, "pattern");
        assert_eq!(spec("bias", 1.0, 0).build().unwrap().end_slot, u64::MAX);
    }
}
