//! The closed loop, slot by slot: the co-simulation of the components the node suite
//! runs ([`Tank`], [`Pump`], the coordinator's [`Network`], the [`Mcu`] or the
//! decentralized [`Station`]s), wired as the nodes are over DDS.
//!
//! In every period `k`, at the first slot of each arithmetic unit `j` the sensors of
//! `I_ς_j` sample their tanks (with noise and sensor faults), the network delivers
//! `y_s(k, j)`, the MCU's estimator runs one step (or each CS measures, the CSs exchange
//! their broadcasts and step their observers), and at unit 0 the PI computes the command
//! the pumps apply from the next period. Every slot the pumps deliver their
//! (possibly faulty) flow and each tank steps with its neighbours' levels of the start of
//! the slot.

use super::mcu::Mcu;
use super::network::{Network, NetworkStats};
use super::pump::Pump;
use super::scenario::{Estimator, Scenario};
use super::station::Station;
use super::tank::{levels, Tank};
use super::trace::{Trace, TraceRow};
use crate::estimate::krein::Violation;
use crate::estimate::observer::Broadcast;

/// The estimation and control side of the loop: the centralized MCU behind its
/// coordinator's network, or the decentralized CSs, each on its own sensor.
enum Control {
    Centralized {
        network: Box<Network>,
        mcu: Box<Mcu>,
    },
    /// The stations, and the tank each pump feeds (in input order).
    Decentralized {
        stations: Vec<Station>,
        pump_tanks: Vec<usize>,
    },
}

/// What the control side did at one unit.
struct UnitStep {
    f_hat: Vec<f64>,
    fresh: Vec<bool>,
    violations: Vec<Violation>,
    gamma_used: f64,
    command: Option<Vec<f64>>,
}

impl Control {
    fn of_scenario(s: &Scenario) -> Self {
        match &s.estimator {
            Estimator::Krein(e) => {
                let (network, mcu) = (Network::to_mcu(&s.model, &s.random_loss), Mcu::new(s.plant(), e, s.controller));
                Control::Centralized { network: Box::new(network), mcu: Box::new(mcu) }
            }
            // The loader took the gains from the scenario's own design, so they fit it.
            Estimator::Observer(o) => Control::Decentralized {
                stations: s.stations(o).expect("a loaded scenario's gains fit its design"),
                pump_tanks: s.tanks.network.pumps.iter().map(|p| p.tank).collect(),
            },
        }
    }

    /// Unit `j`: the samples `y` of the sub-systems `I_ς_j` (in that order) go through
    /// the network to the MCU, or each through its link to its CS.
    fn unit(&mut self, j: usize, updated: &[usize], y: Vec<f64>) -> UnitStep {
        match self {
            Control::Centralized { network, mcu } => {
                let step = mcu.unit(j, &network.deliver(j, y));
                UnitStep {
                    f_hat: step.f_hat,
                    fresh: step.fresh,
                    violations: step.violations,
                    gamma_used: step.gamma_used,
                    command: step.command,
                }
            }
            Control::Decentralized { stations, pump_tanks } => {
                let own = |i: usize| updated.iter().position(|&l| l == i).map(|p| y[p]);
                let mut by_tank = vec![None; stations.len()];
                let sent: Vec<Vec<Broadcast>> = stations
                    .iter_mut()
                    .enumerate()
                    .map(|(i, cs)| {
                        let (c, b) = cs.measure(j, own(i));
                        by_tank[i] = c;
                        b
                    })
                    .collect();
                let (mut f_hat, mut fresh) = (Vec::new(), Vec::new());
                for (i, cs) in stations.iter_mut().enumerate() {
                    let received: Vec<Broadcast> =
                        sent.iter().enumerate().filter(|&(l, _)| l != i).flat_map(|(_, b)| b.iter().cloned()).collect();
                    let step = cs.update(&received);
                    fresh.extend(std::iter::repeat_n(step.fresh, step.f_hat.len()));
                    f_hat.extend(step.f_hat);
                }
                let command = pump_tanks.iter().map(|&t| by_tank[t]).collect();
                UnitStep { f_hat, fresh, violations: Vec::new(), gamma_used: f64::NAN, command }
            }
        }
    }

    fn command_in_force(&self) -> Vec<f64> {
        match self {
            Control::Centralized { mcu, .. } => mcu.command_in_force().to_vec(),
            Control::Decentralized { stations, pump_tanks } => {
                pump_tanks.iter().map(|&t| stations[t].command_in_force().unwrap_or(0.0)).collect()
            }
        }
    }

    fn relinearisations(&self) -> Option<u64> {
        match self {
            Control::Centralized { mcu, .. } => mcu.relinearisations(),
            Control::Decentralized { stations, .. } => {
                stations.iter().filter_map(Station::relinearisations).reduce(|a, b| a + b)
            }
        }
    }

    fn network(&self) -> NetworkStats {
        match self {
            Control::Centralized { network, .. } => network.stats,
            Control::Decentralized { stations, .. } => {
                stations.iter().map(Station::network).fold(NetworkStats::default(), |a, b| NetworkStats {
                    delivered: a.delivered + b.delivered,
                    random_losses: a.random_losses + b.random_losses,
                    scheduled_losses: a.scheduled_losses + b.scheduled_losses,
                })
            }
        }
    }
}

/// Runs the scenario, its trace in memory; `progress(k)` is called every 500 periods.
pub fn simulate(s: &Scenario, progress: impl FnMut(u64)) -> Trace {
    simulate_into(s, Trace::of(s), progress)
}

/// Runs the scenario into `trace` (an empty [`Trace::of`] or [`Trace::spilled`] of it);
/// `progress(k)` is called every 500 periods.
pub fn simulate_into(s: &Scenario, mut trace: Trace, mut progress: impl FnMut(u64)) -> Trace {
    let sched = &s.model.schedule;
    let theta = sched.theta();
    let mut control = Control::of_scenario(s);
    let mut tanks = Tank::all(s.plant(), s.plant_kind, &s.noise, &s.faults);
    let u0 = s.initial_command();
    let mut pumps: Vec<Pump> =
        s.tanks.network.pumps.iter().zip(u0).map(|(p, &u)| Pump::new(p.tank, u, &s.faults)).collect();
    // Every slot: the levels each tank holds for its neighbours, and the inflow of each.
    let (mut held, mut inflow) = (levels(&tanks), vec![0.0; tanks.len()]);
    let dt = sched.t_slot;
    for k in 0..s.periods {
        let mut issued = None;
        let mut unit = 0;
        for slot in 0..sched.slots_per_period() {
            if unit < theta && slot == sched.units[unit].first_slot {
                let j = unit;
                let u = &sched.units[j];
                let y: Vec<f64> = u.subsystems_updated.iter().map(|&i| tanks[i].sample(k)).collect();
                let step = control.unit(j, &u.subsystems_updated, y);
                if !step.violations.is_empty() {
                    trace.violations += 1;
                    trace.first_violation = trace.first_violation.or(step.violations.first().copied());
                }
                trace.max_gamma_used = trace.max_gamma_used.max(step.gamma_used);
                issued = step.command.or(issued);
                trace.push(TraceRow {
                    t: k as f64 * sched.t_period + u.offset,
                    k,
                    j,
                    levels: levels(&tanks),
                    flows: control.command_in_force(),
                    f_true: s.true_faults(&trace.channels, k),
                    f_hat: step.f_hat,
                    fresh: step.fresh,
                });
                unit += 1;
            }
            for (pump, spec) in pumps.iter().zip(&s.tanks.network.pumps) {
                inflow[spec.tank] = pump.flow(k);
            }
            for (h, tank) in held.iter_mut().zip(&tanks) {
                *h = tank.level;
            }
            for (tank, &q) in tanks.iter_mut().zip(&inflow) {
                tank.step(dt, &mut held, q);
            }
        }
        if let Some(c) = issued {
            for (pump, c) in pumps.iter_mut().zip(c) {
                pump.command = c;
            }
        }
        if k % 500 == 499 {
            progress(k + 1);
        }
    }
    trace.network = control.network();
    trace.relinearisations = control.relinearisations();
    trace
}
