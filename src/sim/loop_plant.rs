//! What every component of a closed-loop run is built on besides its own settings: the
//! models of Chapter 3 under the run's schedule, the operating point of the estimators'
//! linear model, the law of every input with the command in force at the start, the
//! initial states, and the three-tank's parameters (for re-linearisation). A
//! [`crate::sim::scenario::Scenario`] lends it ([`crate::sim::scenario::Scenario::plant`]);
//! the components take it with their own settings struct, which the scenario holds.

use super::controller::InputLaw;
use crate::model::Model;
use crate::plant::operating_point::OperatingPoint;
use crate::plant::three_tank::ThreeTankParams;
use nalgebra::DVector;

/// The plant side of a run, borrowed.
#[derive(Debug, Clone, Copy)]
pub struct LoopPlant<'a> {
    /// The models of Chapter 3 (plant, schedule, scheduler, lifted and integrated models).
    pub model: &'a Model,
    /// `x*`, `y*`, `u*` and the fault scales of the estimators' model.
    pub point: &'a OperatingPoint,
    /// How each input of the plant is driven, in input order.
    pub inputs: &'a [InputLaw],
    /// The command in force at the start, per input (for the tanks the flows that hold the
    /// pumped tanks at their rest levels, [`crate::plant::tanks::TankPlant::rest_flows`]);
    /// the PI's integrators start there too.
    pub initial_command: &'a [f64],
    /// The state of each sub-system at the start (a tank's: its level, m).
    pub initial_states: &'a [DVector<f64>],
    /// The three-tank's parameters (`None` for any other plant): what re-linearisation
    /// needs.
    pub three_tank: Option<&'a ThreeTankParams>,
}

impl LoopPlant<'_> {
    /// The inputs of sub-system `i`, as indices into the plant's inputs.
    pub fn inputs_of(&self, i: usize) -> std::ops::Range<usize> {
        let q = self.model.plant.offsets(|s| s.q());
        q[i]..q[i + 1]
    }

    /// The lifted state of unit 0, `x(k, 0)`, of `states` (one per sub-system) in
    /// deviations from `x*`, as the estimators' initial estimate: every entry of the
    /// layout (3.13) reads its sub-system's state.
    pub fn lifted_deviation(&self, states: &[DVector<f64>]) -> DVector<f64> {
        let layout = &self.model.lifted.layout[0];
        let rows: Vec<f64> = layout
            .iter()
            .flat_map(|e| (&states[e.subsystem] - &self.point.x[e.subsystem]).data.as_vec().clone())
            .collect();
        DVector::from_vec(rows)
    }
}
