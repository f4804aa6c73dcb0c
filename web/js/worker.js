// The retrain worker: the same wasm core as the page, one job at a time. Protocol (JSON strings):
//   page → worker  {type: 'module', module: WebAssembly.Module}  (first, not JSON: the page's compiled core)
//                  {"type":"train","id":n,"config":{scenario,tau,observables,dilation,samples,seed,method},"fresh":bool?}
//                  (the worker keeps its last data and centres and reuses them when only ε, the kernel, the
//                  ridge or the centring changed; "fresh": true recomputes every stage)
//   worker → page  {"type":"progress","id":n,"stage":"data|centres|fit|lqr","t":ms}
//                  {"type":"trained","id":n,"model":"<model JSON>","times":{…},"radius":ρ,…}
//                  {"type":"failed","id":n,"stage":"config|centres|fit|lqr|worker","message":"…"}
//                  {"type":"memory","bytes":n}  (after each job: the worker's wasm memory, for the soak test)
//   The search panel (search.js) sends {"type":"score","id":n,"config":{…},"trials":k} to a pool of
//   these workers → {"type":"scored","id":n,"row":{…search row},"model":"<model JSON>"|null,"ms":t}.
// A stale job is cancelled by terminating the worker (the page starts a fresh one).
import init, { handle_request, last_panic } from '../pkg/cck_lab.js';

let wasm = null;
let ready = null;
// The page sends its compiled core first ({type: 'module'}, js/wasm.js); without it the worker
// fetches and compiles the core itself.
function start(module) {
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
    const out = handle_request(text, () => performance.now(), (stage) => {
      self.postMessage(JSON.stringify({ type: 'progress', id, stage, t: performance.now() }));
    });
    self.postMessage(out);
  } catch (e) {
    let why = String(e);
    try { const p = last_panic(); if (p) why = `${p.replace(/\s+/g, " ")} (${e})`; } catch (_) { /* the instance is unusable: keep e */ }
    self.postMessage(JSON.stringify({ type: 'failed', id, stage: 'worker', message: `the retrain stopped: ${why}` }));
  }
}
self.postMessage(JSON.stringify({ type: 'hello' }));
