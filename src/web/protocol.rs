//! The worker protocol: what the page and its workers say to each other, in one place.
//!
//! Every message is a JSON object whose `"type"` names it (one [`Request`] or [`Reply`]
//! variant, kebab-case: `"fit-part"`); field names are the variants' field names. web/js/protocol.js
//! builds the requests, web/js/worker.js passes them to [`super::worker::handle_request`] and adds
//! the fields marked "worker.js" below; no other file describes the protocol.
//!
//! The lab (web/js/app.js) sends `train`, one job at a time, to its retrain worker, which answers
//! `progress` as each stage starts, then `trained`, `failed` or `cancelled`, and `memory` after
//! each job. The worker keeps its last data and centres and takes them over when only ε, the
//! kernel, the ridge or the centring changed (`fresh` recomputes every stage). The search panel
//! (web/js/search.js) sends `score` to a pool of the same worker.
//!
//! Two messages are objects, not JSON text, as they carry what JSON cannot: `{type: "module",
//! module}` (the page's compiled `WebAssembly.Module`, first; without it the worker compiles
//! the core itself) and `{type: "cancel-buffer", sab}` (a SharedArrayBuffer, cross-origin
//! isolated pages only: the page stores the id of the newest stale job in its first Int32, the
//! worker's [`super::worker::set_cancel_check`] hook reads it before each stage, k-means pass
//! and fit chunk ([`crate::cancel`]) and that job answers `cancelled`, keeping the worker, its
//! data and its centres).
//!
//! **Splits with a helper worker** (a second copy of worker.js that the retrain worker starts;
//! web/js/worker.js says when). The fit: `train` with `split: true` runs the data and the
//! centres and answers `fit-split` (the centres and the helper's chunk range `lo..hi`); the
//! helper, which made the same data meanwhile (`prepare`), gets `fit-part` and answers
//! `fit-parts`, whose numbers [`super::worker::take_fit_parts`] gives as a Float64Array (sent
//! beside the text: JSON took 0.4 s for them at N = 500 000, M = 50); meanwhile `fit-local` lifts
//! chunks `0..lo` here, and `fit-finish` merges both in chunk order (the helper's parts as given
//! by [`super::worker::give_fit_parts`]; none, or parts that do not fit: this worker lifts those
//! chunks too) and answers as `train` does, with the same model bit for bit. The k-means:
//! `train` with `kmeans_split: true` runs its k-means (if it runs one) as side 0 of
//! [`crate::kmeans::kmeans_split`] with the helper, which gets `{type: "kmeans-part", sab,
//! request}` (an object: the swap SharedArrayBuffer, and `request` the [`Request::KmeansPart`]
//! text) and runs side 1 on its own copy of the data, answering `kmeans-done`, or, with
//! `split: true`, going on with the second half of the fit at once (`fit-parts`).

use crate::fit::FitMethod;
use crate::mpc::ControlLaw;
use crate::pipeline::TrainConfig;
use crate::plant::Scenario;
use serde::{Deserialize, Serialize};

/// Largest N the page accepts (memory and time in a browser tab).
pub const MAX_SAMPLES: usize = 500_000;
/// Largest M the page accepts.
pub const MAX_OBSERVABLES: usize = 60;
/// Most evaluation trials a `score` request may ask for (the authors' protocol uses 1000).
pub const MAX_TRIALS: usize = 1000;

/// The retrain settings the page sends (the paper's pipeline for everything else).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct WebConfig {
    pub scenario: String,
    pub tau: f64,
    pub observables: usize,
    pub dilation: f64,
    pub samples: usize,
    pub seed: u32,
    #[serde(default = "default_method")]
    pub method: String,
    /// Scale the states before clustering and lifting (beyond the paper; off by default).
    #[serde(default)]
    pub scale_states: bool,
    /// Cluster the centres on the first `kmeans_sample` samples only (0 = all, the authors').
    #[serde(default)]
    pub kmeans_sample: usize,
}

fn default_method() -> String {
    "cck".into()
}

impl WebConfig {
    pub fn to_train_config(&self) -> Result<TrainConfig, String> {
        let scenario: Scenario = self.scenario.parse()?;
        let method: FitMethod = self.method.parse()?;
        if self.observables > MAX_OBSERVABLES {
            return Err(format!(
                "M = {} observables is too many for the browser: use at most {MAX_OBSERVABLES}",
                self.observables
            ));
        }
        if self.samples > MAX_SAMPLES {
            return Err(format!(
                "N = {} samples is too many for the browser: use at most {MAX_SAMPLES}",
                self.samples
            ));
        }
        if !self.tau.is_finite() {
            return Err("T must be a number".into());
        }
        let mut cfg = TrainConfig::paper(
            scenario,
            self.tau,
            self.observables,
            self.dilation,
            self.samples,
            self.seed,
        );
        cfg.method = method;
        cfg.scale_states = self.scale_states;
        cfg.kmeans_sample = self.kmeans_sample;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// The control law the lab runs (docs/method.md §16), for the closed-loop health check:
/// `controller` "lqr" (clipped to ±`u_max` when given) or "mpc" with `horizon` samples (absent:
/// 30) and the bounds `u_max`, `f_max` (N; absent or null: no bound).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct WebControl {
    pub controller: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub horizon: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub u_max: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f_max: Option<f64>,
}

impl WebControl {
    /// The law, or why these settings are not allowed (the message names the setting).
    pub fn to_law(&self) -> Result<ControlLaw, String> {
        let none = f64::INFINITY;
        if self.u_max.is_some_and(|v| !(v.is_finite() && v > 0.0)) || self.f_max.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
            return Err("a bound must be a finite number > 0 (N), or absent for none".into());
        }
        super::law::LiveLaw::parse(&self.controller, self.horizon.unwrap_or(0), self.u_max.unwrap_or(none), self.f_max.unwrap_or(none))
    }
}

/// A request to a worker. `id` names the job; its replies carry it back.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Request {
    /// Retrain: data → centres → fit → DARE. Answers [`Reply::Trained`], [`Reply::Failed`] or
    /// [`Reply::Cancelled`] (with `split`: [`Reply::FitSplit`]).
    Train {
        id: u64,
        config: WebConfig,
        /// Retrain every stage, ignoring (and then replacing) what the last retrain left.
        #[serde(default)]
        fresh: bool,
        /// Stop after the centres: the fit is split with the helper (`fit-local`, `fit-finish`).
        /// worker.js: `false` keeps the whole retrain in this worker.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        split: Option<bool>,
        /// Run the k-means as side 0 of a split with the helper. worker.js: `true` forces the
        /// split, `false` forbids it (benchmarks and tests; unasked, the worker decides).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        kmeans_split: Option<bool>,
        /// worker.js: `false` keeps the fit in this worker after a k-means split.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        fit_split: Option<bool>,
        /// worker.js (benchmarks): how long a side spins before it sleeps in `Atomics.wait`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        swap_spins: Option<u32>,
        /// worker.js, test builds only (the core exports its test hooks): `"crash"` (the worker
        /// throws instead of training), `"helper-lost"`, `"kmeans-helper-silent"`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        debug: Option<String>,
        /// The law the health check runs the new model under (absent: the LQR).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        control: Option<WebControl>,
    },
    /// The closed-loop health of `model` (model JSON) in `scenario` under `control`, over the
    /// starts `first … first + trials − 1` (default 0 and [`HEALTH_TRIALS`]): the lab's check of
    /// an MPC, a few starts a request so that it reports as it goes (an MPC's steps cost up to
    /// milliseconds each: docs/performance.md). Answers [`Reply::Checked`] or [`Reply::Failed`]
    /// (stage `config`).
    Check {
        id: u64,
        model: String,
        scenario: String,
        control: WebControl,
        #[serde(default)]
        first: u32,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        trials: Option<usize>,
    },
    /// One search cell: `config` trained and scored as one `cck search` grid point over
    /// `trials` evaluation trials (1…[`MAX_TRIALS`], default 100). Answers [`Reply::Scored`].
    Score {
        id: u64,
        config: WebConfig,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        trials: Option<usize>,
    },
    /// The helper: make (or keep) the data for `config` ahead of a `fit-part`. Answers
    /// [`Reply::Prepared`].
    Prepare {
        #[serde(default)]
        id: u64,
        config: WebConfig,
    },
    /// The helper: the regression of chunks `lo..hi` with these centres (one row a centre) on
    /// its data for `config`. Answers [`Reply::FitParts`].
    FitPart { id: u64, config: WebConfig, centres: Vec<Vec<f64>>, lo: usize, hi: usize },
    /// Lift this worker's chunks of the split fit of job `id`. Answers [`Reply::FitLocalDone`].
    FitLocal { id: u64 },
    /// Merge both halves of the split fit of job `id` and finish the retrain. Answers as `train`.
    FitFinish { id: u64 },
    /// The helper: side 1 of a k-means split on its data for `config`; with `split`, then the
    /// second half of the fit's chunks. Answers [`Reply::KmeansDone`] or [`Reply::FitParts`].
    KmeansPart {
        id: u64,
        config: WebConfig,
        #[serde(default)]
        split: bool,
    },
}

impl Request {
    /// The request in `text`, or the `failed` reply (stage `config`) that says what is wrong
    /// with it, under its id where one can be read.
    pub fn parse(text: &str) -> Result<Request, Reply> {
        serde_json::from_str(text).map_err(|e| {
            #[derive(Deserialize)]
            struct Id {
                id: u64,
            }
            let id = serde_json::from_str::<Id>(text).map_or(0, |r| r.id);
            Reply::failed(id, FailedStage::Config, format!("malformed request: {e}"))
        })
    }

    pub fn id(&self) -> u64 {
        match self {
            Request::Train { id, .. }
            | Request::Score { id, .. }
            | Request::Prepare { id, .. }
            | Request::FitPart { id, .. }
            | Request::FitLocal { id }
            | Request::FitFinish { id }
            | Request::KmeansPart { id, .. }
            | Request::Check { id, .. } => *id,
        }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a request serialises")
    }
}

/// A worker's answer: the core's, and the last three from worker.js itself.
#[derive(Clone, Debug, Serialize, PartialEq)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Reply {
    /// A retrained model (the project's model JSON) and how it went.
    Trained(Box<Trained>),
    /// A request that failed, at `stage`, with a message for the user.
    Failed { id: u64, stage: FailedStage, message: String },
    /// Job `id` was flagged stale and stopped at a check ([`crate::cancel`]).
    Cancelled { id: u64 },
    /// A search cell: the row `cck search` writes for it and its model (null when the
    /// training failed: the row's `lqr_ok` is false and its `error` says why), and the time it
    /// took by the worker's clock (ms).
    Scored { id: u64, row: Box<crate::search::Row>, model: Option<String>, ms: f64 },
    /// The helper has the data for a coming `fit-part`.
    Prepared { id: u64 },
    /// The answer to [`Request::Check`]: the health, the trials' summed LQR cost (as `cck
    /// evaluate`'s `lqr_cost_sum`) and, for the MPC, its step counts.
    Checked {
        id: u64,
        health: Health,
        lqr_cost_sum: f64,
        #[serde(skip_serializing_if = "Option::is_none")]
        mpc: Option<Box<crate::mpc::MpcStats>>,
    },
    /// A split retrain waits for its fit: the centres (one row a centre) and the helper's
    /// chunks `lo..hi`; `kmeans_split` as in [`Trained`].
    FitSplit {
        id: u64,
        centres: Vec<Vec<f64>>,
        lo: usize,
        hi: usize,
        #[serde(skip_serializing_if = "Option::is_none")]
        kmeans_split: Option<SplitBy>,
    },
    /// The helper's regression parts: `count` streams, taken by
    /// [`super::worker::take_fit_parts`] (worker.js sends them beside this text as `parts`).
    FitParts { id: u64, count: usize },
    /// This worker's chunks of a split fit are lifted.
    FitLocalDone { id: u64 },
    /// The helper's side of a k-means split is done (its centres are side 0's).
    KmeansDone { id: u64 },
    /// worker.js: job `id` starts `stage` (data, centres, fit, lqr) at `t` ms (its clock).
    Progress { id: u64, stage: String, t: f64 },
    /// worker.js, after each job: the bytes of the worker's wasm memory (the soak test).
    Memory { bytes: u64 },
    /// worker.js, once started.
    Hello,
}

/// The fields of [`Reply::Trained`].
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Trained {
    pub id: u64,
    /// The model, as the project's model JSON text.
    pub model: String,
    pub times: Times,
    /// Spectral radius of A − BK.
    pub radius: f64,
    /// The DARE's relative residual.
    pub residual: f64,
    pub kmeans_iterations: usize,
    /// What the user should know although the retrain succeeded, each with its remedy.
    pub warnings: Vec<String>,
    /// The controller on the true plant right after its DARE ([`super::worker::health`]).
    pub health: Health,
    /// The stages taken over from the worker's last retrain.
    pub reused: Reused,
    /// Who ran the k-means with this worker: `"helper"` (split), `"alone"` (the split failed,
    /// same centres; `kmeans_split_error` says why); absent without a split.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kmeans_split: Option<SplitBy>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub kmeans_split_error: Option<String>,
    /// worker.js: who lifted the second half of a split fit's chunks.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub split: Option<SplitBy>,
    /// worker.js: how long this worker waited for the helper at the k-means swaps (ms), and
    /// how many of the waits slept in `Atomics.wait`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub swap_wait_ms: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub swap_sleeps: Option<u32>,
    /// worker.js (benchmarks): the helper's side, as its `fit-parts` or `kmeans-done` reply
    /// carried it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub helper: Option<HelperTimes>,
}

/// Closed-loop health (docs/method.md §10–§11): the controller run on the true plant (the
/// lab's: the scenario at the model's T, Euler) from `trials` starts of the scenario's IC
/// generator (seeds 0…trials−1, or a `check` request's range), each over `seconds`; `held` of them end with a
/// full-state MSE < 1 (§11's criterion), `finite` stay finite. `ms` is the time it took.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Health {
    /// The law the trials ran under.
    #[serde(default = "lqr_law")]
    pub law: ControlLaw,
    pub trials: usize,
    pub held: usize,
    pub finite: usize,
    /// The length of each trial (s).
    pub seconds: f64,
    pub ms: f64,
}

fn lqr_law() -> ControlLaw {
    ControlLaw::Lqr
}

/// Starts of a [`Health`] check.
pub const HEALTH_TRIALS: usize = 20;

/// worker.js: how a helper's side of a split went (ms): how late its request arrived, how long
/// it took, how long it waited at the swaps.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct HelperTimes {
    pub arrived_ms: f64,
    pub ms: f64,
    pub swap_wait_ms: f64,
}

/// Milliseconds per stage, by the worker's clock.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Times {
    pub data_ms: f64,
    pub centres_ms: f64,
    pub fit_ms: f64,
    pub lqr_ms: f64,
    pub total_ms: f64,
}

/// The stages a retrain took over from the last one.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Reused {
    pub data: bool,
    pub centres: bool,
}

/// Who did the helper's half of a split.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum SplitBy {
    Helper,
    Alone,
}

/// Where a request failed.
#[derive(Clone, Copy, Debug, Serialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum FailedStage {
    /// The request or its setting (limits, the pipeline's rules).
    Config,
    Centres,
    Fit,
    Lqr,
    /// The setting needs more memory than a worker has ([`crate::memory`]).
    Memory,
    /// worker.js: the core did not load or stopped (a panic), or the worker died.
    Worker,
}

impl Reply {
    pub fn failed(id: u64, stage: FailedStage, message: impl Into<String>) -> Reply {
        Reply::Failed { id, stage, message: message.into() }
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a reply serialises")
    }
}
