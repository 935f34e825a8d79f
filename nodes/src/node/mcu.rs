//! `mcu`: the main control unit of the centralized architecture
//! ([`wncs::sim::mcu::Mcu`]): one estimator step per arithmetic unit on the coordinator's
//! `y_s(k, j)`, published on `/fe/mcu/estimate`, and at unit 0 the PI's command for the
//! next period on `/mcu/command`. A packet that misses its deadline is an empty output
//! for that step (every row lost, reading 6).

use crate::runtime::{In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::Result;
use wncs::sim::mcu::Mcu;
use wncs::sim::scenario::Estimator;
use wncs_msgs::msg::{Command, FaultEstimate, Measurement};

/// Runs the MCU.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let channels = s.model.plant.fault_channels();
    let Estimator::Krein(e) = &s.estimator else {
        anyhow::bail!("the mcu runs a centralized estimator; scenario `{}` runs the decentralized observer", s.name);
    };
    let estimator = e.kind.name().to_string();
    let mut mcu = Mcu::new(s, e);
    let mut input: In<Measurement> = ctx.subscribe(topic::MEASUREMENTS)?;
    let estimate: Out<FaultEstimate> = ctx.publish(topic::ESTIMATE)?;
    let command: Out<Command> = ctx.publish(topic::COMMAND)?;
    ctx.ready(&[&input, &estimate, &command]).await?;
    let spp = suite.slots_per_period();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let within = (slot % spp) as usize;
        if let Some(u) = sched.unit_starting_at(within) {
            let rows = s.model.scheduler.delivered[u.j].len();
            // Sensor -> coordinator -> here: two hops within the unit.
            let ys: Vec<Option<f64>> = match input.at(slot, ctx.deadline_slots(2)).await? {
                Some(m) if m.values.len() == rows => m
                    .values
                    .iter()
                    .zip(&m.valid)
                    .map(|(v, ok)| (*ok && v.is_finite()).then_some(*v))
                    .chain(std::iter::repeat(None))
                    .take(rows)
                    .collect(),
                Some(m) => {
                    ctx.log(&format!(
                        "{}: {} values at slot {slot}, expected {rows}: dropped",
                        topic::MEASUREMENTS,
                        m.values.len()
                    ));
                    vec![None; rows]
                }
                None => vec![None; rows],
            };
            let step = mcu.unit(u.j, &ys);
            let header = wncs_msgs::slot_header(slot, suite.t_slot(), "mcu");
            estimate.send(FaultEstimate {
                header: header.clone(),
                slot,
                source: "mcu".into(),
                estimator: estimator.clone(),
                channels: channels.clone(),
                estimate: step.f_hat,
                fresh: step.fresh,
                gamma: step.gamma_used,
                conditions_ok: step.violations.is_empty(),
            })?;
            if let Some(c) = step.command {
                command.send(Command {
                    header,
                    slot,
                    apply_from_slot: slot - within as u64 + spp,
                    subsystem: 0,
                    values: c.to_vec(),
                })?;
            }
        }
        ctx.done(slot)?;
        slot += 1;
    }
    ctx.finish().await
}
