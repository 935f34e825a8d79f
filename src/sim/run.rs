//! The closed loop, slot by slot.
//!
//! In every period `k`, at the first slot of each arithmetic unit `j` the sensors of
//! `I_ς_j` sample their tanks (with noise and sensor faults), the network delivers
//! `y_s(k, j)`, the MCU's estimator runs one step on deviations from the linearisation
//! point, and at unit 0 the PI computes the command applied from the next period. Every
//! slot the pumps deliver their (saturated, possibly faulty) flow and the tanks step.

use super::controller::Pi;
use super::faults::FaultTarget;
use super::network::{Network, NetworkStats};
use super::scenario::{EstimatorKind, Scenario};
use super::tank::Tanks;
use crate::estimate::krein::{algorithm1_model, KreinFilter, KreinSettings, Violation};
use crate::estimate::krein_augmented::augmented_model;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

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

/// The estimator of a scenario, ready to run: the filter and the physical scale of each
/// fault channel (the estimate in m or m^3/s is `scale * f̂`).
pub fn estimator(s: &Scenario) -> (KreinFilter, Vec<f64>) {
    let e = &s.estimator;
    let m = &s.model.integrated.with_noise_weights(e.process_weight, e.measurement_weight);
    let model = match e.kind {
        EstimatorKind::Krein => algorithm1_model(m),
        EstimatorKind::KreinAugmented => augmented_model(m, e.fault),
    };
    let n_bar = m.a[0].nrows();
    let n = model.steps[0].a.nrows();
    let mut pi0 = DMatrix::identity(n, n) * e.pi0;
    for i in n_bar..n {
        pi0[(i, i)] = e.pi0_fault;
    }
    let lin = s.params.linearise();
    let levels = e.initial_levels.unwrap_or(s.initial_levels);
    let mut z0 = DVector::zeros(n);
    for (p, entry) in s.model.lifted.layout[0].iter().enumerate() {
        z0[p] = levels[entry.subsystem] - lin.x[entry.subsystem];
    }
    let settings = KreinSettings { gamma: e.gamma, pi0, z0, horizon: e.horizon };
    (KreinFilter::new(model, settings), s.params.fault_scales())
}

/// Runs the scenario; `progress(k)` is called every 500 periods.
pub fn simulate(s: &Scenario, mut progress: impl FnMut(u64)) -> Trace {
    let sched = &s.model.schedule;
    let theta = sched.theta();
    let lin = s.params.linearise();
    let (mut filter, scales) = estimator(s);
    let channels = s.model.plant.fault_channels();
    let m: Vec<usize> = s.model.plant.subsystems().iter().map(|x| x.m()).collect();
    let mut network = Network::new(
        sched,
        s.model.scheduler.clone(),
        &m,
        vec![s.random_loss.probability; m.len()],
        ChaCha8Rng::seed_from_u64(s.random_loss.seed),
    );
    let mut noise = ChaCha8Rng::seed_from_u64(s.noise.seed);
    let mut gauss = move || -> f64 { StandardNormal.sample(&mut noise) };
    let mut tanks = Tanks::new(s.params.clone(), s.plant_kind, s.initial_levels);
    let setpoint = [s.params.operating_point[0], s.params.operating_point[1]];
    let u_hold = s.params.holding_flows(s.params.equilibrium());
    let mut pi = Pi::new(s.controller, setpoint, s.params.pump_max, u_hold, sched.t_period);
    let mut command = u_hold;
    let mut last_measured = setpoint;
    let fault_of =
        |target: FaultTarget, k: u64| -> f64 { s.faults.iter().filter(|f| f.target == target).map(|f| f.at(k)).sum() };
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
    let walk = s.noise.process_std * dt.sqrt();
    for k in 0..s.periods {
        let mut next_command = command;
        let mut unit = 0;
        for slot in 0..sched.slots_per_period() {
            if unit < theta && slot == sched.units[unit].first_slot {
                let j = unit;
                let u = &sched.units[j];
                let y: Vec<f64> = u
                    .subsystems_updated
                    .iter()
                    .map(|&i| tanks.levels[i] + s.noise.measurement_std * gauss() + fault_of(FaultTarget::Sensor(i), k))
                    .collect();
                let ys = network.deliver(j, y);
                let delivered = &s.model.scheduler.delivered[j];
                let ys_dev: Vec<Option<f64>> = ys
                    .iter()
                    .zip(delivered)
                    .map(|(v, d)| v.map(|v| if d.lost { v } else { v - lin.x[d.subsystem] }))
                    .collect();
                let u_dev = DVector::from_vec(vec![command[0] - lin.u[0], command[1] - lin.u[1]]);
                let out = filter.step(&ys_dev, &u_dev);
                if !out.violations.is_empty() {
                    trace.violations += 1;
                    trace.first_violation = trace.first_violation.or(out.violations.first().copied());
                }
                trace.max_gamma_used = trace.max_gamma_used.max(out.gamma_used);
                if j == 0 {
                    for (v, d) in ys.iter().zip(delivered) {
                        if let (Some(v), false, 0, true) = (v, d.lost, d.delay, d.subsystem < 2) {
                            last_measured[d.subsystem] = *v;
                        }
                    }
                    next_command = pi.update(last_measured);
                }
                trace.t.push(k as f64 * sched.t_period + u.offset);
                trace.k.push(k);
                trace.j.push(j);
                trace.levels.push(tanks.levels);
                trace.flows.push(command);
                trace.f_true.push(channels.iter().map(|c| true_channel(c, k)).collect());
                trace.f_hat.push(out.f_hat.iter().zip(&scales).map(|(f, sc)| f * sc).collect());
                trace.fresh.push(out.fresh);
                unit += 1;
            }
            let flows = [
                (command[0] + fault_of(FaultTarget::Actuator(0), k)).max(0.0),
                (command[1] + fault_of(FaultTarget::Actuator(1), k)).max(0.0),
            ];
            let d = if walk > 0.0 { [walk * gauss(), walk * gauss(), walk * gauss()] } else { [0.0; 3] };
            tanks.step(dt, flows, d);
        }
        command = next_command;
        if k % 500 == 499 {
            progress(k + 1);
        }
    }
    trace.network = network.stats;
    trace
}
