//! Fault files (`params/faults/*.yaml`): the topic-level injections of a run
//! ([`crate::sim::injection`]), one [`InjectionSpec`] per entry of `faults:`.

use super::{read_yaml, InputError};
use crate::sim::injection::{Injection, InjectionSpec};
use std::path::Path;

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FaultFile {
    faults: Vec<InjectionSpec>,
}

/// Loads a fault file.
///
/// # Errors
/// An [`InputError`] naming the file and the entry's field (`faults[2].magnitude`).
pub fn load_faults(path: &Path) -> Result<Vec<Injection>, InputError> {
    let file: FaultFile = read_yaml(path)?;
    file.faults
        .iter()
        .enumerate()
        .map(|(n, f)| f.build().map_err(|(field, m)| InputError::new(path, format!("faults[{n}].{field}"), m)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fault files of the repository load, and their windows are (6.1)/(6.12)'s periods.
    #[test]
    fn thesis_fault_files() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/faults");
        let sensor = load_faults(&dir.join("thesis_sensor.yaml")).unwrap();
        assert_eq!(sensor.len(), 3);
        assert_eq!((sensor[0].start_slot, sensor[0].end_slot), (8969 * 24, 13471 * 24));
        assert_eq!(sensor[2].magnitude, -0.05);
        let actuator = load_faults(&dir.join("thesis_actuator.yaml")).unwrap();
        assert!((actuator[0].magnitude + 0.2 * 1.2417e-4).abs() < 1e-12);
        assert!((actuator[1].magnitude + 0.3 * 1.2188e-4).abs() < 1e-12);
        assert_eq!(actuator[1].start_slot, 10169 * 24);
    }
}
