// The worker protocol's messages, built here and nowhere else. What each one means, its fields
// and its answers: src/web/protocol.rs (the Rust `Request` and `Reply` the core parses and
// writes). JSON text, except the three control messages at the end, which carry what JSON
// cannot (a compiled module, SharedArrayBuffers).

const text = (message) => JSON.stringify(message);

// ---------- requests ----------
// `extra`: the fields worker.js reads before the core (split, kmeans_split, fit_split,
// swap_spins, debug) and fresh; benchmarks and tests add them.
export const train = (id, config, extra = {}) => text({ type: 'train', id, config, ...extra });
export const score = (id, config, trials) => text({ type: 'score', id, config, trials });
// The health of a model (its JSON) under a control law over starts first … first + trials − 1.
export const check = (id, model, scenario, control, first, trials) => text({ type: 'check', id, model, scenario, control, first, trials });
export const prepare = (id, config) => text({ type: 'prepare', id, config });
export const fitPart = (id, config, { centres, lo, hi }) => text({ type: 'fit-part', id, config, centres, lo, hi });
export const fitLocal = (id) => text({ type: 'fit-local', id });
export const fitFinish = (id) => text({ type: 'fit-finish', id });
export const kmeansPart = (id, config, split) => text({ type: 'kmeans-part', id, config, split });

// ---------- replies worker.js writes itself ----------
export const failed = (id, stage, message) => text({ type: 'failed', id, stage, message });
export const cancelled = (id) => text({ type: 'cancelled', id });
export const progress = (id, stage, t) => text({ type: 'progress', id, stage, t });
export const memory = (bytes) => text({ type: 'memory', bytes });
export const hello = () => text({ type: 'hello' });

// A message's object, or null when it is not JSON.
export function parse(message) {
  try { return JSON.parse(message); } catch (_) { return null; }
}

// ---------- control messages (objects) ----------
export const moduleMessage = (module) => ({ type: 'module', module });
export const cancelBuffer = (sab) => ({ type: 'cancel-buffer', sab });
// The helper's side of a k-means split: the swap buffer and the kmeans-part request's text.
export const kmeansPartMessage = ({ sab, spins, request, sent }) => ({ type: 'kmeans-part', sab, spins, request, sent });
