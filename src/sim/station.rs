//! A control station (CS) of the decentralized architecture (Chapter 5, Fig. 5.1): the
//! component a `cs{i}` node runs. CS `i` receives only its own sensor, runs its own
//! observer (5.2)/(5.11) ([`StationObserver`]) and the laws of its own sub-system's inputs
//! ([`Controller`]: for a tank with a pump, its PI loop).
//!
//! The link from the sensor to its CS is the CS's own [`Network`]: delivery at the sample's
//! unit as the scheduler model says (a sample delayed or lost by schedule is lost for the
//! CS, whose observer reads a sample only at its own unit) and random loss with the CS's
//! own generator (stream `i + 1` of the scenario's loss seed), so that a `cs{i}` node draws
//! the same losses as the in-process run.
//!
//! Each arithmetic unit has two phases, as over DDS:
//! 1. [`Station::measure`]: at a unit where `i` samples, the CS takes its sample (a lost
//!    one gets a zero residual) and forms its residual (5.3); at unit 0 it also brings the
//!    command of the last period into force and computes the next one from the output it
//!    measured (the last good one if the sample is lost). Then it broadcasts its samples
//!    and residuals ([`Broadcast`]) to the other CSs.
//! 2. [`Station::update`]: from the others' broadcasts, the step `j -> j+1` of its observer.
//!
//! The observer runs on deviations from the operating point of the plant model with its
//! Taylor constant (reading 2), like the centralized estimators. With
//! `scenario.observer.relinearise: δ` each CS re-linearises its observer's model
//! ([`super::relinearise`]) before the first step of a period, at the levels it estimates:
//! its own newest `x̂_i` and the newest states the other CSs broadcast at that unit. The
//! gains stay those of the design.

use super::controller::Controller;
use super::loop_plant::LoopPlant;
use super::network::RandomLoss;
use super::network::{Network, NetworkStats};
use super::relinearise::Relineariser;
use crate::estimate::design::{DesignError, FaultBufferModel, Gains, Residuals};
use crate::estimate::design_scenario::{DesignScenario, ObserverGains};
use crate::estimate::observer::{Broadcast, StationObserver};
use crate::schedule::scheduler::{output_rows, Delivered};
use nalgebra::DVector;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A row of `y(k, j)`: `(sub-system, row of its output)`.
type Row = (usize, usize);

/// Settings of the decentralized observer.
#[derive(Debug, Clone)]
pub struct ObserverConfig {
    /// The design section of the scenario file (error model, residual structure, method).
    pub design: DesignScenario,
    /// The gains the method gave, with their exact check.
    pub gains: ObserverGains,
    /// Where the gains come from: the design's method (`reformulated`, `literal`,
    /// `printed`), or `printed` when the command line asked for the thesis's gains.
    pub method: &'static str,
    /// States of the initial estimate (per sub-system; a tank's level, m); `None`: the
    /// run's initial states.
    pub initial_states: Option<Vec<DVector<f64>>>,
    /// `δ` (m): each CS re-linearises its observer's model at its estimated levels when
    /// they have moved more than `δ` ([`crate::sim::station`]); `None`: one model.
    pub relinearise: Option<f64>,
}

/// What one [`Station::update`] produces.
#[derive(Debug, Clone, PartialEq)]
pub struct StationStep {
    /// The CS's fault estimate per own channel, physical units: `f̂_i` of its newest
    /// sample.
    pub f_hat: Vec<f64>,
    /// Whether the step made a new own sample (the estimate was updated).
    pub fresh: bool,
}

/// One CS.
#[derive(Debug, Clone)]
pub struct Station {
    i: usize,
    observer: StationObserver,
    network: Network,
    /// Per unit: the rows `(sub-system, row)` of `y(k, j)` sampled and the rows of
    /// `y_s(k, j)` delivered.
    units: Vec<(Vec<Row>, Vec<Delivered>)>,
    /// Physical size of one unit of each own fault channel.
    scales: Vec<f64>,
    /// `y*_i`.
    y_lin: DVector<f64>,
    /// `u(k, j)` as this CS knows it: its own input rows (deviation), zeros elsewhere.
    u: DVector<f64>,
    /// Own input rows in `u(k, j)`, and `u*` of them.
    inputs: std::ops::Range<usize>,
    u_lin: Vec<f64>,
    controller: Controller,
    in_force: Vec<f64>,
    pending: Option<Vec<f64>>,
    /// The plant's inputs are measured ([`Self::set_inputs`]): its own commands never come
    /// into force, and a period without a measurement keeps the last one.
    measured: bool,
    relinearisation: Option<Box<StationRelinearisation>>,
}

/// A CS's re-linearisation ([`Relineariser`]) and what it needs to rebuild its observer.
/// The three-tank's sub-systems have one state each (`x̂_l` is a level).
#[derive(Debug, Clone)]
struct StationRelinearisation {
    rule: Relineariser,
    /// The linearisation point `x*` (m) of the observer's coordinates.
    x_lin: Vec<f64>,
    /// The newest level deviation of every other tank this CS has heard.
    known: Vec<f64>,
    residuals: Residuals,
    gains: Gains,
}

impl StationRelinearisation {
    /// At the first step of a period, after hearing the other CSs: gives CS `i`'s
    /// observer the model at the levels it estimates if the rule says so. A model the
    /// observer cannot take (its gain pattern no longer fits) is not adopted.
    fn update(&mut self, i: usize, observer: &mut StationObserver, received: &[Broadcast]) {
        for l in (0..self.known.len()).filter(|&l| l != i) {
            let newest = received
                .iter()
                .filter(|b| b.entry.subsystem == l)
                .max_by_key(|b| (!b.entry.previous_period, b.entry.unit));
            if let Some(b) = newest {
                self.known[l] = b.x[0];
            }
        }
        if observer.unit() != 0 {
            return;
        }
        let own = observer.latest().0[0];
        let est: [f64; 3] = std::array::from_fn(|l| self.x_lin[l] + if l == i { own } else { self.known[l] });
        let Some(model) = self.rule.propose(est) else { return };
        let swapped = FaultBufferModel::build(&model, self.residuals)
            .and_then(|fault| observer.swap_model(&model, &fault, &self.gains));
        if swapped.is_ok() {
            self.rule.adopt(est);
        }
    }
}

impl Station {
    /// CS `i` of plant `p` running observer `o`, with the laws of its sub-system's inputs
    /// and the random `loss` on its link. The initial estimate is the lifted state of the
    /// initial states (or the observer's `initial_states`); the samples of the previous
    /// period read the same states, so their residuals start at zero.
    ///
    /// # Errors
    /// [`DesignError::Gain`] if the gains do not fit the design's pattern (a loaded
    /// scenario's always do: they come from its own design).
    ///
    /// # Panics
    /// If `i` is not a sub-system of the plant.
    pub fn new(p: LoopPlant<'_>, o: &ObserverConfig, loss: &RandomLoss, i: usize) -> Result<Self, DesignError> {
        let states = o.initial_states.as_deref().unwrap_or(p.initial_states);
        let layout = &p.model.lifted.layout[0];
        let x0 = p.lifted_deviation(states);
        let fault = &o.design.model;
        let f0 = DVector::zeros(fault.af[0].ncols());
        let plant = &p.model.plant;
        let y_lin = p.point.y[i].clone();
        let y0 = &plant.subsystems()[i].c * &states[i] - &y_lin;
        let y_prev: Vec<DVector<f64>> =
            layout.iter().filter(|e| e.subsystem == i && e.previous_period).map(|_| y0.clone()).collect();
        let observer = StationObserver::new(p.model, fault, &o.gains.gains, i, &x0, &f0, &y_prev)?;
        let channels = plant.offsets(|x| x.s());
        let scales = p.point.fault_scales[channels[i]..channels[i + 1]].to_vec();
        let inputs = p.inputs_of(i);
        let m: Vec<usize> = plant.subsystems().iter().map(|x| x.m()).collect();
        let mut probability = vec![0.0; m.len()];
        probability[i] = loss.probability;
        let mut rng = ChaCha8Rng::seed_from_u64(loss.seed);
        rng.set_stream(i as u64 + 1);
        let sched = &p.model.schedule;
        Ok(Station {
            i,
            network: Network::new(sched, p.model.scheduler.clone(), &m, probability, rng),
            units: (0..sched.theta())
                .map(|j| (output_rows(sched, &m, j), p.model.scheduler.delivered[j].clone()))
                .collect(),
            observer,
            scales,
            y_lin,
            u: DVector::zeros(p.inputs.len()),
            u_lin: p.point.u[inputs.clone()].to_vec(),
            controller: Controller::new(p, inputs.clone()),
            in_force: p.initial_command[inputs.clone()].to_vec(),
            inputs,
            pending: None,
            measured: false,
            relinearisation: o.relinearise.zip(p.three_tank).map(|(t, params)| {
                Box::new(StationRelinearisation {
                    rule: Relineariser::new(params, p.model, t),
                    x_lin: p.point.x.iter().map(|x| x[0]).collect(),
                    known: states.iter().zip(&p.point.x).map(|(l, x)| l[0] - x[0]).collect(),
                    residuals: fault.residuals,
                    gains: o.gains.gains.clone(),
                })
            }),
        })
    }

    /// The CSs of plant `p`, one per sub-system ([`Station::new`]).
    ///
    /// # Errors
    /// As [`Station::new`].
    pub fn all(p: LoopPlant<'_>, o: &ObserverConfig, loss: &RandomLoss) -> Result<Vec<Station>, DesignError> {
        (0..p.model.plant.len()).map(|i| Station::new(p, o, loss, i)).collect()
    }

    /// Whether the CS samples at the current unit.
    pub fn samples_now(&self) -> bool {
        self.observer.samples_now()
    }

    /// The command in force of the sub-system's own inputs (a pump's: m^3/s).
    pub fn command_in_force(&self) -> &[f64] {
        &self.in_force
    }

    /// The own inputs in force from now on are `u`: the plant's inputs are measured, not
    /// commanded, and from this call on the CS's own commands never come into force (a
    /// period without a measurement keeps the last one).
    pub fn set_inputs(&mut self, u: &[f64]) {
        self.in_force.copy_from_slice(u);
        self.measured = true;
    }

    /// The sub-system's own inputs, as indices into the plant's inputs.
    pub fn inputs(&self) -> std::ops::Range<usize> {
        self.inputs.clone()
    }

    /// How often the observer's model was re-linearised (`None`: it is not).
    pub fn relinearisations(&self) -> Option<u64> {
        self.relinearisation.as_ref().map(|r| r.rule.count())
    }

    /// What the link to this CS did so far.
    pub fn network(&self) -> NetworkStats {
        self.network.stats
    }

    /// Phase 1 of unit `j` of period `k`: the own sample `y` (its output rows; `None` if
    /// it did not arrive), read only if the sensor samples at `j`; it then goes through the
    /// CS's link (a row lost or not finite there loses the sample). Returns the command
    /// for the next period of its own inputs at unit 0 (`None` for a sub-system without
    /// inputs) and what the CS broadcasts.
    pub fn measure(&mut self, k: u64, j: usize, y: Option<&[f64]>) -> (Option<Vec<f64>>, Vec<Broadcast>) {
        let (rows, delivered) = &self.units[j];
        let m = self.y_lin.len();
        let y = if rows.iter().any(|&(l, _)| l == self.i) {
            let sample = rows.iter().map(|&(l, r)| if l == self.i { y.and_then(|y| y.get(r).copied()) } else { None });
            let ys = self.network.deliver(j, sample.map(|v| v.unwrap_or(f64::NAN)).collect());
            let own: Vec<Option<f64>> = delivered
                .iter()
                .zip(ys)
                .filter(|(d, _)| d.subsystem == self.i && d.sampled_unit == j && d.delay == 0 && !d.lost)
                .map(|(_, v)| v.filter(|v| v.is_finite()))
                .collect();
            (own.len() == m && own.iter().all(Option::is_some))
                .then(|| DVector::from_iterator(m, own.into_iter().flatten()))
        } else {
            None
        };
        if self.samples_now() {
            let dev = y.as_ref().map(|v| v - &self.y_lin);
            self.observer.measure(dev.as_ref());
        }
        let mut command = None;
        if j == 0 {
            if let Some(next) = self.pending.take().filter(|_| !self.measured) {
                self.in_force = next;
            }
            if let Some(v) = &y {
                for (r, v) in v.iter().enumerate() {
                    self.controller.measured(self.i, r, *v);
                }
            }
            if !self.inputs.is_empty() {
                let next = self.controller.command(k);
                self.pending = Some(next.clone());
                command = Some(next);
            }
        }
        (command, self.observer.broadcast())
    }

    /// Phase 2: the observer's step `j -> j+1` with the other CSs' broadcasts of this unit.
    pub fn update(&mut self, received: &[Broadcast]) -> StationStep {
        for ((row, u), u_lin) in self.inputs.clone().zip(&self.in_force).zip(&self.u_lin) {
            self.u[row] = u - u_lin;
        }
        if let Some(r) = &mut self.relinearisation {
            r.update(self.i, &mut self.observer, received);
        }
        let fresh = self.observer.step(&self.u, received);
        let (_, f) = self.observer.latest();
        StationStep { f_hat: f.iter().zip(&self.scales).map(|(f, s)| f * s).collect(), fresh }
    }
}
