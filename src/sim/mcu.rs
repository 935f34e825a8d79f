//! The main control unit (centralized architecture, Chapter 4): the component an `mcu`
//! node runs. At every arithmetic unit it runs one step of the scenario's estimator on
//! the delivered samples `y_s(k, j)`, taken as deviations from the operating point, with
//! the command in force as known input; at unit 0 it also runs the law of every input
//! ([`Controller`]: the PIs on the outputs delivered on time, a lost or non-finite one
//! keeping the last value) and issues the command for the next period.
//!
//! With `relinearise: δ` in the estimator's settings the MCU re-linearises its model at
//! the start of every period in which the estimated levels `x* + x̂(k, 0)` have moved more
//! than `δ` from where it was last linearised ([`super::relinearise`]: gains and
//! Taylor constant of the new point in the old coordinates), and the filter goes on with
//! the new matrices, its `P` and state kept. A sensor fault moves the true levels by the
//! bias while the PI holds the measured ones, and the model of the old point then misreads
//! part of that move as fault (the 1-5 % overestimate and the offset after the fault).

use super::controller::Controller;
use super::loop_plant::LoopPlant;
use super::relinearise::Relineariser;
use crate::estimate::krein::{algorithm1_model, Horizon, KreinFilter, KreinModel, KreinSettings, Violation};
use crate::estimate::krein_augmented::augmented_model;
use crate::estimate::krein_augmented::FaultModel;
use crate::estimate::EstimatorKind;
use crate::model::Model;
use crate::periodic::lifting::entry_offsets;
use crate::plant::three_tank::ThreeTankParams;
use crate::schedule::scheduler::Delivered;
use nalgebra::{DMatrix, DVector};

/// Settings of a centralized estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimatorConfig {
    /// Which estimator (`krein` or `krein_augmented`).
    pub kind: EstimatorKind,
    /// `γ`.
    pub gamma: f64,
    /// Riccati horizon (reading 7).
    pub horizon: Horizon,
    /// `Π0 = pi0 I` on the integrated state.
    pub pi0: f64,
    /// `Π0` on the fault states (augmented only).
    pub pi0_fault: f64,
    /// Fault model (augmented only).
    pub fault: FaultModel,
    /// States of the initial estimate (per sub-system; a tank's level, m); `None`: the
    /// run's initial states.
    pub initial_states: Option<Vec<DVector<f64>>>,
    /// Weight `σ_d` of the process disturbance in the estimator's model (1: the thesis).
    pub process_weight: f64,
    /// Weight `σ_v` of the measurement noise in the estimator's model (1: the thesis).
    pub measurement_weight: f64,
    /// Re-linearise the estimator's model at its estimated levels whenever they have moved
    /// this far (m) from where it was last linearised; `None`: one model for the run.
    pub relinearise: Option<f64>,
}

/// The Krein-space model estimator `e` runs on `model` (the scenario's, or a
/// re-linearisation of it).
fn krein_model(model: &Model, e: &EstimatorConfig) -> KreinModel {
    let m = &model.integrated.with_noise_weights(e.process_weight, e.measurement_weight);
    match e.kind {
        EstimatorKind::Krein => algorithm1_model(m),
        // (A centralized config never holds `Observer`: the loader builds it for the Krein kinds.)
        EstimatorKind::KreinAugmented | EstimatorKind::Observer => augmented_model(m, e.fault),
    }
}

/// The centralized estimator `e` on plant `p`, ready to run: the filter and the physical
/// scale of each fault channel (the estimate in m or m^3/s is `scale * f̂`).
pub fn estimator(p: LoopPlant<'_>, e: &EstimatorConfig) -> (KreinFilter, Vec<f64>) {
    let model = krein_model(p.model, e);
    let n_bar = p.model.integrated.a[0].nrows();
    let n = model.steps[0].a.nrows();
    let mut pi0 = DMatrix::identity(n, n) * e.pi0;
    for i in n_bar..n {
        pi0[(i, i)] = e.pi0_fault;
    }
    let x0 = p.lifted_deviation(e.initial_states.as_deref().unwrap_or(p.initial_states));
    let mut z0 = DVector::zeros(n);
    z0.rows_mut(0, x0.len()).copy_from(&x0);
    let settings = KreinSettings { gamma: e.gamma, pi0, z0, horizon: e.horizon };
    (KreinFilter::new(model, settings), p.point.fault_scales.clone())
}

/// What one MCU step produces.
#[derive(Debug, Clone, PartialEq)]
pub struct McuStep {
    /// Fault estimate per channel in physical units (last value where not fresh).
    pub f_hat: Vec<f64>,
    /// Channels estimated at this step.
    pub fresh: Vec<bool>,
    /// The `γ` the step used.
    pub gamma_used: f64,
    /// Violations of (4.26) at this step.
    pub violations: Vec<Violation>,
    /// At unit 0: the command for the next period, per input (a pump's: m^3/s).
    pub command: Option<Vec<f64>>,
}

/// The MCU's re-linearisation ([`Relineariser`]) and where its filter keeps the levels.
#[derive(Debug, Clone)]
struct Relinearisation {
    rule: Relineariser,
    /// Positions of `x_i(k, 0)` in the filter's state (unit 0's own samples).
    current: [usize; 3],
    config: EstimatorConfig,
}

impl Relinearisation {
    fn new(model: &Model, params: &ThreeTankParams, e: &EstimatorConfig, threshold: f64) -> Self {
        let layout = &model.lifted.layout[0];
        let (offsets, _) = entry_offsets(layout, |i| model.plant.subsystems()[i].n());
        let current = std::array::from_fn(|i| {
            let p = layout.iter().position(|b| b.subsystem == i && b.unit == 0 && !b.previous_period);
            offsets[p.expect("every sub-system is sampled at unit 0 (Definition 1)")]
        });
        Relinearisation { rule: Relineariser::new(params, model, threshold), current, config: e.clone() }
    }

    /// At the start of a period: gives `filter` the model at the estimated levels
    /// `x_lin + x̂(k, 0)` if the rule says so.
    fn update(&mut self, filter: &mut KreinFilter, x_lin: &[DVector<f64>]) {
        let est: [f64; 3] = std::array::from_fn(|i| x_lin[i][0] + filter.state_entry(self.current[i]));
        if let Some(model) = self.rule.propose(est) {
            filter.swap_model(krein_model(&model, &self.config));
            self.rule.adopt(est);
        }
    }
}

/// The MCU's state.
#[derive(Debug, Clone)]
pub struct Mcu {
    filter: KreinFilter,
    scales: Vec<f64>,
    delivered: Vec<Vec<Delivered>>,
    /// `x*` (for re-linearisation), `y*` per sub-system and `u*` per input.
    x_lin: Vec<DVector<f64>>,
    y_lin: Vec<DVector<f64>>,
    u_lin: Vec<f64>,
    controller: Controller,
    in_force: Vec<f64>,
    pending: Option<Vec<f64>>,
    /// The plant's inputs are measured ([`Self::set_inputs`]): its own commands never come
    /// into force, and a period without a measurement keeps the last one.
    measured: bool,
    /// `u(k, j) - u*`, the filter's known input.
    u_dev: DVector<f64>,
    relinearisation: Option<Box<Relinearisation>>,
}

impl Mcu {
    /// The MCU running estimator `e` on plant `p` with the law of every input; the inputs
    /// start at the initial command, and so do the PIs' integrators. (Re-linearisation
    /// needs the three-tank; the scenario loader refuses it for other plants.)
    pub fn new(p: LoopPlant<'_>, e: &EstimatorConfig) -> Self {
        let (filter, scales) = estimator(p, e);
        Mcu {
            filter,
            scales,
            delivered: p.model.scheduler.delivered.clone(),
            x_lin: p.point.x.clone(),
            y_lin: p.point.y.clone(),
            u_lin: p.point.u.clone(),
            controller: Controller::new(p, 0..p.inputs.len()),
            in_force: p.initial_command.to_vec(),
            pending: None,
            measured: false,
            u_dev: DVector::zeros(p.inputs.len()),
            relinearisation: e
                .relinearise
                .zip(p.three_tank)
                .map(|(d, params)| Box::new(Relinearisation::new(p.model, params, e, d))),
        }
    }

    /// How often the model was re-linearised (`None`: it is not).
    pub fn relinearisations(&self) -> Option<u64> {
        self.relinearisation.as_ref().map(|r| r.rule.count())
    }

    /// The command in force (the one applied at the start of the current period), per
    /// input.
    pub fn command_in_force(&self) -> &[f64] {
        &self.in_force
    }

    /// The inputs in force from now on are `u`, per input: the plant's inputs are measured,
    /// not commanded, and from this call on the MCU's own commands never come into force
    /// (a period without a measurement keeps the last one).
    pub fn set_inputs(&mut self, u: &[f64]) {
        self.in_force.copy_from_slice(u);
        self.measured = true;
    }

    /// Unit `j` of period `k` with the delivered rows `ys` of `y_s(k, j)` (`None`: lost).
    pub fn unit(&mut self, k: u64, j: usize, ys: &[Option<f64>]) -> McuStep {
        if j == 0 {
            if let Some(next) = self.pending.take().filter(|_| !self.measured) {
                self.in_force = next;
            }
            if let Some(r) = self.relinearisation.as_mut() {
                r.update(&mut self.filter, &self.x_lin);
            }
        }
        let delivered = &self.delivered[j];
        let ys_dev: Vec<Option<f64>> = ys
            .iter()
            .zip(delivered)
            .map(|(v, d)| v.map(|v| if d.lost { v } else { v - self.y_lin[d.subsystem][d.row] }))
            .collect();
        for (p, u) in self.u_dev.iter_mut().enumerate() {
            *u = self.in_force[p] - self.u_lin[p];
        }
        let out = self.filter.step(&ys_dev, &self.u_dev);
        let command = (j == 0).then(|| {
            for (v, d) in ys.iter().zip(delivered) {
                if let (Some(v), false, 0) = (v, d.lost, d.delay) {
                    if v.is_finite() {
                        self.controller.measured(d.subsystem, d.row, *v);
                    }
                }
            }
            let next = self.controller.command(k);
            self.pending = Some(next.clone());
            next
        });
        McuStep {
            f_hat: out.f_hat.iter().zip(&self.scales).map(|(f, sc)| f * sc).collect(),
            fresh: out.fresh.to_vec(),
            gamma_used: out.gamma_used,
            violations: out.violations.to_vec(),
            command,
        }
    }
}
