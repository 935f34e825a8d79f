//! `tank{i}`: the tank's Torricelli physics and its level sensor
//! ([`wncs::sim::tank::Tank`]). Every slot it sends its level to its neighbours and steps
//! with theirs; at its sampling slots it publishes the sensor's reading.

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use crate::suite::topic;
use anyhow::Result;
use wncs::sim::scenario::Physics;
use wncs::sim::tank::Tank;
use wncs_msgs::msg::Measurement;

/// The first value of a measurement, if it has one that is valid and finite.
pub(crate) fn value(m: &Measurement) -> Option<f64> {
    let v = *m.values.first()?;
    (m.valid.first().copied().unwrap_or(true) && v.is_finite()).then_some(v)
}

/// A one-value measurement of sub-system `i` at `slot`.
pub(crate) fn measurement(ctx: &NodeCtx<'_>, slot: u64, i: usize, v: f64) -> Measurement {
    Measurement {
        header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), &ctx.name),
        slot,
        subsystem: i as u32,
        values: vec![v],
        valid: vec![true],
    }
}

/// Runs tank `i`.
pub async fn run(ctx: &mut NodeCtx<'_>, i: usize) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let Physics::Tanks { tanks, kind, .. } = &s.physics else {
        anyhow::bail!("{}: a tank node runs a tank plant; scenario `{}` has a `coupled_lti` plant", ctx.name, s.name);
    };
    let mut tank = Tank::of_plant(i, (tanks, s.plant()), *kind, &s.noise, &s.faults);
    let level: Out<Measurement> = ctx.publish(&topic::level(i))?;
    let coupling: Out<Measurement> = ctx.publish(&topic::coupling(i))?;
    let mut neighbours: Vec<(usize, In<Measurement>)> = Vec::new();
    for n in tanks.network.neighbours(i) {
        neighbours.push((n, ctx.subscribe(&topic::coupling(n))?));
    }
    let pump = tanks.network.pump_of(i);
    let mut flow: Option<In<Measurement>> = pump.map(|p| ctx.subscribe(&topic::flow(p))).transpose()?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&level, &coupling];
    endpoints.extend(neighbours.iter().map(|(_, e)| e as &dyn Endpoint));
    if let Some(f) = &flow {
        endpoints.push(f);
    }
    ctx.ready(&endpoints).await?;
    let spp = suite.slots_per_period();
    let sampling: Vec<bool> = (0..spp as usize)
        .map(|slot| sched.unit_starting_at(slot).is_some_and(|u| u.subsystems_updated.contains(&i)))
        .collect();
    // What the tank holds until the first messages arrive (realtime only): the initial
    // levels and the holding flow.
    let mut held = s.initial_levels();
    let mut inflow = pump.map_or(0.0, |p| s.initial_command[p]);
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let k = slot / spp;
        if sampling[(slot % spp) as usize] {
            level.send(measurement(ctx, slot, i, tank.sample(k)))?;
        }
        coupling.send(measurement(ctx, slot, i, tank.level))?;
        let deadline = ctx.deadline();
        if let (Some(f), 0) = (flow.as_mut(), slot % spp) {
            if let Some(v) = f.at(slot, deadline).await?.as_ref().and_then(value) {
                inflow = v;
            }
        }
        for (n, input) in &mut neighbours {
            if let Some(v) = input.at(slot, deadline).await?.as_ref().and_then(value) {
                held[*n] = v;
            }
        }
        tank.step(sched.t_slot, &mut held, inflow);
        ctx.done(slot)?;
        slot += 1;
    }
    ctx.finish().await
}
