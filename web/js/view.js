// The lab's canvas and render loop: one animation frame steps the simulation in real time (the
// core's DT), draws it (the core's Renderer: only when the picture changed), the HUD and the
// plots; the pointer drags the cart, the keys play, step, reset and kick; a lost graphics device
// is replaced. Methods of LabApp (app.js), on the state it holds.
import { create_renderer, last_panic } from '../pkg/cck_lab.js';
import { drawPanels, drawEigen, drawPrediction, drawPlan } from './plots.js';
import { simCanvas } from './controls.js';
import { el } from './dom.js';

// Samples of the model's forecast in the prediction plot (2 s).
const PRED_STEPS = 200;
// Late windows (net of those on time) before the picture takes a step down (adaptToLateFrames).
const LATE_WINDOWS = 3;

// Sets an element's text only when it changes (a same-text assignment still repaints).
// Returns whether it changed.
export function setText(e, text) {
  if (e.textContent === text) return false;
  e.textContent = text;
  return true;
}

// The scene's colours in the dark theme (src/render/scene.rs `colors`): the legend's fallbacks
// (theme.js sets the theme's as --scene-arrow-f, …) and the F and u plots' colours.
const COLOR_F = '#fa8c33', COLOR_U = '#59d9cc', COLOR_WALL_HOT = '#ed544d', COLOR_TORSION = '#c799fa';
const fmtN = (v) => (Math.abs(v) >= 1e3 ? v.toExponential(2) : v.toFixed(2));

export const viewMethods = {
  // The labels over the picture that a flat-shaded scene cannot draw: the ruler's metre numbers,
  // the legend of the arrows (with units and values), the wall contact force while the tip
  // presses, and "diverged". Positioned from the renderer's scene_summary (drawing-buffer px).
  buildOverlay() {
    const abs = 'position:absolute;pointer-events:none;';
    const o = el('div', { class: 'cck-scene-overlay', 'data-testid': 'scene-overlay', 'aria-hidden': 'true' });
    o.style.cssText = `${abs}inset:0;overflow:hidden;font:11px ui-monospace,"DejaVu Sans Mono",monospace;color:var(--scene-text,#c7d3e6);`;
    this.rulerEl = el('div', { 'data-testid': 'scene-ruler' });
    this.rulerEl.style.cssText = `${abs}left:0;right:0;top:0;height:0;`;
    const sw = (c, part) => { const e = el('span'); e.style.cssText = `display:inline-block;width:16px;height:3px;margin-right:5px;vertical-align:middle;background:var(--scene-${part},${c});`; return e; };
    this.legendF = el('span'); this.legendU = el('span');
    const row = (...c) => { const r = el('div', {}, ...c); r.style.whiteSpace = 'nowrap'; return r; };
    this.legendWall = row(sw(COLOR_WALL_HOT, 'wall-hot'), el('span', { text: 'wall pad on spring k_w, red while pressed' }));
    this.legendSpring = row(sw(COLOR_TORSION, 'torsion'), el('span', { text: 'torsional spring k_t at the pivot' }));
    this.legend = el('div', { class: 'cck-scene-legend', 'data-testid': 'scene-legend' },
      row(sw(COLOR_F, 'arrow-f'), this.legendF), row(sw(COLOR_U, 'arrow-u'), this.legendU), this.legendWall, this.legendSpring);
    this.legend.style.cssText = `${abs}top:8px;right:10px;background:var(--scene-panel,rgba(10,14,22,0.6));padding:3px 8px;border-radius:4px;line-height:1.5;`;
    this.contactEl = el('div', { 'data-testid': 'contact-force', hidden: true });
    this.contactEl.style.cssText = `${abs}color:var(--scene-contact,#ffd0c8);background:var(--scene-contact-bg,rgba(60,16,14,0.75));padding:1px 5px;border-radius:3px;transform:translate(-50%,-130%);white-space:nowrap;`;
    this.divergedEl = el('div', { 'data-testid': 'scene-diverged', hidden: true, text: 'diverged' });
    this.divergedEl.style.cssText = `${abs}left:50%;top:38%;transform:translate(-50%,-50%);font-size:20px;color:var(--scene-bad,#ff8f80);letter-spacing:0.1em;`;
    o.append(this.rulerEl, this.legend, this.contactEl, this.divergedEl);
    this.overlay = o;
    this.canvas.after(o); // under the banners and the help, which follow in the stage
    this.hudT.setAttribute('data-testid', 'sim-time');
  },

  updateOverlay(lab, st) {
    if (!this.overlay) this.buildOverlay();
    const f = st[5] ?? 0, u = st[6] ?? 0, fw = st[8] ?? 0;
    // Narrow pictures get the short legend, so that it leaves the scene visible.
    const narrow = this.canvas.clientWidth < 760;
    if (narrow !== this.legendNarrow) {
      this.legendNarrow = narrow;
      this.legendWall.lastChild.textContent = narrow ? 'wall (red: pressed)' : 'wall pad on spring k_w, red while pressed';
      this.legendSpring.lastChild.textContent = narrow ? 'spring k_t' : 'torsional spring k_t at the pivot';
      this.legend.style.fontSize = narrow ? '10px' : '';
      // Below the HUD, which takes the whole top line of a narrow picture.
      this.legend.style.top = narrow ? '34px' : '8px';
    }
    setText(this.legendF, narrow ? `F ${fmtN(f)} N` : `F filtered force on the cart: ${fmtN(f)} N`);
    setText(this.legendU, narrow ? `u ${fmtN(u)} N` : `u command (below the track): ${fmtN(u)} N`);
    const sc = lab.scenario();
    this.legendWall.hidden = sc === 'canonical';
    this.legendSpring.hidden = sc !== 'walls-spring';
    if (!this.renderer) return;
    let s;
    try { s = JSON.parse(this.renderer.scene_summary(lab)); } catch (_) { return; }
    this.sceneSummary = s;
    const dpr = window.devicePixelRatio || 1;
    const key = `${s.ruler.map((r) => r[0].toFixed(2) + '@' + Math.round(r[1])).join(',')}|${Math.round(s.ground_px)}`;
    if (key !== this.rulerKey) {
      this.rulerKey = key;
      const step = s.ruler.length > 1 ? s.ruler[1][0] - s.ruler[0][0] : 1;
      const digits = step < 0.99 ? 1 : 0;
      const top = (s.ground_px + 0.034 * s.px_per_m) / dpr;
      const spans = s.ruler.map(([m, px], i) => {
        const last = i === s.ruler.length - 1;
        const e = el('span', { text: `${(Math.abs(m) < 1e-6 ? 0 : m).toFixed(digits).replace('-', '−')}${last ? ' m' : ''}` });
        // The last label (with the unit) ends at its tick, so that it stays inside the picture.
        e.style.cssText = `position:absolute;left:${(px / dpr).toFixed(1)}px;top:${top.toFixed(1)}px;transform:translateX(${last ? '-85%' : '-50%'});color:var(--scene-muted,#8c9ab0);font-size:10px;white-space:nowrap;`;
        return e;
      });
      this.rulerEl.replaceChildren(...spans);
      this.rulerEl.setAttribute('data-labels', s.ruler.map((r) => r[0].toFixed(2)).join(' '));
    }
    // The contact force at the tip while it presses a wall (and the tip is in the picture).
    const cw = this.canvas.clientWidth, ch = this.canvas.clientHeight;
    const [tx, ty] = [s.tip_px[0] / dpr, s.tip_px[1] / dpr];
    const pressed = s.walls.find((w) => w.force > 0) && tx >= 0 && tx <= cw && ty >= 0 && ty <= ch;
    this.contactEl.hidden = !pressed;
    if (pressed) {
      setText(this.contactEl, `wall pushes the tip: ${fmtN(Math.abs(fw))} N`);
      // Centred over the tip, or anchored to the side that keeps it inside the picture.
      const shift = tx < 110 ? '0%' : tx > cw - 110 ? '-100%' : '-50%';
      this.contactEl.style.transform = `translate(${shift},-130%)`;
      this.contactEl.style.left = `${tx.toFixed(1)}px`;
      this.contactEl.style.top = `${Math.max(40, ty).toFixed(1)}px`;
      if (this.contactEl.getAttribute('data-force') !== Math.abs(fw).toFixed(4)) this.contactEl.setAttribute('data-force', Math.abs(fw).toFixed(4));
    }
    this.divergedEl.hidden = !s.diverged;
  },


  resizeCanvas() {
    const dpr = window.devicePixelRatio || 1;
    const r = this.canvas.getBoundingClientRect();
    this.canvas.width = Math.max(1, Math.round(r.width * dpr));
    this.canvas.height = Math.max(1, Math.round(r.height * dpr));
    this.renderer?.invalidate(); // setting the size clears the canvas, even to the same size
  },

  setPlaying(p) {
    if (p && this.divergedShown) { this.reset(); return; } // play on a diverged run starts it again
    this.playing = p;
    this.hiddenPaused = false;
    this.playBtn.textContent = p ? 'pause' : 'play';
  },

  singleStep() { this.setPlaying(false); this.lab?.advance(1); },

  reset() {
    const resume = this.divergedShown; // the pause was the divergence's, not the user's
    this.lab?.reset(this.cfg.seed);
    this.banner.hidden = true;
    this.hideDivergence();
    this.predT = -1;
    if (resume) this.setPlaying(true);
  },

  hideDivergence() {
    this.divergedShown = false;
    this.divBanner.hidden = true;
    this.root.removeAttribute('data-diverged');
  },

  kick(dv, dw) { this.lab?.kick(dv, dw); },

  toggleHelp(show) { this.help.hidden = show === undefined ? !this.help.hidden : !show; },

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
  },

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
  },

  replaceCanvas() {
    const c = simCanvas();
    this.canvas.replaceWith(c);
    this.canvas = c;
    this.bindCanvas(c);
    this.resizeCanvas();
  },

  bindInput() {
    this.bindCanvas(this.canvas);
    this.bindKeys();
  },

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
  },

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
  },

  dragTo(e) {
    const r = this.canvas.getBoundingClientRect();
    const dpr = window.devicePixelRatio || 1;
    const x = this.renderer.pixel_to_world_x((e.clientX - r.left) * dpr);
    if (Number.isFinite(x)) this.lab.drag_to(x);
  },

  // One animation frame. An exception here (a wasm panic, or a bug) must not leave a silently
  // frozen canvas: the simulation stops and the page says why; the controls keep working.
  frame(now) {
    try {
      this.frameBody(now);
    } catch (e) {
      this.internalError(e);
      return;
    }
    requestAnimationFrame((t) => this.frame(t));
  },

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
  },

  frameBody(now) {
    const DT = this.core.DT;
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
      let drawn = false;
      if (this.renderer && !this.recovering) {
        const lost = this.renderer.lost();
        if (lost) this.recoverRenderer(lost);
        else {
          // No moving trail for readers who ask for reduced motion (read each frame: it may change).
          this.reducedMotion ??= window.matchMedia?.('(prefers-reduced-motion: reduce)');
          const trail = !this.reducedMotion?.matches;
          if (this.trailFor !== this.renderer || this.trailOn !== trail) {
            this.renderer.set_trail(trail);
            this.trailFor = this.renderer; this.trailOn = trail;
          }
          // The theme's palette (theme.js), on a new renderer too.
          if (this.themeFor !== this.renderer || this.themeOn !== this.theme) {
            this.renderer.set_theme(this.theme ?? 'dark');
            this.themeFor = this.renderer; this.themeOn = this.theme;
          }
          // draw() skips a frame whose picture is the one shown (paused, or settled): false.
          try { if (this.renderer.draw(lab, this.canvas.width, this.canvas.height)) { this.framesDrawn++; drawn = true; } } catch (e) { console.warn('draw', e); }
        }
      }
      const st = lab.state();
      const sim = this.rtfWin.reduce((a, r) => a + r[1], 0), wall = this.rtfWin.reduce((a, r) => a + r[2], 0);
      // Text and plots change only when what they show does: an unchanged page then presents
      // no frames (in software compositing each one costs most of a core).
      const tNow = st[0] ?? 0;
      if (setText(this.hudT, `t = ${tNow.toFixed(2)} s`)) this.hudT.setAttribute('data-t', tNow.toFixed(2));
      // A paused run says so (the window's real-time factor would decay toward 0 meanwhile).
      setText(this.hudRtf, this.divergedShown ? 'diverged' : !this.playing ? 'paused' : `${wall > 0 ? (sim / wall).toFixed(2) : '0.00'}× real time`);
      if (drawn || !this.overlay) this.updateOverlay(lab, st);
      this.renderControlStatus();
      // One plot a frame (every plotEvery-th frame: adaptToLateFrames), in turn, each redrawn
      // when what it shows changed: a frame never carries every plot's redraw
      // (docs/performance.md, "Frames"). A new model comes with a new status version; a resize or
      // a new law clears the key.
      this.plotCounter = (this.plotCounter ?? 0) + 1;
      const plotKey = `${this.version}|${st.join(',')}`;
      if (plotKey !== this.plotKey) { this.plotKey = plotKey; this.plotsDue = new Set(this.plotParts()); }
      const parts = this.plotParts();
      const slot = this.plotCounter % this.plotEvery === 0 ? Math.floor(this.plotCounter / this.plotEvery) : -1;
      const part = slot >= 0 ? parts[slot % Math.max(3, parts.length)] : undefined;
      if (part && this.plotsDue?.delete(part)) this.drawPlots(lab, st, part);
    }
    this.workTimes.push(performance.now() - work0);
    if (this.workTimes.length > 600) this.workTimes.shift();
    if (this.playing && this.renderer) this.adaptToLateFrames(this.frameTimes[this.frameTimes.length - 1], performance.now() - work0);
  },

  // The picture follows the frames. Where the browser draws its GPU in software (no GPU:
  // SwiftShader) a search or a retrain on the other cores makes frames late, and two things
  // cost most: the plots' uploads and the scene's 4× MSAA. When LATE_WINDOWS more windows have
  // come late than on time (a window is late when its intervals' p95 is over the budget and
  // over 1.5× the quickest frames' interval, so that a display slower than 60 Hz is not taken
  // for a late one) while the page's own work stays small, the next step down is taken: the
  // plots redraw at half the rate, then the antialiasing goes off for this renderer
  // (antialias=auto only; on and off force it). The root says so (data-plot-rate,
  // data-antialias; why in the backend badge's title). docs/performance.md "Frames" has the
  // measurements.
  adaptToLateFrames(interval, work) {
    const r = this.renderer;
    if (this.cfg.antialias === 'off' && r.samples() > 1) { r.set_antialiasing(false); this.root.setAttribute('data-antialias', 'off'); }
    const canAntialias = this.cfg.antialias === 'auto' && r.samples() > 1 && this.antialiasFor !== r;
    if (this.plotEvery > 1 && !canAntialias) return;
    const w = (this.lateWindow ??= { intervals: [], work: [], late: 0 });
    w.intervals.push(interval); w.work.push(work);
    if (w.intervals.length < this.lateWindowFrames) return;
    const q = (v, p) => { const s = [...v].sort((a, b) => a - b); return s[Math.min(s.length - 1, Math.floor(p * s.length))]; };
    // The display's own interval is that of the quickest frames (the 10th percentile).
    const p95 = q(w.intervals, 0.95), display = q(w.intervals, 0.1), workP95 = q(w.work, 0.95);
    w.intervals.length = 0; w.work.length = 0;
    const late = p95 > Math.max(this.frameBudgetMs, 1.5 * display) && workP95 < this.frameBudgetMs / 2;
    // Lateness comes in bursts (a search cell ends, a worker starts): an on-time window takes
    // one late window back rather than all of them.
    w.late = late ? w.late + 1 : Math.max(0, w.late - 1);
    if (w.late < LATE_WINDOWS) return;
    w.late = 0;
    const why = `frames came ${Math.round(p95)} ms apart (p95) against a budget of ${this.frameBudgetMs} ms`;
    const said = this.backendEl.title ? `${this.backendEl.title}; ` : '';
    if (this.plotEvery === 1) {
      this.plotEvery = 2;
      this.root.setAttribute('data-plot-rate', 'half');
      this.backendEl.title = `${said}plots at half rate: ${why}`;
    } else {
      r.set_antialiasing(false);
      this.antialiasFor = r;
      this.root.setAttribute('data-antialias', 'off-late-frames');
      this.backendEl.title = `${said}antialiasing off: with it, ${why}`;
    }
  },

  // The plots this lab draws: the compact lab has the states' only.
  plotParts() { return this.mode === 'full' ? ['states', 'u', 'J', 'forecast'] : ['states']; },

  // Draws one plot (`part`, of plotParts) or all of them.
  drawPlots(lab, st, part = 'all') {
    const want = (p) => part === 'all' || part === p;
    const hist = lab.history();
    const S = this.core.STRIDE;
    const marks = lab.controller_changes();
    // One quantity a panel, each on its own scale and unit: F and u (N) do not flatten x and θ.
    if (want('states')) drawPanels(this.plotStates, hist, S, [
      { col: 1, name: 'x', unit: 'm', color: '#5fa8ff', title: 'cart position x' },
      { col: 2, name: 'θ', unit: 'rad', color: '#ffcf5c', title: 'pole angle θ' },
    ], { marks, label: 'cart position x in metres and pole angle θ in radians over the last 10 s of simulated time' });
    if (this.mode !== 'full') return;
    // The actuator's bounds where the law has them (F's only under the MPC).
    const mpc = this.cfg.controller === 'mpc';
    if (want('u')) drawPanels(this.plotU, hist, S, [
      { col: 5, name: 'F', unit: 'N', color: COLOR_F, title: 'filtered force F', bound: mpc ? this.cfg.fmax : 0 },
      { col: 6, name: 'u', unit: 'N', color: COLOR_U, title: 'command u', bound: this.cfg.umax },
    ], { marks, label: 'filtered force F and command u in newtons over the last 10 s, with the bounds of the control law' });
    if (want('J')) drawPanels(this.plotJ, hist, S, [
      { col: 7, name: 'J', unit: '', color: '#c6a0ff', title: 'LQR cost J of this controller', zero: true },
    ], { marks, label: 'running LQR cost J of the current controller over the last 10 s; it restarts when the controller changes' });
    if (this.info !== this.drawnInfo) { drawEigen(this.plotEig, this.info); this.drawnInfo = this.info; }
    if (!want('forecast')) return;
    const t = st[0] ?? 0;
    // Under a running MPC the forecast is its plan, new at every step.
    const plan = mpc ? lab.plan() : null;
    if (plan?.length) {
      drawPlan(this.plotPred, plan, this.core.PLAN_STRIDE, t, this.core.DT, { umax: this.cfg.umax, colors: { u: COLOR_U } });
      this.predT = -1;
    } else if (this.predT < 0 || t - this.predT >= 0.5 || t < this.predT) {
      this.pred = lab.predict(PRED_STEPS);
      this.predT = t;
      drawPrediction(this.plotPred, this.pred, PRED_STEPS, t, this.core.DT);
    }
  },

  // Scrolled out of view (cck-lab.js's IntersectionObserver): the run pauses and the render loop
  // parks (the next frame stops instead of drawing; a lab that has not drawn yet draws its first
  // picture first); back in view, both resume as they were.
  setVisible(visible) {
    if (visible === !this.offscreen) return;
    this.offscreen = !visible;
    this.root.toggleAttribute('data-offscreen', this.offscreen);
    if (this.offscreen) {
      this.offscreenPlaying = this.playing;
      if (this.playing) this.setPlaying(false);
      this.frame = (t) => { if (this.framesDrawn === 0 && this.backendEl.textContent !== 'none') viewMethods.frame.call(this, t); else this.framePark = true; };
      return;
    }
    delete this.frame;
    this.lastFrame = performance.now();
    if (this.offscreenPlaying) this.setPlaying(true);
    if (this.framePark) { this.framePark = false; requestAnimationFrame((t) => this.frame(t)); }
  },
};
