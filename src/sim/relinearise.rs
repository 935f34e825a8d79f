//! Re-linearisation at the estimated levels (the MCU's and every CS's): a component that
//! knows the estimated levels `x̂` (m, absolute) asks at the start of a period for the model
//! of the plant linearised there, and gets one when `x̂` has moved more than `δ` from the
//! point of its current model ([`ThreeTankParams::relinearised`]: the gains of the new point
//! and its Taylor constant, in the coordinates of the first linearisation, so the estimator's
//! state carries over). A point outside (3.18)'s flow directions keeps the current model.
//! The three-tank only: the scenario loader refuses `relinearise` for a tank chain.

use crate::model::Model;
use crate::plant::three_tank::ThreeTankParams;

/// The rule and its bookkeeping.
#[derive(Debug, Clone)]
pub struct Relineariser {
    /// `δ` (m).
    threshold: f64,
    /// Levels of the current model's linearisation (m).
    at: [f64; 3],
    params: ThreeTankParams,
    /// The scenario's model (schedule and scheduler model are kept by every rebuild).
    model: Model,
    count: u64,
}

impl Relineariser {
    /// For the three-tank `params` of a scenario's `model`, starting from its own
    /// linearisation.
    pub fn new(params: &ThreeTankParams, model: &Model, threshold: f64) -> Self {
        Relineariser { threshold, at: params.linearise().at, params: params.clone(), model: model.clone(), count: 0 }
    }

    /// The model linearised at `estimated` (m) if it has moved more than `δ` from the
    /// current point in some tank and the new point is usable; `None`: keep the model.
    /// The caller that takes the model says so with [`Self::adopt`].
    pub fn propose(&self, estimated: [f64; 3]) -> Option<Model> {
        if estimated.iter().zip(&self.at).all(|(e, a)| (e - a).abs() <= self.threshold) {
            return None;
        }
        let lin = self.params.relinearised(estimated)?;
        let plant = self.params.plant_of(&lin).ok()?;
        Some(self.model.with_plant(plant))
    }

    /// The model [`Self::propose`] gave at `estimated` is now in use.
    pub fn adopt(&mut self, estimated: [f64; 3]) {
        self.at = estimated;
        self.count += 1;
    }

    /// How many models were adopted.
    pub fn count(&self) -> u64 {
        self.count
    }
}
