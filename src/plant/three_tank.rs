//! The three-tank benchmark of Section 3.3 and Chapter 6.
//!
//! Tanks 1 and 3 and tanks 3 and 2 are joined by pipes; pumps feed tanks 1 and 2 and
//! tank 2 drains to the reservoir. With Torricelli's law the levels obey
//!
//! ```text
//!   S dx1/dt = u1 - q13 ,   S dx3/dt = q13 - q32 ,   S dx2/dt = u2 + q32 - q20 ,
//!   q13 = a1 s_n sgn(x1-x3) sqrt(2 g |x1-x3|),  q32 = a3 s_n sgn(x3-x2) sqrt(2 g |x3-x2|),
//!   q20 = a2 s_n sqrt(2 g x2) ,
//! ```
//!
//! and linearised at `x0` they give (3.17) with the coefficients (3.18).
//!
//! The thesis's operating point `x0 = [0.30, 0.20, 0.25] m` is not an equilibrium: with
//! tanks 1 and 2 held at their set points, tank 3 settles where `q13 = q32`, that is at
//! `x3 = (a1² x1 + a3² x2) / (a1² + a3²)` (0.2371 m for the Section 6.1 values). Two
//! linearisations are offered (DESIGN.md section 8, reading 2):
//! [`LinearisationPoint::OperatingPoint`] keeps `x0` (this reproduces the scalars of
//! Section 6.1) and carries the Taylor constant `f(x0, u0)` (about -3.9e-4 m/s on tank 3)
//! as a known constant input; [`LinearisationPoint::Equilibrium`] linearises at the true
//! equilibrium, where that constant vanishes.

use super::{positive, CoupledPlant, Coupling, PlantError, Subsystem};
use nalgebra::{DMatrix, DVector};

/// Where the Torricelli model is linearised.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LinearisationPoint {
    /// The given operating point `x0` (the thesis's choice).
    #[default]
    OperatingPoint,
    /// The equilibrium with tanks 1 and 2 at `x0` and tank 3 where its in- and outflow
    /// balance.
    Equilibrium,
}

/// How an actuator (pump) fault enters the model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActuatorFaultEntry {
    /// In flow units (m^3/s), through `B_i = 1/S`: the physical reading.
    Flow,
    /// In level-rate units (m/s), `E_f,i = 1`: discretised this is the thesis's
    /// `E_d,fi = B_d,di` of (6.11).
    LevelRate,
}

/// Physical parameters of the three-tank (Section 6.1 defaults).
#[derive(Debug, Clone, PartialEq)]
pub struct ThreeTankParams {
    /// Tank cross-section `S` (m^2).
    pub cross_section: f64,
    /// Pipe cross-section `s_n = s13 = s32 = s20` (m^2).
    pub pipe_cross_section: f64,
    /// Outflow coefficients `a1, a2, a3`.
    pub outflow_coefficients: [f64; 3],
    /// Gravity `g` (m/s^2).
    pub g: f64,
    /// Operating point `x0` (m); tanks 1 and 2 are also the set points.
    pub operating_point: [f64; 3],
    /// Where to linearise.
    pub linearise_at: LinearisationPoint,
    /// Pump limits `u1max, u2max` (m^3/s).
    pub pump_max: [f64; 2],
    /// Sampling periods `T_cyc,1..3` (s).
    pub t_cyc: [f64; 3],
    /// Sensor-fault gain `F_f,i` for every level sensor (2.5 in Section 6.2.1), if sensor
    /// faults are modelled.
    pub sensor_fault_gain: Option<f64>,
    /// Pump faults on tanks 1 and 2, if modelled.
    pub actuator_faults: Option<ActuatorFaultEntry>,
}

impl Default for ThreeTankParams {
    /// The values of Section 6.1 with the sampling periods of Section 3.3 and the sensor
    /// faults of Section 6.2.1.
    fn default() -> Self {
        ThreeTankParams {
            cross_section: 0.0154,
            pipe_cross_section: 5e-5,
            outflow_coefficients: [0.399, 0.799, 0.520],
            g: 9.81,
            operating_point: [0.30, 0.20, 0.25],
            linearise_at: LinearisationPoint::OperatingPoint,
            pump_max: [1.2417e-4, 1.2188e-4],
            t_cyc: [0.008, 0.012, 0.024],
            sensor_fault_gain: Some(2.5),
            actuator_faults: None,
        }
    }
}

/// The coefficients of (3.18) at a linearisation point, with the point itself.
#[derive(Debug, Clone, PartialEq)]
pub struct Linearisation {
    /// The point `x*` (m): the model's states are deviations from it.
    pub x: [f64; 3],
    /// The pump flows `u*` that hold tanks 1 and 2 still at `x*` (m^3/s): the model's
    /// inputs are deviations from them.
    pub u: [f64; 2],
    /// The levels where the gains were taken (m): `x*`, except for a re-linearisation
    /// ([`ThreeTankParams::relinearised`]).
    pub at: [f64; 3],
    /// `A_13` (1/s).
    pub a13: f64,
    /// `A_2` (1/s).
    pub a2: f64,
    /// `A_32` (1/s).
    pub a32: f64,
    /// `B_1 = B_2 = 1/S` (1/m^2).
    pub b: f64,
    /// Taylor constant (m/s): `f(x*, u*)`, non-zero only on tank 3 and only away from the
    /// equilibrium; after a re-linearisation `f(at, u*) - J(at) (at - x*)`, on every tank.
    pub affine: [f64; 3],
}

/// The 15 discretised scalars of Section 6.1 (names as in (3.19) and DESIGN.md section 6).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[allow(missing_docs)]
pub struct ThreeTankScalars {
    pub a_d11: f64,
    pub a_d22: f64,
    pub a_d33: f64,
    pub a_d13: f64,
    pub a_d23: f64,
    pub a_d311: f64,
    pub a_d312: f64,
    pub a_d313: f64,
    pub a_d321: f64,
    pub a_d322: f64,
    pub b_d1: f64,
    pub b_d2: f64,
    pub b_dd1: f64,
    pub b_dd2: f64,
    pub b_dd3: f64,
}

/// One fault channel of a tank: its entries of `E_f,i`, `F_f,i` and its physical scale.
struct FaultChannel {
    name: String,
    ef: f64,
    ff: f64,
    scale: f64,
}

/// Torricelli's law: the flow (m^3/s) through an opening of outflow coefficient `coef`
/// and cross-section `s_n` (m^2) under the head `dh` (m),
/// `coef s_n sgn(dh) sqrt(2 g |dh|)`: the `q13`, `q32`, `q20` of the module docs.
pub fn torricelli_flow(coef: f64, s_n: f64, g: f64, dh: f64) -> f64 {
    coef * s_n * dh.signum() * (2.0 * g * dh.abs()).sqrt()
}

/// (3.18) The slope of [`torricelli_flow`] per tank cross-section `s` (m^2) at the head
/// `dh > 0` (m): `d(q / S)/d(dh) = coef s_n / S sqrt(g / (2 dh))` (1/s), the coefficients
/// `A_13`, `A_2`, `A_32`.
pub fn torricelli_gain(coef: f64, s_n: f64, s: f64, g: f64, dh: f64) -> f64 {
    coef * s_n / s * (g / (2.0 * dh)).sqrt()
}

/// Whether levels `x` have the flow directions (3.18) assumes, `x1 > x3 > x2 > 0`.
fn flows_as_assumed(x: [f64; 3]) -> bool {
    x[0] > x[2] && x[2] > x[1] && x[1] > 0.0 && x[0].is_finite()
}

impl ThreeTankParams {
    /// Validates the parameters.
    ///
    /// # Errors
    /// [`PlantError::NotPositive`] for a non-positive area, coefficient, `g`, pump limit
    /// or period; [`PlantError::Physical`] when the operating point does not have
    /// `x1 > x3 > x2 > 0` (the flow directions (3.18) assumes).
    pub fn validate(&self) -> Result<(), PlantError> {
        positive("cross_section", self.cross_section)?;
        positive("pipe_cross_section", self.pipe_cross_section)?;
        positive("g", self.g)?;
        for (k, v) in self.outflow_coefficients.iter().enumerate() {
            positive(&format!("outflow_coefficients[{k}]"), *v)?;
        }
        for (k, v) in self.pump_max.iter().enumerate() {
            positive(&format!("pump_max[{k}]"), *v)?;
        }
        for (k, v) in self.t_cyc.iter().enumerate() {
            positive(&format!("t_cyc[{k}]"), *v)?;
        }
        let [x1, x2, x3] = self.operating_point;
        if !flows_as_assumed(self.operating_point) {
            return Err(PlantError::Physical {
                field: "operating_point".into(),
                message: format!("the linear model (3.18) needs x1 > x3 > x2 > 0, got [{x1}, {x2}, {x3}]"),
            });
        }
        if let Some(gain) = self.sensor_fault_gain {
            if !gain.is_finite() {
                return Err(PlantError::NotFinite { field: "faults.sensor.gain".into() });
            }
        }
        Ok(())
    }

    /// Pipe flows `(q13, q32, q20)` (m^3/s) at levels `x`.
    pub fn flows(&self, x: [f64; 3]) -> [f64; 3] {
        let [a1, a2, a3] = self.outflow_coefficients;
        let (sn, g) = (self.pipe_cross_section, self.g);
        [
            torricelli_flow(a1, sn, g, x[0] - x[2]),
            torricelli_flow(a3, sn, g, x[2] - x[1]),
            torricelli_flow(a2, sn, g, x[1].max(0.0)),
        ]
    }

    /// The nonlinear right-hand side `dx/dt` (m/s) at levels `x` and pump flows `u`: the
    /// balances of the module docs, by the tank network ([`Self::network`]) the simulator
    /// runs.
    pub fn rhs(&self, x: [f64; 3], u: [f64; 2]) -> [f64; 3] {
        let network = self.network();
        std::array::from_fn(|i| network.rate(i, &x, u.get(i).copied().unwrap_or(0.0)))
    }

    /// The equilibrium with tanks 1 and 2 at the operating point: tank 3 at
    /// `(a1² x1 + a3² x2) / (a1² + a3²)`.
    pub fn equilibrium(&self) -> [f64; 3] {
        let [x1, x2, _] = self.operating_point;
        let [a1, _, a3] = self.outflow_coefficients;
        let x3 = (a1 * a1 * x1 + a3 * a3 * x2) / (a1 * a1 + a3 * a3);
        [x1, x2, x3]
    }

    /// The pump flows `[q13, q20 - q32]` (m^3/s) that hold tanks 1 and 2 still at levels `x`.
    pub fn holding_flows(&self, x: [f64; 3]) -> [f64; 2] {
        let [q13, q32, q20] = self.flows(x);
        [q13, q20 - q32]
    }

    /// The fault channels of tank `i` (0-based): sensor fault `tank{i+1}.sensor` first,
    /// then the pump fault `tank{i+1}.actuator` (tanks 1 and 2), as configured.
    fn fault_channels(&self, i: usize, b: f64) -> Vec<FaultChannel> {
        let mut out = Vec::new();
        if let Some(gain) = self.sensor_fault_gain {
            out.push(FaultChannel { name: format!("tank{}.sensor", i + 1), ef: 0.0, ff: gain, scale: gain });
        }
        if let (Some(entry), true) = (self.actuator_faults, i < 2) {
            let (ef, scale) = match entry {
                ActuatorFaultEntry::Flow => (b, 1.0),
                ActuatorFaultEntry::LevelRate => (1.0, self.cross_section),
            };
            out.push(FaultChannel { name: format!("tank{}.actuator", i + 1), ef, ff: 0.0, scale });
        }
        out
    }

    /// Physical size of one unit of each fault channel of [`Self::plant`], in channel
    /// order: a sensor fault `f` shifts the measurement by `gain * f` metres; a pump fault
    /// `f` is `f` m^3/s ([`ActuatorFaultEntry::Flow`]) or `S f` m^3/s
    /// ([`ActuatorFaultEntry::LevelRate`]).
    pub fn fault_scales(&self) -> Vec<f64> {
        (0..3).flat_map(|i| self.fault_channels(i, 1.0 / self.cross_section)).map(|c| c.scale).collect()
    }

    /// The gains `(A_13, A_2, A_32)` of (3.18) at levels `x` (1/s).
    fn gains(&self, x: [f64; 3]) -> (f64, f64, f64) {
        let [a1, a2, a3] = self.outflow_coefficients;
        let (s, sn, g) = (self.cross_section, self.pipe_cross_section, self.g);
        (
            torricelli_gain(a1, sn, s, g, x[0] - x[2]),
            torricelli_gain(a2, sn, s, g, x[1]),
            torricelli_gain(a3, sn, s, g, x[2] - x[1]),
        )
    }

    /// (3.18) The linearisation at the chosen point.
    pub fn linearise(&self) -> Linearisation {
        let x = match self.linearise_at {
            LinearisationPoint::OperatingPoint => self.operating_point,
            LinearisationPoint::Equilibrium => self.equilibrium(),
        };
        let u = self.holding_flows(x);
        let (a13, a2, a32) = self.gains(x);
        Linearisation { x, u, at: x, a13, a2, a32, b: 1.0 / self.cross_section, affine: self.rhs(x, u) }
    }

    /// Re-linearisation: (3.18) at levels `at` (m), kept in the coordinates of
    /// [`Self::linearise`] (states deviations `δ` from its `x*`, inputs from its `u*`), so
    /// that an estimator can swap its model without moving its state. With `Δ = at - x*`
    /// and `J` the Jacobian at `at`,
    ///
    /// ```text
    ///   dδ/dt ≈ f(at, u*) + J (δ - Δ) + B (u - u*) ,
    /// ```
    ///
    /// so the gains are those at `at` and the Taylor constant is `f(at, u*) - J Δ` (zero
    /// for `at = x*` at an equilibrium). `None` unless `at` has the flow directions
    /// (3.18) assumes, `x1 > x3 > x2 > 0`.
    pub fn relinearised(&self, at: [f64; 3]) -> Option<Linearisation> {
        if !flows_as_assumed(at) {
            return None;
        }
        let reference = self.linearise();
        let (a13, a2, a32) = self.gains(at);
        let d: [f64; 3] = std::array::from_fn(|i| at[i] - reference.x[i]);
        let j_delta =
            [a13 * (d[2] - d[0]), a32 * d[2] - (a2 + a32) * d[1], a13 * d[0] + a32 * d[1] - (a32 + a13) * d[2]];
        let f = self.rhs(at, reference.u);
        Some(Linearisation { at, a13, a2, a32, affine: std::array::from_fn(|i| f[i] - j_delta[i]), ..reference })
    }

    /// (3.17) The linearised three-tank as a coupled plant of three one-state sub-systems
    /// `tank1, tank2, tank3` (states are deviations from the linearisation point).
    /// `B_d,i = 1` for each tank; fault channels as configured: sensor faults
    /// `tank{i}.sensor` first (in tank order), then pump faults `tank{1,2}.actuator`.
    ///
    /// # Errors
    /// As [`Self::validate`].
    pub fn plant(&self) -> Result<CoupledPlant, PlantError> {
        self.plant_of(&self.linearise())
    }

    /// (3.17) with the coefficients of `lin` (from [`Self::linearise`] or
    /// [`Self::relinearised`]).
    ///
    /// # Errors
    /// As [`Self::validate`].
    pub fn plant_of(&self, lin: &Linearisation) -> Result<CoupledPlant, PlantError> {
        self.validate()?;
        let scalar = |v: f64| DMatrix::from_element(1, 1, v);
        let diag = [-lin.a13, -(lin.a2 + lin.a32), -(lin.a32 + lin.a13)];
        let subsystems = (0..3)
            .map(|i| {
                let b = if i < 2 { scalar(lin.b) } else { DMatrix::zeros(1, 0) };
                let channels = self.fault_channels(i, lin.b);
                let ef: Vec<f64> = channels.iter().map(|c| c.ef).collect();
                let ff: Vec<f64> = channels.iter().map(|c| c.ff).collect();
                let names: Vec<String> = channels.into_iter().map(|c| c.name).collect();
                let s = names.len();
                Subsystem::new(format!("tank{}", i + 1), self.t_cyc[i], scalar(diag[i]), b, scalar(1.0))
                    .with_bd(scalar(1.0))
                    .with_faults(DMatrix::from_row_slice(1, s, &ef), DMatrix::from_row_slice(1, s, &ff), names)
                    .with_affine(DVector::from_element(1, lin.affine[i]))
            })
            .collect();
        let couplings = vec![
            Coupling { to: 0, from: 2, a: scalar(lin.a13) },
            Coupling { to: 1, from: 2, a: scalar(lin.a32) },
            Coupling { to: 2, from: 0, a: scalar(lin.a13) },
            Coupling { to: 2, from: 1, a: scalar(lin.a32) },
        ];
        CoupledPlant::new(subsystems, couplings)
    }

    /// The 15 scalars of (3.19) / Section 6.1, with the distinct integration limits of
    /// (3.19) (DESIGN.md section 8, reading 1: the printed "equal" A_d,31x agree only to
    /// four digits). Requires `T_cyc,3 = 3 T_cyc,1 = 2 T_cyc,2`, the rates of Section 3.3.
    ///
    /// # Errors
    /// [`PlantError::Physical`] for other rates (the names of (3.19) then do not apply).
    pub fn scalars(&self) -> Result<ThreeTankScalars, PlantError> {
        self.validate()?;
        let [t1, t2, t3] = self.t_cyc;
        if ((t3 - 3.0 * t1).abs() > 1e-12 * t3) || ((t3 - 2.0 * t2).abs() > 1e-12 * t3) {
            return Err(PlantError::Physical {
                field: "t_cyc".into(),
                message: "the scalars of (3.19) are defined for T_cyc,3 = 3 T_cyc,1 = 2 T_cyc,2".into(),
            });
        }
        use crate::discretize::held_segment;
        let lin = self.linearise();
        let one = DMatrix::from_element(1, 1, 1.0);
        let a11 = DMatrix::from_element(1, 1, -lin.a13);
        let a22 = DMatrix::from_element(1, 1, -(lin.a2 + lin.a32));
        let a33 = DMatrix::from_element(1, 1, -(lin.a32 + lin.a13));
        let seg = |a: &DMatrix<f64>, t: f64, t0: f64, t1: f64| held_segment(a, &one, t, t0, t1)[(0, 0)];
        let e13 = seg(&a11, t1, 0.0, t1);
        let e23 = seg(&a22, t2, 0.0, t2);
        Ok(ThreeTankScalars {
            a_d11: (-lin.a13 * t1).exp(),
            a_d22: (-(lin.a2 + lin.a32) * t2).exp(),
            a_d33: (-(lin.a32 + lin.a13) * t3).exp(),
            a_d13: e13 * lin.a13,
            a_d23: e23 * lin.a32,
            a_d311: seg(&a33, t3, 0.0, t1) * lin.a13,
            a_d312: seg(&a33, t3, t1, 2.0 * t1) * lin.a13,
            a_d313: seg(&a33, t3, 2.0 * t1, t3) * lin.a13,
            a_d321: seg(&a33, t3, 0.0, t2) * lin.a32,
            a_d322: seg(&a33, t3, t2, t3) * lin.a32,
            b_d1: e13 * lin.b,
            b_d2: e23 * lin.b,
            b_dd1: e13,
            b_dd2: e23,
            b_dd3: seg(&a33, t3, 0.0, t3),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Section 6.1 prints the scalars to four decimals; each must round to the printed
    /// value (|computed - printed| <= 0.5e-4).
    #[test]
    fn diss_section_6_1_scalars() {
        let s = ThreeTankParams::default().scalars().unwrap();
        let printed = [
            ("a_d11", s.a_d11, 0.9999),
            ("a_d22", s.a_d22, 0.9996),
            ("a_d33", s.a_d33, 0.9993),
            ("a_d13", s.a_d13, 0.0001),
            ("a_d23", s.a_d23, 0.0002),
            ("a_d311", s.a_d311, 0.0001),
            ("a_d312", s.a_d312, 0.0001),
            ("a_d313", s.a_d313, 0.0001),
            ("a_d321", s.a_d321, 0.0002),
            ("a_d322", s.a_d322, 0.0002),
            ("b_d1", s.b_d1, 0.5195),
            ("b_d2", s.b_d2, 0.7791),
            ("b_dd1", s.b_dd1, 0.0080),
            ("b_dd2", s.b_dd2, 0.0120),
            ("b_dd3", s.b_dd3, 0.0240),
        ];
        for (name, got, want) in printed {
            assert!((got - want).abs() <= 0.5e-4, "{name}: computed {got}, printed {want}");
        }
    }

    /// Scalar quadrature of the integrals of (3.19) (composite Simpson on a fine grid,
    /// error ~ h^4 |f''''| ~ 1e-20 here), independent of the matrix-exponential path.
    #[test]
    fn closed_form_matches_quadrature() {
        let p = ThreeTankParams::default();
        let s = p.scalars().unwrap();
        let lin = p.linearise();
        let [t1, t2, t3] = p.t_cyc;
        let simpson = |f: &dyn Fn(f64) -> f64, lo: f64, hi: f64| {
            let n = 2000;
            let h = (hi - lo) / n as f64;
            let mut acc = f(lo) + f(hi);
            for k in 1..n {
                acc += f(lo + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
            }
            acc * h / 3.0
        };
        let l33 = lin.a32 + lin.a13;
        let l22 = lin.a2 + lin.a32;
        let k1 = |tau: f64| (-lin.a13 * (t1 - tau)).exp();
        let k2 = |tau: f64| (-l22 * (t2 - tau)).exp();
        let k3 = |tau: f64| (-l33 * (t3 - tau)).exp();
        let checks = [
            (s.a_d13, simpson(&k1, 0.0, t1) * lin.a13),
            (s.a_d23, simpson(&k2, 0.0, t2) * lin.a32),
            (s.a_d311, simpson(&k3, 0.0, t1) * lin.a13),
            (s.a_d312, simpson(&k3, t1, 2.0 * t1) * lin.a13),
            (s.a_d313, simpson(&k3, 2.0 * t1, t3) * lin.a13),
            (s.a_d321, simpson(&k3, 0.0, t2) * lin.a32),
            (s.a_d322, simpson(&k3, t2, t3) * lin.a32),
            (s.b_d1, simpson(&k1, 0.0, t1) * lin.b),
            (s.b_d2, simpson(&k2, 0.0, t2) * lin.b),
            (s.b_dd1, simpson(&k1, 0.0, t1)),
            (s.b_dd2, simpson(&k2, 0.0, t2)),
            (s.b_dd3, simpson(&k3, 0.0, t3)),
        ];
        for (k, (closed, quad)) in checks.iter().enumerate() {
            assert!((closed - quad).abs() <= 1e-12 * quad.abs(), "scalar {k}: {closed} vs {quad}");
        }
    }

    /// The "equal" A_d,31x of Section 6.1 differ beyond the fourth digit (reading 1).
    #[test]
    fn a_d31x_are_distinct() {
        let s = ThreeTankParams::default().scalars().unwrap();
        assert!(s.a_d311 < s.a_d312 && s.a_d312 < s.a_d313);
    }

    #[test]
    fn equilibrium_of_tank3_is_near_0_237() {
        let p = ThreeTankParams::default();
        let x = p.equilibrium();
        assert!((x[2] - 0.2371).abs() < 1e-4, "{}", x[2]);
        let f = p.rhs(x, p.holding_flows(x));
        assert!(f.iter().all(|v| v.abs() < 1e-15), "{f:?}");
    }

    #[test]
    fn taylor_constant_at_the_thesis_point() {
        let lin = ThreeTankParams::default().linearise();
        assert_eq!(lin.affine[0], 0.0);
        assert!(lin.affine[1].abs() < 1e-18);
        assert!((lin.affine[2] + 3.9e-4).abs() < 0.05e-4, "{}", lin.affine[2]);
        let eq = ThreeTankParams { linearise_at: LinearisationPoint::Equilibrium, ..Default::default() }.linearise();
        assert!(eq.affine.iter().all(|v| v.abs() < 1e-15));
    }

    /// The re-linearised model at `at` is the tangent of the Torricelli model there, in the
    /// coordinates of the first linearisation: at `δ = at - x*` its right-hand side is the
    /// nonlinear one for any input, and its gains are the Torricelli gains at `at`.
    #[test]
    fn relinearisation_is_the_tangent_at_the_new_point() {
        let p = ThreeTankParams::default();
        let reference = p.linearise();
        assert_eq!(p.relinearised(reference.x), Some(reference.clone()));
        let at = [0.23, 0.2, 0.211];
        let lin = p.relinearised(at).unwrap();
        assert_eq!((lin.x, lin.u, lin.at), (reference.x, reference.u, at));
        let d: Vec<f64> = (0..3).map(|i| at[i] - reference.x[i]).collect();
        for u in [reference.u, [1.0e-4, 2.0e-5]] {
            let du = [u[0] - reference.u[0], u[1] - reference.u[1]];
            let linear = [
                lin.affine[0] - lin.a13 * d[0] + lin.a13 * d[2] + lin.b * du[0],
                lin.affine[1] - (lin.a2 + lin.a32) * d[1] + lin.a32 * d[2] + lin.b * du[1],
                lin.affine[2] + lin.a13 * d[0] + lin.a32 * d[1] - (lin.a32 + lin.a13) * d[2],
            ];
            let exact = p.rhs(at, u);
            for i in 0..3 {
                assert!((linear[i] - exact[i]).abs() < 1e-15, "tank {}: {} vs {}", i + 1, linear[i], exact[i]);
            }
        }
        let at_gains = ThreeTankParams { operating_point: at, ..p.clone() }.linearise();
        assert_eq!((lin.a13, lin.a2, lin.a32), (at_gains.a13, at_gains.a2, at_gains.a32));
        // Without the flow directions of (3.18), or not finite: no model.
        assert_eq!(p.relinearised([0.2, 0.2, 0.25]), None);
        assert_eq!(p.relinearised([f64::NAN, 0.2, 0.25]), None);
    }

    #[test]
    fn operating_point_must_order_the_levels() {
        let p = ThreeTankParams { operating_point: [0.2, 0.3, 0.25], ..Default::default() };
        let err = p.plant().unwrap_err();
        assert_eq!(err.field(), "operating_point");
    }
}
