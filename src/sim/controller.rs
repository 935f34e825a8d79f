//! The controllers of a closed loop: each input of the plant is driven by a law
//! ([`InputLaw`]), a discrete PI on one measured output or an open-loop profile. The
//! centralized MCU runs the laws of every input, a decentralized control station those of
//! its own sub-system's inputs ([`Controller`]).
//!
//! The PI is the thesis's (Section 6.1: `Kp = 5e-4`, `Ki = 0.5e-4` on the level of the tank
//! each pump feeds), one update per period from the unit-0 measurement:
//!
//! ```text
//!   e = r - y ,   u = sat(u_I + Kp e) ,   u_I += Ki T_period e   unless saturated
//! ```
//!
//! The integrator freezes while the output is saturated (anti-windup) and starts at the
//! input in force at the start ([`crate::plant::tanks::TankPlant::rest_flows`] for the
//! tanks: for the three-tank the flows that hold tanks 1 and 2 at their set points). The
//! command computed in period `k` is applied from the start of period `k+1` (synchronous
//! actuation at the period boundary: the instant at which every sub-system is sampled, so
//! the ZOH input of the lifted model is exact); a profile's value for period `k+1` is
//! issued at the same instant.

use super::loop_plant::LoopPlant;
use crate::plant::tanks::TankPlant;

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
    limits: (f64, f64),
    integrator: f64,
    dt: f64,
}

impl Pi {
    /// A loop with set point `r`, command `limits` (min, max), integrator starting at `u0`,
    /// updated every `dt` seconds.
    pub fn new(settings: PiSettings, setpoint: f64, limits: (f64, f64), u0: f64, dt: f64) -> Self {
        Pi { settings, setpoint, limits, integrator: u0, dt }
    }

    /// One update from the measured output; returns the saturated command.
    pub fn update(&mut self, y: f64) -> f64 {
        let e = self.setpoint - y;
        let raw = self.integrator + self.settings.kp * e;
        let u = raw.clamp(self.limits.0, self.limits.1);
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

/// How one input of the plant is driven.
#[derive(Debug, Clone, PartialEq)]
pub enum InputLaw {
    /// A PI loop on output row `row` of sub-system `subsystem`, its command within
    /// `limits` (min, max).
    Pi {
        /// Gains.
        settings: PiSettings,
        /// The sub-system measured (the one whose input this is).
        subsystem: usize,
        /// The row of its output `y_i`.
        row: usize,
        /// Set point of that output.
        setpoint: f64,
        /// Command limits (min, max).
        limits: (f64, f64),
    },
    /// Open loop: `(first period, value)` steps in period order, the first at period 0.
    Profile(Vec<(u64, f64)>),
}

impl InputLaw {
    /// The tanks' loops: one PI of `settings` per pump on the level of the tank it feeds,
    /// its set point from the operating point, its limits `[0, u_max]` (a pump cannot
    /// suck water out).
    pub fn tank_loops(settings: PiSettings, tanks: &TankPlant) -> Vec<InputLaw> {
        tanks
            .network
            .pumps
            .iter()
            .zip(&tanks.setpoints)
            .map(|(p, &setpoint)| InputLaw::Pi { settings, subsystem: p.tank, row: 0, setpoint, limits: (0.0, p.max) })
            .collect()
    }
}

/// The value of `steps` (an [`InputLaw::Profile`]'s) in period `k`: the last step begun
/// by then (0 before the first, which the loader puts at period 0).
fn profile_at(steps: &[(u64, f64)], k: u64) -> f64 {
    steps.iter().take_while(|(from, _)| *from <= k).last().map_or(0.0, |&(_, v)| v)
}

/// A law as it runs: a PI with the last good measurement of its output, or a profile.
#[derive(Debug, Clone)]
enum Law {
    Pi { pi: Pi, subsystem: usize, row: usize, last_measured: f64 },
    Profile(Vec<(u64, f64)>),
}

/// The laws of some of the plant's inputs, in input order: every input for the MCU, the
/// inputs of its own sub-system for a control station.
#[derive(Debug, Clone)]
pub struct Controller {
    laws: Vec<Law>,
}

impl Controller {
    /// The laws of `inputs` (indices into the plant's inputs) of plant `p`: the PIs'
    /// integrators at the initial command, their last measurement at the set point, one
    /// update per period.
    pub fn new(p: LoopPlant<'_>, inputs: impl IntoIterator<Item = usize>) -> Self {
        let dt = p.model.schedule.t_period;
        let laws = inputs
            .into_iter()
            .map(|k| match &p.inputs[k] {
                &InputLaw::Pi { settings, subsystem, row, setpoint, limits } => Law::Pi {
                    pi: Pi::new(settings, setpoint, limits, p.initial_command[k], dt),
                    subsystem,
                    row,
                    last_measured: setpoint,
                },
                InputLaw::Profile(steps) => Law::Profile(steps.clone()),
            })
            .collect();
        Controller { laws }
    }

    /// A good sample `y` (on time, finite) of output row `row` of sub-system `i`: the
    /// loops on that output keep it.
    pub fn measured(&mut self, i: usize, row: usize, y: f64) {
        for law in &mut self.laws {
            if let Law::Pi { subsystem, row: r, last_measured, .. } = law {
                if (*subsystem, *r) == (i, row) {
                    *last_measured = y;
                }
            }
        }
    }

    /// At unit 0 of period `k`: the command for period `k + 1`, per input driven.
    pub fn command(&mut self, k: u64) -> Vec<f64> {
        self.laws
            .iter_mut()
            .map(|law| match law {
                Law::Pi { pi, last_measured, .. } => pi.update(*last_measured),
                Law::Profile(steps) => profile_at(steps, k + 1),
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_at_set_point_and_freezes_when_saturated() {
        let mut pi = Pi::new(PiSettings::default(), 0.3, (0.0, 1e-4), 2e-5, 0.024);
        assert_eq!(pi.update(0.3), 2e-5);
        // Far below the set point: saturated at u_max, integrator frozen.
        assert_eq!(pi.update(0.0), 1e-4);
        assert_eq!(pi.integrator, 2e-5);
        // Small error: integrates by Ki T e.
        pi.update(0.29);
        assert!((pi.integrator - (2e-5 + 0.5e-4 * 0.024 * 0.01)).abs() < 1e-18);
    }
}
