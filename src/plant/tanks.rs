//! Networks of Torricelli tanks: the physics the simulator and the tank nodes run, for the
//! three-tank of Chapter 6 ([`ThreeTankParams::tank_plant`]) and the `N`-tank chain
//! ([`TankChainParams::tank_plant`]) alike.
//!
//! Tanks of cross-section `S` are joined by pipes, some drain to the reservoir and some are
//! fed by pumps. Tank `i` obeys
//!
//! ```text
//!   S dx_i/dt = [i fed by pump p] u_p + Σ_{pipes l -> i} q_li - Σ_{pipes i -> l} q_il - Σ_{drains of i} q_i0 ,
//!   q_il = a s_n sgn(x_i - x_l) sqrt(2 g |x_i - x_l|) ,   q_i0 = a s_n sqrt(2 g x_i) ,
//! ```
//!
//! ([`torricelli_flow`]), the three-tank's equations of [`crate::plant::three_tank`] for
//! pipes 1 -> 3, 3 -> 2 and the drain of tank 2. A [`TankPlant`] adds what a closed loop
//! on the network needs: the linearisation point of the estimators' model, the set points
//! and limits of the pump loops, the levels a run starts from and the physical scale of
//! every fault channel.

use super::chain::TankChainParams;
use super::operating_point::OperatingPoint;
use super::three_tank::{torricelli_flow, ThreeTankParams};
use nalgebra::DVector;

/// A pipe between two tanks: positive flow runs `from -> to`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pipe {
    /// Upstream tank (0-based).
    pub from: usize,
    /// Downstream tank (0-based).
    pub to: usize,
    /// Outflow coefficient `a`.
    pub coefficient: f64,
}

/// An opening from a tank to the reservoir.
#[derive(Debug, Clone, PartialEq)]
pub struct Drain {
    /// The tank (0-based).
    pub tank: usize,
    /// Outflow coefficient `a`.
    pub coefficient: f64,
}

/// A pump: the input `u_p` of the plant, feeding one tank.
#[derive(Debug, Clone, PartialEq)]
pub struct PumpSpec {
    /// The tank it feeds (0-based).
    pub tank: usize,
    /// Its limit `u_max` (m^3/s).
    pub max: f64,
}

/// The physics of a tank network (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct TankNetwork {
    /// Number of tanks.
    pub tanks: usize,
    /// Tank cross-section `S` (m^2).
    pub cross_section: f64,
    /// Cross-section `s_n` of every pipe and drain (m^2).
    pub pipe_cross_section: f64,
    /// Gravity `g` (m/s^2).
    pub g: f64,
    /// The pipes.
    pub pipes: Vec<Pipe>,
    /// The drains.
    pub drains: Vec<Drain>,
    /// The pumps in input order (`u_p` is pump `p`'s flow).
    pub pumps: Vec<PumpSpec>,
}

impl TankNetwork {
    /// The tanks that share a pipe with tank `i`, in index order: the levels a tank node
    /// receives from its neighbours every slot.
    pub fn neighbours(&self, i: usize) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .pipes
            .iter()
            .filter_map(|p| match (p.from == i, p.to == i) {
                (true, _) => Some(p.to),
                (_, true) => Some(p.from),
                _ => None,
            })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The pump that feeds tank `i`, if any (its input index).
    pub fn pump_of(&self, i: usize) -> Option<usize> {
        self.pumps.iter().position(|p| p.tank == i)
    }

    /// `dx_i/dt` (m/s) of tank `i` at levels `x` (only tank `i`'s and its neighbours'
    /// entries are read; negative levels count as empty) with the inflow `inflow` of its
    /// pump (m^3/s; 0 for a tank without one).
    pub fn rate(&self, i: usize, x: &[f64], inflow: f64) -> f64 {
        let (sn, g) = (self.pipe_cross_section, self.g);
        let mut net = inflow;
        for p in &self.pipes {
            if p.to == i || p.from == i {
                let q = torricelli_flow(p.coefficient, sn, g, x[p.from].max(0.0) - x[p.to].max(0.0));
                net = if p.to == i { net + q } else { net - q };
            }
        }
        for d in self.drains.iter().filter(|d| d.tank == i) {
            net -= torricelli_flow(d.coefficient, sn, g, x[i].max(0.0));
        }
        net / self.cross_section
    }
}

/// A tank network with what a closed loop on it needs (module docs). Vectors are per tank
/// unless they say per pump or per fault channel.
#[derive(Debug, Clone, PartialEq)]
pub struct TankPlant {
    /// The physics.
    pub network: TankNetwork,
    /// The linearisation point `x*` (m): the estimators' states are deviations from it.
    pub x_lin: Vec<f64>,
    /// The pump flows `u*` of the linearisation (m^3/s, per pump): the estimators' inputs
    /// are deviations from them.
    pub u_lin: Vec<f64>,
    /// The set point of each pump's loop: its tank's level at the operating point (m, per
    /// pump).
    pub setpoints: Vec<f64>,
    /// The levels a run starts from unless its scenario says otherwise (m).
    pub rest_levels: Vec<f64>,
    /// The pump flows in force at the start, which hold the pumped tanks still at
    /// `rest_levels` (m^3/s, per pump); the PI integrators start there too.
    pub rest_flows: Vec<f64>,
    /// Physical size of one unit of each fault channel of the linear model, in channel
    /// order (m for a sensor fault, m^3/s for a pump fault).
    pub fault_scales: Vec<f64>,
}

impl TankPlant {
    /// Number of tanks.
    pub fn tanks(&self) -> usize {
        self.network.tanks
    }

    /// Number of pumps.
    pub fn pumps(&self) -> usize {
        self.network.pumps.len()
    }

    /// The linearisation point as the estimators see it: one level per tank (state and
    /// output alike), one flow per pump.
    pub fn operating_point(&self) -> OperatingPoint {
        let levels: Vec<DVector<f64>> = self.x_lin.iter().map(|&x| DVector::from_element(1, x)).collect();
        OperatingPoint { x: levels.clone(), y: levels, u: self.u_lin.clone(), fault_scales: self.fault_scales.clone() }
    }
}

impl ThreeTankParams {
    /// The three-tank as a tank network: pipes 1 -> 3 (`a1`) and 3 -> 2 (`a3`), the drain
    /// of tank 2 (`a2`), pumps on tanks 1 and 2.
    pub fn network(&self) -> TankNetwork {
        let [a1, a2, a3] = self.outflow_coefficients;
        TankNetwork {
            tanks: 3,
            cross_section: self.cross_section,
            pipe_cross_section: self.pipe_cross_section,
            g: self.g,
            pipes: vec![Pipe { from: 0, to: 2, coefficient: a1 }, Pipe { from: 2, to: 1, coefficient: a3 }],
            drains: vec![Drain { tank: 1, coefficient: a2 }],
            pumps: (0..2).map(|p| PumpSpec { tank: p, max: self.pump_max[p] }).collect(),
        }
    }

    /// The three-tank's [`Self::network`], linearised as configured, starting at the
    /// equilibrium of the set points with the flows that hold it.
    pub fn tank_plant(&self) -> TankPlant {
        let lin = self.linearise();
        let rest = self.equilibrium();
        TankPlant {
            network: self.network(),
            x_lin: lin.x.to_vec(),
            u_lin: lin.u.to_vec(),
            setpoints: self.operating_point[..2].to_vec(),
            rest_levels: rest.to_vec(),
            rest_flows: self.holding_flows(rest).to_vec(),
            fault_scales: self.fault_scales(),
        }
    }
}

impl TankChainParams {
    /// The chain as a tank network: pipe `k -> k+1` for every `k`, the last tank's drain,
    /// the pumps of [`Self::pumps`] in tank order (the order of [`Self::plant`]'s inputs,
    /// whatever order the file lists them in) with the three-tank's limit of pump 1
    /// ([`ThreeTankParams::default`]). Linearised at the operating point `x*`, where a run
    /// also starts, with the pump flows that hold the pumped tanks still there (the others
    /// drift by their Taylor constants, as tank 3 of the three-tank does at `x0`). For a
    /// chain that passes [`Self::validate`].
    pub fn tank_plant(&self) -> TankPlant {
        let mut pumps = self.pumps.clone();
        pumps.sort_unstable();
        let pipe = |k: usize| self.pipe_coefficients[k % self.pipe_coefficients.len()];
        let u_max = ThreeTankParams::default().pump_max[0];
        let network = TankNetwork {
            tanks: self.tanks,
            cross_section: self.cross_section,
            pipe_cross_section: self.pipe_cross_section,
            g: self.g,
            pipes: (0..self.tanks.saturating_sub(1))
                .map(|k| Pipe { from: k, to: k + 1, coefficient: pipe(k) })
                .collect(),
            drains: vec![Drain { tank: self.tanks.saturating_sub(1), coefficient: self.drain_coefficient }],
            pumps: pumps.iter().map(|&tank| PumpSpec { tank, max: u_max }).collect(),
        };
        let x = self.operating_point();
        // The flow that cancels the rest of a pumped tank's balance.
        let hold: Vec<f64> = pumps.iter().map(|&k| -network.rate(k, &x, 0.0) * network.cross_section).collect();
        TankPlant {
            setpoints: pumps.iter().map(|&k| x[k]).collect(),
            rest_levels: x.clone(),
            rest_flows: hold.clone(),
            u_lin: hold,
            x_lin: x,
            fault_scales: self.sensor_fault_gain.map_or(Vec::new(), |g| vec![g; self.tanks]),
            network,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The network's rates are the three-tank's balances of `three_tank`'s module docs bit
    /// for bit (the same flows, summed in the same order), wherever the levels are (negative
    /// ones count as empty).
    #[test]
    fn three_tank_network_is_the_three_tank_rhs() {
        let p = ThreeTankParams::default();
        let net = p.network();
        let s = p.cross_section;
        for x in [[0.30, 0.20, 0.25], [0.1, 0.4, 0.2], [0.0, 0.0, 0.0], [-0.01, 0.3, 0.3_f64]] {
            for u in [[1e-4, 2e-5], [0.0, 0.0]] {
                let [q13, q32, q20] = p.flows([x[0].max(0.0), x[1].max(0.0), x[2].max(0.0)]);
                let want = [(u[0] - q13) / s, (u[1] + q32 - q20) / s, (q13 - q32) / s];
                for (i, w) in want.iter().enumerate() {
                    let inflow = net.pump_of(i).map_or(0.0, |q| u[q]);
                    assert_eq!(net.rate(i, &x, inflow).to_bits(), w.to_bits(), "tank {} at {x:?}", i + 1);
                }
            }
        }
        assert_eq!((0..3).map(|i| net.neighbours(i)).collect::<Vec<_>>(), [vec![2], vec![2], vec![0, 1]]);
    }

    /// The chain's network linearises to the chain's linear plant: the Jacobian of the rates
    /// at `x*` (central differences) is `A`, the holding flows zero the pumped tanks' rates
    /// and the others' rates are the Taylor constants.
    #[test]
    fn chain_network_linearises_to_the_chain_plant() {
        let chain = TankChainParams::new(7);
        let tp = chain.tank_plant();
        let plant = chain.plant().unwrap();
        let (a, _, _) = plant.continuous();
        let net = &tp.network;
        let inflow = |i: usize| net.pump_of(i).map_or(0.0, |p| tp.u_lin[p]);
        for i in 0..7 {
            let rate = net.rate(i, &tp.x_lin, inflow(i));
            assert!((rate - plant.subsystems()[i].affine[0]).abs() < 1e-15, "tank {}: {rate}", i + 1);
            for j in 0..7 {
                let h = 1e-7;
                let (mut up, mut down) = (tp.x_lin.clone(), tp.x_lin.clone());
                up[j] += h;
                down[j] -= h;
                let d = (net.rate(i, &up, inflow(i)) - net.rate(i, &down, inflow(i))) / (2.0 * h);
                assert!((d - a[(i, j)]).abs() < 1e-6 * a.amax(), "A[{i},{j}]: {d} vs {}", a[(i, j)]);
            }
        }
        assert_eq!(net.neighbours(0), [1]);
        assert_eq!(net.neighbours(3), [2, 4]);
        assert_eq!(tp.setpoints, [tp.x_lin[0], tp.x_lin[6]]);
        assert_eq!(tp.fault_scales, vec![2.5; 7]);
        // Pumps listed against the tank order still feed the plant's inputs in tank order.
        let listed = TankChainParams { pumps: vec![6, 0], ..chain };
        assert_eq!(listed.tank_plant(), tp);
        let (_, b, _) = listed.plant().unwrap().continuous();
        assert!(b[(0, 0)] > 0.0 && b[(6, 1)] > 0.0);
    }
}
