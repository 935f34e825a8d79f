//! The gains printed in Section 6.3.

use super::Residuals;

/// Section 6.3: which printed design.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ThesisCase {
    /// Section 6.3.1, (6.8): sensor faults, non-shared residuals, `γ = 3.18`.
    SensorNonShared,
    /// Section 6.3.2, (6.10): sensor faults, shared residuals, `γ = 3.18`.
    SensorShared,
    /// Section 6.3.3, (6.13): actuator faults, non-shared residuals, `γ = 3.31`.
    ActuatorNonShared,
    /// Section 6.3.4, (6.14): actuator faults, shared residuals, `γ = 3.5`.
    ActuatorShared,
}

impl ThesisCase {
    /// The `γ` the thesis claims.
    pub fn claimed_gamma(self) -> f64 {
        match self {
            ThesisCase::SensorNonShared | ThesisCase::SensorShared => 3.18,
            ThesisCase::ActuatorNonShared => 3.31,
            ThesisCase::ActuatorShared => 3.5,
        }
    }

    /// The residual structure.
    pub fn residuals(self) -> Residuals {
        match self {
            ThesisCase::SensorNonShared | ThesisCase::ActuatorNonShared => Residuals::NonShared,
            ThesisCase::SensorShared | ThesisCase::ActuatorShared => Residuals::Shared,
        }
    }

    /// The printed gains as `(j, i, p, value)` entries (0-based; see
    /// [`FaultBufferModel::gains_from_entries`]) for `L` and `V`. The shared actuator
    /// case prints `L_1(0) = 0.1682` where every other case has about 1.17; kept as
    /// printed.
    #[allow(clippy::type_complexity)]
    pub fn printed(self) -> (Vec<(usize, usize, usize, f64)>, Vec<(usize, usize, usize, f64)>) {
        // (j, CS, buffer position of the own newest sample) of the non-shared pattern.
        const OWN: [(usize, usize, usize); 6] = [(0, 0, 3), (1, 1, 3), (2, 0, 4), (3, 0, 5), (3, 1, 4), (3, 2, 2)];
        let own = |values: &[f64]| OWN.iter().zip(values).map(|(&(j, i, p), &v)| (j, i, p, v)).collect::<Vec<_>>();
        match self {
            ThesisCase::SensorNonShared => (
                own(&[0.1505, 0.1400, 0.1378, 0.1496, 0.1400, 0.1145]),
                own(&[0.3400, 0.3441, 0.3444, 0.3394, 0.3441, 0.3544]),
            ),
            ThesisCase::SensorShared => {
                let mut l = own(&[0.1505, 0.1398, 0.1376, 0.1496, 0.1398, 0.1143]);
                l.extend([
                    (0, 0, 5, 0.0002),
                    (1, 1, 4, 0.0003),
                    (3, 2, 0, 0.0001),
                    (3, 2, 3, 0.0002),
                    (3, 2, 1, 0.0002),
                ]);
                let mut v = own(&[0.3400, 0.3441, 0.3445, 0.3394, 0.3441, 0.3545]);
                v.push((2, 0, 3, -0.0001));
                (l, v)
            }
            ThesisCase::ActuatorNonShared => {
                (own(&[1.1710, 1.1984, 1.0672, 1.1767, 1.1984, 0.9992]), own(&[0.3294, 0.2538, 0.1303, 0.3406, 0.2538]))
            }
            ThesisCase::ActuatorShared => {
                let mut l = own(&[0.1682, 1.1778, 1.0669, 1.1736, 1.1778, 0.9992]);
                l.extend([
                    (0, 0, 5, 0.0001),
                    (1, 1, 4, 0.0002),
                    (3, 2, 0, 0.0001),
                    (3, 2, 3, 0.0002),
                    (3, 2, 5, 0.0001),
                    (3, 2, 1, 0.0002),
                    (3, 2, 4, 0.0001),
                ]);
                (l, own(&[0.3250, 0.2232, 0.1267, 0.3354, 0.2232]))
            }
        }
    }
}
