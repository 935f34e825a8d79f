//! `clock`: the TDMA master (DESIGN.md section 3).
//!
//! * `lockstep`: waits until every node reports ready, then lets the suite run ahead of
//!   its slowest node by a window of two periods: each acknowledgement that moves the
//!   slowest node on republishes the tick with the new horizon. Nodes wait for their
//!   exact inputs, so the window changes speed, never results.
//! * `realtime`: the wall clock paces the periods (a dedicated thread sleeping to each
//!   period's start) and the clock ticks once per period, at its first slot: the TDMA
//!   cycle's beacon. Each node takes slot 0's wall-clock time from the first beacon it
//!   receives and starts every later slot on its own clock ([`NodeCtx::begin`]), as the
//!   stations of a TDMA network keep their slots between beacons: a tick (and a `/clock`,
//!   which ros2-client's spinner of every node subscribes) per slot would cost two DDS
//!   samples to every node every millisecond (the CPU and latency saved:
//!   docs/nodes-notes.md). The nodes' acknowledgements are only watched. The ticks are
//!   BestEffort there (a lost beacon is made good by the next), so the end, said when the
//!   last period is over, is repeated.
//!
//! Both publish `/clock` (rosgraph_msgs/Clock, sim time `slot * T_slot`) with every tick,
//! for `use_sim_time` tools: in realtime once per period. The clock's own figures (ticks,
//! wall time, realtime beacon jitter) come back in [`ClockReport`].

use crate::runtime::Stopped;
use crate::runtime::{request_stop, stop_requested, In, NodeCtx, NotReady, Out, Refused};
use crate::suite::topic;
use crate::Mode;
use anyhow::Result;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use wncs_msgs::msg::{RunMembers, SlotAck, SlotTick};
use wncs_msgs::rosgraph_msgs::msg::Clock;

/// What the clock measured.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct ClockReport {
    /// Slots run.
    pub slots: u64,
    /// Wall time from the start tick to the last acknowledgement (s).
    pub wall_s: f64,
    /// Slots per second of wall time.
    pub slots_per_s: f64,
    /// Realtime: lateness of each beacon against its period's start, p50/p99/max (us).
    pub jitter_us: Option<[f64; 3]>,
    /// Realtime: beacons sent more than one slot late.
    pub deadline_misses: u64,
}

impl ClockReport {
    /// The report as log lines, for slots of `t_slot` seconds.
    pub fn describe(&self, t_slot: f64) -> String {
        let mut s = format!(
            "[clock] {} slots in {:.1} s: {:.0} slots/s, {:.1}x real time",
            self.slots,
            self.wall_s,
            self.slots_per_s,
            self.slots_per_s * t_slot
        );
        if let Some([p50, p99, max]) = self.jitter_us {
            s += &format!(
                "\n[clock] tick lateness p50 {p50:.0} us, p99 {p99:.0} us, max {max:.0} us; {} deadline misses",
                self.deadline_misses
            );
        }
        s
    }
}

/// The clock's two publishers: the slot ticks and `/clock`, sent together.
struct Ticks {
    ticks: Out<SlotTick>,
    clock: Out<Clock>,
    end: u64,
    t_slot: f64,
}

impl Ticks {
    /// Publishes `/clock` at `slot` and the tick of `slot`, which allows every slot below
    /// `horizon`.
    fn send(&self, slot: u64, horizon: u64) -> Result<()> {
        let header = wncs_msgs::slot_header(slot, self.t_slot, "clock");
        self.clock.send(Clock { clock: header.stamp.clone() })?;
        self.ticks.send(SlotTick { header, slot, horizon, end_slot: self.end })
    }
}

/// Runs the clock: waits until the suite is ready, keeps the start delay, runs the slots
/// in the suite's mode and says the end.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<ClockReport> {
    let suite = ctx.suite;
    let mut acks: In<SlotAck> = ctx.subscribe(topic::ACK)?;
    let ticks = Ticks {
        ticks: ctx.publish(topic::SLOT)?,
        clock: ctx.publish(topic::CLOCK)?,
        end: suite.end_slot,
        t_slot: suite.t_slot(),
    };
    let roster: Out<RunMembers> = ctx.publish(topic::RUN)?;
    let mut progress = wait_until_ready(ctx, &mut acks, &ticks.ticks, &roster).await?;
    crate::runtime::set_started(true);
    keep_start_delay(suite.start_delay).await?;
    let end = suite.end_slot;
    let t0 = Instant::now();
    let mut report = ClockReport { slots: end, ..Default::default() };
    match suite.mode {
        Mode::Lockstep => run_lockstep(ctx, &mut acks, &mut progress, &ticks, t0).await?,
        Mode::Realtime => run_realtime(ctx.suite, &mut acks, &ticks, t0, &mut report)?,
    }
    report.wall_s = t0.elapsed().as_secs_f64();
    report.slots_per_s = end as f64 / report.wall_s.max(1e-9);
    say_the_end(suite.mode, &ticks).await?;
    Ok(report)
}

/// Waits until every node is ready within the launch's `ready_timeout_s`: the clock's
/// endpoints matched, then every node's first acknowledgement with the run's id; then
/// publishes the run's roster ([`publish_roster`]) and waits for every node's second
/// acknowledgement of slot 0, which says it holds the roster. Returns each node's progress
/// so far. [`NotReady`] names what was missing at the deadline; [`Refused`] the foreign
/// writers (unless the launch allows them) or a node reported by two participants.
async fn wait_until_ready(
    ctx: &mut NodeCtx<'_>,
    acks: &mut In<SlotAck>,
    ticks: &Out<SlotTick>,
    roster: &Out<RunMembers>,
) -> Result<BTreeMap<String, u64>> {
    let suite = ctx.suite;
    let started = Instant::now();
    let deadline = started + suite.ready_timeout;
    ctx.ready_by(&[&*acks, ticks, roster], Some(deadline)).await?;
    let own = ctx.participant();
    let nodes: Vec<String> = suite.roles().iter().skip(1).map(|&r| suite.node_name(r)).collect();
    let mut progress: BTreeMap<String, u64> = BTreeMap::new();
    // Acknowledgements of the run per node (two once it holds the roster), and each node's
    // participant.
    let mut reports: BTreeMap<String, usize> = BTreeMap::new();
    let mut participants: BTreeMap<String, String> = BTreeMap::new();
    let mut roster_sent = false;
    loop {
        let wanted = if roster_sent { 2 } else { 1 };
        let short: Vec<&String> = nodes.iter().filter(|n| reports.get(*n).copied().unwrap_or(0) < wanted).collect();
        if short.is_empty() && roster_sent {
            return Ok(progress);
        }
        if short.is_empty() {
            publish_roster(ctx, roster, &own, &nodes, &participants)?;
            roster_sent = true;
            continue;
        }
        if stop_requested() {
            return Err(Stopped.into());
        }
        if Instant::now() >= deadline {
            let what = if roster_sent { " (the run's roster)" } else { "" };
            let missing = short.iter().map(|n| format!("{n}{what}")).collect();
            return Err(NotReady { after: started.elapsed(), missing }.into());
        }
        let Some((a, writer)) = acks.next_from(Duration::from_millis(100)).await? else { continue };
        // Handed over in the process: the clock's own participant. A Zenoh writer whose
        // session is not known is not counted (the acknowledgements' reader, ready, knows
        // every writer of the run).
        let participant = writer.map_or_else(|| Some(own.clone()), |w| ctx.members.participant_of(w));
        if a.run_id == suite.run_id && nodes.contains(&a.node) {
            if let Some(p) = participant {
                match participants.get(&a.node) {
                    Some(q) if *q != p => return Err(Refused::twin_node(&suite.run_id, &a.node, q, &p).into()),
                    _ => participants.insert(a.node.clone(), p),
                };
                *reports.entry(a.node.clone()).or_insert(0) += 1;
                let p = progress.entry(a.node).or_insert(0);
                *p = (*p).max(a.completed);
            }
        }
    }
}

/// Admits from now on only the run's participants (the clock's `own` and each node's) and
/// publishes them on `/tdma/run`; then checks the run's topics for writers of other
/// participants ([`foreign_writers`]): [`Refused`] unless the launch allows them, then each
/// is logged at WARN.
fn publish_roster(
    ctx: &NodeCtx<'_>,
    roster: &Out<RunMembers>,
    own: &str,
    nodes: &[String],
    participants: &BTreeMap<String, String>,
) -> Result<()> {
    let suite = ctx.suite;
    let members: Vec<String> =
        std::iter::once(own.to_string()).chain(nodes.iter().map(|n| participants[n].clone())).collect();
    ctx.members.set(members.iter().cloned());
    roster.send(RunMembers {
        header: wncs_msgs::slot_header(0, suite.t_slot(), "clock"),
        run_id: suite.run_id.clone(),
        nodes: std::iter::once(ctx.name.clone()).chain(nodes.iter().cloned()).collect(),
        participants: members,
    })?;
    let foreign = foreign_writers(ctx);
    if !foreign.is_empty() && !suite.allow_foreign_writers {
        return Err(Refused::foreign_writers(&suite.run_id, &foreign).into());
    }
    for (topic, writer) in &foreign {
        ctx.warn(&format!("{topic} has writer {writer}, not of run `{}`: its samples are dropped", suite.run_id));
    }
    Ok(())
}

/// The writers `(topic, writer)` on the run's topics ([`crate::suite::Suite::run_topics`])
/// that discovery knows and whose participant is not of the run.
fn foreign_writers(ctx: &NodeCtx<'_>) -> Vec<(String, String)> {
    let members = &ctx.members;
    ctx.context
        .writers_on(&ctx.suite.run_topics())
        .into_iter()
        .filter(|(_, w)| !members.includes(*w))
        .map(|(topic, w)| (topic, members.writer_name(w)))
        .collect()
}

/// The start delay, stoppable: a stop request (SIGINT/SIGTERM) ends it within 100 ms.
async fn keep_start_delay(delay: Duration) -> Result<()> {
    let delay_end = Instant::now() + delay;
    while Instant::now() < delay_end {
        if stop_requested() {
            return Err(Stopped.into());
        }
        smol::Timer::after(delay_end.saturating_duration_since(Instant::now()).min(Duration::from_millis(100))).await;
    }
    Ok(())
}

/// Lockstep: the suite runs ahead of its slowest node by a window of two periods, each
/// acknowledgement that moves the slowest node on republishing the tick with the new
/// horizon, until every node has acknowledged the last slot; progress is logged every
/// 2 s, and a slowest node that has not moved for 5 s is named.
async fn run_lockstep(
    ctx: &NodeCtx<'_>,
    acks: &mut In<SlotAck>,
    progress: &mut BTreeMap<String, u64>,
    ticks: &Ticks,
    t0: Instant,
) -> Result<()> {
    let suite = ctx.suite;
    let (end, t_slot) = (ticks.end, ticks.t_slot);
    let window = 2 * suite.slots_per_period();
    let mut sent = None;
    let mut last_move = Instant::now();
    let mut last_report = Instant::now();
    loop {
        let slowest = progress.values().copied().min().unwrap_or(0);
        if sent != Some(slowest) {
            ticks.send(slowest, slowest.saturating_add(window).min(end))?;
            sent = Some(slowest);
            last_move = Instant::now();
        }
        if last_report.elapsed() >= Duration::from_secs(2) {
            let spp = suite.slots_per_period();
            let rate = slowest as f64 * t_slot / t0.elapsed().as_secs_f64();
            ctx.info(&format!(
                "period {}/{} ({:.0} %), {rate:.1}x real time",
                slowest / spp,
                end / spp,
                100.0 * slowest as f64 / end as f64
            ));
            last_report = Instant::now();
        }
        if slowest >= end {
            break;
        }
        if stop_requested() {
            return Err(Stopped.into());
        }
        if let Some(a) = acks.next(Duration::from_millis(100)).await? {
            if let Some(p) = progress.get_mut(&a.node) {
                *p = (*p).max(a.completed);
            }
        }
        if last_move.elapsed() > Duration::from_secs(5) {
            let behind: Vec<String> = progress.iter().filter(|(_, &p)| p == slowest).map(|(n, _)| n.clone()).collect();
            ctx.warn(&format!("no progress for 5 s at slot {slowest}: waiting for {}", behind.join(", ")));
            last_move = Instant::now();
        }
    }
    Ok(())
}

/// Realtime: a beacon at the start of every period on the wall clock from `t0`, the end
/// when the last period is over; the beacons' lateness goes into `report`.
fn run_realtime(
    suite: &crate::suite::Suite,
    acks: &mut In<SlotAck>,
    ticks: &Ticks,
    t0: Instant,
    report: &mut ClockReport,
) -> Result<()> {
    let (end, t_slot) = (ticks.end, ticks.t_slot);
    // Lateness histogram in 1 us bins up to 1 s (the last bin holds the rest):
    // bounded memory for realtime runs of any length.
    let mut late = vec![0u64; 1_000_001];
    let mut worst = 0.0f64;
    let spp = suite.slots_per_period();
    for slot in (0..end).step_by(spp as usize) {
        if stop_requested() {
            request_stop();
            break;
        }
        let due = t0 + Duration::from_secs_f64(slot as f64 * t_slot);
        if sleep_until(due) {
            break;
        }
        ticks.send(slot, (slot + spp).min(end))?;
        let lateness = Instant::now().saturating_duration_since(due).as_secs_f64();
        if lateness > t_slot {
            report.deadline_misses += 1;
        }
        late[((lateness * 1e6) as usize).min(1_000_000)] += 1;
        worst = worst.max(lateness * 1e6);
        acks.drain()?;
    }
    // The end is said when the last period is over, not at its beacon.
    sleep_until(t0 + Duration::from_secs_f64(end as f64 * t_slot));
    ticks.send(end, end)?;
    let total: u64 = late.iter().sum();
    let q = |p: f64| {
        let want = (total as f64 * p).ceil().max(1.0) as u64;
        let mut seen = 0;
        late.iter()
            .position(|&n| {
                seen += n;
                seen >= want
            })
            .unwrap_or(0) as f64
    };
    report.jitter_us = Some([q(0.5), q(0.99), worst]);
    Ok(())
}

/// Gives the last tick time to reach every reader before the participant goes. Realtime
/// ticks are BestEffort (qos.rs): the end is said 30 times over those 300 ms, so that a
/// node behind a lossy link does not wait for ever for the slot a lost tick would have
/// allowed.
async fn say_the_end(mode: Mode, ticks: &Ticks) -> Result<()> {
    let end = ticks.end;
    match mode {
        Mode::Lockstep => {
            smol::Timer::after(Duration::from_millis(300)).await;
        }
        Mode::Realtime => {
            for _ in 0..30 {
                smol::Timer::after(Duration::from_millis(10)).await;
                ticks.send(end, end)?;
            }
        }
    }
    Ok(())
}

/// Sleeps until `due` in steps of at most 100 ms (a period can be long), so that a stop
/// request (SIGINT/SIGTERM) acts within 100 ms; returns whether one came.
fn sleep_until(due: Instant) -> bool {
    while let Some(wait) = due.checked_duration_since(Instant::now()) {
        if stop_requested() {
            request_stop();
            return true;
        }
        std::thread::sleep(wait.min(Duration::from_millis(100)));
    }
    false
}
