//! The operating point of the estimators' linear model (3.6): the state `x*`, output `y*`
//! and input `u*` the model's coordinates are deviations from, and the physical size of
//! one unit of each fault channel.
//!
//! A plant linearised from physics (the tanks) has its linearisation point here; a plant
//! given directly as LTI (`kind: coupled_lti`) is its own model, so its point is zero and
//! its fault channels are in their own units.

use super::CoupledPlant;
use nalgebra::DVector;

/// `x*`, `y*`, `u*` and the fault scales of one plant.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatingPoint {
    /// `x*_i`, per sub-system.
    pub x: Vec<DVector<f64>>,
    /// `y*_i`, per sub-system (`C_i x*_i` for a tank: its level).
    pub y: Vec<DVector<f64>>,
    /// `u*`, per input of the plant (the inputs of the sub-systems in sub-system order).
    pub u: Vec<f64>,
    /// Physical size of one unit of each fault channel, in channel order.
    pub fault_scales: Vec<f64>,
}

impl OperatingPoint {
    /// The zero point of a plant given as LTI: deviations are the plant's own coordinates
    /// and every fault channel is in its own units.
    pub fn zero(plant: &CoupledPlant) -> Self {
        let each = |size: fn(&super::Subsystem) -> usize| -> Vec<DVector<f64>> {
            plant.subsystems().iter().map(|s| DVector::zeros(size(s))).collect()
        };
        OperatingPoint {
            x: each(super::Subsystem::n),
            y: each(super::Subsystem::m),
            u: vec![0.0; plant.subsystems().iter().map(super::Subsystem::q).sum()],
            fault_scales: vec![1.0; plant.fault_channels().len()],
        }
    }
}
