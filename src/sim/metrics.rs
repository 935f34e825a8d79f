//! The per-fault figures of `summary.json` (DESIGN.md section 6), computed by one
//! function for every path (in-process simulation, node suite, bag replay).
//!
//! For a fault active on `[t_on, t_off)` with window length `W` and injected value `v`,
//! over the estimate samples of its channel (the steps at which that channel is
//! estimated):
//! * `estimated_amplitude`: mean estimate over the last quarter of the window;
//! * `rise_amplitude`: that minus the mean over the 10 s before onset;
//! * `fall_amplitude`: that minus the mean over `[t_off + W/4, t_off + W/2)`;
//!   `after_fault_mean` is that mean itself (how far the estimate stays from zero
//!   after the fault: a lingering offset is a false alarm waiting to happen);
//! * `fault_free_mean`, `fault_free_std`: over all samples at least 10 s away from every
//!   fault window (and after the warm-up);
//! * `detection_delay_s`: first time after onset the estimate crosses `v / 2`;
//! * `settling_time_s`: time after onset from which the estimate stays within 5 % of `v`
//!   until the window ends (`None` if it never does);
//! * `mean_abs_error`, `max_abs_error`: mean and largest |estimate - truth| over the
//!   samples inside the window, against the fault's true value at each sample (a drift's
//!   ramp, an intermittent fault's gaps).

use serde::Serialize;

/// The estimate series of one channel.
#[derive(Debug, Clone, Copy)]
pub struct Series<'a> {
    /// Sample times (s), increasing.
    pub t: &'a [f64],
    /// Estimates (physical units).
    pub value: &'a [f64],
    /// The fault's true value at each sample.
    pub truth: &'a [f64],
}

/// A fault window in seconds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Onset (s).
    pub on: f64,
    /// End (s, exclusive).
    pub off: f64,
    /// Injected value.
    pub value: f64,
}

/// Figures for one fault (DESIGN.md section 6 keys).
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(missing_docs)]
pub struct FaultFigures {
    pub channel: String,
    pub injected: f64,
    pub estimated_amplitude: Option<f64>,
    pub rise_amplitude: Option<f64>,
    pub fall_amplitude: Option<f64>,
    pub after_fault_mean: Option<f64>,
    pub fault_free_mean: Option<f64>,
    pub fault_free_std: Option<f64>,
    pub detection_delay_s: Option<f64>,
    pub settling_time_s: Option<f64>,
    pub mean_abs_error: Option<f64>,
    pub max_abs_error: Option<f64>,
}

/// Distance from a fault window beyond which a sample counts as fault-free (s).
pub const FAULT_FREE_MARGIN: f64 = 10.0;

fn mean_over(s: &Series, lo: f64, hi: f64) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for (t, v) in s.t.iter().zip(s.value) {
        if *t >= lo && *t < hi {
            sum += v;
            n += 1;
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// The figures of fault `w` on `channel`; `all` are every fault window of the run
/// (for the fault-free statistics), `warmup` the seconds excluded at the start.
pub fn fault_figures(channel: &str, s: Option<Series>, w: Window, all: &[Window], warmup: f64) -> FaultFigures {
    let mut out = FaultFigures {
        channel: channel.to_string(),
        injected: w.value,
        estimated_amplitude: None,
        rise_amplitude: None,
        fall_amplitude: None,
        after_fault_mean: None,
        fault_free_mean: None,
        fault_free_std: None,
        detection_delay_s: None,
        settling_time_s: None,
        mean_abs_error: None,
        max_abs_error: None,
    };
    let Some(s) = s else { return out };
    let quarter = (w.off - w.on) / 4.0;
    let amp = mean_over(&s, w.off - quarter, w.off);
    let before = mean_over(&s, w.on - FAULT_FREE_MARGIN, w.on);
    let after = mean_over(&s, w.off + quarter, w.off + 2.0 * quarter);
    out.estimated_amplitude = amp;
    out.rise_amplitude = amp.zip(before).map(|(a, b)| a - b);
    out.fall_amplitude = amp.zip(after).map(|(a, b)| a - b);
    out.after_fault_mean = after;
    let free: Vec<f64> =
        s.t.iter()
            .zip(s.value)
            .filter(|(t, _)| {
                **t >= warmup && all.iter().all(|f| **t < f.on - FAULT_FREE_MARGIN || **t >= f.off + FAULT_FREE_MARGIN)
            })
            .map(|(_, v)| *v)
            .collect();
    if !free.is_empty() {
        let m = free.iter().sum::<f64>() / free.len() as f64;
        let var = free.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / free.len() as f64;
        out.fault_free_mean = Some(m);
        out.fault_free_std = Some(var.sqrt());
    }
    let in_window = |t: &&f64| **t >= w.on && **t < w.off;
    let inside: Vec<(f64, f64)> =
        s.t.iter().zip(s.value).filter(|(t, _)| in_window(t)).map(|(t, v)| (*t, *v)).collect();
    let errors: Vec<f64> = (s.t.iter().zip(s.value).zip(s.truth))
        .filter(|((t, _), _)| in_window(t))
        .map(|((_, v), truth)| (v - truth).abs())
        .collect();
    out.mean_abs_error = (!errors.is_empty()).then(|| errors.iter().sum::<f64>() / errors.len() as f64);
    out.max_abs_error = errors.iter().copied().reduce(f64::max);
    if w.value != 0.0 {
        out.detection_delay_s = inside.iter().find(|(_, v)| v / w.value >= 0.5).map(|(t, _)| t - w.on);
        let within = |v: f64| (v - w.value).abs() <= 0.05 * w.value.abs();
        out.settling_time_s = match inside.iter().rposition(|(_, v)| !within(*v)) {
            None => inside.first().map(|(t, _)| t - w.on),
            Some(last_bad) => inside.get(last_bad + 1).map(|(t, _)| t - w.on),
        };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order rise to the fault value with time constant 2 s, on a 0.1 s grid.
    #[test]
    fn figures_of_a_first_order_rise() {
        let t: Vec<f64> = (0..4000).map(|i| i as f64 * 0.1).collect();
        let w = Window { on: 100.0, off: 200.0, value: 0.07 };
        let value: Vec<f64> = t
            .iter()
            .map(|&t| {
                if t < w.on {
                    0.001
                } else if t < w.off {
                    0.001 + (0.07 - 0.001) * (1.0 - (-(t - w.on) / 2.0).exp())
                } else {
                    0.001
                }
            })
            .collect();
        let truth: Vec<f64> = t.iter().map(|&t| if t >= w.on && t < w.off { w.value } else { 0.0 }).collect();
        let f = fault_figures("tank1.sensor", Some(Series { t: &t, value: &value, truth: &truth }), w, &[w], 0.0);
        assert!((f.estimated_amplitude.unwrap() - 0.07).abs() < 1e-9);
        assert!((f.rise_amplitude.unwrap() - 0.069).abs() < 1e-9);
        assert!((f.fall_amplitude.unwrap() - 0.069).abs() < 1e-9);
        assert!((f.fault_free_mean.unwrap() - 0.001).abs() < 1e-12);
        assert!(f.fault_free_std.unwrap() < 1e-12);
        // 0.001 + 0.069 (1 - e^{-t/2}) >= 0.035 from t = 2 ln(0.069/0.035) = 1.357 s.
        assert!((f.detection_delay_s.unwrap() - 1.4).abs() < 1e-9);
        // Within 5 %: |v - 0.07| = 0.069 e^{-t/2} <= 0.0035 from t = 2 ln(0.069/0.0035) = 5.96 s.
        let settle = f.settling_time_s.unwrap();
        assert!((settle - 6.0).abs() < 1e-9, "{settle}");
        // The error inside the window is 0.069 e^{-t/2}: largest at onset, its mean over
        // the 1000 samples (0.1 s apart) is 0.069 (1 - e^{-50}) / (1000 (1 - e^{-0.05})).
        assert!((f.max_abs_error.unwrap() - 0.069).abs() < 1e-12);
        let mean = 0.069 / (1000.0 * (1.0 - (-0.05f64).exp()));
        assert!((f.mean_abs_error.unwrap() - mean).abs() < 1e-12, "{:?}", f.mean_abs_error);
    }

    #[test]
    fn missing_estimate_gives_nulls() {
        let w = Window { on: 1.0, off: 2.0, value: 1.0 };
        let f = fault_figures("x", None, w, &[w], 0.0);
        assert!(f.estimated_amplitude.is_none() && f.settling_time_s.is_none());
    }
}
