//! A coupled LTI plant (3.6) as co-simulated components: the physics of the sub-systems of
//! a `coupled_lti` plant file, one TDMA slot at a time, as a `subsystem` node runs it.
//!
//! Over one slot of length `T_slot` every input of sub-system `i` is constant: its own
//! input `u_i`, disturbance `d_i` and fault `f_i` (held by the caller), its affine term
//! `c_i`, and each neighbour's state `x̄_j` as it was at `j`'s last sampling instant, the
//! hold that (3.8)-(3.9) assume. So the slot is advanced exactly:
//!
//! ```text
//!   x_i(t + T_slot) = e^{A_ii T_slot} x_i(t)
//!                   + Γ_i(T_slot) (B_i u_i + Σ_j A_ij x̄_j + B_d,i d_i + E_f,i f_i + c_i),
//!   Γ_i(h) = ∫_0^h e^{A_ii s} ds ,
//! ```
//!
//! and sub-system `i` is sampled at the start of every slot that is a multiple of its
//! `T_cyc,i`: `y_i = C_i x_i + F_f,i f_i` (measurement noise is the caller's). None of the
//! lifted model's bookkeeping is involved, so a run is an independent check of
//! (3.10)-(3.16) (`tests/lifting_vs_multirate.rs`).

use crate::discretize::{expm, gamma_times};
use crate::model::Model;
use crate::plant::{CoupledPlant, Subsystem};
use nalgebra::{DMatrix, DVector};

/// One sub-system's exact one-slot step.
#[derive(Debug, Clone)]
pub struct LtiSubsystem {
    /// `e^{A_ii T_slot}`.
    phi: DMatrix<f64>,
    /// `Γ_i(T_slot) [B_i  B_d,i  E_f,i  c_i]` and `Γ_i(T_slot) A_ij` per neighbour `j`.
    gamma_b: DMatrix<f64>,
    gamma_bd: DMatrix<f64>,
    gamma_ef: DMatrix<f64>,
    gamma_c: DVector<f64>,
    gamma_couplings: Vec<(usize, DMatrix<f64>)>,
    c: DMatrix<f64>,
    ff: DMatrix<f64>,
    /// `T_cyc,i` in slots.
    cycle_slots: u64,
    /// The state `x_i`.
    pub x: DVector<f64>,
}

impl LtiSubsystem {
    /// Sub-system `i` of `plant` stepped over slots of `t_slot` seconds, sampled every
    /// `cycle_slots` slots, starting at state `x0`.
    ///
    /// # Panics
    /// If `i` is not a sub-system of `plant` or `x0` has the wrong length (caller bugs).
    pub fn new(plant: &CoupledPlant, i: usize, t_slot: f64, cycle_slots: u64, x0: DVector<f64>) -> Self {
        let s: &Subsystem = &plant.subsystems()[i];
        assert_eq!(x0.len(), s.n(), "the state of sub-system {i}");
        let g = |m: &DMatrix<f64>| gamma_times(&s.a, m, t_slot);
        let affine = DMatrix::from_column_slice(s.n(), 1, s.affine.as_slice());
        LtiSubsystem {
            phi: expm(&s.a, t_slot),
            gamma_b: g(&s.b),
            gamma_bd: g(&s.bd),
            gamma_ef: g(&s.ef),
            gamma_c: g(&affine).column(0).into_owned(),
            gamma_couplings: plant.couplings().iter().filter(|c| c.to == i).map(|c| (c.from, g(&c.a))).collect(),
            c: s.c.clone(),
            ff: s.ff.clone(),
            cycle_slots,
            x: x0,
        }
    }

    /// Whether the sub-system is sampled at the start of slot `slot` (a multiple of its
    /// `T_cyc,i`, counted from a period start).
    pub fn samples_at(&self, slot: u64) -> bool {
        slot.is_multiple_of(self.cycle_slots)
    }

    /// The output `C_i x_i + F_f,i f` of the current state with fault `f` (3.6).
    pub fn output(&self, f: &DVector<f64>) -> DVector<f64> {
        &self.c * &self.x + &self.ff * f
    }

    /// One slot: input `u`, disturbance `d` and fault `f` held over it, and `held[j]` the
    /// state of neighbour `j` at its last sampling instant.
    pub fn step(&mut self, u: &DVector<f64>, d: &DVector<f64>, f: &DVector<f64>, held: &[DVector<f64>]) {
        let mut x = &self.phi * &self.x + &self.gamma_b * u + &self.gamma_bd * d + &self.gamma_ef * f + &self.gamma_c;
        for (j, g) in &self.gamma_couplings {
            x.gemv(1.0, g, &held[*j], 1.0);
        }
        self.x = x;
    }
}

/// What the plant's sub-systems hold for one slot (one entry per sub-system).
#[derive(Debug, Clone, Copy)]
pub struct SlotInputs<'a> {
    /// Inputs `u_i`.
    pub u: &'a [DVector<f64>],
    /// Disturbances `d_i`.
    pub d: &'a [DVector<f64>],
    /// Faults `f_i`.
    pub f: &'a [DVector<f64>],
}

/// Every sub-system of a coupled LTI plant with the neighbours' held samples.
#[derive(Debug, Clone)]
pub struct LtiPlant {
    subsystems: Vec<LtiSubsystem>,
    /// `x̄_j`: the state of sub-system `j` at its last sampling instant.
    held: Vec<DVector<f64>>,
    slots_per_period: u64,
}

impl LtiPlant {
    /// The plant of `model` under its schedule, at states `x0` (one per sub-system) at the
    /// start of a period.
    ///
    /// # Panics
    /// If `x0` does not hold one state of the right length per sub-system.
    pub fn new(model: &Model, x0: &[DVector<f64>]) -> Self {
        let sched = &model.schedule;
        let plant = &model.plant;
        assert_eq!(x0.len(), plant.len(), "one initial state per sub-system");
        let subsystems = (0..plant.len())
            .map(|i| {
                let cycle = sched.subsystems[i].slots as u64;
                LtiSubsystem::new(plant, i, sched.t_slot, cycle, x0[i].clone())
            })
            .collect();
        LtiPlant { subsystems, held: x0.to_vec(), slots_per_period: sched.slots_per_period() as u64 }
    }

    /// The sub-systems.
    pub fn subsystems(&self) -> &[LtiSubsystem] {
        &self.subsystems
    }

    /// Slot `slot` of the run (0 at the first period's start): the sub-systems that sample
    /// at its start give their outputs (with fault `inputs.f`) and their states become the
    /// held samples their neighbours see; then every sub-system advances over the slot.
    /// Returns `(i, y_i)` of the sampled sub-systems, in sub-system order.
    pub fn slot(&mut self, slot: u64, inputs: SlotInputs<'_>) -> Vec<(usize, DVector<f64>)> {
        let within = slot % self.slots_per_period;
        let mut samples = Vec::new();
        for (i, s) in self.subsystems.iter().enumerate() {
            if s.samples_at(within) {
                self.held[i].copy_from(&s.x);
                samples.push((i, s.output(&inputs.f[i])));
            }
        }
        for (i, s) in self.subsystems.iter_mut().enumerate() {
            s.step(&inputs.u[i], &inputs.d[i], &inputs.f[i], &self.held);
        }
        samples
    }
}
