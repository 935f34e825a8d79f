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
use crate::runtime::NodeCtx;
use crate::suite::{Role, Suite};
use anyhow::Result;
use std::path::Path;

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
    context: &ros2_client::Context,
    intra: Option<&IntraProcess>,
    supervisor: supervisor::SupervisorSettings,
    out: Option<&Path>,
) -> Result<Outcome> {
    let mut ctx = NodeCtx::new(suite, role, context, intra)?;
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
