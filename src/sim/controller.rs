//! The thesis's discrete PI of one tank level (Section 6.1: `Kp = 5e-4`, `Ki = 0.5e-4`;
//! one loop per pump, on the level of the tank it feeds: tanks 1 and 2 of the three-tank),
//! one update per period from the unit-0 measurement. The centralized MCU runs every loop,
//! a decentralized control station its own tank's.
//!
//! ```text
//!   e = r - y ,   u = sat(u_I + Kp e) ,   u_I += Ki T_period e   unless saturated
//! ```
//!
//! The integrator freezes while the output is saturated (anti-windup) and starts at the
//! flows in force at the start ([`crate::plant::tanks::TankPlant::rest_flows`]: for the
//! three-tank those that hold tanks 1 and 2 at their set points). The command computed in period `k`
//! is applied from the start of period `k+1` (synchronous actuation at the period
//! boundary: the instant at which every sub-system is sampled, so the ZOH input of the
//! lifted model is exact).

use super::loop_plant::LoopPlant;

/// How the integral gain is scaled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntegralForm {
    /// `Ki` per second: `u_I += Ki T_period e`.
    #[default]
    PerSecond,
    /// `Ki` per controller update: `u_I += Ki e`.
    PerUpdate,
}

/// PI settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PiSettings {
    /// Proportional gain (m^2/s).
    pub kp: f64,
    /// Integral gain.
    pub ki: f64,
    /// Scaling of `ki`.
    pub integral: IntegralForm,
}

impl Default for PiSettings {
    fn default() -> Self {
        PiSettings { kp: 5e-4, ki: 0.5e-4, integral: IntegralForm::PerSecond }
    }
}

/// One PI loop.
#[derive(Debug, Clone)]
pub struct Pi {
    settings: PiSettings,
    setpoint: f64,
    u_max: f64,
    integrator: f64,
    dt: f64,
}

impl Pi {
    /// A loop with set point `r`, limit `u_max`, integrator starting at `u0`, updated
    /// every `dt` seconds.
    pub fn new(settings: PiSettings, setpoint: f64, u_max: f64, u0: f64, dt: f64) -> Self {
        Pi { settings, setpoint, u_max, integrator: u0, dt }
    }

    /// The loops of plant `p` with `settings`, one per pump (for the three-tank: of tanks 1
    /// and 2): set points from the operating point, the pump limits, integrators at the flows
    /// in force at the start, one update per period.
    pub fn loops(settings: PiSettings, p: LoopPlant<'_>) -> Vec<Pi> {
        let t = p.tanks;
        let u0 = p.initial_command();
        (0..t.pumps())
            .map(|k| Pi::new(settings, t.setpoints[k], t.network.pumps[k].max, u0[k], p.model.schedule.t_period))
            .collect()
    }

    /// One update from the measured level; returns the saturated command (m^3/s).
    pub fn update(&mut self, y: f64) -> f64 {
        let e = self.setpoint - y;
        let raw = self.integrator + self.settings.kp * e;
        let u = raw.clamp(0.0, self.u_max);
        if raw == u {
            let gain = match self.settings.integral {
                IntegralForm::PerSecond => self.settings.ki * self.dt,
                IntegralForm::PerUpdate => self.settings.ki,
            };
            self.integrator += gain * e;
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_at_set_point_and_freezes_when_saturated() {
        let mut pi = Pi::new(PiSettings::default(), 0.3, 1e-4, 2e-5, 0.024);
        assert_eq!(pi.update(0.3), 2e-5);
        // Far below the set point: saturated at u_max, integrator frozen.
        assert_eq!(pi.update(0.0), 1e-4);
        assert_eq!(pi.integrator, 2e-5);
        // Small error: integrates by Ki T e.
        pi.update(0.29);
        assert!((pi.integrator - (2e-5 + 0.5e-4 * 0.024 * 0.01)).abs() < 1e-18);
    }
}
