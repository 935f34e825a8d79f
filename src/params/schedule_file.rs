//! Schedule files (`params/schedules/*.yaml`): TDMA settings and the delays and losses
//! of the scheduler model (3.23), resolved against a plant's sub-system names.

use super::{limits, read_yaml, subsystem_index, InputError};
use crate::model::ModelSettings;
use crate::periodic::integrated::DelayedFault;
use crate::schedule::scheduler::{DelaySpec, LossForm, LossSpec, SchedulerLayout, SchedulerSpec};
use crate::schedule::{Architecture, SubsystemTdma, TdmaSettings};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    schedule: ScheduleSpec,
}

fn d_slot() -> f64 {
    TdmaSettings::default().t_slot
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ScheduleSpec {
    #[serde(default = "d_slot")]
    t_slot: f64,
    #[serde(default)]
    architecture: Arch,
    #[serde(default)]
    priority: Option<Vec<String>>,
    #[serde(default)]
    max_transmission_time: Option<f64>,
    #[serde(default)]
    subsystems: BTreeMap<String, SubsystemSpec>,
    #[serde(default)]
    scheduler: SchedulerFileSpec,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Arch {
    #[default]
    Flat,
    Hierarchical,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SubsystemSpec {
    #[serde(default = "one")]
    sensors: usize,
    #[serde(default)]
    t_cri: Option<f64>,
    #[serde(default)]
    max_transmission_time: Option<f64>,
}

fn one() -> usize {
    1
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct SchedulerFileSpec {
    #[serde(default)]
    layout: Layout,
    #[serde(default)]
    loss_form: Loss,
    #[serde(default)]
    delayed_fault: Fault,
    #[serde(default)]
    delays: Vec<EntrySpec>,
    #[serde(default)]
    losses: Vec<EntrySpec>,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Layout {
    #[default]
    Thesis,
    Minimal,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Loss {
    #[default]
    EmptyOutput,
    ZeroRow,
}

#[derive(Deserialize, Default, Clone, Copy)]
#[serde(rename_all = "snake_case")]
enum Fault {
    #[default]
    CurrentFault,
    Literal,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct EntrySpec {
    subsystem: String,
    unit: usize,
    #[serde(default)]
    row: Option<usize>,
    #[serde(default)]
    tau: Option<usize>,
}

/// Loads a schedule file for a plant whose sub-systems are `names` (in index order).
///
/// # Errors
/// An [`InputError`] naming the file and field for unreadable files, YAML errors,
/// unknown fields, unknown sub-system names, a delay without `tau` or a loss with one.
/// The feasibility of the schedule itself is checked when the model is built.
pub fn load_schedule(path: &Path, names: &[String]) -> Result<ModelSettings, InputError> {
    let file: File = read_yaml(path)?;
    let s = file.schedule;
    limits::SLOT.check(path, "schedule.t_slot", s.t_slot)?;
    if let Some(t) = s.max_transmission_time {
        limits::SLOT.check(path, "schedule.max_transmission_time", t)?;
    }
    for (name, sub) in &s.subsystems {
        let field = format!("schedule.subsystems.{name}");
        subsystem_index(path, &field, names, name)?;
        if let Some(t) = sub.t_cri {
            limits::SAMPLING_PERIOD.check(path, &format!("{field}.t_cri"), t)?;
        }
        if let Some(t) = sub.max_transmission_time {
            limits::SLOT.check(path, &format!("{field}.max_transmission_time"), t)?;
        }
    }
    let priority = match &s.priority {
        None => None,
        Some(p) => Some(
            p.iter()
                .enumerate()
                .map(|(k, n)| subsystem_index(path, &format!("schedule.priority[{k}]"), names, n))
                .collect::<Result<Vec<_>, _>>()?,
        ),
    };
    let subsystems = names
        .iter()
        .map(|n| match s.subsystems.get(n) {
            Some(sub) => SubsystemTdma {
                sensors: sub.sensors,
                t_cri: sub.t_cri,
                max_transmission_time: sub.max_transmission_time,
            },
            None => SubsystemTdma::default(),
        })
        .collect();
    let mut delays = Vec::with_capacity(s.scheduler.delays.len());
    for (k, d) in s.scheduler.delays.iter().enumerate() {
        let field = format!("schedule.scheduler.delays[{k}]");
        let tau = d.tau.ok_or_else(|| InputError::new(path, &field, "missing field `tau`"))?;
        let subsystem = subsystem_index(path, &format!("{field}.subsystem"), names, &d.subsystem)?;
        delays.push(DelaySpec { subsystem, unit: d.unit, row: d.row, tau });
    }
    let mut losses = Vec::with_capacity(s.scheduler.losses.len());
    for (k, l) in s.scheduler.losses.iter().enumerate() {
        let field = format!("schedule.scheduler.losses[{k}]");
        if l.tau.is_some() {
            return Err(InputError::new(path, &field, "a lost entry has no `tau`"));
        }
        let subsystem = subsystem_index(path, &format!("{field}.subsystem"), names, &l.subsystem)?;
        losses.push(LossSpec { subsystem, unit: l.unit, row: l.row });
    }
    Ok(ModelSettings {
        tdma: TdmaSettings {
            t_slot: s.t_slot,
            architecture: match s.architecture {
                Arch::Flat => Architecture::Flat,
                Arch::Hierarchical => Architecture::Hierarchical,
            },
            priority,
            max_transmission_time: s.max_transmission_time,
            subsystems,
        },
        scheduler: SchedulerSpec {
            delays,
            losses,
            layout: match s.scheduler.layout {
                Layout::Thesis => SchedulerLayout::Thesis,
                Layout::Minimal => SchedulerLayout::Minimal,
            },
            loss_form: match s.scheduler.loss_form {
                Loss::EmptyOutput => LossForm::EmptyOutput,
                Loss::ZeroRow => LossForm::ZeroRow,
            },
        },
        delayed_fault: match s.scheduler.delayed_fault {
            Fault::CurrentFault => DelayedFault::CurrentFault,
            Fault::Literal => DelayedFault::Literal,
        },
    })
}
