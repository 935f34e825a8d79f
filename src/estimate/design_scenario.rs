//! A design scenario: the error model of Chapter 5 for a plant, schedule and residual
//! structure, and which design runs: Theorems 1-2 as printed ([`super::design::literal()`]),
//! the reformulation ([`super::design::design()`]) or the thesis's printed gains of Section
//! 6.3 as fixed input. [`crate::params::load_design_scenario`] reads one from the `design:`
//! section of a scenario file.

use super::design::{
    design, literal, DesignError, DesignSettings, FaultBufferModel, Gains, LiteralSettings, ThesisCase, Verification,
};
use super::periodic_norm::NormSettings;
use std::path::PathBuf;

/// Which design a scenario runs.
#[derive(Debug, Clone, PartialEq)]
pub enum DesignMethod {
    /// The reformulation (reading 9), with `P(j)` full (`reformulated`) or structured along
    /// the sub-systems (`structured`, [`DesignSettings::structure`]).
    Reformulated(DesignSettings),
    /// Theorems 1-2 as printed, with feasp.
    Literal(LiteralSettings),
    /// The thesis's printed gains of this case, verified exactly.
    Printed(ThesisCase),
}

impl DesignMethod {
    /// `reformulated`, `structured`, `literal` or `printed`.
    pub fn name(&self) -> &'static str {
        match self {
            DesignMethod::Reformulated(settings) => settings.structure.method(),
            DesignMethod::Literal(_) => "literal",
            DesignMethod::Printed(_) => "printed",
        }
    }
}

/// A loaded design scenario.
#[derive(Debug, Clone)]
pub struct DesignScenario {
    /// The scenario's name (the file stem unless given).
    pub name: String,
    /// The error model with the lifted fault buffer.
    pub model: FaultBufferModel,
    /// The thesis's case of Section 6.3 for a three-tank plant (sensor or pump faults and
    /// the residual structure), `None` for other plants.
    pub case: Option<ThesisCase>,
    /// What runs.
    pub method: DesignMethod,
    /// The plant file (resolved against the scenario's directory).
    pub plant_file: PathBuf,
    /// The schedule file, if any.
    pub schedule_file: Option<PathBuf>,
}

/// Gains ready to run in the observer, with their exact check.
#[derive(Debug, Clone, PartialEq)]
pub struct ObserverGains {
    /// `L(j)`, `V(j)` of (5.19).
    pub gains: Gains,
    /// Spectral radius and exact l2 gain of the error system (5.22) with these gains.
    pub verification: Verification,
    /// The `γ` the method stands for: certified (reformulated), as set (literal) or as the
    /// thesis claims (printed).
    pub gamma: Option<f64>,
}

impl DesignScenario {
    /// The thesis's printed gains of this scenario's case, checked exactly.
    ///
    /// # Errors
    /// [`DesignError::Gain`] if the plant is not the three-tank of a thesis case or the
    /// gains do not fit; [`DesignError::Norm`] from the check.
    pub fn printed_gains(&self) -> Result<ObserverGains, DesignError> {
        let case = self.case.ok_or_else(|| DesignError::Gain {
            unit: 0,
            detail: "the thesis printed gains only for the three-tank".to_string(),
        })?;
        let (l, v) = case.printed();
        let gains = self.model.gains_from_entries(&l, &v)?;
        let verification = self.model.verify(&gains, &NormSettings::default())?;
        Ok(ObserverGains { gains, verification, gamma: Some(case.claimed_gamma()) })
    }

    /// The gains of this scenario's method, for running the observer: the reformulated
    /// design, literal Theorems 1-2 (feasp's gains, whatever the solver said) or the
    /// printed gains.
    ///
    /// # Errors
    /// The design's [`DesignError`]s, e.g. an infeasible reformulation at a fixed `γ`.
    pub fn gains(&self) -> Result<ObserverGains, DesignError> {
        match &self.method {
            DesignMethod::Reformulated(settings) => {
                let d = design(&self.model, settings)?;
                Ok(ObserverGains { gains: d.gains, verification: d.verification, gamma: Some(d.gamma) })
            }
            DesignMethod::Literal(settings) => {
                let out = literal(&self.model, settings)?;
                Ok(ObserverGains { gains: out.gains, verification: out.verification, gamma: settings.gamma })
            }
            DesignMethod::Printed(_) => self.printed_gains(),
        }
    }
}
