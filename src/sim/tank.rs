//! The physical three-tank as three co-simulated components.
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

use crate::plant::three_tank::{Linearisation, ThreeTankParams};

/// Which physics the tanks run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PlantKind {
    /// Torricelli's law (the real plant).
    #[default]
    Nonlinear,
    /// The linearised model (3.17) about the estimator's linearisation point.
    Linear,
}

/// The three tanks.
#[derive(Debug, Clone)]
pub struct Tanks {
    params: ThreeTankParams,
    lin: Linearisation,
    kind: PlantKind,
    /// Levels `x1, x2, x3` (m).
    pub levels: [f64; 3],
}

impl Tanks {
    /// Tanks at `levels`.
    pub fn new(params: ThreeTankParams, kind: PlantKind, levels: [f64; 3]) -> Self {
        let lin = params.linearise();
        Tanks { params, lin, kind, levels }
    }

    /// `dx_i/dt` (m/s) of tank `i` at own level `xi`, neighbour levels `x` (entry `i`
    /// ignored) and inflow `flows = [u1, u2]` (m^3/s).
    fn rate(&self, i: usize, xi: f64, x: [f64; 3], flows: [f64; 2]) -> f64 {
        let mut y = x;
        y[i] = xi;
        match self.kind {
            PlantKind::Nonlinear => self.params.rhs([y[0].max(0.0), y[1].max(0.0), y[2].max(0.0)], flows)[i],
            PlantKind::Linear => {
                let l = &self.lin;
                let d = [y[0] - l.x[0], y[1] - l.x[1], y[2] - l.x[2]];
                let du = [flows[0] - l.u[0], flows[1] - l.u[1]];
                l.affine[i]
                    + match i {
                        0 => -l.a13 * d[0] + l.a13 * d[2] + l.b * du[0],
                        1 => -(l.a2 + l.a32) * d[1] + l.a32 * d[2] + l.b * du[1],
                        _ => l.a13 * d[0] + l.a32 * d[1] - (l.a32 + l.a13) * d[2],
                    }
            }
        }
    }

    /// One slot of length `dt`: every tank steps by RK4 with its neighbours held, then
    /// `disturbance[i]` (m) is added to level `i` (process noise `d`).
    pub fn step(&mut self, dt: f64, flows: [f64; 2], disturbance: [f64; 3]) {
        let held = self.levels;
        let mut next = held;
        for (i, slot) in next.iter_mut().enumerate() {
            let x = held[i];
            let k1 = self.rate(i, x, held, flows);
            let k2 = self.rate(i, x + 0.5 * dt * k1, held, flows);
            let k3 = self.rate(i, x + 0.5 * dt * k2, held, flows);
            let k4 = self.rate(i, x + dt * k3, held, flows);
            *slot = (x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4) + disturbance[i]).max(0.0);
        }
        self.levels = next;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At the equilibrium with the holding flows nothing moves, in both physics.
    #[test]
    fn equilibrium_is_still() {
        let p = ThreeTankParams {
            linearise_at: crate::plant::three_tank::LinearisationPoint::Equilibrium,
            ..Default::default()
        };
        let lin = p.linearise();
        for kind in [PlantKind::Nonlinear, PlantKind::Linear] {
            let mut t = Tanks::new(p.clone(), kind, lin.x);
            for _ in 0..10_000 {
                t.step(1e-3, lin.u, [0.0; 3]);
            }
            for i in 0..3 {
                assert!((t.levels[i] - lin.x[i]).abs() < 1e-12, "{kind:?} tank {}: {}", i + 1, t.levels[i]);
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
        let mut t = Tanks::new(p, PlantKind::Nonlinear, lin.x);
        t.step(1e-3, lin.u, [0.0; 3]);
        let rate = (t.levels[2] - lin.x[2]) / 1e-3;
        assert!((rate - lin.affine[2]).abs() < 1e-8, "{rate} vs {}", lin.affine[2]);
    }
}
