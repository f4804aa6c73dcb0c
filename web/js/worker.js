// The retrain worker: the same wasm core as the page, one job at a time. Protocol (JSON strings):
//   page → worker  {type: 'module', module: WebAssembly.Module}  (first, not JSON: the page's compiled core)
//                  {"type":"train","id":n,"config":{scenario,tau,observables,dilation,samples,seed,method},"fresh":bool?}
//                  (the worker keeps its last data and centres and reuses them when only ε, the kernel, the
//                  ridge or the centring changed; "fresh": true recomputes every stage)
//   worker → page  {"type":"progress","id":n,"stage":"data|centres|fit|lqr","t":ms}
//                  {"type":"trained","id":n,"model":"<model JSON>","times":{…},"radius":ρ,…}
//                  (a retrain split with the helper adds "split":"helper", or "alone" if the
//                  helper did not answer and this worker lifted every chunk)
//                  {"type":"failed","id":n,"stage":"config|centres|fit|lqr|worker","message":"…"}
//                  {"type":"memory","bytes":n}  (after each job: the worker's wasm memory, for the soak test)
//   The search panel (search.js) sends {"type":"score","id":n,"config":{…},"trials":k} to a pool of
//   these workers → {"type":"scored","id":n,"row":{…search row},"model":"<model JSON>"|null,"ms":t}.
// A stale job is cancelled by terminating the worker (the page starts a fresh one).
//
// With three or more cores, for a large fit on two (or with "split": true in the request) a
// retrain splits its fit with a helper: a second copy of this worker,
// started by this one (so it dies with it). While this worker clusters, the helper makes the
// same training data ({"type":"prepare"}); given the centres ({"type":"fit-part"}) it lifts the
// second half of the fit's chunks while this worker lifts the first ("fit-local"); "fit-finish"
// merges them in chunk order (the same model bit for bit as one worker computes; see
// handle_request_with in src/web/mod.rs). A helper that fails or is slow is dropped and this
// worker lifts its chunks itself. {"split": false} in a train request keeps the fit here.
import init, { handle_request, last_panic } from '../pkg/cck_lab.js';

let wasm = null;
let ready = null;
let moduleObj = null;
// The page sends its compiled core first ({type: 'module'}, js/wasm.js); without it the worker
// fetches and compiles the core itself.
function start(module) {
  if (module) {
    moduleObj = module;
    // Where retrains will split, start the helper now: its start-up is then off the first job.
    if (helperWanted({})) startHelper();
  }
  if (!ready) ready = init(module ? { module_or_path: module } : undefined).then((w) => { wasm = w; return true; }, (e) => String(e));
  return ready;
}

self.onmessage = async (ev) => {
  if (ev.data && typeof ev.data === 'object' && ev.data.type === 'module' && ev.data.module instanceof WebAssembly.Module) {
    start(ev.data.module);
    return;
  }
  start();
  const text = typeof ev.data === 'string' ? ev.data : JSON.stringify(ev.data);
  let id = 0, debug;
  try { const r = JSON.parse(text); id = r?.id ?? 0; debug = r?.debug; } catch (_) { /* handle_request reports it */ }
  // Test hook (the page's debugKillWorker('crash')): die as a crashing worker does, with an
  // uncaught error that reaches the page as the Worker's 'error' event.
  if (debug === 'crash') { setTimeout(() => { throw new Error('the worker crashed (a test asked it to)'); }); return; }
  await work(text, id);
  if (wasm) self.postMessage(JSON.stringify({ type: 'memory', bytes: wasm.memory.buffer.byteLength }));
};

async function work(text, id) {
  const ok = await ready;
  if (ok !== true) {
    self.postMessage(JSON.stringify({ type: 'failed', id, stage: 'worker', message: `the wasm core did not load in the worker: ${ok}` }));
    return;
  }
  try {
    const progress = (stage) => self.postMessage(JSON.stringify({ type: 'progress', id, stage, t: performance.now() }));
    const req = safeParse(text);
    const out = req?.type === 'train' && helperWanted(req)
      ? await trainSplit(req, progress)
      : handle_request(text, () => performance.now(), progress);
    self.postMessage(out);
  } catch (e) {
    let why = String(e);
    try { const p = last_panic(); if (p) why = `${p.replace(/\s+/g, " ")} (${e})`; } catch (_) { /* the instance is unusable: keep e */ }
    self.postMessage(JSON.stringify({ type: 'failed', id, stage: 'worker', message: `the retrain stopped: ${why}` }));
  }
}

function safeParse(text) {
  try { return JSON.parse(text); } catch (_) { return null; }
}

// The helper: only the page's retrain worker starts one (a helper never gets train requests),
// where nested workers exist and there are cores for the page and both workers (three or more:
// on two cores the page's own drawing takes one, and the paper's settings measured no faster
// with the split), or on two cores for a large fit (LARGE_FIT), or when the request asks for it
// ("split": true; false never splits).
let helper = null;
let helperFails = 0;
function helperWanted(req) {
  if (req.split === false || helperFails >= 3 || typeof Worker === 'undefined') return false;
  const cores = self.navigator?.hardwareConcurrency ?? 1;
  return req.split === true || cores >= 3 || (cores >= 2 && largeFit(req.config));
}

// Samples × (lifted dimension)² from which a fit splits on two cores as well. Measured on two
// cores, the page playing (two bench-stages runs): N = 500 000 with M = 50 took 5.05–5.09 s
// split against 5.63–6.50 s (1.61–1.88 against 2.40–2.64 s with the k-means subsample),
// N = 300 000 with M = 40 fitted in 0.58 against 0.98 s,
// while N ≤ 200 000 with M ≤ 25 (at most 1.8·10⁸) gained nothing.
const LARGE_FIT = 4e8;
function largeFit(config) {
  const n = Number(config?.samples), m = Number(config?.observables);
  return Number.isFinite(n) && Number.isFinite(m) && n * (5 + m) ** 2 >= LARGE_FIT;
}

function startHelper() {
  if (helper) return helper;
  const w = new Worker(new URL('./worker.js', import.meta.url), { type: 'module' });
  if (moduleObj) w.postMessage({ type: 'module', module: moduleObj });
  const waiting = new Map();
  w.onmessage = (ev) => {
    const m = safeParse(ev.data);
    if ((m?.type === 'fit-parts' || m?.type === 'failed') && waiting.has(m.id)) {
      waiting.get(m.id)(m);
      waiting.delete(m.id);
    }
  };
  const lost = () => {
    for (const resolve of waiting.values()) resolve(null);
    waiting.clear();
    dropHelper();
  };
  w.onerror = (e) => { e.preventDefault?.(); lost(); };
  w.onmessageerror = lost;
  helper = { worker: w, ask: (msg) => new Promise((resolve) => { waiting.set(msg.id, resolve); w.postMessage(JSON.stringify(msg)); }) };
  return helper;
}

function dropHelper() {
  if (!helper) return;
  helper.worker.terminate();
  helper = null;
  helperFails += 1;
}

// One retrain with the fit split: data and centres here (the helper makes the data meanwhile),
// then each worker lifts half of the fit's chunks; merged here in chunk order.
async function trainSplit(req, progress) {
  const clock = () => performance.now();
  const h = startHelper();
  h.worker.postMessage(JSON.stringify({ type: 'prepare', id: req.id, config: req.config }));
  const begun = safeParse(handle_request(JSON.stringify({ ...req, split: true }), clock, progress));
  if (begun?.type !== 'fit-split') return JSON.stringify(begun);
  const theirs = h.ask({ type: 'fit-part', id: req.id, config: req.config, centres: begun.centres, lo: begun.lo, hi: begun.hi });
  // Test hook: the helper is lost mid-job without a word (this worker must lift its chunks).
  if (req.debug === 'helper-lost') h.worker.terminate();
  const t0 = performance.now();
  handle_request(JSON.stringify({ type: 'fit-local', id: req.id }), clock, progress);
  const mine = performance.now() - t0;
  // The helper's half is as much work as ours (plus making the data if it had none): give it
  // that long again, and at least a second, before lifting its chunks here.
  let timer;
  const late = new Promise((resolve) => { timer = setTimeout(() => resolve('late'), Math.max(1000, 3 * mine)); });
  const got = await Promise.race([theirs, late]);
  clearTimeout(timer);
  const parts = got && got !== 'late' && got.type === 'fit-parts' ? got.parts : null;
  if (!parts) dropHelper(); else helperFails = 0;
  const out = handle_request(JSON.stringify({ type: 'fit-finish', id: req.id, parts }), clock, progress);
  // Say who lifted the second half of the chunks ("helper", or "alone" when this worker did).
  const reply = safeParse(out);
  return reply ? JSON.stringify({ ...reply, split: parts ? 'helper' : 'alone' }) : out;
}

self.postMessage(JSON.stringify({ type: 'hello' }));
