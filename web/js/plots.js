// Live plots on 2-D canvases: time series (states and F, u, running cost), the eigenvalues of A
// and A − BK against the unit circle (coloured as the paper's Fig. 7), and the prediction view.
// Each canvas is drawn in its lab's theme (the lab's data-scene-theme: light or dark).

const SERIES_COLORS = ['#5fa8ff', '#ffcf5c', '#7ee0a8', '#ff8fb1', '#ff9a3c'];

function setup(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  // A canvas in main memory (willReadFrequently): where the browser draws its GPU in software
  // (no GPU, as headless Chromium's SwiftShader) a GPU-backed 2-D canvas costs the GPU process
  // a raster pass each redraw, which delays the scene's frames; the plots are small line drawings
  // that the CPU draws as fast (docs/performance.md, "Frames").
  const ctx = canvas.getContext('2d', { willReadFrequently: true });
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  usePalette(canvas);
  return { ctx, w: canvas.clientWidth, h: canvas.clientHeight };
}

function niceRange(lo, hi) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return [-1, 1];
  if (hi - lo < 1e-9) { const c = (lo + hi) / 2; const d = Math.max(1e-3, Math.abs(c) * 0.1); return [c - d, c + d]; }
  const pad = (hi - lo) * 0.08;
  return [lo - pad, hi + pad];
}

function fmtTick(v) {
  const a = Math.abs(v);
  if (a !== 0 && (a >= 1e4 || a < 1e-3)) return v.toExponential(0).replace('-', '−');
  return String(Number(v.toPrecision(3))).replace('-', '−');
}

// Round tick values (1, 2, 5 × 10^k) covering [lo, hi], about `n` of them.
export function niceTicks(lo, hi, n = 4) {
  if (!(hi > lo) || !Number.isFinite(lo) || !Number.isFinite(hi)) return [];
  const raw = (hi - lo) / Math.max(1, n);
  const p = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw) ?? 10 * p;
  const out = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi + step * 1e-9 && out.length < 20; v += step) out.push(Math.abs(v) < step * 1e-9 ? 0 : v);
  return out;
}

const FONT = '11px system-ui, sans-serif';
// The plots' colours in each theme. Callers name a series by its dark-theme colour (as
// SERIES_COLORS); `ink` gives it in the theme drawn now, darker on the light theme's white.
export const PLOT_THEMES = {
  dark: {
    bg: '#0f1522', frame: '#2a3446', grid: '#1f2838', zero: '#34405a', axis: '#6f7f97', text: '#9fb0c8', mark: '#c6a0ff',
    eigAxis: '#263043', circle: '#7d8ba3', zoomBg: '#0b111c', zoomStrip: 'rgba(11, 17, 28, 0.9)', zoomText: '#8c9ab0',
    legendBg: 'rgba(15, 21, 34, 0.85)', bound: '#ff6b6b', ink: {},
    // The search's heatmaps (search.js).
    label: '#8d9bb2', cellIdle: '#161e2c', cellRunning: '#1d2a40', cellMark: '#56637a', failBg: '#3a1a1d', failHatch: '#6b2a30',
    failText: '#ff8f8f', selected: '#ffffff', focused: '#ffcf5c',
  },
  light: {
    bg: '#ffffff', frame: '#c9d3e1', grid: '#e7ecf3', zero: '#b4bfcf', axis: '#566479', text: '#334155', mark: '#7c3aed',
    eigAxis: '#d3dae5', circle: '#6a7789', zoomBg: '#f3f6fa', zoomStrip: 'rgba(243, 246, 250, 0.92)', zoomText: '#566479',
    legendBg: 'rgba(255, 255, 255, 0.88)', bound: '#c81e1e',
    label: '#566479', cellIdle: '#eef2f7', cellRunning: '#dbe6f5', cellMark: '#7b879a', failBg: '#fbe4e4', failHatch: '#efb3b3',
    failText: '#b3261e', selected: '#111827', focused: '#b45309',
    ink: { '#5fa8ff': '#1f6fd1', '#ffcf5c': '#a16207', '#7ee0a8': '#15803d', '#ff8fb1': '#be185d', '#ff9a3c': '#c2410c',
           '#ff6b8a': '#be123c', '#c6a0ff': '#7c3aed', '#fa8c33': '#db5c05', '#59d9cc': '#05756e' },
  },
};
let PAL = PLOT_THEMES.dark;
let AXIS = PAL.axis, GRID = PAL.grid, TEXT = PAL.text, MARK = PAL.mark;
// The palette of the canvas's lab (its data-scene-theme; theme.js).
export function paletteFor(canvas) {
  return PLOT_THEMES[canvas.closest?.('[data-scene-theme]')?.getAttribute('data-scene-theme')] ?? PLOT_THEMES.dark;
}

// Picks the palette of the canvas's lab (setup calls it before each plot is drawn).
function usePalette(canvas) {
  PAL = paletteFor(canvas);
  ({ axis: AXIS, grid: GRID, text: TEXT, mark: MARK } = PAL);
}
const ink = (c) => PAL.ink[c] ?? c;

function background(ctx, w, h) {
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = PAL.bg;
  ctx.fillRect(0, 0, w, h);
  ctx.strokeStyle = PAL.frame;
  ctx.lineWidth = 1;
  ctx.strokeRect(0.5, 0.5, w - 1, h - 1);
}

// A panel's value axis: its frame, horizontal grid lines with tick labels at the left, and the
// map from a value to its y (the panel spans y0…y1, its curves inner0…y1). `zeroLine` draws 0
// a shade brighter. Returns that map.
function valueAxis(ctx, { left, right, y0, y1, ph, inner0, lo, hi, zeroLine = false }) {
  const Y = (v) => y1 - 2 - (y1 - 2 - inner0) * (v - lo) / (hi - lo);
  ctx.strokeStyle = PAL.frame; ctx.strokeRect(left + 0.5, y0 + 0.5, right - left, ph);
  ctx.textAlign = 'right';
  for (const v of niceTicks(lo, hi, Math.max(3, Math.floor((y1 - inner0) / 22)))) {
    const y = Y(v);
    if (y < inner0 - 2 || y > y1) continue;
    ctx.strokeStyle = zeroLine && v === 0 ? PAL.zero : GRID;
    ctx.beginPath(); ctx.moveTo(left, y); ctx.lineTo(right, y); ctx.stroke();
    ctx.fillStyle = AXIS; ctx.fillText(fmtTick(v), left - 4, y + 4);
  }
  return Y;
}

// A panel set's time axis: grid lines at round times t0…t1 over the panels (top…bottom), their
// labels under them (none within `room` px of the right end, where the title stands), and the
// title. Returns the map from a time to its x.
function timeAxis(ctx, { left, right, top, bottom, t0, t1, title, room }) {
  const span = Math.max(1e-9, t1 - t0);
  const X = (t) => left + (right - left) * (t - t0) / span;
  ctx.fillStyle = AXIS; ctx.textAlign = 'center';
  for (const t of niceTicks(t0, t1, Math.max(3, Math.floor((right - left) / 45)))) {
    const x = X(t);
    ctx.strokeStyle = GRID; ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, bottom); ctx.stroke();
    if (x < right - room) ctx.fillText(fmtTick(t), x, bottom + 12);
  }
  ctx.textAlign = 'right'; ctx.fillText(title, right, bottom + 12);
  return X;
}

// Says what a plot canvas shows, for screen readers and the tests: its aria-label and its
// series with their units (data-series="x θ", data-units="m rad").
function describe(canvas, label, series, axes = 'y t') {
  setAttr(canvas, 'aria-label', label);
  setAttr(canvas, 'role', 'img');
  setAttr(canvas, 'data-series', series.map((p) => p.name).join(' '));
  setAttr(canvas, 'data-units', series.map((p) => p.unit || '1').join(' '));
  setAttr(canvas, 'data-axes', axes);
}

// Sets an attribute only when it changes (an unchanged page then does no style work).
function setAttr(e, name, value) {
  if (e.getAttribute(name) !== value) e.setAttribute(name, value);
}

// Stacked panels over a shared time axis, one quantity each on its own scale: `panels` lists
// {col, name, unit, color, title, zero} (col: a column of the flattened history, `stride`
// values a sample: the core's STRIDE). Tick labels on both axes, the unit in each title,
// dashed lines at `opts.marks` (times at which the controller changed), the last 10 s.
export function drawPanels(canvas, hist, stride, panels, opts = {}) {
  describe(canvas, opts.label ?? panels.map((p) => p.title).join(', '), panels);
  const { ctx, w, h } = setup(canvas);
  background(ctx, w, h);
  ctx.font = FONT;
  const n = Math.floor(hist.length / stride);
  const left = 46, right = w - 8, bottom = h - 20, top = 4, gap = 6;
  const ph = (bottom - top - gap * (panels.length - 1)) / panels.length;
  const t1 = n ? hist[(n - 1) * stride] : 0;
  const t0 = n ? Math.max(hist[0], t1 - (opts.span ?? 10)) : 0;
  const X = timeAxis(ctx, { left, right, top, bottom, t0, t1, title: 't (s)', room: 34 });
  panels.forEach((p, k) => {
    const y0 = top + k * (ph + gap), y1 = y0 + ph;
    let lo = Infinity, hi = -Infinity;
    for (let i = 0; i < n; i++) {
      const t = hist[i * stride], v = hist[i * stride + p.col];
      if (t >= t0 && Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
    }
    if (p.zero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
    // A bound ±b is on the scale unless the curve stays far inside it (then it is named).
    const offScale = p.bound > 0 && Number.isFinite(lo) && 4 * Math.max(Math.abs(lo), Math.abs(hi)) < p.bound;
    if (p.bound > 0 && !offScale) { lo = Math.min(lo, -p.bound); hi = Math.max(hi, p.bound); }
    const nonneg = p.zero && lo >= 0;
    [lo, hi] = niceRange(lo, hi);
    if (nonneg) lo = 0;
    const inner0 = y0 + 16; // room for the title
    const Y = valueAxis(ctx, { left, right, y0, y1, ph, inner0, lo, hi, zeroLine: true });
    ctx.textAlign = 'left';
    ctx.fillStyle = ink(p.color);
    ctx.fillText(p.unit ? `${p.title} (${p.unit})` : p.title, left + 6, y0 + 12);
    if (n < 2) return;
    ctx.save(); ctx.beginPath(); ctx.rect(left, inner0 - 2, right - left, y1 - inner0 + 2); ctx.clip();
    ctx.strokeStyle = ink(p.color); ctx.lineWidth = 1.4;
    ctx.beginPath();
    let pen = false;
    for (let i = 0; i < n; i++) {
      const t = hist[i * stride], v = hist[i * stride + p.col];
      if (t < t0 || !Number.isFinite(v)) { pen = false; continue; }
      if (pen) ctx.lineTo(X(t), Y(v)); else { ctx.moveTo(X(t), Y(v)); pen = true; }
    }
    ctx.stroke();
    if (p.bound > 0 && !offScale) boundLines(ctx, left, right, Y, p.bound);
    ctx.restore();
    if (offScale) { ctx.fillStyle = AXIS; ctx.textAlign = 'right'; ctx.fillText(`bound ±${fmtTick(p.bound)} ${p.unit} off the scale`, right - 4, y0 + 12); }
  });
  setAttr(canvas, 'data-bounds', panels.filter((p) => p.bound > 0).map((p) => `${p.name}:${p.bound}`).join(' '));
  // Where the controller changed: a dashed line through every panel, labelled once.
  const marks = (opts.marks ?? []).filter((t) => t >= t0 && t <= t1);
  setAttr(canvas, 'data-marks', marks.map((t) => t.toFixed(2)).join(' '));
  ctx.setLineDash([4, 3]); ctx.strokeStyle = MARK; ctx.lineWidth = 1;
  for (const t of marks) { const x = X(t); ctx.beginPath(); ctx.moveTo(x, top); ctx.lineTo(x, bottom); ctx.stroke(); }
  ctx.setLineDash([]);
  if (marks.length) {
    const x = X(marks[marks.length - 1]);
    ctx.fillStyle = MARK; ctx.textAlign = x > right - 100 ? 'right' : 'left';
    ctx.fillText('new controller', x + (x > right - 100 ? -3 : 3), bottom - 4);
    ctx.textAlign = 'left';
  }
}

// A bound ±b as two dashed lines across a panel.
function boundLines(ctx, left, right, Y, b) {
  ctx.save();
  ctx.setLineDash([6, 4]); ctx.strokeStyle = PAL.bound; ctx.lineWidth = 1;
  for (const v of [b, -b]) { ctx.beginPath(); ctx.moveTo(left, Y(v)); ctx.lineTo(right, Y(v)); ctx.stroke(); }
  ctx.restore();
}

// Eigenvalues: A split as Fig. 7 (pre-filter pole, observable block, rest) and A − BK.
export function drawEigen(canvas, info) {
  describe(canvas, 'eigenvalues of A and of A − BK in the complex plane against the unit circle, with a zoom near 1',
    [{ name: 'Re', unit: '1' }, { name: 'Im', unit: '1' }], 'Re Im');
  const { ctx, w, h } = setup(canvas);
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = PAL.bg; ctx.fillRect(0, 0, w, h);
  ctx.strokeStyle = PAL.frame; ctx.strokeRect(0.5, 0.5, w - 1, h - 1);
  ctx.fillStyle = TEXT; ctx.font = '11px system-ui, sans-serif';
  ctx.fillText('eigenvalues', 8, 14);
  if (!info) { ctx.fillText('no model yet', 8, 32); return; }
  const all = [...info.eig_a, ...info.eig_cl, info.prefilter];
  let r = 1.15;
  for (const [re, im] of all) if (Number.isFinite(re) && Number.isFinite(im)) r = Math.max(r, Math.hypot(re, im) * 1.08);
  r = Math.min(r, 3);
  const cx = w / 2, cy = h / 2 + 6, s = (Math.min(w, h - 20) / 2 - 6) / r;
  ctx.strokeStyle = PAL.eigAxis;
  ctx.beginPath(); ctx.moveTo(cx - r * s, cy); ctx.lineTo(cx + r * s, cy); ctx.moveTo(cx, cy - r * s); ctx.lineTo(cx, cy + r * s); ctx.stroke();
  ctx.strokeStyle = PAL.circle; ctx.setLineDash([3, 3]);
  ctx.beginPath(); ctx.arc(cx, cy, s, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
  const P = ([re, im]) => [cx + re * s, cy - im * s];
  const dot = (z, color, shape) => {
    if (!Number.isFinite(z[0]) || !Number.isFinite(z[1])) return;
    let [x, y] = P(z);
    x = Math.min(w - 3, Math.max(3, x)); y = Math.min(h - 3, Math.max(3, y));
    color = ink(color); ctx.fillStyle = color; ctx.strokeStyle = color;
    if (shape === 'x') {
      ctx.lineWidth = 1.6; ctx.beginPath(); ctx.moveTo(x - 4, y - 4); ctx.lineTo(x + 4, y + 4); ctx.moveTo(x + 4, y - 4); ctx.lineTo(x - 4, y + 4); ctx.stroke();
    } else { ctx.beginPath(); ctx.arc(x, y, 3.2, 0, 2 * Math.PI); ctx.fill(); }
  };
  for (const z of info.rest) dot(z, '#5fa8ff');
  for (const z of info.rbf) dot(z, '#7ee0a8');
  dot(info.prefilter, '#ff9a3c');
  for (const z of info.eig_cl) dot(z, '#ff6b8a', 'x');
  // Zoom on the neighbourhood of 1, where the slow modes (and the pre-filter pole) sit.
  const zr = 0.06, zs = Math.min(w * 0.4, h * 0.4);
  const zx = w - zs - 6, zy = 20;
  ctx.fillStyle = PAL.zoomBg; ctx.fillRect(zx, zy, zs, zs);
  ctx.strokeStyle = PAL.frame; ctx.strokeRect(zx + 0.5, zy + 0.5, zs - 1, zs - 1);
  const ZP = ([re, im]) => [zx + zs / 2 + (re - 0.97) / zr * zs / 2, zy + zs / 2 - im / zr * zs / 2];
  ctx.save(); ctx.beginPath(); ctx.rect(zx, zy, zs, zs); ctx.clip();
  ctx.strokeStyle = PAL.circle; ctx.setLineDash([3, 3]); ctx.beginPath();
  for (let i = 0; i <= 40; i++) { const a = -0.1 + 0.2 * i / 40; const [x, y] = ZP([Math.cos(a), Math.sin(a)]); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); }
  ctx.stroke(); ctx.setLineDash([]);
  const zdot = (z, color, shape) => {
    if (!Number.isFinite(z[0]) || !Number.isFinite(z[1])) return;
    const [x, y] = ZP(z); color = ink(color); ctx.fillStyle = color; ctx.strokeStyle = color;
    if (shape === 'x') { ctx.lineWidth = 1.4; ctx.beginPath(); ctx.moveTo(x - 3, y - 3); ctx.lineTo(x + 3, y + 3); ctx.moveTo(x + 3, y - 3); ctx.lineTo(x - 3, y + 3); ctx.stroke(); }
    else { ctx.beginPath(); ctx.arc(x, y, 2.6, 0, 2 * Math.PI); ctx.fill(); }
  };
  for (const z of info.rest) zdot(z, '#5fa8ff');
  for (const z of info.rbf) zdot(z, '#7ee0a8');
  zdot(info.prefilter, '#ff9a3c');
  for (const z of info.eig_cl) zdot(z, '#ff6b8a', 'x');
  ctx.restore();
  // The zoom's title inside its box, on its own strip (never over the dots or the legend).
  ctx.fillStyle = PAL.zoomStrip; ctx.fillRect(zx + 1, zy + 1, zs - 2, 13);
  ctx.fillStyle = PAL.zoomText; ctx.fillText('zoom near 1', zx + 4, zy + 11);
  // Axis names past the ends of the axes, clear of the dots near 1.
  ctx.fillStyle = AXIS; ctx.textAlign = 'left';
  ctx.fillText('Re', Math.min(w - 16, cx + r * s + 2), cy + 12); ctx.fillText('Im', cx + 4, Math.max(26, cy - r * s + 10));
  const legend = [['#ff9a3c', 'pre-filter pole 1−Δt/T'], ['#7ee0a8', 'observable block'], ['#5fa8ff', 'rest of A'], ['#ff6b8a', '× A − BK']];
  const lw = Math.max(...legend.map(([, l]) => ctx.measureText(l).width)) + 8;
  const ly = h - 8 - 13 * legend.length;
  ctx.fillStyle = PAL.legendBg; ctx.fillRect(4, ly, lw, 13 * legend.length + 4);
  legend.forEach(([c, l], i) => { ctx.fillStyle = ink(c); ctx.fillText(l, 8, ly + 11 + 13 * i); });
}

// Prediction: the model's own closed-loop forecast (dashed) against the true plant (solid),
// `steps` samples `dt` s apart from t0: x (m) and θ (rad) each in its own panel, the time axis
// in seconds ahead of t0, the legend on its own line above the panels.
export function drawPrediction(canvas, pred, steps, t0, dt) {
  const series = [{ col: 0, name: 'x', unit: 'm', color: SERIES_COLORS[0] }, { col: 1, name: 'θ', unit: 'rad', color: SERIES_COLORS[1] }];
  describe(canvas, `forecast of x in metres and θ in radians for the next ${Number((steps * dt).toFixed(6))} s: the Koopman model (dashed) against the true plant (solid)`, series);
  const { ctx, w, h } = setup(canvas);
  background(ctx, w, h);
  ctx.font = FONT;
  const left = 46, right = w - 8, bottom = h - 20, gap = 6;
  ctx.fillStyle = TEXT; ctx.textAlign = 'left';
  ctx.fillText(`forecast from t = ${t0.toFixed(1)} s`, 8, 13);
  ctx.fillText('— plant   - - Koopman model', 8, 27);
  const top = 34;
  const ph = (bottom - top - gap) / 2;
  const T = timeAxis(ctx, { left, right, top, bottom, t0: 0, t1: (steps - 1) * dt, title: 't − now (s)', room: 70 });
  const X = (k) => T(k * dt);
  series.forEach((p, j) => {
    const y0 = top + j * (ph + gap), y1 = y0 + ph;
    let lo = Infinity, hi = -Infinity;
    for (let k = 0; k < 2 * steps; k++) {
      const v = pred[k * 5 + p.col];
      if (Number.isFinite(v) && Math.abs(v) < 1e3) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
    }
    [lo, hi] = niceRange(lo, hi);
    const inner0 = y0 + 15;
    const Y = valueAxis(ctx, { left, right, y0, y1, ph, inner0, lo, hi });
    ctx.textAlign = 'left'; ctx.fillStyle = ink(p.color);
    ctx.fillText(`${p.name} (${p.unit})`, left + 6, y0 + 12);
    ctx.save(); ctx.beginPath(); ctx.rect(left, inner0 - 2, right - left, y1 - inner0 + 2); ctx.clip();
    for (const [block, dash] of [[1, []], [0, [5, 4]]]) {
      ctx.strokeStyle = ink(p.color); ctx.setLineDash(dash); ctx.lineWidth = 1.5;
      ctx.beginPath(); let pen = false;
      for (let k = 0; k < steps; k++) {
        const v = pred[(block * steps + k) * 5 + p.col];
        if (!Number.isFinite(v) || Math.abs(v) >= 1e3) { pen = false; continue; }
        if (pen) ctx.lineTo(X(k), Y(v)); else { ctx.moveTo(X(k), Y(v)); pen = true; }
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
    ctx.restore();
  });
}

// The MPC's plan (docs/method.md §16): over its horizon of `steps` samples from t0, the model's
// prediction along the plan (dashed) against the true plant driven by the same commands
// (solid), x and θ each in its panel, and the planned u with its bound (dashed red; F's bound
// is drawn on the F plot).
// `plan`: `stride` values a step (u, model x, θ, F, plant x, θ, F; the core's PLAN_STRIDE).
export function drawPlan(canvas, plan, stride, t0, dt, { umax = 0, colors = {} } = {}) {
  const steps = Math.floor(plan.length / stride);
  const panels = [
    { model: 1, plant: 4, name: 'x', unit: 'm', color: SERIES_COLORS[0] },
    { model: 2, plant: 5, name: 'θ', unit: 'rad', color: SERIES_COLORS[1] },
    { model: 0, name: 'u', unit: 'N', color: colors.u ?? SERIES_COLORS[2], bound: umax },
  ];
  describe(canvas, `the MPC's plan over its horizon of ${Number((steps * dt).toFixed(6))} s: x in metres and θ in radians as the Koopman model predicts them (dashed) and as the true plant follows the plan (solid), and the planned command u in newtons with its bound`, panels);
  setAttr(canvas, 'data-plan-steps', String(steps));
  setAttr(canvas, 'data-bounds', panels.filter((p) => p.bound > 0).map((p) => `${p.name}:${p.bound}`).join(' '));
  const { ctx, w, h } = setup(canvas);
  background(ctx, w, h);
  ctx.font = FONT;
  const left = 46, right = w - 8, bottom = h - 20, gap = 4;
  ctx.fillStyle = TEXT; ctx.textAlign = 'left';
  ctx.fillText(`MPC plan from t = ${t0.toFixed(2)} s`, 8, 13);
  ctx.fillText('— plant   - - Koopman model', 8, 27);
  if (steps < 1) { ctx.fillText('no plan yet', 8, 44); return; }
  const top = 34;
  const ph = (bottom - top - gap * (panels.length - 1)) / panels.length;
  const T = timeAxis(ctx, { left, right, top, bottom, t0: 0, t1: steps * dt, title: 't − now (s)', room: 70 });
  const X = (k) => T((k + 1) * dt);
  const value = (k, col) => plan[k * stride + col];
  panels.forEach((p, j) => {
    const y0 = top + j * (ph + gap), y1 = y0 + ph;
    let lo = Infinity, hi = -Infinity;
    for (let k = 0; k < steps; k++) {
      for (const col of [p.model, p.plant]) {
        if (col === undefined) continue;
        const v = value(k, col);
        if (Number.isFinite(v) && Math.abs(v) < 1e3) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
      }
    }
    if (p.bound > 0) { lo = Math.min(lo, -p.bound); hi = Math.max(hi, p.bound); }
    [lo, hi] = niceRange(lo, hi);
    const inner0 = y0 + 14;
    const Y = valueAxis(ctx, { left, right, y0, y1, ph, inner0, lo, hi });
    ctx.textAlign = 'left'; ctx.fillStyle = ink(p.color);
    ctx.fillText(p.plant === undefined ? `planned ${p.name} (${p.unit})` : `${p.name} (${p.unit})`, left + 6, y0 + 11);
    ctx.save(); ctx.beginPath(); ctx.rect(left, inner0 - 2, right - left, y1 - inner0 + 2); ctx.clip();
    const lines = p.plant === undefined ? [[p.model, []]] : [[p.plant, []], [p.model, [5, 4]]];
    for (const [col, dash] of lines) {
      ctx.strokeStyle = ink(p.color); ctx.setLineDash(dash); ctx.lineWidth = 1.5;
      ctx.beginPath(); let pen = false;
      for (let k = 0; k < steps; k++) {
        const v = value(k, col);
        if (!Number.isFinite(v) || Math.abs(v) >= 1e3) { pen = false; continue; }
        if (pen) ctx.lineTo(X(k), Y(v)); else { ctx.moveTo(X(k), Y(v)); pen = true; }
      }
      ctx.stroke();
    }
    ctx.setLineDash([]);
    if (p.bound > 0) boundLines(ctx, left, right, Y, p.bound);
    ctx.restore();
  });
}
