//! `summary.json` and `trace.csv` of a closed-loop run (DESIGN.md section 6).

use crate::estimate::krein::Violation;
use crate::estimate::EstimatorKind;
use crate::plant::three_tank::LinearisationPoint;
use crate::sim::injection::Injection;
use crate::sim::metrics::{FaultFigureStream, FaultFigures, Window};
use crate::sim::network::NetworkStats;
use crate::sim::scenario::{Estimator, Physics, Scenario};
use crate::sim::tank::PlantKind;
use crate::sim::trace::Trace;
use serde::Serialize;
use std::io::Write;

/// The document.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct Summary {
    pub scenario: String,
    /// Whether the run reached its last period (false: stopped, or a node failed).
    pub complete: bool,
    /// An incomplete run: the last period of which the trace has a row (null: none).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub last_period: Option<Option<u64>>,
    /// An incomplete run: why it ended.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// An incomplete node-suite run: the node that failed (the launcher adds it,
    /// [`crate::report::mark_failed`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub failed_node: Option<String>,
    pub estimator: EstimatorKind,
    pub gamma: f64,
    pub conditions_ok: bool,
    /// When an estimate first diverged (non-finite or beyond [`crate::sim::run::DIVERGED`],
    /// s), null if none did; a diverged run is not `conditions_ok`.
    pub diverged_at_s: Option<f64>,
    pub faults: Vec<FaultFigures>,
    pub horizon: Option<&'static str>,
    pub linearised_at: &'static str,
    pub plant_model: &'static str,
    /// Where the true faults of the trace come from: `simulated` (injected by the run),
    /// `stated` (a plant that is not ours, its faults as the user states them) or `none`
    /// (such a plant with no faults stated: the trace's true faults are unknown, NaN).
    pub ground_truth: &'static str,
    pub periods: u64,
    pub steps_violating: u64,
    pub first_violation: Option<Violation>,
    pub max_gamma_used: f64,
    pub network: NetworkStats,
    pub fault_weight: Option<f64>,
    pub fault_leak: Option<f64>,
    pub process_weight: Option<f64>,
    pub measurement_weight: Option<f64>,
    /// The re-linearisation threshold (m) of the MCU or of the CSs.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relinearise: Option<f64>,
    /// How often the MCU re-linearised, or the CSs did in all (`wncs simulate`; the node
    /// suite's `mcu` and `cs{i}` log it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub relinearisations: Option<u64>,
    /// Observer: the design method of its gains, the residual structure, and the exact
    /// check of the error system (5.22) with those gains.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub observer: Option<ObserverFigures>,
    /// Topic-level injections (node suite with a fault injector), scored.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub injections: Vec<InjectionScore>,
    /// Alarms raised on a channel while no fault or injection was active on it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub false_alarms: Option<u64>,
    /// Node suite: what the supervisor saw of the transport (also in `dds.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dds: Option<DdsFigures>,
    /// Node suite: how each estimator node kept up.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub estimators: Vec<EstimatorHealth>,
}

/// How one estimator node kept up over a node-suite run, as the supervisor saw it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EstimatorHealth {
    /// The node (`mcu`, `cs1`, ...).
    pub estimator: String,
    /// It was STALE (no estimate for longer than its lease): in realtime at any time; in
    /// lockstep, where the run waits for every estimate and a STALE spell that ends loses
    /// nothing, at the end of the run.
    pub went_stale: bool,
    /// Periods in which at least one unit had no estimate from it.
    pub periods_missed: u64,
    /// One of its estimates diverged ([`crate::sim::run::diverged`]).
    pub diverged: bool,
}

impl Summary {
    /// Records the estimators' health; an estimator that went STALE or diverged makes the
    /// run not `conditions_ok` (a few late estimates do not: they are counted).
    pub fn set_health(&mut self, health: Vec<EstimatorHealth>) {
        if health.iter().any(|h| h.went_stale || h.diverged) {
            self.conditions_ok = false;
        }
        self.estimators = health;
    }

    /// Marks the run incomplete: it ended after `last_period` (`None`: before any row) for
    /// `reason`.
    pub fn set_incomplete(&mut self, last_period: Option<u64>, reason: String) {
        self.complete = false;
        self.last_period = Some(last_period);
        self.reason = Some(reason);
    }
}

/// What the node suite's supervisor saw of the transport: the estimates it received, the
/// samples its slot watchdog gave up on, and the sensor-to-estimate latency.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DdsFigures {
    /// Clock mode: `lockstep` or `realtime`.
    pub mode: &'static str,
    /// How the nodes' messages travelled: `dds`, or `intra-process` (composed nodes
    /// handing them over in memory, `wncs launch --intra-process`).
    pub transport: &'static str,
    /// The `SCHED_FIFO` priority of every thread of the supervisor's process (the lowest,
    /// `wncs launch --realtime-priority`), null if any was time-shared: a latency is only
    /// comparable with one of the same scheduling.
    pub realtime_priority: Option<i32>,
    /// Estimates received.
    pub estimates: usize,
    /// Estimates that missed their deadline (realtime) at the supervisor.
    pub estimates_missed: u64,
    /// Level samples that missed their deadline at the supervisor.
    pub levels_missed: u64,
    /// Sensor-to-estimate latency (us): p50, p99, max over the estimates with both stamps
    /// (to three significant digits, [`Latencies`]).
    pub latency_us: Option<[f64; 3]>,
    /// Samples behind `latency_us`.
    pub latency_samples: usize,
}

/// Sensor-to-estimate latencies of a run, in bounded memory: a histogram of three
/// significant digits (quantiles within 0.1 %) however long the run.
#[derive(Debug, Clone)]
pub struct Latencies(hdrhistogram::Histogram<u64>);

impl Default for Latencies {
    fn default() -> Self {
        Latencies(hdrhistogram::Histogram::new(3).expect("3 significant digits are within hdrhistogram's 0..=5"))
    }
}

impl Latencies {
    /// Records one latency (ns); the histogram grows to hold it (clamped only beyond what
    /// it can track, `u64::MAX / 2` ns).
    pub fn record(&mut self, ns: u64) {
        let ns = ns.max(1);
        if self.0.record(ns).is_err() {
            self.0.saturating_record(ns);
        }
    }

    /// Samples recorded.
    pub fn len(&self) -> usize {
        self.0.len() as usize
    }

    /// Whether none was recorded.
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// The latency (us) at quantile `q` in `[0, 1]`.
    pub fn quantile_us(&self, q: f64) -> f64 {
        self.0.value_at_quantile(q) as f64 / 1e3
    }
}

impl DdsFigures {
    /// The figures of a run in `mode` over `transport` from its counts and its latencies.
    pub fn new(
        mode: &'static str,
        transport: &'static str,
        estimates: usize,
        estimates_missed: u64,
        levels_missed: u64,
        latency: &Latencies,
    ) -> Self {
        DdsFigures {
            mode,
            transport,
            realtime_priority: None,
            estimates,
            estimates_missed,
            levels_missed,
            latency_us: (!latency.is_empty())
                .then(|| [latency.quantile_us(0.5), latency.quantile_us(0.99), latency.quantile_us(1.0)]),
            latency_samples: latency.len(),
        }
    }

    /// The figures as one log line.
    pub fn line(&self) -> String {
        let lat =
            self.latency_us.map_or("-".into(), |[a, b, c]| format!("p50 {a:.0} us, p99 {b:.0} us, max {c:.0} us"));
        format!(
            "{} estimates, {} missed their deadline ({} level samples); sensor to estimate {lat}{}",
            self.estimates,
            self.estimates_missed,
            self.levels_missed,
            self.realtime_priority.map_or(String::new(), |p| format!(" (SCHED_FIFO {p})"))
        )
    }
}

/// What `summary.json` says of a decentralized observer's gains.
#[derive(Debug, Clone, Serialize)]
pub struct ObserverFigures {
    /// `reformulated`, `literal` or `printed`.
    pub method: &'static str,
    /// `NonShared` or `Shared`.
    pub residuals: String,
    /// Spectral radius of the error monodromy matrix.
    pub spectral_radius: f64,
    /// Exact l2 gain of the period-lifted error system (null: unstable).
    pub l2_gain: Option<f64>,
}

/// An alarm transition as the supervisor published it.
#[derive(Debug, Clone, PartialEq)]
pub struct AlarmRecord {
    /// Time (s of plant time).
    pub t: f64,
    /// Channel.
    pub channel: String,
    /// Raised (true) or cleared.
    pub raised: bool,
}

/// An injection as it acted: from its activation event, until its deactivation event.
#[derive(Debug, Clone, PartialEq)]
pub struct Acted {
    /// The injection (its window as configured).
    pub injection: Injection,
    /// Onset: the first slot it acted on (s of plant time).
    pub on: f64,
    /// End: the first slot it no longer acted on (s), if it ended.
    pub off: Option<f64>,
}

/// How the estimators did on one injection.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[allow(missing_docs)]
pub struct InjectionScore {
    pub name: String,
    pub topic: String,
    pub kind: &'static str,
    pub magnitude: f64,
    pub activated_s: f64,
    pub deactivated_s: Option<f64>,
    /// The DESIGN.md section 6 figures, for additive injections (bias, drift) on an
    /// estimated channel.
    #[serde(flatten)]
    pub figures: Option<FaultFigures>,
    /// First alarm on the channel after onset, minus onset (s).
    pub alarm_delay_s: Option<f64>,
}

/// Scores `acted` against the estimates of `trace` and the supervisor's `alarms`; also
/// counts the false alarms (raised on a channel while nothing acted on it). `t_end` is
/// the end of the run (s), for injections that did not end.
pub fn score_injections(
    s: &Scenario,
    trace: &Trace,
    acted: &[Acted],
    alarms: &[AlarmRecord],
    t_end: f64,
) -> (Vec<InjectionScore>, u64) {
    let tp = trace.t_period;
    let mut windows: Vec<(String, Window)> = s
        .faults
        .iter()
        .map(|f| (f.channel.clone(), Window { on: f.start as f64 * tp, off: (f.end + 1) as f64 * tp, value: f.value }))
        .collect();
    let window = |a: &Acted| Window { on: a.on, off: a.off.unwrap_or(t_end), value: a.injection.magnitude };
    windows.extend(acted.iter().map(|a| (a.injection.channel.clone(), window(a))));
    let all: Vec<Window> = windows.iter().map(|(_, w)| *w).collect();
    // The figures (errors included) of additive injections on an estimated channel.
    let wanted: Vec<(Option<usize>, &str, Window)> = acted
        .iter()
        .map(|a| {
            let c = trace.channels.iter().position(|n| *n == a.injection.channel);
            (c.filter(|_| a.injection.kind.is_additive()), a.injection.channel.as_str(), window(a))
        })
        .collect();
    let figures = stream_figures(trace, &wanted, &all, s.warmup);
    let scores = acted
        .iter()
        .zip(&wanted)
        .zip(figures)
        .map(|((a, (c, _, _)), figures)| InjectionScore {
            name: a.injection.name.clone(),
            topic: a.injection.topic.clone(),
            kind: a.injection.kind.name(),
            magnitude: a.injection.magnitude,
            activated_s: a.on,
            deactivated_s: a.off,
            figures: c.map(|_| figures),
            alarm_delay_s: alarms
                .iter()
                .find(|al| al.raised && al.channel == a.injection.channel && al.t >= a.on)
                .map(|al| al.t - a.on),
        })
        .collect();
    let false_alarms = alarms
        .iter()
        .filter(|al| al.raised && !windows.iter().any(|(c, w)| *c == al.channel && al.t >= w.on && al.t < w.off))
        .count() as u64;
    (scores, false_alarms)
}

/// The figures of each `(channel index, channel name, window)` over the trace's estimates
/// of that channel (the steps at which it was estimated), in two streaming passes over
/// the rows ([`FaultFigureStream`]); a channel the trace does not estimate (`None`) has
/// every figure null.
fn stream_figures(
    trace: &Trace,
    wanted: &[(Option<usize>, &str, Window)],
    all: &[Window],
    warmup: f64,
) -> Vec<FaultFigures> {
    let mut streams: Vec<FaultFigureStream> =
        wanted.iter().map(|(_, name, w)| FaultFigureStream::new(name, *w, all, warmup)).collect();
    if wanted.iter().any(|(c, _, _)| c.is_some()) {
        for row in trace.rows() {
            for (f, c) in streams.iter_mut().zip(wanted).filter_map(|(f, (c, _, _))| Some((f, (*c)?))) {
                if row.fresh[c] {
                    f.push(row.t, row.f_hat[c], row.f_true[c]);
                }
            }
        }
        for row in trace.rows() {
            for (f, c) in streams.iter_mut().zip(wanted).filter_map(|(f, (c, _, _))| Some((f, (*c)?))) {
                if row.fresh[c] {
                    f.push_again(row.t, row.f_hat[c]);
                }
            }
        }
    }
    streams.into_iter().map(FaultFigureStream::finish).collect()
}

impl Summary {
    /// The table a person reads after a run: one row per fault.
    pub fn table(&self) -> String {
        let opt = |v: Option<f64>, digits: usize| v.map_or("-".to_string(), |v| format!("{v:.digits$}"));
        let mut t = format!(
            "  {:<16}{:>10}{:>12}{:>12}{:>12}{:>12}{:>12}\n",
            "fault", "injected", "estimated", "delay/s", "free mean", "free std", "settle/s"
        );
        for f in &self.faults {
            t += &format!(
                "  {:<16}{:>10.4}{:>12}{:>12}{:>12}{:>12}{:>12}\n",
                f.channel,
                f.injected,
                opt(f.estimated_amplitude, 5),
                opt(f.detection_delay_s, 2),
                opt(f.fault_free_mean, 5),
                opt(f.fault_free_std, 5),
                opt(f.settling_time_s, 1),
            );
        }
        t
    }
}

/// Summarises a run.
pub fn summarise(s: &Scenario, trace: &Trace) -> Summary {
    let tp = trace.t_period;
    let window = |f: &crate::sim::faults::Fault| Window {
        on: f.start as f64 * tp,
        off: (f.end + 1) as f64 * tp,
        value: f.value,
    };
    let all: Vec<Window> = s.faults.iter().map(window).collect();
    let wanted: Vec<(Option<usize>, &str, Window)> = s
        .faults
        .iter()
        .map(|f| (trace.channels.iter().position(|name| *name == f.channel), f.channel.as_str(), window(f)))
        .collect();
    let faults = stream_figures(trace, &wanted, &all, s.warmup);
    let (krein, observer) = match &s.estimator {
        Estimator::Krein(e) => (Some(e), None),
        Estimator::Observer(o) => (None, Some(o)),
    };
    let augmented = krein.filter(|e| e.kind == EstimatorKind::KreinAugmented);
    let verification = observer.map(|o| o.gains.verification);
    Summary {
        scenario: s.name.clone(),
        complete: true,
        last_period: None,
        reason: None,
        failed_node: None,
        estimator: s.estimator_kind(),
        gamma: s.gamma(),
        conditions_ok: trace.diverged_at.is_none()
            && match verification {
                None => trace.violations == 0,
                Some(v) => v.spectral_radius < 1.0 && (s.gamma().is_nan() || v.l2_gain <= s.gamma()),
            },
        diverged_at_s: trace.diverged_at,
        faults,
        horizon: krein.map(|e| e.horizon.name()),
        // A tank chain is linearised at its operating point; a `coupled_lti` plant is its
        // own model.
        linearised_at: match &s.physics {
            Physics::Tanks { three_tank, .. } => {
                match three_tank.as_ref().map_or(LinearisationPoint::OperatingPoint, |p| p.linearise_at) {
                    LinearisationPoint::OperatingPoint => "operating_point",
                    LinearisationPoint::Equilibrium => "equilibrium",
                }
            }
            Physics::Lti => "none",
        },
        plant_model: match &s.physics {
            Physics::Tanks { kind: PlantKind::Nonlinear, .. } => "nonlinear",
            Physics::Tanks { kind: PlantKind::Linear, .. } => "linear",
            Physics::Lti => "coupled_lti",
        },
        ground_truth: "simulated",
        periods: s.periods,
        steps_violating: trace.violations,
        first_violation: trace.first_violation,
        max_gamma_used: trace.max_gamma_used,
        network: trace.network,
        fault_weight: augmented.map(|e| e.fault.weight),
        fault_leak: augmented.map(|e| e.fault.leak),
        process_weight: krein.map(|e| e.process_weight),
        measurement_weight: krein.map(|e| e.measurement_weight),
        relinearise: krein.and_then(|e| e.relinearise).or(observer.and_then(|o| o.relinearise)),
        relinearisations: trace.relinearisations,
        observer: observer.map(|o| ObserverFigures {
            method: o.method,
            residuals: format!("{:?}", o.design.model.residuals),
            spectral_radius: o.gains.verification.spectral_radius,
            l2_gain: o.gains.verification.l2_gain.is_finite().then_some(o.gains.verification.l2_gain),
        }),
        injections: Vec::new(),
        false_alarms: None,
        dds: None,
        estimators: Vec::new(),
    }
}

/// Writes `trace.csv`: one row per estimator step with time, the levels `x1..xN`, the
/// pump flows `u1..uP` (as many as the first step has), and per fault channel the
/// injected value and the estimate (physical units).
///
/// # Errors
/// I/O errors of the writer, and the spill file's ([`Trace::check`]).
pub fn write_trace(trace: &Trace, out: impl Write) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(out);
    write!(w, "t,k,j")?;
    let first = trace.rows().next();
    let widths = first.as_ref().map_or((0, 0), |r| (r.levels.len(), r.flows.len()));
    for (prefix, n) in [("x", widths.0), ("u", widths.1)] {
        for i in 1..=n {
            write!(w, ",{prefix}{i}")?;
        }
    }
    for c in &trace.channels {
        write!(w, ",f_{c},fhat_{c}")?;
    }
    writeln!(w)?;
    for row in trace.rows() {
        write!(w, "{},{},{}", row.t, row.k, row.j)?;
        for v in row.levels.iter().chain(&row.flows) {
            write!(w, ",{v}")?;
        }
        for (truth, estimate) in row.f_true.iter().zip(&row.f_hat) {
            write!(w, ",{truth},{estimate}")?;
        }
        writeln!(w)?;
    }
    w.flush()?;
    trace.check()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::load_scenario;
    use crate::sim::trace::TraceRow;

    fn demo() -> Scenario {
        let file = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("params/scenarios/demo.yaml");
        load_scenario(&file, Default::default()).unwrap()
    }

    fn row(t: f64, f_hat: f64, fresh: bool) -> TraceRow {
        TraceRow {
            t,
            k: 0,
            j: 0,
            levels: vec![0.3; 3],
            flows: vec![1e-5; 2],
            f_true: vec![0.0; 3],
            f_hat: vec![f_hat, 0.0, 0.0],
            fresh: vec![fresh, true, true],
        }
    }

    /// A fresh estimate that is not finite, or beyond `DIVERGED`, marks the run diverged
    /// from that step on and not `conditions_ok`; a stale (held) one does not.
    #[test]
    fn a_diverged_estimate_fails_the_conditions() {
        let s = demo();
        for bad in [f64::NAN, f64::INFINITY, -2e3] {
            let mut trace = Trace::of(&s);
            trace.push(row(0.0, 0.01, true));
            trace.push(row(0.5, bad, false));
            assert_eq!(trace.diverged_at, None);
            trace.push(row(1.0, bad, true));
            trace.push(row(1.5, 0.0, true));
            let summary = summarise(&s, &trace);
            assert_eq!(summary.diverged_at_s, Some(1.0), "{bad}");
            assert!(!summary.conditions_ok, "{bad}");
        }
        let mut trace = Trace::of(&s);
        trace.push(row(0.0, 999.0, true));
        assert!(summarise(&s, &trace).conditions_ok);
    }

    /// The latency figures come from a bounded histogram: quantiles within 0.1 % of the
    /// exact order statistics, the count exact.
    #[test]
    fn latency_quantiles_within_a_thousandth() {
        let mut l = Latencies::default();
        for us in 1..=100_000u64 {
            l.record(us * 1000);
        }
        let d = DdsFigures::new("realtime", "dds", 5, 0, 0, &l);
        let [p50, p99, max] = d.latency_us.unwrap();
        for (got, exact) in [(p50, 50_000.0), (p99, 99_000.0), (max, 100_000.0)] {
            assert!((got - exact).abs() <= 1e-3 * exact, "{got} vs {exact}");
        }
        assert_eq!(d.latency_samples, 100_000);
        assert_eq!(DdsFigures::new("realtime", "dds", 0, 0, 0, &Latencies::default()).latency_us, None);
    }

    /// STALE or diverged estimators make a run not `conditions_ok`; late estimates are
    /// counted only. An incomplete run says where and why it ended.
    #[test]
    fn estimator_health_and_incomplete_runs() {
        let s = demo();
        let mut trace = Trace::of(&s);
        trace.push(row(0.0, 0.0, true));
        let health = |went_stale, periods_missed, diverged| EstimatorHealth {
            estimator: "mcu".into(),
            went_stale,
            periods_missed,
            diverged,
        };
        let mut summary = summarise(&s, &trace);
        summary.set_health(vec![health(false, 9, false)]);
        assert!(summary.conditions_ok);
        summary.set_health(vec![health(true, 0, false)]);
        assert!(!summary.conditions_ok);
        let mut summary = summarise(&s, &trace);
        summary.set_health(vec![health(false, 0, true)]);
        assert!(!summary.conditions_ok);
        assert!(summary.complete);
        summary.set_incomplete(Some(41), "stopped".into());
        let json = serde_json::to_value(&summary).unwrap();
        assert_eq!(json["complete"], false);
        assert_eq!(json["last_period"], 41);
        assert_eq!(json["reason"], "stopped");
        assert_eq!(json["estimators"][0]["diverged"], true);
    }
}
