// The lab's canvas and render loop: one animation frame steps the simulation in real time (the
// core's DT), draws it (the core's Renderer: only when the picture changed), the HUD and the
// plots; the pointer drags the cart, the keys play, step, reset and kick; a lost graphics device
// is replaced. Methods of LabApp (app.js), on the state it holds.
import { create_renderer, last_panic } from '../pkg/cck_lab.js';
import { drawSeries, drawEigen, drawPrediction } from './plots.js';
import { simCanvas } from './controls.js';

// Samples of the model's forecast in the prediction plot (2 s).
const PRED_STEPS = 200;

// Sets an element's text only when it changes (a same-text assignment still repaints).
export function setText(e, text) {
  if (e.textContent !== text) e.textContent = text;
}

export const viewMethods = {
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
  },

  drawPlots(lab, st) {
    const hist = lab.history();
    drawSeries(this.plotStates, hist, this.core.STRIDE, [1, 2, 3, 4, 5], ['x', 'θ', 'ẋ', 'θ̇', 'F'], 'plant states and F');
    if (this.mode !== 'full') return;
    drawSeries(this.plotU, hist, this.core.STRIDE, [6], ['u'], 'command u (N)', { colors: ['#5fd6cc'], zero: true });
    drawSeries(this.plotJ, hist, this.core.STRIDE, [7], ['J'], 'running LQR cost J', { colors: ['#c6a0ff'], zero: true });
    if (this.info !== this.drawnInfo) { drawEigen(this.plotEig, this.info); this.drawnInfo = this.info; }
    const t = st[0] ?? 0;
    if (this.predT < 0 || t - this.predT >= 0.5 || t < this.predT) {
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
