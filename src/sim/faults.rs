//! Faults of a scenario, in physical units: on the tanks a sensor fault adds metres to a
//! level measurement ((6.1)), an actuator fault adds m^3/s to a pump's flow ((6.12)); on a
//! `coupled_lti` plant a fault drives its channel of (3.6) (through `E_f` and `F_f`) in the
//! channel's own units.

use crate::plant::tanks::TankNetwork;

/// Where a fault acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultTarget {
    /// The level sensor of tank `i` (0-based): channel `tank{i+1}.sensor`.
    Sensor(usize),
    /// The pump of tank `i` (0-based; a tank with a pump): channel `tank{i+1}.actuator`.
    Actuator(usize),
    /// Fault channel `c` (0-based, in the plant's channel order) of a `coupled_lti` plant.
    Channel(usize),
}

impl FaultTarget {
    /// Parses `tank1.sensor`, `tank2.actuator`, ... of a tank of `network` (an actuator
    /// only on a tank with a pump).
    pub fn parse(channel: &str, network: &TankNetwork) -> Option<FaultTarget> {
        let (tank, kind) = channel.split_once('.')?;
        let i = tank.strip_prefix("tank")?.parse::<usize>().ok()?.checked_sub(1)?;
        if tank != format!("tank{}", i + 1) {
            return None; // `tank01`: the channel would not match the plant's `tank1` by name
        }
        match kind {
            "sensor" if i < network.tanks => Some(FaultTarget::Sensor(i)),
            "actuator" if network.pump_of(i).is_some() => Some(FaultTarget::Actuator(i)),
            _ => None,
        }
    }
}

/// Time profile of a fault over its active window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Constant `value` (the thesis's rectangular faults).
    Step,
    /// From 0 at the start to `value` at the end (drift).
    Ramp,
    /// `value` for `on` periods, 0 for `off` periods, repeating.
    Intermittent {
        /// Periods on.
        on: u64,
        /// Periods off.
        off: u64,
    },
}

/// One fault of a scenario, active for periods `start..=end` (as (6.1) writes them).
#[derive(Debug, Clone, PartialEq)]
pub struct Fault {
    /// Channel name, e.g. `tank1.sensor`.
    pub channel: String,
    /// Where it acts.
    pub target: FaultTarget,
    /// Shape.
    pub shape: Shape,
    /// Magnitude (m for sensors, m^3/s for pumps).
    pub value: f64,
    /// First active period.
    pub start: u64,
    /// Last active period.
    pub end: u64,
}

impl Fault {
    /// The fault's value in period `k`.
    pub fn at(&self, k: u64) -> f64 {
        if k < self.start || k > self.end {
            return 0.0;
        }
        match self.shape {
            Shape::Step => self.value,
            Shape::Ramp => {
                let span = (self.end - self.start).max(1) as f64;
                self.value * (k - self.start) as f64 / span
            }
            Shape::Intermittent { on, off } => {
                if (k - self.start) % (on + off).max(1) < on {
                    self.value
                } else {
                    0.0
                }
            }
        }
    }

    /// Whether the fault is active in period `k`.
    pub fn active(&self, k: u64) -> bool {
        (self.start..=self.end).contains(&k)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes() {
        let f = |shape| Fault {
            channel: "tank1.sensor".into(),
            target: FaultTarget::Sensor(0),
            shape,
            value: 2.0,
            start: 10,
            end: 20,
        };
        assert_eq!(f(Shape::Step).at(9), 0.0);
        assert_eq!(f(Shape::Step).at(10), 2.0);
        assert_eq!(f(Shape::Step).at(21), 0.0);
        assert_eq!(f(Shape::Ramp).at(15), 1.0);
        let i = f(Shape::Intermittent { on: 2, off: 3 });
        let pattern: Vec<f64> = (10..=16).map(|k| i.at(k)).collect();
        assert_eq!(pattern, [2.0, 2.0, 0.0, 0.0, 0.0, 2.0, 2.0]);
        let three = crate::plant::three_tank::ThreeTankParams::default().tank_plant().network;
        assert_eq!(FaultTarget::parse("tank3.sensor", &three), Some(FaultTarget::Sensor(2)));
        assert_eq!(FaultTarget::parse("tank4.sensor", &three), None);
        assert_eq!(FaultTarget::parse("tank0.sensor", &three), None);
        assert_eq!(FaultTarget::parse("tank01.sensor", &three), None);
        assert_eq!(FaultTarget::parse("tank2.actuator", &three), Some(FaultTarget::Actuator(1)));
        assert_eq!(FaultTarget::parse("tank3.actuator", &three), None);
        assert_eq!(FaultTarget::parse("pump1", &three), None);
        let chain = crate::plant::chain::TankChainParams::new(5).tank_plant().network;
        assert_eq!(FaultTarget::parse("tank5.actuator", &chain), Some(FaultTarget::Actuator(4)));
        assert_eq!(FaultTarget::parse("tank2.actuator", &chain), None);
    }
}
