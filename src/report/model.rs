//! `wncs model --json`: the models of Chapter 3 as one JSON document.
//!
//! Keys (stable, snake_case): `plant`, `scalars` (three-tank only, else null),
//! `linearisation` (three-tank only), `t_slot`, `t_cyc_min`, `t_period`, `h`, `theta`,
//! `units` (`j`, `offset` in s, `offset_base`, `first_slot`, `subsystems_updated` by name,
//! `transmissions`), `subsystems` (timing and slot counts of (3.3)), `lifted` {`a`, `b`,
//! `bd`, `c`, `c_invariant`, `ef`, `ff`, `affine`, `layout`}, `scheduler` {`n_s`, `a_s`,
//! `b_sy`, `b_su`, `c_sy`, `d_sy`, `c_su`, `d_su`} and `integrated` {`a`, `b`, `bd`, `c`,
//! `dd`, `ef`, `ff`, `affine`, `n_plant`, `n_s`, `delivered`}. Matrices are arrays over `j`
//! of row-major matrices.

use super::{periodic, periodic_vec};
use crate::model::Model;
use crate::periodic::lifting::BufferEntry;
use crate::plant::three_tank::{LinearisationPoint, ThreeTankParams, ThreeTankScalars};
use crate::schedule::scheduler::Delivered;
use crate::schedule::{SlotUse, SubsystemTiming};
use serde::Serialize;

type Periodic = Vec<Vec<Vec<f64>>>;

/// The document.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct ModelReport {
    pub plant: PlantInfo,
    pub scalars: Option<ThreeTankScalars>,
    pub linearisation: Option<LinearisationInfo>,
    pub t_slot: f64,
    pub t_cyc_min: f64,
    pub t_period: f64,
    pub h: usize,
    pub theta: usize,
    pub units: Vec<UnitInfo>,
    pub subsystems: Vec<SubsystemTiming>,
    pub lifted: LiftedInfo,
    pub scheduler: SchedulerInfo,
    pub integrated: IntegratedInfo,
}

/// Plant summary.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct PlantInfo {
    pub kind: String,
    pub subsystems: Vec<String>,
    pub fault_channels: Vec<String>,
}

/// Three-tank linearisation point.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct LinearisationInfo {
    pub at: &'static str,
    pub levels: [f64; 3],
    pub flows: [f64; 2],
    pub affine: [f64; 3],
    pub equilibrium: [f64; 3],
}

/// One arithmetic unit.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct UnitInfo {
    pub j: usize,
    pub offset: f64,
    pub offset_base: usize,
    pub first_slot: usize,
    pub subsystems_updated: Vec<String>,
    pub transmissions: Vec<SlotUse>,
}

/// The lifted model.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct LiftedInfo {
    pub a: Periodic,
    pub b: Periodic,
    pub bd: Periodic,
    pub c: Periodic,
    pub c_invariant: Periodic,
    pub ef: Periodic,
    pub ff: Periodic,
    pub affine: Vec<Vec<f64>>,
    pub layout: Vec<Vec<BufferEntry>>,
}

/// The scheduler model.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct SchedulerInfo {
    pub n_s: usize,
    pub a_s: Periodic,
    pub b_sy: Periodic,
    pub b_su: Periodic,
    pub c_sy: Periodic,
    pub d_sy: Periodic,
    pub c_su: Periodic,
    pub d_su: Periodic,
}

/// The integrated model.
#[derive(Debug, Serialize)]
#[allow(missing_docs)]
pub struct IntegratedInfo {
    pub a: Periodic,
    pub b: Periodic,
    pub bd: Periodic,
    pub c: Periodic,
    pub dd: Periodic,
    pub ef: Periodic,
    pub ff: Periodic,
    pub affine: Vec<Vec<f64>>,
    pub n_plant: usize,
    pub n_s: usize,
    pub delivered: Vec<Vec<Delivered>>,
}

impl ModelReport {
    /// Collects the report; `three_tank` adds the scalars and the linearisation.
    pub fn new(kind: &str, model: &Model, three_tank: Option<&ThreeTankParams>) -> Self {
        let names: Vec<String> = model.plant.subsystems().iter().map(|s| s.name.clone()).collect();
        let (l, s, i) = (&model.lifted, &model.scheduler, &model.integrated);
        ModelReport {
            plant: PlantInfo {
                kind: kind.to_string(),
                subsystems: names.clone(),
                fault_channels: model.plant.fault_channels(),
            },
            scalars: three_tank.and_then(|t| t.scalars().ok()),
            linearisation: three_tank.map(|t| {
                let lin = t.linearise();
                LinearisationInfo {
                    at: match t.linearise_at {
                        LinearisationPoint::OperatingPoint => "operating_point",
                        LinearisationPoint::Equilibrium => "equilibrium",
                    },
                    levels: lin.x,
                    flows: lin.u,
                    affine: lin.affine,
                    equilibrium: t.equilibrium(),
                }
            }),
            t_slot: model.schedule.t_slot,
            t_cyc_min: model.schedule.t_cyc_min,
            t_period: model.schedule.t_period,
            h: model.schedule.h,
            theta: model.schedule.theta(),
            units: model
                .schedule
                .units
                .iter()
                .map(|u| UnitInfo {
                    j: u.j,
                    offset: u.offset,
                    offset_base: u.offset_base,
                    first_slot: u.first_slot,
                    subsystems_updated: u.subsystems_updated.iter().map(|&k| names[k].clone()).collect(),
                    transmissions: u.transmissions.clone(),
                })
                .collect(),
            subsystems: model.schedule.subsystems.clone(),
            lifted: LiftedInfo {
                a: periodic(&l.a),
                b: periodic(&l.b),
                bd: periodic(&l.bd),
                c: periodic(&l.c),
                c_invariant: periodic(&l.c_invariant),
                ef: periodic(&l.ef),
                ff: periodic(&l.ff),
                affine: periodic_vec(&l.affine),
                layout: l.layout.clone(),
            },
            scheduler: SchedulerInfo {
                n_s: s.n_s,
                a_s: periodic(&s.a_s),
                b_sy: periodic(&s.b_sy),
                b_su: periodic(&s.b_su),
                c_sy: periodic(&s.c_sy),
                d_sy: periodic(&s.d_sy),
                c_su: periodic(&s.c_su),
                d_su: periodic(&s.d_su),
            },
            integrated: IntegratedInfo {
                a: periodic(&i.a),
                b: periodic(&i.b),
                bd: periodic(&i.bd),
                c: periodic(&i.c),
                dd: periodic(&i.dd),
                ef: periodic(&i.ef),
                ff: periodic(&i.ff),
                affine: periodic_vec(&i.affine),
                n_plant: i.n_plant,
                n_s: i.n_s,
                delivered: i.delivered.clone(),
            },
        }
    }
}
