//! The physical three-tank as three co-simulated components, one per tank node.
//!
//! Tank `i` steps `S dx_i/dt = inflow_i - outflow_i(x_i, x_neighbours)` over one slot
//! with RK4, its neighbours' levels held at their values at the start of the slot (what a
//! tank node receives from its neighbours each slot). The step is at most one slot
//! (1 ms); the levels change by micrometres per slot, so the one-slot coupling lag is far
//! below the sensor noise.
//!
//! [`PlantKind::Linear`] replaces the Torricelli flows by the linearisation the
//! estimators use (3.17)-(3.18), with its Taylor constant, so estimator tests can
//! separate linearisation error from everything else.

use super::faults::{Fault, FaultTarget};
use super::scenario::{Noise, Scenario};
use crate::plant::three_tank::{Linearisation, ThreeTankParams};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// Which physics the tanks run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlantKind {
    /// Torricelli's law (the real plant).
    #[default]
    Nonlinear,
    /// The linearised model (3.17) about the estimator's linearisation point.
    Linear,
}

/// Which tanks tank `i` exchanges water with (pipes 1-3 and 3-2, Fig. 6.1): the levels a
/// tank node receives from its neighbours every slot.
pub const NEIGHBOURS: [&[usize]; 3] = [&[2], &[2], &[0, 1]];

/// One tank with its level sensor: the component a `tank{i}` node runs.
///
/// It owns its noise generator (stream `i + 1` of the scenario's seed), so a tank's
/// realisation does not depend on how many other components draw numbers, or in which
/// order: the in-process run and a run over DDS draw the same numbers.
#[derive(Debug, Clone)]
pub struct Tank {
    index: usize,
    params: ThreeTankParams,
    lin: Linearisation,
    kind: PlantKind,
    noise: ChaCha8Rng,
    /// Random-walk step per slot (m): `process_std sqrt(T_slot)`.
    walk: f64,
    measurement_std: f64,
    sensor_faults: Vec<Fault>,
    /// Level `x_i` (m).
    pub level: f64,
}

impl Tank {
    /// Tank `index` (0-based) at `level`, with the scenario's noise and the faults of its
    /// sensor (others in `faults` are ignored); `t_slot` is the integration step.
    pub fn new(
        index: usize,
        params: ThreeTankParams,
        kind: PlantKind,
        level: f64,
        noise: &Noise,
        faults: &[Fault],
        t_slot: f64,
    ) -> Self {
        let lin = params.linearise();
        let mut rng = ChaCha8Rng::seed_from_u64(noise.seed);
        rng.set_stream(index as u64 + 1);
        Tank {
            index,
            params,
            lin,
            kind,
            noise: rng,
            walk: noise.process_std * t_slot.sqrt(),
            measurement_std: noise.measurement_std,
            sensor_faults: faults.iter().filter(|f| f.target == FaultTarget::Sensor(index)).cloned().collect(),
            level,
        }
    }

    /// Tank `i` of a scenario at its initial level.
    pub fn of_scenario(i: usize, s: &Scenario) -> Self {
        Tank::new(i, s.params.clone(), s.plant_kind, s.initial_levels[i], &s.noise, &s.faults, s.model.schedule.t_slot)
    }

    /// The three tanks of a scenario at their initial levels.
    pub fn all(s: &Scenario) -> [Tank; 3] {
        std::array::from_fn(|i| Tank::of_scenario(i, s))
    }

    /// The sensor's reading in period `k`: level + measurement noise + sensor fault (m).
    pub fn sample(&mut self, k: u64) -> f64 {
        let v: f64 = StandardNormal.sample(&mut self.noise);
        self.level + self.measurement_std * v + self.sensor_faults.iter().map(|f| f.at(k)).sum::<f64>()
    }

    /// `dx_i/dt` (m/s) at own level `xi`, neighbour levels `held` (entry `i` ignored) and
    /// own inflow (m^3/s; tank 3 has no pump).
    fn rate(&self, xi: f64, held: [f64; 3], inflow: f64) -> f64 {
        let i = self.index;
        let mut y = held;
        y[i] = xi;
        let mut flows = [0.0; 2];
        if let Some(f) = flows.get_mut(i) {
            *f = inflow;
        }
        match self.kind {
            PlantKind::Nonlinear => self.params.rhs([y[0].max(0.0), y[1].max(0.0), y[2].max(0.0)], flows)[i],
            PlantKind::Linear => {
                let l = &self.lin;
                let d = [y[0] - l.x[0], y[1] - l.x[1], y[2] - l.x[2]];
                let du = flows.get(i).map_or(0.0, |f| f - l.u[i]);
                l.affine[i]
                    + match i {
                        0 => -l.a13 * d[0] + l.a13 * d[2] + l.b * du,
                        1 => -(l.a2 + l.a32) * d[1] + l.a32 * d[2] + l.b * du,
                        _ => l.a13 * d[0] + l.a32 * d[1] - (l.a32 + l.a13) * d[2],
                    }
            }
        }
    }

    /// One slot of length `dt`: RK4 with the neighbours' levels `held` at their values
    /// at the start of the slot (entries of tanks that are not [`NEIGHBOURS`] are not
    /// read), then the process noise's random-walk step.
    pub fn step(&mut self, dt: f64, held: [f64; 3], inflow: f64) {
        let x = self.level;
        let k1 = self.rate(x, held, inflow);
        let k2 = self.rate(x + 0.5 * dt * k1, held, inflow);
        let k3 = self.rate(x + 0.5 * dt * k2, held, inflow);
        let k4 = self.rate(x + dt * k3, held, inflow);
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
pub fn levels(tanks: &[Tank; 3]) -> [f64; 3] {
    std::array::from_fn(|i| tanks[i].level)
}

#[cfg(test)]
mod tests {
    use super::*;

    const QUIET: Noise = Noise { seed: 0, process_std: 0.0, measurement_std: 0.0 };

    fn tanks(p: &ThreeTankParams, kind: PlantKind, x: [f64; 3]) -> [Tank; 3] {
        std::array::from_fn(|i| Tank::new(i, p.clone(), kind, x[i], &QUIET, &[], 1e-3))
    }

    fn step_all(t: &mut [Tank; 3], flows: [f64; 2]) {
        let held = levels(t);
        for (i, tank) in t.iter_mut().enumerate() {
            tank.step(1e-3, held, flows.get(i).copied().unwrap_or(0.0));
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

    /// A tank reads only its neighbours' levels: what a tank node receives is enough to
    /// reproduce the co-simulation bit for bit.
    #[test]
    fn a_tank_reads_only_its_neighbours() {
        let p = ThreeTankParams::default();
        for kind in [PlantKind::Nonlinear, PlantKind::Linear] {
            for i in 0..3 {
                let x = [0.31, 0.19, 0.26];
                let mut a = Tank::new(i, p.clone(), kind, x[i], &QUIET, &[], 1e-3);
                let mut b = a.clone();
                let mut garbage = [f64::NAN; 3];
                for &n in NEIGHBOURS[i] {
                    garbage[n] = x[n];
                }
                a.step(1e-3, x, 1e-4);
                b.step(1e-3, garbage, 1e-4);
                assert_eq!(a.level.to_bits(), b.level.to_bits(), "{kind:?} tank {}", i + 1);
            }
        }
    }
}
