//! The network between sensors and the MCU: each sample is delivered as the scheduler
//! model (3.23) says (on time, `tau` units late, or lost by schedule), and on top of
//! that each delivered packet can be lost at random (Bernoulli, per sub-system).
//!
//! A packet missing at its unit is delivered as `None`: the estimator then treats that
//! row by reading 6 for that step only.

use crate::model::Model;
use crate::schedule::scheduler::{output_rows, SchedulerModel};
use crate::schedule::Schedule;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;

/// Random Bernoulli loss of delivered packets.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RandomLoss {
    /// Loss probability of every sensor packet.
    pub probability: f64,
    /// Seed.
    pub seed: u64,
}

/// Counts of what the network did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct NetworkStats {
    /// Rows delivered with a value.
    pub delivered: u64,
    /// Rows lost at random.
    pub random_losses: u64,
    /// Rows lost by the schedule (kept as zero rows, [`crate::schedule::scheduler::LossForm::ZeroRow`]).
    pub scheduled_losses: u64,
}

/// The network state.
#[derive(Debug, Clone)]
pub struct Network {
    scheduler: SchedulerModel,
    rows: Vec<Vec<(usize, usize)>>,
    history: VecDeque<Vec<f64>>,
    loss_probability: Vec<f64>,
    rng: ChaCha8Rng,
    /// What happened so far.
    pub stats: NetworkStats,
}

impl Network {
    /// A network for `schedule` with output sizes `m`, random loss probability per
    /// sub-system and the generator for the losses.
    pub fn new(
        schedule: &Schedule,
        scheduler: SchedulerModel,
        m: &[usize],
        loss_probability: Vec<f64>,
        rng: ChaCha8Rng,
    ) -> Self {
        let rows = (0..schedule.theta()).map(|j| output_rows(schedule, m, j)).collect();
        Network { scheduler, rows, history: VecDeque::new(), loss_probability, rng, stats: NetworkStats::default() }
    }

    /// The network to the MCU of `model`: its schedule and scheduler model, the random
    /// `loss` on every sub-system and its seed.
    pub fn to_mcu(model: &Model, loss: &RandomLoss) -> Self {
        let m: Vec<usize> = model.plant.subsystems().iter().map(|x| x.m()).collect();
        Network::new(
            &model.schedule,
            model.scheduler.clone(),
            &m,
            vec![loss.probability; m.len()],
            ChaCha8Rng::seed_from_u64(loss.seed),
        )
    }

    /// Unit `j` of the current period: `y` holds the rows of `y(k, j)` just sampled;
    /// returns the rows of `y_s(k, j)`.
    pub fn deliver(&mut self, j: usize, y: Vec<f64>) -> Vec<Option<f64>> {
        let theta = self.rows.len();
        self.history.push_front(y);
        self.history.truncate(theta + 1);
        let mut out = Vec::with_capacity(self.scheduler.delivered[j].len());
        for d in &self.scheduler.delivered[j] {
            if d.lost {
                self.stats.scheduled_losses += 1;
                out.push(Some(0.0));
                continue;
            }
            let Some(sample) = self.history.get(d.delay) else {
                out.push(None); // sampled before the run started
                continue;
            };
            let pos = self.rows[d.sampled_unit].iter().position(|&e| e == (d.subsystem, d.row));
            let p = self.loss_probability.get(d.subsystem).copied().unwrap_or(0.0);
            if p > 0.0 && self.rng.gen::<f64>() < p {
                self.stats.random_losses += 1;
                out.push(None);
            } else {
                self.stats.delivered += 1;
                out.push(pos.map(|p| sample[p]));
            }
        }
        out
    }
}
