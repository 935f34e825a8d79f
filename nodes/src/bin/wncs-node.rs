//! `wncs-node`: the node suite's executable. `wncs launch` and `wncs demo` run it.
//!
//! ```text
//! wncs-node launch FILE [--mode lockstep|realtime] [--periods N] [--out DIR] [--start-delay S] [--composed]
//!                 [--intra-process] [--realtime-priority P] [--keep-going] [--list-nodes]
//! wncs-node node --launch FILE --node NAME [--mode ..] [--periods N] [--start-delay S] [--realtime-priority P]
//!                 [--out DIR]
//! wncs-node composed --launch FILE [--mode ..] [--periods N] [--start-delay S] [--realtime-priority P] [--out DIR]
//!                 [--intra-process]
//! wncs-node demo [--out DIR] [--mode ..] [--periods N] [--start-delay S] [--composed] [--realtime-priority P]
//! wncs-node record --launch FILE --out BAG [--topic REGEX].. [--duration S] [--max-bag-size BYTES] [--mode ..]
//! wncs-node replay-estimate --launch FILE BAG [--tolerance T]
//! wncs-node play BAG [--topic REGEX].. [--remap /from:=/to].. [--rate R] [--clock HZ] [--delay S]
//! wncs-node security create-keystore DIR
//! wncs-node security create-enclaves DIR --launch FILE [--days N]
//! ```
//! `launch`, `node`, `composed` and `demo` also take `--run-id ID` and `--allow-foreign-writers`
//! (run isolation, [`wncs_nodes::runtime::Members`]) and, last, `--ros-args --log-level
//! [NODE:=]LEVEL` (repeatable; [`wncs_nodes::log`]), which the launcher hands to its children.
//! Exit codes (DESIGN.md section 6), from [`wncs_nodes::Error::exit_code`] only: 0 ok; 1 a
//! node failed (for the launcher: a child, including a suite that did not start in three
//! starts), a replay differs from its recording, or another internal error; 2 bad input, a
//! flag or a file (the message names the file or `(command line)`, the field or flag, and
//! what it accepts; clap's own errors are 2 as well), or a run the clock refused to start
//! beside writers of another run; 3 the suite was not ready (the clock's
//! `node` process or `composed`: `NotReady::EXIT_CODE`, on which the launcher starts the
//! suite again); 130 stopped by SIGINT/SIGTERM.

use anyhow::anyhow;
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;
use wncs_nodes::launch::ros_params::RosParams;
use wncs_nodes::launch::{
    handle_signals, node_args, run_composed, run_node, run_processes, ChildSpec, Launch, Overrides,
};
use wncs_nodes::log::LogLevels;
use wncs_nodes::middleware::Middleware;
use wncs_nodes::recorder::RecordOptions;
use wncs_nodes::{Error, Mode};

#[derive(Parser)]
#[command(name = "wncs-node", version, about = "The wncs ROS 2 node suite over DDS")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Args, Clone)]
struct RunArgs {
    /// Clock mode (overrides the launch file).
    #[arg(long, value_enum)]
    mode: Option<Mode>,
    /// Periods to run (overrides the launch file and the scenario).
    #[arg(long)]
    periods: Option<u64>,
    /// Where the supervisor writes summary.json, trace.csv and plots.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Seconds the clock waits, once every node is ready, before the first slot.
    #[arg(long, value_name = "SECONDS")]
    start_delay: Option<f64>,
    /// Run every node process under SCHED_FIFO at this priority (1-99), its memory locked,
    /// as the ROS 2 realtime demos do (needs root or an rtprio limit; for realtime mode).
    #[arg(long, value_name = "PRIORITY", value_parser = realtime_priority)]
    realtime_priority: Option<u8>,
    /// The run's id (overrides the launch file's `run_id`; random by default): the nodes
    /// accept samples only from the writers of their own run.
    #[arg(long, value_name = "ID")]
    run_id: Option<String>,
    /// Start even if writers of another run (another suite, a player) are on the run's
    /// topics: their samples are dropped, counted and logged at WARN.
    #[arg(long)]
    allow_foreign_writers: bool,
    /// The middleware (overrides RMW_IMPLEMENTATION and the launch file's `middleware`):
    /// dds (the default) or zenoh (rmw_zenoh's protocol; peers of the host's router).
    #[arg(long, value_enum)]
    middleware: Option<Middleware>,
    /// ROS arguments, last on the line, as rcl takes them: `--log-level [NODE:=]LEVEL`
    /// (debug, info, warn, error, fatal), `--params-file FILE` (`ros__parameters`) and
    /// `-p [NODE:]NAME:=VALUE`, each repeatable; `-p` wins over the files.
    #[arg(long = "ros-args", num_args = 1.., allow_hyphen_values = true, value_name = "ARGS")]
    ros_args: Vec<String>,
}

/// `--realtime-priority`: one of [`wncs_nodes::priority::PRIORITIES`].
fn realtime_priority(v: &str) -> Result<u8, String> {
    let range = wncs_nodes::priority::PRIORITIES;
    v.parse().ok().filter(|p| range.contains(p)).ok_or_else(|| format!("must be within {range:?} (SCHED_FIFO)"))
}

impl RunArgs {
    /// What these options override in a launch file; the placement from the launch
    /// command.
    ///
    /// # Errors
    /// [`Error::Input`] for `--ros-args` other than `--log-level`, `--params-file` and `-p`.
    fn overrides(&self, placement: Placement) -> Result<Overrides, Error> {
        let (ros_params, rest) = RosParams::from_ros_args(&self.ros_args).map_err(|m| Error::flag("--ros-args", m))?;
        Ok(Overrides {
            mode: self.mode,
            periods: self.periods,
            composed: placement.composed,
            intra_process: placement.intra_process,
            start_delay_s: self.start_delay,
            realtime_priority: self.realtime_priority,
            run_id: self.run_id.clone(),
            allow_foreign_writers: self.allow_foreign_writers,
            middleware: self.middleware,
            log_levels: LogLevels::from_ros_args(&rest).map_err(|m| Error::flag("--ros-args", m))?,
            ros_params,
        })
    }
}

/// Where the nodes run, as the launch command asks.
#[derive(Args, Clone, Copy, Default)]
struct Placement {
    /// Every node in one process (the launcher's child), on one DDS participant.
    #[arg(long)]
    composed: bool,
    /// Composed (implies --composed), the nodes handing their messages to each other in
    /// memory instead of through DDS (rclcpp's use_intra_process_comms); outside readers
    /// still get them over DDS.
    #[arg(long)]
    intra_process: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Start the suite of a launch file (launch_scripts/*.yaml).
    Launch {
        /// The launch file.
        file: PathBuf,
        #[command(flatten)]
        run: RunArgs,
        #[command(flatten)]
        placement: Placement,
        /// A node's death is reported but does not stop the others.
        #[arg(long)]
        keep_going: bool,
        /// Print the nodes and each one's `wncs-node` arguments as JSON and exit (for
        /// other launchers: launch_scripts/*.launch.py).
        #[arg(long)]
        list_nodes: bool,
    },
    /// Run every node of a launch file in this process, on one DDS participant (what
    /// `launch --composed` starts as its child, and starts again when it exits with 3).
    Composed {
        /// The launch file.
        #[arg(long)]
        launch: PathBuf,
        #[command(flatten)]
        run: RunArgs,
        /// The nodes hand their messages to each other in memory.
        #[arg(long)]
        intra_process: bool,
    },
    /// Run one node of a launch file.
    Node {
        /// The launch file.
        #[arg(long)]
        launch: PathBuf,
        /// The node, as `wncs-node launch FILE --list-nodes` names them (clock, tank{i}, pump{p},
        /// coordinator1 and mcu or cs{i}, supervisor, fault_injector).
        #[arg(long)]
        node: String,
        #[command(flatten)]
        run: RunArgs,
    },
    /// Record the topics of a launch file's suite into a rosbag2 bag (MCAP), until
    /// SIGINT/SIGTERM or `--duration`.
    Record {
        /// The launch file whose suite is recorded.
        #[arg(long)]
        launch: PathBuf,
        /// The bag directory to create.
        #[arg(long, short)]
        out: PathBuf,
        /// Record the topics matching this regular expression (repeatable; default: all).
        #[arg(long = "topic", value_name = "REGEX")]
        topics: Vec<String>,
        /// Stop after this many seconds.
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
        /// Split the bag into files of at most this many bytes.
        #[arg(long, value_name = "BYTES")]
        max_bag_size: Option<u64>,
        /// Clock mode of the suite (its QoS depends on it).
        #[arg(long, value_enum)]
        mode: Option<Mode>,
    },
    /// Publish a bag's messages on DDS, paced by their log times (like `ros2 bag play`).
    Play {
        /// The bag (a directory or one .mcap/.db3 file).
        bag: PathBuf,
        /// Play the topics matching this regular expression (repeatable; default: all).
        #[arg(long = "topic", value_name = "REGEX")]
        topics: Vec<String>,
        /// Publish topic FROM as TO (repeatable).
        #[arg(long, value_name = "FROM:=TO")]
        remap: Vec<String>,
        /// Speed factor.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Publish /clock with the bag's time at this rate (Hz).
        #[arg(long, value_name = "HZ")]
        clock: Option<f64>,
        /// Seconds to wait after creating the publishers (discovery), before the first message.
        #[arg(long, default_value_t = 1.0)]
        delay: f64,
        /// The middleware (default: RMW_IMPLEMENTATION's, else dds).
        #[arg(long, value_enum)]
        middleware: Option<Middleware>,
    },
    /// A Zenoh router, as rmw_zenoh's `rmw_zenohd`: the host's nodes find each other
    /// through it, and routers connected to each other join hosts. Runs until SIGINT.
    Router {
        /// Endpoints to listen on (repeatable; default tcp/127.0.0.1:7447, every interface
        /// with ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; ZENOH_ROUTER_CONFIG_URI's file instead).
        #[arg(long, value_name = "ENDPOINT")]
        listen: Vec<String>,
        /// Routers to connect to (repeatable), e.g. tcp/192.168.1.2:7447.
        #[arg(long, value_name = "ENDPOINT")]
        connect: Vec<String>,
    },
    /// The estimators of an external-plant launch file on a rosbag2 bag of the user's own
    /// topics (no DDS), sampled on the bag's log times: summary.json, trace.csv and plots.
    Estimate {
        /// The bag (a directory or one .mcap/.db3 file).
        #[arg(long)]
        bag: PathBuf,
        /// The launch file with the external plant (`plant: external:`).
        #[arg(long)]
        launch: PathBuf,
        /// Write the outputs here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// The faults the plant had (YAML `faults: [{channel, value, start_s, end_s}]`,
        /// seconds from the run's start): the ground truth the summary scores against.
        #[arg(long)]
        truth: Option<PathBuf>,
        /// A fault the plant had, CHANNEL=VALUE@START..END (seconds; repeatable).
        #[arg(long = "fault", value_name = "CHANNEL=VALUE@START..END")]
        faults: Vec<String>,
    },
    /// Replay a bag's estimator inputs into fresh estimators (no DDS) and compare their
    /// outputs with the recorded ones; exit 1 if any differs by more than the tolerance.
    ReplayEstimate {
        /// The launch file of the recorded run (its scenario and estimator parameters).
        #[arg(long)]
        launch: PathBuf,
        /// The bag.
        bag: PathBuf,
        /// Largest accepted absolute difference.
        #[arg(long, default_value_t = 0.0)]
        tolerance: f64,
    },
    /// DDS Security: a keystore in SROS2's layout and the enclaves of a suite
    /// (docs/security.md).
    #[command(subcommand)]
    Security(SecurityCmd),
    /// The main job: the centralized three-tank with the thesis's sensor faults over DDS
    /// in lockstep (launch_scripts/demo.yaml); writes out/demo.
    Demo {
        #[command(flatten)]
        run: RunArgs,
        /// Every node in one process (the launcher's child), on one DDS participant.
        #[arg(long)]
        composed: bool,
    },
}

#[derive(Subcommand)]
enum SecurityCmd {
    /// Create a keystore: a CA (identity and permissions CA alike) and the governance,
    /// signed.
    CreateKeystore {
        /// The keystore directory (created; must not be a keystore already).
        dir: PathBuf,
    },
    /// Create, in a keystore, the enclaves of a launch file's suite: one per node
    /// (`/<node>`), `/composed`, `/operator` and `/recorder`, with permissions from the
    /// suite's topic table (existing ones are replaced).
    CreateEnclaves {
        /// The keystore directory.
        dir: PathBuf,
        /// The launch file.
        #[arg(long)]
        launch: PathBuf,
        /// Days the certificates and permissions are valid.
        #[arg(long, default_value_t = 365)]
        days: u32,
    },
}

#[cfg(feature = "security")]
fn security(c: &SecurityCmd) -> Result<(), Error> {
    use wncs_nodes::security::keystore::{Keystore, Validity};
    use wncs_nodes::security::policy::Grant;
    match c {
        SecurityCmd::CreateKeystore { dir } => {
            Keystore::create(dir).map_err(|e| Error::flag("DIR", format!("{e:#}")))?;
            println!("created keystore {}", dir.display());
        }
        SecurityCmd::CreateEnclaves { dir, launch, days } => {
            if *days == 0 {
                return Err(Error::flag("--days", "must be at least 1"));
            }
            let l = Launch::load(launch, &Overrides::default())?;
            let keystore = Keystore::open(dir).map_err(|e| Error::flag("DIR", format!("{e:#}")))?;
            for grant in Grant::all(&l.suite) {
                let at = keystore.create_enclave(&grant, Validity::days(*days))?;
                println!("created enclave {} in {}", grant.enclave, at.display());
            }
        }
    }
    Ok(())
}

#[cfg(not(feature = "security"))]
fn security(_: &SecurityCmd) -> Result<(), Error> {
    Err(Error::flag("security", "this wncs-node was built without the `security` feature"))
}

/// The demo's launch file: next to the sources this binary was built from, else in the
/// working directory.
fn demo_launch_file() -> PathBuf {
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../launch_scripts/demo.yaml");
    if built.exists() {
        built
    } else {
        PathBuf::from("launch_scripts/demo.yaml")
    }
}

fn launch(file: &Path, run: &RunArgs, placement: Placement, keep_going: bool) -> Result<(), Error> {
    let mut l = Launch::load(file, &run.overrides(placement)?)?;
    l.choose_run_id();
    for warning in &l.warnings {
        eprintln!("[launch] warning: {warning}");
    }
    let out = run.out.as_deref();
    let started = Instant::now();
    let periods = l.suite.end_slot / l.suite.slots_per_period();
    eprintln!(
        "[launch] {}: run {}, {} nodes, {:?}, {} periods ({:.0} s of plant time), {}, over {}",
        file.display(),
        l.suite.run_id,
        l.suite.roles().len(),
        l.suite.mode,
        periods,
        periods as f64 * l.suite.t_period(),
        match (l.composed, l.intra_process) {
            (true, true) => "composed in one process on one participant, intra-process delivery",
            (true, false) => "composed in one process on one participant",
            _ => "one process per node",
        },
        l.suite.middleware.name(),
    );
    let _router = launch_router(&l)?;
    if let Some(p) = l.realtime_priority {
        let note = match l.suite.mode {
            Mode::Realtime => "",
            Mode::Lockstep => " (lockstep gains nothing from it: it is for realtime mode)",
        };
        eprintln!("[launch] every node process under SCHED_FIFO {p}, memory locked{note}");
    }
    if let Some(dir) = out {
        // An earlier run's summary must not pass for this run's (wncs::report::mark_failed).
        match std::fs::remove_file(dir.join("summary.json")) {
            // Nothing there (or no directory yet: the supervisor reports a bad `--out`).
            Err(e) if !matches!(e.kind(), std::io::ErrorKind::NotFound | std::io::ErrorKind::NotADirectory) => {
                return Err(anyhow!("--out {}: removing the last run's summary.json: {e}", dir.display()).into())
            }
            _ => {}
        }
    }
    let children = if l.composed { ChildSpec::composed(&l, out) } else { ChildSpec::per_node(&l, out) };
    let failed = run_processes(&std::env::current_exe().map_err(anyhow::Error::from)?, &children, keep_going)?;
    if let (Some(dir), Some(first)) = (out, failed.first()) {
        let reason = format!("{} died", children.iter().find(|c| c.name == *first).map_or(first.as_str(), |c| &c.what));
        match wncs::report::mark_failed(dir, first, &reason) {
            Ok(true) => {
                eprintln!("[launch] {}: the results so far, marked incomplete", dir.join("summary.json").display())
            }
            Ok(false) => eprintln!(
                "[launch] the supervisor wrote no results; {} says only that {reason}",
                dir.join("summary.json").display()
            ),
            Err(e) => eprintln!("[launch] {e}"),
        }
    }
    if !failed.is_empty() {
        return Err(Error::NodesFailed(failed));
    }
    if wncs_nodes::runtime::stop_requested() {
        return Err(Error::Stopped);
    }
    eprintln!("[launch] done in {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

/// `composed`: every node of `file` in this process.
fn composed(file: &Path, run: &RunArgs, intra_process: bool) -> Result<(), Error> {
    let mut l = Launch::load(file, &run.overrides(Placement { composed: true, intra_process })?)?;
    l.choose_run_id();
    let outcomes = run_composed(&l, run.out.as_deref())?;
    for c in outcomes.into_iter().filter_map(|(_, o)| o.clock) {
        eprintln!("{}", c.describe(l.suite.t_slot()));
    }
    if wncs_nodes::runtime::stop_requested() {
        return Err(Error::Stopped);
    }
    Ok(())
}

/// `launch FILE --list-nodes`: `{"launch": FILE, "nodes": [{"name", "args"}]}` on stdout,
/// one entry per node of the suite in start order, `args` as [`node_args`] gives them.
fn list_nodes(file: &Path, run: &RunArgs) -> Result<(), Error> {
    let mut l = Launch::load(file, &run.overrides(Placement::default())?)?;
    l.choose_run_id();
    let nodes = l
        .suite
        .roles()
        .iter()
        .map(|&role| {
            let args = node_args(&l, role, run.out.as_deref())
                .into_iter()
                .map(|a| {
                    a.into_string().map_err(|a| {
                        Error::flag("--list-nodes", format!("{}: not UTF-8, cannot be listed as JSON", a.display()))
                    })
                })
                .collect::<Result<Vec<String>, Error>>()?;
            Ok(serde_json::json!({ "name": l.suite.node_name(role), "args": args }))
        })
        .collect::<Result<Vec<_>, Error>>()?;
    println!("{}", serde_json::json!({ "launch": file, "nodes": nodes }));
    Ok(())
}

fn node(file: &Path, name: &str, run: &RunArgs) -> Result<(), Error> {
    let l = Launch::load(file, &run.overrides(Placement::default())?)?;
    let role = l.suite.role(name).ok_or_else(|| Error::flag("--node", format!("no node `{name}`")))?;
    let outcome = run_node(&l, role, run.out.as_deref())?;
    if let Some(c) = outcome.clock {
        eprintln!("{}", c.describe(l.suite.t_slot()));
    }
    Ok(())
}

/// The `--topic` regular expressions; a bad one is bad input naming the option.
fn topic_patterns(topics: &[String]) -> Result<Vec<regex::Regex>, Error> {
    topics.iter().map(|t| regex::Regex::new(t).map_err(|e| Error::flag("--topic", e))).collect()
}

fn record(
    file: &Path,
    out: &Path,
    topics: &[String],
    duration: Option<f64>,
    max_bag_size: Option<u64>,
    mode: Option<Mode>,
) -> Result<(), Error> {
    let topics = topic_patterns(topics)?;
    let duration = match duration {
        Some(d) if !(d.is_finite() && d > 0.0) => return Err(Error::flag("--duration", "must be > 0 seconds")),
        d => d.map(std::time::Duration::from_secs_f64),
    };
    if max_bag_size == Some(0) {
        return Err(Error::flag("--max-bag-size", "must be > 0 bytes"));
    }
    let l = Launch::load(file, &Overrides { mode, ..Default::default() })?;
    let options = RecordOptions { topics, max_bag_size, duration };
    let info = wncs_nodes::recorder::record(&l.suite, out, &options)?;
    eprintln!("{info}");
    Ok(())
}

/// The router a Zenoh run's nodes find each other through, started in this process unless
/// one answers on the host's router address ([`wncs_nodes::middleware::zenoh::ensure_router`]);
/// kept until the run is over.
#[cfg(feature = "zenoh")]
fn launch_router(l: &Launch) -> Result<Option<zenoh::Session>, Error> {
    use wncs_nodes::middleware::zenoh::{ensure_router, ROUTER};
    if l.suite.middleware != Middleware::Zenoh {
        return Ok(None);
    }
    // A configuration the nodes' sessions cannot take exits 2 here, not in every node.
    wncs_nodes::middleware::zenoh::session_config()?;
    let router = ensure_router()?;
    match &router {
        Some(r) => eprintln!("[launch] Zenoh router {} started on tcp/{ROUTER} for the run", r.zid()),
        None => eprintln!(
            "[launch] the nodes' Zenoh sessions use the router already on tcp/{ROUTER} or their own configuration"
        ),
    }
    Ok(router)
}

/// No router without Zenoh.
#[cfg(not(feature = "zenoh"))]
fn launch_router(_: &Launch) -> Result<Option<()>, Error> {
    Ok(None)
}

/// `wncs-node router`: a Zenoh router until SIGINT/SIGTERM.
#[cfg(feature = "zenoh")]
fn router(listen: &[String], connect: &[String]) -> Result<(), Error> {
    use wncs_nodes::middleware::zenoh;
    let config = zenoh::router_config(listen, connect)?;
    let router = zenoh::open_router(config)?;
    eprintln!("[router] Zenoh router {} running; SIGINT stops it", router.zid());
    while !wncs_nodes::runtime::stop_requested() {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    Ok(())
}

/// `wncs-node router` in a build without Zenoh.
#[cfg(not(feature = "zenoh"))]
fn router(_: &[String], _: &[String]) -> Result<(), Error> {
    Err(Error::flag("router", wncs_nodes::middleware::NOT_BUILT))
}

fn play(
    bag: &Path,
    topics: &[String],
    remap: &[String],
    rate: f64,
    clock: Option<f64>,
    delay: f64,
    middleware: Option<Middleware>,
) -> Result<(), Error> {
    let middleware = Middleware::given_or_from_env(middleware).map_err(|e| Error::flag("RMW_IMPLEMENTATION", e))?;
    let topics = topic_patterns(topics)?;
    let remap = remap
        .iter()
        .map(|r| {
            r.split_once(":=")
                .filter(|(a, b)| a.starts_with('/') && b.starts_with('/'))
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .ok_or_else(|| Error::flag("--remap", format!("`{r}` is not /from:=/to")))
        })
        .collect::<Result<Vec<_>, _>>()?;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(Error::flag("--rate", "must be > 0"));
    }
    if !(delay.is_finite() && delay >= 0.0) {
        return Err(Error::flag("--delay", "must be >= 0 seconds"));
    }
    if clock.is_some_and(|hz| !(hz.is_finite() && hz > 0.0)) {
        return Err(Error::flag("--clock", "must be > 0 Hz"));
    }
    let options = wncs_nodes::player::PlayOptions {
        topics,
        remap,
        rate,
        clock,
        delay: std::time::Duration::from_secs_f64(delay),
        middleware,
    };
    let report = wncs_nodes::player::play(bag, &options)?;
    for (topic, n) in &report.published {
        eprintln!("[player] {topic}: {n} messages");
    }
    if wncs_nodes::runtime::stop_requested() {
        return Err(Error::Stopped);
    }
    Ok(())
}

fn estimate(
    bag: &Path,
    launch: &Path,
    out: Option<&Path>,
    truth: Option<&Path>,
    faults: &[String],
) -> Result<(), Error> {
    let faults = faults.iter().map(|f| wncs_nodes::offline::parse_fault(f)).collect::<Result<Vec<_>, _>>()?;
    let truth = wncs_nodes::offline::Truth { file: truth, faults };
    let started = std::time::Instant::now();
    let (summary, files) = wncs_nodes::offline::estimate(bag, launch, &truth, out)?;
    println!(
        "{}: {} periods of {} in {:.2} s, ground truth {}",
        summary.scenario,
        summary.periods,
        bag.display(),
        started.elapsed().as_secs_f64(),
        summary.ground_truth
    );
    println!("{}", summary.table().trim_end());
    for f in files {
        println!("  wrote {}", f.display());
    }
    Ok(())
}

fn replay(file: &Path, bag: &Path, tolerance: f64) -> Result<(), Error> {
    // Not NaN (nothing would be within it) and not negative.
    if tolerance.is_nan() || tolerance < 0.0 {
        return Err(Error::flag("--tolerance", "must be >= 0 (the largest absolute difference accepted)"));
    }
    let l = Launch::load(file, &Overrides::default())?;
    let report = wncs_nodes::replay::replay_estimate(&l.suite, bag)?;
    print!("{report}");
    if !report.within(tolerance) {
        return Err(Error::ReplayDiffers { bag: bag.to_path_buf(), tolerance });
    }
    println!("replay of {} reproduces every recorded output (tolerance {tolerance:e})", bag.display());
    Ok(())
}

fn main() -> ExitCode {
    // RustDDS's and ros2-client's own log (RUST_LOG=rustdds=info, docs/security.md), off
    // unless asked for: ros2-client logs errors the suite expects while it waits for peers.
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("off")).init();
    let cli = Cli::parse();
    if let Err(e) = handle_signals() {
        eprintln!("wncs-node: {e}");
        return ExitCode::from(e.exit_code());
    }
    let r = match &cli.command {
        Cmd::Launch { file, run, list_nodes: true, .. } => list_nodes(file, run),
        Cmd::Launch { file, run, placement, keep_going, .. } => launch(file, run, *placement, *keep_going),
        Cmd::Composed { launch, run, intra_process } => composed(launch, run, *intra_process),
        Cmd::Node { launch, node: name, run } => node(launch, name, run),
        Cmd::Record { launch, out, topics, duration, max_bag_size, mode } => {
            record(launch, out, topics, *duration, *max_bag_size, *mode)
        }
        Cmd::ReplayEstimate { launch, bag, tolerance } => replay(launch, bag, *tolerance),
        Cmd::Estimate { bag, launch, out, truth, faults } => {
            estimate(bag, launch, out.as_deref(), truth.as_deref(), faults)
        }
        Cmd::Play { bag, topics, remap, rate, clock, delay, middleware } => {
            play(bag, topics, remap, *rate, *clock, *delay, *middleware)
        }
        Cmd::Router { listen, connect } => router(listen, connect),
        Cmd::Security(c) => security(c),
        Cmd::Demo { run, composed } => {
            let mut run = run.clone();
            run.out.get_or_insert_with(|| PathBuf::from("out/demo"));
            launch(&demo_launch_file(), &run, Placement { composed: *composed, intra_process: false }, false)
        }
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wncs-node: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
