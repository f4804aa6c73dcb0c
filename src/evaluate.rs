//! Trial batches (docs/method.md §10–§11): the closed loop from each seed's initial state on the
//! true plant, scored with the paper's metrics, in seed order.
//!
//! A batch runs in blocks ([`stream`]): the trials of a block run in parallel natively, each
//! scored as it goes ([`crate::metrics::Running`]) without keeping its trajectory, and the block
//! is handed over in seed order before the next starts. So a batch of any size runs in constant
//! memory and can be stopped between blocks; [`run_batch`] keeps every trial (and, asked,
//! every trajectory) for callers that need them (figures, tests).

use crate::closed_loop::{closed_loop, closed_loop_each, policy_loop_each, ClippedLqr, Controller, SimConfig, Trajectory};
use crate::mpc::{ControlLaw, MpcPolicy};
use crate::metrics::{sq_norm_q, trial_metrics, BatchSummary, Running, Tally, TrialMetrics};
use crate::model::Model;
use crate::mpc::{Condensed, MpcError, MpcStats};
use crate::plant::State;
use crate::rng::IcGenerator;
use std::sync::Arc;

/// One trial of a batch: its seed, initial state, metrics and (optionally) its trajectory.
#[derive(Clone, Debug)]
pub struct Trial {
    pub seed: u32,
    pub z0: State,
    pub metrics: TrialMetrics,
    pub trajectory: Option<Trajectory>,
}

/// Trials a block of [`stream`] holds at most: enough to keep every core busy.
pub const BLOCK: usize = 1024;
/// Samples a block of [`stream`] simulates at most (a fraction of a second), so that a batch of
/// long trials still reports and can stop often: fewer trials a block as the trials get longer.
const BLOCK_SAMPLES: usize = 4_000_000;

/// Trials a block of [`stream`] holds for trials of `steps` samples.
pub fn block_trials(steps: usize) -> usize {
    (BLOCK_SAMPLES / steps.max(1)).clamp(crate::par::threads(), BLOCK)
}

/// The metrics of one closed-loop trial from `z0`, without its trajectory (the same numbers as
/// [`trial_metrics`] of [`closed_loop`]'s run).
pub fn score(cfg: &SimConfig, ctrl: &Controller, model: &Model, z0: State) -> TrialMetrics {
    let mut m = Running::new(&model.q_diag, model.r, &ctrl.observables);
    match closed_loop_each(cfg, ctrl, z0, |_, z, u| m.push(z, u)) {
        Some(_) => TrialMetrics::failed(),
        None => m.finish(),
    }
}

/// Runs the trials of `count` seeds from `seed_from` block by block, handing each block (seed
/// and metrics, in seed order) to `on_block`; `on_block` returns false to stop after that
/// block. Returns the tally of the trials run.
pub fn stream(
    cfg: &SimConfig,
    model: &Model,
    ics: IcGenerator,
    seed_from: u32,
    count: u64,
    on_block: impl FnMut(&[(u32, TrialMetrics)]) -> bool,
) -> Tally {
    let ctrl = Controller::from_model(model);
    stream_by(cfg, ics, seed_from, count, |z0| (score(cfg, &ctrl, model, z0), None), on_block).0
}

/// A [`ControlLaw`] made ready for a batch: the LQR's controller and, for the MPC, the condensed
/// QP (built once, shared by every trial).
#[derive(Clone, Debug)]
pub struct PreparedLaw {
    pub law: ControlLaw,
    pub lqr: Controller,
    pub mpc: Option<Arc<Condensed>>,
}

impl PreparedLaw {
    pub fn new(model: &Model, law: ControlLaw) -> Result<PreparedLaw, MpcError> {
        law.validate()?;
        let mpc = match law {
            ControlLaw::Mpc(s) => Some(Arc::new(Condensed::new(model, s)?)),
            _ => None,
        };
        Ok(PreparedLaw { law, lqr: Controller::from_model(model), mpc })
    }

    /// One closed-loop run under the law from `z0`, as [`closed_loop_each`]: the first sample
    /// that is not finite, and the MPC's counts (None for the LQRs). `clock` times the MPC's
    /// steps (milliseconds; `|| 0.0` for none).
    pub fn run_each(&self, cfg: &SimConfig, z0: State, clock: &dyn Fn() -> f64, visit: impl FnMut(usize, &State, f64)) -> (Option<usize>, Option<MpcStats>) {
        match (self.law, &self.mpc) {
            (ControlLaw::ClippedLqr { u_max }, _) => (policy_loop_each(cfg, &mut ClippedLqr { lqr: &self.lqr, u_max }, z0, visit), None),
            (ControlLaw::Mpc(_), Some(condensed)) => {
                let mut p = MpcPolicy::new(&self.lqr.observables, condensed.clone(), clock);
                let end = policy_loop_each(cfg, &mut p, z0, visit);
                (end, Some(p.stats))
            }
            _ => (closed_loop_each(cfg, &self.lqr, z0, visit), None),
        }
    }

    /// [`PreparedLaw::run_each`] keeping the trajectory.
    pub fn run(&self, cfg: &SimConfig, z0: State, clock: &dyn Fn() -> f64) -> (Trajectory, Option<MpcStats>) {
        let mut stats = None;
        let t = Trajectory::collect(cfg.steps, |visit| {
            let (end, s) = self.run_each(cfg, z0, clock, visit);
            stats = s;
            end
        });
        (t, stats)
    }

    /// The metrics of one trial from `z0` (as [`score`]), and the MPC's counts.
    pub fn score(&self, cfg: &SimConfig, model: &Model, z0: State, clock: &dyn Fn() -> f64) -> (TrialMetrics, Option<MpcStats>) {
        let mut m = Running::new(&model.q_diag, model.r, &self.lqr.observables);
        let (end, stats) = self.run_each(cfg, z0, clock, |_, z, u| m.push(z, u));
        (if end.is_some() { TrialMetrics::failed() } else { m.finish() }, stats)
    }
}

/// [`stream`] under a [`ControlLaw`]: also the MPC's counts and step times, summed over the
/// trials run (None for the LQRs). `clock` gives milliseconds (see [`PreparedLaw::run_each`]).
#[allow(clippy::too_many_arguments)]
pub fn stream_law(
    cfg: &SimConfig,
    model: &Model,
    law: &PreparedLaw,
    clock: &(dyn Fn() -> f64 + Sync),
    ics: IcGenerator,
    seed_from: u32,
    count: u64,
    on_block: impl FnMut(&[(u32, TrialMetrics)]) -> bool,
) -> (Tally, Option<MpcStats>) {
    if law.law == ControlLaw::Lqr {
        return (stream(cfg, model, ics, seed_from, count, on_block), None);
    }
    stream_by(cfg, ics, seed_from, count, |z0| law.score(cfg, model, z0, clock), on_block)
}

/// The block loop of [`stream`] and [`stream_law`] with `one` scoring a trial.
fn stream_by(
    cfg: &SimConfig,
    ics: IcGenerator,
    seed_from: u32,
    count: u64,
    one: impl Fn(State) -> (TrialMetrics, Option<MpcStats>) + Sync + Send,
    mut on_block: impl FnMut(&[(u32, TrialMetrics)]) -> bool,
) -> (Tally, Option<MpcStats>) {
    let mut tally = Tally::default();
    let mut stats: Option<MpcStats> = None;
    let block = block_trials(cfg.steps) as u64;
    let mut seeds = Vec::with_capacity(block as usize);
    let mut done = 0u64;
    while done < count {
        let n = (count - done).min(block);
        seeds.clear();
        seeds.extend((0..n).map(|i| (seed_from as u64 + done + i) as u32));
        let scored = crate::par::map(&seeds, |&seed| (seed, one(ics.generate(seed))));
        let block: Vec<(u32, TrialMetrics)> = scored.iter().map(|(seed, (m, _))| (*seed, *m)).collect();
        for (_, (m, s)) in &scored {
            tally.add(m);
            if let Some(s) = s {
                stats.get_or_insert_with(MpcStats::default).merge(s);
            }
        }
        done += n;
        if !on_block(&block) {
            break;
        }
    }
    (tally, stats)
}

/// Runs trials for `seeds` with ICs from `ics`, on all cores natively. `keep` keeps the
/// trajectories (for mean curves and figures).
pub fn run_batch(cfg: &SimConfig, model: &Model, ics: IcGenerator, seeds: &[u32], keep: bool) -> Vec<Trial> {
    run_batch_with_progress(cfg, model, ics, seeds, keep, &|| {})
}

/// As [`run_batch`], calling `on_trial` after each finished trial (from any thread).
pub fn run_batch_with_progress(
    cfg: &SimConfig,
    model: &Model,
    ics: IcGenerator,
    seeds: &[u32],
    keep: bool,
    on_trial: &(dyn Fn() + Sync),
) -> Vec<Trial> {
    let ctrl = Controller::from_model(model);
    let one = |&seed: &u32| {
        let z0 = ics.generate(seed);
        let (metrics, trajectory) = if keep {
            let traj = closed_loop(cfg, &ctrl, z0);
            (trial_metrics(&traj, &model.q_diag, model.r, &ctrl.observables), Some(traj))
        } else {
            (score(cfg, &ctrl, model, z0), None)
        };
        on_trial();
        Trial { seed, z0, metrics, trajectory }
    };
    crate::par::map(seeds, one)
}

/// The batch summary of trials (docs/method.md §11; non-finite trials fail every threshold).
pub fn summarize(trials: &[Trial]) -> BatchSummary {
    crate::metrics::summarize(trials.iter().map(|t| &t.metrics))
}

/// Mean curves of Figs. 4/8 over the finite trials: mean ‖q_k‖² and mean |u_k| per sample, and
/// how many trials they average (the trials must have kept their trajectories).
pub fn mean_curves(trials: &[Trial]) -> (Vec<f64>, Vec<f64>, usize) {
    let trajs: Vec<&Trajectory> = trials.iter().filter(|t| t.metrics.finite).filter_map(|t| t.trajectory.as_ref()).collect();
    let Some(first) = trajs.first() else {
        return (vec![], vec![], 0);
    };
    let n = first.z.len();
    let mut q = vec![0.0; n];
    let mut u = vec![0.0; n];
    for t in &trajs {
        for k in 0..n {
            q[k] += sq_norm_q(&t.z[k]);
            u[k] += t.u[k].abs();
        }
    }
    let c = trajs.len() as f64;
    q.iter_mut().for_each(|v| *v /= c);
    u.iter_mut().for_each(|v| *v /= c);
    (q, u, trajs.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{Integrator, Params, Scenario, DT};

    fn model() -> Model {
        let cfg = crate::pipeline::TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 4000, 3);
        crate::pipeline::train(&cfg, &|| 0.0, &mut |_| {}).unwrap().model
    }

    /// Scoring as the run goes gives the metrics of the kept trajectory, bit for bit, for
    /// finite and diverging runs alike; a batch streamed in blocks gives the summary of one run
    /// at once.
    #[test]
    fn streamed_trials_equal_kept_ones() {
        let m = model();
        for (scenario, tau, steps) in [(Scenario::WallsSpring, 2.0, 1200), (Scenario::Walls, 2.0, 600), (Scenario::Canonical, 0.05, 500)] {
            let cfg = SimConfig { params: Params::scenario(scenario, tau), integrator: Integrator::Euler, dt: DT, steps };
            let ics = IcGenerator::for_scenario(scenario);
            let seeds: Vec<u32> = (0..2500).collect();
            let kept = run_batch(&cfg, &m, ics, &seeds, true);
            let streamed = run_batch(&cfg, &m, ics, &seeds, false);
            for (a, b) in kept.iter().zip(&streamed) {
                assert_eq!(format!("{:?}", a.metrics), format!("{:?}", b.metrics), "seed {}", a.seed);
            }
            let mut blocks = 0;
            let tally = stream(&cfg, &m, ics, 0, seeds.len() as u64, |b| {
                blocks += 1;
                assert!(b.len() <= BLOCK);
                true
            });
            assert_eq!(blocks, seeds.len().div_ceil(block_trials(steps)));
            assert_eq!(format!("{:?}", tally.summary()), format!("{:?}", summarize(&kept)), "{scenario}");
        }
    }

    #[test]
    fn a_stream_stops_after_the_block_that_asks() {
        let m = model();
        let cfg = SimConfig { params: Params::scenario(Scenario::WallsSpring, 2.0), integrator: Integrator::Euler, dt: DT, steps: 50 };
        let tally = stream(&cfg, &m, IcGenerator::WallsSpring, 7, 10 * BLOCK as u64, |_| false);
        assert_eq!(tally.trials, block_trials(50));
    }
}
