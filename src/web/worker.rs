//! The worker's side of the protocol ([`super::protocol`]): what a web/js/worker.js instance keeps
//! between requests (the last data and centres, a split retrain waiting for its fit, fit parts
//! in transit) and the one function that answers a request.

use super::protocol::{FailedStage, Health, Reply, Request, Reused, SplitBy, Times, WebConfig, WebControl, HEALTH_TRIALS, MAX_TRIALS};
use crate::evaluate::PreparedLaw;
use crate::mpc::ControlLaw;
use crate::fit::{FitMethod, StreamQr};
use crate::kmeans::{KMeansResult, Partner, Split};
use crate::model::Model;
use crate::plant::{Integrator, Params, Scenario, DT};
use crate::pipeline::{Prepared, Reuse, Stage, TrainConfig, TrainError, Trained};
use std::cell::RefCell;
use wasm_bindgen::prelude::*;

thread_local! {
    /// What the next retrain of this worker may take over (see [`Reuse`]).
    static REUSE: RefCell<Reuse> = RefCell::new(Reuse::default());
    /// A split retrain waiting for its fit (`train` with `split`).
    static PENDING: RefCell<Option<Pending>> = const { RefCell::new(None) };
    /// This helper's last fit parts, for [`take_fit_parts`].
    static PARTS_OUT: RefCell<Vec<f64>> = const { RefCell::new(Vec::new()) };
    /// The helper's fit parts given by [`give_fit_parts`], for the next `fit-finish`.
    static PARTS_IN: RefCell<Option<Vec<f64>>> = const { RefCell::new(None) };
}

/// A retrain whose fit is split with a second worker: the observables and the chunks of the
/// regression this worker lifts (`0..split`); the helper lifts `split..chunks`.
struct Pending {
    id: u64,
    cfg: TrainConfig,
    prep: Prepared,
    local: Vec<StreamQr>,
    split: usize,
    chunks: usize,
    /// The law of the health check that follows the DARE.
    law: ControlLaw,
}

/// The fit parts of this worker's last `fit-parts` answer, as one array of
/// [`StreamQr::to_flat`] streams in chunk order (empty once taken). They travel as a
/// Float64Array, not JSON: at N = 500 000 and M = 50 they are 370 000 numbers.
#[wasm_bindgen]
pub fn take_fit_parts() -> Vec<f64> {
    PARTS_OUT.with(|p| std::mem::take(&mut *p.borrow_mut()))
}

/// Hands the helper's fit parts ([`take_fit_parts`] there) to this worker's next `fit-finish`.
#[wasm_bindgen]
pub fn give_fit_parts(parts: Vec<f64>) {
    PARTS_IN.with(|p| *p.borrow_mut() = Some(parts));
}

fn stage_name(s: Stage) -> &'static str {
    match s {
        Stage::Data => "data",
        Stage::Centers => "centres",
        Stage::Fit => "fit",
        Stage::Lqr => "lqr",
    }
}

/// Answers one request (JSON text in, JSON text out; see [`super::protocol`]). `clock()`
/// returns milliseconds; `progress(stage)` is called as each stage starts.
pub fn handle_request_with(request: &str, clock: &dyn Fn() -> f64, progress: &mut dyn FnMut(&str)) -> String {
    handle_request_split_with(request, clock, progress, None)
}

/// [`handle_request_with`], with the other side of a k-means split over two workers
/// ([`crate::kmeans::kmeans_split`]; in the page, a SharedArrayBuffer shared with the helper
/// worker): side 0 for a `train` with `kmeans_split`, side 1 for a `kmeans-part`.
pub fn handle_request_split_with(
    request: &str,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(&str),
    partner: Option<&mut dyn Partner>,
) -> String {
    let reply = match Request::parse(request) {
        Ok(req) => handle(req, clock, progress, partner),
        Err(failed) => failed,
    };
    reply.to_json()
}

/// Answers one request.
pub fn handle(req: Request, clock: &dyn Fn() -> f64, progress: &mut dyn FnMut(&str), mut partner: Option<&mut dyn Partner>) -> Reply {
    let id = req.id();
    let settings = |wc: &WebConfig| wc.to_train_config().map_err(|e| Reply::failed(id, FailedStage::Config, e));
    match req {
        Request::FitLocal { id } => fit_local(id),
        Request::FitFinish { id } => fit_finish(id, clock, progress),
        Request::Score { id, config, trials } => {
            let cfg = match settings(&config) {
                Ok(c) => c,
                Err(r) => return r,
            };
            // A score may replace the kept data: a split retrain still waiting for its fit
            // would then merge parts of other data, so it is given up (its finish is refused).
            PENDING.with(|p| *p.borrow_mut() = None);
            let trials = trials.unwrap_or(100);
            if !(1..=MAX_TRIALS).contains(&trials) {
                return Reply::failed(id, FailedStage::Config, format!("{trials} evaluation trials: use 1…{MAX_TRIALS}"));
            }
            let t0 = clock();
            let grid = crate::search::Grid::single(&cfg, trials);
            // Cells of one M in a row keep the data and centres (the panel queues ε fastest).
            let (row, model) = REUSE.with(|r| crate::search::score_reusing(&grid, &grid.point(0), &mut r.borrow_mut()));
            Reply::Scored { id, row: Box::new(row), model: model.map(|m| m.to_json()), ms: clock() - t0 }
        }
        Request::Prepare { id, config } => {
            let cfg = match settings(&config) {
                Ok(c) => c,
                Err(r) => return r,
            };
            match REUSE.with(|r| r.borrow_mut().ensure_data(&cfg)) {
                Ok(_) => Reply::Prepared { id },
                Err(e) => Reply::failed(id, FailedStage::Memory, e),
            }
        }
        Request::KmeansPart { id, config, split } => {
            let cfg = match settings(&config) {
                Ok(c) => c,
                Err(r) => return r,
            };
            let Some(partner) = partner else {
                return Reply::failed(id, FailedStage::Config, "a kmeans-part request needs the other side of the split");
            };
            let mut side = Split { side: 1, partner };
            REUSE.with(|r| {
                let mut r = r.borrow_mut();
                let km = match r.cluster_side(&cfg, &mut side) {
                    Ok(km) => km,
                    Err(e) => return Reply::failed(id, FailedStage::Centres, e),
                };
                if !split {
                    return Reply::KmeansDone { id };
                }
                // The fit split too: this side has the data and the centres (side 0's, bit for
                // bit), so it lifts the second half of the fit's chunks at once, as `fit-part`
                // does with the same split point (`fit-split`'s lo).
                let pairs = r.pairs().expect("cluster_side keeps the data");
                let chunks = crate::fit::chunk_count(pairs);
                fit_parts_reply(id, &cfg, pairs, &km, chunks.div_ceil(2)..chunks)
            })
        }
        Request::FitPart { id, config, centres, lo, hi } => {
            let cfg = match settings(&config) {
                Ok(c) => c,
                Err(r) => return r,
            };
            REUSE.with(|r| {
                let mut r = r.borrow_mut();
                if let Err(e) = r.ensure_data(&cfg) {
                    return Reply::failed(id, FailedStage::Memory, e);
                }
                let pairs = r.pairs().expect("ensure_data keeps the data");
                let d = centres.first().map_or(0, Vec::len);
                let d_want = 5 - usize::from(cfg.nox);
                if centres.len() != cfg.observables || d != d_want || centres.iter().any(|c| c.len() != d) || hi > crate::fit::chunk_count(pairs) || lo > hi {
                    return Reply::failed(id, FailedStage::Config, "a fit-part request with malformed centres or chunk range");
                }
                let km = KMeansResult { centers: centres.concat(), d, iterations: 0, converged: true, reseeds: 0 };
                fit_parts_reply(id, &cfg, pairs, &km, lo..hi)
            })
        }
        Request::Check { id, model, scenario, control, first, trials } => {
            let checked = (|| -> Result<Checked, String> {
                let trials = trials.unwrap_or(HEALTH_TRIALS);
                if !(1..=MAX_TRIALS).contains(&trials) {
                    return Err(format!("{trials} health trials: use 1…{MAX_TRIALS}"));
                }
                let model = Model::from_json(&model).map_err(|e| e.to_string())?;
                let scenario: Scenario = scenario.parse()?;
                health_of(&model, scenario, control.to_law()?, first, trials, clock)
            })();
            match checked {
                Ok(c) => Reply::Checked { id, health: c.health, lqr_cost_sum: c.lqr_cost_sum, mpc: c.mpc.map(Box::new) },
                Err(e) => Reply::failed(id, FailedStage::Config, e),
            }
        }
        Request::Train { id, config, fresh, split, kmeans_split, control, .. } => {
            let cfg = match settings(&config) {
                Ok(c) => c,
                Err(r) => return r,
            };
            let law = match control.as_ref().map(WebControl::to_law).transpose() {
                Ok(l) => l.unwrap_or(ControlLaw::Lqr),
                Err(e) => return Reply::failed(id, FailedStage::Config, e),
            };
            // A retrain may replace the kept data: a split retrain still waiting for its fit is
            // given up (see `score`).
            PENDING.with(|p| *p.borrow_mut() = None);
            let mut prog = |s: Stage| progress(stage_name(s));
            let kmeans_split = kmeans_split == Some(true);
            if split == Some(true) {
                // Data and centres here; the fit's chunks are split with the helper.
                let prepared = REUSE.with(|r| {
                    let mut r = r.borrow_mut();
                    if fresh {
                        r.clear();
                    }
                    let mut side = kmeans_side0(kmeans_split, &mut partner);
                    crate::pipeline::prepare_split(&cfg, &mut r, clock, &mut prog, side.as_mut()).map(|prep| (prep, crate::fit::chunk_count(r.pairs().unwrap())))
                });
                return match prepared {
                    Ok((prep, chunks)) => {
                        let centres = prep.kmeans.rows();
                        let kmeans_split = split_by(&prep.kmeans_split);
                        let lo = chunks.div_ceil(2);
                        PENDING.with(|p| *p.borrow_mut() = Some(Pending { id, cfg, prep, local: Vec::new(), split: lo, chunks, law }));
                        Reply::FitSplit { id, centres, lo, hi: chunks, kmeans_split }
                    }
                    Err(e) => trained_reply(id, Err(e), None, (cfg.scenario, law), clock),
                };
            }
            // The worker keeps the last retrain's data and centres: a slider that moves only ε
            // (or the kernel, ridge, centring) retrains the fit and the DARE alone.
            let result = REUSE.with(|r| {
                let mut r = r.borrow_mut();
                if fresh {
                    r.clear();
                }
                let mut side = kmeans_side0(kmeans_split, &mut partner);
                let prep = crate::pipeline::prepare_split(&cfg, &mut r, clock, &mut prog, side.as_mut())?;
                let kmeans_split = prep.kmeans_split.clone();
                let pairs = r.pairs().expect("prepare_split keeps the data");
                let qr = crate::fit::accumulate(&prep.obs, pairs, cfg.method == FitMethod::Dmdc);
                crate::pipeline::finish(&cfg, prep, pairs, qr, clock, &mut prog).map(|t| (t, kmeans_split))
            });
            match result {
                Ok((t, split)) => trained_reply(id, Ok(t), split, (cfg.scenario, law), clock),
                Err(e) => trained_reply(id, Err(e), None, (cfg.scenario, law), clock),
            }
        }
    }
}

/// The pending split retrain `id`, or the reply that refuses a request for it.
fn with_pending<T>(id: u64, f: impl FnOnce(&mut Option<Pending>, &crate::data::Pairs) -> T) -> Result<T, Reply> {
    PENDING.with(|p| {
        let mut p = p.borrow_mut();
        if p.as_ref().is_none_or(|j| j.id != id) {
            return Err(Reply::failed(id, FailedStage::Fit, format!("no split retrain {id} is waiting for its fit")));
        }
        REUSE.with(|r| {
            let r = r.borrow();
            let pairs = r.pairs().expect("a pending retrain keeps its data");
            Ok(f(&mut p, pairs))
        })
    })
}

/// `fit-local`: this worker's chunks of the split fit.
fn fit_local(id: u64) -> Reply {
    with_pending(id, |p, pairs| {
        let job = p.as_mut().expect("checked by with_pending");
        let with_u = job.cfg.method == FitMethod::Dmdc;
        job.local = crate::fit::accumulate_part(&job.prep.obs, pairs, with_u, 0..job.split);
        Reply::FitLocalDone { id }
    })
    .unwrap_or_else(|r| r)
}

/// `fit-finish`: both halves merged in chunk order, then the DARE.
fn fit_finish(id: u64, clock: &dyn Fn() -> f64, progress: &mut dyn FnMut(&str)) -> Reply {
    with_pending(id, |p, pairs| {
        let job = p.take().expect("checked by with_pending");
        let with_u = job.cfg.method == FitMethod::Dmdc;
        let mut parts = job.local;
        let remote = match PARTS_IN.with(|g| g.borrow_mut().take()) {
            Some(flat) => StreamQr::many_from_flat(&flat),
            None => Ok(Vec::new()),
        };
        // The helper's parts must be those of chunks split..chunks of these data: the same
        // widths, and the samples those chunks hold.
        let want = StreamQr::new_for(&job.prep.obs, with_u);
        let held = pairs.len() - (job.split * crate::fit::CHUNK).min(pairs.len());
        let fits = |v: &Vec<StreamQr>| {
            v.len() == job.chunks - job.split
                && v.iter().all(|s| (s.p, s.q) == (want.p, want.q))
                && v.iter().map(|s| s.samples).sum::<usize>() == held
        };
        let remote = match remote {
            Ok(v) if fits(&v) => v,
            // The helper did not answer (or answered nonsense): lift its chunks here.
            _ => crate::fit::accumulate_part(&job.prep.obs, pairs, with_u, job.split..job.chunks),
        };
        if parts.len() != job.split {
            parts = crate::fit::accumulate_part(&job.prep.obs, pairs, with_u, 0..job.split);
        }
        parts.extend(remote);
        let qr = crate::fit::merge_parts(&job.prep.obs, with_u, parts);
        let mut prog = |s: Stage| progress(stage_name(s));
        let split = job.prep.kmeans_split.clone();
        trained_reply(id, crate::pipeline::finish(&job.cfg, job.prep, pairs, qr, clock, &mut prog), split, (job.cfg.scenario, job.law), clock)
    })
    .unwrap_or_else(|r| r)
}

/// A helper's half of a split fit: the regression of chunks `range` of `pairs` with the
/// observables of centres `km`, as `fit-parts` with the parts kept for [`take_fit_parts`].
fn fit_parts_reply(id: u64, cfg: &TrainConfig, pairs: &crate::data::Pairs, km: &KMeansResult, range: std::ops::Range<usize>) -> Reply {
    match crate::pipeline::observables_for(cfg, pairs, km) {
        Ok((obs, _)) => {
            let mut parts = crate::fit::accumulate_part(&obs, pairs, cfg.method == FitMethod::Dmdc, range);
            let flat: Vec<f64> = parts.iter_mut().flat_map(StreamQr::to_flat).collect();
            PARTS_OUT.with(|p| *p.borrow_mut() = flat);
            Reply::FitParts { id, count: parts.len() }
        }
        Err(e) => Reply::failed(id, FailedStage::Fit, e.to_string()),
    }
}

/// Side 0 of a k-means split with `partner`, when the request asks for one and has it.
fn kmeans_side0<'a>(wanted: bool, partner: &'a mut Option<&mut dyn Partner>) -> Option<Split<'a>> {
    match partner {
        Some(p) if wanted => Some(Split { side: 0, partner: &mut **p }),
        _ => None,
    }
}

fn split_by(split: &Option<Result<(), String>>) -> Option<SplitBy> {
    split.as_ref().map(|r| if r.is_ok() { SplitBy::Helper } else { SplitBy::Alone })
}

/// The `trained`, `failed` or `cancelled` answer to a retrain; `check`: the scenario and law of
/// the health check.
fn trained_reply(id: u64, result: Result<Trained, TrainError>, kmeans_split: Option<Result<(), String>>, check: (Scenario, ControlLaw), clock: &dyn Fn() -> f64) -> Reply {
    match result {
        Ok(t) => Reply::Trained(Box::new(super::protocol::Trained {
            // An MPC that cannot be built for this model: the lab runs the LQR (src/web/law.rs).
            health: health(&t.model, check.0, check.1, clock).or_else(|_| health(&t.model, check.0, ControlLaw::Lqr, clock)).expect("the LQR's health needs no MPC"),
            id,
            model: t.model.to_json(),
            times: Times {
                data_ms: t.times.data_ms,
                centres_ms: t.times.centers_ms,
                fit_ms: t.times.fit_ms,
                lqr_ms: t.times.lqr_ms,
                total_ms: t.times.total_ms,
            },
            radius: t.lqr.closed_loop_radius,
            residual: t.lqr.residual,
            kmeans_iterations: t.kmeans.iterations,
            warnings: t.warnings,
            reused: Reused { data: t.reused.data, centres: t.reused.centers },
            kmeans_split: split_by(&kmeans_split),
            kmeans_split_error: kmeans_split.and_then(Result::err),
            split: None,
            swap_wait_ms: None,
            swap_sleeps: None,
            helper: None,
        })),
        // Stopped by the page (a newer request): not a failure, the page starts the new job.
        Err(TrainError::Cancelled) => Reply::Cancelled { id },
        Err(e) => {
            let stage = match &e {
                TrainError::Config(_) => FailedStage::Config,
                TrainError::Centers(_) => FailedStage::Centres,
                TrainError::Fit(_) => FailedStage::Fit,
                TrainError::Lqr(_) => FailedStage::Lqr,
                TrainError::Memory(_) => FailedStage::Memory,
                TrainError::Cancelled => unreachable!("answered above"),
            };
            Reply::failed(id, stage, e.to_string())
        }
    }
}

/// The other side of a k-means split as a JS function `(mine: Float64Array) => Float64Array
/// | null` (web/js/worker.js: through a SharedArrayBuffer; null or a throw when the other
/// worker is gone or too slow).
struct JsPartner<'a>(&'a js_sys::Function);

impl Partner for JsPartner<'_> {
    fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String> {
        match self.0.call1(&JsValue::NULL, &js_sys::Float64Array::from(mine)) {
            Ok(v) => match v.dyn_into::<js_sys::Float64Array>() {
                Ok(a) => Ok(a.to_vec()),
                Err(_) => Err("the other worker of the k-means split did not answer in time".into()),
            },
            Err(e) => Err(format!("the k-means swap failed: {}", e.as_string().unwrap_or_else(|| format!("{e:?}")))),
        }
    }
}

/// Samples of a [`health`] trial: 6 s, the walls scenario's t_f (docs/method.md §10), for every
/// scenario. The 12 s of the canonical and walls-spring batches would double the check's time
/// (docs/performance.md); a loop that has not settled to MSE < 1 within 6 s is not one to call
/// healthy.
pub const HEALTH_STEPS: usize = 600;

/// The closed-loop health of `model` under `law` on the lab's plant for `scenario`
/// ([`Health`]): the scenario's IC generator, [`HEALTH_STEPS`] samples, the MSE < 1 criterion of
/// §11, through the batch runner of `cck evaluate`. Err: the law's MPC cannot be built for this
/// model.
pub fn health(model: &Model, scenario: Scenario, law: ControlLaw, clock: &dyn Fn() -> f64) -> Result<Health, String> {
    health_of(model, scenario, law, 0, HEALTH_TRIALS, clock).map(|c| c.health)
}

/// A [`health`] check with what `cck evaluate` also reports of the same trials.
struct Checked {
    health: Health,
    lqr_cost_sum: f64,
    mpc: Option<crate::mpc::MpcStats>,
}

/// [`health`] over the starts `first … first + trials − 1`.
fn health_of(model: &Model, scenario: Scenario, law: ControlLaw, first: u32, trials: usize, clock: &dyn Fn() -> f64) -> Result<Checked, String> {
    let t0 = clock();
    let steps = HEALTH_STEPS;
    let sim = crate::closed_loop::SimConfig { params: Params::scenario(scenario, model.tau), integrator: Integrator::Euler, dt: DT, steps };
    let ics = crate::rng::IcGenerator::for_scenario(scenario);
    let prepared = PreparedLaw::new(model, law).map_err(|e| e.to_string())?;
    let (tally, mpc) = crate::evaluate::stream_law(&sim, model, &prepared, &|| 0.0, ics, first, trials as u64, |_| true);
    let s = tally.summary();
    let held = (s.frac_mse_below_1 * s.trials as f64).round() as usize;
    let health = Health { law, trials: s.trials, held, finite: s.finite, seconds: steps as f64 * DT, ms: clock() - t0 };
    Ok(Checked { health, lqr_cost_sum: s.lqr_cost_sum, mpc })
}

/// [`health`] for a model the page loads itself (a preset, an imported file), or after the law
/// changed: the model JSON, the scenario it runs in and the law as a [`WebControl`] JSON (empty:
/// the LQR); answers the [`Health`] as JSON, or `{"error": …}`. The page calls it for the LQRs
/// only; an MPC's check takes seconds and goes to a worker (`check`).
#[wasm_bindgen]
pub fn closed_loop_health(model_json: &str, scenario: &str, control_json: &str, clock: &js_sys::Function) -> String {
    let run = || -> Result<Health, String> {
        let model = Model::from_json(model_json).map_err(|e| e.to_string())?;
        let scenario: Scenario = scenario.parse()?;
        let law = if control_json.trim().is_empty() {
            ControlLaw::Lqr
        } else {
            serde_json::from_str::<WebControl>(control_json).map_err(|e| format!("malformed control: {e}"))?.to_law()?
        };
        let clock_fn = || clock.call0(&JsValue::NULL).ok().and_then(|v| v.as_f64()).unwrap_or(0.0);
        health(&model, scenario, law, &clock_fn)
    };
    match run() {
        Ok(h) => serde_json::to_string(&h).expect("a health serialises"),
        Err(e) => serde_json::json!({ "error": e }).to_string(),
    }
}

/// A JS `() => number` clock and `(stage) => void` progress callback as Rust closures.
fn js_callbacks<'a>(clock: &'a js_sys::Function, progress: &'a js_sys::Function) -> (impl Fn() -> f64 + 'a, impl FnMut(&str) + 'a) {
    let clock_fn = move || clock.call0(&JsValue::NULL).ok().and_then(|v| v.as_f64()).unwrap_or(0.0);
    let prog = move |s: &str| {
        let _ = progress.call1(&JsValue::NULL, &JsValue::from_str(s));
    };
    (clock_fn, prog)
}

/// The worker's entry point: [`handle_request_with`] with JS callbacks
/// (`clock = () => performance.now()`, `progress = stage => postMessage(…)`).
#[wasm_bindgen]
pub fn handle_request(request: &str, clock: &js_sys::Function, progress: &js_sys::Function) -> String {
    let (clock_fn, mut prog) = js_callbacks(clock, progress);
    handle_request_with(request, &clock_fn, &mut prog)
}

/// [`handle_request`] with the other side of a k-means split: `exchange(mine)` hands this
/// worker's values to the other worker and returns the other's.
#[wasm_bindgen]
pub fn handle_request_split(request: &str, clock: &js_sys::Function, progress: &js_sys::Function, exchange: &js_sys::Function) -> String {
    let (clock_fn, mut prog) = js_callbacks(clock, progress);
    let mut partner = JsPartner(exchange);
    handle_request_split_with(request, &clock_fn, &mut prog, Some(&mut partner))
}

/// Whether the retrain `request` asks for would run a k-means here (false when it takes over
/// the kept centres, or the request is not a valid retrain): the worker splits only those.
#[wasm_bindgen]
pub fn runs_kmeans(request: &str) -> bool {
    let Ok(Request::Train { config, fresh, .. }) = Request::parse(request) else { return false };
    let Ok(cfg) = config.to_train_config() else { return false };
    fresh || !REUSE.with(|r| r.borrow().keeps_centers(&cfg))
}

/// The page's cancellation check for this worker's retrains (`crate::cancel`): `stale()` is
/// called before each stage, k-means pass and fit chunk, and a truthy answer stops the running
/// retrain, which then answers `cancelled`. web/js/worker.js installs one that reads the page's
/// flag in a SharedArrayBuffer; `undefined` or `null` removes it.
#[wasm_bindgen]
pub fn set_cancel_check(stale: Option<js_sys::Function>) {
    crate::cancel::set_hook(stale.map(|f| {
        std::rc::Rc::new(move || f.call0(&JsValue::NULL).is_ok_and(|v| v.is_truthy())) as std::rc::Rc<dyn Fn() -> bool>
    }));
}
