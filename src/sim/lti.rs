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
//! `T_cyc,i`: `y_i = C_i x_i + F_f,i f_i`. None of the lifted model's bookkeeping is
//! involved, so a run is an independent check of (3.10)-(3.16)
//! (`tests/lifting_vs_multirate.rs`).
//!
//! [`Signals`] are what a sub-system's surroundings add in a run: its faults, its process
//! disturbance and its sensor's noise, from its own generator.

use super::faults::{Fault, FaultTarget};
use super::tank::Noise;
use crate::discretize::{expm, gamma_times};
use crate::model::Model;
use crate::plant::{CoupledPlant, Subsystem};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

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

    /// The true output `C_i x_i` of the current state.
    pub fn true_output(&self) -> DVector<f64> {
        &self.c * &self.x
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

    /// The start of slot `slot` of the run (0 at the first period's start): the
    /// sub-systems that sample there give their outputs with faults `f` (one per
    /// sub-system), and their states become the held samples their neighbours see.
    /// Returns `(i, y_i)` of the sampled sub-systems, in sub-system order.
    pub fn sample(&mut self, slot: u64, f: &[DVector<f64>]) -> Vec<(usize, DVector<f64>)> {
        let within = slot % self.slots_per_period;
        let mut samples = Vec::new();
        for (i, s) in self.subsystems.iter().enumerate() {
            if s.samples_at(within) {
                self.held[i].copy_from(&s.x);
                samples.push((i, s.output(&f[i])));
            }
        }
        samples
    }

    /// Every sub-system advances over the slot with `inputs` held.
    pub fn step(&mut self, inputs: SlotInputs<'_>) {
        for (i, s) in self.subsystems.iter_mut().enumerate() {
            s.step(&inputs.u[i], &inputs.d[i], &inputs.f[i], &self.held);
        }
    }
}

/// What the run adds to one sub-system: the faults on its channels, its process
/// disturbance and its sensor's noise, drawn from its own generator (stream `i + 1` of
/// the scenario's seed, as a tank's), so the in-process run and a `subsystem` node draw
/// the same numbers.
///
/// The disturbance `d_i` is held over each slot: `σ_d / sqrt(T_slot) N(0, I)`, the
/// zero-order hold of white noise of intensity `σ_d²`, so a state driven through
/// `B_d,i = I` takes a random walk of `σ_d sqrt(T_slot)` per slot, as a tank's level does.
/// The sensor adds `σ_v N(0, 1)` to every output row.
#[derive(Debug, Clone)]
pub struct Signals {
    /// `(channel of the sub-system, fault)` for every fault on one of its channels.
    faults: Vec<(usize, Fault)>,
    s: usize,
    p: usize,
    rng: ChaCha8Rng,
    disturbance_std: f64,
    measurement_std: f64,
}

impl Signals {
    /// The signals of sub-system `i` of `plant` under `noise` on slots of `t_slot`, with
    /// the faults among `faults` on its channels.
    pub fn new(plant: &CoupledPlant, i: usize, t_slot: f64, noise: &Noise, faults: &[Fault]) -> Self {
        let first = plant.offsets(|s| s.s())[i];
        let sub = &plant.subsystems()[i];
        let faults = faults
            .iter()
            .filter_map(|f| match f.target {
                FaultTarget::Channel(c) if (first..first + sub.s()).contains(&c) => Some((c - first, f.clone())),
                _ => None,
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(noise.seed);
        rng.set_stream(i as u64 + 1);
        Signals {
            faults,
            s: sub.s(),
            p: sub.p(),
            rng,
            disturbance_std: noise.process_std / t_slot.sqrt(),
            measurement_std: noise.measurement_std,
        }
    }

    /// `f_i` in period `k`: the sum of the faults on each channel.
    pub fn fault(&self, k: u64) -> DVector<f64> {
        let mut f = DVector::zeros(self.s);
        for (c, fault) in &self.faults {
            f[*c] += fault.at(k);
        }
        f
    }

    /// The disturbance `d_i` held over the next slot (drawn only under process noise).
    pub fn disturbance(&mut self) -> DVector<f64> {
        if self.disturbance_std == 0.0 {
            return DVector::zeros(self.p);
        }
        let std = self.disturbance_std;
        DVector::from_fn(self.p, |_, _| {
            std * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut self.rng)
        })
    }

    /// The sensor's reading of output `y` (drawn only under measurement noise).
    pub fn measure(&mut self, mut y: DVector<f64>) -> DVector<f64> {
        if self.measurement_std > 0.0 {
            for v in y.iter_mut() {
                let e: f64 = StandardNormal.sample(&mut self.rng);
                *v += self.measurement_std * e;
            }
        }
        y
    }
}
