//! The slot discipline of a node (DESIGN.md section 3): [`NodeCtx::begin`] waits until the
//! clock allows a slot, [`NodeCtx::done`] acknowledges it, and the deadlines of the slot
//! watchdog ([`NodeCtx::deadline_end_of`] and the others) say until when an input of the
//! current slot is waited for in `realtime`.

use super::ctx::NodeCtx;
use super::stop::{stop_requested, Stopped, POLL};
use crate::Mode;
use anyhow::{anyhow, Result};
use smol::Timer;
use std::time::{Duration, Instant};
use wncs::schedule::ArithmeticUnit;
use wncs_msgs::msg::{SlotAck, SlotTick};

impl NodeCtx<'_> {
    /// Reports progress: every slot below `completed` is done.
    pub fn ack(&self, completed: u64) -> Result<()> {
        match &self.acks {
            Some(a) => a.send(SlotAck {
                header: wncs_msgs::slot_header(completed, self.suite.t_slot(), &self.name),
                node: self.name.clone(),
                run_id: self.suite.run_id.clone(),
                completed,
            }),
            None => Ok(()),
        }
    }

    /// Waits until the clock allows slot `s`. Returns `false` when the run is over.
    pub async fn begin(&mut self, s: u64) -> Result<bool> {
        self.report_foreign_writers();
        if s >= self.suite.end_slot {
            return Ok(false);
        }
        let realtime = self.suite.mode == Mode::Realtime;
        loop {
            if realtime {
                // At each slot's start the beacons that came meanwhile (read within a slot
                // of their arrival, so the earliest estimate of slot 0 improves).
                self.drain_ticks()?;
            }
            if let (true, Some(slot0)) = (realtime, self.slot0_at) {
                // Between beacons every node keeps the slots on its own clock.
                let start = slot0 + Duration::from_secs_f64(s as f64 * self.suite.t_slot());
                while Instant::now() < start {
                    if stop_requested() {
                        return Err(Stopped.into());
                    }
                    Timer::at(start.min(Instant::now() + POLL)).await;
                }
                self.current = s;
                return Ok(true);
            }
            if !realtime && self.horizon > s {
                self.current = s;
                return Ok(true);
            }
            if stop_requested() {
                return Err(Stopped.into());
            }
            let ticks = self.ticks.as_mut().ok_or_else(|| anyhow!("the clock does not wait for ticks"))?;
            let first = ticks.next(POLL).await?;
            let mut queued = first.into_iter().collect::<Vec<_>>();
            queued.extend(ticks.drain()?);
            for t in queued {
                self.tick(&t);
            }
        }
    }

    /// Takes in a tick of this run's clock (a tick of another run, with another end, is
    /// ignored). Realtime: the wall-clock time of slot 0 follows from the beacons, each
    /// giving the time it is read minus its slot's offset; a beacon can only be read late,
    /// so the earliest of them is kept (a node whose first beacon was delayed catches up
    /// at a later one, read within a slot of its arrival by [`NodeCtx::begin`]). A node
    /// that falls behind has deadlines of the slots it works on, not of the tick it
    /// happened to read last.
    fn tick(&mut self, t: &SlotTick) {
        if t.end_slot != self.suite.end_slot || t.slot > self.suite.end_slot {
            return;
        }
        self.horizon = self.horizon.max(t.horizon.min(self.suite.end_slot));
        self.clock_progress = self.clock_progress.max(t.slot);
        if t.slot < self.suite.end_slot {
            let since = Duration::from_secs_f64(t.slot as f64 * self.suite.t_slot());
            if let Some(at) = Instant::now().checked_sub(since) {
                self.slot0_at = Some(self.slot0_at.map_or(at, |s| s.min(at)));
            }
        }
    }

    /// The deadline of an input of the current slot: none in lockstep, the end of the
    /// slot in realtime.
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline_slots(1)
    }

    /// The deadline `n` slots after the start of the current slot (realtime; none in
    /// lockstep), for inputs that come down a chain of nodes within the unit.
    pub fn deadline_slots(&self, n: u32) -> Option<Instant> {
        let start = self.slot0_at? + Duration::from_secs_f64(self.current as f64 * self.suite.t_slot());
        (self.suite.mode == Mode::Realtime).then(|| start + Duration::from_secs_f64(n as f64 * self.suite.t_slot()))
    }

    /// The deadline of a transmission the schedule puts in slot `within` of the current
    /// slot's period: the end of that slot in realtime, none in lockstep. With
    /// [`wncs::schedule::ArithmeticUnit::delivery_slot`] a sample is due at the end of its
    /// own TDMA slot (tank 3's level in unit 0 of Fig. 3.8 at 3 ms, not at 1 ms).
    pub fn deadline_end_of(&self, within: usize) -> Option<Instant> {
        let period_start = self.current - self.current % self.suite.slots_per_period();
        let end = period_start + within as u64 + 1;
        let t = Duration::from_secs_f64(end as f64 * self.suite.t_slot());
        (self.suite.mode == Mode::Realtime).then_some(self.slot0_at? + t)
    }

    /// The deadline of sub-system `i`'s sample of unit `u` (realtime; none in lockstep): the
    /// end of its TDMA slot ([`wncs::schedule::ArithmeticUnit::delivery_slot`]), or of the
    /// current slot if the schedule gives it none.
    pub fn sample_deadline(&self, u: &ArithmeticUnit, i: usize) -> Option<Instant> {
        u.delivery_slot(i).map_or(self.deadline(), |t| self.deadline_end_of(t))
    }

    /// The deadline of what an estimator's step on unit `u` reads (realtime; none in
    /// lockstep): the end of the unit's command slot, by which the step is due, or two slots
    /// after the unit's start if it has none.
    pub fn step_deadline(&self, u: &ArithmeticUnit) -> Option<Instant> {
        u.command_slot().map_or(self.deadline_slots(2), |t| self.deadline_end_of(t))
    }

    /// Marks slot `s` done; acknowledges at the end of every period and of the run.
    pub fn done(&self, s: u64) -> Result<()> {
        let completed = s + 1;
        if completed.is_multiple_of(self.suite.slots_per_period()) || completed == self.suite.end_slot {
            self.ack(completed)?;
        }
        Ok(())
    }

    /// Without waiting: whether the clock has reported the end of the run (for nodes that
    /// forward as messages arrive instead of following the slots).
    pub fn run_over(&mut self) -> Result<bool> {
        if stop_requested() {
            return Err(Stopped.into());
        }
        self.drain_ticks()?;
        Ok(self.clock_progress >= self.suite.end_slot)
    }

    /// Takes in every tick that has already arrived, without waiting.
    fn drain_ticks(&mut self) -> Result<()> {
        if let Some(ticks) = self.ticks.as_mut() {
            for t in ticks.drain()? {
                self.tick(&t);
            }
        }
        Ok(())
    }

    /// After the last slot: waits (up to 10 s) until the clock reports that every node
    /// has finished, so that this node's last messages are delivered before it leaves.
    pub async fn finish(&mut self) -> Result<()> {
        let end = self.suite.end_slot;
        let started = Instant::now();
        while self.clock_progress < end && started.elapsed() < Duration::from_secs(10) && !stop_requested() {
            let Some(ticks) = self.ticks.as_mut() else { break };
            if let Some(t) = ticks.next(POLL).await? {
                self.tick(&t);
            }
        }
        Ok(())
    }
}
