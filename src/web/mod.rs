//! wasm-bindgen glue for the browser lab: the live simulation ([`Lab`]), the renderer
//! ([`Renderer`]) and the worker's retrain entry point ([`handle_request`]). All the numerics
//! are the core's; this layer only owns state and converts to and from JS values.

use crate::closed_loop::Controller;
use crate::fit::FitMethod;
use crate::metrics::eigenvalues;
use crate::model::Model;
use crate::pipeline::{Prepared, Reuse, Stage, TrainConfig, Trained};

thread_local! {
    /// What the next retrain of this worker may take over (see [`Reuse`]).
    static REUSE: std::cell::RefCell<Reuse> = std::cell::RefCell::new(Reuse::default());
    /// A split retrain waiting for its fit (`"split": true`, see [`handle_request_with`]).
    static PENDING: std::cell::RefCell<Option<Pending>> = const { std::cell::RefCell::new(None) };
    /// This helper's last fit parts, for [`take_fit_parts`].
    static PARTS_OUT: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
    /// The helper's fit parts given by [`give_fit_parts`], for the next `fit-finish`.
    static PARTS_IN: std::cell::RefCell<Option<Vec<f64>>> = const { std::cell::RefCell::new(None) };
}

/// The fit parts of this worker's last `fit-parts` answer, as one array of
/// [`StreamQr::to_flat`](crate::fit::StreamQr::to_flat) streams in chunk order (empty once
/// taken). They travel as a Float64Array, not JSON: at N = 500 000 and M = 50 they are 370 000
/// numbers, which JSON took about 0.4 s to write, read, write again and read back in Rust.
#[wasm_bindgen]
pub fn take_fit_parts() -> Vec<f64> {
    PARTS_OUT.with(|p| std::mem::take(&mut *p.borrow_mut()))
}

/// Hands the helper's fit parts ([`take_fit_parts`] there) to this worker's next `fit-finish`.
#[wasm_bindgen]
pub fn give_fit_parts(parts: Vec<f64>) {
    PARTS_IN.with(|p| *p.borrow_mut() = Some(parts));
}

/// A retrain whose fit is split with a second worker: the observables and the chunks of the
/// regression this worker lifts (`0..split`); the helper lifts `split..chunks`.
struct Pending {
    id: u64,
    cfg: TrainConfig,
    prep: Prepared,
    local: Vec<crate::fit::StreamQr>,
    split: usize,
    chunks: usize,
}
use crate::plant::{contact, step, tip_x, Integrator, Params, Scenario, State, DT};
use crate::render::scene::{self, SceneState, View};
use crate::render::{backend_name, instance_descriptor, Gpu};
use crate::rng::IcGenerator;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::collections::VecDeque;
use wasm_bindgen::prelude::*;

#[cfg(test)]
mod tests;

thread_local! {
    /// The message of the last panic, for the page to show (the console gets it too).
    static LAST_PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Installs the panic hook: a panic shows in the console with its message and location
/// (console_error_panic_hook) and is kept for [`last_panic`], so that the page can say what
/// happened instead of stopping silently.
#[wasm_bindgen(start)]
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        console_error_panic_hook::hook(info);
        let msg = info.to_string();
        LAST_PANIC.with(|p| *p.borrow_mut() = msg);
    }));
}

/// The message of the last panic in this wasm instance ("" if none). After a panic the
/// instance's objects may be left borrowed: the page stops using them and says so.
#[wasm_bindgen]
pub fn last_panic() -> String {
    LAST_PANIC.with(|p| p.borrow().clone())
}

/// Panics on purpose: lets the reliability test check that a panic reaches the user as a
/// readable message and the page does not freeze.
#[wasm_bindgen]
pub fn debug_panic() {
    panic!("debug panic requested by the page (a test of the error path)");
}

/// Samples kept for the plots (10 s).
const HISTORY: usize = 1000;
/// Tip positions in the trail (1.5 s).
const TRAIL: usize = 150;
/// Values per history sample: t, x, θ, ẋ, θ̇, F, u, J, wall force.
pub const STRIDE: usize = 9;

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

/// Largest N the page accepts (memory and time in a browser tab).
pub const MAX_SAMPLES: usize = 500_000;
/// Largest M the page accepts.
pub const MAX_OBSERVABLES: usize = 60;
/// Most evaluation trials a `score` request may ask for (the authors' protocol uses 1000).
pub const MAX_TRIALS: usize = 1000;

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

fn stage_name(s: Stage) -> &'static str {
    match s {
        Stage::Data => "data",
        Stage::Centers => "centres",
        Stage::Fit => "fit",
        Stage::Lqr => "lqr",
    }
}

/// Retrains from a request (the worker protocol, JSON in, JSON out):
/// `{"type":"train","id":n,"config":{…WebConfig}}` →
/// `{"type":"trained","id":n,"model":"<model JSON>","times":{…},"radius":ρ,"residual":r,"warnings":[…]}` or
/// `{"type":"failed","id":n,"stage":"config|centres|fit|lqr","message":"…"}`.
/// `clock()` returns milliseconds; `progress(stage)` is called as each stage starts.
///
/// The search panel's cells: `{"type":"score","id":n,"config":{…WebConfig},"trials":k}` →
/// `{"type":"scored","id":n,"row":{…search::Row},"model":"<model JSON>"|null,"ms":t}`: the
/// point trained and scored as one `cck search` grid point ([`crate::search::score_reusing`], with
/// the worker's kept data and centres;
/// a failed training is a row with `lqr_ok: false`, its `error` and a null model), or `failed`
/// (stage `config`) for a setting or trial count (1…[`MAX_TRIALS`]) the page does not accept.
///
/// A retrain split over two workers (the worker does this with a helper worker of its own, see
/// web/js/worker.js): `{"type":"train",…,"split":true}` runs the data and the centres and
/// answers `{"type":"fit-split","id":n,"centres":[[…]…],"lo":h,"hi":c}`; the helper gets
/// `{"type":"fit-part","id":n,"config":{…},"centres":[[…]…],"lo":h,"hi":c}` (it makes or keeps
/// the same data; `{"type":"prepare","config":{…}}` makes them ahead) and answers
/// `{"type":"fit-parts","id":n,"count":k}`, the regression of chunks h..c, whose k parts
/// [`take_fit_parts`] then gives as numbers; meanwhile `{"type":"fit-local","id":n}` lifts
/// chunks 0..h here, and `{"type":"fit-finish","id":n}` merges both in chunk order (the
/// helper's parts as given by [`give_fit_parts`] since the last finish; none given, or parts
/// that do not fit: the helper did not answer, and this worker lifts its chunks too) and
/// answers as `train` does, with the same model bit for bit.
pub fn handle_request_with(
    request: &str,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(&str),
) -> String {
    handle_request_split_with(request, clock, progress, None)
}

/// [`handle_request_with`], with the other side of a k-means split over two workers
/// ([`crate::kmeans::kmeans_split`]; in the page, a SharedArrayBuffer shared with the helper
/// worker, see web/js/worker.js). `{"type":"train",…,"kmeans_split":true}` runs its k-means (if
/// it runs one) as side 0 with `partner`, and its answer carries `"kmeans_split":"helper"`, or
/// `"alone"` with `"kmeans_split_error"` when the split failed and the k-means ran here alone
/// (the same centres either way). `{"type":"kmeans-part","id":n,"config":{…}}` runs side 1 on
/// this worker's data for the config (made or kept) and answers `{"type":"kmeans-done","id":n}`
/// (its centres are side 0's, so they are not sent back) or `failed`; with `"split":true` it
/// goes on with the second half of the fit's chunks and answers as `fit-part` does
/// (`fit-parts`), for side 0's `fit-finish`.
pub fn handle_request_split_with(
    request: &str,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(&str),
    mut partner: Option<&mut dyn crate::kmeans::Partner>,
) -> String {
    #[derive(Deserialize)]
    struct Req {
        #[serde(rename = "type")]
        kind: String,
        #[serde(default)]
        id: u64,
        config: Option<WebConfig>,
        trials: Option<usize>,
        /// Retrain every stage, ignoring (and then replacing) what the last retrain left.
        #[serde(default)]
        fresh: bool,
        /// Stop after the centres for a fit split with a helper worker.
        #[serde(default)]
        split: bool,
        centres: Option<Vec<Vec<f64>>>,
        lo: Option<usize>,
        hi: Option<usize>,
        /// Split the k-means with the partner (side 0).
        #[serde(default)]
        kmeans_split: bool,
    }
    let fail = |id: u64, stage: &str, message: String| {
        json!({"type": "failed", "id": id, "stage": stage, "message": message}).to_string()
    };
    let req: Req = match serde_json::from_str(request) {
        Ok(r) => r,
        Err(e) => return fail(0, "config", format!("malformed request: {e}")),
    };
    const KINDS: [&str; 7] = ["train", "score", "prepare", "fit-part", "fit-local", "fit-finish", "kmeans-part"];
    if !KINDS.contains(&req.kind.as_str()) {
        return fail(req.id, "config", format!("unknown request type '{}' (allowed: {})", req.kind, KINDS.join(", ")));
    }
    if req.kind == "fit-local" || req.kind == "fit-finish" {
        return PENDING.with(|p| {
            let mut p = p.borrow_mut();
            if p.as_ref().is_none_or(|j| j.id != req.id) {
                return fail(req.id, "fit", format!("no split retrain {} is waiting for its fit", req.id));
            }
            REUSE.with(|r| {
                let r = r.borrow();
                let pairs = r.pairs().expect("a pending retrain keeps its data");
                if req.kind == "fit-local" {
                    let job = p.as_mut().unwrap();
                    let with_u = job.cfg.method == FitMethod::Dmdc;
                    job.local = crate::fit::accumulate_part(&job.prep.obs, pairs, with_u, 0..job.split);
                    return json!({"type": "fit-local-done", "id": req.id}).to_string();
                }
                let job = p.take().unwrap();
                let with_u = job.cfg.method == FitMethod::Dmdc;
                let mut parts = job.local;
                let remote = match PARTS_IN.with(|g| g.borrow_mut().take()) {
                    Some(flat) => crate::fit::StreamQr::many_from_flat(&flat),
                    None => Ok(Vec::new()),
                };
                // The helper's parts must be those of chunks split..chunks of these data: the
                // same widths, and the samples those chunks hold.
                let want = crate::fit::StreamQr::new_for(&job.prep.obs, with_u);
                let held = pairs.len() - (job.split * crate::fit::CHUNK).min(pairs.len());
                let fits = |v: &Vec<crate::fit::StreamQr>| {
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
                trained_reply(req.id, crate::pipeline::finish(&job.cfg, job.prep, pairs, qr, clock, &mut prog), split)
            })
        });
    }
    let Some(wc) = req.config else {
        return fail(req.id, "config", "the request has no config".into());
    };
    let cfg = match wc.to_train_config() {
        Ok(c) => c,
        Err(e) => return fail(req.id, "config", e),
    };
    if req.kind == "train" || req.kind == "score" {
        // A retrain or score may replace the kept data: a split retrain still waiting for its
        // fit would then merge parts of other data, so it is given up (its finish is refused).
        PENDING.with(|p| *p.borrow_mut() = None);
    }
    if req.kind == "score" {
        let trials = req.trials.unwrap_or(100);
        if !(1..=MAX_TRIALS).contains(&trials) {
            return fail(req.id, "config", format!("{trials} evaluation trials: use 1…{MAX_TRIALS}"));
        }
        let t0 = clock();
        let grid = crate::search::Grid::single(&cfg, trials);
        // Cells of one M in a row keep the data and centres (the panel queues ε fastest).
        let (row, model) = REUSE.with(|r| crate::search::score_reusing(&grid, &grid.point(0), &mut r.borrow_mut()));
        return json!({
            "type": "scored",
            "id": req.id,
            "row": row,
            "model": model.map(|m| m.to_json()),
            "ms": clock() - t0,
        })
        .to_string();
    }
    if req.kind == "prepare" {
        return match REUSE.with(|r| r.borrow_mut().ensure_data(&cfg)) {
            Ok(_) => json!({"type": "prepared", "id": req.id}).to_string(),
            Err(e) => fail(req.id, "memory", e),
        };
    }
    if req.kind == "kmeans-part" {
        let Some(partner) = partner else {
            return fail(req.id, "config", "a kmeans-part request needs the other side of the split".into());
        };
        let mut split = crate::kmeans::Split { side: 1, partner };
        return REUSE.with(|r| {
            let mut r = r.borrow_mut();
            let km = match r.cluster_side(&cfg, &mut split) {
                Ok(km) => km,
                Err(e) => return fail(req.id, "centres", e),
            };
            if !req.split {
                return json!({"type": "kmeans-done", "id": req.id}).to_string();
            }
            // The fit split too: this side has the data and the centres (side 0's, bit for
            // bit), so it lifts the second half of the fit's chunks at once, as `fit-part`
            // does with the same split point (`fit-split`'s lo).
            let pairs = r.pairs().expect("cluster_side keeps the data");
            let chunks = crate::fit::chunk_count(pairs);
            fit_parts_reply(req.id, &cfg, pairs, &km, chunks.div_ceil(2)..chunks)
        });
    }
    if req.kind == "fit-part" {
        let (Some(rows), Some(lo), Some(hi)) = (req.centres.as_ref(), req.lo, req.hi) else {
            return fail(req.id, "config", "a fit-part request needs centres, lo and hi".into());
        };
        return REUSE.with(|r| {
            let mut r = r.borrow_mut();
            if let Err(e) = r.ensure_data(&cfg) {
                return fail(req.id, "memory", e);
            }
            let pairs = r.pairs().expect("ensure_data keeps the data");
            let d = rows.first().map_or(0, Vec::len);
            let km = crate::kmeans::KMeansResult { centers: rows.concat(), d, iterations: 0, converged: true, reseeds: 0 };
            let d_want = 5 - usize::from(cfg.nox);
            if rows.len() != cfg.observables || d != d_want || rows.iter().any(|c| c.len() != d) || hi > crate::fit::chunk_count(pairs) || lo > hi {
                return fail(req.id, "config", "a fit-part request with malformed centres or chunk range".into());
            }
            fit_parts_reply(req.id, &cfg, pairs, &km, lo..hi)
        });
    }
    let mut prog = |s: Stage| progress(stage_name(s));
    if req.split {
        // Data and centres here; the fit's chunks are split with the helper (see above).
        let prepared = REUSE.with(|r| {
            let mut r = r.borrow_mut();
            if req.fresh {
                r.clear();
            }
            let mut split = kmeans_side0(req.kmeans_split, &mut partner);
            crate::pipeline::prepare_split(&cfg, &mut r, clock, &mut prog, split.as_mut()).map(|prep| (prep, crate::fit::chunk_count(r.pairs().unwrap())))
        });
        return match prepared {
            Ok((prep, chunks)) => {
                let centres = prep.kmeans.rows();
                let kmeans_split = match &prep.kmeans_split {
                    Some(Ok(())) => json!("helper"),
                    Some(Err(_)) => json!("alone"),
                    None => json!(null),
                };
                let split = chunks.div_ceil(2);
                PENDING.with(|p| *p.borrow_mut() = Some(Pending { id: req.id, cfg, prep, local: Vec::new(), split, chunks }));
                json!({"type": "fit-split", "id": req.id, "centres": centres, "lo": split, "hi": chunks, "kmeans_split": kmeans_split}).to_string()
            }
            Err(e) => trained_reply(req.id, Err(e), None),
        };
    }
    // The worker keeps the last retrain's data and centres: a slider that moves only ε (or the
    // kernel, ridge, centring) retrains the fit and the DARE alone.
    let result = REUSE.with(|r| {
        let mut r = r.borrow_mut();
        if req.fresh {
            r.clear();
        }
        let mut split = kmeans_side0(req.kmeans_split, &mut partner);
        let prep = crate::pipeline::prepare_split(&cfg, &mut r, clock, &mut prog, split.as_mut())?;
        let kmeans_split = prep.kmeans_split.clone();
        let pairs = r.pairs().expect("prepare_split keeps the data");
        let qr = crate::fit::accumulate(&prep.obs, pairs, cfg.method == FitMethod::Dmdc);
        crate::pipeline::finish(&cfg, prep, pairs, qr, clock, &mut prog).map(|t| (t, kmeans_split))
    });
    match result {
        Ok((t, split)) => trained_reply(req.id, Ok(t), split),
        Err(e) => trained_reply(req.id, Err(e), None),
    }
}

/// A helper's half of a split fit: the regression of chunks `range` of `pairs` with the
/// observables of centres `km`, as `{"type":"fit-parts","id":n,"count":k}` with the parts
/// kept for [`take_fit_parts`] (or `failed`).
fn fit_parts_reply(id: u64, cfg: &TrainConfig, pairs: &crate::data::Pairs, km: &crate::kmeans::KMeansResult, range: std::ops::Range<usize>) -> String {
    match crate::pipeline::observables_for(cfg, pairs, km) {
        Ok((obs, _)) => {
            let mut parts = crate::fit::accumulate_part(&obs, pairs, cfg.method == FitMethod::Dmdc, range);
            let flat: Vec<f64> = parts.iter_mut().flat_map(crate::fit::StreamQr::to_flat).collect();
            PARTS_OUT.with(|p| *p.borrow_mut() = flat);
            json!({"type": "fit-parts", "id": id, "count": parts.len()}).to_string()
        }
        Err(e) => json!({"type": "failed", "id": id, "stage": "fit", "message": e.to_string()}).to_string(),
    }
}

/// Side 0 of a k-means split with `partner`, when the request asks for one and has it.
fn kmeans_side0<'a>(wanted: bool, partner: &'a mut Option<&mut dyn crate::kmeans::Partner>) -> Option<crate::kmeans::Split<'a>> {
    match partner {
        Some(p) if wanted => Some(crate::kmeans::Split { side: 0, partner: &mut **p }),
        _ => None,
    }
}

/// The `trained` or `failed` answer to a retrain.
fn trained_reply(id: u64, result: Result<Trained, crate::pipeline::TrainError>, kmeans_split: Option<Result<(), String>>) -> String {
    let fail = |id: u64, stage: &str, message: String| {
        json!({"type": "failed", "id": id, "stage": stage, "message": message}).to_string()
    };
    match result {
        Ok(t) => {
            let mut v = json!({
            "type": "trained",
            "id": id,
            "model": t.model.to_json(),
            "times": {
                "data_ms": t.times.data_ms,
                "centers_ms": t.times.centers_ms,
                "fit_ms": t.times.fit_ms,
                "lqr_ms": t.times.lqr_ms,
                "total_ms": t.times.total_ms,
            },
            "radius": t.lqr.closed_loop_radius,
            "residual": t.lqr.residual,
            "kmeans_iterations": t.kmeans.iterations,
            "warnings": t.warnings,
            "reused": t.reused,
        });
            match kmeans_split {
                Some(Ok(())) => v["kmeans_split"] = json!("helper"),
                Some(Err(why)) => {
                    v["kmeans_split"] = json!("alone");
                    v["kmeans_split_error"] = json!(why);
                }
                None => {}
            }
            v.to_string()
        }
        // Stopped by the page (a newer request): not a failure, the page starts the new job.
        Err(crate::pipeline::TrainError::Cancelled) => json!({"type": "cancelled", "id": id}).to_string(),
        Err(e) => {
            let stage = match &e {
                crate::pipeline::TrainError::Config(_) => "config",
                crate::pipeline::TrainError::Centers(_) => "centres",
                crate::pipeline::TrainError::Fit(_) => "fit",
                crate::pipeline::TrainError::Lqr(_) => "lqr",
                crate::pipeline::TrainError::Memory(_) => "memory",
                crate::pipeline::TrainError::Cancelled => unreachable!("answered above"),
            };
            fail(id, stage, e.to_string())
        }
    }
}

/// The other side of a k-means split as a JS function `(mine: Float64Array) => Float64Array
/// | null` (web/js/worker.js: through a SharedArrayBuffer; null or a throw when the other
/// worker is gone or too slow).
struct JsPartner<'a>(&'a js_sys::Function);

impl crate::kmeans::Partner for JsPartner<'_> {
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

/// [`handle_request`] with the other side of a k-means split (see
/// [`handle_request_split_with`]): `exchange(mine)` hands this worker's values to the other
/// worker and returns the other's.
#[wasm_bindgen]
pub fn handle_request_split(request: &str, clock: &js_sys::Function, progress: &js_sys::Function, exchange: &js_sys::Function) -> String {
    let this = JsValue::NULL;
    let clock_fn = || clock.call0(&this).ok().and_then(|v| v.as_f64()).unwrap_or(0.0);
    let mut prog = |s: &str| {
        let _ = progress.call1(&this, &JsValue::from_str(s));
    };
    let mut partner = JsPartner(exchange);
    handle_request_split_with(request, &clock_fn, &mut prog, Some(&mut partner))
}

/// Whether the retrain `request` asks for would run a k-means here (false when it takes over
/// the kept centres, or the request is not a valid retrain): the worker splits only those.
#[wasm_bindgen]
pub fn runs_kmeans(request: &str) -> bool {
    #[derive(Deserialize)]
    struct Req {
        config: WebConfig,
        #[serde(default)]
        fresh: bool,
    }
    let Ok(req) = serde_json::from_str::<Req>(request) else { return false };
    let Ok(cfg) = req.config.to_train_config() else { return false };
    cfg.validate().is_ok() && (req.fresh || !REUSE.with(|r| r.borrow().keeps_centers(&cfg)))
}

/// The page's cancellation check for this worker's retrains (`crate::cancel`): `stale()` is
/// called before each stage, k-means pass and fit chunk, and a truthy answer stops the running
/// retrain, which then answers `{"type":"cancelled","id":n}`. web/js/worker.js installs one that
/// reads the page's flag in a SharedArrayBuffer; `undefined` or `null` removes it.
#[wasm_bindgen]
pub fn set_cancel_check(stale: Option<js_sys::Function>) {
    crate::cancel::set_hook(stale.map(|f| {
        std::rc::Rc::new(move || f.call0(&JsValue::NULL).is_ok_and(|v| v.is_truthy())) as std::rc::Rc<dyn Fn() -> bool>
    }));
}

/// The worker's entry point: [`handle_request_with`] with JS callbacks
/// (`clock = () => performance.now()`, `progress = stage => postMessage(…)`).
#[wasm_bindgen]
pub fn handle_request(request: &str, clock: &js_sys::Function, progress: &js_sys::Function) -> String {
    let this = JsValue::NULL;
    let clock_fn = || {
        clock
            .call0(&this)
            .ok()
            .and_then(|v| v.as_f64())
            .unwrap_or(0.0)
    };
    let mut prog = |s: &str| {
        let _ = progress.call1(&this, &JsValue::from_str(s));
    };
    handle_request_with(request, &clock_fn, &mut prog)
}

/// Complex numbers as [re, im] pairs.
fn pairs(ev: &[nalgebra::Complex<f64>]) -> Vec<[f64; 2]> {
    ev.iter().map(|c| [c.re, c.im]).collect()
}

/// The live lab: true plant, controller, history for the plots.
#[wasm_bindgen]
pub struct Lab {
    scenario: Scenario,
    params: Params,
    z: State,
    u: f64,
    steps: u64,
    cost: f64,
    model: Option<Model>,
    ctrl: Option<Controller>,
    a: Option<DMatrix<f64>>,
    psi: Vec<f64>,
    history: VecDeque<[f64; STRIDE]>,
    trail: VecDeque<[f32; 2]>,
    diverged_at: Option<f64>,
    /// What left which bound when the run diverged.
    diverged_why: String,
    drag: Option<f64>,
    seed: u32,
}

/// Bounds past which a run counts as diverged: far beyond anything the plant does physically
/// (the walls stand at ±0.2 m), so only a run that is lost trips them.
const X_MAX: f64 = 1e4;
const THETA_MAX: f64 = 1e4;
const F_MAX: f64 = 1e9;

fn finite_state(z: &State) -> bool {
    divergence(z, 0.0).is_none()
}

/// Why a state (and the command that led to it) counts as diverged, naming the quantity and
/// the bound it left; `None` while it is within bounds.
fn divergence(z: &State, u: f64) -> Option<String> {
    if !u.is_finite() {
        return Some(format!("the command u became {u} (not finite)"));
    }
    const NAMES: [(&str, &str); 5] = [("x", "m"), ("θ", "rad"), ("ẋ", "m/s"), ("θ̇", "rad/s"), ("F", "N")];
    if let Some(i) = z.iter().position(|v| !v.is_finite()) {
        return Some(format!("{} became {} (not finite)", NAMES[i].0, z[i]));
    }
    [(0, X_MAX), (1, THETA_MAX), (4, F_MAX)]
        .into_iter()
        .find(|&(i, max)| z[i].abs() >= max)
        .map(|(i, max)| {
            let (name, unit) = NAMES[i];
            format!("{name} = {:.4e} {unit} left the bound |{name}| < {max:e} {unit}", z[i])
        })
}

#[wasm_bindgen]
impl Lab {
    /// A lab on a scenario ("canonical", "walls", "walls-spring") with plant time constant T.
    #[wasm_bindgen(constructor)]
    pub fn new(scenario: &str, tau: f64) -> Result<Lab, JsError> {
        let scenario: Scenario = scenario.parse().map_err(|e: String| JsError::new(&e))?;
        let tau = if tau.is_finite() && tau > DT { tau } else { 2.0 };
        let mut lab = Lab {
            scenario,
            params: Params::scenario(scenario, tau),
            z: [0.0; 5],
            u: 0.0,
            steps: 0,
            cost: 0.0,
            model: None,
            ctrl: None,
            a: None,
            psi: Vec::new(),
            history: VecDeque::with_capacity(HISTORY),
            trail: VecDeque::with_capacity(TRAIL),
            diverged_at: None,
            diverged_why: String::new(),
            drag: None,
            seed: 0,
        };
        lab.reset(0);
        Ok(lab)
    }

    /// Resets to the scenario's initial state for `seed` (the authors' rng(seed) generator).
    pub fn reset(&mut self, seed: u32) {
        self.seed = seed;
        self.z = IcGenerator::for_scenario(self.scenario).generate(seed);
        self.steps = 0;
        self.cost = 0.0;
        self.u = 0.0;
        self.diverged_at = None;
        self.history.clear();
        self.trail.clear();
        self.record();
    }

    /// Changes the plant's scenario (keeps the state; the walls appear or vanish).
    pub fn set_scenario(&mut self, scenario: &str) -> Result<(), JsError> {
        let s: Scenario = scenario.parse().map_err(|e: String| JsError::new(&e))?;
        self.scenario = s;
        self.params = Params::scenario(s, self.params.tau);
        Ok(())
    }

    pub fn scenario(&self) -> String {
        self.scenario.name().into()
    }

    /// Loads a model (the project's or the authors' JSON) as the controller; the plant's T
    /// follows the model's. On error the previous controller stays and the message says why.
    pub fn set_model_json(&mut self, text: &str) -> Result<(), JsError> {
        let model = Model::from_json(text).map_err(|e| JsError::new(&e.0))?;
        if !model.k.iter().all(|v| v.is_finite()) {
            return Err(JsError::new("the model's gain K is not finite"));
        }
        let ctrl = Controller::from_model(&model);
        self.params = Params::scenario(self.scenario, model.tau);
        self.psi = vec![0.0; model.lifted_dim()];
        self.a = Some(model.a_matrix());
        self.ctrl = Some(ctrl);
        self.model = Some(model);
        Ok(())
    }

    pub fn has_model(&self) -> bool {
        self.ctrl.is_some()
    }

    /// The current model as the project's JSON (empty string if none).
    pub fn model_json(&self) -> String {
        self.model.as_ref().map(|m| m.to_json()).unwrap_or_default()
    }

    /// T, M, ε, method, source and the eigenvalues of A (split as the paper's Fig. 7: pre-filter
    /// pole A(5,5), the observable block A(6:,6:), the rest) and of A − BK, as JSON.
    pub fn model_info(&self) -> String {
        let Some(m) = &self.model else {
            return "null".into();
        };
        let a = m.a_matrix();
        let n = a.nrows();
        let b = m.b_matrix();
        let k = m.k_row();
        let acl = &a - &b * &k;
        let rbf = if n > 5 {
            eigenvalues(&a.view((5, 5), (n - 5, n - 5)).into_owned())
        } else {
            vec![]
        };
        let rest = eigenvalues(&a.view((0, 0), (4, 4)).into_owned());
        json!({
            "tau": m.tau,
            "m": m.m(),
            "epsilon": m.epsilon,
            "method": match m.method { FitMethod::Cck => "cck", FitMethod::Dmdc => "dmdc" },
            "scenario": m.scenario.map(|s| s.name()),
            "source": m.source,
            "prefilter": [a[(4, 4)], 0.0],
            "rbf": pairs(&rbf),
            "rest": pairs(&rest),
            "eig_a": pairs(&eigenvalues(&a)),
            "eig_cl": pairs(&eigenvalues(&acl)),
            "k_max": m.k.iter().fold(0.0f64, |acc, v| acc.max(v.abs())),
            "scaled": !m.state_scale.is_empty(),
        })
        .to_string()
    }

    /// Advances the simulation by `n` steps of Δt (at most 2000 a call). Returns whether the run
    /// is still finite.
    pub fn advance(&mut self, n: u32) -> bool {
        for _ in 0..n.min(2000) {
            if self.diverged_at.is_some() {
                return false;
            }
            self.step_once();
        }
        self.diverged_at.is_none()
    }

    fn step_once(&mut self) {
        let u = match &self.ctrl {
            Some(c) => {
                let u = c.command(&self.z, &mut self.psi);
                let m = self.model.as_ref().unwrap();
                let qcost: f64 = m
                    .q_diag
                    .iter()
                    .zip(&self.psi)
                    .map(|(q, p)| q * p * p)
                    .sum();
                self.cost += qcost + m.r * u * u;
                u
            }
            None => 0.0,
        };
        self.u = u;
        let mut z = step(&self.params, &self.z, u, DT, Integrator::Euler);
        if let Some(target) = self.drag {
            // The hand holds the cart: it moves toward the pointer, the pole keeps its dynamics.
            let v = ((target - self.z[0]) / 0.08).clamp(-4.0, 4.0);
            z[2] = v;
            z[0] = self.z[0] + v * DT;
        }
        self.steps += 1;
        if let Some(why) = divergence(&z, u) {
            self.diverged_at = Some(self.t());
            self.diverged_why = why;
            return;
        }
        self.z = z;
        self.record();
    }

    fn record(&mut self) {
        let c = contact(&self.params, &self.z);
        let [x, th, xd, thd, f] = self.z;
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history
            .push_back([self.t(), x, th, xd, thd, f, self.u, self.cost, c.left - c.right]);
        let tip = scene::tip(&self.params, x, th);
        if self.trail.len() == TRAIL {
            self.trail.pop_front();
        }
        self.trail.push_back([tip.x, tip.y]);
    }

    /// Simulated time (s).
    pub fn t(&self) -> f64 {
        crate::plant::time(self.steps as usize, DT)
    }

    /// [t, x, θ, ẋ, θ̇, F, u, J, wall force] now.
    pub fn state(&self) -> Vec<f64> {
        self.history.back().map(|h| h.to_vec()).unwrap_or_default()
    }

    /// The last 10 s, flattened with [`STRIDE`] values a sample.
    pub fn history(&self) -> Vec<f64> {
        let mut v = Vec::with_capacity(self.history.len() * STRIDE);
        for h in &self.history {
            v.extend_from_slice(h);
        }
        v
    }

    /// Time at which the run diverged, or NaN while it is finite.
    pub fn diverged_at(&self) -> f64 {
        self.diverged_at.unwrap_or(f64::NAN)
    }

    /// Why the run diverged ("x = 1.0001e4 m left the bound |x| < 1e4 m", "θ̇ became NaN (not
    /// finite)", …); empty while it is finite.
    pub fn divergence(&self) -> String {
        if self.diverged_at.is_some() {
            self.diverged_why.clone()
        } else {
            String::new()
        }
    }

    /// Sets the state (x, θ, ẋ, θ̇, F); rejected if not finite.
    pub fn set_state(&mut self, z: &[f64]) -> Result<(), JsError> {
        if z.len() != 5 || !z.iter().all(|v| v.is_finite()) {
            return Err(JsError::new("the state must be 5 finite numbers (x, θ, ẋ, θ̇, F)"));
        }
        self.z.copy_from_slice(z);
        self.diverged_at = None;
        self.record();
        Ok(())
    }

    /// Starts or moves a drag of the cart toward world x (m); NaN ends it.
    pub fn drag_to(&mut self, x: f64) {
        self.drag = if x.is_finite() {
            Some(x.clamp(-20.0, 20.0))
        } else {
            None
        };
    }

    pub fn dragging(&self) -> bool {
        self.drag.is_some()
    }

    /// A kick: adds `dv` (m/s) to the cart velocity and `dw` (rad/s) to the pole's.
    pub fn kick(&mut self, dv: f64, dw: f64) {
        if dv.is_finite() && dw.is_finite() && self.diverged_at.is_none() {
            self.z[2] += dv;
            self.z[3] += dw;
        }
    }

    /// Tip x (m) of the current state.
    pub fn tip_x(&self) -> f64 {
        tip_x(&self.params, &self.z)
    }

    /// The model's own closed-loop forecast of the next `steps` samples from ψ(z_now)
    /// (ψ⁺ = Aψ + Bu, u = −Kψ), then the true plant's run under the same controller from the
    /// same state: 2·steps·5 values (model first), NaN where a run left the finite range.
    pub fn predict(&self, steps: u32) -> Vec<f64> {
        let steps = steps.min(1000) as usize;
        let mut out = vec![f64::NAN; 2 * steps * 5];
        let (Some(m), Some(a), Some(ctrl)) = (&self.model, &self.a, &self.ctrl) else {
            return out;
        };
        let n = m.lifted_dim();
        let mut psi = vec![0.0; n];
        ctrl.observables.lift_into(&self.z, &mut psi);
        let mut next = vec![0.0; n];
        for k in 0..steps {
            let u: f64 = -m.k.iter().zip(&psi).map(|(k, p)| k * p).sum::<f64>();
            for i in 0..n {
                let mut s = m.b[i] * u;
                for j in 0..n {
                    s += a[(i, j)] * psi[j];
                }
                next[i] = s;
            }
            std::mem::swap(&mut psi, &mut next);
            if !psi.iter().all(|v| v.is_finite() && v.abs() < 1e6) {
                break;
            }
            out[k * 5..k * 5 + 5].copy_from_slice(&psi[..5]);
        }
        let mut z = self.z;
        let mut scratch = vec![0.0; n];
        let base = steps * 5;
        for k in 0..steps {
            let u = ctrl.command(&z, &mut scratch);
            z = step(&self.params, &z, u, DT, Integrator::Euler);
            if !finite_state(&z) {
                break;
            }
            out[base + k * 5..base + k * 5 + 5].copy_from_slice(&z);
        }
        out
    }

    fn scene_state(&self) -> SceneState {
        SceneState {
            params: self.params,
            x: self.z[0],
            theta: self.z[1],
            f: self.z[4],
            u: self.u,
            contact: contact(&self.params, &self.z),
            trail: self.trail.iter().copied().collect(),
            dragging: self.drag.is_some(),
        }
    }
}

/// The canvas renderer. Keep it alive: dropping the surface blanks the canvas.
#[wasm_bindgen]
pub struct Renderer {
    gpu: Gpu,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    view: View,
    /// Set by the device-lost callback (WebGPU's `GPUDevice.lost`): why the device went away.
    lost: std::sync::Arc<std::sync::Mutex<Option<String>>>,
    /// The picture on the canvas now: its size and vertices (None: none, or to be redrawn).
    /// A frame that would draw the same picture is skipped: the canvas keeps showing it, and a
    /// paused or settled lab then costs no drawing (on a machine without a GPU the browser
    /// composites in software, and each presented frame took most of a core).
    shown: Option<(u32, u32, Vec<scene::Vertex>)>,
}

/// Creates a renderer on a canvas: WebGPU where an adapter exists, else WebGL2 (or WebGL2 only
/// with `force_webgl`). Fails with a readable message when neither works.
#[wasm_bindgen]
pub async fn create_renderer(
    canvas: web_sys::HtmlCanvasElement,
    force_webgl: bool,
) -> Result<Renderer, JsError> {
    let (w, h) = (canvas.width().max(1), canvas.height().max(1));
    let instance = wgpu::util::new_instance_with_webgpu_detection(instance_descriptor(force_webgl)).await;
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| JsError::new(&format!("this browser can draw with neither WebGPU nor WebGL2 ({e})")))?;
    let mut chosen = None;
    let gpu = Gpu::new(&instance, Some(&surface), |adapter| {
        let caps = surface.get_capabilities(adapter);
        let f = caps
            .formats
            .iter()
            .copied()
            .find(|f| !f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .unwrap_or(wgpu::TextureFormat::Rgba8Unorm);
        chosen = Some(caps);
        f
    })
    .await
    .map_err(|e| JsError::new(&format!("this browser can draw with neither WebGPU nor WebGL2 ({e})")))?;
    let caps = chosen.unwrap();
    let config = wgpu::SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        format: gpu.format,
        width: w,
        height: h,
        present_mode: wgpu::PresentMode::Fifo,
        desired_maximum_frame_latency: 2,
        alpha_mode: caps.alpha_modes.first().copied().unwrap_or(wgpu::CompositeAlphaMode::Auto),
        view_formats: vec![],
        color_space: wgpu::SurfaceColorSpace::Auto,
    };
    surface.configure(&gpu.device, &config);
    // The page polls this each frame and re-creates the renderer (or falls back to WebGL2).
    let lost = std::sync::Arc::new(std::sync::Mutex::new(None));
    let flag = lost.clone();
    gpu.device.set_device_lost_callback(move |reason, message| {
        let why = match reason {
            wgpu::DeviceLostReason::Destroyed => "destroyed",
            _ => "lost",
        };
        let text = if message.is_empty() { why.to_string() } else { format!("{why}: {message}") };
        if let Ok(mut l) = flag.lock() {
            *l = Some(text);
        }
    });
    Ok(Renderer {
        view: View::fit(w, h, 0.0),
        gpu,
        surface,
        config,
        lost,
        shown: None,
    })
}

#[wasm_bindgen]
impl Renderer {
    /// "WebGPU" or "WebGL2".
    pub fn backend(&self) -> String {
        backend_name(self.gpu.backend).into()
    }

    /// Why the graphics device was lost ("destroyed: …", "lost: …"), or undefined while it works.
    /// A lost renderer draws nothing; the page replaces it.
    pub fn lost(&self) -> Option<String> {
        self.lost.lock().ok().and_then(|l| l.clone())
    }

    /// Test support: destroys the graphics device, as a driver reset or GPU process crash would
    /// lose it (the device-lost callback then fires, as it does for a real loss).
    pub fn debug_destroy_device(&self) {
        self.gpu.device.destroy();
    }

    /// Draws the lab at the given drawing-buffer size (CSS size × devicePixelRatio). Returns
    /// whether a frame was presented: false where the picture would be the one shown already
    /// (see [`Renderer::invalidate`] for when the canvas lost it) or the device is lost.
    pub fn draw(&mut self, lab: &Lab, width: u32, height: u32) -> bool {
        if self.lost().is_some() {
            return false;
        }
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        let (w, h) = (width.clamp(1, max), height.clamp(1, max));
        let state = lab.scene_state();
        self.view = View::fit(w, h, state.x);
        let verts = scene::build(&state, &self.view);
        if matches!(&self.shown, Some((sw, sh, v)) if *sw == w && *sh == h && *v == verts) {
            return false;
        }
        self.shown = None;
        if w != self.config.width || h != self.config.height {
            self.config.width = w;
            self.config.height = h;
            self.surface.configure(&self.gpu.device, &self.config);
        }
        let frame = match self.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f) | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            _ => {
                self.surface.configure(&self.gpu.device, &self.config);
                return false;
            }
        };
        let target = frame.texture.create_view(&Default::default());
        self.gpu.draw(&target, &verts);
        self.gpu.queue.present(frame);
        self.shown = Some((w, h, verts));
        true
    }

    /// Forgets the picture on the canvas, so that the next [`Renderer::draw`] presents a frame
    /// even if the lab is unchanged: after anything that clears the canvas (setting its width
    /// or height, even to the same value).
    pub fn invalidate(&mut self) {
        self.shown = None;
    }

    /// Pixel x (drawing-buffer pixels) → world x (m), for dragging.
    pub fn pixel_to_world_x(&self, px: f64) -> f64 {
        self.view.pixel_to_world_x(px as f32) as f64
    }

    /// World x (m) → pixel x, and the cart's pixel rectangle [x0, y0, x1, y1] for hit tests.
    pub fn cart_rect(&self, lab: &Lab) -> Vec<f64> {
        let x = lab.z[0] as f32;
        let (x0, y0) = self
            .view
            .to_pixel(glam::Vec2::new(x - 0.5 * scene::CART_W - 0.03, scene::PIVOT_Y + 0.03));
        let (x1, y1) = self.view.to_pixel(glam::Vec2::new(x + 0.5 * scene::CART_W + 0.03, -0.02));
        vec![x0 as f64, y0 as f64, x1 as f64, y1 as f64]
    }
}

/// Test support: draws a scene offscreen (Rgba8Unorm) and returns the pixels and the view.
#[doc(hidden)]
pub async fn render_offscreen_for_test(
    state: &SceneState,
    width: u32,
    height: u32,
    force_webgl: bool,
) -> Result<(Vec<u8>, View, String), String> {
    let instance = wgpu::util::new_instance_with_webgpu_detection(instance_descriptor(force_webgl)).await;
    let document = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = document
        .create_element("canvas")
        .map_err(|_| "no canvas")?
        .dyn_into()
        .map_err(|_| "not a canvas")?;
    canvas.set_width(width);
    canvas.set_height(height);
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| e.to_string())?;
    let mut gpu = Gpu::new(&instance, Some(&surface), |_| wgpu::TextureFormat::Rgba8Unorm).await?;
    let backend = backend_name(gpu.backend).to_string();
    let px = crate::render::draw_offscreen(&mut gpu, state, width, height, || async {
        let p = js_sys::Promise::new(&mut |res, _| {
            let _ = web_sys::window()
                .unwrap()
                .set_timeout_with_callback_and_timeout_and_arguments_0(&res, 5);
        });
        let _ = wasm_bindgen_futures::JsFuture::from(p).await;
    })
    .await?;
    drop(surface);
    Ok((px, View::fit(width, height, state.x), backend))
}
