//! The modelling chain of Chapter 3 in one call: plant -> TDMA schedule -> lifted LP
//! model -> scheduler model -> integrated model.

use crate::periodic::integrated::{DelayedFault, IntegratedModel};
use crate::periodic::lifting::LiftedModel;
use crate::plant::CoupledPlant;
use crate::schedule::scheduler::{SchedulerModel, SchedulerSpec};
use crate::schedule::{Schedule, ScheduleError, TdmaSettings};

/// Everything a schedule file sets.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ModelSettings {
    /// Slot length, architecture, priorities, per-sub-system TDMA data.
    pub tdma: TdmaSettings,
    /// Delays, losses and the form of the scheduler model.
    pub scheduler: SchedulerSpec,
    /// How faults of delayed samples enter (3.26) (reading 5).
    pub delayed_fault: DelayedFault,
}

/// The models of Chapter 3 for one plant and schedule.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The continuous-time plant (3.6).
    pub plant: CoupledPlant,
    /// The TDMA schedule (3.1)-(3.5).
    pub schedule: Schedule,
    /// The lifted LP model (3.12).
    pub lifted: LiftedModel,
    /// The scheduler model (3.23).
    pub scheduler: SchedulerModel,
    /// The integrated model (3.26).
    pub integrated: IntegratedModel,
    /// The settings it was built with.
    pub settings: ModelSettings,
}

impl Model {
    /// Builds every model of Chapter 3 for `plant` under `settings`.
    ///
    /// # Errors
    /// A [`ScheduleError`] when the TDMA schedule is infeasible or a delay/loss entry is
    /// invalid.
    pub fn build(plant: CoupledPlant, settings: &ModelSettings) -> Result<Model, ScheduleError> {
        let names: Vec<String> = plant.subsystems().iter().map(|s| s.name.clone()).collect();
        let t_cyc: Vec<f64> = plant.subsystems().iter().map(|s| s.t_cyc).collect();
        let schedule = Schedule::build(&names, &t_cyc, &settings.tdma)?;
        let m: Vec<usize> = plant.subsystems().iter().map(|s| s.m()).collect();
        let q = plant.offsets(|s| s.q())[plant.len()];
        let scheduler = SchedulerModel::build(&schedule, &m, q, &settings.scheduler)?;
        Ok(Model::assemble(plant, schedule, scheduler, settings.clone()))
    }

    /// The lifted and integrated models of `plant` under `schedule` and `scheduler`.
    fn assemble(plant: CoupledPlant, schedule: Schedule, scheduler: SchedulerModel, settings: ModelSettings) -> Model {
        let lifted = LiftedModel::build(&plant, &schedule);
        let integrated = IntegratedModel::build(&plant, &lifted, &scheduler, settings.delayed_fault);
        Model { plant, schedule, lifted, scheduler, integrated, settings }
    }

    /// The models of another linearisation of the same plant (same sub-systems, rates,
    /// channels): the schedule and the scheduler model are kept, the lifted and the
    /// integrated model are rebuilt.
    pub fn with_plant(&self, plant: CoupledPlant) -> Model {
        Model::assemble(plant, self.schedule.clone(), self.scheduler.clone(), self.settings.clone())
    }
}
