//! The thesis's discrete PI for tanks 1 and 2 (Section 6.1: `Kp = 5e-4`,
//! `Ki = 0.5e-4`), one update per period from the unit-0 measurements.
//!
//! ```text
//!   e = r - y ,   u = sat(u_I + Kp e) ,   u_I += Ki T_period e   unless saturated
//! ```
//!
//! The integrator freezes while the output is saturated (anti-windup) and starts at the
//! flows that hold tanks 1 and 2 at their set points. The command computed in period `k`
//! is applied from the start of period `k+1` (synchronous actuation at the period
//! boundary: the instant at which every sub-system is sampled, so the ZOH input of the
//! lifted model is exact).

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

/// The two PI loops.
#[derive(Debug, Clone)]
pub struct Pi {
    settings: PiSettings,
    setpoint: [f64; 2],
    u_max: [f64; 2],
    integrator: [f64; 2],
    dt: f64,
}

impl Pi {
    /// Loops with set points `r`, limits `u_max`, integrators starting at `u0`, updated
    /// every `dt` seconds.
    pub fn new(settings: PiSettings, setpoint: [f64; 2], u_max: [f64; 2], u0: [f64; 2], dt: f64) -> Self {
        Pi { settings, setpoint, u_max, integrator: u0, dt }
    }

    /// One update from the measured levels of tanks 1 and 2; returns the saturated
    /// command (m^3/s).
    pub fn update(&mut self, y: [f64; 2]) -> [f64; 2] {
        let mut u = [0.0; 2];
        for i in 0..2 {
            let e = self.setpoint[i] - y[i];
            let raw = self.integrator[i] + self.settings.kp * e;
            u[i] = raw.clamp(0.0, self.u_max[i]);
            if raw == u[i] {
                let gain = match self.settings.integral {
                    IntegralForm::PerSecond => self.settings.ki * self.dt,
                    IntegralForm::PerUpdate => self.settings.ki,
                };
                self.integrator[i] += gain * e;
            }
        }
        u
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_at_set_point_and_freezes_when_saturated() {
        let mut pi = Pi::new(PiSettings::default(), [0.3, 0.2], [1e-4, 1e-4], [2e-5, 5e-5], 0.024);
        assert_eq!(pi.update([0.3, 0.2]), [2e-5, 5e-5]);
        // Far below the set point: saturated at u_max, integrator frozen.
        assert_eq!(pi.update([0.0, 0.0]), [1e-4, 1e-4]);
        assert_eq!(pi.integrator, [2e-5, 5e-5]);
        // Small error: integrates by Ki T e.
        pi.update([0.29, 0.2]);
        assert!((pi.integrator[0] - (2e-5 + 0.5e-4 * 0.024 * 0.01)).abs() < 1e-18);
    }
}
