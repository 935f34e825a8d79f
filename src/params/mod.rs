//! Every file the tools read: plant descriptions (`params/plants/`), schedules
//! (`params/schedules/`), scenarios and their design sections (`params/scenarios/`) and
//! fault files (`params/faults/`).
//!
//! Loading never panics on user input: every problem is an [`InputError`] naming the
//! file and the field (`plant.subsystems[1].b`, `schedule.scheduler.delays[0]`), with the
//! line and column where the YAML parser knows them.

mod design_file;
mod fault_file;
pub mod limits;
mod lti_scenario;
mod plant_file;
mod scenario_file;
mod schedule_file;

pub use design_file::load_design_scenario;
pub use fault_file::load_faults;
pub use plant_file::{load_plant, PlantDescription};
pub use scenario_file::{load_scenario, stated_faults, StatedFault};
pub use schedule_file::load_schedule;

use std::path::{Path, PathBuf};

/// A problem with an input file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}: {field}: {message}", file.display())]
pub struct InputError {
    /// The file.
    pub file: PathBuf,
    /// The field, as a path from the document root (`(file)` or `(yaml)` when the file
    /// cannot be read or parsed at all).
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl InputError {
    /// An error about `field` of `file`.
    pub fn new(file: &Path, field: impl Into<String>, message: impl std::fmt::Display) -> Self {
        InputError { file: file.to_path_buf(), field: field.into(), message: message.to_string() }
    }
}

/// Reads `path` and deserialises it as `T`, reporting the field path of the first error.
pub fn read_yaml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, InputError> {
    let text = std::fs::read_to_string(path).map_err(|e| InputError::new(path, "(file)", e))?;
    parse_yaml(path, &text)
}

pub(crate) fn parse_yaml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, InputError> {
    let de = serde_norway::Deserializer::from_str(text);
    serde_path_to_error::deserialize(de).map_err(|e| {
        let field = e.path().to_string();
        let field = if field == "." { "(yaml)".to_string() } else { field };
        InputError::new(path, field, e.into_inner())
    })
}

/// Loads a plant file and an optional schedule file and builds every model of Chapter 3.
/// Problems in the schedule itself are reported against `schedule` (or, with the default
/// schedule, against `plant`).
///
/// # Errors
/// An [`InputError`] naming the file and field.
pub fn load_model(
    plant: &Path,
    schedule: Option<&Path>,
) -> Result<(PlantDescription, crate::model::Model), InputError> {
    let description = load_plant(plant)?;
    let coupled = description.plant().map_err(|e| InputError::new(plant, format!("plant.{}", e.field()), e))?;
    let names: Vec<String> = coupled.subsystems().iter().map(|s| s.name.clone()).collect();
    let settings = match schedule {
        Some(path) => load_schedule(path, &names)?,
        None => crate::model::ModelSettings::default(),
    };
    let model = crate::model::Model::build(coupled, &settings).map_err(|e| {
        let file = schedule.unwrap_or(plant);
        let field = if schedule.is_some() { e.field() } else { format!("(default schedule) {}", e.field()) };
        InputError::new(file, field, e)
    })?;
    Ok((description, model))
}

/// A matrix as a row-major list of rows.
type Rows = Vec<Vec<f64>>;

/// Row-major rows -> matrix; ragged rows are an error naming `field`.
fn matrix(path: &Path, field: &str, rows: &Rows) -> Result<nalgebra::DMatrix<f64>, InputError> {
    let ncols = rows.first().map_or(0, Vec::len);
    if let Some((k, r)) = rows.iter().enumerate().find(|(_, r)| r.len() != ncols) {
        return Err(InputError::new(path, field, format!("row {k} has {} entries but row 0 has {ncols}", r.len())));
    }
    for (k, r) in rows.iter().enumerate() {
        limits::MATRIX_ENTRY.check_all(path, &format!("{field}[{k}]"), r)?;
    }
    Ok(nalgebra::DMatrix::from_fn(rows.len(), ncols, |r, c| rows[r][c]))
}

/// Looks a sub-system name up, naming `field` if it is unknown.
fn subsystem_index(path: &Path, field: &str, names: &[String], name: &str) -> Result<usize, InputError> {
    names.iter().position(|n| n == name).ok_or_else(|| {
        InputError::new(path, field, format!("no sub-system is named `{name}` (the plant has {names:?})"))
    })
}
