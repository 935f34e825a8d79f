//! `wncs_nodes`: the ROS 2 node suite over DDS (ros2-client, pure Rust).
//!
//! Every tank, pump, the coordinator, the MCU, the supervisor and the TDMA clock is a
//! ROS 2 node ([`node`]). The nodes call the library's components
//! ([`wncs::sim::tank::Tank`], [`wncs::sim::pump::Pump`], [`wncs::sim::network::Network`],
//! [`wncs::sim::mcu::Mcu`]), the very ones `wncs simulate` co-simulates in process, so a
//! `lockstep` run over DDS reproduces `wncs simulate` bit for bit (tested).
//!
//! * [`cdr`]: CDR payloads as bags store them;
//! * [`context`]: the participant, scoped to localhost unless asked otherwise;
//! * [`qos`]: QoS of every topic from the TDMA schedule;
//! * [`suite`]: who runs, who publishes and reads what;
//! * [`runtime`]: endpoints, the slot discipline, the slot watchdog;
//! * [`intra`]: intra-process delivery between composed nodes (`--intra-process`);
//! * [`priority`]: `SCHED_FIFO` and locked memory for realtime runs (`--realtime-priority`);
//! * [`recorder`]: rosbag2 recording of a suite's topics;
//! * [`player`]: a bag published on DDS;
//! * [`replay`]: a recorded run replayed into fresh estimators, compared with the bag;
//! * [`launch`]: launch files and the built-in launcher (one process per node, or all
//!   composed in one process on one participant);
//! * [`error`]: the [`Error`] of the crate's entry points, and the exit code of each kind.

pub mod cdr;
pub mod context;
pub mod error;
pub mod external;
pub mod intra;
pub mod launch;
pub mod log;
pub mod middleware;
pub mod node;
pub mod offline;
pub mod player;
pub mod priority;
pub mod qos;
pub mod recorder;
pub mod replay;
pub mod runtime;
pub mod security;
pub mod suite;

pub use error::Error;

/// How the clock paces the slots (DESIGN.md section 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Slot `s + 1` only after every node has finished slot `s` (within a window):
    /// deterministic, faster than real time.
    #[default]
    Lockstep,
    /// Wall-clock slots of `T_slot`.
    Realtime,
}

impl Mode {
    /// The mode's name as the CLI and `summary.json` spell it.
    pub fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}
