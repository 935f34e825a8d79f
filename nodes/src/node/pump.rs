//! `pump{p}`: the actuator ([`wncs::sim::pump::Pump`]). At the start of every period it
//! takes the command in force from then on (holding the last one if none came) and
//! publishes the flow it delivers over the period.
//!
//! The command comes on `/pump{p}/command` in both suites: relayed by the coordinator
//! from the MCU's (centralized) or sent by the control station of the tank the pump feeds
//! (decentralized).

use crate::node::tank::measurement;
use crate::runtime::{In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::Result;
use wncs::sim::pump::Pump;
use wncs_msgs::msg::{Command, Measurement};

/// Runs pump `i`.
pub async fn run(ctx: &mut NodeCtx<'_>, i: usize) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let Some(tanks) = s.tanks() else {
        anyhow::bail!("{}: a pump node runs a tank plant; scenario `{}` has a `coupled_lti` plant", ctx.name, s.name);
    };
    let tank = tanks.network.pumps[i].tank;
    let mut pump = Pump::new(tank, s.initial_command[i], &s.faults);
    let mut command: In<Command> = ctx.subscribe(&topic::pump_command(i))?;
    let flow: Out<Measurement> = ctx.publish(&topic::flow(i))?;
    ctx.ready(&[&command, &flow]).await?;
    let spp = suite.slots_per_period();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        if slot % spp == 0 {
            let k = slot / spp;
            if k > 0 {
                if let Some(c) = command.at(slot, ctx.deadline()).await? {
                    match c.values.first() {
                        Some(v) if v.is_finite() => pump.command = *v,
                        _ => ctx
                            .warn(&format!("ignoring a command without a finite value on {}", topic::pump_command(i))),
                    }
                }
            }
            flow.send(measurement(ctx, slot, tank, pump.flow(k)))?;
        }
        ctx.done(slot)?;
        slot += 1;
    }
    ctx.finish().await
}
