// The retrain worker: the same wasm core as the page, one job at a time. The messages it takes
// and sends are the worker protocol (src/web/protocol.rs; built in js/protocol.js). Beside the
// core's answers it sends "progress" as each stage starts, "memory" after each job and "hello"
// once started, and it runs the splits with a helper worker of its own (below).
// A stale job: where the page is cross-origin isolated it sends a "cancel-buffer" and stores the
// id of a stale job in it; the core checks it before each stage, k-means pass and fit chunk
// (src/cancel.rs) and the job answers "cancelled", keeping this worker and its data and centres.
// Otherwise, or if the job does not stop soon, the page terminates the worker and starts a fresh
// one.
//
// The k-means splits with the helper where the page is cross-origin isolated (the server
// sends COOP/COEP headers, as `cargo xtask serve` does) and there are four or more cores (see
// KMEANS_SPLIT_CORES). The helper makes the same data and runs the k-means++ seeding and the
// Lloyd passes for the second half of the chunks while this worker does the first; they swap
// block sums and picks for each k-means++ centre, and after every pass their chunks' cluster
// counts and sums, through a SharedArrayBuffer, and both merge them in chunk order
// (kmeans_split in src/kmeans.rs), so the centres are the one-worker centres bit for bit. The
// helper then lifts half of the fit's chunks at once (it has the data and the same centres) and
// this worker merges them. A helper that does not keep step within SWAP_WAIT_MS is dropped and
// this worker clusters alone (same centres).
//
// With three or more cores, for a large fit on two, after a k-means split (or with "split": true
// in the request) a retrain splits its fit with the helper: while this worker clusters, the
// helper makes the same training data ("prepare"); given the centres ("fit-part") it lifts the
// second half of the fit's chunks while this worker lifts the first ("fit-local"); "fit-finish"
// merges them in chunk order (the same model bit for bit as one worker computes). A helper that
// fails or is slow is dropped and this worker lifts its chunks itself. "split": false in a train
// request keeps the fit here.
import init, * as core from '../pkg/cck_lab.js';
import * as msg from './protocol.js';

const { handle_request, handle_request_split, runs_kmeans, last_panic, take_fit_parts, give_fit_parts, set_cancel_check } = core;
// The test hooks ("debug" in a train request) exist only in a test build of the core (feature
// test-hooks: it exports debug_panic), never in the page's own.
const TEST_HOOKS = typeof core.debug_panic === 'function';

let wasm = null;
// The page's stale-job flag (Int32 0: the id of the newest job the page has cancelled), or null.
let cancelCtl = null;
let ready = null;
let moduleObj = null;
// The page sends its compiled core first ({type: 'module'}, js/wasm.js); without it the worker
// fetches and compiles the core itself.
function start(module) {
  if (module) {
    moduleObj = module;
    // Where retrains will split, start the helper now: its start-up is then off the first job.
    // Not in a helper (it would start a helper of its own, and so on) or a search worker.
    if (!NO_HELPER.includes(self.name) && (helperWanted({}) || kmeansSplitWanted({}))) startHelper();
  }
  if (!ready) ready = init(module ? { module_or_path: module } : undefined).then((w) => { wasm = w; return true; }, (e) => String(e));
  return ready;
}

self.onmessage = async (ev) => {
  if (ev.data && typeof ev.data === 'object' && ev.data.type === 'module' && ev.data.module instanceof WebAssembly.Module) {
    start(ev.data.module);
    return;
  }
  if (ev.data && typeof ev.data === 'object' && ev.data.type === 'cancel-buffer' && ev.data.sab instanceof SharedArrayBuffer) {
    cancelCtl = new Int32Array(ev.data.sab, 0, 1);
    return;
  }
  start();
  // The helper's side of a k-means split (sent by the retrain worker with the swap buffer).
  if (ev.data && typeof ev.data === 'object' && ev.data.type === 'kmeans-part' && ev.data.sab instanceof SharedArrayBuffer) {
    await clusterSide(ev.data);
    return;
  }
  const text = typeof ev.data === 'string' ? ev.data : JSON.stringify(ev.data);
  const id = msg.parse(text)?.id ?? 0;
  // Test hook (the page's debugKillWorker('crash')): die as a crashing worker does, with an
  // uncaught error that reaches the page as the Worker's 'error' event.
  if (debugHook(text) === 'crash') { setTimeout(() => { throw new Error('the worker crashed (a test asked it to)'); }); return; }
  await work(text, id);
  if (wasm) self.postMessage(msg.memory(wasm.memory.buffer.byteLength));
};

async function work(text, id) {
  const ok = await ready;
  if (ok !== true) {
    self.postMessage(msg.failed(id, 'worker', `the wasm core did not load in the worker: ${ok}`));
    return;
  }
  try {
    const progress = (stage) => self.postMessage(msg.progress(id, stage, performance.now()));
    // The core asks this before each stage, k-means pass and fit chunk (a stale job stops).
    const ctl = cancelCtl;
    set_cancel_check(ctl ? () => Atomics.load(ctl, 0) >= id : null);
    const req = msg.parse(text);
    // The helper must be running before a k-means split: while this worker is busy in the core,
    // Chromium cannot start a nested worker (the script load needs this worker's event loop),
    // so a split would wait for a helper that never comes. A job that finds none starts one.
    const kmeans = req?.type === 'train' && kmeansSplitWanted(req) && runs_kmeans(text) && helperStarted();
    // After a k-means split the helper holds the data and the centres: the fit splits too.
    const fit = req?.type === 'train' && req.fit_split !== false && (helperWanted(req) || kmeans);
    const out = kmeans || fit
      ? await trainSplit(req, progress, { kmeans, fit })
      : handle_request(text, () => performance.now(), progress);
    postReply(out, msg.parse(out));
  } catch (e) {
    let why = String(e);
    try { const p = last_panic(); if (p) why = `${p.replace(/\s+/g, " ")} (${e})`; } catch (_) { /* the instance is unusable: keep e */ }
    self.postMessage(msg.failed(id, 'worker', `the retrain stopped: ${why}`));
  }
}

// A helper's fit-parts answer: its numbers go as a Float64Array beside the text (transferred,
// not copied; JSON cost 0.4 s at N = 500 000, M = 50). Any other answer: the text alone.
function postReply(text, reply) {
  if (reply?.type !== 'fit-parts') { self.postMessage(text); return; }
  let parts;
  try {
    parts = take_fit_parts();
  } catch (e) {
    // The core is unusable (a panic): the retrain worker then lifts these chunks itself.
    self.postMessage(msg.failed(reply.id, 'worker', `the helper could not hand over its fit parts: ${e}`));
    return;
  }
  self.postMessage({ text, parts }, [parts.buffer]);
}

// The test hook a request asks for: its "debug" field, in test builds only.
function debugHook(text) {
  return TEST_HOOKS ? msg.parse(text)?.debug : undefined;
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

// Samples × (lifted dimension)² from which a fit splits on two cores as well: the fits this large
// gained from the split in bench-stages.mjs, while N ≤ 200 000 with M ≤ 25 (at most 1.8·10⁸)
// gained nothing (docs/performance.md).
const LARGE_FIT = 4e8;
function largeFit(config) {
  const n = Number(config?.samples), m = Number(config?.observables);
  return Number.isFinite(n) && Number.isFinite(m) && n * (5 + m) ** 2 >= LARGE_FIT;
}

// A k-means split (its seeding and Lloyd passes over two workers, the helper taking the second
// half of the chunks) needs cross-origin isolation for the SharedArrayBuffer (`cargo xtask serve` sends the
// COOP/COEP headers; an embedding page without them gets the one-worker k-means).
// "kmeans_split": true or false in a train request forces it either way.
// Unasked, it splits on four or more cores only: the two workers meet over a hundred times a
// k-means, so a third busy thread on their cores delays every meeting. On two cores without a
// GPU a worker beside an idle page gains (bench-split.mjs), but the page's own T change does
// not (bench-slider.mjs SPLIT_AB=1): the browser's software rasteriser repaints the page's
// text on the same two cores meanwhile (docs/performance.md).
const KMEANS_SPLIT_CORES = 4;
function kmeansSplitWanted(req) {
  if (req.split === false || req.kmeans_split === false || helperFails >= 3 || typeof Worker === 'undefined') return false;
  if (!self.crossOriginIsolated || typeof SharedArrayBuffer === 'undefined') return false;
  const cores = self.navigator?.hardwareConcurrency ?? 1;
  return req.kmeans_split === true || cores >= KMEANS_SPLIT_CORES;
}

// The swap buffer: a control block (Int32: the step each side has published, and an end flag)
// and four slots (two per side, used alternately by step, so a side never overwrites values
// the other may still be reading), each a length and up to `cap` values: one move count and,
// per chunk of 2048 clustered samples on a side, M counts and 5·M sums (DMDc clusters two
// sets of samples); the seeding's block sums and picks are smaller.
const SWAP_WAIT_MS = 2000;
const SWAP_SPINS = 4000;
function swapBuffer(config) {
  const rows = 2 * Math.max(1, Math.floor(Number(config?.samples)) || 1);
  const k = Math.max(1, Math.floor(Number(config?.observables)) || 1);
  const cap = 4 + (Math.ceil(Math.ceil(rows / 2048) / 2) + 1) * k * 6;
  return new SharedArrayBuffer(16 + 4 * (cap + 1) * 8);
}

// The swap function of `side` for the core (kmeans::Partner in src/kmeans.rs): publishes this
// side's values for the next step, waits (spinning briefly, then Atomics.wait) until the other
// side has published the same step, and returns a copy of its values; null when the other side
// is gone or slower than SWAP_WAIT_MS, or the split was ended (the core then says why, and the
// retrain worker clusters alone).
function swapper(sab, side, maxSpins = SWAP_SPINS) {
  const ctl = new Int32Array(sab, 0, 4);
  const f = new Float64Array(sab, 16);
  const cap = f.length / 4 - 1;
  const other = 1 - side;
  let step = 0;
  const swap = (mine) => {
    step += 1;
    if (mine.length > cap || Atomics.load(ctl, 2) !== 0) { endSwaps(sab); return null; }
    const slot = (s) => (2 * s + (step & 1)) * (cap + 1);
    f[slot(side)] = mine.length;
    f.set(mine, slot(side) + 1);
    Atomics.store(ctl, side, step);
    Atomics.notify(ctl, side);
    const t0 = performance.now();
    const deadline = t0 + SWAP_WAIT_MS;
    for (let spins = 0; ; spins++) {
      const seen = Atomics.load(ctl, other);
      if (seen >= step) break;
      if (Atomics.load(ctl, 2) !== 0) return null;
      if (spins < maxSpins) continue;
      const left = deadline - performance.now();
      if (left <= 0) { endSwaps(sab); return null; }
      if (spins === maxSpins) swap.sleeps += 1;
      Atomics.wait(ctl, other, seen, Math.min(left, 50));
    }
    swap.waited += performance.now() - t0;
    const at = slot(other);
    return f.slice(at + 1, at + 1 + f[at]);
  };
  // What the benchmarks report: time spent waiting for the other side, and how many of the
  // waits ended in Atomics.wait rather than in the spin.
  swap.waited = 0;
  swap.sleeps = 0;
  return swap;
}

function endSwaps(sab) {
  const ctl = new Int32Array(sab, 0, 4);
  Atomics.store(ctl, 2, 1);
  Atomics.notify(ctl, 0);
  Atomics.notify(ctl, 1);
}

// The helper's half of a k-means split (its centres are the retrain worker's, so they are not
// sent back) and, when asked, its half of the fit: the core's answer goes back (kmeans-done,
// fit-parts or failed).
async function clusterSide({ sab, request, spins, sent }) {
  const got = performance.timeOrigin + performance.now();
  const ok = await ready;
  const id = msg.parse(request)?.id ?? 0;
  let out;
  const swap = swapper(sab, 1, spins);
  const t0 = performance.now();
  if (ok !== true) out = msg.failed(id, 'worker', `the wasm core did not load in the helper: ${ok}`);
  else {
    try {
      out = handle_request_split(request, () => performance.now(), () => {}, swap);
    } catch (e) {
      out = msg.failed(id, 'worker', `the helper stopped: ${e}`);
    }
  }
  endSwaps(sab);
  // For the benchmarks: how late the request arrived, how long the helper took, how long it
  // waited for this side's swaps.
  const r = msg.parse(out);
  const helper = { arrived_ms: got - sent, ms: performance.now() - t0, swap_wait_ms: swap.waited };
  postReply(r ? JSON.stringify({ ...r, helper }) : out, r);
}

function helperStarted() {
  return startHelper().started === true;
}

// The roles (Worker names) that never start a helper.
const NO_HELPER = ['cck-helper', 'cck-search', 'cck-check'];

function startHelper() {
  if (helper) return helper;
  const w = new Worker(new URL('./worker.js', import.meta.url), { type: 'module', name: 'cck-helper' });
  if (moduleObj) w.postMessage(msg.moduleMessage(moduleObj));
  const waiting = new Map();
  w.onmessage = (ev) => {
    // Text, or a fit-parts answer's text with its numbers (postReply).
    const m = typeof ev.data === 'string' ? msg.parse(ev.data)
      : ev.data?.parts instanceof Float64Array ? { ...msg.parse(ev.data.text), parts: ev.data.parts } : null;
    if (m?.type === 'hello' && helper?.worker === w) helper.started = true;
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
  // ask: posts `message` (if any); with `answer`, resolves with the helper's fit-parts or failed reply
  // to job `id` (null if the helper is lost), else at once.
  const ask = ({ id, message, answer }) => new Promise((resolve) => {
    if (answer) waiting.set(id, resolve);
    if (message) w.postMessage(message);
    if (!answer) resolve(null);
  });
  helper = { worker: w, ask };
  return helper;
}

// A helper that failed is replaced at once (until three failures in a row), so that the next
// job finds the new one started.
function dropHelper() {
  if (!helper) return;
  helper.worker.terminate();
  helper = null;
  helperFails += 1;
  if (helperFails < 3) startHelper();
}

// One retrain split with the helper. With `kmeans`, the helper makes the same data and runs
// the other half of the k-means beside this worker (the two swap block sums and picks for
// each k-means++ centre and their chunks' cluster sums after each pass, through a
// SharedArrayBuffer). With `fit`, the helper makes the data
// (or keeps them from its k-means half) and, given the centres, lifts half of the fit's
// chunks; merged here in chunk order. Either way the model is the one-worker model, bit for bit.
async function trainSplit(req, progress, { kmeans, fit }) {
  const clock = () => performance.now();
  const h = startHelper();
  let exchange = null, sab = null;
  let theirs = null;
  if (kmeans) {
    sab = swapBuffer(req.config);
    // "swap_spins" (benchmarks only): how long a side spins before it sleeps in Atomics.wait.
    const spins = Number.isInteger(req.swap_spins) && req.swap_spins >= 0 ? req.swap_spins : SWAP_SPINS;
    exchange = swapper(sab, 0, spins);
    const part = msg.kmeansPart(req.id, req.config, fit);
    // With the fit split, the helper's answer is its half of the fit (or why it failed).
    // Test hook: a helper that never takes its side (this worker waits SWAP_WAIT_MS at its first
    // swap, then clusters alone).
    const message = TEST_HOOKS && req.debug === 'kmeans-helper-silent' ? null : msg.kmeansPartMessage({ sab, spins, request: part, sent: performance.timeOrigin + performance.now() });
    theirs = h.ask({ id: req.id, message, answer: fit });
  } else {
    h.worker.postMessage(msg.prepare(req.id, req.config));
  }
  const text = msg.train(req.id, req.config, { ...req, split: fit, kmeans_split: kmeans });
  let first;
  try {
    first = exchange ? handle_request_split(text, clock, progress, exchange) : handle_request(text, clock, progress);
  } finally {
    // Whatever happened here, the helper must not wait for another swap.
    if (sab) endSwaps(sab);
  }
  const begun = msg.parse(first);
  const swaps = exchange ? { swap_wait_ms: exchange.waited, swap_sleeps: exchange.sleeps } : {};
  // A k-means split that failed ran here alone (same centres): the helper is dropped, and this
  // worker lifts every chunk of a split fit.
  const lost = begun?.kmeans_split === 'alone';
  if (lost) dropHelper();
  else if (begun?.kmeans_split === 'helper') helperFails = 0;
  if (begun?.type !== 'fit-split') return begun && exchange ? JSON.stringify({ ...begun, ...swaps }) : first;
  if (lost) {
    handle_request(msg.fitLocal(req.id), clock, progress);
    const out = handle_request(msg.fitFinish(req.id), clock, progress);
    const reply = msg.parse(out);
    return reply ? JSON.stringify({ ...reply, ...swaps, split: 'alone' }) : out;
  }
  theirs ??= h.ask({ id: req.id, message: msg.fitPart(req.id, req.config, begun), answer: true });
  // Test hook: the helper is lost mid-job without a word (this worker must lift its chunks).
  if (TEST_HOOKS && req.debug === 'helper-lost') h.worker.terminate();
  const t0 = performance.now();
  handle_request(msg.fitLocal(req.id), clock, progress);
  const mine = performance.now() - t0;
  // Stale meanwhile: answer now rather than wait for the helper's half (its answer is dropped;
  // the next retrain gives up the pending fit).
  if (cancelCtl && Atomics.load(cancelCtl, 0) >= req.id) return msg.cancelled(req.id);
  // The helper's half is as much work as ours (plus making the data if it had none): give it
  // that long again, and at least a second, before lifting its chunks here.
  let timer;
  const late = new Promise((resolve) => { timer = setTimeout(() => resolve('late'), Math.max(1000, 3 * mine)); });
  const got = await Promise.race([theirs, late]);
  clearTimeout(timer);
  const parts = got && got !== 'late' && got.type === 'fit-parts' && got.parts instanceof Float64Array ? got.parts : null;
  if (!parts) dropHelper(); else helperFails = 0;
  if (parts) give_fit_parts(parts);
  const out = handle_request(msg.fitFinish(req.id), clock, progress);
  // Say who lifted the second half of the chunks ("helper", or "alone" when this worker did).
  const reply = msg.parse(out);
  return reply ? JSON.stringify({ ...reply, ...swaps, split: parts ? 'helper' : 'alone', ...(got?.helper ? { helper: got.helper } : {}) }) : out;
}

self.postMessage(msg.hello());
