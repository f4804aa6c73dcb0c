//! Hyper-parameter search (docs/method.md §12): a grid over T, M, ε and the training seed, each point
//! trained from scratch and scored with the authors' loss and the paper's metrics.
//!
//! The authors' loss: three closed-loop trials (the scenario's IC generator, rng(0), rng(1),
//! rng(2), the scenario's horizon), the three trajectories concatenated, m_j = mean |z_j| over
//! all samples (NaN → 1000), loss = ‖(w₁m_x, w₂m_θ, w₃m_ẋ, w₄m_θ̇)‖ with w = (20, 50, 0, 0)
//! for the canonical scenario and (50, 30, 1, 1) with walls; 1000 when the LQR fails.

use crate::closed_loop::{closed_loop, Controller, SimConfig};
use crate::fit::FitMethod;
use crate::metrics::BatchSummary;
use crate::model::Model;
use crate::pipeline::{train_reusing, Reuse, TrainConfig};
use crate::plant::{Integrator, Params, Scenario, DT};
use crate::rng::IcGenerator;
use serde::{Deserialize, Serialize};

pub mod shards;

/// The loss of a candidate without a stabilizing gain (and of a NaN mean), as the authors.
pub const FAILED_LOSS: f64 = 1000.0;

/// Horizon of the scenario's trials in samples: 12 s, or 6 s for the walls scenario (docs/method.md §10).
pub fn horizon(s: Scenario) -> usize {
    match s {
        Scenario::Walls => 600,
        _ => 1200,
    }
}

/// Loss weights on (x, θ, ẋ, θ̇).
pub fn loss_weights(s: Scenario) -> [f64; 4] {
    match s {
        Scenario::Canonical => [20.0, 50.0, 0.0, 0.0],
        _ => [50.0, 30.0, 1.0, 1.0],
    }
}

/// The grid and the settings shared by its points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Grid {
    pub scenario: Scenario,
    pub taus: Vec<f64>,
    pub observables: Vec<usize>,
    pub dilations: Vec<f64>,
    pub seeds: Vec<u32>,
    pub samples: usize,
    pub method: FitMethod,
    /// Trials of the metric evaluation per point (the scenario's generator, seeds 0…trials−1).
    pub trials: usize,
    /// Options beyond the paper, applied to every point (defaults = the paper's pipeline).
    #[serde(default)]
    pub options: Options,
}

/// Training options beyond the paper (the paper's pipeline by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Options {
    pub kernel: crate::observables::Kernel,
    pub ridge: f64,
    /// Data ranges widened about their centres by this factor.
    pub widen: f64,
    pub centers_from: crate::pipeline::CentersFrom,
    pub kmeans_sample: usize,
    #[serde(default)]
    pub centered: bool,
    /// Scale the states before clustering and lifting (beyond the paper).
    #[serde(default)]
    pub scale_states: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            kernel: crate::observables::Kernel::Authors,
            ridge: 0.0,
            widen: 1.0,
            centers_from: crate::pipeline::CentersFrom::NextStates,
            kmeans_sample: 0,
            centered: false,
            scale_states: false,
        }
    }
}

/// One grid point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub index: usize,
    pub tau: f64,
    pub observables: usize,
    pub dilation: f64,
    pub seed: u32,
}

impl Grid {
    pub fn len(&self) -> usize {
        self.taus.len() * self.observables.len() * self.dilations.len() * self.seeds.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Point `index` in row-major order over (T, M, ε, seed).
    pub fn point(&self, index: usize) -> Point {
        let (ns, ne, nm) = (self.seeds.len(), self.dilations.len(), self.observables.len());
        let seed = self.seeds[index % ns];
        let dilation = self.dilations[(index / ns) % ne];
        let observables = self.observables[(index / (ns * ne)) % nm];
        let tau = self.taus[index / (ns * ne * nm)];
        Point { index, tau, observables, dilation, seed }
    }

    /// The indices of shard `i` of `n` (0-based): every n-th point starting at i, so that slow
    /// and fast points spread evenly over the shards.
    pub fn shard(&self, i: usize, n: usize) -> Vec<usize> {
        (0..self.len()).filter(|k| k % n == i).collect()
    }

    pub fn config(&self, p: &Point) -> TrainConfig {
        let mut c = TrainConfig::paper(self.scenario, p.tau, p.observables, p.dilation, self.samples, p.seed);
        c.method = self.method;
        c.kernel = self.options.kernel;
        c.fit.ridge = self.options.ridge;
        c.ranges = c.ranges.widened(self.options.widen);
        c.centers_from = self.options.centers_from;
        c.kmeans_sample = self.options.kmeans_sample;
        c.centered = self.options.centered;
        c.scale_states = self.options.scale_states;
        c
    }

    /// The one-point grid of a single training setting: its scenario, T, M, ε, N, seed and
    /// method, the paper's pipeline ([`Options::default`]) for everything else. The browser's
    /// search panel scores its cells this way, one request a cell.
    pub fn single(cfg: &TrainConfig, trials: usize) -> Grid {
        Grid {
            scenario: cfg.scenario,
            taus: vec![cfg.params.tau],
            observables: vec![cfg.observables],
            dilations: vec![cfg.dilation],
            seeds: vec![cfg.seed],
            samples: cfg.samples,
            method: cfg.method,
            trials,
            // The options a TrainConfig can carry back into a grid (the data ranges stay the paper's).
            options: Options {
                kernel: cfg.kernel,
                ridge: cfg.fit.ridge,
                centers_from: cfg.centers_from,
                kmeans_sample: cfg.kmeans_sample,
                centered: cfg.centered,
                scale_states: cfg.scale_states,
                ..Options::default()
            },
        }
    }
}

/// The outcome of one grid point (one JSON line). Deterministic: no timings, so a merged
/// sharded search equals the unsharded one line for line.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    #[serde(flatten)]
    pub point: Point,
    /// The number of points of the whole grid (the same in every shard), by which a merge
    /// knows it has every row ([`shards::merge`]).
    pub grid_points: usize,
    pub scenario: Scenario,
    pub samples: usize,
    pub method: FitMethod,
    /// The authors' loss (docs/method.md §12); 1000 when the LQR failed.
    pub loss: f64,
    /// m_x, m_θ, m_ẋ, m_θ̇ of the loss (None when the LQR failed).
    pub mean_abs: Option<[f64; 4]>,
    pub lqr_ok: bool,
    /// Why the point failed (the LQR or the fit), in words.
    pub error: Option<String>,
    /// The paper's metrics over `trials` trials (None when the LQR failed).
    pub metrics: Option<BatchSummary>,
}

/// Trains and scores one grid point.
pub fn score(grid: &Grid, p: &Point) -> Row {
    score_with_model(grid, p).0
}

/// [`score`], also returning the trained model (None when the training failed), for callers
/// that use the point's controller (the browser's search panel loads a clicked cell's model).
pub fn score_with_model(grid: &Grid, p: &Point) -> (Row, Option<Model>) {
    score_reusing(grid, p, &mut Reuse::default())
}

/// [`score_with_model`], taking the training data and centres over from the previous point
/// where only ε differs ([`Reuse`]: the same model as a fresh retrain).
pub fn score_reusing(grid: &Grid, p: &Point, reuse: &mut Reuse) -> (Row, Option<Model>) {
    let cfg = grid.config(p);
    let base = |loss, error: Option<String>| Row {
        point: *p,
        grid_points: grid.len(),
        scenario: grid.scenario,
        samples: grid.samples,
        method: grid.method,
        loss,
        mean_abs: None,
        lqr_ok: false,
        error,
        metrics: None,
    };
    let trained = match train_reusing(&cfg, reuse, &|| 0.0, &mut |_| {}) {
        Ok(t) => t,
        Err(e) => return (base(FAILED_LOSS, Some(e.to_string())), None),
    };
    let sim = SimConfig {
        params: Params::scenario(grid.scenario, p.tau),
        integrator: Integrator::Euler,
        dt: DT,
        steps: horizon(grid.scenario),
    };
    let ics = IcGenerator::for_scenario(grid.scenario);
    let ctrl = Controller::from_model(&trained.model);
    let mut sums = [0.0; 4];
    let mut count = 0usize;
    for seed in 0..3 {
        let t = closed_loop(&sim, &ctrl, ics.generate(seed));
        for z in &t.z {
            for j in 0..4 {
                sums[j] += z[j].abs();
            }
        }
        count += t.z.len();
    }
    let w = loss_weights(grid.scenario);
    let mean_abs = sums.map(|s| {
        let m = s / count as f64;
        if m.is_nan() {
            FAILED_LOSS
        } else {
            m
        }
    });
    let loss = (0..4).map(|j| (w[j] * mean_abs[j]).powi(2)).sum::<f64>().sqrt();
    let loss = if loss.is_finite() { loss } else { FAILED_LOSS };
    let metrics = (grid.trials > 0).then(|| crate::evaluate::stream(&sim, &trained.model, ics, 0, grid.trials as u64, |_| true).summary());
    let row = Row { loss, mean_abs: Some(mean_abs), lqr_ok: true, error: None, metrics, ..base(0.0, None) };
    (row, Some(trained.model))
}

/// Scores the given points (all cores natively), in the order given. Points that differ only
/// in ε form one task, run one after the other, so that each after the first keeps the data
/// and centres of the one before ([`Reuse`]); the rows are those of independent runs.
pub fn run(grid: &Grid, indices: &[usize], on_point: &(dyn Fn() + Sync)) -> Vec<Row> {
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut at: std::collections::HashMap<(u64, usize, u32), usize> = std::collections::HashMap::new();
    for (k, &i) in indices.iter().enumerate() {
        let p = grid.point(i);
        let g = *at.entry((p.tau.to_bits(), p.observables, p.seed)).or_insert_with(|| {
            groups.push(Vec::new());
            groups.len() - 1
        });
        groups[g].push(k);
    }
    // Keep every core busy: split the largest groups while there are fewer than two tasks a
    // thread (the evaluation trials, not the retrain, often dominate a point).
    while groups.len() < 2 * crate::par::threads() {
        let (g, len) = groups.iter().enumerate().map(|(g, v)| (g, v.len())).max_by_key(|&(g, len)| (len, std::cmp::Reverse(g))).unwrap_or((0, 0));
        if len < 2 {
            break;
        }
        let tail = groups[g].split_off(len / 2);
        groups.push(tail);
    }
    let scored = crate::par::map(&groups, |group| {
        let mut reuse = Reuse::default();
        group
            .iter()
            .map(|&k| {
                let r = score_reusing(grid, &grid.point(indices[k]), &mut reuse).0;
                on_point();
                (k, r)
            })
            .collect::<Vec<_>>()
    });
    let mut rows: Vec<Option<Row>> = vec![None; indices.len()];
    for (k, r) in scored.into_iter().flatten() {
        rows[k] = Some(r);
    }
    rows.into_iter().map(|r| r.expect("every point scored")).collect()
}
