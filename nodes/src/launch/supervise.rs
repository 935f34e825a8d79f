//! The launcher's child processes: their command lines ([`node_args`], [`composed_args`]),
//! and [`run_processes`], which starts them, forwards their logs, stops them all when one
//! dies or on SIGINT/SIGTERM, and starts a suite that did not start (its clock's exit code
//! 3, DESIGN.md section 6) again.

use super::Launch;
use crate::runtime;
use crate::runtime::NotReady;
use crate::suite::Role;
use crate::Error;
use anyhow::{Context as _, Result};
use std::ffi::OsString;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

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
                name: launch.suite.node_name(role),
                what: format!("node {}", launch.suite.node_name(role)),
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
    args.extend(["--node".into(), launch.suite.node_name(role).into()]);
    args.extend(run_args(launch));
    if let (Some(o), Role::Supervisor) = (out, role) {
        args.extend(["--out".into(), o.as_os_str().to_owned()]);
    }
    args.extend(ros_args(launch));
    args
}

/// The `--ros-args` a child of `launch` gets: the log thresholds, parameter files and `-p`.
fn ros_args(launch: &Launch) -> Vec<OsString> {
    let mut args = launch.suite.log_levels.to_ros_args();
    args.extend(launch.ros_params.to_ros_args());
    if !args.is_empty() && args[0] != "--ros-args" {
        args.insert(0, "--ros-args".into());
    }
    args.into_iter().map(Into::into).collect()
}

/// The arguments of the process that runs every node of `launch` composed
/// (`wncs-node composed`, [`super::run_composed`]), resolved as [`node_args`] resolves them.
pub fn composed_args(launch: &Launch, out: Option<&Path>) -> Vec<OsString> {
    let mut args: Vec<OsString> = vec!["composed".into(), "--launch".into(), launch.file.clone().into()];
    args.extend(run_args(launch));
    if let Some(o) = out {
        args.extend(["--out".into(), o.as_os_str().to_owned()]);
    }
    if launch.intra_process {
        args.push("--intra-process".into());
    }
    args.extend(ros_args(launch));
    args
}

/// The clock mode, the periods, the start delay, the realtime priority, the run id,
/// whether writers of other runs are allowed and the middleware, of `launch`, as arguments.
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
    if !launch.suite.run_id.is_empty() {
        args.extend(["--run-id".into(), launch.suite.run_id.clone().into()]);
    }
    if launch.suite.allow_foreign_writers {
        args.push(ALLOW_FOREIGN_WRITERS.into());
    }
    args.extend(["--middleware".into(), launch.suite.middleware.name().into()]);
    args
}

/// The flag that lets the clock start beside writers of other runs.
const ALLOW_FOREIGN_WRITERS: &str = "--allow-foreign-writers";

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
/// started again, up to [`START_ATTEMPTS`] times in all; the clock of a later start allows
/// writers of other runs, since the processes of the start it replaces, killed, stay in
/// DDS discovery until their lease ends (their samples, if any, are still dropped). A clock
/// that refuses to start the run (exit code 2: [`crate::runtime::Refused`]) ends the launch
/// with [`Error::Refused`].
pub fn run_processes(exe: &Path, children: &[ChildSpec], keep_going: bool) -> Result<Vec<String>, Error> {
    let mut attempt = 1;
    let mut children = children.to_vec();
    loop {
        let ended = run_processes_once(exe, &children, keep_going)?;
        if let Some(what) = ended.refused {
            return Err(Error::Refused(crate::runtime::Refused(format!("{what} refused to start the run (above)"))));
        }
        if !ended.not_ready || attempt == START_ATTEMPTS || runtime::stop_requested() {
            return Ok(ended.failed);
        }
        attempt += 1;
        eprintln!(
            "[launch] the suite did not start (a node never became ready: RustDDS's start-up deadlock or \
             discovery limit, see runtime::NotReady): starting every node again, attempt {attempt} of \
             {START_ATTEMPTS}"
        );
        for c in children.iter_mut().filter(|c| c.starts_the_run && !c.args.iter().any(|a| a == ALLOW_FOREIGN_WRITERS))
        {
            // Before `--ros-args`, which takes the rest of the line.
            let at = c.args.iter().position(|a| a == "--ros-args").unwrap_or(c.args.len());
            c.args.insert(at, ALLOW_FOREIGN_WRITERS.into());
        }
    }
}

/// How one start of [`run_processes`] ended.
struct Ended {
    /// The children that failed, the first one first.
    failed: Vec<String>,
    /// The clock (or the composed suite) exited with [`NotReady::EXIT_CODE`] (then every
    /// child is stopped, `keep_going` or not).
    not_ready: bool,
    /// The clock (or the composed suite) refused to start the run (exit code 2): what it is.
    refused: Option<String>,
}

/// One start of [`run_processes`].
fn run_processes_once(exe: &Path, children: &[ChildSpec], keep_going: bool) -> Result<Ended> {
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
    let mut refused = None;
    let mut stopping: Option<Instant> = None;
    loop {
        // The children's lines for at most 50 ms: a child that never stops talking must not
        // keep the others' exits from being seen.
        let until = Instant::now() + Duration::from_millis(50);
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            match rx.recv_timeout(left) {
                Ok(Line::Out(l)) => println!("{l}"),
                Ok(Line::Err(_, l)) if l.starts_with('[') => eprintln!("{l}"),
                Ok(Line::Err(name, l)) => eprintln!("[{name}] {l}"),
                Err(_) => break,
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
                if p.spec.starts_the_run
                    && status.code() == Some(i32::from(Error::INPUT_EXIT_CODE))
                    && stopping.is_none()
                {
                    refused = Some(p.spec.what.clone());
                    failed.push(p.spec.name.clone());
                    stopping = Some(Instant::now());
                    continue;
                }
                // Ended by the stop the user asked for (SIGINT/SIGTERM: 130, or a signal):
                // not a failure.
                let stopped = Some(i32::from(Error::STOPPED_EXIT_CODE));
                if runtime::stop_requested() && (status.code() == stopped || status.code().is_none()) {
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
    Ok(Ended { failed, not_ready, refused })
}
