// The lab's configuration: defaults, limits, and the URL query string / element attributes it
// is read from. Pure functions (no DOM), so that they behave the same everywhere. The presets
// are the core's (src/presets.rs; the page reads them from the wasm module, js/wasm.js).

export const DEFAULTS = Object.freeze({
  scenario: 'walls-spring',
  tau: 2,
  observables: 9,
  dilation: 1.1,
  samples: 50000,
  seed: 1,
  method: 'cck',
  preset: '',
  speed: 1,
  scale: false,
  kmeans: 0,
  // The control law (docs/method.md §16): 'lqr' (the paper's; clipped at umax when set) or 'mpc'.
  controller: 'lqr',
  horizon: 30,
  // Bounds |u| ≤ umax and |F| ≤ fmax (N); 0 = no bound.
  umax: 0,
  fmax: 0,
  // The scene's antialiasing: auto (off when it makes frames late, view.js), on or off.
  antialias: 'auto',
});

// Only trainable values are offered: T must be larger than Δt = 0.01 s (docs/method.md §2: at
// T ≤ Δt the discretised pre-filter is not a stable low-pass), so T's range starts at 0.05 s.
export const LIMITS = Object.freeze({
  tau: { min: 0.05, max: 10, step: 0.01 },
  observables: { min: 1, max: 60, step: 1 },
  dilation: { min: 0.1, max: 20, step: 0.1 },
  samples: { min: 100, max: 500000, step: 100 },
  kmeans: { min: 0, max: 500000, step: 1000 },
  seed: { min: 0, max: 4294967295, step: 1 },
  speed: { min: 0.1, max: 4, step: 0.1 },
  // The page's MPC horizons: condensing costs O(H³·(5 + M)), on the page's thread.
  horizon: { min: 1, max: 100, step: 1 },
  // 0 (no bound) or 0.5…50 N.
  umax: { min: 0, max: 50, step: 0.5 },
  fmax: { min: 0, max: 50, step: 0.5 },
});

export const CONTROLLERS = [
  ['lqr', 'LQR (the paper; clipped at u_max)'],
  ['mpc', 'MPC (honours u_max and F_max)'],
];

// The law as Lab.set_control takes it: no bound is Infinity.
export function controlArgs(config) {
  const bound = (v) => (v > 0 ? v : Infinity);
  return [config.controller, config.controller === 'mpc' ? config.horizon : 0, bound(config.umax), config.controller === 'mpc' ? bound(config.fmax) : Infinity];
}

// The law as the worker protocol's `control` (src/web/protocol.rs WebControl): bounds absent
// when there are none.
export function controlMessage(config) {
  const c = { controller: config.controller };
  if (config.controller === 'mpc') c.horizon = config.horizon;
  if (config.umax > 0) c.u_max = config.umax;
  if (config.controller === 'mpc' && config.fmax > 0) c.f_max = config.fmax;
  return c;
}

// The law in a few words: "LQR", "LQR clipped at |u| ≤ 5 N", "MPC (H = 30, |u| ≤ 5 N, |F| ≤ 2 N)".
export function describeControl(config) {
  const b = [];
  if (config.umax > 0) b.push(`|u| ≤ ${fmt(config.umax)} N`);
  if (config.controller === 'mpc') {
    if (config.fmax > 0) b.push(`|F| ≤ ${fmt(config.fmax)} N`);
    return `MPC (H = ${config.horizon}${b.length ? `, ${b.join(', ')}` : ', no bounds'})`;
  }
  return b.length ? `LQR clipped at ${b[0]}` : 'LQR';
}

export const SCENARIOS = [
  ['canonical', 'canonical (no walls)'],
  ['walls', 'walls'],
  ['walls-spring', 'walls + torsional spring'],
];

export const METHODS = [
  ['cck', 'CCK (analytic B)'],
  ['dmdc', 'DMDc (B from data)'],
];

// Short keys in the URL and in attributes.
const KEYS = {
  scenario: ['scenario'],
  tau: ['T', 'tau'],
  observables: ['M', 'observables'],
  dilation: ['eps', 'dilation', 'epsilon'],
  samples: ['N', 'samples'],
  seed: ['seed'],
  method: ['method'],
  preset: ['preset'],
  speed: ['speed'],
  scale: ['scale'],
  kmeans: ['kmeans', 'kmeans_sample'],
  controller: ['ctrl', 'controller'],
  horizon: ['H', 'horizon'],
  umax: ['umax', 'u_max', 'u-max'],
  fmax: ['fmax', 'f_max', 'f-max'],
  antialias: ['antialias', 'aa'],
};

// A numeric setting from its text, or undefined (the caller keeps the default, `fallback`) with
// a warning. A value outside the limits falls back to the default rather than to the nearest
// limit: a clamp can land on a value that does not train, or is far from what was meant.
function num(key, raw, lim, integer, fallback, warnings) {
  const v = Number(raw);
  if (raw.trim() === '' || !Number.isFinite(v)) {
    warnings.push(`${key}=${raw} is not a number; using the default ${fallback}`);
    return undefined;
  }
  if (integer && !Number.isInteger(v)) {
    warnings.push(`${key}=${raw} must be a whole number; using ${Math.round(v)}`);
  }
  // A fraction to the digits its control shows (fmt), as the address bar writes it: the value
  // shown is the value trained, and a link read back gives the same settings.
  const r = (integer ? Math.round(v) : Number(fmt(v))) + 0; // + 0 turns -0 into 0
  if (r < lim.min || r > lim.max) {
    warnings.push(`${key}=${raw} is outside ${lim.min}…${lim.max}; using the default ${fallback}`);
    return undefined;
  }
  return r;
}

// Reads a configuration from a lookup function (URLSearchParams.get or getAttribute); `presets`
// are the preset names allowed. Returns { config, warnings }: bad values fall back to defaults
// with a readable warning.
export function parseConfig(get, { presets = [], base = DEFAULTS } = {}) {
  const config = { ...base };
  const warnings = [];
  let usedKey = '';
  const raw = (k) => {
    for (const key of KEYS[k]) {
      const v = get(key);
      if (v !== null && v !== undefined) { usedKey = key; return String(v); }
    }
    return null;
  };
  const s = raw('scenario');
  if (s !== null) {
    if (SCENARIOS.some(([id]) => id === s)) config.scenario = s;
    else warnings.push(`scenario=${s} is unknown (allowed: canonical, walls, walls-spring); using ${config.scenario}`);
  }
  const m = raw('method');
  if (m !== null) {
    const ml = m.toLowerCase();
    if (ml === 'cck' || ml === 'dmdc') config.method = ml;
    else warnings.push(`method=${m} is unknown (allowed: cck, dmdc); using ${config.method}`);
  }
  const sc = raw('scale');
  if (sc !== null) {
    const v = sc.toLowerCase();
    if (['1', 'true', 'yes', 'on'].includes(v)) config.scale = true;
    else if (['0', 'false', 'no', 'off'].includes(v)) config.scale = false;
    else warnings.push(`scale=${sc} is unknown (allowed: 1 or 0); using ${config.scale ? 1 : 0}`);
  }
  const c = raw('controller');
  if (c !== null) {
    const cl = c.toLowerCase();
    if (cl === 'lqr' || cl === 'mpc') config.controller = cl;
    else warnings.push(`${usedKey}=${c} is unknown (allowed: lqr, mpc); using ${config.controller}`);
  }
  const aa = raw('antialias');
  if (aa !== null) {
    const v = aa.toLowerCase();
    if (['auto', 'on', 'off'].includes(v)) config.antialias = v;
    else warnings.push(`${usedKey}=${aa} is unknown (allowed: auto, on, off); using ${config.antialias}`);
  }
  const p = raw('preset');
  if (p !== null && p !== '') {
    if (presets.includes(p)) config.preset = p;
    else warnings.push(`preset=${p} is unknown (allowed: ${presets.join(', ')}); ignoring it`);
  }
  for (const [k, integer] of [['tau', false], ['observables', true], ['dilation', false],
                              ['samples', true], ['kmeans', true], ['seed', true], ['speed', false],
                              ['horizon', true], ['umax', false], ['fmax', false]]) {
    const r = raw(k);
    if (r === null) continue;
    const v = num(usedKey, r, LIMITS[k], integer, config[k], warnings);
    if (v !== undefined) config[k] = v;
  }
  return { config, warnings };
}

// The URL query string of a configuration (only what differs from the defaults).
export function toQuery(config) {
  const q = new URLSearchParams();
  const short = { scenario: 'scenario', tau: 'T', observables: 'M', dilation: 'eps', samples: 'N',
                  kmeans: 'kmeans', seed: 'seed', method: 'method', preset: 'preset', speed: 'speed',
                  controller: 'ctrl', horizon: 'H', umax: 'umax', fmax: 'fmax', antialias: 'antialias' };
  // Numbers as the controls show them (fmt): a preset's stored T = 1.9999999999999543 is T=2.
  const shown = (k, v) => (typeof v === 'number' && !Number.isInteger(v) ? fmt(v) : String(v));
  for (const [k, key] of Object.entries(short)) {
    if (config[k] !== DEFAULTS[k] && config[k] !== '' && config[k] !== undefined && shown(k, config[k]) !== shown(k, DEFAULTS[k])) q.set(key, shown(k, config[k]));
  }
  if (config.scale) q.set('scale', '1');
  return q.toString();
}

// The settings the worker trains with.
export function trainConfig(config) {
  return {
    scenario: config.scenario,
    tau: config.tau,
    observables: config.observables,
    dilation: config.dilation,
    samples: config.samples,
    seed: config.seed,
    method: config.method,
    scale_states: !!config.scale,
    kmeans_sample: config.kmeans,
  };
}

export function fmt(v, digits = 3) {
  if (!Number.isFinite(v)) return '—';
  return String(Number(v.toPrecision(digits)));
}
