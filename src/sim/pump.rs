//! A pump: the actuator a `pump{i}` node runs. It holds the last command it was given
//! and delivers that flow plus its actuator faults ((6.12)), never below zero (a pump
//! cannot suck water out); the command limits `u_max` are the controller's.

use super::faults::{Fault, FaultTarget};

/// A pump and the faults of its channel.
#[derive(Debug, Clone)]
pub struct Pump {
    faults: Vec<Fault>,
    /// The command in force (m^3/s).
    pub command: f64,
}

impl Pump {
    /// The pump of tank `tank` (0-based) with initial command `command` and the faults of
    /// its channel `tank{tank+1}.actuator` (others in `faults` are ignored).
    pub fn new(tank: usize, command: f64, faults: &[Fault]) -> Self {
        Pump { faults: faults.iter().filter(|f| f.target == FaultTarget::Actuator(tank)).cloned().collect(), command }
    }

    /// The flow delivered in period `k` (m^3/s).
    pub fn flow(&self, k: u64) -> f64 {
        (self.command + self.faults.iter().map(|f| f.at(k)).sum::<f64>()).max(0.0)
    }
}
