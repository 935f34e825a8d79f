//! The fuzz targets of `cargo bench --bench fuzz` and of the regression test
//! `tests/fuzz_corpus.rs`: every parser of a user's file and the bag reader and recovery,
//! each run on one input (the files of one directory).
//!
//! An input is a list of `(file name, bytes)`; text files may say `@ROOT@` for the
//! repository, so that a seed (or a failure kept in `tests/data/fuzz/`) names the shipped
//! plant and schedule files wherever the repository is.

use std::path::{Path, PathBuf};
use wncs::params::load_faults;
use wncs::params::load_plant;
use wncs::params::load_scenario;
use wncs_nodes::launch::{Launch, Overrides};

/// What is fuzzed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Target {
    /// `params/plants/*.yaml` through `load_plant`.
    Plant,
    /// `params/scenarios/*.yaml` through `load_scenario`.
    Scenario,
    /// `launch_scripts/*.yaml` through `Launch::load`.
    Launch,
    /// `params/faults/*.yaml` through `load_faults`.
    Faults,
    /// A bag through `wncs_bag::info` and `Reader::open` with every message read.
    Bag,
    /// A bag through `wncs_bag::recover`, then read as [`Target::Bag`].
    Recover,
}

/// Every target, in the order the harness runs them.
pub const ALL: [Target; 6] =
    [Target::Plant, Target::Scenario, Target::Launch, Target::Faults, Target::Bag, Target::Recover];

impl Target {
    /// The name of its directory under `tests/data/fuzz/`.
    pub fn name(self) -> &'static str {
        match self {
            Target::Plant => "plant",
            Target::Scenario => "scenario",
            Target::Launch => "launch",
            Target::Faults => "faults",
            Target::Bag => "bag",
            Target::Recover => "recover",
        }
    }

    /// The name of the file a YAML target reads (`None`: a bag directory).
    fn file(self) -> Option<&'static str> {
        match self {
            Target::Plant => Some("plant.yaml"),
            Target::Scenario => Some("scenario.yaml"),
            Target::Launch => Some("launch.yaml"),
            Target::Faults => Some("faults.yaml"),
            Target::Bag | Target::Recover => None,
        }
    }
}

/// The files of one input.
pub type Input = Vec<(String, Vec<u8>)>;

/// The repository.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The real files a target starts from: every shipped file of its kind (relative paths
/// made `@ROOT@`-absolute), or the test bags.
pub fn seeds(target: Target) -> Vec<Input> {
    let root = root();
    // `up` is how the files of `dir` name the files above them, `to` what it stands for.
    let yaml = |dir: &str, up: &str, to: &str| -> Vec<Input> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(root.join(dir))
            .unwrap_or_else(|e| panic!("{dir}: {e}"))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
            .collect();
        files.sort();
        files
            .iter()
            .map(|p| {
                let text = std::fs::read_to_string(p).unwrap().replace(up, to);
                vec![(target.file().unwrap().to_string(), text.into_bytes())]
            })
            .collect()
    };
    match target {
        Target::Plant => yaml("params/plants", "\u{0}", ""),
        Target::Scenario => yaml("params/scenarios", "../", "@ROOT@/params/"),
        Target::Launch => yaml("launch_scripts", "../", "@ROOT@/"),
        Target::Faults => yaml("params/faults", "\u{0}", ""),
        // `recover` is for MCAP storage (a sqlite3 bag has its own journal).
        Target::Bag | Target::Recover => ["bag/tests/data/rosbags_mcap", "bag/tests/data/rosbags_sqlite3"]
            .iter()
            .filter(|d| target == Target::Bag || d.ends_with("mcap"))
            .map(|d| {
                let mut files: Input = std::fs::read_dir(root.join(d))
                    .unwrap()
                    .filter_map(|e| e.ok())
                    .map(|e| (e.file_name().to_string_lossy().into_owned(), std::fs::read(e.path()).unwrap()))
                    .collect();
                files.sort();
                files
            })
            .collect(),
    }
}

/// Writes `input` into `dir` (`@ROOT@` resolved in text files).
pub fn write(input: &Input, dir: &Path) {
    let root = root().canonicalize().unwrap();
    for (name, bytes) in input {
        let bytes = if name.ends_with(".yaml") {
            let text = String::from_utf8_lossy(bytes).replace("@ROOT@", &root.to_string_lossy());
            text.into_bytes()
        } else {
            bytes.clone()
        };
        std::fs::write(dir.join(name), bytes).unwrap();
    }
}

/// Runs `target` on the input written in `dir`: `Ok` or the error it reported (a
/// refusal is a good outcome; only a panic, a hang or an abort is a failure, and the
/// caller watches for those).
pub fn run(target: Target, dir: &Path) -> Result<(), String> {
    let file = target.file().map(|f| dir.join(f));
    let text = |e: &dyn std::fmt::Display| e.to_string();
    match target {
        Target::Plant => load_plant(&file.unwrap()).map(drop).map_err(|e| text(&e)),
        Target::Scenario => load_scenario(&file.unwrap(), Default::default()).map(drop).map_err(|e| text(&e)),
        Target::Launch => Launch::load(&file.unwrap(), &Overrides::default()).map(drop).map_err(|e| text(&e)),
        Target::Faults => load_faults(&file.unwrap()).map(drop).map_err(|e| text(&e)),
        Target::Bag => read_bag(dir),
        Target::Recover => {
            wncs_bag::recover(dir).map_err(|e| text(&e))?;
            read_bag(dir)
        }
    }
}

/// `info`, then every message of the bag through the reader.
fn read_bag(dir: &Path) -> Result<(), String> {
    wncs_bag::info(dir).map_err(|e| e.to_string())?;
    let reader = wncs_bag::Reader::open(dir).map_err(|e| e.to_string())?;
    let bytes: usize = reader.messages().map(|m| m.data.len()).sum();
    std::hint::black_box(bytes);
    Ok(())
}
