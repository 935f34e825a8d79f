//! `mcu`: the main control unit of the centralized architecture
//! ([`wncs::sim::mcu::Mcu`]): one estimator step per arithmetic unit on the coordinator's
//! `y_s(k, j)`, published on `/fe/mcu/estimate`, and at unit 0 the PI's command for the
//! next period on `/mcu/command`. A packet that misses its deadline is an empty output
//! for that step (every row lost, reading 6).
//!
//! [`McuUnit`] is the node's message-level step without DDS: the node runs it on what
//! arrives, `wncs bag replay-estimate` on what a bag recorded.

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::Result;
use wncs::sim::mcu::Mcu;
use wncs::sim::scenario::{Estimator, Scenario};
use wncs_msgs::msg::{Command, FaultEstimate, Measurement};

/// The MCU at the level of messages: coordinator message in, estimate and command out.
#[derive(Debug, Clone)]
pub struct McuUnit {
    mcu: Mcu,
    estimator: String,
    channels: Vec<String>,
    rows: Vec<usize>,
    spp: u64,
    t_slot: f64,
}

impl McuUnit {
    /// The MCU of scenario `s`.
    ///
    /// # Errors
    /// If the scenario runs the decentralized observer.
    pub fn new(s: &Scenario) -> Result<Self> {
        let Estimator::Krein(e) = &s.estimator else {
            anyhow::bail!(
                "the mcu runs a centralized estimator; scenario `{}` runs the decentralized observer",
                s.name
            );
        };
        Ok(McuUnit {
            mcu: Mcu::new(s.plant(), e),
            estimator: e.kind.name().to_string(),
            channels: s.model.plant.fault_channels(),
            rows: s.model.scheduler.delivered.iter().map(Vec::len).collect(),
            spp: s.model.schedule.slots_per_period() as u64,
            t_slot: s.model.schedule.t_slot,
        })
    }

    /// Unit `j`, starting at `slot`, on the coordinator's message `m` (`None`: missed;
    /// a message of the wrong length is dropped and said so in `log`): the estimate and,
    /// at unit 0, the command for the next period.
    pub fn unit(
        &mut self,
        slot: u64,
        j: usize,
        m: Option<&Measurement>,
        log: impl FnOnce(&str),
    ) -> (FaultEstimate, Option<Command>) {
        let rows = self.rows[j];
        let ys: Vec<Option<f64>> = match m {
            Some(m) if m.values.len() == rows => m
                .values
                .iter()
                .zip(&m.valid)
                .map(|(v, ok)| (*ok && v.is_finite()).then_some(*v))
                .chain(std::iter::repeat(None))
                .take(rows)
                .collect(),
            Some(m) => {
                log(&format!(
                    "{}: {} values at slot {slot}, expected {rows}: dropped",
                    topic::MEASUREMENTS,
                    m.values.len()
                ));
                vec![None; rows]
            }
            None => vec![None; rows],
        };
        let step = self.mcu.unit(slot / self.spp, j, &ys);
        let header = wncs_msgs::slot_header(slot, self.t_slot, "mcu");
        let command = step.command.map(|c| Command {
            header: header.clone(),
            slot,
            apply_from_slot: slot - slot % self.spp + self.spp,
            subsystem: 0,
            values: c.to_vec(),
        });
        let estimate = FaultEstimate {
            header,
            slot,
            source: "mcu".into(),
            estimator: self.estimator.clone(),
            channels: self.channels.clone(),
            estimate: step.f_hat,
            fresh: step.fresh,
            gamma: step.gamma_used,
            conditions_ok: step.violations.is_empty(),
        };
        (estimate, command)
    }
}

/// Runs the MCU.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let sched = &suite.scenario.model.schedule;
    let mut mcu = McuUnit::new(&suite.scenario)?;
    let mut input: In<Measurement> = ctx.subscribe(topic::MEASUREMENTS)?;
    let estimate: Out<FaultEstimate> = ctx.publish(topic::ESTIMATE)?;
    let command: Out<Command> = ctx.publish(topic::COMMAND)?;
    let mut measured: Option<In<Command>> =
        suite.measured_inputs().then(|| ctx.subscribe(topic::MEASURED_INPUTS)).transpose()?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&input, &estimate, &command];
    endpoints.extend(measured.iter().map(|e| e as &dyn Endpoint));
    ctx.ready(&endpoints).await?;
    let spp = suite.slots_per_period();
    let inputs = suite.scenario.initial_command.len();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        if let (Some(m), 0) = (measured.as_mut(), slot % spp) {
            if let Some(u) = super::command_values(ctx, m, slot, inputs).await? {
                mcu.mcu.set_inputs(&u);
            }
        }
        if let Some(u) = sched.unit_starting_at((slot % spp) as usize) {
            // Sensor -> coordinator -> here, by the end of the unit's command slot.
            let m = input.at(slot, ctx.step_deadline(u)).await?;
            let (e, c) = mcu.unit(slot, u.j, m.as_ref(), |msg| ctx.warn(msg));
            estimate.send(e)?;
            if let Some(c) = c {
                command.send(c)?;
            }
        }
        ctx.done(slot)?;
        slot += 1;
    }
    if let Some(n) = mcu.mcu.relinearisations() {
        ctx.info(&format!("re-linearised the estimator's model {n} times"));
    }
    ctx.finish().await
}
