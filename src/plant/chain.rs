//! A chain of `N` Torricelli tanks: the three-tank of Section 3.3 and Chapter 6 generalised
//! to any `N`, for scale studies of the lifted model and the estimators.
//!
//! Tanks `k = 1..N` stand in a row (chain order): tank `k` is joined to tank `k+1` by a
//! pipe, the last tank drains to the reservoir and pumps feed the tanks of a set `P`. With
//! Torricelli's law ([`torricelli_flow`]) the levels obey, as the three-tank's do,
//!
//! ```text
//!   S dx_k/dt = [k ∈ P] u_k + q_{k-1,k} - q_{k,k+1} - [k = N] q_N0 ,
//!   q_{k,k+1} = a_k s_n sgn(x_k - x_{k+1}) sqrt(2 g |x_k - x_{k+1}|) ,   q_N0 = a_0 s_n sqrt(2 g x_N) ,
//! ```
//!
//! and linearised at the operating point `x*`, with the pump flows `u*` that hold the pump
//! tanks still, each tank is a one-state sub-system of (3.6) with the coefficients of
//! (3.17)-(3.18) ([`torricelli_gain`]):
//!
//! ```text
//!   dx_k/dt = -(A_{k-1,k} + A_{k,k+1} + [k = N] A_N0) x_k + A_{k-1,k} x_{k-1} + A_{k,k+1} x_{k+1}
//!             + [k ∈ P] u_k / S + c_k ,
//!   A_{k,k+1} = a_k s_n / S sqrt(g / (2 (x*_k - x*_{k+1}))) ,   A_N0 = a_0 s_n / S sqrt(g / (2 x*_N)) ,
//! ```
//!
//! where `c_k = f_k(x*, u*)` is the Taylor constant of DESIGN.md reading 2: zero on pump
//! tanks, and on the others the imbalance of in- and outflow at `x*` (as on tank 3 of the
//! three-tank). The levels of `x*` are spaced evenly from the first tank's to the last's,
//! so every pipe carries flow in chain order (the linearisation needs
//! `x*_1 > .. > x*_N > 0`). Each tank has a level sensor (`C = 1`), process noise `B_d = 1`
//! and, if configured, the sensor fault `tank{k}.sensor` with `F_f = gain` (Section 6.2.1).
//!
//! With `N = 3`, pipe coefficients `[a1, a3]`, drain `a2`, levels from 0.30 to 0.20 m,
//! pumps at both ends and `T_cyc = [8, 24, 12] ms` this is the three-tank with its tanks
//! in chain order `tank1, tank3, tank2` (tested).
//!
//! Sampling: `T_cyc,k = l_k T_base` with the multiples `l_k` cycled along the chain (by
//! default 1, 2, 3: `T_cyc,min = T_base`, `T_period = 6 T_base`, theta = 6 units). The
//! default `T_base` is [`min_base_cycle`], the shortest base cycle the default TDMA
//! settings (flat network, 1 ms slots: `params/schedules/sampling.yaml`) can serve.

use super::three_tank::{torricelli_flow, torricelli_gain, ThreeTankParams};
use super::{positive, CoupledPlant, Coupling, PlantError, Subsystem};
use crate::schedule::TdmaSettings;
use nalgebra::{DMatrix, DVector};

/// Physical and sampling parameters of an `N`-tank chain (defaults from the three-tank,
/// [`TankChainParams::new`]). Tank indices are 0-based here, names 1-based (`tank1`).
#[derive(Debug, Clone, PartialEq)]
pub struct TankChainParams {
    /// Number of tanks `N >= 1`.
    pub tanks: usize,
    /// Tank cross-section `S` (m^2).
    pub cross_section: f64,
    /// Pipe cross-section `s_n` of every pipe and of the drain (m^2).
    pub pipe_cross_section: f64,
    /// Outflow coefficients `a_k` of the pipes `k -> k+1`, cycled along the chain.
    pub pipe_coefficients: Vec<f64>,
    /// Outflow coefficient `a_0` of the last tank's drain.
    pub drain_coefficient: f64,
    /// Gravity `g` (m/s^2).
    pub g: f64,
    /// Levels of the first and the last tank at the operating point (m); the tanks between
    /// are spaced evenly (a single tank is at the first level).
    pub levels: [f64; 2],
    /// The tanks with a pump (0-based).
    pub pumps: Vec<usize>,
    /// Base cycle `T_base` (s).
    pub base_cycle: f64,
    /// Multiples `l_k` of the base cycle, cycled along the chain: `T_cyc,k = l_k T_base`.
    pub multiples: Vec<usize>,
    /// Sensor-fault gain `F_f` of every level sensor, if sensor faults are modelled.
    pub sensor_fault_gain: Option<f64>,
}

/// The shortest base cycle (s) of a flat TDMA network (Fig. 3.8) with slot length `t_slot`
/// for `tanks` sub-systems of one sensor each: at unit 0 every sub-system is sampled, so
/// `T_cyc,min` must hold `N` measurement slots and the command slot, `(N + 1) T_slot`.
pub fn min_base_cycle(tanks: usize, t_slot: f64) -> f64 {
    (tanks + 1) as f64 * t_slot
}

impl TankChainParams {
    /// A chain of `tanks` tanks with the three-tank's parameters (Section 6.1): pipe
    /// coefficients `[a1, a3]` cycled, drain `a2`, levels from `x0,1 = 0.30` to
    /// `x0,2 = 0.20` m, pumps at both ends, multiples 1, 2, 3, the base cycle
    /// [`min_base_cycle`] at the default slot of 1 ms, sensor faults with gain 2.5.
    pub fn new(tanks: usize) -> Self {
        let t = ThreeTankParams::default();
        let [a1, a2, a3] = t.outflow_coefficients;
        let mut pumps = vec![0, tanks.saturating_sub(1)];
        pumps.dedup();
        TankChainParams {
            tanks,
            cross_section: t.cross_section,
            pipe_cross_section: t.pipe_cross_section,
            pipe_coefficients: vec![a1, a3],
            drain_coefficient: a2,
            g: t.g,
            levels: [t.operating_point[0], t.operating_point[1]],
            pumps,
            base_cycle: min_base_cycle(tanks, TdmaSettings::default().t_slot),
            multiples: vec![1, 2, 3],
            sensor_fault_gain: t.sensor_fault_gain,
        }
    }

    /// Validates the parameters.
    ///
    /// # Errors
    /// [`PlantError::Empty`] for no tanks, no pipe coefficient or no multiple;
    /// [`PlantError::NotPositive`] for a non-positive area, coefficient, `g`, base cycle or
    /// multiple; [`PlantError::Physical`] for levels that do not fall along the chain to a
    /// positive last level, or a pump outside the chain; [`PlantError::Duplicate`] for a
    /// pump given twice; [`PlantError::NotFinite`] for a non-finite fault gain.
    pub fn validate(&self) -> Result<(), PlantError> {
        if self.tanks == 0 {
            return Err(PlantError::Empty { field: "tanks".into() });
        }
        for (field, list) in [("pipe_coefficients", self.pipe_coefficients.len()), ("multiples", self.multiples.len())]
        {
            if list == 0 {
                return Err(PlantError::Empty { field: field.into() });
            }
        }
        positive("cross_section", self.cross_section)?;
        positive("pipe_cross_section", self.pipe_cross_section)?;
        positive("drain_coefficient", self.drain_coefficient)?;
        positive("g", self.g)?;
        positive("base_cycle", self.base_cycle)?;
        for (k, v) in self.pipe_coefficients.iter().enumerate() {
            positive(&format!("pipe_coefficients[{k}]"), *v)?;
        }
        for (k, &l) in self.multiples.iter().enumerate() {
            positive(&format!("multiples[{k}]"), l as f64)?;
        }
        let [first, last] = self.levels;
        let falls = self.tanks == 1 || first > last;
        if !(falls && last > 0.0 && first.is_finite()) {
            return Err(PlantError::Physical {
                field: "levels".into(),
                message: format!(
                    "the linear model (3.18) needs levels falling along the chain to a positive last level, got [{first}, {last}] for {} tanks",
                    self.tanks
                ),
            });
        }
        for (k, &p) in self.pumps.iter().enumerate() {
            let field = format!("pumps[{k}]");
            if p >= self.tanks {
                let message = format!("tank index {p} is outside the chain of {} tanks", self.tanks);
                return Err(PlantError::Physical { field, message });
            }
            if self.pumps[..k].contains(&p) {
                return Err(PlantError::Duplicate { field, name: format!("tank{}", p + 1) });
            }
        }
        if self.sensor_fault_gain.is_some_and(|g| !g.is_finite()) {
            return Err(PlantError::NotFinite { field: "sensor_fault_gain".into() });
        }
        Ok(())
    }

    /// The operating point `x*` (m): levels spaced evenly from `levels[0]` to `levels[1]`.
    pub fn operating_point(&self) -> Vec<f64> {
        let [first, last] = self.levels;
        let steps = self.tanks.saturating_sub(1).max(1);
        (0..self.tanks).map(|k| (first * (steps - k) as f64 + last * k as f64) / steps as f64).collect()
    }

    /// `T_cyc,k = l_k T_base` of tank `k` (0-based), `l_k` the multiples cycled.
    pub fn t_cyc(&self, k: usize) -> f64 {
        self.multiples[k % self.multiples.len()] as f64 * self.base_cycle
    }

    /// The linearised chain (module docs) as a coupled plant of `N` one-state sub-systems
    /// `tank1 .. tankN` in chain order (states are deviations from `x*`), the pumps' inputs
    /// in tank order.
    ///
    /// # Errors
    /// As [`Self::validate`].
    pub fn plant(&self) -> Result<CoupledPlant, PlantError> {
        self.validate()?;
        let n = self.tanks;
        let x = self.operating_point();
        let (s, sn, g) = (self.cross_section, self.pipe_cross_section, self.g);
        let pipe = |k: usize| self.pipe_coefficients[k % self.pipe_coefficients.len()];
        // Pipe k joins tanks k and k+1: its linear coefficient A_{k,k+1} and its flow at x*.
        let gain: Vec<f64> = (0..n - 1).map(|k| torricelli_gain(pipe(k), sn, s, g, x[k] - x[k + 1])).collect();
        let flow: Vec<f64> = (0..n - 1).map(|k| torricelli_flow(pipe(k), sn, g, x[k] - x[k + 1])).collect();
        let drain_gain = torricelli_gain(self.drain_coefficient, sn, s, g, x[n - 1]);
        let drain_flow = torricelli_flow(self.drain_coefficient, sn, g, x[n - 1]);
        let scalar = |v: f64| DMatrix::from_element(1, 1, v);
        let subsystems = (0..n)
            .map(|k| {
                let last = k + 1 == n;
                let left = k.checked_sub(1);
                let right = (!last).then_some(k);
                let drain = last.then_some((drain_gain, drain_flow));
                let diag = left.map_or(0.0, |p| gain[p]) + right.map_or(0.0, |p| gain[p]) + drain.map_or(0.0, |d| d.0);
                let net = left.map_or(0.0, |p| flow[p]) - right.map_or(0.0, |p| flow[p]) - drain.map_or(0.0, |d| d.1);
                let pumped = self.pumps.contains(&k);
                // A pump holds its tank still at x* (u* = -net); elsewhere the imbalance is
                // the Taylor constant (reading 2).
                let affine = if pumped { 0.0 } else { net / s };
                let b = if pumped { scalar(1.0 / s) } else { DMatrix::zeros(1, 0) };
                let name = format!("tank{}", k + 1);
                let sub = Subsystem::new(&name, self.t_cyc(k), scalar(-diag), b, scalar(1.0))
                    .with_bd(scalar(1.0))
                    .with_affine(DVector::from_element(1, affine));
                match self.sensor_fault_gain {
                    Some(f) => sub.with_faults(DMatrix::zeros(1, 1), scalar(f), vec![format!("{name}.sensor")]),
                    None => sub,
                }
            })
            .collect();
        let couplings = (0..n - 1)
            .flat_map(|k| {
                [
                    Coupling { to: k, from: k + 1, a: scalar(gain[k]) },
                    Coupling { to: k + 1, from: k, a: scalar(gain[k]) },
                ]
            })
            .collect();
        CoupledPlant::new(subsystems, couplings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{Model, ModelSettings};
    use crate::schedule::ScheduleError;

    /// The three-tank in chain order tank1, tank3, tank2 (module docs).
    fn three_tank_as_chain() -> TankChainParams {
        TankChainParams { base_cycle: 0.004, multiples: vec![2, 6, 3], ..TankChainParams::new(3) }
    }

    /// Chain position -> three-tank index (tank1, tank3, tank2).
    const PERM: [usize; 3] = [0, 2, 1];

    /// Same formulas in the same order of operations, so the linear models agree to
    /// rounding (1e-15 relative to the largest entry).
    #[test]
    fn three_tanks_reproduce_the_three_tank_linearisation() {
        let chain = three_tank_as_chain().plant().unwrap();
        let tank = ThreeTankParams::default().plant().unwrap();
        let ((ac, bc, cc), (at, bt, ct)) = (chain.continuous(), tank.continuous());
        let tol = 1e-15 * at.amax();
        for (p, q) in (0..3).flat_map(|p| (0..3).map(move |q| (p, q))) {
            assert!((ac[(p, q)] - at[(PERM[p], PERM[q])]).abs() <= tol, "A[{p},{q}]: {ac} vs {at}");
        }
        for (p, c) in (0..3).flat_map(|p| (0..2).map(move |c| (p, c))) {
            assert_eq!(bc[(p, c)], bt[(PERM[p], c)], "B[{p},{c}]");
        }
        assert_eq!(cc, ct, "C (identity)");
        for (p, sub) in chain.subsystems().iter().enumerate() {
            let want = &tank.subsystems()[PERM[p]];
            let tol = 1e-12 * want.affine[0].abs() + 1e-18;
            assert!((sub.affine[0] - want.affine[0]).abs() <= tol, "affine of chain tank {p}");
            assert_eq!((sub.t_cyc, &sub.bd, &sub.ef, &sub.ff), (want.t_cyc, &want.bd, &want.ef, &want.ff));
        }
    }

    /// The same chain in the same schedule gives the three-tank's theta and lifted size.
    #[test]
    fn three_tanks_reproduce_the_three_tank_lifting() {
        let settings = ModelSettings::default();
        let chain = Model::build(three_tank_as_chain().plant().unwrap(), &settings).unwrap();
        let tank = Model::build(ThreeTankParams::default().plant().unwrap(), &settings).unwrap();
        assert_eq!((chain.schedule.theta(), chain.lifted.n()), (tank.schedule.theta(), tank.lifted.n()));
        assert_eq!(chain.integrated.a[0].shape(), tank.integrated.a[0].shape());
    }

    /// Every default chain: a symmetric tridiagonal A (each pipe couples both ways with the
    /// same coefficient) whose rows sum to zero except the draining last tank's, hence
    /// -A positive definite (stable); input columns at the pumps only.
    #[test]
    fn default_chains_are_well_formed() {
        for n in 1..=13 {
            let params = TankChainParams::new(n);
            let plant = params.plant().unwrap();
            let (a, b, _) = plant.continuous();
            assert_eq!(a, a.transpose(), "N = {n}: A symmetric");
            assert!(a.iter().enumerate().all(|(k, v)| (k % n).abs_diff(k / n) <= 1 || *v == 0.0), "N = {n}");
            for r in 0..n - 1 {
                assert!(a.row(r).sum().abs() <= 1e-12 * a.amax(), "N = {n}: row {r} sums to {}", a.row(r).sum());
            }
            assert!(a.row(n - 1).sum() < 0.0, "N = {n}: the drain");
            assert!((-&a).cholesky().is_some(), "N = {n}: -A positive definite");
            assert_eq!(b.ncols(), params.pumps.len(), "N = {n}");
            assert_eq!(plant.fault_channels().len(), n);
            let x = params.operating_point();
            assert!(x.windows(2).all(|w| w[0] > w[1]) && (x[0] - 0.30).abs() < 1e-15, "N = {n}: {x:?}");
        }
    }

    /// Rates 1, 2, 3 along the chain: theta = 6 units, the lifted state holds each tank's
    /// 6 / l samples of one period, and the default base cycle is feasible up to N = 96.
    #[test]
    fn default_chains_have_feasible_schedules_and_lifted_models() {
        for n in [1, 2, 3, 4, 6, 12, 24, 96] {
            let model = Model::build(TankChainParams::new(n).plant().unwrap(), &ModelSettings::default()).unwrap();
            assert_eq!(model.schedule.h, [1, 2, 6][n.min(3) - 1], "N = {n}: lcm of the multiples");
            let samples: usize = (0..n).map(|k| model.schedule.h / [1, 2, 3][k % 3]).sum();
            assert_eq!(model.lifted.n(), samples, "N = {n}");
            assert_eq!(model.schedule.units[0].transmissions.len(), n + 1, "N = {n}: N sensors + the command");
            for m in model.integrated.a.iter().chain(&model.integrated.c) {
                assert!(m.iter().all(|v| v.is_finite()), "N = {n}");
            }
        }
    }

    /// One slot short of [`min_base_cycle`], unit 0 overflows and the error names every tank.
    #[test]
    fn base_cycle_below_the_minimum_overflows_unit_0() {
        let n = 12;
        let params = TankChainParams { base_cycle: n as f64 * 1e-3, ..TankChainParams::new(n) };
        let err = Model::build(params.plant().unwrap(), &ModelSettings::default()).unwrap_err();
        match err {
            ScheduleError::UnitOverflow { unit, needed, available, subsystems, .. } => {
                assert_eq!((unit, needed, available, subsystems.len()), (0, n + 1, n, n));
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let base = TankChainParams::new(4);
        let cases = [
            (TankChainParams { tanks: 0, ..base.clone() }, "tanks"),
            (TankChainParams { multiples: vec![], ..base.clone() }, "multiples"),
            (TankChainParams { multiples: vec![1, 0], ..base.clone() }, "multiples[1]"),
            (TankChainParams { pipe_coefficients: vec![0.4, -1.0], ..base.clone() }, "pipe_coefficients[1]"),
            (TankChainParams { base_cycle: f64::NAN, ..base.clone() }, "base_cycle"),
            (TankChainParams { levels: [0.2, 0.3], ..base.clone() }, "levels"),
            (TankChainParams { levels: [0.3, 0.0], ..base.clone() }, "levels"),
            (TankChainParams { pumps: vec![0, 4], ..base.clone() }, "pumps[1]"),
            (TankChainParams { pumps: vec![2, 2], ..base.clone() }, "pumps[1]"),
            (TankChainParams { sensor_fault_gain: Some(f64::INFINITY), ..base.clone() }, "sensor_fault_gain"),
        ];
        for (params, field) in cases {
            assert_eq!(params.plant().unwrap_err().field(), field);
        }
    }
}
