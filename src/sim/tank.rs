//! The physical tanks as co-simulated components, one per tank node.
//!
//! Tank `i` steps `S dx_i/dt = inflow_i - outflow_i(x_i, x_neighbours)` over one slot
//! with RK4 ([`TankNetwork::rate`]), its neighbours' levels held at their values at the
//! start of the slot (what a tank node receives from its neighbours each slot). The step
//! is at most one slot (1 ms); the levels change by micrometres per slot, so the one-slot
//! coupling lag is far below the sensor noise.
//!
//! [`PlantKind::Linear`] replaces the Torricelli flows by the linearisation the
//! estimators use ((3.17)-(3.18) for the three-tank): the tank's row of the continuous
//! linear plant with its Taylor constant, so estimator tests can separate linearisation
//! error from everything else.

use super::faults::{Fault, FaultTarget};
use super::loop_plant::LoopPlant;
use crate::plant::tanks::{TankNetwork, TankPlant};
use crate::plant::CoupledPlant;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::sync::Arc;

/// Noise levels and seed.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Noise {
    /// Seed of the generator.
    pub seed: u64,
    /// Process noise: random-walk intensity of each level (m/sqrt(s)); each slot adds
    /// `process_std sqrt(T_slot) N(0,1)`.
    pub process_std: f64,
    /// Measurement noise std (m), added to every sample.
    pub measurement_std: f64,
}

/// Which physics the tanks run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlantKind {
    /// Torricelli's law (the real plant).
    #[default]
    Nonlinear,
    /// The linearised model (3.17) about the estimator's linearisation point.
    Linear,
}

/// Tank `i`'s row of the continuous linear plant (3.6) in deviations from `x*`, `u*`:
/// `dx_i/dt = c_i + Σ_j A_ij (x_j - x*_j) + B_i (u - u*)`.
#[derive(Debug, Clone, PartialEq)]
struct LinearRow {
    /// `(j, A_ij)` for the tank itself and its neighbours, in index order.
    a: Vec<(usize, f64)>,
    /// `x*` of those tanks, in the same order.
    x_lin: Vec<f64>,
    /// `B_i` on its own pump's input, with that input's `u*`.
    b: Option<(f64, f64)>,
    /// The Taylor constant `c_i` (m/s).
    affine: f64,
}

/// The physics of one tank.
#[derive(Debug, Clone)]
enum Physics {
    Nonlinear(Arc<TankNetwork>),
    Linear(LinearRow),
}

/// One tank with its level sensor: the component a `tank{i}` node runs.
///
/// It owns its noise generator (stream `i + 1` of the scenario's seed), so a tank's
/// realisation does not depend on how many other components draw numbers, or in which
/// order: the in-process run and a run over DDS draw the same numbers.
#[derive(Debug, Clone)]
pub struct Tank {
    index: usize,
    physics: Physics,
    noise: ChaCha8Rng,
    /// Random-walk step per slot (m): `process_std sqrt(T_slot)`.
    walk: f64,
    measurement_std: f64,
    sensor_faults: Vec<Fault>,
    /// Level `x_i` (m).
    pub level: f64,
}

impl Tank {
    /// Tank `index` (0-based) of `network` at `level`, with `kind` physics (linear: the
    /// rows of `linear`, one-state sub-systems in tank order, at `x_lin`, `u_lin`), the
    /// scenario's noise and the faults of its sensor (others in `faults` are ignored);
    /// `t_slot` is the integration step.
    pub fn new(
        index: usize,
        network: &Arc<TankNetwork>,
        (kind, linear, x_lin, u_lin): (PlantKind, &CoupledPlant, &[f64], &[f64]),
        level: f64,
        noise: &Noise,
        faults: &[Fault],
        t_slot: f64,
    ) -> Self {
        let physics = match kind {
            PlantKind::Nonlinear => Physics::Nonlinear(Arc::clone(network)),
            PlantKind::Linear => {
                let mut cols = network.neighbours(index);
                cols.push(index);
                cols.sort_unstable();
                let own = &linear.subsystems()[index];
                let a_ij = |j: usize| {
                    if j == index {
                        own.a[(0, 0)]
                    } else {
                        linear.coupling(index, j).map_or(0.0, |a| a[(0, 0)])
                    }
                };
                Physics::Linear(LinearRow {
                    a: cols.iter().map(|&j| (j, a_ij(j))).collect(),
                    x_lin: cols.iter().map(|&j| x_lin[j]).collect(),
                    b: network.pump_of(index).map(|p| (own.b[(0, 0)], u_lin[p])),
                    affine: own.affine[0],
                })
            }
        };
        let mut rng = ChaCha8Rng::seed_from_u64(noise.seed);
        rng.set_stream(index as u64 + 1);
        Tank {
            index,
            physics,
            noise: rng,
            walk: noise.process_std * t_slot.sqrt(),
            measurement_std: noise.measurement_std,
            sensor_faults: faults.iter().filter(|f| f.target == FaultTarget::Sensor(index)).cloned().collect(),
            level,
        }
    }

    /// Tank `i` of `tanks` in plant `p`, at its initial level, with `kind` physics,
    /// `noise` and the faults of its sensor among `faults`.
    pub fn of_plant(
        i: usize,
        (tanks, p): (&TankPlant, LoopPlant<'_>),
        kind: PlantKind,
        noise: &Noise,
        faults: &[Fault],
    ) -> Self {
        Tank::of_network(i, (tanks, p), &Arc::new(tanks.network.clone()), (kind, noise, faults))
    }

    fn of_network(
        i: usize,
        (tanks, p): (&TankPlant, LoopPlant<'_>),
        network: &Arc<TankNetwork>,
        (kind, noise, faults): (PlantKind, &Noise, &[Fault]),
    ) -> Self {
        let linear = (kind, &p.model.plant, &tanks.x_lin[..], &tanks.u_lin[..]);
        Tank::new(i, network, linear, p.initial_states[i][0], noise, faults, p.model.schedule.t_slot)
    }

    /// Every tank of `tanks` in plant `p` at its initial level ([`Tank::of_plant`]).
    pub fn all((tanks, p): (&TankPlant, LoopPlant<'_>), kind: PlantKind, noise: &Noise, faults: &[Fault]) -> Vec<Tank> {
        let network = Arc::new(tanks.network.clone());
        (0..tanks.tanks()).map(|i| Tank::of_network(i, (tanks, p), &network, (kind, noise, faults))).collect()
    }

    /// The sensor's reading in period `k`: level + measurement noise + sensor fault (m).
    pub fn sample(&mut self, k: u64) -> f64 {
        let v: f64 = StandardNormal.sample(&mut self.noise);
        self.level + self.measurement_std * v + self.sensor_faults.iter().map(|f| f.at(k)).sum::<f64>()
    }

    /// `dx_i/dt` (m/s) at own level `xi`, neighbour levels `held` (entry `i` ignored) and
    /// own inflow (m^3/s; 0 for a tank without a pump).
    fn rate(&self, xi: f64, held: &mut [f64], inflow: f64) -> f64 {
        let i = self.index;
        held[i] = xi;
        match &self.physics {
            Physics::Nonlinear(network) => network.rate(i, held, inflow),
            Physics::Linear(row) => {
                let mut sum = row.a.iter().zip(&row.x_lin).fold(0.0, |acc, (&(j, a), x)| acc + a * (held[j] - x));
                if let Some((b, u)) = row.b {
                    sum += b * (inflow - u);
                }
                row.affine + sum
            }
        }
    }

    /// One slot of length `dt`: RK4 with the neighbours' levels `held` at their values
    /// at the start of the slot (entries of tanks that are not neighbours
    /// ([`TankNetwork::neighbours`]) are not read, entry `i` is overwritten), then the
    /// process noise's random-walk step.
    pub fn step(&mut self, dt: f64, held: &mut [f64], inflow: f64) {
        let x = self.level;
        let k1 = self.rate(x, held, inflow);
        let k2 = self.rate(x + 0.5 * dt * k1, held, inflow);
        let k3 = self.rate(x + 0.5 * dt * k2, held, inflow);
        let k4 = self.rate(x + dt * k3, held, inflow);
        held[self.index] = x;
        let d = if self.walk > 0.0 {
            let v: f64 = StandardNormal.sample(&mut self.noise);
            self.walk * v
        } else {
            0.0
        };
        self.level = (x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4) + d).max(0.0);
    }
}

/// The levels of `tanks` (what every tank holds for its neighbours during a slot).
pub fn levels(tanks: &[Tank]) -> Vec<f64> {
    tanks.iter().map(|t| t.level).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::three_tank::ThreeTankParams;

    const QUIET: Noise = Noise { seed: 0, process_std: 0.0, measurement_std: 0.0 };

    fn tanks(p: &ThreeTankParams, kind: PlantKind, x: [f64; 3]) -> Vec<Tank> {
        let tp = p.tank_plant();
        let network = Arc::new(tp.network);
        let plant = p.plant().unwrap();
        (0..3).map(|i| Tank::new(i, &network, (kind, &plant, &tp.x_lin, &tp.u_lin), x[i], &QUIET, &[], 1e-3)).collect()
    }

    fn step_all(t: &mut [Tank], flows: [f64; 2]) {
        let mut held = levels(t);
        for (i, tank) in t.iter_mut().enumerate() {
            tank.step(1e-3, &mut held, flows.get(i).copied().unwrap_or(0.0));
        }
    }

    /// At the equilibrium with the holding flows nothing moves, in both physics.
    #[test]
    fn equilibrium_is_still() {
        let p = ThreeTankParams {
            linearise_at: crate::plant::three_tank::LinearisationPoint::Equilibrium,
            ..Default::default()
        };
        let lin = p.linearise();
        for kind in [PlantKind::Nonlinear, PlantKind::Linear] {
            let mut t = tanks(&p, kind, lin.x);
            for _ in 0..10_000 {
                step_all(&mut t, lin.u);
            }
            for (i, tank) in t.iter().enumerate() {
                assert!((tank.level - lin.x[i]).abs() < 1e-12, "{kind:?} tank {}: {}", i + 1, tank.level);
            }
        }
    }

    /// Tank 3 drifts at the thesis's x0 (not an equilibrium) at the Taylor constant's rate,
    /// up to the change of its own outflow within the slot: (A32 + A13) |dx3| / 2, about
    /// 6e-9 m/s for the 0.4 um it moves in 1 ms.
    #[test]
    fn tank3_drifts_at_the_taylor_constant() {
        let p = ThreeTankParams::default();
        let lin = p.linearise();
        let mut t = tanks(&p, PlantKind::Nonlinear, lin.x);
        step_all(&mut t, lin.u);
        let rate = (t[2].level - lin.x[2]) / 1e-3;
        assert!((rate - lin.affine[2]).abs() < 1e-8, "{rate} vs {}", lin.affine[2]);
    }

    /// The linear physics is (3.17) with the coefficients (3.18) and the Taylor constant,
    /// term for term: one Euler-sized check of each tank's rate off the linearisation point.
    #[test]
    fn linear_physics_is_3_17() {
        let p = ThreeTankParams::default();
        let l = p.linearise();
        let t = tanks(&p, PlantKind::Linear, l.x);
        let y = [0.31, 0.19, 0.26];
        let d = [y[0] - l.x[0], y[1] - l.x[1], y[2] - l.x[2]];
        let du = [1e-5, -2e-5];
        let want = [
            l.affine[0] + (-l.a13 * d[0] + l.a13 * d[2] + l.b * du[0]),
            l.affine[1] + (-(l.a2 + l.a32) * d[1] + l.a32 * d[2] + l.b * du[1]),
            l.affine[2] + (l.a13 * d[0] + l.a32 * d[1] - (l.a32 + l.a13) * d[2]),
        ];
        for (i, tank) in t.iter().enumerate() {
            let inflow = if i < 2 { l.u[i] + du[i] } else { 0.0 };
            let got = tank.rate(y[i], &mut y.clone(), inflow);
            assert!((got - want[i]).abs() <= 1e-15 * want[i].abs().max(1e-6), "tank {}: {got} vs {}", i + 1, want[i]);
        }
    }

    /// A tank reads only its neighbours' levels: what a tank node receives is enough to
    /// reproduce the co-simulation bit for bit.
    #[test]
    fn a_tank_reads_only_its_neighbours() {
        let p = ThreeTankParams::default();
        let network = p.tank_plant().network;
        for kind in [PlantKind::Nonlinear, PlantKind::Linear] {
            for i in 0..3 {
                let x = [0.31, 0.19, 0.26];
                let mut a = tanks(&p, kind, x).swap_remove(i);
                let mut b = a.clone();
                let mut garbage = [f64::NAN; 3];
                for n in network.neighbours(i) {
                    garbage[n] = x[n];
                }
                a.step(1e-3, &mut x.clone(), 1e-4);
                b.step(1e-3, &mut garbage, 1e-4);
                assert_eq!(a.level.to_bits(), b.level.to_bits(), "{kind:?} tank {}", i + 1);
            }
        }
    }
}
