// The lab's DOM: the stage (canvas, HUD, banners, help), the controls and the plot canvases.
// `buildLab(app)` makes them and puts them on `app` (app.canvas, app.status, app.inputs, …);
// their events call the app's methods. Text goes in as text only (dom.js).
import { LIMITS, SCENARIOS, METHODS, CONTROLLERS, fmt } from './config.js';
import { SearchPanel } from './search.js';
import { el } from './dom.js';

// The simulation's canvas (a fresh one replaces it after a lost WebGL2 context).
export function simCanvas() {
  return el('canvas', { class: 'cck-canvas', 'data-testid': 'sim-canvas', tabindex: '0', 'aria-label': 'cart-pole simulation; drag the cart' });
}

export function buildLab(app) {
  const full = app.mode === 'full';
  app.root.classList.add('cck-root', full ? 'cck-full' : 'cck-compact');
  app.canvas = simCanvas();
  app.hud = el('div', { class: 'cck-hud' });
  app.hudT = el('span'); app.hudRtf = el('span');
  app.backendEl = el('span', { class: 'cck-backend', 'data-testid': 'backend', text: '…' });
  app.staleBadge = el('span', { class: 'cck-stale-badge', hidden: true });
  app.hud.append(app.hudT, app.hudRtf, app.backendEl, app.staleBadge);
  app.banner = el('div', { class: 'cck-banner', hidden: true });
  // A diverged run pauses; this says when and why and offers the reset.
  app.divText = el('span', { 'data-testid': 'diverged-text' });
  app.divBanner = el('div', { class: 'cck-banner cck-diverged', 'data-testid': 'diverged', role: 'alert', hidden: true },
    app.divText, ' ',
    el('button', { type: 'button', 'data-testid': 'diverged-reset', onclick: () => app.reset(), text: 'reset' }));
  app.help = el('div', { class: 'cck-help', hidden: true },
    el('h3', { text: 'Keyboard' }),
    el('dl', {},
      el('dt', { text: 'space' }), el('dd', { text: 'play / pause' }),
      el('dt', { text: 's or .' }), el('dd', { text: 'single step (10 ms)' }),
      el('dt', { text: 'r' }), el('dd', { text: 'reset to the seeded initial state' }),
      el('dt', { text: '← →' }), el('dd', { text: 'kick the cart' }),
      el('dt', { text: '↑ ↓' }), el('dd', { text: 'kick the pole' }),
      el('dt', { text: 'h or ?' }), el('dd', { text: 'this help' })),
    el('p', { text: 'Drag the cart with the mouse or a finger to perturb it.' }),
    el('button', { type: 'button', onclick: () => app.toggleHelp(false), text: 'close' }));
  app.errText = el('span', { 'data-testid': 'internal-error-text' });
  app.errBanner = el('div', { class: 'cck-banner cck-diverged', 'data-testid': 'internal-error', role: 'alert', hidden: true },
    app.errText, ' ',
    el('button', { type: 'button', onclick: () => location.reload(), text: 'reload' }));
  app.stage = el('div', { class: 'cck-stage' }, app.canvas, app.hud, app.banner, app.divBanner, app.errBanner, app.help);

  app.status = el('div', { class: 'cck-status', 'data-testid': 'model-status', 'data-model-version': '0', role: 'status', text: 'starting…' });
  app.progress = el('div', { class: 'cck-progress' });
  // The running controller on the true plant (app.renderHealth), next to the DARE's verdict.
  app.healthEl = el('div', { class: 'cck-health', 'data-testid': 'closed-loop-health', 'data-trials': '0', 'data-held': '0', hidden: true });

  const sliders = el('div', { class: 'cck-sliders' });
  app.inputs = {};
  const slider = (key, label, testid) => {
    const lim = LIMITS[key];
    const input = el('input', { type: 'range', min: lim.min, max: lim.max, step: lim.step, value: app.cfg[key], 'data-testid': testid, 'aria-label': label });
    const out = el('output', { text: fmt(app.cfg[key]) });
    input.addEventListener('input', () => { out.textContent = fmt(Number(input.value)); app.onSetting(key, Number(input.value)); });
    app.inputs[key] = { input, out };
    sliders.append(el('label', { class: 'cck-slider' }, el('span', { text: label }), input, out));
  };
  // Bounds (N): the slider's right end, past the largest bound, is "none".
  const boundSlider = (key, label, testid, title) => {
    const lim = LIMITS[key];
    const none = lim.max + lim.step;
    const shown = (v) => (v > 0 ? `${fmt(v)} N` : 'none');
    const input = el('input', { type: 'range', min: lim.step, max: none, step: lim.step, value: app.cfg[key] > 0 ? app.cfg[key] : none, 'data-testid': testid, 'aria-label': label, title });
    const out = el('output', { text: shown(app.cfg[key]) });
    input.addEventListener('input', () => {
      const v = Number(input.value) >= none ? 0 : Number(input.value);
      out.textContent = shown(v);
      app.onControl(key, v);
    });
    app.inputs[key] = { input, out, none };
    return el('label', { class: 'cck-slider', title }, el('span', { text: label }), input, out);
  };
  slider('tau', 'pre-filter T (s)', 'slider-tau');
  slider('observables', 'observables M', 'slider-observables');
  slider('dilation', 'RBF dilation ε', 'slider-dilation');

  const btn = (text, title, fn, cls = '') => el('button', { type: 'button', title, class: cls, onclick: fn, text });
  app.playBtn = btn(app.playing ? 'pause' : 'play', 'play / pause (space)', () => app.setPlaying(!app.playing), 'cck-primary');
  const transport = el('div', { class: 'cck-row' },
    app.playBtn,
    btn('step', 'single step (s)', () => app.singleStep()),
    btn('reset', 'reset to the seeded initial state (r)', () => app.reset()),
    btn('kick', 'kick the cart', () => app.kick(0.6, 0)),
    btn('?', 'keyboard shortcuts (h)', () => app.toggleHelp()));

  const controls = el('div', { class: 'cck-controls' });
  if (full) {
    app.scenarioSel = el('select', { 'aria-label': 'scenario', 'data-testid': 'scenario' });
    for (const [id, label] of SCENARIOS) app.scenarioSel.append(el('option', { value: id, text: label }));
    app.scenarioSel.value = app.cfg.scenario;
    app.scenarioSel.addEventListener('change', () => app.onScenario(app.scenarioSel.value));
    app.presetSel = el('select', { 'aria-label': 'preset', 'data-testid': 'preset' });
    app.presetSel.append(el('option', { value: '', text: 'trained here (sliders)' }));
    for (const [id, p] of Object.entries(app.core.PRESETS)) app.presetSel.append(el('option', { value: id, text: p.label }));
    app.presetSel.value = app.cfg.preset;
    app.presetSel.addEventListener('change', () => app.onPreset(app.presetSel.value));
    app.methodSel = el('select', { 'aria-label': 'fit method', 'data-testid': 'method' });
    for (const [id, label] of METHODS) app.methodSel.append(el('option', { value: id, text: label }));
    app.methodSel.value = app.cfg.method;
    app.methodSel.addEventListener('change', () => app.onSetting('method', app.methodSel.value));
    app.scaleIn = el('input', { type: 'checkbox', 'data-testid': 'scale-states', 'aria-label': 'scale the states' });
    app.scaleIn.checked = !!app.cfg.scale;
    app.scaleIn.addEventListener('change', () => app.onSetting('scale', app.scaleIn.checked));
    const numIn = (key, label) => {
      const lim = LIMITS[key];
      const input = el('input', { type: 'number', min: lim.min, max: lim.max, step: lim.step, value: app.cfg[key], 'aria-label': label, 'data-testid': `input-${key}` });
      input.addEventListener('change', () => {
        const v = Number(input.value);
        if (!Number.isFinite(v) || v < lim.min || v > lim.max || !Number.isInteger(v)) {
          app.note(`${label} must be a whole number in ${lim.min}…${lim.max}`);
          input.value = app.cfg[key];
          return;
        }
        app.onSetting(key, v);
      });
      app.inputs[key] = { input };
      return el('label', { class: 'cck-field' }, el('span', { text: label }), input);
    };
    // Faster centres at large N (a subsample of the data); 0 = all, as the authors.
    // The control law (docs/method.md §16): the paper's LQR (clipped at u_max) or the MPC.
    app.controllerSel = el('select', { 'aria-label': 'control law', 'data-testid': 'controller' });
    for (const [id, label] of CONTROLLERS) app.controllerSel.append(el('option', { value: id, text: label }));
    app.controllerSel.value = app.cfg.controller;
    app.controllerSel.addEventListener('change', () => app.onControl('controller', app.controllerSel.value));
    const hl = LIMITS.horizon;
    const horizonIn = el('input', { type: 'range', min: hl.min, max: hl.max, step: hl.step, value: app.cfg.horizon, 'data-testid': 'slider-horizon', 'aria-label': 'MPC horizon H (samples)' });
    const horizonOut = el('output', { text: String(app.cfg.horizon) });
    horizonIn.addEventListener('input', () => {
      const v = Number(horizonIn.value);
      horizonOut.textContent = String(v);
      app.onControl('horizon', v);
    });
    app.inputs.horizon = { input: horizonIn, out: horizonOut };
    app.limits = el('fieldset', { class: 'cck-limits', 'data-testid': 'actuator-limits' },
      el('legend', { text: 'actuator limits (beyond the paper)' }),
      el('label', { class: 'cck-field', title: 'LQR: u = −Kψ as in the paper, clipped to ±u_max when a bound is set; MPC: plans H steps on the Koopman model and honours |u| ≤ u_max and |F| ≤ F_max over them (docs/method.md §16)' },
        el('span', { text: 'control law' }), app.controllerSel),
      boundSlider('umax', 'bound u_max', 'slider-umax', 'the command bound |u| ≤ u_max in newtons (the MPC honours it, the LQR is clipped to it); the right end is no bound'),
      boundSlider('fmax', 'bound F_max', 'slider-fmax', 'the bound |F| ≤ F_max in newtons on the filtered force, over the MPC\'s horizon (MPC only: the LQR cannot bound F); the right end is no bound'),
      el('label', { class: 'cck-slider', title: 'the MPC\'s horizon H in samples of 10 ms: longer plans see further and cost more a step' },
        el('span', { text: 'horizon H' }), horizonIn, horizonOut));
    app.controlStatus = el('div', { class: 'cck-control-status', 'data-testid': 'controller-status', role: 'status' });
    const kmeansIn = numIn('kmeans', 'k-means on the first … samples (0 = all)');
    kmeansIn.title = 'cluster the centres on only the first samples: much faster at large N, but not the authors\' pipeline (they cluster all); 0 = all samples';
    app.speedIn = el('input', { type: 'range', min: LIMITS.speed.min, max: LIMITS.speed.max, step: LIMITS.speed.step, value: app.cfg.speed, 'aria-label': 'simulation speed' });
    app.speedOut = el('output', { text: `${fmt(app.cfg.speed)}×` });
    app.speedIn.addEventListener('input', () => { app.cfg.speed = Number(app.speedIn.value); app.speedOut.textContent = `${fmt(app.cfg.speed)}×`; app.syncUrl(); });
    app.fileIn = el('input', { type: 'file', accept: '.json,application/json', class: 'cck-hidden', 'aria-label': 'import a model file' });
    app.fileIn.addEventListener('change', () => { const f = app.fileIn.files?.[0]; if (f) app.importFile(f); app.fileIn.value = ''; });
    controls.append(
      el('label', { class: 'cck-field' }, el('span', { text: 'scenario' }), app.scenarioSel),
      el('label', { class: 'cck-field' }, el('span', { text: 'controller' }), app.presetSel),
      sliders,
      el('div', { class: 'cck-row' }, numIn('samples', 'samples N'), numIn('seed', 'seed')),
      kmeansIn,
      el('label', { class: 'cck-field' }, el('span', { text: 'fit method' }), app.methodSel),
      el('label', { class: 'cck-check', title: 'divide each state by its spread in the data before clustering and lifting, so that ε weighs x, θ, ẋ, θ̇ and F alike (not in the paper; docs/results.md)' },
        app.scaleIn, el('span', { text: 'scale the states (beyond the paper)' })),
      app.limits,
      el('label', { class: 'cck-slider' }, el('span', { text: 'speed' }), app.speedIn, app.speedOut),
      transport,
      el('div', { class: 'cck-row' },
        btn('export model', 'download the current model as JSON', () => app.exportModel()),
        btn('import model…', 'load a model file (this project\'s or the authors\' JSON); you can also drop it on the page', () => app.fileIn.click()),
        btn('copy link', 'copy a link to this configuration', () => app.copyLink()),
        app.fileIn),
      app.status, app.healthEl, app.controlStatus, app.progress);
  } else {
    app.controlStatus = el('div', { class: 'cck-control-status', 'data-testid': 'controller-status', role: 'status' });
    controls.append(sliders, transport, app.status, app.healthEl, app.controlStatus, app.progress);
  }

  const plots = el('div', { class: 'cck-plots' });
  const pc = (cls = '') => el('canvas', { class: `cck-plot ${cls}` });
  app.plotStates = pc(); app.plotU = pc(); app.plotJ = pc(); app.plotEig = pc('cck-square'); app.plotPred = pc();
  if (full) plots.append(app.plotStates, app.plotU, app.plotJ, app.plotPred, app.plotEig);
  else plots.append(app.plotStates);

  app.root.replaceChildren(el('div', { class: 'cck-main' }, app.stage, controls), plots);
  if (full) app.search = new SearchPanel(app, app.root); // the (M, ε) search, below the plots
}
