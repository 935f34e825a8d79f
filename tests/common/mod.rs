//! What several integration tests share: seeded random test data from `rand_chacha`.

// Each test binary that includes the module uses part of it.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use wncs::plant::{CoupledPlant, Coupling, Subsystem};

/// A reproducible stream of test data: uniform values in `[-1, 1)` from ChaCha8 with `seed`.
pub struct TestRng(ChaCha8Rng);

impl TestRng {
    /// The stream of `seed`.
    pub fn new(seed: u64) -> Self {
        TestRng(ChaCha8Rng::seed_from_u64(seed))
    }

    /// The next value, uniform in `[-1, 1)`.
    pub fn next(&mut self) -> f64 {
        self.0.gen_range(-1.0..1.0)
    }

    /// An `r x c` matrix of values in `[-scale, scale)`.
    pub fn matrix(&mut self, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| scale * self.next())
    }

    /// A vector of `n` values in `[-scale, scale)`.
    pub fn vector(&mut self, n: usize, scale: f64) -> DVector<f64> {
        DVector::from_fn(n, |_, _| scale * self.next())
    }
}

/// A random coupled plant of `rates.len()` sub-systems (`T_cyc,i = 6 ms rates[i]`), one or
/// two states, inputs, outputs and fault channels each, every coupling present with
/// probability 0.6, shifted so that the plant and each sub-system alone are stable with
/// margin 0.5.
pub fn random_plant(rates: &[usize], seed: u64) -> CoupledPlant {
    let mut rng = TestRng::new(seed);
    let n_sub = rates.len();
    let subs = rates
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let n = 1 + (rng.next().abs() * 2.0) as usize % 2;
            let q = (rng.next().abs() * 2.0) as usize % 2;
            let m = 1 + (rng.next().abs() * 2.0) as usize % 2;
            let s = (rng.next().abs() * 2.0) as usize % 2;
            let a = rng.matrix(n, n, 1.0) - DMatrix::identity(n, n) * 1.5;
            Subsystem::new(format!("s{i}"), 0.006 * r as f64, a, rng.matrix(n, q, 1.0), rng.matrix(m, n, 1.0))
                .with_bd(rng.matrix(n, 1, 0.5))
                .with_faults(rng.matrix(n, s, 1.0), rng.matrix(m, s, 1.0), (0..s).map(|k| format!("f{i}{k}")).collect())
                .with_affine(rng.vector(n, 0.1))
        })
        .collect::<Vec<_>>();
    let mut couplings = Vec::new();
    for to in 0..n_sub {
        for from in 0..n_sub {
            if to != from && rng.next() > -0.2 {
                let a = rng.matrix(subs[to].n(), subs[from].n(), 2.0);
                couplings.push(Coupling { to, from, a });
            }
        }
    }
    // Shift the diagonal blocks so the continuous plant and each sub-system are stable with
    // margin 0.5: the states then stay O(1) over 1000 periods and the relative error is
    // meaningful.
    let plant = CoupledPlant::new(subs.clone(), couplings.clone()).unwrap();
    let growth = |a: &DMatrix<f64>| a.complex_eigenvalues().iter().map(|z| z.re).fold(f64::MIN, f64::max);
    let alpha = subs.iter().map(|s| growth(&s.a)).fold(growth(&plant.continuous().0), f64::max);
    let shift = (alpha + 0.5).max(0.0);
    let subs = subs.into_iter().map(|mut s| {
        let n = s.n();
        s.a -= DMatrix::identity(n, n) * shift;
        s
    });
    CoupledPlant::new(subs.collect(), couplings).unwrap()
}

/// `plant` as a `coupled_lti` plant file (every value printed so that it reads back
/// exactly).
pub fn plant_yaml(plant: &CoupledPlant) -> String {
    let rows = |m: &DMatrix<f64>| {
        let r: Vec<String> = m
            .row_iter()
            .map(|r| format!("[{}]", r.iter().map(|v| format!("{v:?}")).collect::<Vec<_>>().join(", ")))
            .collect();
        format!("[{}]", r.join(", "))
    };
    let mut y = String::from("plant:\n  kind: coupled_lti\n  subsystems:\n");
    for s in plant.subsystems() {
        y += &format!(
            "    - name: {}\n      t_cyc: {:?}\n      a: {}\n      c: {}\n",
            s.name,
            s.t_cyc,
            rows(&s.a),
            rows(&s.c)
        );
        for (key, m) in [("b", &s.b), ("bd", &s.bd), ("ef", &s.ef), ("ff", &s.ff)] {
            if m.ncols() > 0 {
                y += &format!("      {key}: {}\n", rows(m));
            }
        }
        let affine: Vec<String> = s.affine.iter().map(|v| format!("{v:?}")).collect();
        y += &format!("      affine: [{}]\n", affine.join(", "));
        if !s.fault_channels.is_empty() {
            y += &format!("      fault_channels: [{}]\n", s.fault_channels.join(", "));
        }
    }
    y += if plant.couplings().is_empty() { "  couplings: []\n" } else { "  couplings:\n" };
    for c in plant.couplings() {
        let name = |i: usize| &plant.subsystems()[i].name;
        y += &format!("    - {{to: {}, from: {}, a: {}}}\n", name(c.to), name(c.from), rows(&c.a));
    }
    y
}
