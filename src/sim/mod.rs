//! The closed-loop simulator of a tank network (Section 6.2: the three-tank; also an
//! `N`-tank chain, [`crate::plant::tanks`]): a co-simulation of the components the node
//! suite runs, one TDMA slot at a time.
//!
//! * [`tank`]: each tank integrates its own Torricelli ODE over one slot (fixed-step RK4)
//!   with its neighbours' levels of the last slot held, as a tank node does;
//! * [`pump`]: a pump's flow from its last command and its actuator faults;
//! * [`lti`]: the sub-systems of a `coupled_lti` plant (3.6), each advanced exactly per slot
//!   with its neighbours' last samples held;
//! * [`mcu`]: the main control unit: the estimator step per unit and the PI per period;
//! * [`station`]: a decentralized control station: its observer and its PI loop;
//! * [`relinearise`]: re-linearisation at the estimated levels, for the MCU and the CSs;
//! * [`controller`]: the thesis's discrete PI with saturation and anti-windup;
//! * [`network`]: sampling, delivery per the scheduler model (delays, losses) and
//!   random Bernoulli loss;
//! * [`faults`]: sensor and actuator faults of the scenario, in physical units;
//! * [`injection`]: topic-level fault injection (the `fault_injector` node's proxy);
//! * [`scenario`]: one run's plant, estimator, controller, noise and faults, as loaded
//!   from a scenario file ([`crate::params::load_scenario`]);
//! * [`loop_plant`]: the plant side every component is built on, beside its own settings;
//! * [`trace`]: the rows of a run, in memory or streamed to a spill file;
//! * [`run`]: the loop, producing a [`trace::Trace`] and the [`metrics`] of DESIGN.md
//!   section 6.

pub mod controller;
pub mod faults;
pub mod injection;
pub mod loop_plant;
pub mod lti;
pub mod mcu;
pub mod metrics;
pub mod network;
pub mod pump;
pub mod relinearise;
pub mod run;
pub mod scenario;
pub mod station;
pub mod tank;
pub mod trace;
