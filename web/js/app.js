// One lab: canvas, controls, plots, retrain worker. Used by the <cck-lab> element (cck-lab.js),
// in full mode on index.html and in compact mode when embedded. Data flows one way:
// controls → worker (retrain) → model → simulation (wasm) → renderer and plots.
import { Lab, create_renderer, last_panic, debug_panic } from '../pkg/cck_lab.js';
import { DEFAULTS, LIMITS, SCENARIOS, METHODS, PRESETS, parseConfig, toQuery, trainConfig, fmt } from './config.js';
import { drawSeries, drawEigen, drawPrediction } from './plots.js';
import { SearchPanel } from './search.js';
import { el } from './dom.js';
import { loadWasm, startWorker } from './wasm.js';

export { loadWasm };

const DT = 0.01;
const PRED_STEPS = 200;
// Retrains: a change waits DEBOUNCE_MS for the next one (a burst of input events is one
// change), but a drag still retrains at least every MAX_WAIT_MS, so the model follows the
// slider. A request due mid-drag while a job runs waits for it, however long (its model is the
// drag's latest); a request after input has stopped for DEBOUNCE_MS (the end of a drag, a typed
// value; after a mid-drag request, a quiet check) waits up to WAIT_FOR_JOB_MS for the running
// job and cancels it, at once where the worker can stop it between stages (a
// SharedArrayBuffer flag, cross-origin isolated pages: the worker, its data and its centres
// stay). Elsewhere cancelling costs a fresh worker, and a job that does not stop soon is
// terminated. At most one job runs and one request waits. The first change after a quiet
// spell (no change for DEBOUNCE_MS, no job running or waiting) starts at once instead: a click
// on a slider's track or an arrow key costs the retrain alone, not the debounce as well.
const DEBOUNCE_MS = 60;
// As short as the debounce: a drag then retrains as often as the worker keeps up, with the final
// value's model no later and the page's own frames no fewer (bench-slider.mjs;
// docs/performance.md).
const MAX_WAIT_MS = 60;
const WAIT_FOR_JOB_MS = 150;
// The settings reach the address bar this long after a change (a drag writes them a few times a
// second; the last change's are always written, and a page left meanwhile writes them at once).
// Event by event, a 3 s drag would call history.replaceState 180 times, near Chromium's limit
// of 200 in 10 s, and each call is work in the browser process beside the retrain.
const URL_SYNC_MS = 250;
// The progress line tells of a wait (queued, the stage running) only once it has lasted this
// long: a retrain at the paper's settings takes about 40 ms, its four stage lines would only
// flicker, and where the page draws in software each text change is a repaint on the cores the
// retrain needs.
const PROGRESS_AFTER_MS = 150;
// A worker that sends nothing for this long while it trains is taken for dead. The longest
// stage at the largest setting the page accepts (N = 400 000, M = 40: the fit) takes about 5 s
// on a 2-core Xeon; a slow device gets ample margin.
const WATCHDOG_MS = 60_000;


// Sets an element's text only when it changes (a same-text assignment still repaints).
function setText(e, text) {
  if (e.textContent !== text) e.textContent = text;
}

function describe(cfg) {
  const sub = cfg.kmeans > 0 && cfg.kmeans < cfg.samples ? ` · k-means on ${cfg.kmeans} of ${cfg.samples} samples` : '';
  return `T=${fmt(cfg.tau)} s · M=${cfg.observables} · ε=${fmt(cfg.dilation)}${cfg.scale ? ' · scaled states' : ''}${sub}`;
}

// Student-readable explanation of a failed retrain.
function explain(stage, message) {
  const why = {
    config: 'This setting cannot be trained',
    centres: 'The observables could not be placed',
    fit: 'The Koopman model could not be fitted',
    lqr: 'The LQR has no stabilizing solution for this model',
    worker: 'The retrain stopped',
    memory: 'This setting needs more memory than the page\'s worker has',
  }[stage] ?? 'The retrain failed';
  return `${why}: ${message}`;
}

export class LabApp {
  constructor(root, { mode = 'full', attrs = (_) => null, urlState = false } = {}) {
    this.root = root;
    this.mode = mode;
    this.urlState = urlState;
    const fromUrl = urlState ? new URLSearchParams(location.search) : null;
    const parsed = parseConfig(fromUrl ? (k) => fromUrl.get(k) ?? attrs(k) : attrs);
    this.cfg = parsed.config;
    this.warnings = parsed.warnings;
    this.forceWebgl = (fromUrl?.get('backend') ?? attrs('backend')) === 'webgl2';
    this.autoplay = attrs('autoplay') !== 'false';
    this.playing = this.autoplay;
    this.version = 0;
    this.jobId = 0;
    this.worker = null;
    this.busy = false;
    this.lastGood = null; // description of the running controller
    this.failedMsg = '';
    this.frameTimes = [];
    this.workTimes = [];
    this.simAcc = 0;
    this.rtfWin = [];
    this.lastFrame = 0;
    this.predT = -1;
    this.divergedShown = false;
    this.hiddenPaused = false; // paused because the tab was hidden (resumes when visible)
    this.requestExtra = null; // benchmarks: fields added to every train request
    // Retrain bookkeeping, read by the tests (reliability()).
    // cancelled: stale jobs stopped (cooperatively or by terminating the worker); cancelRequests:
    // stale flags set, of which stoppedInPlace ended with the worker's "cancelled".
    this.jobs = { requested: 0, coalesced: 0, leading: 0, started: 0, cancelled: 0, cancelRequests: 0, stoppedInPlace: 0, done: 0, failed: 0, workerLost: 0, retried: 0, maxQueued: 0 };
    this.watchdogMs = WATCHDOG_MS;
    this.waitForJobMs = WAIT_FOR_JOB_MS; // tests lengthen it
    this.stopInPlace = true; // stale jobs stopped by the flag where it reaches them (a benchmark turns it off)
    this.pendingSince = 0;
    this.lastRequest = -Infinity; // when the last change asked for a retrain
    this.leading = false; // the pending request is a leading one (it fires at the end of this task)
    this.workerMemBytes = 0;
    this.renderRecoveries = [];
    this.webgpuRetries = 3; // device losses WebGPU is re-created after; then WebGL2 takes over
    this.framesDrawn = 0;
    this.turbo = 0; // debug: steps per frame instead of real time (soak test)
    this.simSteps = 0;
    this.build();
  }

  // ---------- DOM ----------
  build() {
    const full = this.mode === 'full';
    this.root.classList.add('cck-root', full ? 'cck-full' : 'cck-compact');
    this.canvas = el('canvas', { class: 'cck-canvas', 'data-testid': 'sim-canvas', tabindex: '0', 'aria-label': 'cart-pole simulation; drag the cart' });
    this.hud = el('div', { class: 'cck-hud' });
    this.hudT = el('span'); this.hudRtf = el('span');
    this.backendEl = el('span', { class: 'cck-backend', 'data-testid': 'backend', text: '…' });
    this.staleBadge = el('span', { class: 'cck-stale-badge', hidden: true });
    this.hud.append(this.hudT, this.hudRtf, this.backendEl, this.staleBadge);
    this.banner = el('div', { class: 'cck-banner', hidden: true });
    // A diverged run pauses; this says when and why and offers the reset.
    this.divText = el('span', { 'data-testid': 'diverged-text' });
    this.divBanner = el('div', { class: 'cck-banner cck-diverged', 'data-testid': 'diverged', role: 'alert', hidden: true },
      this.divText, ' ',
      el('button', { type: 'button', 'data-testid': 'diverged-reset', onclick: () => this.reset(), text: 'reset' }));
    this.help = el('div', { class: 'cck-help', hidden: true },
      el('h3', { text: 'Keyboard' }),
      el('dl', {},
        el('dt', { text: 'space' }), el('dd', { text: 'play / pause' }),
        el('dt', { text: 's or .' }), el('dd', { text: 'single step (10 ms)' }),
        el('dt', { text: 'r' }), el('dd', { text: 'reset to the seeded initial state' }),
        el('dt', { text: '← →' }), el('dd', { text: 'kick the cart' }),
        el('dt', { text: '↑ ↓' }), el('dd', { text: 'kick the pole' }),
        el('dt', { text: 'h or ?' }), el('dd', { text: 'this help' })),
      el('p', { text: 'Drag the cart with the mouse or a finger to perturb it.' }),
      el('button', { type: 'button', onclick: () => this.toggleHelp(false), text: 'close' }));
    this.errText = el('span', { 'data-testid': 'internal-error-text' });
    this.errBanner = el('div', { class: 'cck-banner cck-diverged', 'data-testid': 'internal-error', role: 'alert', hidden: true },
      this.errText, ' ',
      el('button', { type: 'button', onclick: () => location.reload(), text: 'reload' }));
    this.stage = el('div', { class: 'cck-stage' }, this.canvas, this.hud, this.banner, this.divBanner, this.errBanner, this.help);

    this.status = el('div', { class: 'cck-status', 'data-testid': 'model-status', 'data-model-version': '0', role: 'status', text: 'loading the wasm core…' });
    this.progress = el('div', { class: 'cck-progress' });

    const sliders = el('div', { class: 'cck-sliders' });
    this.inputs = {};
    const slider = (key, label, testid) => {
      const lim = LIMITS[key];
      const input = el('input', { type: 'range', min: lim.min, max: lim.max, step: lim.step, value: this.cfg[key], 'data-testid': testid, 'aria-label': label });
      const out = el('output', { text: fmt(this.cfg[key]) });
      input.addEventListener('input', () => { out.textContent = fmt(Number(input.value)); this.onSetting(key, Number(input.value)); });
      this.inputs[key] = { input, out };
      sliders.append(el('label', { class: 'cck-slider' }, el('span', { text: label }), input, out));
    };
    slider('tau', 'pre-filter T (s)', 'slider-tau');
    slider('observables', 'observables M', 'slider-observables');
    slider('dilation', 'RBF dilation ε', 'slider-dilation');

    const btn = (text, title, fn, cls = '') => el('button', { type: 'button', title, class: cls, onclick: fn, text });
    this.playBtn = btn(this.playing ? 'pause' : 'play', 'play / pause (space)', () => this.setPlaying(!this.playing), 'cck-primary');
    const transport = el('div', { class: 'cck-row' },
      this.playBtn,
      btn('step', 'single step (s)', () => this.singleStep()),
      btn('reset', 'reset to the seeded initial state (r)', () => this.reset()),
      btn('kick', 'kick the cart', () => this.kick(0.6, 0)),
      btn('?', 'keyboard shortcuts (h)', () => this.toggleHelp()));

    const controls = el('div', { class: 'cck-controls' });
    if (full) {
      this.scenarioSel = el('select', { 'aria-label': 'scenario', 'data-testid': 'scenario' });
      for (const [id, label] of SCENARIOS) this.scenarioSel.append(el('option', { value: id, text: label }));
      this.scenarioSel.value = this.cfg.scenario;
      this.scenarioSel.addEventListener('change', () => this.onScenario(this.scenarioSel.value));
      this.presetSel = el('select', { 'aria-label': 'preset', 'data-testid': 'preset' });
      this.presetSel.append(el('option', { value: '', text: 'trained here (sliders)' }));
      for (const [id, p] of Object.entries(PRESETS)) this.presetSel.append(el('option', { value: id, text: p.label }));
      this.presetSel.value = this.cfg.preset;
      this.presetSel.addEventListener('change', () => this.onPreset(this.presetSel.value));
      this.methodSel = el('select', { 'aria-label': 'fit method', 'data-testid': 'method' });
      for (const [id, label] of METHODS) this.methodSel.append(el('option', { value: id, text: label }));
      this.methodSel.value = this.cfg.method;
      this.methodSel.addEventListener('change', () => this.onSetting('method', this.methodSel.value));
      this.scaleIn = el('input', { type: 'checkbox', 'data-testid': 'scale-states', 'aria-label': 'scale the states' });
      this.scaleIn.checked = !!this.cfg.scale;
      this.scaleIn.addEventListener('change', () => this.onSetting('scale', this.scaleIn.checked));
      const numIn = (key, label) => {
        const lim = LIMITS[key];
        const input = el('input', { type: 'number', min: lim.min, max: lim.max, step: lim.step, value: this.cfg[key], 'aria-label': label, 'data-testid': `input-${key}` });
        input.addEventListener('change', () => {
          const v = Number(input.value);
          if (!Number.isFinite(v) || v < lim.min || v > lim.max || !Number.isInteger(v)) {
            this.note(`${label} must be a whole number in ${lim.min}…${lim.max}`);
            input.value = this.cfg[key];
            return;
          }
          this.onSetting(key, v);
        });
        this.inputs[key] = { input };
        return el('label', { class: 'cck-field' }, el('span', { text: label }), input);
      };
      // Faster centres at large N (a subsample of the data); 0 = all, as the authors.
      const kmeansIn = numIn('kmeans', 'k-means on the first … samples (0 = all)');
      kmeansIn.title = 'cluster the centres on only the first samples: much faster at large N, but not the authors\' pipeline (they cluster all); 0 = all samples';
      this.speedIn = el('input', { type: 'range', min: LIMITS.speed.min, max: LIMITS.speed.max, step: LIMITS.speed.step, value: this.cfg.speed, 'aria-label': 'simulation speed' });
      this.speedOut = el('output', { text: `${fmt(this.cfg.speed)}×` });
      this.speedIn.addEventListener('input', () => { this.cfg.speed = Number(this.speedIn.value); this.speedOut.textContent = `${fmt(this.cfg.speed)}×`; this.syncUrl(); });
      this.fileIn = el('input', { type: 'file', accept: '.json,application/json', class: 'cck-hidden', 'aria-label': 'import a model file' });
      this.fileIn.addEventListener('change', () => { const f = this.fileIn.files?.[0]; if (f) this.importFile(f); this.fileIn.value = ''; });
      controls.append(
        el('label', { class: 'cck-field' }, el('span', { text: 'scenario' }), this.scenarioSel),
        el('label', { class: 'cck-field' }, el('span', { text: 'controller' }), this.presetSel),
        sliders,
        el('div', { class: 'cck-row' }, numIn('samples', 'samples N'), numIn('seed', 'seed')),
        kmeansIn,
        el('label', { class: 'cck-field' }, el('span', { text: 'fit method' }), this.methodSel),
        el('label', { class: 'cck-check', title: 'divide each state by its spread in the data before clustering and lifting, so that ε weighs x, θ, ẋ, θ̇ and F alike (not in the paper; docs/results.md)' },
          this.scaleIn, el('span', { text: 'scale the states (beyond the paper)' })),
        el('label', { class: 'cck-slider' }, el('span', { text: 'speed' }), this.speedIn, this.speedOut),
        transport,
        el('div', { class: 'cck-row' },
          btn('export model', 'download the current model as JSON', () => this.exportModel()),
          btn('import model…', 'load a model file (this project\'s or the authors\' JSON); you can also drop it on the page', () => this.fileIn.click()),
          btn('copy link', 'copy a link to this configuration', () => this.copyLink()),
          this.fileIn),
        this.status, this.progress);
    } else {
      controls.append(sliders, transport, this.status, this.progress);
    }

    const plots = el('div', { class: 'cck-plots' });
    const pc = (cls = '') => el('canvas', { class: `cck-plot ${cls}` });
    this.plotStates = pc(); this.plotU = pc(); this.plotJ = pc(); this.plotEig = pc('cck-square'); this.plotPred = pc();
    if (full) plots.append(this.plotStates, this.plotU, this.plotJ, this.plotPred, this.plotEig);
    else plots.append(this.plotStates);

    this.root.replaceChildren(el('div', { class: 'cck-main' }, this.stage, controls), plots);
    if (full) this.search = new SearchPanel(this, this.root); // the (M, ε) search, below the plots
    this.bindInput();
  }

  // ---------- start ----------
  async start() {
    try {
      this.wasm = await loadWasm();
    } catch (e) {
      this.status.textContent = `The wasm core did not load: ${e}`;
      return;
    }
    this.lab = new Lab(this.cfg.scenario, this.cfg.tau);
    this.lab.reset(this.cfg.seed);
    this.resizeCanvas();
    try {
      this.renderer = await create_renderer(this.canvas, this.forceWebgl);
      this.backendEl.textContent = this.renderer.backend();
    } catch (e) {
      this.renderer = null;
      const msg = el('div', { class: 'cck-nogpu', 'data-testid': 'no-gpu' },
        el('strong', { text: 'No WebGPU or WebGL2 here.' }),
        el('span', { text: ` The simulation and plots still run, but the picture cannot be drawn (${e?.message ?? e}).` }));
      this.canvas.replaceWith(msg);
      this.backendEl.textContent = 'none';
    }
    if (this.warnings.length) {
      this.root.setAttribute('data-warnings', this.warnings.join('; '));
      this.note(this.warnings.join('; '));
    }
    new ResizeObserver(() => { this.resizeCanvas(); this.drawnInfo = undefined; this.predT = -1; this.plotKey = undefined; }).observe(this.root);
    document.addEventListener('visibilitychange', () => this.onVisibility());
    // A change whose settings are still on their way to the address bar is written on leaving.
    window.addEventListener('pagehide', () => { if (this.urlTimer) this.writeUrl(); });
    this.lastFrame = performance.now();
    requestAnimationFrame((t) => this.frame(t));
    if (this.cfg.preset) await this.onPreset(this.cfg.preset, true);
    else this.scheduleRetrain(0);
  }

  resizeCanvas() {
    const dpr = window.devicePixelRatio || 1;
    const r = this.canvas.getBoundingClientRect();
    this.canvas.width = Math.max(1, Math.round(r.width * dpr));
    this.canvas.height = Math.max(1, Math.round(r.height * dpr));
    this.renderer?.invalidate(); // setting the size clears the canvas, even to the same size
  }

  // ---------- settings and retraining ----------
  onSetting(key, value) {
    this.cfg[key] = value;
    if (this.cfg.preset) { this.cfg.preset = ''; if (this.presetSel) this.presetSel.value = ''; }
    this.syncUrl();
    this.scheduleRetrain();
  }

  onScenario(s) {
    this.cfg.scenario = s;
    this.lab?.set_scenario(s);
    this.onSetting('scenario', s);
  }

  // The one pending request: a newer change replaces it (coalesced), it fires after `delay`
  // without changes or MAX_WAIT_MS after it was first queued, whichever comes first.
  // The first change after a quiet spell, with nothing running or waiting, is a leading one: it
  // fires at the end of the current task (so settings changed together still make one job),
  // and the changes after it are debounced as usual.
  scheduleRetrain(delay = DEBOUNCE_MS) {
    const now = performance.now();
    this.jobs.requested++;
    const quiet = now - this.lastRequest >= DEBOUNCE_MS;
    this.lastRequest = now;
    if (!this.debounce && !this.busy && !this.afterJob && quiet) { this.leading = true; this.jobs.leading++; }
    if (this.debounce) { clearTimeout(this.debounce); this.jobs.coalesced++; } else this.pendingSince = now;
    const wait = this.leading ? 0 : Math.max(0, Math.min(delay, this.pendingSince + MAX_WAIT_MS - now));
    const leading = this.leading;
    this.waiting('retrain queued…');
    this.debounce = setTimeout(() => {
      this.debounce = null;
      this.leading = false;
      // Trailing: the input has stopped for the debounce (the end of a drag, a typed value),
      // not MAX_WAIT_MS passed mid-drag: a running job is then stale for good. Judged when the
      // timer fires, as the two waits may be equal (a timer may fire a millisecond early).
      const trailing = !leading && performance.now() - this.lastRequest >= delay - 2;
      this.retrain(trailing);
      if (!leading && !trailing) this.armQuietCheck(delay);
    }, wait);
    this.countQueued();
  }

  // After a request MAX_WAIT_MS fired mid-drag: if the input then stops (no change for the
  // debounce), that request, waiting for the running job, is the drag's last, and the running
  // job is stale for good: end it now (retrain(true)) rather than let its model come first.
  // Further input schedules a request of its own, which judges for itself.
  armQuietCheck(delay) {
    clearTimeout(this.quietTimer);
    this.quietTimer = setTimeout(() => {
      this.quietTimer = null;
      if (this.debounce || performance.now() - this.lastRequest < delay - 2) return;
      if (this.busy && this.afterJob) this.retrain(true);
    }, Math.max(0, this.lastRequest + delay - performance.now()));
  }

  // A wait's line (see PROGRESS_AFTER_MS): shown once the wait has lasted that long, and from
  // then on at once until a result ends the wait ([`settled`]).
  waiting(text) {
    this.waitText = text;
    if (this.waitShown) { setText(this.progress, text); return; }
    if (!this.waitTimer) {
      this.waitTimer = setTimeout(() => { this.waitTimer = null; this.waitShown = true; setText(this.progress, this.waitText); }, PROGRESS_AFTER_MS);
    }
  }

  // A result (a model, a failure, a loaded model) ends the wait: its own line replaces it.
  settled() {
    clearTimeout(this.waitTimer);
    this.waitTimer = null;
    this.waitShown = false;
  }

  countQueued() {
    const queued = (this.busy ? 1 : 0) + (this.debounce || this.afterJob ? 1 : 0);
    this.jobs.maxQueued = Math.max(this.jobs.maxQueued, queued);
  }

  // Drops the pending request and the running job (a preset or imported model replaces them).
  cancelRetrains() {
    clearTimeout(this.debounce); this.debounce = null; this.leading = false;
    clearTimeout(this.quietTimer); this.quietTimer = null;
    clearTimeout(this.afterJob); this.afterJob = null;
    clearTimeout(this.watchdog);
    if (this.busy && this.worker) { this.worker.terminate(); this.worker = null; this.jobs.cancelled++; }
    this.busy = false;
  }

  spawnWorker() {
    const w = startWorker();
    // The stale-job flag this worker's core checks (worker.js): cross-origin isolated pages only.
    this.cancelCtl = null;
    if (globalThis.crossOriginIsolated && typeof SharedArrayBuffer !== 'undefined') {
      this.cancelCtl = new Int32Array(new SharedArrayBuffer(4));
      w.postMessage({ type: 'cancel-buffer', sab: this.cancelCtl.buffer });
    }
    // Events of a worker already replaced (terminated as stale or dead) are ignored.
    w.onmessage = (ev) => { if (w === this.worker) this.onWorkerMessage(ev.data); };
    w.onerror = (ev) => {
      ev.preventDefault?.();
      if (w === this.worker) this.workerLost(`crashed (${ev.message || 'it could not start'})`);
    };
    w.onmessageerror = () => { if (w === this.worker) this.workerLost('sent a message the page could not read'); };
    return w;
  }

  // Flags the running job stale where its worker can stop it in place (it then answers
  // "cancelled" at its next check and nextJob starts the waiting request); false where not.
  flagStale() {
    if (!(this.stopInPlace && this.cancelCtl && this.job) || this.job.flagged) return false;
    Atomics.store(this.cancelCtl, 0, this.job.id);
    this.job.flagged = true;
    this.jobs.cancelRequests++;
    return true;
  }

  retrain(trailing = false) {
    if (this.busy && this.worker) {
      // The input has stopped: the running job is stale for good, stop it now.
      if (trailing) this.flagStale();
      // Mid-drag (the input goes on) the running job's model is the drag's latest, however long
      // it takes: this request waits for it, and nextJob starts it after. (Ending such jobs
      // left a drag over 570 ms jobs with no model at all until it stopped.) A request after
      // the input has stopped lets the running job finish if it does so soon; else it cancels
      // it: in place if it has not been flagged yet (one more wait for its answer), else by
      // terminating its worker. A second request meanwhile changes nothing: this.cfg is read
      // when it starts.
      if (this.afterJob && trailing && this.afterJobPatient) { clearTimeout(this.afterJob); this.afterJob = null; }
      if (!this.afterJob) {
        const giveUp = () => {
          this.afterJob = null;
          if (this.busy && this.worker) {
            if (this.flagStale()) { this.afterJob = setTimeout(giveUp, this.waitForJobMs); return; }
            this.worker.terminate(); this.worker = null; this.jobs.cancelled++; // the stale job
          }
          this.startJob(this.cfg);
        };
        // Patient mid-drag: only a job silent for the watchdog's time is given up (the
        // watchdog itself restarts a dead worker).
        this.afterJobPatient = !trailing;
        this.afterJob = setTimeout(giveUp, trailing ? this.waitForJobMs : this.watchdogMs);
        this.waiting('retrain queued after the running one…');
      }
      this.countQueued();
      return;
    }
    this.startJob(this.cfg);
  }

  // A job ended (or its worker was lost): the request that waited for it starts now. True if
  // one did.
  nextJob() {
    if (!this.afterJob) return false;
    clearTimeout(this.afterJob);
    this.afterJob = null;
    this.startJob(this.cfg);
    return true;
  }

  startJob(cfg, retried = false) {
    if (!this.worker) this.worker = this.spawnWorker();
    const id = ++this.jobId;
    this.busy = true;
    this.jobs.started++;
    this.job = { id, cfg: { ...cfg }, retried, start: performance.now() };
    this.waiting('retraining: starting the worker…');
    // requestExtra: worker-protocol fields a benchmark adds (e.g. {kmeans_split: true}).
    const req = { type: 'train', id, config: trainConfig(cfg), ...this.requestExtra };
    if (this.debugCrashNext) { this.debugCrashNext = false; req.debug = 'crash'; }
    this.worker.postMessage(JSON.stringify(req));
    this.armWatchdog();
    this.countQueued();
  }

  // Reset by every message of the running job; fires when the worker has gone silent (killed
  // by the browser, hung): a terminated worker sends no event at all.
  armWatchdog() {
    clearTimeout(this.watchdog);
    const job = this.job;
    this.watchdog = setTimeout(() => {
      if (this.busy && this.worker && this.job === job) this.workerLost(`stopped answering (nothing for ${Math.round(this.watchdogMs / 1000)} s)`);
    }, this.watchdogMs);
  }

  // The worker died mid-retrain: a fresh one retries the job once; the controller keeps running.
  workerLost(what) {
    clearTimeout(this.watchdog);
    this.worker?.terminate();
    this.worker = null;
    this.jobs.workerLost++;
    const job = this.job;
    if (!this.busy || !job) return; // nothing in flight: the next retrain starts a fresh worker
    this.busy = false;
    if (this.nextJob()) return; // a newer request was waiting for this job: it runs instead
    if (!job.retried) {
      this.jobs.retried++;
      const keep = this.lastGood ? ` — still running the last good controller (${this.lastGood})` : ' — no controller yet: the cart runs open loop';
      this.setStatus(`${describe(job.cfg)} · the retrain worker ${what}; restarted it and retrying once${keep}`, true);
      this.startJob(job.cfg, true);
    } else {
      this.jobs.failed++;
      this.fail(job.cfg, 'worker', `the retrain worker ${what}, again after a restart; change a setting to try again`);
    }
  }

  onWorkerMessage(text) {
    let msg;
    try { msg = JSON.parse(text); } catch (_) { return; }
    if (msg.type === 'hello') return;
    if (msg.type === 'memory') { this.workerMemBytes = msg.bytes; return; }
    if (!this.job || msg.id !== this.job.id || !this.busy) return; // a stale job
    this.armWatchdog();
    if (msg.type === 'progress') {
      this.waiting(`retraining: ${msg.stage}…`);
      return;
    }
    if (msg.type === 'failed' && msg.stage === 'worker') { this.workerLost(`failed (${msg.message})`); return; }
    if (msg.type === 'cancelled') {
      // Stopped in place: the same worker takes the waiting request at once.
      clearTimeout(this.watchdog);
      this.busy = false;
      this.jobs.cancelled++;
      this.jobs.stoppedInPlace++;
      this.nextJob();
      return;
    }
    clearTimeout(this.watchdog);
    this.busy = false;
    const cfg = this.job.cfg;
    if (msg.type === 'trained') this.jobs.done++; else this.jobs.failed++;
    if (msg.type === 'trained') {
      try {
        this.lab.set_model_json(msg.model);
        const t = msg.times;
        this.lastGood = describe(cfg);
        this.failedMsg = '';
        this.trainMs = t.total_ms;
        const warn = Array.isArray(msg.warnings) && msg.warnings.length ? ` · note: ${msg.warnings.join('; ')}` : '';
        this.setStatus(`${describe(cfg)} · trained in ${Math.round(t.total_ms)} ms · LQR ok${warn}`, false);
        this.status.setAttribute('data-warnings', String(msg.warnings?.length ?? 0));
        const ms = (v, kept) => (kept ? 'kept' : `${Math.round(v)} ms`);
        this.settled();
        this.progress.textContent = `data ${ms(t.data_ms, msg.reused?.data)} · centres ${ms(t.centers_ms, msg.reused?.centers)} · fit ${Math.round(t.fit_ms)} ms${msg.split === 'helper' ? ' (split with a helper worker)' : ''} · DARE ${Math.round(t.lqr_ms)} ms · worker round trip ${Math.round(performance.now() - this.job.start)} ms · ρ(A−BK) = ${fmt(msg.radius, 4)}`;
        this.modelChanged();
      } catch (e) {
        this.fail(cfg, 'worker', e?.message ?? String(e));
      }
    } else {
      this.fail(cfg, msg.stage, msg.message);
    }
    this.nextJob();
  }

  fail(cfg, stage, message) {
    const keep = this.lastGood ? ` — still running the last good controller (${this.lastGood})` : ' — no controller yet: the cart runs open loop';
    this.setStatus(`${describe(cfg)} · ${explain(stage, message)}${keep}`, true);
    this.settled();
    this.progress.textContent = '';
    this.modelChanged(false);
  }

  setStatus(text, failed) {
    this.status.textContent = text;
    this.status.classList.toggle('cck-failed', failed);
    this.version += 1;
    this.status.setAttribute('data-model-version', String(this.version));
    const stale = failed && !!this.lastGood;
    this.stage.classList.toggle('cck-stale', stale);
    this.staleBadge.hidden = !stale;
    this.staleBadge.textContent = stale ? `last good controller: ${this.lastGood}` : '';
  }

  note(text) {
    this.banner.textContent = text;
    this.banner.hidden = false;
    clearTimeout(this.noteTimer);
    this.noteTimer = setTimeout(() => { this.banner.hidden = true; }, 6000);
  }

  modelChanged(changed = true) {
    if (changed) {
      try { this.info = JSON.parse(this.lab.model_info()); } catch (_) { this.info = null; }
    }
    this.predT = -1;
  }

  async onPreset(id, initial = false) {
    this.cfg.preset = id;
    this.syncUrl();
    if (!id) { this.scheduleRetrain(0); return; }
    const p = PRESETS[id];
    try {
      const res = await fetch(new URL(`../models/${p.file}`, import.meta.url));
      if (!res.ok) throw new Error(`${p.file} is not on this server (HTTP ${res.status}); \`cargo xtask serve\` copies the authors' models`);
      const text = await res.text();
      this.cancelRetrains();
      this.cfg.scenario = p.scenario;
      if (this.scenarioSel) this.scenarioSel.value = p.scenario;
      this.lab.set_scenario(p.scenario);
      this.loadModelText(text, p.label);
      if (initial) this.lab.reset(this.cfg.seed);
    } catch (e) {
      this.setStatus(`preset ${id}: ${e?.message ?? e}${this.lastGood ? ` — still running ${this.lastGood}` : ''}`, true);
    }
  }

  loadModelText(text, source) {
    this.lab.set_model_json(text); // throws with a readable message
    const info = JSON.parse(this.lab.model_info());
    for (const [key, v] of [['tau', info.tau], ['observables', info.m], ['dilation', info.epsilon]]) {
      this.cfg[key] = v;
      const i = this.inputs[key];
      if (i) { i.input.value = v; if (i.out) i.out.textContent = fmt(v); }
    }
    this.cfg.method = info.method;
    if (this.methodSel) this.methodSel.value = info.method;
    this.cfg.scale = !!info.scaled;
    if (this.scaleIn) this.scaleIn.checked = this.cfg.scale;
    this.lastGood = describe(this.cfg);
    this.setStatus(`${describe(this.cfg)} · loaded ${source} · LQR ok (stored K)`, false);
    this.settled();
    this.progress.textContent = '';
    this.modelChanged();
  }

  async importFile(file) {
    try {
      if (file.size > 5e6) throw new Error('the file is larger than 5 MB; a model file is a few kB');
      const text = await file.text();
      this.cancelRetrains();
      this.cfg.preset = '';
      if (this.presetSel) this.presetSel.value = '';
      this.loadModelText(text, `"${file.name}"`);
      this.syncUrl();
    } catch (e) {
      this.setStatus(`import of "${file.name}" failed: ${e?.message ?? e}${this.lastGood ? ` — still running the last good controller (${this.lastGood})` : ''}`, true);
    }
  }

  exportModel() {
    const text = this.lab?.model_json();
    if (!text) { this.note('there is no model to export yet'); return; }
    const a = el('a', { href: URL.createObjectURL(new Blob([text], { type: 'application/json' })), download: `cck-model_${this.cfg.scenario}_T${this.cfg.tau}_M${this.cfg.observables}_eps${this.cfg.dilation}.json` });
    document.body.append(a); a.click(); a.remove();
  }

  copyLink() {
    const url = `${location.origin}${location.pathname}?${toQuery(this.cfg)}`;
    navigator.clipboard?.writeText(url).then(() => this.note('link copied'), () => this.note(url));
  }

  // The address bar follows the settings URL_SYNC_MS after a change, not event by event.
  syncUrl() {
    if (!this.urlState || this.urlTimer) return; // a pending write takes the latest settings
    this.urlTimer = setTimeout(() => this.writeUrl(), URL_SYNC_MS);
  }

  writeUrl() {
    clearTimeout(this.urlTimer);
    this.urlTimer = null;
    if (!this.urlState) return;
    const q = toQuery(this.cfg);
    history.replaceState(null, '', q ? `?${q}` : location.pathname);
    this.urlWrites = (this.urlWrites ?? 0) + 1;
  }

  // ---------- simulation ----------
  setPlaying(p) {
    if (p && this.divergedShown) { this.reset(); return; } // play on a diverged run starts it again
    this.playing = p;
    this.hiddenPaused = false;
    this.playBtn.textContent = p ? 'pause' : 'play';
  }
  singleStep() { this.setPlaying(false); this.lab?.advance(1); }
  reset() {
    const resume = this.divergedShown; // the pause was the divergence's, not the user's
    this.lab?.reset(this.cfg.seed);
    this.banner.hidden = true;
    this.hideDivergence();
    this.predT = -1;
    if (resume) this.setPlaying(true);
  }
  hideDivergence() {
    this.divergedShown = false;
    this.divBanner.hidden = true;
    this.root.removeAttribute('data-diverged');
  }
  kick(dv, dw) { this.lab?.kick(dv, dw); }
  toggleHelp(show) { this.help.hidden = show === undefined ? !this.help.hidden : !show; }

  // A hidden tab pauses the run (the browser would throttle it anyway) and resumes it when visible.
  onVisibility() {
    if (document.visibilityState === 'hidden') {
      if (this.urlTimer) this.writeUrl();
      if (this.playing) { this.setPlaying(false); this.hiddenPaused = true; }
    } else if (this.hiddenPaused) {
      this.lastFrame = performance.now();
      this.setPlaying(true);
    }
    this.root.toggleAttribute('data-hidden-paused', this.hiddenPaused);
  }

  // The graphics device went away (WebGPU device loss, WebGL context loss): a new device on the
  // same canvas for WebGPU, a fresh canvas on WebGL2 otherwise or after repeated losses. The
  // simulation keeps running meanwhile; the user is told what happened.
  async recoverRenderer(why) {
    if (this.recovering) return;
    this.recovering = true;
    const was = this.backendEl.textContent;
    const old = this.renderer;
    this.renderer = null;
    try { old?.free(); } catch (_) { /* already gone */ }
    let how = '';
    if (was === 'WebGPU' && this.renderRecoveries.length < this.webgpuRetries) {
      try {
        this.renderer = await create_renderer(this.canvas, false);
        how = `re-created on ${this.renderer.backend()}`;
      } catch (_) { this.renderer = null; }
    }
    if (!this.renderer) {
      try {
        this.replaceCanvas(); // a canvas that had a WebGPU (or lost WebGL) context cannot get a new WebGL2 one
        this.renderer = await create_renderer(this.canvas, true);
        how = `switched to ${this.renderer.backend()}`;
      } catch (e) {
        this.renderer = null;
        how = `not re-created (${e?.message ?? e}); the simulation and plots keep running without the picture`;
      }
    }
    this.backendEl.textContent = this.renderer ? this.renderer.backend() : 'none';
    this.renderRecoveries.push({ why, was, now: this.backendEl.textContent });
    this.root.setAttribute('data-render-recoveries', String(this.renderRecoveries.length));
    this.note(`The graphics device was lost (${why}); the picture was ${how}.`);
    this.recovering = false;
  }

  replaceCanvas() {
    const c = el('canvas', { class: 'cck-canvas', 'data-testid': 'sim-canvas', tabindex: '0', 'aria-label': 'cart-pole simulation; drag the cart' });
    this.canvas.replaceWith(c);
    this.canvas = c;
    this.bindCanvas(c);
    this.resizeCanvas();
  }

  bindInput() {
    this.bindCanvas(this.canvas);
    this.bindKeys();
  }

  bindCanvas(c) {
    c.addEventListener('webglcontextlost', (e) => {
      e.preventDefault();
      if (c === this.canvas && this.renderer) this.recoverRenderer('the WebGL2 context was lost');
    });
    c.addEventListener('pointerdown', (e) => {
      if (!this.lab || !this.renderer) return;
      if (this.divergedShown) this.reset(); // grabbing the cart of a lost run starts it again
      c.setPointerCapture(e.pointerId);
      this.dragging = true;
      this.dragTo(e);
      e.preventDefault();
    });
    c.addEventListener('pointermove', (e) => { if (this.dragging) this.dragTo(e); });
    const end = () => { if (this.dragging) { this.dragging = false; this.lab?.drag_to(NaN); } };
    c.addEventListener('pointerup', end);
    c.addEventListener('pointercancel', end);
    c.addEventListener('lostpointercapture', end);
  }

  bindKeys() {
    const target = this.mode === 'full' ? window : this.root;
    if (this.mode !== 'full') this.root.tabIndex = 0;
    target.addEventListener('keydown', (e) => {
      if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
      const k = e.key;
      if (k === ' ') { this.setPlaying(!this.playing); }
      else if (k === 'r' || k === 'R') this.reset();
      else if (k === 's' || k === '.') this.singleStep();
      else if (k === 'ArrowLeft') this.kick(-0.6, 0);
      else if (k === 'ArrowRight') this.kick(0.6, 0);
      else if (k === 'ArrowUp') this.kick(0, 1.0);
      else if (k === 'ArrowDown') this.kick(0, -1.0);
      else if (k === 'h' || k === '?') this.toggleHelp();
      else if (k === 'Escape') this.toggleHelp(false);
      else return;
      e.preventDefault();
    });
    this.root.addEventListener('dragover', (e) => { e.preventDefault(); this.root.classList.add('cck-drop'); });
    this.root.addEventListener('dragleave', () => this.root.classList.remove('cck-drop'));
    this.root.addEventListener('drop', (e) => {
      e.preventDefault();
      this.root.classList.remove('cck-drop');
      const f = e.dataTransfer?.files?.[0];
      if (f) this.importFile(f);
    });
  }

  dragTo(e) {
    const r = this.canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const x = this.renderer.pixel_to_world_x((e.clientX - r.left) * dpr);
    if (Number.isFinite(x)) this.lab.drag_to(x);
  }

  // One animation frame. An exception here (a wasm panic, or a bug) must not leave a silently
  // frozen canvas: the simulation stops and the page says why; the controls keep working.
  frame(now) {
    if (this.debugPanicNext) { this.debugPanicNext = false; try { debug_panic(); } catch (e) { this.internalError(e); return; } }
    try {
      this.frameBody(now);
    } catch (e) {
      this.internalError(e);
      return;
    }
    requestAnimationFrame((t) => this.frame(t));
  }

  internalError(e) {
    let why = e?.message ?? String(e);
    try { const p = last_panic(); if (p) why = p.replace(/\s+/g, " "); } catch (_) { /* keep e */ }
    this.lab = null; // after a wasm panic its objects may be left borrowed: stop using them
    this.playing = false;
    this.playBtn.textContent = 'play';
    this.errText.textContent = `The simulation stopped because of an internal error: ${why}. Reload the page to start again (the settings are in the URL); please report this.`;
    this.errBanner.hidden = false;
    this.root.setAttribute('data-internal-error', '1');
    console.warn('cck-lab: internal error', e);
  }

  frameBody(now) {
    const work0 = performance.now();
    const dtReal = Math.min(0.1, Math.max(0, (now - this.lastFrame) / 1000));
    this.frameTimes.push(now - this.lastFrame);
    if (this.frameTimes.length > 600) this.frameTimes.shift();
    this.lastFrame = now;
    const lab = this.lab;
    if (this.playing && lab) {
      this.simAcc += dtReal * this.cfg.speed;
      let n = Math.floor(this.simAcc / DT + 1e-9);
      this.simAcc -= n * DT;
      if (this.turbo > 0) n = this.turbo;
      const t0 = lab.t();
      for (let left = n; left > 0 && lab.advance(Math.min(left, 2000)); left -= 2000) { /* advance caps a call at 2000 steps */ }
      this.simSteps += Math.round((lab.t() - t0) / DT);
      this.rtfWin.push([now, n * DT, dtReal]);
    } else {
      this.rtfWin.push([now, 0, dtReal]);
    }
    while (this.rtfWin.length && now - this.rtfWin[0][0] > 1000) this.rtfWin.shift();
    if (lab) {
      const div = lab.diverged_at();
      if (Number.isFinite(div) && !this.divergedShown) {
        this.divergedShown = true;
        this.playing = false;
        this.playBtn.textContent = 'play';
        this.divText.textContent = `Paused: the run diverged at t = ${div.toFixed(2)} s — ${lab.divergence() || 'the state left the finite range'}. This controller could not hold the pole from there; reset (r, play or grabbing the cart) starts again from the seeded initial state.`;
        this.divBanner.hidden = false;
        this.root.setAttribute('data-diverged', div.toFixed(2));
      } else if (!Number.isFinite(div) && this.divergedShown) {
        this.hideDivergence(); // the state was set anew
      }
      if (this.renderer && !this.recovering) {
        const lost = this.renderer.lost();
        if (lost) this.recoverRenderer(lost);
        else {
          // draw() skips a frame whose picture is the one shown (paused, or settled): false.
          try { if (this.renderer.draw(lab, this.canvas.width, this.canvas.height)) this.framesDrawn++; } catch (e) { console.warn('draw', e); }
        }
      }
      const st = lab.state();
      const sim = this.rtfWin.reduce((a, r) => a + r[1], 0), wall = this.rtfWin.reduce((a, r) => a + r[2], 0);
      // Text and plots change only when what they show does: an unchanged page then presents
      // no frames (in software compositing each one costs most of a core).
      setText(this.hudT, `t = ${(st[0] ?? 0).toFixed(2)} s`);
      setText(this.hudRtf, `${wall > 0 ? (sim / wall).toFixed(2) : '0.00'}× real time`);
      this.plotCounter = (this.plotCounter ?? 0) + 1;
      // (A new model comes with a new status version; a resize clears the key.)
      const plotKey = `${this.version}|${st.join(',')}`;
      if (this.plotCounter % 3 === 0 && plotKey !== this.plotKey) {
        this.plotKey = plotKey;
        this.drawPlots(lab, st);
      }
    }
    this.workTimes.push(performance.now() - work0);
    if (this.workTimes.length > 600) this.workTimes.shift();
  }

  drawPlots(lab, st) {
    const hist = lab.history();
    drawSeries(this.plotStates, hist, [1, 2, 3, 4, 5], ['x', 'θ', 'ẋ', 'θ̇', 'F'], 'plant states and F');
    if (this.mode !== 'full') return;
    drawSeries(this.plotU, hist, [6], ['u'], 'command u (N)', { colors: ['#5fd6cc'], zero: true });
    drawSeries(this.plotJ, hist, [7], ['J'], 'running LQR cost J', { colors: ['#c6a0ff'], zero: true });
    if (this.info !== this.drawnInfo) { drawEigen(this.plotEig, this.info); this.drawnInfo = this.info; }
    const t = st[0] ?? 0;
    if (this.predT < 0 || t - this.predT >= 0.5 || t < this.predT) {
      this.pred = lab.predict(PRED_STEPS);
      this.predT = t;
      drawPrediction(this.plotPred, this.pred, PRED_STEPS, t);
    }
  }

  // ---------- test hooks ----------
  // Makes the next frame panic inside wasm (the internal-error path).
  debugPanic() { this.debugPanicNext = true; }
  // Kills the retrain worker mid-retrain. 'terminate': silently, as the browser would (only the
  // watchdog can notice); 'crash': the next job's worker throws an uncaught error instead.
  debugKillWorker(mode = 'terminate') {
    if (mode === 'crash') { this.debugCrashNext = true; return; }
    this.worker?.terminate(); // the page is not told: its bookkeeping still has the job running
  }

  // Loses the graphics device: WebGPU's device.destroy(), WebGL2's WEBGL_lose_context.
  debugLoseDevice() {
    if (this.backendEl.textContent === 'WebGPU') this.renderer?.debug_destroy_device();
    else this.canvas.getContext('webgl2')?.getExtension('WEBGL_lose_context')?.loseContext();
  }

  // Steps per frame instead of real time (0: real time), for the soak test.
  debugTurbo(steps) { this.turbo = Math.max(0, Math.floor(steps)); }

  reliability() {
    return { jobs: { ...this.jobs }, busy: this.busy, pending: !!(this.debounce || this.afterJob), maxWaitMs: MAX_WAIT_MS, urlWrites: this.urlWrites ?? 0, urlSyncMs: URL_SYNC_MS, workerMemBytes: this.workerMemBytes,
             wasmMemBytes: this.wasm?.memory?.buffer?.byteLength ?? 0, simSteps: this.simSteps,
             renderRecoveries: this.renderRecoveries.slice(), framesDrawn: this.framesDrawn, hiddenPaused: this.hiddenPaused, playing: this.playing,
             diverged: this.divergedShown };
  }

  stats() {
    const ft = [...this.frameTimes].sort((a, b) => a - b);
    const q = (p) => ft.length ? ft[Math.min(ft.length - 1, Math.floor(p * ft.length))] : NaN;
    const wt = [...this.workTimes].sort((a, b) => a - b);
    const w = (p) => wt.length ? wt[Math.min(wt.length - 1, Math.floor(p * wt.length))] : NaN;
    return { version: this.version, trainMs: this.trainMs, frames: ft.length, median: q(0.5), p95: q(0.95), max: ft[ft.length - 1],
             workMedian: w(0.5), workP95: w(0.95), workMax: wt[wt.length - 1], backend: this.backendEl.textContent };
  }
}
