//! A scenario: plant, schedule, estimator, controller, noise, random loss and faults of one
//! closed-loop run, as [`crate::params::load_scenario`] reads it from a scenario file
//! (`params/scenarios/*.yaml`).
//!
//! The plant is a tank network (the three-tank, a chain), simulated with its Torricelli
//! physics, or a `coupled_lti` plant (3.6), simulated exactly as given ([`super::lti`]).
//! The estimator is centralized (`krein`, `krein_augmented`: Chapter 4, one MCU) or
//! decentralized (`observer`: Chapter 5, one control station per sub-system). An `observer`
//! scenario takes its gains from the `design:` section of the same file
//! ([`crate::estimate::design_scenario`]), so `wncs design` and `wncs simulate` read one
//! description of the observer.

use super::controller::InputLaw;
use super::faults::Fault;
use super::loop_plant::LoopPlant;
use super::mcu::EstimatorConfig;
use super::network::RandomLoss;
use super::station::{ObserverConfig, Station};
use super::tank::{Noise, PlantKind};
use crate::estimate::design::DesignError;
use crate::estimate::EstimatorKind;
use crate::model::Model;
use crate::params::limits;
use crate::params::InputError;
use crate::plant::operating_point::OperatingPoint;
use crate::plant::tanks::TankPlant;
use crate::plant::three_tank::ThreeTankParams;
use nalgebra::DVector;
use std::path::{Path, PathBuf};

/// The physics a run simulates.
#[derive(Debug, Clone)]
pub enum Physics {
    /// A tank network.
    Tanks {
        /// The tanks, their pumps and the linearisation point.
        tanks: Box<TankPlant>,
        /// The three-tank's parameters (`None` for a tank chain): what re-linearisation
        /// needs.
        three_tank: Option<ThreeTankParams>,
        /// Torricelli's law or the linearised model.
        kind: PlantKind,
    },
    /// The `coupled_lti` plant of the model itself (3.6), advanced exactly per slot.
    Lti,
}

/// The estimator a scenario runs.
#[derive(Debug, Clone)]
pub enum Estimator {
    /// Centralized: the MCU's Krein-space estimator.
    Krein(EstimatorConfig),
    /// Decentralized: the control stations' observers.
    Observer(Box<ObserverConfig>),
}

/// Choices the command line can make over a scenario file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Overrides {
    /// Run this estimator instead of the file's `estimator`.
    pub estimator: Option<EstimatorKind>,
    /// Observer: run the thesis's printed gains (Section 6.3) instead of the design
    /// section's method.
    pub printed_gains: bool,
}

impl Scenario {
    /// The plant side the components of the run are built on.
    pub fn plant(&self) -> LoopPlant<'_> {
        LoopPlant {
            model: &self.model,
            point: &self.point,
            inputs: &self.inputs,
            initial_command: &self.initial_command,
            initial_states: &self.initial_states,
            three_tank: match &self.physics {
                Physics::Tanks { three_tank, .. } => three_tank.as_ref(),
                Physics::Lti => None,
            },
        }
    }

    /// The tanks, for a tank plant.
    pub fn tanks(&self) -> Option<&TankPlant> {
        match &self.physics {
            Physics::Tanks { tanks, .. } => Some(tanks),
            Physics::Lti => None,
        }
    }

    /// Every output row at the start, `C_i x_i(0)` sub-system by sub-system (a tank's: its
    /// level).
    pub fn initial_outputs(&self) -> Vec<f64> {
        let subsystems = self.model.plant.subsystems().iter();
        subsystems
            .zip(&self.initial_states)
            .flat_map(|(x, x0)| (&x.c * x0).iter().copied().collect::<Vec<_>>())
            .collect()
    }

    /// The level each tank starts at (m), for a tank plant (whose sub-systems have one
    /// state each, the level).
    pub fn initial_levels(&self) -> Vec<f64> {
        self.initial_states.iter().map(|x| x[0]).collect()
    }

    /// Which estimator runs.
    pub fn estimator_kind(&self) -> EstimatorKind {
        match &self.estimator {
            Estimator::Krein(e) => e.kind,
            Estimator::Observer(_) => EstimatorKind::Observer,
        }
    }

    /// The true value in period `k` of each fault channel of `channels`: the sum of the
    /// scenario's faults on it (0 where none acts).
    pub fn true_faults(&self, channels: &[String], k: u64) -> Vec<f64> {
        channels.iter().map(|c| self.faults.iter().filter(|f| f.channel == *c).map(|f| f.at(k)).sum()).collect()
    }

    /// Runs the scenario for `periods` instead of the file's number (a command-line
    /// `--periods`, a launch file's `periods`), within [`limits::max_periods`]. Returns a
    /// warning for each fault window the new length cuts off: a shorter run is a
    /// deliberate choice, not an error (and one if the run ends within the warm-up).
    ///
    /// # Errors
    /// An [`InputError`] naming `file` and `field` for a length outside the range.
    pub fn run_for(&mut self, periods: u64, file: &Path, field: &str) -> Result<Vec<String>, InputError> {
        self.periods = limits::check_periods(file, field, periods, self.model.schedule.slots_per_period())?;
        let duration = periods as f64 * self.model.schedule.t_period;
        let warmup = (self.warmup >= duration).then(|| {
            format!(
                "{}: {field} = {periods} ({duration} s) ends within the warm-up of {} s: no fault-free figures",
                file.display(),
                self.warmup
            )
        });
        Ok(warmup
            .into_iter()
            .chain(self.faults.iter().filter(|f| f.end >= periods).map(|f| {
                format!(
                    "{}: {field} = {periods} cuts off the fault on {} (periods {}..={})",
                    file.display(),
                    f.channel,
                    f.start,
                    f.end
                )
            }))
            .collect())
    }

    /// The control stations of observer `o` on this scenario's plant, with its random loss
    /// ([`Station::all`]).
    ///
    /// # Errors
    /// As [`Station::all`].
    pub fn stations(&self, o: &ObserverConfig) -> Result<Vec<Station>, DesignError> {
        Station::all(self.plant(), o, &self.random_loss)
    }

    /// The `γ` of the estimator (the observer's: its method's, NaN if it has none).
    pub fn gamma(&self) -> f64 {
        match &self.estimator {
            Estimator::Krein(e) => e.gamma,
            Estimator::Observer(o) => o.gains.gamma.unwrap_or(f64::NAN),
        }
    }
}

/// A loaded scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name (file stem unless given).
    pub name: String,
    /// The scenario file.
    pub file: PathBuf,
    /// What is simulated.
    pub physics: Physics,
    /// Models of Chapter 3 under the scenario's schedule.
    pub model: Model,
    /// `x*`, `y*`, `u*` and the fault scales of the estimators' model.
    pub point: OperatingPoint,
    /// How each input is driven, in input order (a tank plant: a PI per pump).
    pub inputs: Vec<InputLaw>,
    /// The command in force at the start, per input.
    pub initial_command: Vec<f64>,
    /// Periods to run.
    pub periods: u64,
    /// The state of each sub-system at the start (a tank's level, m).
    pub initial_states: Vec<DVector<f64>>,
    /// Estimator.
    pub estimator: Estimator,
    /// Noise.
    pub noise: Noise,
    /// Random loss.
    pub random_loss: RandomLoss,
    /// Faults.
    pub faults: Vec<Fault>,
    /// Seconds at the start excluded from the fault-free statistics.
    pub warmup: f64,
}
