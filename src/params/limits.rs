//! The accepted range of every number in the input files (plants, schedules' users,
//! scenarios, designs, launch and fault files) and on the command line.
//!
//! A number is checked for what it means, not only for its type: finite, and inside the
//! physical or numerical range of its kind. Every loader checks its numbers against one of
//! the ranges here, so a bad value gets one kind of error everywhere: the file, the field,
//! the range and the value (`scenario.noise.process_std: must be within [0, 1] m/sqrt(s);
//! got inf`).

use super::InputError;
use std::fmt;
use std::path::Path;

/// An interval of accepted values with its unit. The ends are included unless the range
/// says otherwise; NaN and the infinities are never accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower end.
    pub min: f64,
    /// Upper end.
    pub max: f64,
    /// `min` itself is refused.
    pub min_open: bool,
    /// `max` itself is refused.
    pub max_open: bool,
    /// Unit for the message (empty: dimensionless).
    pub unit: &'static str,
}

impl Range {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64, unit: &'static str) -> Range {
        Range { min, max, min_open: false, max_open: false, unit }
    }

    /// `(min, max]`: for quantities that must be positive.
    pub const fn above(min: f64, max: f64, unit: &'static str) -> Range {
        Range { min, max, min_open: true, max_open: false, unit }
    }

    /// `[min, max)`.
    pub const fn below(min: f64, max: f64, unit: &'static str) -> Range {
        Range { min, max, min_open: false, max_open: true, unit }
    }

    /// Whether `v` is finite and inside the range.
    pub fn contains(&self, v: f64) -> bool {
        let low = if self.min_open { v > self.min } else { v >= self.min };
        let high = if self.max_open { v < self.max } else { v <= self.max };
        v.is_finite() && low && high
    }

    /// `v` if [`Range::contains`] it.
    ///
    /// # Errors
    /// An [`InputError`] naming `file` and `field`, the range and the value.
    pub fn check(&self, file: &Path, field: &str, v: f64) -> Result<f64, InputError> {
        self.accept(v).map_err(|message| InputError::new(file, field, message))
    }

    /// `v` if [`Range::contains`] it, else what is wrong with it (the range and the
    /// value), for a caller that names the field itself.
    ///
    /// # Errors
    /// The message.
    pub fn accept(&self, v: f64) -> Result<f64, String> {
        if self.contains(v) {
            Ok(v)
        } else {
            Err(format!("must be within {self}; got {}", Number(v)))
        }
    }

    /// Checks every entry of `values`, naming the first bad one `field[k]`.
    ///
    /// # Errors
    /// As [`Range::check`].
    pub fn check_all(&self, file: &Path, field: &str, values: &[f64]) -> Result<(), InputError> {
        for (k, v) in values.iter().enumerate() {
            self.check(file, &format!("{field}[{k}]"), *v)?;
        }
        Ok(())
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let open = if self.min_open { '(' } else { '[' };
        let close = if self.max_open { ')' } else { ']' };
        write!(f, "{open}{}, {}{close}", Number(self.min), Number(self.max))?;
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// A number as a person reads it: plain where that is short, in exponent form for the very
/// large and the very small (`1e308`, not 309 digits).
struct Number(f64);

impl fmt::Display for Number {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

/// A tank level: initial levels, operating points, set points.
pub const LEVEL: Range = Range::closed(0.0, 10.0, "m");
/// A tank's cross-section `S`.
pub const CROSS_SECTION: Range = Range::above(0.0, 100.0, "m^2");
/// A pipe's cross-section `s_n`.
pub const PIPE_CROSS_SECTION: Range = Range::above(0.0, 1.0, "m^2");
/// An outflow coefficient of Torricelli's law.
pub const OUTFLOW_COEFFICIENT: Range = Range::above(0.0, 10.0, "");
/// Gravity.
pub const GRAVITY: Range = Range::above(0.0, 100.0, "m/s^2");
/// A pump's largest flow.
pub const PUMP_FLOW: Range = Range::above(0.0, 1.0, "m^3/s");
/// A sampling period `T_cyc` or base cycle.
pub const SAMPLING_PERIOD: Range = Range::above(0.0, 3600.0, "s");
/// A TDMA slot `T_slot` or a transmission time.
pub const SLOT: Range = Range::above(0.0, 1.0, "s");
/// An entry of a plant matrix (`A`, `B`, `C`, `B_d`, `E_f`, `F_f`, couplings) or of an
/// affine term: large enough for any scaling of SI units, small enough that products of
/// a few entries stay finite.
pub const MATRIX_ENTRY: Range = Range::closed(-1e12, 1e12, "");
/// The gain with which a fault enters a model (`faults.sensor.gain`).
pub const FAULT_GAIN: Range = Range::closed(-1e6, 1e6, "");

/// Process noise: the random-walk intensity of a level.
pub const PROCESS_STD: Range = Range::closed(0.0, 1.0, "m/sqrt(s)");
/// Measurement noise std.
pub const MEASUREMENT_STD: Range = Range::closed(0.0, 1.0, "m");
/// A loss probability of every packet.
pub const LOSS_PROBABILITY: Range = Range::below(0.0, 1.0, "");
/// A PI gain (`kp` in m^2/s, `ki` in m^2/s^2 or per update): a pump's flow per metre of
/// level error.
pub const PI_GAIN: Range = Range::closed(0.0, 1.0, "");
/// A gain of a PI loop of a `coupled_lti` plant (input units per output unit; either
/// sign, as the plant's `B` and `C` may have it).
pub const LTI_PI_GAIN: Range = Range::closed(-1e6, 1e6, "");
/// A state, output, set point or input value of a `coupled_lti` plant (its own units).
pub const LTI_VALUE: Range = Range::closed(-1e6, 1e6, "");
/// The value of a fault on a channel of a `coupled_lti` plant (the channel's units).
pub const CHANNEL_FAULT: Range = Range::closed(-10.0, 10.0, "(the channel's units)");
/// The value of a sensor fault (a level bias).
pub const SENSOR_FAULT: Range = Range::closed(-10.0, 10.0, "m");
/// The value of an actuator fault (a flow in m^3/s, or a level rate in m/s).
pub const ACTUATOR_FAULT: Range = Range::closed(-1.0, 1.0, "m^3/s or m/s");
/// The magnitude of a topic-level injection (a bias or drift in the topic's SI unit, a
/// scale factor, a noise std, a probability or a delay in messages, each narrowed further
/// by its kind).
pub const INJECTION_MAGNITUDE: Range = Range::closed(-100.0, 100.0, "");
/// The `γ` of an H-infinity estimator or design: `γ^2` and `1/γ^2` stay well inside
/// floating point.
pub const GAMMA: Range = Range::closed(1e-6, 1e9, "");
/// `Π0 = pi0 I`, the initial error covariance.
pub const PI0: Range = Range::closed(1e-12, 1e12, "");
/// A weight of the estimator's model (`σ_d`, `σ_v`, `W_f`).
pub const WEIGHT: Range = Range::above(0.0, 1e6, "");
/// The leak `ρ` of the fault model `f+ = ρ f + W_f Δf`.
pub const FAULT_LEAK: Range = Range::above(0.0, 1.0, "");
/// The re-linearisation threshold `δ`.
pub const RELINEARISE: Range = Range::above(0.0, 10.0, "m");
/// A spectral-radius bound of the error monodromy matrix.
pub const SPECTRAL_RADIUS: Range = Range::above(0.0, 1.0, "");
/// The scale of the fault in a design's disturbance.
pub const FAULT_SCALE: Range = Range::closed(1e-9, 1e9, "");
/// The radius `τ` of a pole region `D(α, τ)`.
pub const REGION_TAU: Range = Range::above(0.0, 10.0, "");
/// The centre `α` of a pole region `D(α, τ)`.
pub const REGION_ALPHA: Range = Range::closed(-10.0, 10.0, "");

/// A supervisor's alarm threshold on an estimate.
pub const ALARM_THRESHOLD: Range = Range::above(0.0, 1e6, "");
/// A supervisor's persistence before an alarm rises or clears.
pub const PERSISTENCE: Range = Range::closed(0.0, 3600.0, "s");
/// The clock's wait before the first slot.
pub const START_DELAY: Range = Range::closed(0.0, 3600.0, "s");
/// How long a launcher waits for a suite to be ready.
pub const READY_TIMEOUT: Range = Range::closed(1.0, 3600.0, "s");

/// The most periods a run may last: one year of slots at 1 ms, where slot arithmetic and
/// the trace stay far from overflow.
pub fn max_periods(slots_per_period: usize) -> u64 {
    365 * 86_400_000 / slots_per_period.max(1) as u64
}

/// `periods` if it is within `1..=max_periods(slots_per_period)`.
///
/// # Errors
/// An [`InputError`] naming `file` and `field` with the accepted range.
pub fn check_periods(file: &Path, field: &str, periods: u64, slots_per_period: usize) -> Result<u64, InputError> {
    check_count(file, field, periods, 1..=max_periods(slots_per_period), " (a year of slots)")
}

/// The most tanks of a chain: four times the largest of the scale study, and lifted
/// models that fit in memory.
pub const MAX_TANKS: u64 = 384;
/// The largest rate multiple of a chain's tank (`T_cyc = multiple * base_cycle`).
pub const MAX_MULTIPLE: u64 = 1000;

/// A count `v` if it is within `range`; `note` follows the range in the message.
///
/// # Errors
/// An [`InputError`] naming `file` and `field` with the accepted range.
pub fn check_count(
    file: &Path,
    field: &str,
    v: u64,
    range: std::ops::RangeInclusive<u64>,
    note: &str,
) -> Result<u64, InputError> {
    if range.contains(&v) {
        Ok(v)
    } else {
        let (lo, hi) = range.into_inner();
        Err(InputError::new(file, field, format!("must be within {lo}..={hi}{note}; got {v}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_non_finite_values() {
        let r = Range::above(0.0, 1.0, "m");
        assert!(!r.contains(0.0));
        assert!(r.contains(1.0));
        assert!(!r.contains(f64::NAN));
        assert!(!Range::closed(f64::MIN, f64::MAX, "").contains(f64::INFINITY));
        assert!(!Range::below(0.0, 1.0, "").contains(1.0));
    }

    #[test]
    fn the_message_names_field_range_and_value() {
        let e = PROCESS_STD.check(Path::new("s.yaml"), "scenario.noise.process_std", f64::INFINITY).unwrap_err();
        assert_eq!(e.to_string(), "s.yaml: scenario.noise.process_std: must be within [0, 1] m/sqrt(s); got inf");
        let e = check_periods(Path::new("s.yaml"), "scenario.periods", 0, 24).unwrap_err();
        assert!(e.message.contains("1..=1314000000"), "{e}");
        let e = GAMMA.check(Path::new("s.yaml"), "design.gamma", 1e-300).unwrap_err();
        assert_eq!(e.message, "must be within [1e-6, 1e9]; got 1e-300");
    }
}
