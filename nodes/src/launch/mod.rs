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
//!   run_id: bench-7           # optional: the run's id (random by default, runtime::Members)
//!   allow_foreign_writers: false  # true: start beside writers of other runs (their samples dropped)
//!   supervisor: {sensor_threshold: 0.02, actuator_threshold: 1.0e-5, persistence_s: 2.0}
//!   parameters: ../params/ros/centralized.yaml   # optional: ROS 2 parameter file (ros_params.rs)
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
//! it, and starts a suite that did not start ([`crate::runtime::NotReady`]) again.
//!
//! * `file.rs`: the launch file's schema and loader ([`Launch::load`]);
//! * `compose.rs`: nodes in this process ([`run_node`], [`run_composed`]);
//! * `supervise.rs`: the launcher's child processes ([`run_processes`]).

mod compose;
mod file;
pub mod ros_params;
mod supervise;

pub use compose::{run_composed, run_node};
pub use file::{Launch, Overrides};
pub use supervise::{composed_args, die_with_parent, node_args, run_processes, ChildSpec};

use crate::{runtime, Error};
use anyhow::Context as _;

/// Installs the SIGINT/SIGTERM handler that asks every node to stop.
pub fn handle_signals() -> Result<(), Error> {
    Ok(ctrlc::set_handler(runtime::request_stop).context("installing the signal handler")?)
}

#[cfg(test)]
mod tests;
