// The wasm core, compiled once per page. Every worker the page starts (the retrain worker, the
// search pool) gets the same compiled WebAssembly.Module by postMessage instead of fetching and
// compiling the 2 MB module again: a restarted worker (after a stale job was cancelled) is ready
// at once, and V8 shares the module's optimised code between the page and its workers.
import init, * as exports from '../pkg/cck_lab.js';
import { moduleMessage } from './protocol.js';

let compiled = null;
let ready = null;

async function compile() {
  const url = new URL('../pkg/cck_lab_bg.wasm', import.meta.url);
  try {
    return await WebAssembly.compileStreaming(fetch(url));
  } catch (_) {
    // A server that does not send application/wasm: compile from the bytes.
    const r = await fetch(url);
    if (!r.ok) throw new Error(`${url.pathname}: HTTP ${r.status}`);
    return WebAssembly.compile(await r.arrayBuffer());
  }
}

// Instantiates the core on the page (once). Resolves to the core: `exports` (the module's
// functions and classes: Lab, create_renderer, …), `memory` (its wasm memory) and the constants
// the page shares with Rust, read from the core rather than copied: DT (the simulation step, s),
// STRIDE (values per history sample), PLAN_STRIDE (values per step of the MPC's plan),
// HEALTH_TRIALS (starts of a closed-loop health check) and PRESETS (the paper's controllers by key: label,
// scenario, file; src/presets.rs).
export function loadCore() {
  if (!ready) {
    ready = compile().then(async (m) => {
      compiled = m;
      const instance = await init({ module_or_path: m });
      const presets = JSON.parse(exports.presets());
      return Object.freeze({
        exports,
        memory: instance.memory,
        DT: exports.dt(),
        STRIDE: exports.stride(),
        PLAN_STRIDE: exports.plan_stride(),
        HEALTH_TRIALS: exports.health_trials(),
        PRESETS: Object.freeze(Object.fromEntries(presets.map((p) => [p.key, Object.freeze(p)]))),
      });
    });
    ready.catch(() => { ready = null; });
  }
  return ready;
}

// Starts a worker of js/worker.js and hands it the compiled core (when the page has it; the
// worker loads the core itself otherwise). `name` is the worker's role: 'cck-search' for the
// search pool (its workers never start a helper), 'cck-retrain' for the lab's retrain worker.
export function startWorker(name = 'cck-retrain') {
  const w = new Worker(new URL('./worker.js', import.meta.url), { type: 'module', name });
  if (compiled) w.postMessage(moduleMessage(compiled));
  return w;
}
