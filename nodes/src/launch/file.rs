//! The launch file (`launch_scripts/*.yaml`, `wncs launch FILE` of DESIGN.md section 6): its
//! schema, and [`Launch::load`], which reads it with the scenario and fault file it names,
//! applies the command line's [`Overrides`] and checks every field, naming the file and the
//! field of the first that is wrong.
//!
//! It stays in the node crate rather than in the library's `params`: the file describes a
//! [`Suite`], and its fault injector's topics are checked against that suite's topics
//! ([`Suite::proxiable`]) amid the file's other checks.

use crate::external::PlantSpec;
use crate::launch::ros_params::{Override, RosParams};
use crate::middleware::Middleware;
use crate::node::supervisor::SupervisorSettings;
use crate::security::{LaunchSecurity, Security};
use crate::suite::{Role, Suite};
use crate::Mode;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use wncs::params::{limits, read_yaml, InputError};
use wncs::params::{load_faults, load_scenario};
use wncs::sim::injection::Kind;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LaunchDoc {
    launch: LaunchSpec,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LaunchSpec {
    scenario: PathBuf,
    #[serde(default)]
    mode: Mode,
    periods: Option<u64>,
    #[serde(default)]
    composed: bool,
    #[serde(default)]
    intra_process: bool,
    #[serde(default)]
    start_delay_s: f64,
    realtime_priority: Option<u8>,
    #[serde(default = "default_ready_timeout_s")]
    ready_timeout_s: f64,
    fault_injector: Option<InjectorSpec>,
    #[serde(default)]
    supervisor: SupervisorSettings,
    /// The plant is not ours ([`crate::external`]).
    plant: Option<PlantSpec>,
    /// The run's id (the launcher picks one at random when there is none).
    run_id: Option<String>,
    /// Start even if writers of another run are on the run's topics.
    #[serde(default)]
    allow_foreign_writers: bool,
    /// A ROS 2 parameter file (`ros__parameters` layout), relative to the launch file.
    parameters: Option<PathBuf>,
    /// DDS Security: the keystore (relative to the launch file) and the strategy.
    security: Option<LaunchSecurity>,
    /// The middleware: `dds` (the default) or `zenoh` ([`crate::middleware`]).
    middleware: Option<Middleware>,
}

/// The longest run id.
const RUN_ID_MAX: usize = 64;

/// Checks a run id: 1 to [`RUN_ID_MAX`] ASCII letters, digits, `_` or `-`.
fn check_run_id(file: &Path, field: &str, id: &str) -> Result<String, InputError> {
    let ok =
        (1..=RUN_ID_MAX).contains(&id.len()) && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(id.to_string())
    } else {
        Err(InputError::new(file, field, format!("`{id}`: a run id is 1 to {RUN_ID_MAX} letters, digits, `_` or `-`")))
    }
}

fn default_ready_timeout_s() -> f64 {
    60.0
}

/// The launch file's `fault_injector:` block.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct InjectorSpec {
    /// Topics to proxy.
    topics: Vec<String>,
    /// A fault file (`params/faults/*.yaml`), relative to the launch file.
    faults: Option<PathBuf>,
}

/// A loaded launch file, with the command line's overrides applied.
#[derive(Debug, Clone)]
pub struct Launch {
    /// The launch file.
    pub file: PathBuf,
    /// The suite it describes.
    pub suite: Suite,
    /// Composition.
    pub composed: bool,
    /// Composed nodes hand their messages to each other in memory ([`crate::intra`]).
    pub intra_process: bool,
    /// Every node process runs under `SCHED_FIFO` at this priority ([`crate::priority`]).
    pub realtime_priority: Option<u8>,
    /// Supervisor settings (the launch file's, with the parameter overrides applied).
    pub supervisor: SupervisorSettings,
    /// The command line's parameter files and `-p` (for the launcher's children).
    pub ros_params: RosParams,
    /// What the launcher tells the user before it starts (fault windows that the run's
    /// length cuts off).
    pub warnings: Vec<String>,
}

/// Command-line overrides of a launch file.
#[derive(Debug, Clone, Default)]
pub struct Overrides {
    /// Clock mode.
    pub mode: Option<Mode>,
    /// Periods to run.
    pub periods: Option<u64>,
    /// Compose every node into one process.
    pub composed: bool,
    /// Compose, with intra-process delivery between the nodes.
    pub intra_process: bool,
    /// Seconds the clock waits before the first slot.
    pub start_delay_s: Option<f64>,
    /// `SCHED_FIFO` priority of the node processes.
    pub realtime_priority: Option<u8>,
    /// The nodes' log thresholds (`--ros-args --log-level`).
    pub log_levels: crate::log::LogLevels,
    /// The run's id.
    pub run_id: Option<String>,
    /// Start even if writers of another run are on the run's topics.
    pub allow_foreign_writers: bool,
    /// Parameter files and `-p` (`--ros-args --params-file`, `-p`).
    pub ros_params: RosParams,
    /// The middleware (`--middleware`).
    pub middleware: Option<Middleware>,
}

impl Launch {
    /// Gives the run a random id if neither the command line nor the file gave it one:
    /// what a process that starts a whole run does (the launcher, `composed`), before it
    /// hands the id to the nodes it starts.
    pub fn choose_run_id(&mut self) {
        if self.suite.run_id.is_empty() {
            self.suite.run_id = format!("{:016x}", rand::random::<u64>());
        }
    }

    /// Loads `file` and the scenario it names.
    ///
    /// # Errors
    /// [`InputError`] naming the file and field.
    pub fn load(file: &Path, o: &Overrides) -> Result<Launch, InputError> {
        let doc: LaunchDoc = read_yaml(file)?;
        let spec = doc.launch;
        let base = file.parent().unwrap_or(Path::new("."));
        let scenario_file = base.join(&spec.scenario);
        let mut scenario = load_scenario(&scenario_file, Default::default())?;
        let periods = match (o.periods, spec.periods) {
            (Some(p), _) => Some((p, "--periods")),
            (None, Some(p)) => Some((p, "launch.periods")),
            (None, None) => None,
        };
        let mut warnings = match periods {
            Some((p, field)) => scenario.run_for(p, file, field)?,
            None => Vec::new(),
        };
        let periods = scenario.periods;
        let sup = spec.supervisor;
        limits::ALARM_THRESHOLD.check(file, "launch.supervisor.sensor_threshold", sup.sensor_threshold)?;
        limits::ALARM_THRESHOLD.check(file, "launch.supervisor.actuator_threshold", sup.actuator_threshold)?;
        limits::PERSISTENCE.check(file, "launch.supervisor.persistence_s", sup.persistence_s)?;
        let delay = match o.start_delay_s {
            Some(d) => limits::START_DELAY.check(file, "--start-delay", d)?,
            None => limits::START_DELAY.check(file, "launch.start_delay_s", spec.start_delay_s)?,
        };
        let mode = o.mode.unwrap_or(spec.mode);
        let external = spec.plant.as_ref().map(|p| p.load(file, &scenario.model.plant)).transpose()?;
        if external.is_some() && mode == crate::Mode::Lockstep {
            let field = if o.mode.is_some() { "--mode" } else { "launch.mode" };
            return Err(InputError::new(
                file,
                field,
                "an external plant keeps its own time: it runs in `realtime` mode only (`wncs estimate --bag` for a \
                 recorded one)",
            ));
        }
        let mut suite = Suite::new(scenario, mode, periods);
        if let Some(plant) = external {
            suite = suite.with_external(plant);
        }
        suite.start_delay = std::time::Duration::from_secs_f64(delay);
        suite.log_levels = o.log_levels.clone();
        suite.run_id = match (&o.run_id, &spec.run_id) {
            (Some(id), _) => check_run_id(Path::new("(command line)"), "--run-id", id)?,
            (None, Some(id)) => check_run_id(file, "launch.run_id", id)?,
            (None, None) => String::new(),
        };
        suite.allow_foreign_writers = o.allow_foreign_writers || spec.allow_foreign_writers;
        let security = spec.security.map(|s| LaunchSecurity { keystore: base.join(&s.keystore), ..s });
        suite.security = Security::resolve(security.as_ref())?;
        limits::READY_TIMEOUT.check(file, "launch.ready_timeout_s", spec.ready_timeout_s)?;
        suite.ready_timeout = std::time::Duration::from_secs_f64(spec.ready_timeout_s);
        if let Some(inj) = spec.fault_injector {
            let injections = match &inj.faults {
                Some(f) => load_faults(&base.join(f))?,
                None => Vec::new(),
            };
            for (n, t) in inj.topics.iter().enumerate() {
                if inj.topics[..n].contains(t) {
                    return Err(InputError::new(
                        file,
                        format!("launch.fault_injector.topics[{n}]"),
                        format!("`{t}` is listed twice"),
                    ));
                }
                if !suite.proxiable(t) {
                    return Err(InputError::new(
                        file,
                        format!("launch.fault_injector.topics[{n}]"),
                        format!("`{t}` is not a data topic of the suite"),
                    ));
                }
            }
            let theta = suite.scenario.model.schedule.theta();
            if let Some(i) = injections.iter().find(|i| matches!(&i.kind, Kind::DropPattern(p) if p.len() != theta)) {
                return Err(InputError::new(
                    file,
                    "launch.fault_injector.faults",
                    format!("injection {}: the pattern needs {theta} entries, one per TDMA unit", i.name),
                ));
            }
            let end_slot = suite.end_slot;
            for i in injections.iter().filter(|i| i.start_slot >= end_slot) {
                let message = format!(
                    "injection {} starts at slot {}, after the run's last slot {}",
                    i.name,
                    i.start_slot,
                    end_slot - 1
                );
                match o.periods {
                    Some(_) => warnings.push(format!("{}: --periods cuts off {message}", file.display())),
                    None => return Err(InputError::new(file, "launch.fault_injector.faults", message)),
                }
            }
            if let Some(i) = injections.iter().find(|i| !inj.topics.contains(&i.topic)) {
                return Err(InputError::new(
                    file,
                    "launch.fault_injector.faults",
                    format!("injection {} acts on {}, which is not in `topics`", i.name, i.topic),
                ));
            }
            suite = suite.with_injector(inj.topics, injections);
        }
        if spec.intra_process && !spec.composed && !o.composed {
            return Err(InputError::new(
                file,
                "launch.intra_process",
                "needs `composed: true` (nodes of different processes share no memory)",
            ));
        }
        let realtime_priority = o.realtime_priority.or(spec.realtime_priority);
        if realtime_priority.is_some_and(|p| !crate::priority::PRIORITIES.contains(&p)) {
            let range = crate::priority::PRIORITIES;
            return Err(InputError::new(
                file,
                "launch.realtime_priority",
                format!("must be within {range:?} (SCHED_FIFO)"),
            ));
        }
        if let Some(clash) = suite
            .roles()
            .iter()
            .map(|&r| suite.node_name(r))
            .enumerate()
            .find_map(|(n, name)| suite.roles()[..n].iter().any(|&r| suite.node_name(r) == name).then_some(name))
        {
            return Err(InputError::new(
                file,
                "launch.scenario",
                format!("two nodes of the suite would be called `{clash}`: rename the plant's sub-system `{clash}`"),
            ));
        }
        let intra_process = o.intra_process || spec.intra_process;
        let composed = o.composed || spec.composed || intra_process;
        if composed && !intra_process && suite.security.is_some() {
            let field = if o.composed { "--composed" } else { "launch.composed" };
            return Err(InputError::new(
                file,
                field,
                "a composed suite under DDS Security needs intra-process delivery (`--intra-process`, \
                 `intra_process: true`): RustDDS 0.15.1 never delivers between the secured endpoints of one \
                 participant (docs/security.md)",
            ));
        }
        suite.middleware = choose_middleware(file, o.middleware, spec.middleware)?;
        if suite.middleware == Middleware::Zenoh {
            let intra_field = if o.intra_process { "--intra-process" } else { "launch.intra_process" };
            let refused = match (suite.security.is_some(), intra_process) {
                (true, _) => Some(("launch.security", "DDS Security secures DDS only: run a secured suite on `dds`")),
                (_, true) => Some((intra_field, "intra-process delivery is built on DDS here: use `dds`")),
                _ => None,
            };
            if let Some((field, why)) = refused {
                return Err(InputError::new(file, field, format!("with middleware zenoh: {why}")));
            }
        }
        let overrides = o.ros_params.overrides(spec.parameters.map(|p| base.join(p)).as_deref())?;
        let supervisor = apply_parameters(&suite, sup, &overrides)?;
        Ok(Launch {
            file: file.to_path_buf(),
            suite,
            composed,
            intra_process,
            realtime_priority,
            supervisor,
            ros_params: o.ros_params.clone(),
            warnings,
        })
    }
}

/// The run's middleware: `flag` (`--middleware`) if given, else `RMW_IMPLEMENTATION` if
/// set and not empty ([`Middleware::from_env`]), else the launch file's
/// `middleware` (`in_file`), else DDS.
///
/// # Errors
/// [`InputError`] naming where the choice came from: an `RMW_IMPLEMENTATION` that names no
/// middleware, or Zenoh in a build without the `zenoh` feature.
fn choose_middleware(
    file: &Path,
    flag: Option<Middleware>,
    in_file: Option<Middleware>,
) -> Result<Middleware, InputError> {
    let environment = Path::new("(environment)");
    let from_env = || Middleware::from_env().map_err(|e| InputError::new(environment, "RMW_IMPLEMENTATION", e));
    let (chosen, source, field) = match flag {
        Some(m) => (m, Path::new("(command line)"), "--middleware"),
        None => match from_env()? {
            Some(m) => (m, environment, "RMW_IMPLEMENTATION"),
            None => (in_file.unwrap_or_default(), file, "launch.middleware"),
        },
    };
    if chosen == Middleware::Zenoh && !cfg!(feature = "zenoh") {
        return Err(InputError::new(source, field, crate::middleware::NOT_BUILT));
    }
    Ok(chosen)
}

/// Applies `overrides` ([`crate::launch::ros_params`]) to the declared parameters of every
/// node of `suite` ([`crate::node::parameters`], the supervisor's from `supervisor`); the
/// supervisor's settings they give.
///
/// # Errors
/// [`InputError`] naming the override's file and key: a node not in the suite, a name no
/// node it is for declares, or a value the parameter refuses.
fn apply_parameters(
    suite: &Suite,
    supervisor: SupervisorSettings,
    overrides: &[Override],
) -> Result<SupervisorSettings, InputError> {
    let names: Vec<String> = suite.roles().iter().map(|&r| suite.node_name(r)).collect();
    if let Some(o) = overrides.iter().find(|o| o.node.as_ref().is_some_and(|n| !names.contains(n))) {
        return Err(o.error(format!(
            "the suite has no node `{}` (its nodes: {})",
            o.node.as_deref().unwrap_or(""),
            names.join(", ")
        )));
    }
    let mut applied = vec![false; overrides.len()];
    let mut settings = supervisor;
    for &role in suite.roles() {
        let name = suite.node_name(role);
        let params = crate::node::parameters(suite, role, &supervisor);
        for (o, applied) in overrides.iter().zip(applied.iter_mut()).filter(|(o, _)| o.is_for(&name)) {
            // `/**` is for the nodes that declare the name.
            if o.node.is_none() && params.get(&o.name).is_none() {
                continue;
            }
            params.override_with(&o.name, &o.value).map_err(|m| o.error(format!("{name}: {m}")))?;
            *applied = true;
        }
        if role == Role::Supervisor {
            settings = SupervisorSettings::from_params(&params);
        }
    }
    match overrides.iter().zip(&applied).find(|(_, a)| !**a) {
        Some((o, _)) => Err(o.error(format!("no node of the suite declares parameter '{}'", o.name))),
        None => Ok(settings),
    }
}
