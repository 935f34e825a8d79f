//! # wncs — fault estimation for wireless networked control systems
//!
//! The method of the dissertation in `seed/` (Chapters 3-6) as a library:
//!
//! * [`plant`]: coupled LTI sub-systems (3.6), the three-tank benchmark (3.17)-(3.18) and
//!   its N-tank chain;
//! * [`discretize`]: ZOH and the coupling integrals (3.7)-(3.9) in closed form;
//! * [`schedule`]: TDMA schedules (3.1)-(3.5), Definition 1, the scheduler model (3.23);
//! * [`periodic`]: the lifted linear-periodic model (3.10)-(3.16) and the integrated
//!   plant-scheduler model (3.26);
//! * [`model`]: the whole chain of Chapter 3 from a plant and TDMA settings;
//! * [`params`]: the YAML files under `params/`, with errors naming file and field;
//! * [`estimate`]: estimator design; so far [`estimate::lmi`], LMIs solved with clarabel;
//! * [`report`]: the JSON documents of the CLI.
//!
//! Units are SI, time in seconds. Units `j` are numbered from 0 as in Section 3.3.
#![warn(missing_docs)]

pub mod discretize;
pub mod estimate;
pub mod model;
pub mod params;
pub mod periodic;
pub mod plant;
pub mod report;
pub mod schedule;
pub mod sim;

// The LAPACK behind `lapack::dgeev` in estimate::periodic_norm (and clarabel's BLAS):
// the system's OpenBLAS, linked here explicitly rather than through clarabel's features.
use openblas_src as _;
