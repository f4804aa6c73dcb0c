// Models in and out of the lab: the paper's presets (the core's list, files served from
// web/models), model files imported or dropped, the current model exported, and the settings
// in the address bar and in a copied link. Methods of LabApp (app.js).
import { toQuery, fmt, controlMessage } from './config.js';
import { el } from './dom.js';
import { describe, plainModelError } from './messages.js';

// The settings reach the address bar this long after a change (a drag writes them a few times a
// second; the last change's are always written, and a page left meanwhile writes them at once).
// Event by event, a 3 s drag would call history.replaceState 180 times, near Chromium's limit
// of 200 in 10 s, and each call is work in the browser process beside the retrain.
export const URL_SYNC_MS = 250;
// The controller menu's value while a model that is not a preset runs (showLoaded).
const LOADED = 'loaded-model';

export const modelMethods = {
  async onPreset(id) {
    this.cfg.preset = id;
    this.syncUrl();
    if (!id) { this.scheduleRetrain(0); return; }
    const p = this.core.PRESETS[id];
    try {
      const res = await fetch(new URL(`../models/${p.file}`, import.meta.url));
      if (!res.ok) throw new Error(`${p.file} is not on this server (HTTP ${res.status}); \`cargo xtask serve\` copies the authors' models`);
      const text = await res.text();
      this.cancelRetrains();
      this.cfg.scenario = p.scenario;
      if (this.scenarioSel) this.scenarioSel.value = p.scenario;
      this.lab.set_scenario(p.scenario);
      this.loadModelText(text, p.label);
    } catch (e) {
      this.setStatus(`preset ${id}: ${e?.message ?? e}${this.keepText()}`, true);
    }
  },

  // Loads a model file's text (a preset, an imported file, a search cell: `source` names it)
  // and restarts the run from the seeded start, so that controllers are compared from the same
  // initial state. `menu`: the controller menu's line for a model that is not a preset.
  loadModelText(text, source, menu = '') {
    try {
      this.lab.set_model_json(text);
    } catch (e) {
      throw new Error(plainModelError(e?.message ?? String(e)));
    }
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
    // The stored K on the true plant, as the worker checks a retrained one.
    let health = null;
    const check = this.core.exports.closed_loop_health;
    if (typeof check === 'function') {
      // The LQRs' law here (milliseconds); an MPC's check follows in the check worker.
      const control = this.cfg.controller === 'mpc' ? '' : JSON.stringify(controlMessage(this.cfg));
      const h = JSON.parse(check(text, this.cfg.scenario, control, () => performance.now()));
      if (!h.error) health = h;
    }
    this.adopt(describe(this.cfg), text, health);
    if (this.cfg.controller === 'mpc') this.recheck();
    this.showLoaded(menu);
    this.reset();
    this.setStatus(`${describe(this.cfg)} · loaded ${source} · LQR ok (stored K) · restarted from the seeded start (seed ${this.cfg.seed})`, false);
    this.settled();
    this.progress.textContent = '';
    this.modelChanged();
  },

  async importFile(file) {
    try {
      if (file.size > 5e6) throw new Error('the file is larger than 5 MB; a model file is a few kB');
      const text = await file.text();
      this.cancelRetrains();
      this.cfg.preset = '';
      if (this.presetSel) this.presetSel.value = '';
      this.loadModelText(text, `"${file.name}"`, `imported: ${file.name}`);
      this.syncUrl();
    } catch (e) {
      this.setStatus(`import of "${file.name}" failed: ${e?.message ?? e}${this.keepText()}`, true);
    }
  },

  // The controller menu for a loaded model that is not a preset (an import, a search cell): a
  // line that names it, not "trained here"; '' shows the preset or the sliders' line.
  showLoaded(menu) {
    const sel = this.presetSel;
    if (!sel) return;
    if (!this.loadedOpt) {
      this.loadedOpt = el('option', { value: LOADED, disabled: true, hidden: true });
      sel.append(this.loadedOpt);
    }
    this.loadedOpt.textContent = menu;
    this.loadedOpt.hidden = !menu;
    if (menu) sel.value = LOADED;
    else if (sel.value === LOADED) sel.value = this.cfg.preset ?? '';
  },

  exportModel() {
    const text = this.lab?.model_json();
    if (!text) { this.note('there is no model to export yet'); return; }
    const a = el('a', { href: URL.createObjectURL(new Blob([text], { type: 'application/json' })), download: `cck-model_${this.cfg.scenario}_T${this.cfg.tau}_M${this.cfg.observables}_eps${this.cfg.dilation}.json` });
    document.body.append(a); a.click(); a.remove();
  },

  copyLink() {
    const url = `${location.origin}${location.pathname}?${toQuery(this.cfg)}`;
    navigator.clipboard?.writeText(url).then(() => this.note('link copied', 'ok'), () => this.note(`copy this link: ${url}`));
  },

  // The address bar follows the settings URL_SYNC_MS after a change, not event by event.
  syncUrl() {
    if (!this.urlState || this.urlTimer) return; // a pending write takes the latest settings
    this.urlTimer = setTimeout(() => this.writeUrl(), URL_SYNC_MS);
  },

  writeUrl() {
    clearTimeout(this.urlTimer);
    this.urlTimer = null;
    if (!this.urlState) return;
    const q = toQuery(this.cfg);
    history.replaceState(null, '', q ? `?${q}` : location.pathname);
    this.urlWrites = (this.urlWrites ?? 0) + 1;
  },
};
