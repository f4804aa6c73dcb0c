// The search panel (full mode only): a grid over (M, ε) at the lab's current T, scenario and fit,
// every cell trained and scored as one `cck search` grid point (the authors' loss, docs/method.md §12, and
// the paper's metrics) in a pool of Web Workers, drawn as two heatmaps (loss, success rate) as
// the cells arrive. Clicking a cell loads its model into the live simulation.
//
// The workers are the retrain worker (worker.js) with "score" requests, one a cell (the
// worker protocol: src/web/protocol.rs).
// Changing T, the scenario or the fit method in the lab cancels a running grid (its heatmap is
// for one T, scenario and method); stop and cancel terminate the workers.
import { LIMITS, SCENARIOS, METHODS, fmt } from './config.js';
import { el } from './dom.js';
import { startWorker } from './wasm.js';
import { paletteFor } from './plots.js';
import * as msg from './protocol.js';

const SEARCH_LIMITS = Object.freeze({
  observables: { min: LIMITS.observables.min, max: LIMITS.observables.max },
  dilation: { min: LIMITS.dilation.min, max: LIMITS.dilation.max },
  samples: { min: LIMITS.samples.min, max: LIMITS.samples.max },
  seed: { min: LIMITS.seed.min, max: LIMITS.seed.max },
  trials: { min: 1, max: 1000 }, // MAX_TRIALS in src/web/protocol.rs
  values: 12, // per list
});

const SEARCH_DEFAULTS = Object.freeze({
  observables: '3, 5, 7, 9, 12, 16, 25',
  dilation: '0.5, 1.1, 1.5, 2.1, 3, 6',
  samples: 20000,
  trials: 100,
});

// What counts as a success in the success-rate map (fields of the row's `metrics`).
const SUCCESS = [
  ['frac_mse_below_1', 'full-state MSE < 1 (final 1 s)'],
  ['frac_settled', 'settled (final ‖q‖² < 1e-3)'],
  ['frac_all_three', 'all three §IV.B thresholds'],
];
const defaultSuccess = (scenario) => (scenario === 'walls' ? 'frac_mse_below_1' : 'frac_settled');

// Workers in the pool: one core left for the page (its frames and its retrain worker), at
// most 4: on two cores one worker, so the lab keeps its frame rate while a search runs.
function poolSize(cores = globalThis.navigator?.hardwareConcurrency) {
  const c = Number.isFinite(cores) && cores > 0 ? cores : 2;
  return Math.max(1, Math.min(c - 1, 4));
}

// A list of numbers ("3, 5 7;9"): { values } sorted and without repeats, or { error } in words.
function parseList(text, { name, integer, min, max, count = SEARCH_LIMITS.values }) {
  const allowed = `allowed: ${integer ? 'whole numbers' : 'numbers'} ${min}…${max}, separated by commas or spaces, at most ${count}`;
  const parts = String(text).split(/[\s,;]+/).filter(Boolean);
  if (!parts.length) return { error: `${name}: enter at least one value (${allowed})` };
  const values = [];
  for (const p of parts) {
    const v = Number(p);
    if (!Number.isFinite(v)) return { error: `${name}: "${p}" is not a number (${allowed})` };
    if (integer && !Number.isInteger(v)) return { error: `${name}: ${p} is not a whole number (${allowed})` };
    if (v < min || v > max) return { error: `${name}: ${p} is outside ${min}…${max} (${allowed})` };
    values.push(v);
  }
  const uniq = [...new Set(values)].sort((a, b) => a - b);
  if (uniq.length > count) return { error: `${name}: ${uniq.length} values is too many (${allowed})` };
  return { values: uniq };
}

// One whole number in a range: { value } or { error }.
function parseCount(text, { name, min, max }) {
  const t = String(text).trim();
  const v = Number(t);
  if (t === '' || !Number.isFinite(v) || !Number.isInteger(v) || v < min || v > max) {
    return { error: `${name}: "${t}" is not allowed (allowed: a whole number ${min}…${max})` };
  }
  return { value: v };
}

// Colour maps (viridis, 5 stops, linear in between); t in [0, 1].
const VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
function colour(t) {
  const x = Math.min(1, Math.max(0, t)) * (VIRIDIS.length - 1);
  const i = Math.min(VIRIDIS.length - 2, Math.floor(x));
  const f = x - i;
  const c = VIRIDIS[i].map((a, k) => Math.round(a + f * (VIRIDIS[i + 1][k] - a)));
  return { css: `rgb(${c[0]},${c[1]},${c[2]})`, dark: 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] < 140 };
}


// The authors' loss of a failed candidate (search::FAILED_LOSS).
const FAILED_LOSS = 1000;
// A cell whose loss trials diverged: each mean |state| is FAILED_LOSS, so its loss is the cap,
// FAILED_LOSS × ‖weights‖ (58 300 with walls, 53 900 canonical; src/search.rs loss_weights).
const capped = (row) => Array.isArray(row?.mean_abs) && row.mean_abs.every((v) => v === FAILED_LOSS);
const label = (list, id) => list.find(([k]) => k === id)?.[1] ?? id;
const pct = (v) => (Number.isFinite(v) ? `${Math.round(100 * v)} %` : '—');

export class SearchPanel {
  constructor(app, container) {
    this.app = app;
    this.cells = [];
    this.grid = null;
    this.slots = [];
    this.state = 'idle';
    this.nextId = 1;
    this.selected = null;
    this.focus = null;
    this.successTouched = false;
    this.workersUsed = new Set();
    this.build(container);
    // The heatmap is for one T, scenario and fit: changing them in the lab cancels a running grid.
    // Sliders and selects fire input/change (their own handlers update app.cfg first); presets
    // and imports change the model status.
    const check = () => this.checkLabSettings();
    app.root.addEventListener('input', check);
    app.root.addEventListener('change', check);
    if (app.status) new MutationObserver(check).observe(app.status, { attributes: true, attributeFilter: ['data-model-version'] });
  }

  // ---------- DOM ----------
  build(container) {
    const field = (text, input, hint) => el('label', { class: 'cck-field' }, el('span', { text }), input, hint && el('small', { class: 'cck-search-hint', text: hint }));
    const textIn = (value, aria, testid) => el('input', { type: 'text', value, 'aria-label': aria, 'data-testid': testid, spellcheck: 'false', autocomplete: 'off' });
    this.inM = textIn(SEARCH_DEFAULTS.observables, 'observables M to try', 'search-m');
    this.inE = textIn(SEARCH_DEFAULTS.dilation, 'dilations ε to try', 'search-eps');
    this.inN = el('input', { type: 'number', min: SEARCH_LIMITS.samples.min, max: SEARCH_LIMITS.samples.max, step: 100, value: SEARCH_DEFAULTS.samples, 'aria-label': 'samples N per cell', 'data-testid': 'search-n' });
    this.inSeed = el('input', { type: 'number', min: 0, step: 1, value: this.app.cfg.seed, 'aria-label': 'training seed', 'data-testid': 'search-seed' });
    this.inTrials = el('input', { type: 'number', min: SEARCH_LIMITS.trials.min, max: SEARCH_LIMITS.trials.max, step: 1, value: SEARCH_DEFAULTS.trials, 'aria-label': 'evaluation trials per cell', 'data-testid': 'search-trials' });
    this.successSel = el('select', { 'aria-label': 'success criterion', 'data-testid': 'search-success' });
    for (const [id, text] of SUCCESS) this.successSel.append(el('option', { value: id, text }));
    this.successSel.value = defaultSuccess(this.app.cfg.scenario);
    this.successSel.addEventListener('change', () => { this.successTouched = true; this.draw(); });
    for (const i of [this.inM, this.inE, this.inN, this.inSeed, this.inTrials]) i.addEventListener('input', () => this.validate());

    this.startBtn = el('button', { type: 'button', class: 'cck-primary', 'data-testid': 'search-start', text: 'start search', onclick: () => this.start() });
    this.stopBtn = el('button', { type: 'button', 'data-testid': 'search-stop', text: 'stop', disabled: true, onclick: () => this.stop('stopped') });
    this.errors = el('div', { class: 'cck-search-errors', 'data-testid': 'search-errors', role: 'alert', hidden: true });
    this.forLine = el('div', { class: 'cck-search-for', 'data-testid': 'search-for' });
    this.statusEl = el('div', { class: 'cck-search-status', 'data-testid': 'search-status', role: 'status', text: 'idle' });
    this.canvasLoss = el('canvas', { class: 'cck-heatmap', 'data-testid': 'search-heatmap-loss', tabindex: '0', 'aria-label': 'heatmap of the loss over M and ε; click a cell to load its model' });
    this.canvasSuccess = el('canvas', { class: 'cck-heatmap', 'data-testid': 'search-heatmap-success', tabindex: '0', 'aria-label': 'heatmap of the success rate over M and ε; click a cell to load its model' });
    // What the loss cap means, shown while a cell has it (draw).
    this.capNote = el('div', { class: 'cck-search-cap', 'data-testid': 'search-loss-cap', hidden: true });
    this.detail = el('div', { class: 'cck-search-detail', 'data-testid': 'search-detail', text: 'Hover over a cell for its numbers; click it (or Enter) to run its controller in the lab.' });

    const form = el('div', { class: 'cck-search-form' },
      field('observables M', this.inM, `whole numbers ${SEARCH_LIMITS.observables.min}…${SEARCH_LIMITS.observables.max}`),
      field('dilations ε', this.inE, `${SEARCH_LIMITS.dilation.min}…${SEARCH_LIMITS.dilation.max}`),
      field('samples N', this.inN, `${SEARCH_LIMITS.samples.min}…${SEARCH_LIMITS.samples.max}`),
      field('seed', this.inSeed),
      field('trials per cell', this.inTrials, `1…${SEARCH_LIMITS.trials.max}; the paper uses 1000`),
      field('success means', this.successSel));
    const maps = el('div', { class: 'cck-search-maps' }, this.canvasLoss, this.canvasSuccess);
    this.body = el('div', { class: 'cck-search-body' },
      el('p', { class: 'cck-search-intro', text: `Every cell trains the whole pipeline at (M, ε) for the lab's current T, scenario and fit, then scores it as the command-line search (cck search) does: the authors' loss (three closed-loop trials, weighted mean |x|, |θ|, |ẋ|, |θ̇|; lower is better) and the success rate over the evaluation trials. The paper's protocol evaluates 1000 trials; the page defaults to ${SEARCH_DEFAULTS.trials} for speed (a rate is then good to about ±5 %). The cells run in ${poolSize()} Web Workers.` }),
      form,
      el('div', { class: 'cck-row' }, this.startBtn, this.stopBtn, this.forLine),
      this.errors, this.statusEl, maps, this.capNote, this.detail);
    this.summary = el('summary', { text: 'Search over (M, ε): heatmaps of the loss and the success rate' });
    this.root = el('details', { class: 'cck-search', 'data-testid': 'search-panel', 'data-state': 'idle', 'data-cells-done': '0', 'data-cells-total': '0', 'data-cells-failed': '0', 'data-workers': String(poolSize()), 'data-workers-used': '0' },
      this.summary, this.body);
    this.root.addEventListener('toggle', () => { if (this.root.open) { this.showFor(); this.draw(); } });
    for (const c of [this.canvasLoss, this.canvasSuccess]) this.bindCanvas(c);
    new ResizeObserver(() => this.draw()).observe(maps);
    container.append(this.root);
    this.showFor();
    this.draw();
  }

  showFor() {
    const c = this.app.cfg;
    const g = this.grid;
    const now = `at T = ${fmt(c.tau)} s · ${label(SCENARIOS, c.scenario)} · ${label(METHODS, c.method)}`;
    this.forLine.textContent = g && (g.tau !== c.tau || g.scenario !== c.scenario || g.method !== c.method || !!g.scale !== !!c.scale)
      ? `${now} (the heatmap below is for T = ${fmt(g.tau)} s · ${label(SCENARIOS, g.scenario)} · ${label(METHODS, g.method)})`
      : now;
  }

  // Reads and checks the inputs: { grid } or { errors } (shown under the buttons).
  validate() {
    const errors = [];
    const mark = (input, r) => { input.classList.toggle('cck-invalid', !!r.error); input.setAttribute('aria-invalid', r.error ? 'true' : 'false'); if (r.error) errors.push(r.error); return r; };
    const m = mark(this.inM, parseList(this.inM.value, { name: 'observables M', integer: true, ...SEARCH_LIMITS.observables }));
    const e = mark(this.inE, parseList(this.inE.value, { name: 'dilations ε', integer: false, ...SEARCH_LIMITS.dilation }));
    const n = mark(this.inN, parseCount(this.inN.value, { name: 'samples N', ...SEARCH_LIMITS.samples }));
    const s = mark(this.inSeed, parseCount(this.inSeed.value, { name: 'seed', ...SEARCH_LIMITS.seed }));
    const t = mark(this.inTrials, parseCount(this.inTrials.value, { name: 'trials per cell', ...SEARCH_LIMITS.trials }));
    this.errors.replaceChildren(...errors.map((x) => el('div', { text: x })));
    this.errors.hidden = errors.length === 0;
    this.startBtn.disabled = errors.length > 0 || this.state === 'running';
    if (errors.length) return { errors };
    const c = this.app.cfg;
    return { grid: { scenario: c.scenario, tau: c.tau, method: c.method, scale: !!c.scale, ms: m.values, eps: e.values, samples: n.value, seed: s.value, trials: t.value } };
  }

  // ---------- the worker pool ----------
  // opts.workers overrides the pool size (benchmarks: one worker against the pool).
  start(opts = {}) {
    const v = this.validate();
    if (!v.grid) return;
    this.stop(null);
    const g = v.grid;
    if (!this.successTouched) this.successSel.value = defaultSuccess(g.scenario);
    this.grid = g;
    this.cells = [];
    g.ms.forEach((m, i) => g.eps.forEach((e, j) => this.cells.push({ i, j, m, e, state: 'pending' })));
    this.queue = this.cells.map((_, k) => k);
    this.selected = null;
    this.focus = null;
    this.why = '';
    this.workersUsed = new Set();
    this.restarts = 0;
    // Rows of about 34 px (CSSOM, allowed by the page's CSP; set here, not while drawing, so
    // that the resize observer does not loop).
    const height = `${Math.max(200, Math.min(460, g.ms.length * 34 + 74))}px`;
    for (const c of [this.canvasLoss, this.canvasSuccess]) c.style.height = height;
    this.t0 = performance.now();
    this.tEnd = 0;
    this.setState('running');
    const n = Math.min(opts.workers ?? poolSize(), this.cells.length);
    this.poolN = n;
    this.slots = [];
    for (let k = 0; k < n; k++) this.slots.push(this.spawn(k));
    for (const s of this.slots) this.dispatch(s);
    this.root.open = true;
    this.showFor();
    this.update();
  }

  spawn(index) {
    const slot = { index, worker: null, job: null };
    const w = startWorker('cck-search');
    w.onmessage = (ev) => this.onMessage(slot, ev.data);
    w.onerror = (ev) => { ev.preventDefault?.(); this.onWorkerDied(slot, ev.message || 'the worker could not start'); };
    slot.worker = w;
    return slot;
  }

  dispatch(slot) {
    if (this.state !== 'running' || !slot.worker) return;
    const k = this.queue.shift();
    if (k === undefined) { slot.job = null; this.finishIfDone(); return; }
    const c = this.cells[k];
    const g = this.grid;
    c.state = 'running';
    c.worker = slot.index;
    slot.job = { id: this.nextId++, cell: k };
    const config = { scenario: g.scenario, tau: g.tau, observables: c.m, dilation: c.e, samples: g.samples, seed: g.seed, method: g.method, scale_states: !!g.scale };
    slot.worker.postMessage(msg.score(slot.job.id, config, g.trials));
  }

  onMessage(slot, text) {
    const m = msg.parse(text);
    if (!m) return;
    if (m.type === 'hello' || m.type === 'progress') return;
    if (!slot.job || m.id !== slot.job.id) return;
    const c = this.cells[slot.job.cell];
    slot.job = null;
    if (m.type === 'scored') {
      c.row = m.row;
      c.model = m.model;
      c.ms = m.ms;
      c.state = m.row?.lqr_ok && m.model ? 'done' : 'failed';
      c.error = m.row?.error ?? (c.state === 'failed' ? 'no model' : undefined);
      this.workersUsed.add(slot.index);
    } else {
      c.state = 'failed';
      c.error = `${m.stage === 'worker' ? 'the worker stopped' : 'this setting cannot be trained'}: ${m.message}`;
      if (m.stage === 'worker') { this.onWorkerDied(slot, null); this.update(); return; }
    }
    this.update();
    this.dispatch(slot);
  }

  // A worker that crashed: its cell is marked failed, a fresh worker takes the slot (a few times).
  onWorkerDied(slot, message) {
    if (slot.job) {
      const c = this.cells[slot.job.cell];
      c.state = 'failed';
      c.error = `the worker stopped: ${message}`;
      slot.job = null;
    }
    slot.worker?.terminate();
    slot.worker = null;
    if (this.state !== 'running') return;
    if (this.restarts++ < 2 * this.slots.length) {
      const fresh = this.spawn(slot.index);
      this.slots[this.slots.indexOf(slot)] = fresh;
      this.dispatch(fresh);
    } else if (this.slots.every((s) => !s.worker)) {
      this.stop('stopped', 'the workers keep failing; the search stopped');
    }
    this.update();
  }

  finishIfDone() {
    if (this.state === 'running' && this.cells.every((c) => c.state === 'done' || c.state === 'failed')) {
      this.tEnd = performance.now();
      this.stop('done');
    }
  }

  // Terminates the workers; the cells not scored stay empty. state: 'stopped' | 'cancelled' | 'done' | null (silent).
  stop(state, why = '') {
    for (const s of this.slots) s.worker?.terminate();
    this.slots = [];
    for (const c of this.cells) if (c.state === 'running') c.state = 'pending';
    this.queue = [];
    if (state) {
      if (!this.tEnd) this.tEnd = performance.now();
      this.why = why;
      this.setState(state);
      this.update();
    }
  }

  checkLabSettings() {
    this.showFor();
    const g = this.grid;
    if (this.state !== 'running' || !g) return;
    const c = this.app.cfg;
    const what = [];
    if (c.tau !== g.tau) what.push(`T changed to ${fmt(c.tau)} s`);
    if (c.scenario !== g.scenario) what.push(`the scenario changed to ${c.scenario}`);
    if (c.method !== g.method) what.push(`the fit changed to ${c.method}`);
    if (!!c.scale !== !!g.scale) what.push(c.scale ? 'state scaling was switched on' : 'state scaling was switched off');
    if (what.length) this.stop('cancelled', `${what.join(', ')}; the grid was for T = ${fmt(g.tau)} s, ${g.scenario}, ${g.method}. Start again for the new setting.`);
  }

  setState(s) {
    this.state = s;
    this.root.setAttribute('data-state', s);
    this.startBtn.disabled = s === 'running';
    this.stopBtn.disabled = s !== 'running';
    this.startBtn.textContent = s === 'running' ? 'searching…' : 'start search';
  }

  update() {
    const done = this.cells.filter((c) => c.state === 'done' || c.state === 'failed');
    const failed = this.cells.filter((c) => c.state === 'failed').length;
    this.root.setAttribute('data-cells-done', String(done.length));
    this.root.setAttribute('data-cells-total', String(this.cells.length));
    this.root.setAttribute('data-cells-failed', String(failed));
    this.root.setAttribute('data-workers-used', String(this.workersUsed.size));
    const secs = ((this.state === 'running' ? performance.now() : this.tEnd || performance.now()) - (this.t0 ?? 0)) / 1000;
    const rate = secs > 0 ? done.length / secs : 0;
    this.rate = rate;
    const best = this.best();
    const parts = [`${done.length} / ${this.cells.length} cells`];
    if (failed) parts.push(`${failed} failed`);
    const nw = this.poolN ?? 0;
    parts.push(`${nw} worker${nw === 1 ? '' : 's'}`);
    if (done.length) parts.push(`${secs.toFixed(1)} s (${rate.toFixed(2)} cells/s)`);
    if (best) parts.push(`best loss ${fmt(best.row.loss, 4)} at M=${best.m}, ε=${fmt(best.e)}`);
    const head = { running: 'searching', done: 'done', stopped: 'stopped', cancelled: 'cancelled', idle: 'idle' }[this.state];
    this.statusEl.textContent = `${head}: ${parts.join(' · ')}${this.why && this.state !== 'running' ? ` — ${this.why}` : ''}`;
    this.statusEl.classList.toggle('cck-failed', this.state === 'cancelled');
    this.draw();
  }

  best() {
    let b = null;
    for (const c of this.cells) if (c.state === 'done' && (!b || c.row.loss < b.row.loss)) b = c;
    return b;
  }

  // ---------- heatmaps ----------
  layout(canvas) {
    const g = this.grid;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    const L = 46, R = 62, T = 30, B = 34;
    const nr = g ? g.ms.length : 1, nc = g ? g.eps.length : 1;
    return { w, h, L, R, T, B, nr, nc, cw: Math.max(1, (w - L - R) / nc), ch: Math.max(1, (h - T - B) / nr) };
  }

  cellAt(canvas, x, y) {
    if (!this.grid) return null;
    const l = this.layout(canvas);
    const j = Math.floor((x - l.L) / l.cw), i = Math.floor((y - l.T) / l.ch);
    if (i < 0 || j < 0 || i >= l.nr || j >= l.nc) return null;
    return this.cells[i * l.nc + j] ?? null;
  }

  // Client coordinates of the centre of the cell (M, ε) on the loss map (for tests).
  cellCenter(m, e, which = 'loss') {
    const canvas = which === 'loss' ? this.canvasLoss : this.canvasSuccess;
    const c = this.cells.find((x) => x.m === m && Math.abs(x.e - e) < 1e-12);
    if (!c) return null;
    const l = this.layout(canvas);
    const r = canvas.getBoundingClientRect();
    return { x: r.left + l.L + (c.j + 0.5) * l.cw, y: r.top + l.T + (c.i + 0.5) * l.ch };
  }

  describeCell(c) {
    const at = `M=${c.m}, ε=${fmt(c.e)}`;
    if (c.state === 'pending') return `${at}: not scored yet`;
    if (c.state === 'running') return `${at}: training and scoring…`;
    if (c.state === 'failed') return `${at}: failed — ${c.error}`;
    const r = c.row, mt = r.metrics;
    const rates = mt ? ` · MSE < 1 in ${pct(mt.frac_mse_below_1)}, settled in ${pct(mt.frac_settled)}, all three §IV.B thresholds in ${pct(mt.frac_all_three)} of ${mt.trials} trials` : '';
    const cap = capped(r) ? ` (the loss cap: a loss trial diverged, so each mean |state| counts as ${FAILED_LOSS}, the authors' failure value)` : '';
    return `${at}: loss ${fmt(r.loss, 4)}${cap}${rates} · ${Math.round(c.ms)} ms in worker ${c.worker + 1} · click to run it`;
  }

  bindCanvas(canvas) {
    const pos = (ev) => { const r = canvas.getBoundingClientRect(); return this.cellAt(canvas, ev.clientX - r.left, ev.clientY - r.top); };
    canvas.addEventListener('mousemove', (ev) => {
      const c = pos(ev);
      const t = c ? this.describeCell(c) : '';
      if (canvas.title !== t) canvas.title = t;
      if (c) this.detail.textContent = t;
    });
    canvas.addEventListener('click', (ev) => { const c = pos(ev); if (c) this.choose(c); });
    canvas.addEventListener('keydown', (ev) => {
      if (!this.cells.length) return;
      const g = this.grid;
      let f = this.focus ?? this.selected ?? this.cells[0];
      let { i, j } = f;
      if (ev.key === 'ArrowLeft') j = Math.max(0, j - 1);
      else if (ev.key === 'ArrowRight') j = Math.min(g.eps.length - 1, j + 1);
      else if (ev.key === 'ArrowUp') i = Math.max(0, i - 1);
      else if (ev.key === 'ArrowDown') i = Math.min(g.ms.length - 1, i + 1);
      else if (ev.key === 'Enter' || ev.key === ' ') { this.choose(f); ev.preventDefault(); ev.stopPropagation(); return; }
      else return;
      ev.preventDefault();
      ev.stopPropagation(); // the lab's arrow keys kick the cart
      this.focus = this.cells[i * g.eps.length + j];
      this.detail.textContent = this.describeCell(this.focus);
      this.draw();
    });
  }

  // Loads the cell's model into the live simulation (the lab's T, M, ε, N and seed follow it).
  choose(c) {
    this.focus = c;
    if (c.state !== 'done') { this.detail.textContent = this.describeCell(c); this.draw(); return; }
    const app = this.app, g = this.grid;
    try {
      // A queued or running retrain would replace the chosen model.
      app.cancelRetrains();
      app.cfg.preset = '';
      if (app.presetSel) app.presetSel.value = '';
      for (const [k, v] of [['samples', g.samples], ['seed', g.seed]]) {
        app.cfg[k] = v;
        if (app.inputs?.[k]) app.inputs[k].input.value = v;
      }
      app.loadModelText(c.model, `search cell (N=${g.samples}, seed ${g.seed}, loss ${fmt(c.row.loss, 4)})`, `search cell: M=${c.m}, ε=${fmt(c.e)}`);
      // The lab, with the cell's controller restarted, in view (the search sits below it).
      const still = globalThis.matchMedia?.('(prefers-reduced-motion: reduce)').matches;
      app.root.querySelector('.cck-stage')?.scrollIntoView?.({ block: 'nearest', behavior: still ? 'auto' : 'smooth' });
      app.syncUrl?.();
      this.selected = c;
      this.detail.textContent = `running in the lab: ${this.describeCell(c).replace(' · click to run it', '')}`;
    } catch (e) {
      this.detail.textContent = `M=${c.m}, ε=${fmt(c.e)}: the model could not be loaded: ${e?.message ?? e}`;
    }
    this.draw();
  }

  draw() {
    if (!this.root.open) return;
    const g = this.grid;
    const done = this.cells.filter((c) => c.state === 'done');
    // The scale spans the losses below the authors' failure value (1000: a trial diverged); a
    // loss above it is drawn at the dark end, and the legend's end says "≥".
    const all = done.map((c) => c.row.loss).filter((v) => Number.isFinite(v) && v > 0);
    const losses = all.filter((v) => v < FAILED_LOSS);
    const clipped = losses.length < all.length;
    let lo = Math.log10(Math.min(...losses)), hi = Math.log10(Math.max(...losses));
    if (!losses.length) { lo = 0; hi = 3; }
    if (hi - lo < 1e-6) { lo -= 0.5; hi += 0.5; }
    const cap = done.find((c) => capped(c.row));
    this.capNote.hidden = !cap;
    this.capNote.textContent = cap ? `loss ${fmt(cap.row.loss, 3)} is the cap: one of the cell's three loss trials diverged, so each of its mean |x|, |θ|, |ẋ|, |θ̇| counts as ${FAILED_LOSS} (the authors' failure value) and the loss is ${FAILED_LOSS} × ‖weights‖; the success rate still counts the evaluation trials that hold.` : '';
    this.canvasLoss.setAttribute('aria-description', this.capNote.textContent);
    const key = this.successSel.value;
    // Loss: lower is better, so the bright end of the map is the smallest loss.
    this.heatmap(this.canvasLoss, `the authors' loss (log scale; lower is better)${g ? '' : ' — start a search'}`,
      (c) => (Number.isFinite(c.row.loss) ? 1 - (Math.log10(c.row.loss) - lo) / (hi - lo) : 0),
      (c) => fmt(c.row.loss, c.row.loss >= 100 ? 3 : 2),
      { top: 10 ** lo, bottom: 10 ** hi, log: true, clipped });
    this.heatmap(this.canvasSuccess, `success: ${label(SUCCESS, key)}${g ? ` · ${g.trials} trials` : ''}`,
      (c) => c.row.metrics?.[key] ?? 0,
      (c) => pct(c.row.metrics?.[key]),
      { top: 1, bottom: 0, pct: true });
  }

  heatmap(canvas, title, value, text, legend) {
    const dpr = window.devicePixelRatio || 1;
    const W = Math.max(1, Math.round(canvas.clientWidth * dpr)), H = Math.max(1, Math.round(canvas.clientHeight * dpr));
    if (canvas.width !== W || canvas.height !== H) { canvas.width = W; canvas.height = H; }
    const ctx = canvas.getContext('2d', { willReadFrequently: true }); // as the plots (plots.js setup)
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    const l = this.layout(canvas);
    const P = paletteFor(canvas); // the lab's theme, as the plots
    ctx.fillStyle = P.bg;
    ctx.fillRect(0, 0, l.w, l.h);
    ctx.strokeStyle = P.frame;
    ctx.lineWidth = 1;
    ctx.strokeRect(0.5, 0.5, l.w - 1, l.h - 1);
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillStyle = P.text;
    ctx.textAlign = 'left';
    ctx.textBaseline = 'alphabetic';
    ctx.fillText(title, 8, 16);
    const g = this.grid;
    if (!g) return;
    // Axes: M down the rows, ε across the columns.
    ctx.fillStyle = P.label;
    ctx.textAlign = 'right';
    ctx.textBaseline = 'middle';
    g.ms.forEach((m, i) => ctx.fillText(`M=${m}`, l.L - 5, l.T + (i + 0.5) * l.ch));
    ctx.textAlign = 'center';
    ctx.textBaseline = 'top';
    g.eps.forEach((e, j) => ctx.fillText(fmt(e), l.L + (j + 0.5) * l.cw, l.T + l.nr * l.ch + 4));
    ctx.fillText('ε (dilation)', l.L + (l.nc * l.cw) / 2, l.T + l.nr * l.ch + 18);
    const small = l.cw < 34 || l.ch < 16;
    ctx.font = `${small ? 9 : 11}px ui-monospace, monospace`;
    ctx.textBaseline = 'middle';
    for (const c of this.cells) {
      const x = l.L + c.j * l.cw, y = l.T + c.i * l.ch;
      const cx = x + l.cw / 2, cy = y + l.ch / 2;
      if (c.state === 'done') {
        const col = colour(value(c));
        ctx.fillStyle = col.css;
        ctx.fillRect(x + 1, y + 1, l.cw - 2, l.ch - 2);
        ctx.fillStyle = col.dark ? '#f2f5fa' : '#10131a';
        ctx.fillText(text(c), cx, cy);
      } else if (c.state === 'failed') {
        // Failed: dark red, hatched, a cross; the reason is in the cell's tooltip.
        ctx.fillStyle = P.failBg;
        ctx.fillRect(x + 1, y + 1, l.cw - 2, l.ch - 2);
        ctx.save();
        ctx.beginPath();
        ctx.rect(x + 1, y + 1, l.cw - 2, l.ch - 2);
        ctx.clip();
        ctx.strokeStyle = P.failHatch;
        for (let d = -l.ch; d < l.cw; d += 7) { ctx.beginPath(); ctx.moveTo(x + d, y + l.ch); ctx.lineTo(x + d + l.ch, y); ctx.stroke(); }
        ctx.restore();
        ctx.fillStyle = P.failText;
        ctx.fillText('✕ failed', cx, cy);
      } else {
        ctx.fillStyle = c.state === 'running' ? P.cellRunning : P.cellIdle;
        ctx.fillRect(x + 1, y + 1, l.cw - 2, l.ch - 2);
        ctx.fillStyle = P.cellMark;
        ctx.fillText(c.state === 'running' ? '…' : '·', cx, cy);
      }
      if (c === this.selected || c === this.focus) {
        ctx.strokeStyle = c === this.selected ? P.selected : P.focused;
        ctx.lineWidth = 2;
        ctx.strokeRect(x + 2, y + 2, l.cw - 4, l.ch - 4);
        ctx.lineWidth = 1;
      }
    }
    // Legend: the colour bar with its two ends.
    const bx = l.w - l.R + 12, by = l.T, bh = l.nr * l.ch, bw = 12;
    for (let k = 0; k < bh; k++) { ctx.fillStyle = colour(1 - k / bh).css; ctx.fillRect(bx, by + k, bw, 1.5); }
    ctx.strokeStyle = P.frame;
    ctx.strokeRect(bx + 0.5, by + 0.5, bw - 1, bh - 1);
    ctx.font = '10px system-ui, sans-serif';
    ctx.fillStyle = P.text;
    ctx.textAlign = 'left';
    const lab = (v) => (legend.pct ? pct(v) : fmt(v, 3));
    ctx.textBaseline = 'top';
    ctx.fillText(lab(legend.top), bx + bw + 3, by);
    ctx.textBaseline = 'bottom';
    ctx.fillText(`${legend.clipped ? '≥' : ''}${lab(legend.bottom)}`, bx + bw + 3, by + bh);
    ctx.textBaseline = 'middle';
    ctx.fillStyle = P.axis;
    ctx.fillText('better', bx + bw + 3, by + bh / 2 - 8);
    ctx.fillText('↑', bx + bw + 3, by + bh / 2 + 6);
  }

  stats() {
    const secs = ((this.tEnd || performance.now()) - (this.t0 ?? 0)) / 1000;
    return { state: this.state, done: Number(this.root.getAttribute('data-cells-done')), total: this.cells.length, workers: this.poolN ?? 0, workersUsed: this.workersUsed.size, secs, rate: this.rate };
  }
}
