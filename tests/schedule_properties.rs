//! Property tests of the TDMA schedule (3.1)-(3.5), Definition 1, and of the scheduler
//! model (3.23): its 0-1 matrices must deliver every sample exactly as the delay and loss
//! lists say, in both layouts.

use nalgebra::DVector;
use proptest::prelude::*;
use std::collections::BTreeSet;
use wncs::schedule::scheduler::{
    output_rows, DelaySpec, LossForm, LossSpec, SchedulerLayout, SchedulerModel, SchedulerSpec,
};
use wncs::schedule::{Architecture, Channel, Schedule, SubsystemTdma, TdmaSettings};

fn names(n: usize) -> Vec<String> {
    (1..=n).map(|i| format!("s{i}")).collect()
}

fn lcm(a: usize, b: usize) -> usize {
    fn gcd(a: usize, b: usize) -> usize {
        if b == 0 {
            a
        } else {
            gcd(b, a % b)
        }
    }
    a / gcd(a, b) * b
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    /// Definition 1 and (3.3)-(3.5) on random rate sets, flat and hierarchical.
    #[test]
    fn schedule_invariants(
        rates in prop::collection::vec(1usize..=12, 1..=6),
        sensors in prop::collection::vec(1usize..=3, 6),
        hierarchical in any::<bool>(),
    ) {
        let n = rates.len();
        // 16 slots per T_cyc,min unit of the rates: enough for 6 sub-systems x 3 sensors
        // in the hierarchical layout (3 + 6 + 1 + 1 slots).
        let slots_per_rate = 32;
        let t_slot = 0.0005;
        let t_cyc: Vec<f64> = rates.iter().map(|&r| (r * slots_per_rate) as f64 * t_slot).collect();
        let settings = TdmaSettings {
            t_slot,
            architecture: if hierarchical { Architecture::Hierarchical } else { Architecture::Flat },
            subsystems: sensors[..n].iter().map(|&m| SubsystemTdma { sensors: m, ..Default::default() }).collect(),
            ..Default::default()
        };
        let s = Schedule::build(&names(n), &t_cyc, &settings);
        let total_sensors: usize = sensors[..n].iter().sum();
        if !hierarchical && total_sensors + 1 > 32 * rates.iter().copied().fold(0, gcd_usize) {
            prop_assert!(s.is_err());
            return Ok(());
        }
        let s = s.map_err(|e| TestCaseError::fail(e.to_string()))?;
        let g = rates.iter().copied().fold(0, gcd_usize);
        let h = rates.iter().map(|r| r / g).fold(1, lcm);
        prop_assert_eq!(s.h, h);
        prop_assert!((s.t_period - (h * g * slots_per_rate) as f64 * t_slot).abs() < 1e-12);
        let expected: BTreeSet<usize> = (0..h).filter(|o| rates.iter().any(|r| o % (r / g) == 0)).collect();
        let got: Vec<usize> = s.units.iter().map(|u| u.offset_base).collect();
        prop_assert_eq!(got, expected.iter().copied().collect::<Vec<_>>());
        prop_assert_eq!(&s.units[0].subsystems_updated, &(0..n).collect::<Vec<_>>());
        for (i, rate) in rates.iter().enumerate() {
            let units = s.sampling_units(i);
            prop_assert_eq!(units.len(), h / (rate / g));
            prop_assert!(units.iter().all(|&j| s.units[j].offset_base % (rate / g) == 0));
            let t = &s.subsystems[i];
            prop_assert_eq!(t.slots, t.sensors + 1 + t.reserved);
            // Every local cycle table holds its sensors and one command slot.
            for &j in &units {
                let table = s.local_table(i, j).unwrap();
                prop_assert_eq!(table.len(), t.slots);
                let cmd = table.iter().filter(|x| **x == wncs::schedule::LocalSlot::Command).count();
                prop_assert_eq!(cmd, 1);
            }
        }
        // No two transmissions share a slot on one channel, and each unit stays inside one
        // T_cyc,min on the MCU channel.
        for u in &s.units {
            let mut used = BTreeSet::new();
            for t in &u.transmissions {
                prop_assert!(used.insert((t.slot, t.channel)), "slot {} used twice", t.slot);
                if t.channel == Channel::Mcu {
                    prop_assert!(t.slot >= u.first_slot && t.slot < u.first_slot + s.slots_per_base);
                }
            }
        }
    }

    /// (3.23) against a queue: y_s(a) must hold, in the order `delivered` gives, the
    /// samples y(a - delay) that the delay list says, zero for lost entries kept as zero
    /// rows, and nothing else.
    #[test]
    fn scheduler_delivers_as_specified(
        rates in prop::collection::vec(prop::sample::select(vec![1usize, 2, 3, 4, 6]), 1..=4),
        m in prop::collection::vec(1usize..=2, 4),
        picks in prop::collection::vec((0usize..64, 0usize..8, 0u8..3), 0..6),
        minimal in any::<bool>(),
        zero_row in any::<bool>(),
        seed in any::<u64>(),
    ) {
        let n = rates.len();
        let t_cyc: Vec<f64> = rates.iter().map(|&r| r as f64 * 0.008).collect();
        let s = Schedule::build(&names(n), &t_cyc, &TdmaSettings::default()).unwrap();
        let theta = s.theta();
        let m = &m[..n];
        // Turn the random picks into distinct entries: (unit, subsystem) with a fate.
        let mut delays = Vec::new();
        let mut losses = Vec::new();
        let mut taken = BTreeSet::new();
        for &(u, tau, kind) in &picks {
            let j = u % theta;
            let members = &s.units[j].subsystems_updated;
            let i = members[u / theta % members.len()];
            if !taken.insert((j, i)) {
                continue;
            }
            match kind {
                0 => losses.push(LossSpec { subsystem: i, unit: j, row: None }),
                _ => delays.push(DelaySpec { subsystem: i, unit: j, row: None, tau: 1 + tau % theta }),
            }
        }
        let spec = SchedulerSpec {
            delays: delays.clone(),
            losses: losses.clone(),
            layout: if minimal { SchedulerLayout::Minimal } else { SchedulerLayout::Thesis },
            loss_form: if zero_row { LossForm::ZeroRow } else { LossForm::EmptyOutput },
        };
        let q = 2;
        let sm = SchedulerModel::build(&s, m, q, &spec).map_err(|e| TestCaseError::fail(e.to_string()))?;

        // Every entry's fate appears exactly once in `delivered`.
        for (j0, rows) in (0..theta).map(|j| (j, output_rows(&s, m, j))) {
            for &(i, r) in &rows {
                let tau = delays.iter().find(|d| d.unit == j0 && d.subsystem == i).map_or(0, |d| d.tau);
                let lost = losses.iter().any(|l| l.unit == j0 && l.subsystem == i);
                let hits: Vec<_> = sm.delivered.iter().flatten()
                    .filter(|d| d.sampled_unit == j0 && d.subsystem == i && d.row == r)
                    .collect();
                let want = if lost && !zero_row { 0 } else { 1 };
                prop_assert_eq!(hits.len(), want, "entry ({}, {}, {})", j0, i, r);
                if let Some(d) = hits.first() {
                    prop_assert_eq!(d.delay, tau);
                    prop_assert_eq!(d.lost, lost);
                }
            }
        }

        // Run (3.23) on random outputs and compare with the queue.
        let mut rng = seed | 1;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng % 10_000) as f64 / 100.0 - 50.0
        };
        let periods = 3;
        let mut xs = DVector::zeros(sm.n_s);
        let mut history: Vec<DVector<f64>> = Vec::new();
        for a in 0..periods * theta {
            let j = a % theta;
            let y = DVector::from_fn(sm.d_sy[j].ncols(), |_, _| next());
            let u = DVector::from_fn(q, |_, _| next());
            history.push(y.clone());
            let ys = &sm.c_sy[j] * &xs + &sm.d_sy[j] * &y;
            let us = &sm.c_su[j] * &xs + &sm.d_su[j] * &u;
            prop_assert_eq!(us, u.clone());
            for (row, d) in sm.delivered[j].iter().enumerate() {
                if d.delay > a {
                    continue; // sampled before the run started
                }
                let rows = output_rows(&s, m, d.sampled_unit);
                let pos = rows.iter().position(|&e| e == (d.subsystem, d.row)).unwrap();
                let want = if d.lost { 0.0 } else { history[a - d.delay][pos] };
                prop_assert_eq!(ys[row], want, "step {} row {}", a, row);
            }
            xs = &sm.a_s[j] * &xs + &sm.b_sy[j] * &y + &sm.b_su[j] * &u;
        }
        // The minimal layout is never larger than the thesis layout.
        let thesis = SchedulerModel::build(&s, m, q, &SchedulerSpec { layout: SchedulerLayout::Thesis, ..spec.clone() }).unwrap();
        prop_assert!(sm.n_s <= thesis.n_s);
    }
}

fn gcd_usize(a: usize, b: usize) -> usize {
    if b == 0 {
        a
    } else {
        gcd_usize(b, a % b)
    }
}
