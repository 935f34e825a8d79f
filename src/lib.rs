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
//! * [`params`]: every file the tools read (plants, schedules, scenarios, designs, fault
//!   files), with errors naming file and field and the accepted range;
//! * [`estimate`]: the estimators: the Krein-space filter of Chapter 4 ([`estimate::krein`],
//!   [`estimate::krein_augmented`]), the LMIs of Chapter 5 ([`estimate::lmi`],
//!   [`estimate::design`]), the decentralized observer and the exact l2 gain
//!   ([`estimate::periodic_norm`]);
//! * [`sim`]: the closed-loop co-simulation of the components the node suite runs;
//! * [`report`]: the JSON documents, the trace CSV and the plots of the CLI.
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

extern "C" {
    /// OpenBLAS's thread count, process-wide.
    fn openblas_set_num_threads(threads: std::os::raw::c_int);
}

/// Runs OpenBLAS on one thread from the library's first BLAS or LAPACK call on (clarabel's
/// solves in [`estimate::lmi`], `dgeev` in [`estimate::periodic_norm`], both call this
/// first), unless the user chose its threads (`OPENBLAS_NUM_THREADS` or `OMP_NUM_THREADS`
/// set). Clarabel hands BLAS and LAPACK the dense blocks of the decomposed PSD cones, 14 x 14
/// and smaller in the three-tank designs: too small to share, so OpenBLAS's other threads
/// only spin and wake (the measured difference: BENCHMARKS.md).
pub(crate) fn one_blas_thread() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        if std::env::var_os("OPENBLAS_NUM_THREADS").is_none() && std::env::var_os("OMP_NUM_THREADS").is_none() {
            // SAFETY: sets an integer of OpenBLAS's global state, no pointers; every BLAS
            // and LAPACK call of this library waits for `call_once` first, so none runs
            // while it changes.
            unsafe { openblas_set_num_threads(1) }
        }
    });
}
