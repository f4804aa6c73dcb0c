// Live plots on 2-D canvases: time series (states and F, u, running cost), the eigenvalues of A
// and A − BK against the unit circle (coloured as the paper's Fig. 7), and the prediction view.

const SERIES_COLORS = ['#5fa8ff', '#ffcf5c', '#7ee0a8', '#ff8fb1', '#ff9a3c'];

function setup(canvas) {
  const dpr = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(canvas.clientWidth * dpr));
  const h = Math.max(1, Math.round(canvas.clientHeight * dpr));
  if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
  const ctx = canvas.getContext('2d');
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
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
  if (a !== 0 && (a >= 1e4 || a < 1e-2)) return v.toExponential(0);
  return String(Number(v.toPrecision(3)));
}

function frame(ctx, w, h, title, lo, hi) {
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = '#0f1522';
  ctx.fillRect(0, 0, w, h);
  ctx.strokeStyle = '#2a3446';
  ctx.lineWidth = 1;
  ctx.strokeRect(0.5, 0.5, w - 1, h - 1);
  ctx.fillStyle = '#9fb0c8';
  ctx.font = '11px system-ui, sans-serif';
  ctx.fillText(title, 8, 14);
  ctx.fillStyle = '#6f7f97';
  ctx.textAlign = 'right';
  ctx.fillText(fmtTick(hi), w - 6, 28);
  ctx.fillText(fmtTick(lo), w - 6, h - 6);
  ctx.textAlign = 'left';
}

// Time series of columns `cols` of the flattened history (`stride` values a sample: the core's
// STRIDE), over the last `span` seconds.
export function drawSeries(canvas, hist, stride, cols, labels, title, opts = {}) {
  const { ctx, w, h } = setup(canvas);
  const n = Math.floor(hist.length / stride);
  let lo = Infinity, hi = -Infinity;
  for (let i = 0; i < n; i++) for (const c of cols) {
    const v = hist[i * stride + c];
    if (Number.isFinite(v)) { if (v < lo) lo = v; if (v > hi) hi = v; }
  }
  if (opts.zero) { lo = Math.min(lo, 0); hi = Math.max(hi, 0); }
  const nonneg = opts.zero && lo >= 0;
  [lo, hi] = niceRange(lo, hi);
  if (nonneg) lo = 0;
  frame(ctx, w, h, title, lo, hi);
  if (n < 2) return;
  const t1 = hist[(n - 1) * stride];
  const t0 = Math.max(hist[0], t1 - (opts.span ?? 10));
  const X = (t) => 6 + (w - 12) * (t - t0) / Math.max(1e-9, t1 - t0);
  const Y = (v) => h - 8 - (h - 26) * (v - lo) / (hi - lo);
  if (lo < 0 && hi > 0) {
    ctx.strokeStyle = '#263043'; ctx.beginPath(); ctx.moveTo(6, Y(0)); ctx.lineTo(w - 6, Y(0)); ctx.stroke();
  }
  cols.forEach((c, k) => {
    ctx.strokeStyle = opts.colors?.[k] ?? SERIES_COLORS[k % SERIES_COLORS.length];
    ctx.lineWidth = 1.4;
    ctx.beginPath();
    let pen = false;
    for (let i = 0; i < n; i++) {
      const t = hist[i * stride], v = hist[i * stride + c];
      if (t < t0 || !Number.isFinite(v)) { pen = false; continue; }
      if (pen) ctx.lineTo(X(t), Y(v)); else { ctx.moveTo(X(t), Y(v)); pen = true; }
    }
    ctx.stroke();
  });
  ctx.font = '11px system-ui, sans-serif';
  if (labels.length > 1) {
    let lx = 8 + ctx.measureText(title).width + 10;
    labels.forEach((l, k) => {
      ctx.fillStyle = opts.colors?.[k] ?? SERIES_COLORS[k % SERIES_COLORS.length];
      ctx.fillText(l, lx, 14);
      lx += ctx.measureText(l).width + 8;
    });
  }
}

// Eigenvalues: A split as Fig. 7 (pre-filter pole, observable block, rest) and A − BK.
export function drawEigen(canvas, info) {
  const { ctx, w, h } = setup(canvas);
  ctx.clearRect(0, 0, w, h);
  ctx.fillStyle = '#0f1522'; ctx.fillRect(0, 0, w, h);
  ctx.strokeStyle = '#2a3446'; ctx.strokeRect(0.5, 0.5, w - 1, h - 1);
  ctx.fillStyle = '#9fb0c8'; ctx.font = '11px system-ui, sans-serif';
  ctx.fillText('eigenvalues', 8, 14);
  if (!info) { ctx.fillText('no model yet', 8, 32); return; }
  const all = [...info.eig_a, ...info.eig_cl, info.prefilter];
  let r = 1.15;
  for (const [re, im] of all) if (Number.isFinite(re) && Number.isFinite(im)) r = Math.max(r, Math.hypot(re, im) * 1.08);
  r = Math.min(r, 3);
  const cx = w / 2, cy = h / 2 + 6, s = (Math.min(w, h - 20) / 2 - 6) / r;
  ctx.strokeStyle = '#263043';
  ctx.beginPath(); ctx.moveTo(cx - r * s, cy); ctx.lineTo(cx + r * s, cy); ctx.moveTo(cx, cy - r * s); ctx.lineTo(cx, cy + r * s); ctx.stroke();
  ctx.strokeStyle = '#7d8ba3'; ctx.setLineDash([3, 3]);
  ctx.beginPath(); ctx.arc(cx, cy, s, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
  const P = ([re, im]) => [cx + re * s, cy - im * s];
  const dot = (z, color, shape) => {
    if (!Number.isFinite(z[0]) || !Number.isFinite(z[1])) return;
    let [x, y] = P(z);
    x = Math.min(w - 3, Math.max(3, x)); y = Math.min(h - 3, Math.max(3, y));
    ctx.fillStyle = color; ctx.strokeStyle = color;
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
  ctx.fillStyle = '#0b111c'; ctx.fillRect(zx, zy, zs, zs);
  ctx.strokeStyle = '#2a3446'; ctx.strokeRect(zx + 0.5, zy + 0.5, zs - 1, zs - 1);
  const ZP = ([re, im]) => [zx + zs / 2 + (re - 0.97) / zr * zs / 2, zy + zs / 2 - im / zr * zs / 2];
  ctx.save(); ctx.beginPath(); ctx.rect(zx, zy, zs, zs); ctx.clip();
  ctx.strokeStyle = '#7d8ba3'; ctx.setLineDash([3, 3]); ctx.beginPath();
  for (let i = 0; i <= 40; i++) { const a = -0.1 + 0.2 * i / 40; const [x, y] = ZP([Math.cos(a), Math.sin(a)]); if (i) ctx.lineTo(x, y); else ctx.moveTo(x, y); }
  ctx.stroke(); ctx.setLineDash([]);
  const zdot = (z, color, shape) => {
    if (!Number.isFinite(z[0]) || !Number.isFinite(z[1])) return;
    const [x, y] = ZP(z); ctx.fillStyle = color; ctx.strokeStyle = color;
    if (shape === 'x') { ctx.lineWidth = 1.4; ctx.beginPath(); ctx.moveTo(x - 3, y - 3); ctx.lineTo(x + 3, y + 3); ctx.moveTo(x + 3, y - 3); ctx.lineTo(x - 3, y + 3); ctx.stroke(); }
    else { ctx.beginPath(); ctx.arc(x, y, 2.6, 0, 2 * Math.PI); ctx.fill(); }
  };
  for (const z of info.rest) zdot(z, '#5fa8ff');
  for (const z of info.rbf) zdot(z, '#7ee0a8');
  zdot(info.prefilter, '#ff9a3c');
  for (const z of info.eig_cl) zdot(z, '#ff6b8a', 'x');
  ctx.restore();
  ctx.fillStyle = '#6f7f97'; ctx.fillText('zoom near 1', zx + 3, zy + zs + 11);
  const legend = [['#ff9a3c', 'pre-filter pole 1−Δt/T'], ['#7ee0a8', 'observable block'], ['#5fa8ff', 'rest of A'], ['#ff6b8a', '× A − BK']];
  legend.forEach(([c, l], i) => { ctx.fillStyle = c; ctx.fillText(l, 8, h - 8 - 13 * (legend.length - 1 - i)); });
}

// Prediction: the model's own closed-loop forecast (dashed) against the true plant (solid),
// `steps` samples `dt` s apart from t0.
export function drawPrediction(canvas, pred, steps, t0, dt) {
  const { ctx, w, h } = setup(canvas);
  const cols = [0, 1];
  const names = ['x', 'θ'];
  let lo = Infinity, hi = -Infinity;
  for (let k = 0; k < 2 * steps; k++) for (const c of cols) {
    const v = pred[k * 5 + c];
    if (Number.isFinite(v) && Math.abs(v) < 1e3) { lo = Math.min(lo, v); hi = Math.max(hi, v); }
  }
  [lo, hi] = niceRange(lo, hi);
  frame(ctx, w, h, `forecast, next ${Number((steps * dt).toFixed(6))} s (from t = ${t0.toFixed(1)})`, lo, hi);
  const X = (k) => 6 + (w - 12) * k / Math.max(1, steps - 1);
  const Y = (v) => h - 8 - (h - 26) * (v - lo) / (hi - lo);
  for (const [block, dash] of [[1, []], [0, [5, 4]]]) {
    cols.forEach((c, j) => {
      ctx.strokeStyle = SERIES_COLORS[j]; ctx.setLineDash(dash); ctx.lineWidth = 1.5;
      ctx.beginPath(); let pen = false;
      for (let k = 0; k < steps; k++) {
        const v = pred[(block * steps + k) * 5 + c];
        if (!Number.isFinite(v) || Math.abs(v) >= 1e3) { pen = false; continue; }
        if (pen) ctx.lineTo(X(k), Y(v)); else { ctx.moveTo(X(k), Y(v)); pen = true; }
      }
      ctx.stroke();
    });
  }
  ctx.setLineDash([]);
  ctx.font = '11px system-ui, sans-serif';
  ctx.fillStyle = SERIES_COLORS[0]; ctx.fillText('x', 8, 28);
  ctx.fillStyle = SERIES_COLORS[1]; ctx.fillText('θ', 20, 28);
  ctx.fillStyle = '#9fb0c8'; ctx.fillText('— plant   - - Koopman model', 34, 28);
}
