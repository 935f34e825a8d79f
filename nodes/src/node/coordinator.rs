//! `coordinator1`: the network between the sensors and the MCU. At each arithmetic unit
//! it collects the samples of `I_ς_j`, delivers `y_s(k, j)` as the scheduler model (3.23)
//! says, with the scenario's random loss ([`wncs::sim::network::Network`]), and relays the
//! MCU's command to the actuators (each pump, or each sub-system with inputs).
//!
//! A sample that misses its deadline (realtime) goes into the network as not-a-number
//! and so comes out as a lost row, whenever the schedule delivers it.

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use crate::Mode;
use anyhow::Result;
use wncs::sim::network::Network;
use wncs_msgs::msg::{Command, Measurement};

/// Runs the coordinator.
pub async fn run(ctx: &mut NodeCtx<'_>) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let mut network = Network::to_mcu(&s.model, &s.random_loss);
    let mut levels: Vec<In<Measurement>> = Vec::new();
    for i in 0..s.model.plant.len() {
        levels.push(ctx.subscribe(&suite.output_topic(i))?);
    }
    let mut command: In<Command> = ctx.subscribe(topic::COMMAND)?;
    let out: Out<Measurement> = ctx.publish(topic::MEASUREMENTS)?;
    let actuators = suite.actuators();
    let pumps: Vec<Out<Command>> = actuators.iter().map(|a| ctx.publish(&a.topic)).collect::<Result<_>>()?;
    let rows: Vec<usize> = s.model.plant.subsystems().iter().map(|x| x.m()).collect();
    let mut endpoints: Vec<&dyn Endpoint> = levels.iter().map(|e| e as &dyn Endpoint).collect();
    endpoints.extend([&command as &dyn Endpoint, &out]);
    endpoints.extend(pumps.iter().map(|e| e as &dyn Endpoint));
    ctx.ready(&endpoints).await?;
    let spp = suite.slots_per_period();
    let mut relay = Vec::new();
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let within = (slot % spp) as usize;
        if let Some(u) = sched.unit_starting_at(within) {
            let mut y = Vec::with_capacity(u.subsystems_updated.len());
            for &i in &u.subsystems_updated {
                let m = levels[i].at(slot, ctx.sample_deadline(u, i)).await?;
                y.extend(crate::node::readings(m.as_ref(), rows[i]).into_iter().map(|v| v.unwrap_or(f64::NAN)));
            }
            let ys = network.deliver(u.j, y);
            out.send(Measurement {
                header: wncs_msgs::slot_header(slot, suite.t_slot(), "coordinator1"),
                slot,
                subsystem: 0,
                values: ys.iter().map(|v| v.filter(|v| v.is_finite()).unwrap_or(0.0)).collect(),
                valid: ys.iter().map(|v| v.is_some_and(f64::is_finite)).collect(),
            })?;
            if u.j == 0 && suite.mode == Mode::Lockstep {
                // The MCU answers unit 0 with the command for the next period.
                relay.extend(command.at(slot - within as u64 + spp, None).await?);
            }
        }
        if suite.mode == Mode::Realtime {
            command.poll()?;
            relay.extend(command.take_through(u64::MAX));
        }
        for c in relay.drain(..) {
            for (a, pump) in actuators.iter().zip(&pumps) {
                if let Some(v) = c.values.get(a.inputs.clone()) {
                    pump.send(Command { subsystem: a.inputs.start as u32, values: v.to_vec(), ..c.clone() })?;
                }
            }
        }
        ctx.done(slot)?;
        slot += 1;
    }
    let missed: Vec<String> =
        levels.iter().filter(|l| l.misses > 0).map(|l| format!("{} {}", l.topic(), l.misses)).collect();
    if !missed.is_empty() {
        ctx.warn(&format!("samples that missed their slot's deadline: {}", missed.join(", ")));
    }
    ctx.finish().await
}
