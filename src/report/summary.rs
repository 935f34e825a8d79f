//! `summary.json` and `trace.csv` of a closed-loop run (DESIGN.md section 6).

use crate::estimate::krein::{Horizon, Violation};
use crate::plant::three_tank::LinearisationPoint;
use crate::sim::metrics::{fault_figures, FaultFigures, Series, Window};
use crate::sim::network::NetworkStats;
use crate::sim::run::Trace;
use crate::sim::scenario::{EstimatorKind, Scenario};
use crate::sim::tank::PlantKind;
use serde::Serialize;
use std::io::Write;

/// The document.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct Summary {
    pub scenario: String,
    pub estimator: EstimatorKind,
    pub gamma: f64,
    pub conditions_ok: bool,
    pub faults: Vec<FaultFigures>,
    pub horizon: &'static str,
    pub linearised_at: &'static str,
    pub plant_model: &'static str,
    pub periods: u64,
    pub steps_violating: u64,
    pub first_violation: Option<Violation>,
    pub max_gamma_used: f64,
    pub network: NetworkStats,
    pub fault_weight: Option<f64>,
    pub fault_leak: Option<f64>,
    pub process_weight: f64,
    pub measurement_weight: f64,
}

/// The estimate series of channel `c`: the steps at which it was estimated.
fn series(trace: &Trace, c: usize) -> (Vec<f64>, Vec<f64>) {
    trace
        .t
        .iter()
        .zip(trace.f_hat.iter().zip(&trace.fresh))
        .filter(|(_, (_, fresh))| fresh[c])
        .map(|(t, (f, _))| (*t, f[c]))
        .unzip()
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
    let faults = s
        .faults
        .iter()
        .map(|f| {
            let c = trace.channels.iter().position(|name| *name == f.channel);
            let data = c.map(|c| series(trace, c));
            let s_ref = data.as_ref().map(|(t, v)| Series { t, value: v });
            fault_figures(&f.channel, s_ref, window(f), &all, s.warmup)
        })
        .collect();
    let augmented = s.estimator.kind == EstimatorKind::KreinAugmented;
    Summary {
        scenario: s.name.clone(),
        estimator: s.estimator.kind,
        gamma: s.estimator.gamma,
        conditions_ok: trace.violations == 0,
        faults,
        horizon: match s.estimator.horizon {
            Horizon::Continuous => "continuous",
            Horizon::ResetPerPeriod => "reset_per_period",
        },
        linearised_at: match s.params.linearise_at {
            LinearisationPoint::OperatingPoint => "operating_point",
            LinearisationPoint::Equilibrium => "equilibrium",
        },
        plant_model: match s.plant_kind {
            PlantKind::Nonlinear => "nonlinear",
            PlantKind::Linear => "linear",
        },
        periods: s.periods,
        steps_violating: trace.violations,
        first_violation: trace.first_violation,
        max_gamma_used: trace.max_gamma_used,
        network: trace.network,
        fault_weight: augmented.then_some(s.estimator.fault.weight),
        fault_leak: augmented.then_some(s.estimator.fault.leak),
        process_weight: s.estimator.process_weight,
        measurement_weight: s.estimator.measurement_weight,
    }
}

/// Writes `trace.csv`: one row per estimator step with time, levels, flows, and per
/// fault channel the injected value and the estimate (physical units).
///
/// # Errors
/// I/O errors of the writer.
pub fn write_trace(trace: &Trace, out: impl Write) -> std::io::Result<()> {
    let mut w = std::io::BufWriter::new(out);
    write!(w, "t,k,j,x1,x2,x3,u1,u2")?;
    for c in &trace.channels {
        write!(w, ",f_{c},fhat_{c}")?;
    }
    writeln!(w)?;
    for i in 0..trace.t.len() {
        let x = trace.levels[i];
        let u = trace.flows[i];
        write!(w, "{},{},{},{},{},{},{},{}", trace.t[i], trace.k[i], trace.j[i], x[0], x[1], x[2], u[0], u[1])?;
        for c in 0..trace.channels.len() {
            write!(w, ",{},{}", trace.f_true[i][c], trace.f_hat[i][c])?;
        }
        writeln!(w)?;
    }
    w.flush()
}
