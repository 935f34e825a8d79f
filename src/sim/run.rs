//! The closed loop, slot by slot: the co-simulation of the components the node suite
//! runs ([`Tank`] and [`Pump`], or the sub-systems of a `coupled_lti` plant
//! ([`LtiPlant`]); the coordinator's [`Network`], the [`Mcu`] or the decentralized
//! [`Station`]s), wired as the nodes are over DDS.
//!
//! In every period `k`, at the first slot of each arithmetic unit `j` the sensors of
//! `I_ς_j` sample their sub-systems (with noise and sensor faults), the network delivers
//! `y_s(k, j)`, the MCU's estimator runs one step (or each CS measures, the CSs exchange
//! their broadcasts and step their observers), and at unit 0 the controllers compute the
//! command applied from the next period. Every slot the pumps deliver their (possibly
//! faulty) flow and each tank steps with its neighbours' levels of the start of the slot;
//! a `coupled_lti` sub-system steps exactly with its input, disturbance and fault held and
//! its neighbours' states of their last samples.

use super::lti::{LtiPlant, Signals, SlotInputs};
use super::mcu::Mcu;
use super::network::{Network, NetworkStats};
use super::pump::Pump;
use super::scenario::{Estimator, Physics, Scenario};
use super::station::Station;
use super::tank::{levels, Tank};
use super::trace::{Trace, TraceRow};
use crate::estimate::krein::Violation;
use crate::estimate::observer::Broadcast;
use crate::schedule::scheduler::output_rows;
use nalgebra::DVector;

/// Where a run's samples come from, and where its commands go: the simulated plant
/// ([`simulate`]), or a plant recorded in a bag (`wncs estimate --bag`), whose inputs are
/// measured rather than commanded.
pub trait Samples {
    /// The samples of unit `j` of period `k`, starting at run slot `slot`: the rows of
    /// `y(k, j)` (3.21), `(sub-system, row)` each as `rows` lists them (NaN where a sample
    /// is missing).
    fn sample(&mut self, s: &Scenario, at: (u64, usize, u64), rows: &[(usize, usize)]) -> Vec<f64>;

    /// What the trace records of the plant (`x` columns): every tank's level, or every
    /// output row of the sub-systems.
    fn outputs(&self) -> Vec<f64>;

    /// One slot of length `dt` in period `k`.
    fn step(&mut self, k: u64, dt: f64);

    /// The command for the next period, per input, comes into force.
    fn apply(&mut self, command: Vec<f64>);

    /// The inputs in force in period `k`, for a plant whose inputs are measured (`None`:
    /// the controllers' commands are).
    fn measured_inputs(&self, _k: u64) -> Option<Vec<f64>> {
        None
    }

    /// The true faults of `channels` in period `k`: the scenario's.
    fn true_faults(&self, s: &Scenario, channels: &[String], k: u64) -> Vec<f64> {
        s.true_faults(channels, k)
    }
}

/// The simulated plant.
enum Plant {
    /// The tanks, their pumps, and every slot the levels each tank holds for its
    /// neighbours and the inflow of each.
    Tanks { tanks: Vec<Tank>, pumps: Vec<(Pump, usize)>, held: Vec<f64>, inflow: Vec<f64> },
    /// The sub-systems of a `coupled_lti` plant, their signals and their inputs in force.
    Lti { plant: Box<LtiPlant>, signals: Vec<Signals>, u: Vec<DVector<f64>>, inputs: Vec<std::ops::Range<usize>> },
}

impl Plant {
    fn of_scenario(s: &Scenario) -> Self {
        let p = s.plant();
        match &s.physics {
            Physics::Tanks { tanks, kind, .. } => {
                let t = Tank::all((tanks, p), *kind, &s.noise, &s.faults);
                let pumps = tanks
                    .network
                    .pumps
                    .iter()
                    .zip(&s.initial_command)
                    .map(|(spec, &u)| (Pump::new(spec.tank, u, &s.faults), spec.tank))
                    .collect();
                Plant::Tanks { held: levels(&t), inflow: vec![0.0; t.len()], tanks: t, pumps }
            }
            Physics::Lti => {
                let plant = &s.model.plant;
                let inputs: Vec<_> = (0..plant.len()).map(|i| p.inputs_of(i)).collect();
                Plant::Lti {
                    plant: Box::new(LtiPlant::new(&s.model, &s.initial_states)),
                    signals: (0..plant.len())
                        .map(|i| Signals::new(plant, i, s.model.schedule.t_slot, &s.noise, &s.faults))
                        .collect(),
                    u: inputs.iter().map(|r| DVector::from_column_slice(&s.initial_command[r.clone()])).collect(),
                    inputs,
                }
            }
        }
    }
}

impl Samples for Plant {
    /// With noise and sensor faults.
    fn sample(&mut self, _s: &Scenario, (k, _, slot): (u64, usize, u64), rows: &[(usize, usize)]) -> Vec<f64> {
        match self {
            Plant::Tanks { tanks, .. } => rows.iter().map(|&(i, _)| tanks[i].sample(k)).collect(),
            Plant::Lti { plant, signals, .. } => {
                let f: Vec<DVector<f64>> = signals.iter().map(|g| g.fault(k)).collect();
                let mut samples: Vec<Option<DVector<f64>>> = vec![None; f.len()];
                for (i, y) in plant.sample(slot, &f) {
                    samples[i] = Some(signals[i].measure(y));
                }
                rows.iter().map(|&(i, r)| samples[i].as_ref().map_or(f64::NAN, |y| y[r])).collect()
            }
        }
    }

    /// The true outputs (`C_i x_i`, without noise and faults).
    fn outputs(&self) -> Vec<f64> {
        match self {
            Plant::Tanks { tanks, .. } => levels(tanks),
            Plant::Lti { plant, .. } => {
                plant.subsystems().iter().flat_map(|x| x.true_output().data.as_vec().clone()).collect()
            }
        }
    }

    fn step(&mut self, k: u64, dt: f64) {
        match self {
            Plant::Tanks { tanks, pumps, held, inflow } => {
                for (pump, tank) in pumps.iter() {
                    inflow[*tank] = pump.flow(k);
                }
                for (h, tank) in held.iter_mut().zip(tanks.iter()) {
                    *h = tank.level;
                }
                for (tank, &q) in tanks.iter_mut().zip(inflow.iter()) {
                    tank.step(dt, held, q);
                }
            }
            Plant::Lti { plant, signals, u, .. } => {
                let f: Vec<DVector<f64>> = signals.iter().map(|g| g.fault(k)).collect();
                let d: Vec<DVector<f64>> = signals.iter_mut().map(Signals::disturbance).collect();
                plant.step(SlotInputs { u, d: &d, f: &f });
            }
        }
    }

    fn apply(&mut self, command: Vec<f64>) {
        match self {
            Plant::Tanks { pumps, .. } => {
                for ((pump, _), c) in pumps.iter_mut().zip(command) {
                    pump.command = c;
                }
            }
            Plant::Lti { u, inputs, .. } => {
                for (u, r) in u.iter_mut().zip(inputs.iter()) {
                    u.copy_from_slice(&command[r.clone()]);
                }
            }
        }
    }
}

/// The estimation and control side of the loop: the centralized MCU behind its
/// coordinator's network, or the decentralized CSs, each on its own sensor.
enum Control {
    Centralized {
        network: Box<Network>,
        mcu: Box<Mcu>,
    },
    /// The stations, and the number of the plant's inputs.
    Decentralized {
        stations: Vec<Station>,
        inputs: usize,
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
                let (network, mcu) = (Network::to_mcu(&s.model, &s.random_loss), Mcu::new(s.plant(), e));
                Control::Centralized { network: Box::new(network), mcu: Box::new(mcu) }
            }
            // The loader took the gains from the scenario's own design, so they fit it.
            Estimator::Observer(o) => Control::Decentralized {
                stations: s.stations(o).expect("a loaded scenario's gains fit its design"),
                inputs: s.initial_command.len(),
            },
        }
    }

    /// Unit `j` of period `k`: the rows `y` of `y(k, j)` (`rows`: the sub-system and row
    /// of each) go through the network to the MCU, or each sub-system's through its link
    /// to its CS.
    fn unit(&mut self, (k, j): (u64, usize), rows: &[(usize, usize)], y: Vec<f64>) -> UnitStep {
        match self {
            Control::Centralized { network, mcu } => {
                let step = mcu.unit(k, j, &network.deliver(j, y));
                UnitStep {
                    f_hat: step.f_hat,
                    fresh: step.fresh,
                    violations: step.violations,
                    gamma_used: step.gamma_used,
                    command: step.command,
                }
            }
            Control::Decentralized { stations, inputs } => {
                let own = |i: usize| -> Option<Vec<f64>> {
                    let v: Vec<f64> = rows.iter().zip(&y).filter(|((l, _), _)| *l == i).map(|(_, v)| *v).collect();
                    (!v.is_empty()).then_some(v)
                };
                let mut command = vec![None; *inputs];
                let sent: Vec<Vec<Broadcast>> = stations
                    .iter_mut()
                    .enumerate()
                    .map(|(i, cs)| {
                        let (c, b) = cs.measure(k, j, own(i).as_deref());
                        for (slot, c) in command[cs.inputs()].iter_mut().zip(c.into_iter().flatten()) {
                            *slot = Some(c);
                        }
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
                let command = command.into_iter().collect();
                UnitStep { f_hat, fresh, violations: Vec::new(), gamma_used: f64::NAN, command }
            }
        }
    }

    /// The inputs in force from now on are `u` (a plant whose inputs are measured).
    fn set_inputs(&mut self, u: &[f64]) {
        match self {
            Control::Centralized { mcu, .. } => mcu.set_inputs(u),
            Control::Decentralized { stations, .. } => {
                for cs in stations {
                    let own = cs.inputs();
                    cs.set_inputs(&u[own]);
                }
            }
        }
    }

    fn command_in_force(&self) -> Vec<f64> {
        match self {
            Control::Centralized { mcu, .. } => mcu.command_in_force().to_vec(),
            Control::Decentralized { stations, .. } => {
                stations.iter().flat_map(|cs| cs.command_in_force().iter().copied()).collect()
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
pub fn simulate_into(s: &Scenario, trace: Trace, progress: impl FnMut(u64)) -> Trace {
    run_on(s, &mut Plant::of_scenario(s), trace, progress)
}

/// Runs the estimators and controllers of `s` on the samples of `plant` into `trace`;
/// `progress(k)` is called every 500 periods.
pub fn run_on(s: &Scenario, plant: &mut impl Samples, mut trace: Trace, mut progress: impl FnMut(u64)) -> Trace {
    let sched = &s.model.schedule;
    let theta = sched.theta();
    let m: Vec<usize> = s.model.plant.subsystems().iter().map(|x| x.m()).collect();
    let rows: Vec<Vec<(usize, usize)>> = (0..theta).map(|j| output_rows(sched, &m, j)).collect();
    let mut control = Control::of_scenario(s);
    let dt = sched.t_slot;
    let spp = sched.slots_per_period() as u64;
    for k in 0..s.periods {
        let mut issued = None;
        let mut unit = 0;
        for slot in 0..sched.slots_per_period() {
            if unit < theta && slot == sched.units[unit].first_slot {
                let j = unit;
                let u = &sched.units[j];
                let y = plant.sample(s, (k, j, k * spp + slot as u64), &rows[j]);
                if let (0, Some(u)) = (j, plant.measured_inputs(k)) {
                    control.set_inputs(&u);
                }
                let step = control.unit((k, j), &rows[j], y);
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
                    levels: plant.outputs(),
                    flows: control.command_in_force(),
                    f_true: plant.true_faults(s, &trace.channels, k),
                    f_hat: step.f_hat,
                    fresh: step.fresh,
                });
                unit += 1;
            }
            plant.step(k, dt);
        }
        if let Some(c) = issued {
            plant.apply(c);
        }
        if k % 500 == 499 {
            progress(k + 1);
        }
    }
    trace.network = control.network();
    trace.relinearisations = control.relinearisations();
    trace
}
