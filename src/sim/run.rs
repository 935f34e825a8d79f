//! The closed loop, slot by slot: the co-simulation of the components the node suite
//! runs ([`Tank`], [`Pump`], the coordinator's [`Network`], the [`Mcu`]), wired as the
//! nodes are over DDS.
//!
//! In every period `k`, at the first slot of each arithmetic unit `j` the sensors of
//! `I_ς_j` sample their tanks (with noise and sensor faults), the network delivers
//! `y_s(k, j)`, the MCU's estimator runs one step, and at unit 0 the PI computes the
//! command the pumps apply from the next period. Every slot the pumps deliver their
//! (possibly faulty) flow and each tank steps with its neighbours' levels of the start of
//! the slot.

use super::mcu::Mcu;
use super::network::{Network, NetworkStats};
use super::pump::Pump;
use super::scenario::Scenario;
use super::tank::{levels, Tank};
use crate::estimate::krein::Violation;

/// What a run records, one entry per estimator step.
#[derive(Debug, Clone, Default)]
pub struct Trace {
    /// Estimator fault channels.
    pub channels: Vec<String>,
    /// Period length (s).
    pub t_period: f64,
    /// Time of the step (s).
    pub t: Vec<f64>,
    /// Period `k`.
    pub k: Vec<u64>,
    /// Unit `j`.
    pub j: Vec<usize>,
    /// True levels at the sampling instant (m).
    pub levels: Vec<[f64; 3]>,
    /// Pump flows in force (m^3/s).
    pub flows: Vec<[f64; 2]>,
    /// Injected fault per estimator channel, physical units.
    pub f_true: Vec<Vec<f64>>,
    /// Fault estimate per channel, physical units (last value where not fresh).
    pub f_hat: Vec<Vec<f64>>,
    /// Which channels were estimated at the step.
    pub fresh: Vec<Vec<bool>>,
    /// Steps that violated (4.26).
    pub violations: u64,
    /// The first violation.
    pub first_violation: Option<Violation>,
    /// The largest `γ` a step had to use.
    pub max_gamma_used: f64,
    /// What the network did.
    pub network: NetworkStats,
}

/// Runs the scenario; `progress(k)` is called every 500 periods.
pub fn simulate(s: &Scenario, mut progress: impl FnMut(u64)) -> Trace {
    let sched = &s.model.schedule;
    let theta = sched.theta();
    let channels = s.model.plant.fault_channels();
    let mut network = Network::for_scenario(s);
    let mut tanks = Tank::all(s);
    let mut mcu = Mcu::new(s);
    let u0 = s.initial_command();
    let mut pumps = [Pump::new(0, u0[0], &s.faults), Pump::new(1, u0[1], &s.faults)];
    let true_channel = |c: &str, k: u64| -> f64 { s.faults.iter().filter(|f| f.channel == c).map(|f| f.at(k)).sum() };
    let steps = s.periods as usize * theta;
    let mut trace = Trace {
        channels: channels.clone(),
        t_period: sched.t_period,
        max_gamma_used: s.estimator.gamma,
        ..Default::default()
    };
    trace.t.reserve(steps);
    let dt = sched.t_slot;
    for k in 0..s.periods {
        let mut issued = None;
        let mut unit = 0;
        for slot in 0..sched.slots_per_period() {
            if unit < theta && slot == sched.units[unit].first_slot {
                let j = unit;
                let u = &sched.units[j];
                let y: Vec<f64> = u.subsystems_updated.iter().map(|&i| tanks[i].sample(k)).collect();
                let ys = network.deliver(j, y);
                let step = mcu.unit(j, &ys);
                if !step.violations.is_empty() {
                    trace.violations += 1;
                    trace.first_violation = trace.first_violation.or(step.violations.first().copied());
                }
                trace.max_gamma_used = trace.max_gamma_used.max(step.gamma_used);
                issued = step.command.or(issued);
                trace.t.push(k as f64 * sched.t_period + u.offset);
                trace.k.push(k);
                trace.j.push(j);
                trace.levels.push(levels(&tanks));
                trace.flows.push(mcu.command_in_force());
                trace.f_true.push(channels.iter().map(|c| true_channel(c, k)).collect());
                trace.f_hat.push(step.f_hat);
                trace.fresh.push(step.fresh);
                unit += 1;
            }
            let flows = [pumps[0].flow(k), pumps[1].flow(k)];
            let held = levels(&tanks);
            for (i, tank) in tanks.iter_mut().enumerate() {
                tank.step(dt, held, flows.get(i).copied().unwrap_or(0.0));
            }
        }
        if let Some(c) = issued {
            pumps[0].command = c[0];
            pumps[1].command = c[1];
        }
        if k % 500 == 499 {
            progress(k + 1);
        }
    }
    trace.network = network.stats;
    trace
}
