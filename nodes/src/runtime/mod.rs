//! What every node shares: typed endpoints on the suite's topics, the slot discipline of
//! the clock (DESIGN.md section 3) and the slot watchdog.
//!
//! A node runs slot by slot. [`NodeCtx::begin`] waits until the clock allows slot `s`:
//! in `lockstep` until the tick's horizon passes `s`, in `realtime` until the wall-clock
//! start of `s`, slot 0's time taken from the earliest of the clock's beacons (one tick
//! per period) the node has read. Inputs are read by slot with [`In::at`]: in `lockstep`
//! it waits for exactly the message of that slot, so a node's output is a pure function of
//! its inputs ordered by slot and a run over DDS equals the in-process co-simulation; in
//! `realtime` it waits until the deadline the TDMA schedule gives the sample
//! ([`NodeCtx::deadline_end_of`]) and returns `None` for a sample that did not come: that
//! is the watchdog, and the estimator treats the sample as lost.
//!
//! * `stop.rs`: the process's stop and start flags, [`Stopped`] and [`NotReady`];
//! * `endpoint.rs`: [`Out`], [`In`] (read by slot) and [`Endpoint`] (matching);
//! * `members.rs`: run isolation, [`Members`]: the writers a node of the run admits;
//! * `params.rs`: a node's ROS 2 parameters, [`Params`], and their six services;
//! * `ctx.rs`: [`NodeCtx`], a node with its endpoints, and its wait for its peers;
//! * `slot.rs`: the slot discipline of [`NodeCtx`] and the watchdog's deadlines.

mod ctx;
mod endpoint;
mod members;
mod params;
mod slot;
mod stop;

pub use ctx::NodeCtx;
pub(crate) use endpoint::{wall_clock_ns, when_not_full};
pub use endpoint::{Endpoint, In, Out, Slotted, Stamp};
pub use members::{Members, Refused};
pub(crate) use params::reader_found;
pub use params::{node_service, Params, Value, SERVICE_QOS};
pub(crate) use stop::set_started;
pub use stop::{request_stop, started, stop_requested, NotReady, Stopped};
