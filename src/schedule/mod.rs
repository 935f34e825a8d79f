//! TDMA schedules (3.1)-(3.5) with Definition 1, and the scheduler model (3.23).
//!
//! [`Schedule::build`] turns the sub-systems' sampling periods and the TDMA settings into
//! one data structure that the lifting, the scheduler model, the nodes and the QoS all
//! read:
//!
//! * `T_cyc,min` = GCD of the `T_cyc,i`, `T_cyc,i = l_i T_cyc,min` (3.4), and
//!   `T_period = h T_cyc,min` with `h` = LCM of the `l_i` (3.5);
//! * the arithmetic units of Definition 1: the `theta` distinct instants `ς_j` in a period
//!   at which some sub-system is sampled, each with the set `I_ς_j` of sub-systems
//!   updated there (`subsystems_updated`);
//! * the slot-level timeline of every unit: measurement slots in priority order, then the
//!   command broadcast (Fig. 3.3 / Fig. 3.8), and per sub-system the local cycle of
//!   (3.1)/(3.3), `T_cyc,i = (M_i + 1 + h_i) T_slot`, with sensor, command and reserved
//!   slots (Fig. 3.2);
//! * the checks the thesis states, as errors naming the sub-system: `T_cyc,i` an integer
//!   number of slots, `T_cyc,i <= T_cri,i`, `T_slot >= T̄_slot` (the maximum
//!   transmission time), and every unit's transmissions fit before the next possible unit
//!   (one `T_cyc,min`).
//!
//! Two architectures are modelled. [`Architecture::Flat`] is the three-tank network of
//! Fig. 3.8: every sensor is a radio node and sends straight to the MCU in its own slot.
//! [`Architecture::Hierarchical`] is Figs. 3.2-3.3: sensors report to their sub-system's
//! coordinator on a local channel, coordinators send the repacked measurement to the MCU
//! in one slot each, the MCU broadcasts the command and each coordinator relays it in its
//! local command slot; the reserved slots before that command slot must cover the
//! coordinators' uplinks and the MCU broadcast, as Section 3.1.1 requires.

pub mod scheduler;

/// Errors found while building a schedule. Each names the field of the schedule file it
/// comes from (see [`ScheduleError::field`]) and, where one is at fault, the sub-system.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ScheduleError {
    /// A setting that must be positive is not.
    #[error("must be > 0, got {value}")]
    NotPositive {
        /// The field.
        field: String,
        /// The value.
        value: f64,
    },
    /// `T_cyc,i` is not an integer number of slots, so no TDMA table exists.
    #[error("sub-system `{subsystem}`: T_cyc = {t_cyc} s is not an integer multiple of T_slot = {t_slot} s")]
    RateNotMultiple {
        /// The sub-system.
        subsystem: String,
        /// Its sampling period.
        t_cyc: f64,
        /// The slot length.
        t_slot: f64,
    },
    /// `T_cyc,i > T_cri,i` (3.2).
    #[error("sub-system `{subsystem}`: T_cyc = {t_cyc} s exceeds its critical sampling time T_cri = {t_cri} s")]
    AboveCritical {
        /// The sub-system.
        subsystem: String,
        /// Its sampling period.
        t_cyc: f64,
        /// Its critical sampling time.
        t_cri: f64,
    },
    /// `T_slot < T̄_slot`.
    #[error("{who}: T_slot = {t_slot} s is shorter than the maximum transmission time {max_transmission} s")]
    SlotTooShort {
        /// The field.
        field: String,
        /// Whose transmission time (a sub-system or `all`).
        who: String,
        /// The slot length.
        t_slot: f64,
        /// The maximum transmission time.
        max_transmission: f64,
    },
    /// A unit's transmissions do not fit into one `T_cyc,min`.
    #[error(
        "arithmetic unit {unit} at {offset} s: sub-systems {subsystems:?} need {needed} slots but T_cyc,min holds {available}"
    )]
    UnitOverflow {
        /// Unit index `j`.
        unit: usize,
        /// Its offset `ς_j` in seconds.
        offset: f64,
        /// The sub-systems updated there.
        subsystems: Vec<String>,
        /// Slots needed.
        needed: usize,
        /// Slots in one `T_cyc,min`.
        available: usize,
    },
    /// A sub-system's own cycle is too short for its sensors, the uplink phase and its command.
    #[error("sub-system `{subsystem}`: its cycle has {available} slots but needs {needed} ({why})")]
    CycleTooShort {
        /// The sub-system.
        subsystem: String,
        /// Slots needed.
        needed: usize,
        /// Slots in `T_cyc,i`.
        available: usize,
        /// What the slots are for.
        why: String,
    },
    /// The period would be impractically long (the rates are nearly incommensurate).
    #[error("T_period = {t_period} s holds {slots} slots (limit {limit}); choose rates with a smaller LCM")]
    PeriodTooLong {
        /// The period.
        t_period: f64,
        /// Its length in slots.
        slots: u64,
        /// The limit.
        limit: u64,
    },
    /// A name refers to no sub-system.
    #[error("no sub-system is named `{name}`")]
    UnknownSubsystem {
        /// The field.
        field: String,
        /// The name.
        name: String,
    },
    /// The priority list is not a permutation of the sub-systems.
    #[error("must list every sub-system exactly once: {message}")]
    BadPriority {
        /// What is wrong.
        message: String,
    },
    /// A delay or loss entry that the schedule cannot have.
    #[error("{message}")]
    BadEntry {
        /// The field.
        field: String,
        /// What is wrong.
        message: String,
    },
}

impl ScheduleError {
    /// The field of the schedule file this error is about.
    pub fn field(&self) -> String {
        match self {
            ScheduleError::NotPositive { field, .. }
            | ScheduleError::SlotTooShort { field, .. }
            | ScheduleError::UnknownSubsystem { field, .. }
            | ScheduleError::BadEntry { field, .. } => field.clone(),
            ScheduleError::RateNotMultiple { .. } | ScheduleError::PeriodTooLong { .. } => "schedule.t_slot".into(),
            ScheduleError::AboveCritical { subsystem, .. } => format!("schedule.subsystems.{subsystem}.t_cri"),
            ScheduleError::UnitOverflow { .. } => "schedule.t_slot".into(),
            ScheduleError::CycleTooShort { subsystem, .. } => format!("schedule.subsystems.{subsystem}.sensors"),
            ScheduleError::BadPriority { .. } => "schedule.priority".into(),
        }
    }
}

/// Network architecture of the centralized W-NCS.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Architecture {
    /// Sensors send straight to the MCU (Fig. 3.8).
    #[default]
    Flat,
    /// Sensors -> coordinator -> MCU -> coordinator -> actuators (Figs. 3.2-3.3).
    Hierarchical,
}

/// Per-sub-system TDMA settings.
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemTdma {
    /// Number of sensors (or control loops) `M_i`, each sending one packet per cycle.
    pub sensors: usize,
    /// Critical sampling time `T_cri,i` (s), if given.
    pub t_cri: Option<f64>,
    /// Maximum transmission time within the sub-system (s), if given.
    pub max_transmission_time: Option<f64>,
}

impl Default for SubsystemTdma {
    fn default() -> Self {
        SubsystemTdma { sensors: 1, t_cri: None, max_transmission_time: None }
    }
}

/// TDMA settings: slot length, architecture, priorities and per-sub-system data.
#[derive(Debug, Clone, PartialEq)]
pub struct TdmaSettings {
    /// Slot length `T_slot` (s). Default 1 ms (Section 3.3).
    pub t_slot: f64,
    /// The architecture. Default [`Architecture::Flat`].
    pub architecture: Architecture,
    /// Sub-system indices from highest to lowest priority. Default: index order.
    pub priority: Option<Vec<usize>>,
    /// Maximum transmission time `T̄_slot` between any two nodes (s), if given.
    pub max_transmission_time: Option<f64>,
    /// Per-sub-system settings, in sub-system order (missing entries take the default).
    pub subsystems: Vec<SubsystemTdma>,
}

impl Default for TdmaSettings {
    fn default() -> Self {
        TdmaSettings {
            t_slot: 1e-3,
            architecture: Architecture::Flat,
            priority: None,
            max_transmission_time: None,
            subsystems: Vec::new(),
        }
    }
}

impl TdmaSettings {
    /// The settings of sub-system `i` (the default where the list has no entry).
    pub fn subsystem(&self, i: usize) -> SubsystemTdma {
        self.subsystems.get(i).cloned().unwrap_or_default()
    }
}

/// Radio channel of a transmission: the MCU-level channel or a sub-system's local one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Channel {
    /// Between coordinators (or flat sensors) and the MCU.
    Mcu,
    /// Inside sub-system `i` (hierarchical architecture).
    Local(usize),
}

/// What a slot carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Transmission {
    /// Sensor `sensor` of sub-system `subsystem` sends its sample.
    Measurement {
        /// Sub-system index.
        subsystem: usize,
        /// Sensor index within the sub-system.
        sensor: usize,
    },
    /// The coordinator of `subsystem` sends its repacked measurements to the MCU.
    Uplink {
        /// Sub-system index.
        subsystem: usize,
    },
    /// The MCU broadcasts the command.
    Command,
    /// The coordinator of `subsystem` relays the command to its actuators.
    Relay {
        /// Sub-system index.
        subsystem: usize,
    },
}

/// One scheduled transmission.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct SlotUse {
    /// Slot index within the period, `0 .. slots_per_period`.
    pub slot: usize,
    /// Channel.
    pub channel: Channel,
    /// Content.
    #[serde(flatten)]
    pub what: Transmission,
}

/// An arithmetic unit of Definition 1.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ArithmeticUnit {
    /// Unit index `j = 0 .. theta-1`.
    pub j: usize,
    /// Offset `ς_j` in multiples of `T_cyc,min`.
    pub offset_base: usize,
    /// Offset `ς_j` in seconds.
    pub offset: f64,
    /// First slot of the unit within the period.
    pub first_slot: usize,
    /// `I_ς_j`: the sub-systems sampled at `ς_j`, in index order.
    pub subsystems_updated: Vec<usize>,
    /// The unit's transmissions in slot order.
    pub transmissions: Vec<SlotUse>,
}

impl ArithmeticUnit {
    /// The slot (within the period) by whose end sub-system `i`'s samples of this unit
    /// have reached the MCU's channel: its last sensor's slot (flat) or its coordinator's
    /// uplink (hierarchical). `None` if `i` is not sampled at this unit. A realtime
    /// node's watchdog takes the end of this slot as the samples' deadline.
    pub fn delivery_slot(&self, i: usize) -> Option<usize> {
        self.transmissions
            .iter()
            .filter(|t| match t.what {
                Transmission::Measurement { subsystem, .. } => subsystem == i && t.channel == Channel::Mcu,
                Transmission::Uplink { subsystem } => subsystem == i,
                _ => false,
            })
            .map(|t| t.slot)
            .max()
    }

    /// The slot of the unit's command broadcast: the MCU's step on the unit's samples is
    /// due by its end.
    pub fn command_slot(&self) -> Option<usize> {
        self.transmissions.iter().find(|t| t.what == Transmission::Command).map(|t| t.slot)
    }
}

/// Use of one slot of a sub-system's local cycle (Fig. 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LocalSlot {
    /// Sensor `k` of the sub-system sends.
    Sensor(usize),
    /// The command reaches the sub-system's actuators.
    Command,
    /// Reserved: retransmissions, uplink phase, other nodes, management.
    Reserved,
}

/// A sub-system's timing: rate and local cycle (3.1)/(3.3).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SubsystemTiming {
    /// Name.
    pub name: String,
    /// `T_cyc,i` (s).
    pub t_cyc: f64,
    /// `l_i` of (3.4): `T_cyc,i = l_i T_cyc,min`.
    pub l: usize,
    /// Slots in one cycle, `T_cyc,i / T_slot`.
    pub slots: usize,
    /// `M_i`, the sensor slots `gamma_i,s` of (3.3).
    pub sensors: usize,
    /// Reserved slots `h_i` of (3.3): `slots = M_i + 1 + h_i`.
    pub reserved: usize,
    /// Rank in the priority order (0 = highest).
    pub priority: usize,
}

/// A built TDMA schedule. See the module docs.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Schedule {
    /// Slot length `T_slot` (s).
    pub t_slot: f64,
    /// `T_cyc,min` (s).
    pub t_cyc_min: f64,
    /// Slots in one `T_cyc,min`.
    pub slots_per_base: usize,
    /// `h` of (3.5): `T_period = h T_cyc,min`.
    pub h: usize,
    /// `T_period` (s).
    pub t_period: f64,
    /// Architecture.
    #[serde(skip)]
    pub architecture: Architecture,
    /// Per-sub-system timing, in sub-system order.
    pub subsystems: Vec<SubsystemTiming>,
    /// The arithmetic units, `theta` of them, ordered by offset.
    pub units: Vec<ArithmeticUnit>,
    /// Local command slot of each sub-system (hierarchical), else the unit's command slot.
    #[serde(skip)]
    local_command_slot: Vec<Option<usize>>,
}

/// Longest period accepted, in slots (about 2.8 hours at 1 ms slots).
pub const MAX_PERIOD_SLOTS: u64 = 10_000_000;

fn gcd(a: u64, b: u64) -> u64 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// `T_cyc,i` of sub-system `i` in slots, after its own checks: a whole number of slots
/// (3.1), at least one sensor, below its critical period `T_cri,i` (3.2), and a slot long
/// enough for its transmissions.
fn cycle_slots(names: &[String], t_cyc: &[f64], settings: &TdmaSettings, i: usize) -> Result<u64, ScheduleError> {
    let t_slot = settings.t_slot;
    let ratio = t_cyc[i] / t_slot;
    let r = ratio.round();
    if !(r >= 1.0 && (ratio - r).abs() <= 1e-9 * ratio.max(1.0)) {
        return Err(ScheduleError::RateNotMultiple { subsystem: names[i].clone(), t_cyc: t_cyc[i], t_slot });
    }
    let s = settings.subsystem(i);
    if s.sensors == 0 {
        return Err(ScheduleError::BadEntry {
            field: format!("schedule.subsystems.{}.sensors", names[i]),
            message: format!("sub-system `{}`: needs at least one sensor", names[i]),
        });
    }
    if let Some(t_cri) = s.t_cri {
        if t_cyc[i] > t_cri {
            return Err(ScheduleError::AboveCritical { subsystem: names[i].clone(), t_cyc: t_cyc[i], t_cri });
        }
    }
    if let Some(tmax) = s.max_transmission_time {
        if t_slot < tmax {
            return Err(ScheduleError::SlotTooShort {
                field: format!("schedule.subsystems.{}.max_transmission_time", names[i]),
                who: format!("sub-system `{}`", names[i]),
                t_slot,
                max_transmission: tmax,
            });
        }
    }
    Ok(r as u64)
}

/// `T_cyc,min` in slots (the gcd of the cycles, (3.3)) and the period's multiple `h` of it
/// (the lcm of the cycles' multiples, (3.4)), the period within [`MAX_PERIOD_SLOTS`].
fn base_and_multiple(slots: &[u64], t_slot: f64) -> Result<(usize, usize), ScheduleError> {
    let base = slots.iter().copied().fold(0, gcd);
    let mut h: u64 = 1;
    for &s in slots {
        let l = s / base;
        h = (h / gcd(h, l)).saturating_mul(l);
        if h.saturating_mul(base) > MAX_PERIOD_SLOTS {
            return Err(ScheduleError::PeriodTooLong {
                t_period: h as f64 * base as f64 * t_slot,
                slots: h.saturating_mul(base),
                limit: MAX_PERIOD_SLOTS,
            });
        }
    }
    Ok((base as usize, h as usize))
}

/// The rank of each sub-system in the transmission order: the settings' `priority` (a
/// permutation of the sub-systems), or their own order.
fn priority_ranks(names: &[String], settings: &TdmaSettings) -> Result<Vec<usize>, ScheduleError> {
    let n = names.len();
    let priority = match &settings.priority {
        None => (0..n).collect::<Vec<_>>(),
        Some(p) => {
            let mut seen = vec![false; n];
            for &i in p {
                if i >= n || seen[i] {
                    return Err(ScheduleError::BadPriority {
                        message: format!("entry {i} is out of range or repeated"),
                    });
                }
                seen[i] = true;
            }
            if let Some(missing) = seen.iter().position(|s| !s) {
                return Err(ScheduleError::BadPriority { message: format!("`{}` is missing", names[missing]) });
            }
            p.clone()
        }
    };
    let mut rank = vec![0; n];
    for (r, &i) in priority.iter().enumerate() {
        rank[i] = r;
    }
    Ok(rank)
}

/// The transmissions of one arithmetic unit starting at `first_slot`, its members in
/// priority order, and the slots they need. Flat: every sensor to the MCU in turn, then the
/// command. Hierarchical: the sensors on their local channels at once, one uplink per
/// member, the command, and each member's local command slot (the latest over its units)
/// recorded in `local_command_slot`.
fn unit_transmissions(
    architecture: Architecture,
    by_priority: &[usize],
    sensors: &[usize],
    first_slot: usize,
    local_command_slot: &mut [Option<usize>],
) -> (Vec<SlotUse>, usize) {
    let mut tx = Vec::new();
    let needed = match architecture {
        Architecture::Flat => {
            let mut cursor = 0;
            for &i in by_priority {
                for k in 0..sensors[i] {
                    tx.push(SlotUse {
                        slot: first_slot + cursor,
                        channel: Channel::Mcu,
                        what: Transmission::Measurement { subsystem: i, sensor: k },
                    });
                    cursor += 1;
                }
            }
            tx.push(SlotUse { slot: first_slot + cursor, channel: Channel::Mcu, what: Transmission::Command });
            cursor + 1
        }
        Architecture::Hierarchical => {
            let local = by_priority.iter().map(|&i| sensors[i]).max().unwrap_or(0);
            for &i in by_priority {
                for k in 0..sensors[i] {
                    tx.push(SlotUse {
                        slot: first_slot + k,
                        channel: Channel::Local(i),
                        what: Transmission::Measurement { subsystem: i, sensor: k },
                    });
                }
            }
            for (r, &i) in by_priority.iter().enumerate() {
                tx.push(SlotUse {
                    slot: first_slot + local + r,
                    channel: Channel::Mcu,
                    what: Transmission::Uplink { subsystem: i },
                });
            }
            let cmd = local + by_priority.len();
            tx.push(SlotUse { slot: first_slot + cmd, channel: Channel::Mcu, what: Transmission::Command });
            for &i in by_priority {
                let c = local_command_slot[i].get_or_insert(cmd + 1);
                *c = (*c).max(cmd + 1);
            }
            cmd + 1
        }
    };
    (tx, needed)
}

impl Schedule {
    /// Builds the schedule for sub-systems `names` with sampling periods `t_cyc` (s).
    ///
    /// # Errors
    /// A [`ScheduleError`] for the first violated condition (see the module docs).
    pub fn build(names: &[String], t_cyc: &[f64], settings: &TdmaSettings) -> Result<Schedule, ScheduleError> {
        let n = names.len();
        assert_eq!(n, t_cyc.len(), "one sampling period per sub-system");
        let t_slot = settings.t_slot;
        if !(t_slot.is_finite() && t_slot > 0.0) {
            return Err(ScheduleError::NotPositive { field: "schedule.t_slot".into(), value: t_slot });
        }
        if let Some(tmax) = settings.max_transmission_time {
            if t_slot < tmax {
                return Err(ScheduleError::SlotTooShort {
                    field: "schedule.max_transmission_time".into(),
                    who: "all".into(),
                    t_slot,
                    max_transmission: tmax,
                });
            }
        }
        let slots = (0..n).map(|i| cycle_slots(names, t_cyc, settings, i)).collect::<Result<Vec<u64>, _>>()?;
        let (base, h) = base_and_multiple(&slots, t_slot)?;
        let l: Vec<usize> = slots.iter().map(|&s| s as usize / base).collect();
        let rank = priority_ranks(names, settings)?;
        let sensors: Vec<usize> = (0..n).map(|i| settings.subsystem(i).sensors).collect();

        // Definition 1: the distinct sampling instants within one period.
        let offsets: Vec<usize> = (0..h).filter(|&o| l.iter().any(|&li| o % li == 0)).collect();
        let mut units = Vec::with_capacity(offsets.len());
        let mut local_command_slot = vec![None; n];
        for (j, &o) in offsets.iter().enumerate() {
            let members: Vec<usize> = (0..n).filter(|&i| o % l[i] == 0).collect();
            let mut by_priority = members.clone();
            by_priority.sort_by_key(|&i| rank[i]);
            let first_slot = o * base;
            let (transmissions, needed) =
                unit_transmissions(settings.architecture, &by_priority, &sensors, first_slot, &mut local_command_slot);
            if needed > base {
                return Err(ScheduleError::UnitOverflow {
                    unit: j,
                    offset: o as f64 * base as f64 * t_slot,
                    subsystems: by_priority.iter().map(|&i| names[i].clone()).collect(),
                    needed,
                    available: base,
                });
            }
            units.push(ArithmeticUnit {
                j,
                offset_base: o,
                offset: o as f64 * base as f64 * t_slot,
                first_slot,
                subsystems_updated: members,
                transmissions,
            });
        }
        // Local relays (hierarchical) at each sub-system's fixed command slot.
        if settings.architecture == Architecture::Hierarchical {
            for unit in &mut units {
                for &i in &unit.subsystems_updated {
                    let c = local_command_slot[i].expect("every sub-system is sampled at unit 0");
                    unit.transmissions.push(SlotUse {
                        slot: unit.first_slot + c,
                        channel: Channel::Local(i),
                        what: Transmission::Relay { subsystem: i },
                    });
                }
                unit.transmissions.sort_by_key(|t| t.slot);
            }
        }
        let subsystems = (0..n)
            .map(|i| {
                let cyc = l[i] * base;
                let needed = match local_command_slot[i] {
                    Some(c) => c + 1,
                    None => sensors[i] + 1,
                };
                if needed > cyc {
                    return Err(ScheduleError::CycleTooShort {
                        subsystem: names[i].clone(),
                        needed,
                        available: cyc,
                        why: format!("{} sensor slots, the uplink phase and its command slot (3.3)", sensors[i]),
                    });
                }
                Ok(SubsystemTiming {
                    name: names[i].clone(),
                    t_cyc: cyc as f64 * t_slot,
                    l: l[i],
                    slots: cyc,
                    sensors: sensors[i],
                    reserved: cyc - sensors[i] - 1,
                    priority: rank[i],
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Schedule {
            t_slot,
            t_cyc_min: base as f64 * t_slot,
            slots_per_base: base,
            h,
            t_period: (h * base) as f64 * t_slot,
            architecture: settings.architecture,
            subsystems,
            units,
            local_command_slot,
        })
    }

    /// Number of arithmetic units `theta` per period (Definition 1).
    pub fn theta(&self) -> usize {
        self.units.len()
    }

    /// The arithmetic unit that starts at slot `within` of the period, if one does.
    pub fn unit_starting_at(&self, within: usize) -> Option<&ArithmeticUnit> {
        self.units.iter().find(|u| u.first_slot == within)
    }

    /// Slots in one period.
    pub fn slots_per_period(&self) -> usize {
        self.h * self.slots_per_base
    }

    /// Units (indices `j`) at which sub-system `i` is sampled, in time order.
    pub fn sampling_units(&self, i: usize) -> Vec<usize> {
        self.units.iter().filter(|u| u.subsystems_updated.contains(&i)).map(|u| u.j).collect()
    }

    /// The arithmetic unit starting at `offset_base` multiples of `T_cyc,min`, if any.
    pub fn unit_at(&self, offset_base: usize) -> Option<&ArithmeticUnit> {
        self.units.iter().find(|u| u.offset_base == offset_base)
    }

    /// (3.1)/(3.3), Fig. 3.2: sub-system `i`'s local cycle as seen from its sampling instant
    /// at unit `j`: which of its `T_cyc,i / T_slot` slots carry its sensors, which its
    /// command, and which are reserved. `None` if `i` is not sampled at unit `j`.
    pub fn local_table(&self, i: usize, j: usize) -> Option<Vec<LocalSlot>> {
        let unit = self.units.get(j)?;
        if !unit.subsystems_updated.contains(&i) {
            return None;
        }
        let mut table = vec![LocalSlot::Reserved; self.subsystems[i].slots];
        for t in &unit.transmissions {
            let rel = t.slot - unit.first_slot;
            match (self.architecture, t.what) {
                (_, Transmission::Measurement { subsystem, sensor }) if subsystem == i => {
                    table[rel] = LocalSlot::Sensor(sensor)
                }
                (Architecture::Flat, Transmission::Command) => table[rel] = LocalSlot::Command,
                (Architecture::Hierarchical, Transmission::Relay { subsystem }) if subsystem == i => {
                    debug_assert_eq!(Some(rel), self.local_command_slot[i]);
                    table[rel] = LocalSlot::Command
                }
                _ => {}
            }
        }
        Some(table)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(n: usize) -> Vec<String> {
        (1..=n).map(|i| format!("s{i}")).collect()
    }

    /// Example 1 / Fig. 3.3: N = 3, l = 2, 3, 6 -> theta = 4, units at 0, 2, 3, 4 T_cyc,min
    /// with I = {1,2,3}, {1}, {2}, {1}.
    #[test]
    fn diss_example_1_schedule() {
        let s = Schedule::build(&names(3), &[0.008, 0.012, 0.024], &TdmaSettings::default()).unwrap();
        assert_eq!(s.theta(), 4);
        assert_eq!(s.h, 6);
        assert!((s.t_cyc_min - 0.004).abs() < 1e-15);
        assert!((s.t_period - 0.024).abs() < 1e-15);
        let offs: Vec<usize> = s.units.iter().map(|u| u.offset_base).collect();
        assert_eq!(offs, [0, 2, 3, 4]);
        let sets: Vec<Vec<usize>> = s.units.iter().map(|u| u.subsystems_updated.clone()).collect();
        assert_eq!(sets, [vec![0, 1, 2], vec![0], vec![1], vec![0]]);
        assert_eq!(s.subsystems.iter().map(|t| t.l).collect::<Vec<_>>(), [2, 3, 6]);
    }

    /// Fig. 3.8: the three-tank units at 0, 8, 12, 16 ms; unit 0 carries the three levels
    /// in slots 0-2 and the command in slot 3, filling the 4-slot T_cyc,min.
    #[test]
    fn diss_fig_3_8_three_tank_schedule() {
        let s = Schedule::build(&names(3), &[0.008, 0.012, 0.024], &TdmaSettings::default()).unwrap();
        let ms: Vec<f64> = s.units.iter().map(|u| (u.offset * 1e3).round()).collect();
        assert_eq!(ms, [0.0, 8.0, 12.0, 16.0]);
        assert_eq!(s.slots_per_base, 4);
        let u0: Vec<(usize, Transmission)> = s.units[0].transmissions.iter().map(|t| (t.slot, t.what)).collect();
        assert_eq!(
            u0,
            [
                (0, Transmission::Measurement { subsystem: 0, sensor: 0 }),
                (1, Transmission::Measurement { subsystem: 1, sensor: 0 }),
                (2, Transmission::Measurement { subsystem: 2, sensor: 0 }),
                (3, Transmission::Command),
            ]
        );
        let u2: Vec<usize> = s.units[2].transmissions.iter().map(|t| t.slot).collect();
        assert_eq!(u2, [12, 13]);
        // The realtime deadlines: each level at the end of its own slot, the MCU's step at
        // the end of the command slot.
        let delivered: Vec<Option<usize>> = (0..3).map(|i| s.units[0].delivery_slot(i)).collect();
        assert_eq!(delivered, [Some(0), Some(1), Some(2)]);
        assert_eq!((s.units[0].command_slot(), s.units[2].command_slot()), (Some(3), Some(13)));
        assert_eq!((s.units[2].delivery_slot(1), s.units[2].delivery_slot(0)), (Some(12), None));
        // (3.3) for tank 1: 8 slots = 1 sensor + 1 command + 6 reserved.
        assert_eq!((s.subsystems[0].slots, s.subsystems[0].sensors, s.subsystems[0].reserved), (8, 1, 6));
        let table = s.local_table(1, 0).unwrap();
        assert_eq!(table[1], LocalSlot::Sensor(0));
        assert_eq!(table[3], LocalSlot::Command);
        assert_eq!(table.len(), 12);
        assert!(s.local_table(2, 1).is_none());
    }

    #[test]
    fn priority_orders_the_measurement_slots() {
        let settings = TdmaSettings { priority: Some(vec![2, 0, 1]), ..Default::default() };
        let s = Schedule::build(&names(3), &[0.008, 0.012, 0.024], &settings).unwrap();
        let first = s.units[0].transmissions[0].what;
        assert_eq!(first, Transmission::Measurement { subsystem: 2, sensor: 0 });
    }

    #[test]
    fn hierarchical_reserves_slots_for_uplink_and_command() {
        let settings = TdmaSettings {
            t_slot: 0.0005,
            architecture: Architecture::Hierarchical,
            subsystems: vec![SubsystemTdma { sensors: 2, ..Default::default() }; 3],
            ..Default::default()
        };
        let s = Schedule::build(&names(3), &[0.008, 0.012, 0.024], &settings).unwrap();
        // Unit 0: local phase 2 slots, uplinks at 2,3,4, MCU command at 5, relays at 6.
        let t = s.local_table(0, 0).unwrap();
        assert_eq!(&t[..2], &[LocalSlot::Sensor(0), LocalSlot::Sensor(1)]);
        assert_eq!(t[6], LocalSlot::Command);
        // The fixed local table is the same in unit 1 where tank 1 is alone.
        assert_eq!(s.local_table(0, 1).unwrap(), t);
        let uplinks = s.units[0].transmissions.iter().filter(|t| matches!(t.what, Transmission::Uplink { .. })).count();
        assert_eq!(uplinks, 3);
        // A sub-system's samples reach the MCU's channel with its coordinator's uplink.
        let delivered: Vec<Option<usize>> = (0..3).map(|i| s.units[0].delivery_slot(i)).collect();
        assert_eq!(delivered, [Some(2), Some(3), Some(4)]);
        assert_eq!(s.units[0].command_slot(), Some(5));
    }

    #[test]
    fn unit_overflow_names_the_subsystems() {
        let settings = TdmaSettings { t_slot: 0.002, ..Default::default() };
        let err = Schedule::build(&names(3), &[0.008, 0.012, 0.024], &settings).unwrap_err();
        match err {
            ScheduleError::UnitOverflow { unit, needed, available, ref subsystems, .. } => {
                assert_eq!((unit, needed, available), (0, 4, 2));
                assert_eq!(subsystems, &names(3));
            }
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn rate_not_a_slot_multiple_is_rejected() {
        let err = Schedule::build(&names(2), &[0.008, 0.0125], &TdmaSettings::default()).unwrap_err();
        assert!(matches!(err, ScheduleError::RateNotMultiple { ref subsystem, .. } if subsystem == "s2"), "{err}");
    }

    #[test]
    fn critical_time_and_transmission_time_are_checked() {
        let settings = TdmaSettings {
            subsystems: vec![SubsystemTdma::default(), SubsystemTdma { t_cri: Some(0.010), ..Default::default() }],
            ..Default::default()
        };
        let err = Schedule::build(&names(2), &[0.008, 0.012], &settings).unwrap_err();
        assert_eq!(err.field(), "schedule.subsystems.s2.t_cri");
        let settings = TdmaSettings { max_transmission_time: Some(0.0012), ..Default::default() };
        let err = Schedule::build(&names(2), &[0.008, 0.012], &settings).unwrap_err();
        assert!(matches!(err, ScheduleError::SlotTooShort { .. }));
    }

    #[test]
    fn nearly_incommensurate_rates_are_rejected() {
        let err = Schedule::build(&names(2), &[0.9973, 1.0009], &TdmaSettings { t_slot: 1e-4, ..Default::default() })
            .unwrap_err();
        assert!(matches!(err, ScheduleError::PeriodTooLong { .. }), "{err}");
    }
}
