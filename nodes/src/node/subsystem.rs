//! A sub-system of a `coupled_lti` plant (3.6), named as the plant file names it: its
//! exact per-slot dynamics ([`wncs::sim::lti::LtiSubsystem`]), its faults, process
//! disturbance and sensor noise ([`wncs::sim::lti::Signals`]).
//!
//! At each of its sampling slots it publishes its sensors' reading on `/<name>/output` and
//! its state on `/<name>/coupling` (what its neighbours hold until its next sample); every
//! slot it takes the states its neighbours sampled at that slot and steps. Its inputs come
//! on `/<name>/input` (from the coordinator or its control station), in force from the
//! start of the period after they were computed; a command of the wrong length or not
//! finite is ignored (and said so), the last one staying in force.

use crate::runtime::{Endpoint, In, NodeCtx, Out};
use anyhow::Result;
use nalgebra::DVector;
use wncs::sim::lti::{LtiSubsystem, Signals};
use wncs_msgs::msg::{Command, Measurement};

/// A measurement of sub-system `i` at `slot` with `values`.
fn measurement(ctx: &NodeCtx<'_>, slot: u64, i: usize, values: &DVector<f64>) -> Measurement {
    Measurement {
        header: wncs_msgs::slot_header(slot, ctx.suite.t_slot(), &ctx.name),
        slot,
        subsystem: i as u32,
        values: values.iter().copied().collect(),
        valid: vec![true; values.len()],
    }
}

/// The `n` values of `m` if it has exactly that many, all valid and finite.
fn vector(m: &Measurement, n: usize) -> Option<DVector<f64>> {
    let ok = m.values.len() == n && m.values.iter().zip(&m.valid).all(|(v, ok)| *ok && v.is_finite());
    ok.then(|| DVector::from_column_slice(&m.values))
}

/// Runs sub-system `i`.
pub async fn run(ctx: &mut NodeCtx<'_>, i: usize) -> Result<()> {
    let suite = ctx.suite;
    let s = &suite.scenario;
    let sched = &s.model.schedule;
    let plant = &s.model.plant;
    let cycle = sched.subsystems[i].slots as u64;
    let mut physics = LtiSubsystem::new(plant, i, sched.t_slot, cycle, s.initial_states[i].clone());
    let mut signals = Signals::new(plant, i, sched.t_slot, &s.noise, &s.faults);
    let output: Out<Measurement> = ctx.publish(&suite.output_topic(i))?;
    let coupling: Out<Measurement> = ctx.publish(&suite.coupling_topic(i))?;
    let mut neighbours: Vec<(usize, In<Measurement>)> = Vec::new();
    for j in suite.neighbours(i) {
        neighbours.push((j, ctx.subscribe(&suite.coupling_topic(j))?));
    }
    let actuator = suite.actuator_of(i);
    let mut input: Option<In<Command>> = actuator.as_ref().map(|a| ctx.subscribe(&a.topic)).transpose()?;
    let mut endpoints: Vec<&dyn Endpoint> = vec![&output, &coupling];
    endpoints.extend(neighbours.iter().map(|(_, e)| e as &dyn Endpoint));
    if let Some(e) = &input {
        endpoints.push(e);
    }
    ctx.ready(&endpoints).await?;
    let spp = suite.slots_per_period();
    let p = s.plant();
    // What the sub-system holds until messages arrive: every state at the start, the
    // initial command.
    let mut held: Vec<DVector<f64>> = s.initial_states.clone();
    let mut u = DVector::from_column_slice(&s.initial_command[p.inputs_of(i)]);
    let samples_at = |j: usize, within: u64| within.is_multiple_of(sched.subsystems[j].slots as u64);
    let mut slot = 0;
    while ctx.begin(slot).await? {
        let (k, within) = (slot / spp, slot % spp);
        let deadline = ctx.deadline();
        if let (Some(input), 0, true) = (input.as_mut(), within, k > 0) {
            if let Some(v) = super::command_values(ctx, input, slot, u.len()).await? {
                u = DVector::from_vec(v);
            }
        }
        let f = signals.fault(k);
        if physics.samples_at(within) {
            output.send(measurement(ctx, slot, i, &signals.measure(physics.output(&f))))?;
            coupling.send(measurement(ctx, slot, i, &physics.x))?;
        }
        for (j, state) in &mut neighbours {
            if samples_at(*j, within) {
                if let Some(x) = state.at(slot, deadline).await?.as_ref().and_then(|m| vector(m, held[*j].len())) {
                    held[*j] = x;
                }
            }
        }
        let d = signals.disturbance();
        physics.step(&u, &d, &f, &held);
        ctx.done(slot)?;
        slot += 1;
    }
    ctx.finish().await
}
