//! The whole node suite of an N-tank chain in lockstep over DDS (issue 8, item 2): clock,
//! tanks, pumps, coordinator, MCU with the centralized estimator and supervisor, as
//! `wncs-node launch` runs them, one process per node and composed; with `--estimator
//! decentralized` (issue 21, item 4) a control station per tank with the structured
//! observer instead of the coordinator and the MCU, composed, over DDS and intra-process
//! (every process designs the observer at start-up, so one per node is not run).
//!
//! For each N of the scale study it writes a plant file (`kind: tank_chain`, `tanks: N`,
//! the defaults of [`wncs::plant::chain::TankChainParams::new`]: rates cycling 1, 2, 3,
//! pumps at both ends, sensor faults), a scenario (the fault-augmented Krein estimator of
//! `params/scenarios/tank_chain.yaml`, or the observer of `method: structured` at the fixed
//! `--design-gamma`; noise, a tank-1 sensor fault from the second period) and a lockstep
//! launch file, runs the launcher on them for about `--slots` slots
//! (whole periods, at least 2) and prints, per placement: slots/s and the factor over real
//! time (the clock's own figures), the launcher's wall time from start to end (matching
//! included), and the peak RSS of the launcher's process tree (the sum over its processes,
//! sampled every 100 ms). The clock waits up to half of `--limit` for the nodes to match
//! (`ready_timeout_s`), and a run that does not end within `--limit` seconds is stopped and
//! ends its column. Then the log-log slope of the time per slot against N.
//!
//! ```sh
//! cargo bench -p wncs_nodes --bench suite [-- --slots 6000 --min-n 3 --max-n 96 --limit 600 --plot FILE]
//! cargo bench -p wncs_nodes --bench suite -- --estimator decentralized --max-n 24
//! cargo bench -p wncs_nodes --bench suite -- --middleware zenoh    # the same over Zenoh (issue 26)
//! cargo bench -p wncs_nodes --bench suite -- --help
//! ```
//! (as root: it makes its own network namespace).

#[path = "common/launcher.rs"]
mod launcher;
#[path = "common/netns.rs"]
mod netns;
#[path = "common/study.rs"]
mod study;

use anyhow::Result;
use clap::{Parser, ValueEnum};
use launcher::run;
use std::path::{Path, PathBuf};
use std::time::Duration;
use study::{Options, Placements, StudyArgs};
use wncs::plant::chain::TankChainParams;
use wncs::schedule::TdmaSettings;
use wncs_nodes::middleware::Middleware;

/// Set inside the network namespace this bench makes for itself.
const IN_NETNS: &str = "WNCS_SUITE_IN_NETNS";

/// The bench's command line.
#[derive(Parser)]
#[command(about = "The whole node suite of an N-tank chain in lockstep over DDS, one process per node and composed \
                   (as root: it makes its own network namespace)")]
struct Args {
    /// Slots per run, about (whole periods, at least 2).
    #[arg(long, default_value_t = 6000)]
    slots: u64,
    /// Seconds a run may take before it is stopped and ends its column (the clock waits
    /// up to half of it for the nodes to match).
    #[arg(long, value_name = "SECONDS", default_value_t = 600)]
    limit: u64,
    /// The estimator of the suite.
    #[arg(long, value_enum, default_value_t = Estimator::Centralized)]
    estimator: Estimator,
    /// The fixed `γ` of the decentralized observer's design (verified for every N of the
    /// study: at N = 96 its gains have l2 gain 3.2e5).
    #[arg(long, default_value_t = 1.0e6)]
    design_gamma: f64,
    /// The middleware of the suite (issue 26).
    #[arg(long, value_enum, default_value_t = Middleware::Dds)]
    middleware: Middleware,
    #[command(flatten)]
    study: StudyArgs,
}

/// The estimator of the suite.
#[derive(Clone, Copy, PartialEq, ValueEnum)]
enum Estimator {
    /// The MCU's fault-augmented Krein estimator on the lifted model.
    Centralized,
    /// A control station per tank with the structured observer (shared residuals).
    Decentralized,
}

fn main() -> Result<()> {
    let Args { slots, limit, estimator, design_gamma, middleware, study: shared } = Args::parse();
    let o = Options::new(slots, limit, shared);
    if std::env::var_os(IN_NETNS).is_none() {
        return netns::in_network_namespace("wncs-suite", IN_NETNS);
    }
    study(&o, estimator, design_gamma, middleware)
}

/// Writes the plant, scenario and launch files of the `n`-tank suite for about `slots`
/// slots into `dir`, the clock waiting up to `ready` for the nodes to match; returns the
/// launch file and the periods.
fn suite_files(
    dir: &Path,
    n: usize,
    slots: u64,
    ready: Duration,
    estimator: (Estimator, f64),
) -> Result<(PathBuf, u64)> {
    std::fs::create_dir_all(dir)?;
    let params = TankChainParams::new(n);
    let t_slot = TdmaSettings::default().t_slot;
    // theta = 6 units of T_base, T_base = (N + 1) slots (chain::min_base_cycle).
    let spp = (6.0 * params.base_cycle / t_slot).round() as u64;
    let periods = (slots / spp).max(2);
    std::fs::write(
        dir.join("plant.yaml"),
        format!("plant:\n  kind: tank_chain\n  tanks: {n}\n  faults:\n    sensor: {{gain: 2.5}}\n"),
    )?;
    let (design, estimator) = match estimator {
        (Estimator::Centralized, _) => (
            String::new(),
            "estimator: krein_augmented\n  krein_augmented: {gamma: 300.0, horizon: continuous, fault_weight: 0.1}",
        ),
        (Estimator::Decentralized, gamma) => (
            format!("design:\n  plant: plant.yaml\n  residuals: shared\n  method: structured\n  gamma: {gamma:e}\n"),
            "estimator: observer",
        ),
    };
    std::fs::write(
        dir.join("scenario.yaml"),
        format!(
            "{design}scenario:\n  plant: plant.yaml\n  periods: {periods}\n  \
             controller: {{kp: 5.0e-4, ki: 0.5e-4, integral: per_second}}\n  {estimator}\n  \
             noise: {{seed: 1, process_std: 1.0e-4, measurement_std: 5.0e-4}}\n  \
             faults:\n    - {{channel: tank1.sensor, value: 0.05, start_period: 1, end_period: {}}}\n",
            periods - 1
        ),
    )?;
    let launch = dir.join("launch.yaml");
    let ready = ready.as_secs().max(1);
    std::fs::write(
        &launch,
        format!("launch:\n  scenario: scenario.yaml\n  mode: lockstep\n  ready_timeout_s: {ready}\n"),
    )?;
    Ok((launch, periods))
}

fn study(o: &Options, estimator: Estimator, design_gamma: f64, middleware: Middleware) -> Result<()> {
    let dir = std::env::temp_dir().join(format!("wncs-suite-bench-{}", std::process::id()));
    let (what, names, flags): (_, _, [&[&str]; 2]) = match estimator {
        Estimator::Centralized => {
            ("centralized, fault-augmented Krein".to_string(), ["processes", "composed"], [&[], &["--composed"]])
        }
        Estimator::Decentralized => (
            format!("decentralized, structured observer at gamma {design_gamma:e}"),
            ["composed", "composed intra-process"],
            [&["--composed"], &["--composed", "--intra-process"]],
        ),
    };
    println!(
        "lockstep whole suite of an N-tank chain over {} ({what}), about {} slots per run, limit {:?}",
        middleware.name(),
        o.slots,
        o.limit
    );
    let [a, b] = names;
    println!(
        "| N | nodes | periods | {a}: slots/s | x real time | wall s | peak RSS (sum) | {b}: slots/s | x real time | wall s | peak RSS |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut placements = Placements::new(names);
    for n in o.sizes() {
        // One long start rather than the launcher's three of 60 s: the bench's limit ends it.
        let files = suite_files(&dir.join(format!("tanks{n}")), n, o.slots, o.limit / 2, (estimator, design_gamma))?;
        let (launch, periods) = files;
        let cells: Vec<String> = flags
            .into_iter()
            .enumerate()
            .map(|(m, flags)| {
                placements.cells(m, n, || {
                    let flags = [flags, &["--middleware", middleware.name()]].concat();
                    let (r, _) = run(&launch, periods, &flags, o.limit)?;
                    let cells = format!(
                        "{:.0} | {:.2} | {:.1} | {:.0} MB",
                        r.slots_per_s, r.real_time, r.wall_s, r.peak_rss_mb
                    );
                    Ok((r.slots_per_s, cells))
                })
            })
            .collect();
        // clock, tanks, two pumps, supervisor, and the coordinator and MCU or a station per tank.
        let nodes = if estimator == Estimator::Centralized { n + 6 } else { 2 * n + 4 };
        println!("| {n} | {nodes} | {periods} | {} |", cells.join(" | "));
    }
    placements.finish(&format!("Lockstep node suite over {}: time per slot", middleware.name()), o.plot.as_deref())?;
    let _ = std::fs::remove_dir_all(&dir);
    Ok(())
}
