//! The per-fault figures of `summary.json` (DESIGN.md section 6), computed by one
//! accumulator ([`FaultFigureStream`]) for every path (in-process simulation, node suite,
//! bag replay).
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

/// A running mean over the samples of a time interval `[lo, hi)`.
#[derive(Debug, Clone, Copy)]
struct MeanOver {
    lo: f64,
    hi: f64,
    sum: f64,
    n: usize,
}

impl MeanOver {
    fn new(lo: f64, hi: f64) -> Self {
        MeanOver { lo, hi, sum: 0.0, n: 0 }
    }

    fn push(&mut self, t: f64, v: f64) {
        if t >= self.lo && t < self.hi {
            self.sum += v;
            self.n += 1;
        }
    }

    fn mean(&self) -> Option<f64> {
        (self.n > 0).then(|| self.sum / self.n as f64)
    }
}

/// The figures of one fault window computed from its channel's estimate samples as they
/// come, in time order: [`FaultFigureStream::push`] every sample, then, for the
/// fault-free spread about its mean, [`FaultFigureStream::push_again`] every sample a
/// second time, then [`FaultFigureStream::finish`]. Two passes, so that a trace of any
/// length needs no memory of its samples, and every sum is added in the order of the
/// samples.
#[derive(Debug, Clone)]
pub struct FaultFigureStream {
    channel: String,
    w: Window,
    /// Every fault window of the run: a sample is fault-free after `warmup` and a margin
    /// away from each.
    free: Vec<Window>,
    warmup: f64,
    amp: MeanOver,
    before: MeanOver,
    after: MeanOver,
    free_sum: f64,
    free_n: usize,
    free_sq: f64,
    err_sum: f64,
    err_n: usize,
    err_max: Option<f64>,
    detection: Option<f64>,
    /// Settling: the first in-window sample after the last one outside 5 % of the value
    /// (`None` until then or if the last sample was outside); whether the next in-window
    /// sample follows one outside.
    settle: Option<f64>,
    after_bad: bool,
}

impl FaultFigureStream {
    /// The figures of fault `w` on `channel`; `all` are every fault window of the run
    /// (for the fault-free statistics), `warmup` the seconds excluded at the start.
    pub fn new(channel: &str, w: Window, all: &[Window], warmup: f64) -> Self {
        let quarter = (w.off - w.on) / 4.0;
        FaultFigureStream {
            channel: channel.to_string(),
            w,
            free: all.to_vec(),
            warmup,
            amp: MeanOver::new(w.off - quarter, w.off),
            before: MeanOver::new(w.on - FAULT_FREE_MARGIN, w.on),
            after: MeanOver::new(w.off + quarter, w.off + 2.0 * quarter),
            free_sum: -0.0,
            free_n: 0,
            free_sq: -0.0,
            err_sum: -0.0,
            err_n: 0,
            err_max: None,
            detection: None,
            settle: None,
            after_bad: true,
        }
    }

    fn is_free(&self, t: f64) -> bool {
        t >= self.warmup && self.free.iter().all(|f| t < f.on - FAULT_FREE_MARGIN || t >= f.off + FAULT_FREE_MARGIN)
    }

    /// First pass: the sample at `t` with estimate `value` and the fault's true value
    /// `truth` there.
    pub fn push(&mut self, t: f64, value: f64, truth: f64) {
        self.amp.push(t, value);
        self.before.push(t, value);
        self.after.push(t, value);
        if self.is_free(t) {
            self.free_sum += value;
            self.free_n += 1;
        }
        let w = self.w;
        if t >= w.on && t < w.off {
            let e = (value - truth).abs();
            self.err_sum += e;
            self.err_n += 1;
            self.err_max = Some(self.err_max.map_or(e, |m| m.max(e)));
            if w.value != 0.0 {
                if self.detection.is_none() && value / w.value >= 0.5 {
                    self.detection = Some(t - w.on);
                }
                if (value - w.value).abs() <= 0.05 * w.value.abs() {
                    if self.after_bad {
                        self.settle = Some(t - w.on);
                        self.after_bad = false;
                    }
                } else {
                    self.settle = None;
                    self.after_bad = true;
                }
            }
        }
    }

    /// Second pass: the sample at `t` again, for the fault-free spread.
    pub fn push_again(&mut self, t: f64, value: f64) {
        if let (true, Some(m)) = (self.is_free(t), self.free_mean()) {
            self.free_sq += (value - m) * (value - m);
        }
    }

    fn free_mean(&self) -> Option<f64> {
        (self.free_n > 0).then(|| self.free_sum / self.free_n as f64)
    }

    /// The figures (DESIGN.md section 6 keys) of the samples given.
    pub fn finish(self) -> FaultFigures {
        let amp = self.amp.mean();
        let (before, after) = (self.before.mean(), self.after.mean());
        let free_mean = self.free_mean();
        FaultFigures {
            channel: self.channel,
            injected: self.w.value,
            estimated_amplitude: amp,
            rise_amplitude: amp.zip(before).map(|(a, b)| a - b),
            fall_amplitude: amp.zip(after).map(|(a, b)| a - b),
            after_fault_mean: after,
            fault_free_mean: free_mean,
            fault_free_std: free_mean.map(|_| (self.free_sq / self.free_n as f64).sqrt()),
            detection_delay_s: self.detection,
            settling_time_s: self.settle,
            mean_abs_error: (self.err_n > 0).then(|| self.err_sum / self.err_n as f64),
            max_abs_error: self.err_max,
        }
    }
}

/// The figures of fault `w` on `channel` from its estimate series `s` (`None`: the
/// channel is not estimated, every figure null); `all` are every fault window of the run
/// (for the fault-free statistics), `warmup` the seconds excluded at the start.
pub fn fault_figures(channel: &str, s: Option<Series>, w: Window, all: &[Window], warmup: f64) -> FaultFigures {
    let mut f = FaultFigureStream::new(channel, w, all, warmup);
    let Some(s) = s else { return f.finish() };
    for ((t, v), truth) in s.t.iter().zip(s.value).zip(s.truth) {
        f.push(*t, *v, *truth);
    }
    for (t, v) in s.t.iter().zip(s.value) {
        f.push_again(*t, *v);
    }
    f.finish()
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
