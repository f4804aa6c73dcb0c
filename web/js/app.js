// One lab: canvas, controls, plots, retrain worker. Used by the <cck-lab> element (cck-lab.js),
// in full mode on index.html and in compact mode when embedded. Data flows one way:
// controls → worker (retrain) → model → simulation (wasm) → renderer and plots.
// This file holds the settings and the retrain jobs; the rest is in its parts:
//   controls.js  the DOM (buildLab)            scheduler.js  when to retrain (no DOM)
//   view.js      canvas, render loop, input     models.js     presets, import/export, URL
//   plots.js     the plots' drawing             messages.js   the words for the user
//   protocol.js  the worker messages            test-hooks.js hooks of the core's test build
//   theme.js     the scene's and plots' theme
import { Lab, create_renderer } from '../pkg/cck_lab.js';
import { parseConfig, trainConfig, fmt, LIMITS, controlArgs, controlMessage, describeControl } from './config.js';
import { el } from './dom.js';
import { startWorker } from './wasm.js';
import * as msg from './protocol.js';
import { RetrainScheduler, MAX_WAIT_MS, WAIT_FOR_JOB_MS } from './scheduler.js';
import { buildLab } from './controls.js';
import { viewMethods, setText } from './view.js';
import { modelMethods, URL_SYNC_MS } from './models.js';
import { describe, explain, fitRemedies, healthLevel, healthText, healthTitle } from './messages.js';
import { installTestHooks } from './test-hooks.js';
import { themeMethods } from './theme.js';

// The progress line tells of a wait (queued, the stage running) only once it has lasted this
// long: a retrain at the paper's settings takes about 40 ms, its four stage lines would only
// flicker, and where the page draws in software each text change is a repaint on the cores the
// retrain needs.
const PROGRESS_AFTER_MS = 150;
// A worker that sends nothing for this long while it trains is taken for dead. The longest
// stage at the largest setting the page accepts (N = 400 000, M = 40: the fit) takes about 5 s
// on a 2-core Xeon; a slow device gets ample margin.
const WATCHDOG_MS = 60_000;
// Starts of an MPC health check a request to the check worker: the count on the page moves
// every few hundred milliseconds at the paper's settings (docs/performance.md).
const CHECK_BATCH = 2;
// A law's control at rest this long has its health checked (a drag checks once, at its end).
const RECHECK_AFTER_MS = 200;

export class LabApp {
  // `core`: the loaded wasm core (loadCore in wasm.js): its exports and the constants it shares.
  constructor(root, core, { mode = 'full', attrs = (_) => null, urlState = false } = {}) {
    this.root = root;
    this.core = core;
    this.mode = mode;
    this.urlState = urlState;
    const fromUrl = urlState ? new URLSearchParams(location.search) : null;
    const parsed = parseConfig(fromUrl ? (k) => fromUrl.get(k) ?? attrs(k) : attrs, { presets: Object.keys(core.PRESETS) });
    this.cfg = parsed.config;
    this.warnings = parsed.warnings;
    this.forceWebgl = (fromUrl?.get('backend') ?? attrs('backend')) === 'webgl2';
    this.autoplay = attrs('autoplay') !== 'false';
    this.playing = this.autoplay;
    this.version = 0;
    this.jobId = 0;
    this.worker = null;
    this.lastGood = null; // description of the last good controller (DARE solved, health not 'few')
    this.lastGoodModel = null; // its model JSON and health, run again when a later one fails
    this.lastGoodHealth = null;
    this.running = null; // description of the running controller, good or not
    this.runningGood = false; // whether it is the last good one
    this.healthNow = null; // the running controller's closed-loop health (src/web/protocol.rs Health)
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
    this.nextRequestExtra = null; // fields added to the next train request only
    // Retrain bookkeeping, read by the tests (reliability()).
    // cancelled: stale jobs stopped (cooperatively or by terminating the worker); cancelRequests:
    // stale flags set, of which stoppedInPlace ended with the worker's "cancelled".
    this.jobs = { requested: 0, coalesced: 0, leading: 0, started: 0, cancelled: 0, cancelRequests: 0, stoppedInPlace: 0, done: 0, failed: 0, workerLost: 0, retried: 0, maxQueued: 0 };
    this.scheduler = new RetrainScheduler({
      jobs: this.jobs,
      start: () => this.startJob(this.cfg),
      flagStale: () => this.flagStale(),
      terminate: () => { this.worker?.terminate(); this.worker = null; },
      waiting: (text) => this.waiting(text),
      waitForJobMs: WAIT_FOR_JOB_MS,
      patienceMs: WATCHDOG_MS,
    });
    this.watchdogMs = WATCHDOG_MS;
    this.stopInPlace = true; // stale jobs stopped by the flag where it reaches them (a benchmark turns it off)
    this.workerMemBytes = 0;
    this.renderRecoveries = [];
    this.webgpuRetries = 3; // device losses WebGPU is re-created after; then WebGL2 takes over
    this.framesDrawn = 0;
    this.turbo = 0; // steps per frame instead of real time (the soak test's hook sets it)
    this.frameBudgetMs = 20; // a frame's interval budget (60 Hz with a little slack), for adaptToLateFrames
    this.lateWindowFrames = 60; // frames a window of adaptToLateFrames (1 s at 60 Hz)
    this.plotEvery = 1; // a plot is drawn every plotEvery-th frame (2 once frames come late)
    this.simSteps = 0;
    buildLab(this);
    this.bindInput();
    if (typeof core.exports.debug_panic === 'function') installTestHooks(this, core.exports);
  }

  // The scheduler's state, under the names the browser tests read and set.
  get busy() { return this.scheduler.running; }
  get debounce() { return this.scheduler.pending; }
  get afterJob() { return this.scheduler.queued; }
  get lastRequest() { return this.scheduler.lastRequest; }
  get waitForJobMs() { return this.scheduler.waitForJobMs; }
  set waitForJobMs(ms) { this.scheduler.waitForJobMs = ms; }
  // A job silent this long is taken for dead; a request queued mid-drag waits as long for it.
  get watchdogMs() { return this.scheduler.patienceMs; }
  set watchdogMs(ms) { this.scheduler.patienceMs = ms; }

  // ---------- start ----------
  async start() {
    this.lab = new Lab(this.cfg.scenario, this.cfg.tau);
    this.lab.reset(this.cfg.seed);
    this.applyControl();
    this.resizeCanvas();
    try {
      this.renderer = await create_renderer(this.canvas, this.forceWebgl);
      this.backendEl.textContent = this.renderer.backend();
    } catch (e) {
      this.renderer = null;
      const note = el('div', { class: 'cck-nogpu', 'data-testid': 'no-gpu' },
        el('strong', { text: 'No WebGPU or WebGL2 here.' }),
        el('span', { text: ` The simulation and plots still run, but the picture cannot be drawn (${e?.message ?? e}).` }));
      this.canvas.replaceWith(note);
      this.backendEl.textContent = 'none';
    }
    if (this.warnings.length) {
      this.root.setAttribute('data-warnings', this.warnings.join('; '));
      this.note(this.warnings.join('; '));
    }
    // A live divergence (view.js marks it on the root) turns the health red at once.
    new MutationObserver(() => this.renderHealth()).observe(this.root, { attributes: true, attributeFilter: ['data-diverged'] });
    new ResizeObserver(() => { this.resizeCanvas(); this.drawnInfo = undefined; this.predT = -1; this.plotKey = undefined; }).observe(this.root);
    document.addEventListener('visibilitychange', () => this.onVisibility());
    // A change whose settings are still on their way to the address bar is written on leaving.
    window.addEventListener('pagehide', () => { if (this.urlTimer) this.writeUrl(); });
    this.lastFrame = performance.now();
    requestAnimationFrame((t) => this.frame(t));
    if (this.cfg.preset) await this.onPreset(this.cfg.preset);
    else this.scheduleRetrain(0);
  }

  // ---------- settings and retraining ----------
  onSetting(key, value) {
    // A value outside the trainable range is refused here, the control back on the running
    // value: the other settings keep training (a rejected T must not fail every later retrain).
    const lim = LIMITS[key];
    if (lim && !(Number.isFinite(value) && value >= lim.min && value <= lim.max)) {
      this.note(`${key === 'tau' ? 'T' : key} = ${value} cannot be trained: use ${lim.min}…${lim.max}; keeping ${fmt(this.cfg[key])}`);
      const i = this.inputs?.[key];
      if (i) { i.input.value = this.cfg[key]; if (i.out) i.out.textContent = fmt(this.cfg[key]); }
      return;
    }
    this.cfg[key] = value;
    // The sliders' controller from now on: the menu says "trained here" (after a preset, an
    // import or a search cell alike).
    this.cfg.preset = '';
    if (this.presetSel) this.presetSel.value = '';
    this.syncUrl();
    this.scheduleRetrain();
  }

  onScenario(s) {
    this.cfg.scenario = s;
    this.lab?.set_scenario(s);
    this.onSetting('scenario', s);
  }

  // A change asks for a retrain (scheduler.js decides when it starts).
  scheduleRetrain(delay) { this.scheduler.request(delay); }

  // A request is due now (trailing: the input has stopped); tests call it directly.
  retrain(trailing = false) { this.scheduler.retrain(trailing); }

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

  // Drops the pending request and the running job (a preset or imported model replaces them).
  cancelRetrains() {
    clearTimeout(this.watchdog);
    this.scheduler.cancel();
  }

  spawnWorker() {
    const w = startWorker();
    // The stale-job flag this worker's core checks (worker.js): cross-origin isolated pages only.
    this.cancelCtl = null;
    if (globalThis.crossOriginIsolated && typeof SharedArrayBuffer !== 'undefined') {
      this.cancelCtl = new Int32Array(new SharedArrayBuffer(4));
      w.postMessage(msg.cancelBuffer(this.cancelCtl.buffer));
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
  // "cancelled" at its next check and the waiting request starts); false where not.
  flagStale() {
    if (!(this.stopInPlace && this.cancelCtl && this.job) || this.job.flagged) return false;
    Atomics.store(this.cancelCtl, 0, this.job.id);
    this.job.flagged = true;
    this.jobs.cancelRequests++;
    return true;
  }

  startJob(cfg, retried = false) {
    if (!this.worker) this.worker = this.spawnWorker();
    const id = ++this.jobId;
    this.jobs.started++;
    this.job = { id, cfg: { ...cfg }, retried, start: performance.now() };
    this.scheduler.started();
    this.waiting('retraining: starting the worker…');
    // requestExtra: worker-protocol fields a benchmark adds (e.g. {kmeans_split: true}).
    const extra = { ...this.requestExtra, ...this.nextRequestExtra };
    this.nextRequestExtra = null;
    // The health check after the DARE runs the LQRs' law (milliseconds); an MPC's takes seconds:
    // the check worker runs it after the model arrives (startMpcCheck).
    if (cfg.controller !== 'mpc') extra.control = controlMessage(cfg);
    this.worker.postMessage(msg.train(id, trainConfig(cfg), extra));
    this.armWatchdog();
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
    this.scheduler.ended();
    if (this.scheduler.next()) return; // a newer request was waiting for this job: it runs instead
    if (!job.retried) {
      this.jobs.retried++;
      const keep = this.keepText();
      this.setStatus(`${describe(job.cfg)} · the retrain worker ${what}; restarted it and retrying once${keep}`, true);
      this.startJob(job.cfg, true);
    } else {
      this.jobs.failed++;
      this.fail(job.cfg, 'worker', `the retrain worker ${what}, again after a restart; change a setting to try again`);
    }
  }

  // A reply of the retrain worker (src/web/protocol.rs).
  onWorkerMessage(text) {
    const m = msg.parse(text);
    if (!m || m.type === 'hello') return;
    if (m.type === 'memory') { this.workerMemBytes = m.bytes; return; }
    if (!this.job || m.id !== this.job.id || !this.busy) return; // a stale job
    this.armWatchdog();
    if (m.type === 'progress') {
      this.waiting(`retraining: ${m.stage}…`);
      return;
    }
    if (m.type === 'failed' && m.stage === 'worker') { this.workerLost(`failed (${m.message})`); return; }
    clearTimeout(this.watchdog);
    this.scheduler.ended();
    if (m.type === 'cancelled') {
      // Stopped in place: the same worker takes the waiting request at once.
      this.jobs.cancelled++;
      this.jobs.stoppedInPlace++;
      this.scheduler.next();
      return;
    }
    const cfg = this.job.cfg;
    if (m.type === 'trained') this.jobs.done++; else this.jobs.failed++;
    if (m.type === 'trained') {
      try {
        this.lab.set_model_json(m.model);
        const t = m.times;
        this.adopt(describe(cfg), m.model, m.health);
        // The law changed meanwhile, or it is an MPC: the model's check under the running law.
        if (JSON.stringify(m.health?.law) !== JSON.stringify(this.lawKey())) this.recheck();
        this.failedMsg = '';
        this.trainMs = t.total_ms;
        const warn = Array.isArray(m.warnings) && m.warnings.length ? ` · note: ${m.warnings.map((w) => this.remedied(cfg, w)).join('; ')}` : '';
        this.setStatus(`${describe(cfg)} · trained in ${Math.round(t.total_ms)} ms · LQR ok${warn}`, false);
        this.status.setAttribute('data-warnings', String(m.warnings?.length ?? 0));
        const ms = (v, kept) => (kept ? 'kept' : `${Math.round(v)} ms`);
        this.settled();
        this.progress.textContent = `data ${ms(t.data_ms, m.reused?.data)} · centres ${ms(t.centres_ms, m.reused?.centres)} · fit ${Math.round(t.fit_ms)} ms${m.split === 'helper' ? ' (split with a helper worker)' : ''} · DARE ${Math.round(t.lqr_ms)} ms · worker round trip ${Math.round(performance.now() - this.job.start)} ms · ρ(A−BK) = ${fmt(m.radius, 4)}`;
        this.modelChanged();
      } catch (e) {
        this.fail(cfg, 'worker', e?.message ?? String(e));
      }
    } else {
      this.fail(cfg, m.stage, m.message);
    }
    this.scheduler.next();
  }

  // A controller now runs: it becomes the last good one unless it holds few starts (a solved
  // DARE says nothing about the true plant).
  adopt(desc, model, health) {
    this.running = desc;
    this.runningGood = !!health && healthLevel(health) !== 'few';
    if (this.runningGood) {
      this.lastGood = desc;
      this.lastGoodModel = model;
      this.lastGoodHealth = health;
    }
    this.showHealth(health);
  }

  // What keeps running after a failed retrain: the last good controller (run again if a poor
  // one replaced it), else the poor one, said as such, else nothing.
  keepText() {
    if (this.lastGood && !this.runningGood && this.lastGoodModel) {
      try {
        this.lab.set_model_json(this.lastGoodModel);
        this.running = this.lastGood;
        this.runningGood = true;
        this.showHealth(this.lastGoodHealth);
        if (JSON.stringify(this.lastGoodHealth?.law) !== JSON.stringify(this.lawKey())) this.recheck();
        this.modelChanged();
        if (this.divergedShown) this.reset(); // the poor controller's lost run starts again
      } catch (_) { /* the running controller stays */ }
    }
    if (this.lastGood && this.runningGood) return ` — still running the last good controller (${this.lastGood})`;
    if (this.running && this.healthNow) return ` — still running ${this.running}, which ${healthText(this.healthNow).replace(/^holds/, 'holds only')}`;
    return ' — no controller yet: the cart runs open loop';
  }

  // The running controller's health next to the DARE's verdict; `null` hides it.
  showHealth(h) {
    this.healthNow = h ?? null;
    this.renderHealth();
  }

  renderHealth() {
    const e = this.healthEl;
    if (!e) return;
    const h = this.healthNow;
    e.hidden = !h;
    if (!h) { e.textContent = ''; e.setAttribute('data-trials', '0'); e.setAttribute('data-held', '0'); e.removeAttribute('data-level'); return; }
    const div = this.root.getAttribute('data-diverged');
    const level = div !== null ? 'few' : h.error || (h.checking && !h.trials) ? 'pending' : healthLevel(h);
    e.textContent = `${healthText(h)}${div !== null ? ` · this run diverged at t = ${div} s` : ''}`;
    e.title = healthTitle(h);
    e.setAttribute('data-trials', String(h.trials));
    e.setAttribute('data-held', String(h.held));
    e.setAttribute('data-level', level);
    if (div !== null) e.setAttribute('data-live', 'diverged'); else e.removeAttribute('data-live');
    e.className = `cck-health cck-health-${level}`;
    // The theme's colours where style.css defines them, these otherwise.
    e.style.color = `var(--cck-health-${level}, ${{ ok: '#2e9d4a', some: '#c98a00', few: '#d23c3c', pending: '#8c9ab0' }[level]})`;
  }

  // ---------- the control law (docs/method.md §16) ----------
  // A control of the law changed: the lab runs the new law at once (no retrain), the URL and the
  // health follow. A law the core refuses leaves the running one, with a notice.
  onControl(key, value) {
    const prev = this.cfg[key];
    this.cfg[key] = value;
    if (!this.applyControl()) { this.cfg[key] = prev; this.syncControls(); return; }
    this.syncUrl();
    // A dragged slider sends a value a frame: the health is checked once it rests, and says
    // meanwhile that it is not yet known.
    if (this.lab?.has_model()) this.showHealth({ law: this.lawKey(), trials: 0, held: 0, finite: 0, ms: 0, seconds: 0, checking: true, of: this.core.HEALTH_TRIALS });
    clearTimeout(this.recheckTimer);
    this.recheckTimer = setTimeout(() => this.recheck(), RECHECK_AFTER_MS);
  }

  // Sets the law on the lab; false (with a notice) when the core refuses it.
  applyControl() {
    if (!this.lab) return true;
    try {
      this.lab.set_control(...controlArgs(this.cfg));
    } catch (e) {
      this.note(`${describeControl(this.cfg)} cannot run: ${e?.message ?? e}`);
      return false;
    }
    this.syncControls();
    this.renderControlStatus(true);
    this.plotKey = undefined; // the bounds and the forecast change with the law
    this.predT = -1;
    return true;
  }

  // The law's controls as the settings are: F_max and H apply to the MPC only.
  syncControls() {
    const mpc = this.cfg.controller === 'mpc';
    if (this.controllerSel) this.controllerSel.value = this.cfg.controller;
    for (const key of ['umax', 'fmax', 'horizon']) {
      const i = this.inputs?.[key];
      if (!i) continue;
      const v = this.cfg[key];
      i.input.value = i.none !== undefined && !(v > 0) ? i.none : v;
      if (i.out) i.out.textContent = key === 'horizon' ? String(v) : v > 0 ? `${fmt(v)} N` : 'none';
      const off = key !== 'umax' && !mpc;
      i.input.disabled = off;
      i.input.closest('label')?.classList.toggle('cck-off', off);
    }
    this.root.setAttribute('data-controller', this.cfg.controller);
  }

  // The law as the health check reports it (src/mpc ControlLaw's JSON).
  lawKey() {
    const c = controlMessage(this.cfg);
    if (c.controller === 'mpc') return { mpc: { horizon: c.horizon, u_max: c.u_max ?? null, f_max: c.f_max ?? null } };
    return c.u_max ? { 'clipped-lqr': { u_max: c.u_max } } : 'lqr';
  }

  // The running model's closed-loop health under the running law: at once for the LQRs (a few
  // milliseconds here), a few starts at a time in the check worker for an MPC.
  recheck() {
    if (!this.lab?.has_model()) return;
    const model = this.lab.model_json();
    if (this.cfg.controller === 'mpc') { this.startMpcCheck(model); return; }
    this.stopMpcCheck();
    const check = this.core.exports.closed_loop_health;
    const h = JSON.parse(check(model, this.cfg.scenario, JSON.stringify(controlMessage(this.cfg)), () => performance.now()));
    if (!h.error) this.showHealth(h);
  }

  startMpcCheck(model) {
    // A batch still running in the worker is for the old law or model: that worker goes.
    if (this.checkBusy) this.stopMpcCheck();
    this.checkId = (this.checkId ?? 0) + 1;
    this.mpcCheck = { id: this.checkId, model, scenario: this.cfg.scenario, control: controlMessage(this.cfg), law: this.lawKey(), trials: 0, held: 0, finite: 0, ms: 0, seconds: 0 };
    this.showHealth({ ...this.mpcCheck, checking: true, of: this.core.HEALTH_TRIALS });
    this.sendCheck();
  }

  stopMpcCheck() {
    this.mpcCheck = null;
    if (this.checkBusy) { this.checker?.terminate(); this.checker = null; this.checkBusy = false; }
  }

  sendCheck() {
    const c = this.mpcCheck;
    if (!this.checker) {
      const w = startWorker('cck-check');
      w.onmessage = (ev) => { if (w === this.checker) this.onCheckMessage(ev.data); };
      w.onerror = (ev) => {
        ev.preventDefault?.();
        if (w !== this.checker) return;
        this.checker = null; this.checkBusy = false;
        if (this.mpcCheck) this.showHealth({ ...this.mpcCheck, checking: false, error: `the check worker stopped (${ev.message || 'it could not start'})` });
      };
      this.checker = w;
    }
    this.checkBusy = true;
    // A few starts a request: the health line counts up while the rest run.
    const batch = Math.min(CHECK_BATCH, this.core.HEALTH_TRIALS - c.trials);
    this.checker.postMessage(msg.check(c.id, c.model, c.scenario, c.control, c.trials, batch));
  }

  onCheckMessage(text) {
    const m = msg.parse(text);
    const c = this.mpcCheck;
    if (!m || !c || m.id !== c.id || (m.type !== 'checked' && m.type !== 'failed')) return;
    this.checkBusy = false;
    if (m.type === 'failed') {
      // No MPC for this model (src/web/law.rs): the LQR runs, clipped at u_max; its health is
      // the one that tells, said with why.
      const fallback = { controller: 'lqr', ...(c.control.u_max ? { u_max: c.control.u_max } : {}) };
      const h = JSON.parse(this.core.exports.closed_loop_health(c.model, c.scenario, JSON.stringify(fallback), () => performance.now()));
      this.showHealth(h.error ? { ...c, checking: false, error: m.message } : { ...h, instead: m.message.replace(/^MPC: /, '') });
      return;
    }
    const h = m.health;
    c.trials += h.trials; c.held += h.held; c.finite += h.finite; c.ms += h.ms; c.seconds = h.seconds; c.law = h.law;
    const done = c.trials >= this.core.HEALTH_TRIALS;
    this.showHealth({ ...c, checking: !done, of: this.core.HEALTH_TRIALS });
    if (!done) this.sendCheck();
  }

  // The law's status line: what runs and, for the MPC, its step times and counts (the lab's
  // own, since the last reset). `now`: at once (a new law), else at most twice a second.
  renderControlStatus(now = false) {
    const e = this.controlStatus;
    if (!e || !this.lab) return;
    const t = performance.now();
    if (!now && t - (this.controlStatusAt ?? 0) < 500) return;
    this.controlStatusAt = t;
    let s;
    try { s = JSON.parse(this.lab.control_status()); } catch (_) { return; }
    const law = describeControl(this.cfg);
    let text;
    if (s.controller === 'mpc' && !s.running) {
      text = this.lab.has_model()
        ? `${law} cannot run with this model: ${s.error.replace(/^MPC: /, '')}; the LQR runs meanwhile${s.u_max ? `, clipped at |u| ≤ ${fmt(s.u_max)} N` : ''}`
        : `${law}: waiting for a model`;
    } else if (s.controller === 'mpc') {
      const share = s.steps ? Math.round(100 * s.qp_steps / s.steps) : 0;
      text = `${law} · step ${s.solve_ms_p50 === null ? '—' : `${fmt(s.solve_ms_p50, 2)} ms median, ${fmt(s.solve_ms_max, 2)} ms max`} (last 10 s) · QP on ${share} % of ${s.steps} steps · ${s.infeasible_steps} softened${s.failed_steps ? ` · ${s.failed_steps} solver fallbacks` : ''}`;
    } else {
      text = `${law}${s.clipped ? '' : ' (the paper\'s u = −Kψ)'}`;
    }
    setText(e, `control: ${text}`);
    e.classList.toggle('cck-failed', s.controller === 'mpc' && !s.running && this.lab.has_model());
    const attrs = { 'data-controller': s.controller, 'data-running': String(s.controller !== 'mpc' || s.running), 'data-steps': String(s.steps), 'data-qp-steps': String(s.qp_steps),
      'data-infeasible-steps': String(s.infeasible_steps), 'data-solve-ms-p50': s.solve_ms_p50 === null ? '' : String(s.solve_ms_p50), 'data-solve-ms-max': s.solve_ms_max === null ? '' : String(s.solve_ms_max) };
    for (const [k, v] of Object.entries(attrs)) if (e.getAttribute(k) !== v) e.setAttribute(k, v);
  }

  // Whether the search has scored larger ε at this setting's M (same scenario, T, method) and
  // every one failed: then "a larger ε" is no remedy.
  largerEpsFails(cfg) {
    const g = this.search?.grid;
    if (!g || g.scenario !== cfg.scenario || g.tau !== cfg.tau || g.method !== cfg.method) return false;
    const larger = (this.search.cells ?? []).filter((c) => c.m === cfg.observables && c.e > cfg.dilation && c.state === 'done');
    return larger.length > 0 && larger.every((c) => !c.row?.lqr_ok);
  }

  // The core's message with the remedies that fit this setting (messages.js fitRemedies).
  remedied(cfg, text) { return fitRemedies(text, cfg, { largerEpsFails: this.largerEpsFails(cfg) }); }

  fail(cfg, stage, message) {
    const keep = this.keepText();
    this.setStatus(`${describe(cfg)} · ${explain(stage, this.remedied(cfg, message))}${keep}`, true);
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

  // A short notice on the stage; kind 'ok' (a success, "link copied") is styled as one (class
  // msg-ok), anything else as a warning.
  note(text, kind = '') {
    this.banner.textContent = text;
    this.banner.classList.toggle('msg-ok', kind === 'ok');
    this.banner.setAttribute('data-kind', kind === 'ok' ? 'ok' : 'warning');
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

  // ---------- for the tests and benchmarks ----------
  reliability() {
    return { jobs: { ...this.jobs }, busy: this.busy, pending: !!(this.scheduler.pending || this.scheduler.queued), maxWaitMs: MAX_WAIT_MS, urlWrites: this.urlWrites ?? 0, urlSyncMs: URL_SYNC_MS, workerMemBytes: this.workerMemBytes,
             wasmMemBytes: this.core.memory?.buffer?.byteLength ?? 0, simSteps: this.simSteps,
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

Object.assign(LabApp.prototype, viewMethods, modelMethods, themeMethods);
