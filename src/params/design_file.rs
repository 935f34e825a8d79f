//! The `design:` section of a scenario file (`params/scenarios/decentralized_*.yaml`), read
//! by `wncs design` and by observer scenarios: the plant, schedule and residual structure of
//! Chapter 5 and the method ([`crate::estimate::design_scenario`]). Paths are relative to
//! the file.
//!
//! The same file can also hold a `scenario:` section (a closed-loop run of the observer
//! with these gains, [`crate::sim::scenario`]); this loader ignores it.
//!
//! ```yaml
//! design:
//!   plant: ../plants/three_tank.yaml
//!   schedule: ../schedules/sampling.yaml   # optional
//!   residuals: non_shared                  # non_shared (5.2) | shared (5.11)
//!   method: reformulated                   # reformulated | structured | literal | printed
//!   lyapunov: block_diagonal               # structured: block_diagonal | coupled (P(j) blocks)
//!   gamma: null                            # null: minimise (reformulated, structured, literal); a number: fixed
//!   spectral_radius: null                  # reformulated, structured: bound on rho of the error monodromy
//!   fault_scale: null                      # reformulated, structured: scale of the fault coordinates
//!   region: {alpha: 0.0, tau: 1.0}         # literal: D(alpha, tau) of (5.24); null leaves it out
//! ```

use super::{limits, load_model, read_yaml, InputError, PlantDescription};
use crate::estimate::design::{
    DesignSettings, FaultBufferModel, LiteralSettings, LyapunovStructure, Residuals, ThesisCase,
};
use crate::estimate::design_scenario::{DesignMethod, DesignScenario};
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    design: Spec,
    #[serde(default, rename = "scenario")]
    _scenario: Option<serde::de::IgnoredAny>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Spec {
    #[serde(default)]
    name: Option<String>,
    plant: PathBuf,
    #[serde(default)]
    schedule: Option<PathBuf>,
    residuals: ResidualsSpec,
    method: MethodSpec,
    #[serde(default)]
    lyapunov: Option<LyapunovSpec>,
    #[serde(default)]
    gamma: Option<f64>,
    #[serde(default)]
    spectral_radius: Option<f64>,
    #[serde(default)]
    fault_scale: Option<f64>,
    #[serde(default = "default_region")]
    region: Option<RegionSpec>,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum ResidualsSpec {
    NonShared,
    Shared,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum MethodSpec {
    Reformulated,
    Structured,
    Literal,
    Printed,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum LyapunovSpec {
    BlockDiagonal,
    Coupled,
}

#[derive(Deserialize, Clone, Copy)]
#[serde(deny_unknown_fields)]
struct RegionSpec {
    alpha: f64,
    tau: f64,
}

fn default_region() -> Option<RegionSpec> {
    Some(RegionSpec { alpha: 0.0, tau: 1.0 })
}

/// Loads a design scenario and builds its error model.
///
/// # Errors
/// An [`InputError`] naming the scenario file (or the plant/schedule file it refers to)
/// and the field for every invalid entry: unknown keys, a number outside its
/// [`limits`] range (`gamma`, `spectral_radius`, `fault_scale`, the region),
/// `method: printed` on a plant that is
/// not the three-tank, a plant without a fault channel.
pub fn load_design_scenario(path: &Path) -> Result<DesignScenario, InputError> {
    let spec: File = read_yaml(path)?;
    let s = spec.design;
    let dir = path.parent().unwrap_or(Path::new("."));
    let plant_file = dir.join(&s.plant);
    let schedule_file = s.schedule.as_ref().map(|f| dir.join(f));
    let (description, model) = load_model(&plant_file, schedule_file.as_deref())?;
    let residuals = match s.residuals {
        ResidualsSpec::NonShared => Residuals::NonShared,
        ResidualsSpec::Shared => Residuals::Shared,
    };
    let fault_model =
        FaultBufferModel::build(&model, residuals).map_err(|e| InputError::new(&plant_file, "plant.faults", e))?;
    let case = match &description {
        PlantDescription::ThreeTank(t) => Some(match (t.actuator_faults.is_some(), residuals) {
            (false, Residuals::NonShared) => ThesisCase::SensorNonShared,
            (false, Residuals::Shared) => ThesisCase::SensorShared,
            (true, Residuals::NonShared) => ThesisCase::ActuatorNonShared,
            (true, Residuals::Shared) => ThesisCase::ActuatorShared,
        }),
        PlantDescription::CoupledLti(_) | PlantDescription::TankChain(_) => None,
    };
    if let Some(g) = s.gamma {
        limits::GAMMA.check(path, "design.gamma", g)?;
    }
    if let Some(r) = s.spectral_radius {
        limits::SPECTRAL_RADIUS.check(path, "design.spectral_radius", r)?;
    }
    if let Some(f) = s.fault_scale {
        limits::FAULT_SCALE.check(path, "design.fault_scale", f)?;
    }
    if let Some(r) = s.region {
        limits::REGION_TAU.check(path, "design.region.tau", r.tau)?;
        limits::REGION_ALPHA.check(path, "design.region.alpha", r.alpha)?;
    }
    let structure = match (s.method, s.lyapunov) {
        (MethodSpec::Structured, None | Some(LyapunovSpec::BlockDiagonal)) => LyapunovStructure::BlockDiagonal,
        (MethodSpec::Structured, Some(LyapunovSpec::Coupled)) => LyapunovStructure::Coupled,
        (_, Some(_)) => {
            return Err(InputError::new(path, "design.lyapunov", "only `method: structured` takes it"));
        }
        (_, None) => LyapunovStructure::Full,
    };
    let method = match s.method {
        MethodSpec::Reformulated | MethodSpec::Structured => DesignMethod::Reformulated(DesignSettings {
            gamma: s.gamma,
            spectral_radius: s.spectral_radius,
            fault_scale: s.fault_scale,
            structure,
            ..DesignSettings::default()
        }),
        MethodSpec::Literal => DesignMethod::Literal(LiteralSettings {
            gamma: s.gamma.or(case.map(ThesisCase::claimed_gamma)),
            region: s.region.map(|r| (r.alpha, r.tau)),
            lmi: Default::default(),
        }),
        MethodSpec::Printed => DesignMethod::Printed(case.ok_or_else(|| {
            InputError::new(path, "design.method", "`printed` needs the three-tank plant (`kind: three_tank`)")
        })?),
    };
    let name =
        s.name.unwrap_or_else(|| path.file_stem().map_or_else(String::new, |n| n.to_string_lossy().into_owned()));
    Ok(DesignScenario { name, model: fault_model, case, method, plant_file, schedule_file })
}
