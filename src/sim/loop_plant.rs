//! What every component of a closed-loop run is built on besides its own settings: the
//! models of Chapter 3 under the run's schedule, the tanks with their operating point, the
//! three-tank's parameters (for re-linearisation) and the initial levels. A
//! [`crate::sim::scenario::Scenario`] lends it ([`crate::sim::scenario::Scenario::plant`]);
//! the components take it with their own settings struct, which the scenario holds.

use crate::model::Model;
use crate::plant::tanks::TankPlant;
use crate::plant::three_tank::ThreeTankParams;

/// The plant side of a run, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct LoopPlant<'a> {
    /// The models of Chapter 3 (plant, schedule, scheduler, lifted and integrated models).
    pub model: &'a Model,
    /// The tanks, their pumps, the linearisation point and the set points.
    pub tanks: &'a TankPlant,
    /// The three-tank's parameters (`None` for a tank chain): what re-linearisation needs.
    pub three_tank: Option<&'a ThreeTankParams>,
    /// Initial levels (m, per tank).
    pub initial_levels: &'a [f64],
}

impl<'a> LoopPlant<'a> {
    /// The pump flows in force at the start, per pump ([`TankPlant::rest_flows`]: for the
    /// three-tank those that hold the tanks at the equilibrium of the set points); the PI's
    /// integrators start there too.
    pub fn initial_command(&self) -> &'a [f64] {
        &self.tanks.rest_flows
    }
}
