//! The nodes of the suite, one module each, and [`run`], which runs one of them.

pub mod clock;
pub mod coordinator;
pub mod cs;
pub mod external;
pub mod injector;
pub mod mcu;
pub mod pump;
pub mod subsystem;
pub mod supervisor;
pub mod tank;

use crate::intra::IntraProcess;
use crate::runtime::{NodeCtx, Params, Value};
use crate::suite::{Role, Suite};
use anyhow::Result;
use std::path::Path;
use wncs::sim::scenario::Estimator;

/// The `rows` values of a sensor's measurement `m`, each `None` where it is missing, not
/// valid or not finite (all of them if `m` is).
pub(crate) fn readings(m: Option<&wncs_msgs::msg::Measurement>, rows: usize) -> Vec<Option<f64>> {
    (0..rows)
        .map(|r| {
            let m = m?;
            let v = *m.values.get(r)?;
            (m.valid.get(r).copied().unwrap_or(true) && v.is_finite()).then_some(v)
        })
        .collect()
}

/// The `n` values of the command on `input` in force from `slot` (a period's start; by the
/// end of the slot in realtime): a sub-system's inputs, or an external plant's inputs as
/// the bridge measured them ([`crate::suite::topic::MEASURED_INPUTS`]). `None` if none
/// came, or one not of `n` finite values (said so).
pub(crate) async fn command_values(
    ctx: &NodeCtx<'_>,
    input: &mut crate::runtime::In<wncs_msgs::msg::Command>,
    slot: u64,
    n: usize,
) -> Result<Option<Vec<f64>>> {
    let Some(c) = input.at(slot, ctx.deadline()).await? else { return Ok(None) };
    if c.values.len() == n && c.values.iter().all(|v| v.is_finite()) {
        Ok(Some(c.values))
    } else {
        ctx.warn(&format!("{}: ignoring a command of {} values (expected {n}, finite)", input.topic(), c.values.len()));
        Ok(None)
    }
}

/// The ROS 2 parameters of the node of `role`: its settings, fixed for the run, and the
/// supervisor's thresholds, which may be set while it runs.
pub(crate) fn parameters(suite: &Suite, role: Role, supervisor: &supervisor::SupervisorSettings) -> Params {
    let p = Params::default();
    p.fixed("run_id", Value::Text(suite.run_id.clone()), "The run's id: the node admits samples of its run only");
    p.fixed("use_sim_time", Value::Bool(false), "The suite's time is its TDMA slots; the clock node publishes /clock");
    let s = &suite.scenario;
    match role {
        Role::Clock => {
            p.fixed("mode", Value::Text(suite.mode.name().into()), "Clock mode: lockstep or realtime");
            p.fixed("periods", Value::Integer(i64::try_from(s.periods).unwrap_or(i64::MAX)), "Periods of the run");
            p.fixed("t_slot_s", Value::Double(suite.t_slot()), "TDMA slot length (s)");
            p.fixed("t_period_s", Value::Double(suite.t_period()), "TDMA period length (s)");
            p.fixed("start_delay_s", Value::Double(suite.start_delay.as_secs_f64()), "Wait before the first slot (s)");
            p.fixed("ready_timeout_s", Value::Double(suite.ready_timeout.as_secs_f64()), "Wait for every node (s)");
        }
        Role::Tank(_) | Role::Subsystem(_) => {
            let seed =
                i64::try_from(s.noise.seed).map_or_else(|_| Value::Text(s.noise.seed.to_string()), Value::Integer);
            p.fixed("noise.seed", seed, "Seed of the noise generator");
            p.fixed("noise.process_std", Value::Double(s.noise.process_std), "Process noise intensity (m/sqrt(s))");
            p.fixed("noise.measurement_std", Value::Double(s.noise.measurement_std), "Measurement noise std (m)");
        }
        Role::Mcu | Role::Cs(_) => {
            p.fixed("estimator", Value::Text(s.estimator_kind().name().into()), "The fault estimator that runs");
            p.fixed("gamma", Value::Double(s.gamma()), "The estimator's H-infinity level (NaN: none)");
            declare_estimator(&p, &s.estimator);
        }
        Role::Supervisor => supervisor.declare(&p),
        Role::Injector => p.fixed("topics", Value::Texts(suite.proxied.clone()), "The topics the injector proxies"),
        Role::Pump(_) | Role::Coordinator | Role::External => {}
    }
    p
}

/// The estimator's weights and options as read-only parameters (`estimator.*`): the
/// Krein-space estimator's (Algorithm 1 and its fault-augmented form) or the observer's.
fn declare_estimator(p: &Params, e: &Estimator) {
    let relinearise = |r: Option<f64>| Value::Double(r.unwrap_or(f64::NAN));
    match e {
        Estimator::Krein(c) => {
            p.fixed("estimator.horizon", Value::Text(c.horizon.name().into()), "Riccati horizon (reading 7)");
            p.fixed("estimator.pi0", Value::Double(c.pi0), "Pi_0 on the integrated state");
            p.fixed("estimator.pi0_fault", Value::Double(c.pi0_fault), "Pi_0 on the fault states (augmented)");
            p.fixed("estimator.fault_weight", Value::Double(c.fault.weight), "W_f of the fault increment (augmented)");
            p.fixed("estimator.fault_leak", Value::Double(c.fault.leak), "Leak rho of the fault model (augmented)");
            p.fixed("estimator.process_weight", Value::Double(c.process_weight), "sigma_d of the process disturbance");
            p.fixed("estimator.measurement_weight", Value::Double(c.measurement_weight), "sigma_v of the noise");
            p.fixed("estimator.relinearise_m", relinearise(c.relinearise), "Re-linearisation step (m; NaN: none)");
        }
        Estimator::Observer(o) => {
            p.fixed("estimator.method", Value::Text(o.method.into()), "Where the observer gains come from");
            p.fixed("estimator.relinearise_m", relinearise(o.relinearise), "Re-linearisation step (m; NaN: none)");
        }
    }
}

/// What a node leaves behind.
#[derive(Debug, Clone, Default)]
pub struct Outcome {
    /// The clock's measurements (the clock only).
    pub clock: Option<clock::ClockReport>,
}

/// Runs the node of `role` on `context` (its suite topics through `intra` between the
/// nodes of the process, if given) until the run ends; the supervisor writes its outputs
/// to `out`.
pub async fn run(
    suite: &Suite,
    role: Role,
    context: &crate::middleware::Context,
    intra: Option<&IntraProcess>,
    supervisor: supervisor::SupervisorSettings,
    out: Option<&Path>,
) -> Result<Outcome> {
    let mut ctx = NodeCtx::new(suite, role, context, intra, parameters(suite, role, &supervisor))?;
    let mut outcome = Outcome::default();
    let ran: Result<()> = async {
        match role {
            Role::Clock => outcome.clock = Some(clock::run(&mut ctx).await?),
            Role::Tank(i) => tank::run(&mut ctx, i).await?,
            Role::Pump(i) => pump::run(&mut ctx, i).await?,
            Role::Subsystem(i) => subsystem::run(&mut ctx, i).await?,
            Role::Coordinator => coordinator::run(&mut ctx).await?,
            Role::Mcu => mcu::run(&mut ctx).await?,
            Role::Cs(i) => cs::run(&mut ctx, i).await?,
            Role::Supervisor => supervisor::run(&mut ctx, supervisor, out).await?,
            Role::Injector => injector::run(&mut ctx).await?,
            Role::External => external::run(&mut ctx).await?,
        }
        Ok(())
    }
    .await;
    ctx.report_foreign_writers();
    ctx.report_dropped();
    // The failure that ends the node goes to /rosout at ERROR while the node still exists
    // (a stop asked for by a signal is not a failure).
    if let Err(e) = &ran {
        if e.downcast_ref::<crate::runtime::Stopped>().is_none() {
            ctx.error(&format!("failed: {e:#}"));
        }
    }
    ran.map(|()| outcome)
}
