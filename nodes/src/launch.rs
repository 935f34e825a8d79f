//! Launch files (`launch_scripts/*.yaml`) and the built-in launcher.
//!
//! ```yaml
//! launch:
//!   scenario: ../params/scenarios/centralized_sampling.yaml   # relative to this file
//!   mode: lockstep            # lockstep | realtime
//!   periods: 20000            # optional: the scenario's by default
//!   composed: false           # true: every node in one process, on one participant
//!   intra_process: false      # true (needs composed): nodes hand messages over in memory
//!   start_delay_s: 0          # wait before the first slot (for outside tools to attach)
//!   realtime_priority: 20     # optional: SCHED_FIFO 1..=99 and locked memory ([`crate::priority`])
//!   ready_timeout_s: 60       # the clock gives up on nodes not ready by then (a restart)
//!   supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}
//!   fault_injector:           # optional: proxy these topics (their producers write <topic>_raw)
//!     topics: [/tank2/level, /pump1/command]
//!     faults: ../params/faults/thesis_sensor.yaml   # optional: injections from the start
//! ```
//!
//! An `observer` scenario gives the decentralized suite (a control station `cs{i}` per tank, no
//! coordinator, no MCU); every process loads the scenario, so a scenario whose `design:`
//! solves LMIs (`method: reformulated`) solves them in each process at start-up.
//!
//! The launcher starts one process per node (`wncs-node node --launch FILE --node NAME`)
//! or one process with every node composed on one participant (`wncs-node composed
//! --launch FILE`), forwards their logs (stderr lines prefixed with the node's name,
//! stdout as is), stops everything cleanly on SIGINT/SIGTERM or when a node dies, naming
//! it, and starts a suite that did not start ([`NotReady`]) again.

use crate::intra::IntraProcess;
use crate::node::supervisor::SupervisorSettings;
use crate::node::Outcome;
use crate::runtime::NotReady;
use crate::suite::{Role, Suite};
use crate::{context, priority, runtime, Mode};
use anyhow::{anyhow, Context as _, Result};
use serde::Deserialize;
use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use wncs::params::load_faults;
use wncs::params::load_scenario;
use wncs::params::{limits, read_yaml, InputError};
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
    /// Supervisor settings.
    pub supervisor: SupervisorSettings,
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
}

impl Launch {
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
        let mut suite = Suite::new(scenario, o.mode.unwrap_or(spec.mode), periods);
        suite.start_delay = std::time::Duration::from_secs_f64(delay);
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
        let intra_process = o.intra_process || spec.intra_process;
        Ok(Launch {
            file: file.to_path_buf(),
            suite,
            composed: o.composed || spec.composed || intra_process,
            intra_process,
            realtime_priority,
            supervisor: sup,
            warnings,
        })
    }
}

impl Launch {
    /// Puts this process under the launch's realtime priority, if it has one
    /// ([`priority::set_realtime_priority`]): before the node creates its participant.
    fn enter_realtime_priority(&self) -> Result<()> {
        self.realtime_priority.map_or(Ok(()), priority::set_realtime_priority)
    }
}

/// Installs the SIGINT/SIGTERM handler that asks every node to stop.
pub fn handle_signals() -> Result<()> {
    ctrlc::set_handler(runtime::request_stop).context("installing the signal handler")
}

/// Runs one node of `launch` in this process on its own participant (under `SCHED_FIFO`
/// if the launch asks for a realtime priority).
pub fn run_node(launch: &Launch, role: Role, out: Option<&Path>) -> Result<Outcome> {
    launch.enter_realtime_priority()?;
    let context = context::context()?;
    smol::block_on(crate::node::run(&launch.suite, role, &context, None, launch.supervisor, out))
}

/// Runs every node of `launch` in this process (composition), one run per process at a
/// time (the watchdog below reads a process-wide flag), all on one participant as
/// ROS 2 composes nodes in one context (DESIGN.md section 4): the clock on a thread of its
/// own (its realtime pacing sleeps), the others on this one; every thread under
/// `SCHED_FIFO` if the launch asks for a realtime priority. A watchdog exits the process
/// with [`NotReady::EXIT_CODE`] if the clock has not started the run [`WATCHDOG_GRACE`]
/// after the launch file's `ready_timeout_s` (its wait is then blocked: RustDDS's start-up
/// deadlock), so that the launcher ([`run_processes`] with [`ChildSpec::composed`]) can
/// start it again.
pub fn run_composed(launch: &Launch, out: Option<&Path>) -> Result<Vec<(Role, Outcome)>> {
    let roles = launch.suite.roles();
    // The start-up watchdog: RustDDS's start-up deadlock would hold this process's one
    // participant, the clock's wait for readiness included, for ever.
    runtime::set_started(false);
    let (_running, ended) = mpsc::channel::<()>();
    let within = launch.suite.ready_timeout + WATCHDOG_GRACE;
    std::thread::spawn(move || {
        if watch_start(within, &ended) {
            eprintln!(
                "[launch] the composed suite did not start within {:.0} s and its clock is blocked (RustDDS's \
                 start-up deadlock, see runtime::NotReady): exiting with code {}",
                within.as_secs_f64(),
                NotReady::EXIT_CODE
            );
            std::process::exit(i32::from(NotReady::EXIT_CODE));
        }
    });
    launch.enter_realtime_priority()?;
    let context = context::context()?;
    let delivery = launch.intra_process.then(|| IntraProcess::new(&context));
    let intra = delivery.as_ref();
    let outcomes = std::thread::scope(|scope| {
        let clock = scope.spawn(|| {
            let r =
                smol::block_on(crate::node::run(&launch.suite, Role::Clock, &context, intra, launch.supervisor, out));
            if r.is_err() {
                runtime::request_stop();
            }
            r
        });
        let executor = smol::Executor::new();
        let tasks: Vec<_> = roles
            .iter()
            .filter(|&&r| r != Role::Clock)
            .map(|&role| {
                let fut = crate::node::run(&launch.suite, role, &context, intra, launch.supervisor, out);
                (role, fut)
            })
            .collect();
        let results: Vec<(Role, Result<Outcome>)> = smol::block_on(executor.run(async {
            let handles: Vec<_> = tasks
                .into_iter()
                .map(|(role, fut)| {
                    let h = executor.spawn(async move {
                        let r = fut.await;
                        if r.is_err() {
                            runtime::request_stop();
                        }
                        r
                    });
                    (role, h)
                })
                .collect();
            let mut results = Vec::new();
            for (role, h) in handles {
                results.push((role, h.await));
            }
            results
        }));
        let clock = clock.join().map_err(|_| anyhow!("the clock thread panicked"))?;
        let (mut outcomes, mut errors) = (Vec::new(), Vec::new());
        for (role, r) in std::iter::once((Role::Clock, clock)).chain(results) {
            match r {
                Ok(o) => outcomes.push((role, o)),
                Err(e) => errors.push(e.context(format!("node {}", role.name()))),
            }
        }
        // A node's failure stops the others, which then end `Stopped`: report the failure.
        match errors.iter().position(|e| e.downcast_ref::<runtime::Stopped>().is_none()) {
            Some(k) => Err(errors.swap_remove(k)),
            None if errors.is_empty() => Ok(outcomes),
            None => Err(errors.swap_remove(0)),
        }
    });
    if let Some(d) = &delivery {
        let c = d.counts();
        eprintln!(
            "[launch] intra-process: {} samples handed over in memory, {} of them also published on DDS \
             for readers outside the process (and alarms, always)",
            c.handed(),
            c.published()
        );
    }
    outcomes
}

/// How much longer than the launch file's `ready_timeout_s` [`run_composed`] waits for
/// the run to start before it takes the clock for blocked.
const WATCHDOG_GRACE: Duration = Duration::from_secs(10);

/// Waits until the clock has started the run ([`runtime::started`]) or `ended` is
/// dropped (the composed run is over); `true` if neither came `within`.
fn watch_start(within: Duration, ended: &mpsc::Receiver<()>) -> bool {
    let t0 = Instant::now();
    loop {
        match ended.recv_timeout(Duration::from_millis(100)) {
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            _ => return false,
        }
        if runtime::started() {
            return false;
        }
        if t0.elapsed() >= within {
            return true;
        }
    }
}

/// A child process the launcher starts: a node, or the whole suite composed.
#[derive(Debug, Clone)]
pub struct ChildSpec {
    /// Its name in the launcher's lines and failures (a node's name, or `composed`).
    pub name: String,
    /// What it is, for the launcher's messages (`node mcu`, `the composed suite`).
    pub what: String,
    /// Its arguments after the executable.
    pub args: Vec<OsString>,
    /// Whether its exit with [`NotReady::EXIT_CODE`] means the suite did not start (the
    /// clock, or the composed suite).
    pub starts_the_run: bool,
    /// Whether it writes the run's results when stopped (the supervisor, or the composed
    /// suite): it is given [`RESULTS_GRACE`] before it is killed.
    pub writes_results: bool,
}

impl ChildSpec {
    /// One process per node ([`node_args`]).
    pub fn per_node(launch: &Launch, out: Option<&Path>) -> Vec<ChildSpec> {
        launch
            .suite
            .roles()
            .iter()
            .map(|&role| ChildSpec {
                name: role.name(),
                what: format!("node {}", role.name()),
                args: node_args(launch, role, out),
                starts_the_run: role == Role::Clock,
                writes_results: role == Role::Supervisor,
            })
            .collect()
    }

    /// Every node in one process ([`composed_args`]).
    pub fn composed(launch: &Launch, out: Option<&Path>) -> Vec<ChildSpec> {
        vec![ChildSpec {
            name: "composed".into(),
            what: "the composed suite".into(),
            args: composed_args(launch, out),
            starts_the_run: true,
            writes_results: true,
        }]
    }
}

/// One child process of the launcher.
struct Proc {
    spec: ChildSpec,
    child: Child,
    status: Option<ExitStatus>,
}

enum Line {
    Out(String),
    Err(String, String),
}

/// A thread that sends every line of `from` to `to`, wrapped by `line`.
fn forward(
    from: impl std::io::Read + Send + 'static,
    to: mpsc::Sender<Line>,
    line: impl Fn(String) -> Line + Send + 'static,
) {
    std::thread::spawn(move || {
        for l in BufReader::new(from).lines().map_while(Result::ok) {
            let _ = to.send(line(l));
        }
    });
}

/// The arguments (after the executable `wncs-node`) of the process that runs `role`, as
/// [`run_processes`] starts it and `wncs-node launch FILE --list-nodes` prints it for other
/// launchers (`launch_scripts/*.launch.py`): the launch file, the node, the clock mode, the
/// periods and start delay resolved from the file and the overrides, and `--out` for the
/// supervisor.
pub fn node_args(launch: &Launch, role: Role, out: Option<&Path>) -> Vec<OsString> {
    let mut args: Vec<OsString> = vec!["node".into(), "--launch".into(), launch.file.clone().into()];
    args.extend(["--node".into(), role.name().into()]);
    args.extend(run_args(launch));
    if let (Some(o), Role::Supervisor) = (out, role) {
        args.extend(["--out".into(), o.as_os_str().to_owned()]);
    }
    args
}

/// The arguments of the process that runs every node of `launch` composed
/// (`wncs-node composed`, [`run_composed`]), resolved as [`node_args`] resolves them.
pub fn composed_args(launch: &Launch, out: Option<&Path>) -> Vec<OsString> {
    let mut args: Vec<OsString> = vec!["composed".into(), "--launch".into(), launch.file.clone().into()];
    args.extend(run_args(launch));
    if let Some(o) = out {
        args.extend(["--out".into(), o.as_os_str().to_owned()]);
    }
    if launch.intra_process {
        args.push("--intra-process".into());
    }
    args
}

/// The clock mode, the periods, the start delay and the realtime priority of `launch`, as
/// arguments.
fn run_args(launch: &Launch) -> Vec<OsString> {
    let periods = launch.suite.end_slot.div_ceil(launch.suite.slots_per_period());
    let delay = launch.suite.start_delay.as_secs_f64().to_string();
    let mut args: Vec<OsString> =
        ["--mode", launch.suite.mode.name(), "--periods", &periods.to_string(), "--start-delay", &delay]
            .map(Into::into)
            .into();
    if let Some(p) = launch.realtime_priority {
        args.extend(["--realtime-priority".into(), p.to_string().into()]);
    }
    args
}

/// Makes the process `cmd` starts get SIGTERM when its parent dies, even by SIGKILL
/// (Linux's `PR_SET_PDEATHSIG`), which stops a node cleanly: no child of a launcher or a
/// bench is left waiting for peers that are gone.
pub fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; the closure allocates nothing.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) == -1 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
}

/// How long a stopped child has to end before it is killed.
const STOP_GRACE: Duration = Duration::from_secs(5);
/// How long the child that writes the results (the supervisor, or the composed suite) has
/// to end when stopped: it writes the summary, trace and plots of the run so far.
const RESULTS_GRACE: Duration = Duration::from_secs(120);

/// How many times [`run_processes`] starts a suite whose clock found nodes not ready.
const START_ATTEMPTS: usize = 3;

/// Runs the suite as the child processes `children` of `exe` ([`ChildSpec::per_node`]:
/// one process per node, `exe node ...`; [`ChildSpec::composed`]: all in one, `exe
/// composed ...`); returns the names of the children that failed (empty: all exited 0).
/// `keep_going`: a child's death is reported but does not stop the others. A suite whose
/// clock (or composed process) exits with [`NotReady::EXIT_CODE`] (some node never became
/// ready, or the composed start-up watchdog fired: nothing has run yet) is stopped and
/// started again, up to [`START_ATTEMPTS`] times in all.
pub fn run_processes(exe: &Path, children: &[ChildSpec], keep_going: bool) -> Result<Vec<String>> {
    let mut attempt = 1;
    loop {
        let (failed, not_ready) = run_processes_once(exe, children, keep_going)?;
        if !not_ready || attempt == START_ATTEMPTS || runtime::stop_requested() {
            return Ok(failed);
        }
        attempt += 1;
        eprintln!(
            "[launch] the suite did not start (a node never became ready: RustDDS's start-up deadlock or \
             discovery limit, see runtime::NotReady): starting every node again, attempt {attempt} of \
             {START_ATTEMPTS}"
        );
    }
}

/// One start of [`run_processes`]: the failed children, and whether the clock (or the
/// composed suite) exited with [`NotReady::EXIT_CODE`] (then every child is stopped,
/// `keep_going` or not).
fn run_processes_once(exe: &Path, children: &[ChildSpec], keep_going: bool) -> Result<(Vec<String>, bool)> {
    let (tx, rx) = mpsc::channel::<Line>();
    let mut procs = Vec::new();
    for spec in children {
        let mut cmd = Command::new(exe);
        cmd.args(&spec.args);
        cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).stdin(Stdio::null());
        // No node outlives its launcher (a lockstep node would wait for its clock for ever).
        die_with_parent(&mut cmd);
        let mut child = cmd.spawn().with_context(|| format!("starting {} ({})", spec.name, exe.display()))?;
        if let Some(stdout) = child.stdout.take() {
            forward(stdout, tx.clone(), Line::Out);
        }
        if let Some(stderr) = child.stderr.take() {
            let name = spec.name.clone();
            forward(stderr, tx.clone(), move |l| Line::Err(name.clone(), l));
        }
        procs.push(Proc { spec: spec.clone(), child, status: None });
    }
    drop(tx);
    let mut failed = Vec::new();
    let mut not_ready = false;
    let mut stopping: Option<Instant> = None;
    loop {
        while let Ok(line) = rx.recv_timeout(Duration::from_millis(50)) {
            match line {
                Line::Out(l) => println!("{l}"),
                Line::Err(_, l) if l.starts_with('[') => eprintln!("{l}"),
                Line::Err(name, l) => eprintln!("[{name}] {l}"),
            }
        }
        for p in procs.iter_mut().filter(|p| p.status.is_none()) {
            if let Some(status) = p.child.try_wait()? {
                p.status = Some(status);
                if p.spec.starts_the_run && status.code() == Some(i32::from(NotReady::EXIT_CODE)) {
                    not_ready = true;
                    if stopping.is_none() {
                        failed.push(p.spec.name.clone());
                        stopping = Some(Instant::now());
                    }
                    continue;
                }
                // Ended by the stop the user asked for (SIGINT/SIGTERM: 130, or a signal):
                // not a failure.
                if runtime::stop_requested() && (status.code() == Some(130) || status.code().is_none()) {
                    continue;
                }
                // A child that ends while the launcher stops the others was stopped by it
                // (or lost its peers): only the one that died first is the failure.
                if !status.success() && stopping.is_none() {
                    eprintln!("[launch] {} died ({status})", p.spec.what);
                    failed.push(p.spec.name.clone());
                    if !keep_going {
                        stopping = Some(Instant::now());
                    }
                }
            }
        }
        if procs.iter().all(|p| p.status.is_some()) {
            break;
        }
        if runtime::stop_requested() && stopping.is_none() {
            eprintln!("[launch] stopping every node");
            stopping = Some(Instant::now());
        }
        if let Some(since) = stopping {
            for p in procs.iter_mut().filter(|p| p.status.is_none()) {
                // The child that writes the results gets longer: it streams the whole trace.
                let grace = if p.spec.writes_results { RESULTS_GRACE } else { STOP_GRACE };
                let signal = if since.elapsed() < grace { libc::SIGTERM } else { libc::SIGKILL };
                // SAFETY: kill(2) on the pid of a child we started and have not reaped.
                unsafe {
                    libc::kill(p.child.id() as libc::pid_t, signal);
                }
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    Ok((failed, not_ready))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn launch_file(name: &str, body: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("wncs-launch-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/noisy_short.yaml");
        let file = dir.join("launch.yaml");
        std::fs::write(&file, format!("launch:\n  scenario: {}\n{body}", scenario.display())).unwrap();
        file
    }

    /// The composed start-up watchdog fires when the run neither started nor ended in
    /// time, and not when either came.
    #[test]
    fn the_start_watchdog_fires_only_when_nothing_came() {
        runtime::set_started(false);
        let (running, ended) = mpsc::channel::<()>();
        let t0 = Instant::now();
        assert!(watch_start(Duration::from_millis(300), &ended));
        assert!(t0.elapsed() >= Duration::from_millis(300));
        runtime::set_started(true);
        assert!(!watch_start(Duration::from_secs(60), &ended));
        runtime::set_started(false);
        drop(running);
        assert!(!watch_start(Duration::from_secs(60), &ended));
    }

    /// Intra-process delivery is between nodes of one process: a launch file asking for it
    /// one process per node is refused, naming the field; the command line's
    /// `--intra-process` composes.
    #[test]
    fn intra_process_needs_composition() {
        let file = launch_file("intra", "  intra_process: true\n");
        let e = Launch::load(&file, &Overrides::default()).unwrap_err().to_string();
        assert!(e.contains("launch.intra_process") && e.contains(file.to_str().unwrap()), "{e}");
        let l = Launch::load(&file, &Overrides { composed: true, ..Default::default() }).unwrap();
        assert!(l.composed && l.intra_process);
        let plain = launch_file("plain", "");
        let l = Launch::load(&plain, &Overrides { intra_process: true, ..Default::default() }).unwrap();
        assert!(l.composed && l.intra_process);
        let l = Launch::load(&plain, &Overrides::default()).unwrap();
        assert!(!l.composed && !l.intra_process);
    }

    /// A realtime priority from the file or the command line (which wins) reaches every
    /// process's arguments; one outside SCHED_FIFO's 1..=99 is refused, naming the field.
    #[test]
    fn realtime_priority_is_checked_and_passed_on() {
        for bad in ["0", "100", "300", "-1"] {
            let file = launch_file(&format!("prio{bad}"), &format!("  realtime_priority: {bad}\n"));
            let e = Launch::load(&file, &Overrides::default()).unwrap_err().to_string();
            assert!(e.contains("realtime_priority") && e.contains(file.to_str().unwrap()), "{bad}: {e}");
        }
        let file = launch_file("prio", "  realtime_priority: 20\n");
        let args = |l: &Launch| {
            let a: Vec<String> = node_args(l, Role::Mcu, None).iter().map(|a| a.to_string_lossy().into()).collect();
            let c: Vec<String> = composed_args(l, None).iter().map(|a| a.to_string_lossy().into()).collect();
            (a.join(" "), c.join(" "))
        };
        let l = Launch::load(&file, &Overrides::default()).unwrap();
        assert_eq!(l.realtime_priority, Some(20));
        let (node, composed) = args(&l);
        assert!(node.contains("--realtime-priority 20") && composed.contains("--realtime-priority 20"), "{node}");
        let l = Launch::load(&file, &Overrides { realtime_priority: Some(5), ..Default::default() }).unwrap();
        assert!(args(&l).0.contains("--realtime-priority 5"));
        let l = Launch::load(&launch_file("noprio", ""), &Overrides::default()).unwrap();
        assert_eq!(l.realtime_priority, None);
        assert!(!args(&l).0.contains("--realtime-priority") && !args(&l).1.contains("--realtime-priority"));
    }
}
