// Retraining while a slider moves, as the user sees it, for the README: a 3 s drag of the T
// slider (every stage reruns) and of the ε slider (the fit and the DARE only), input events every
// 16 ms as a pointer makes them. Prints per drag the models the page put in place during the
// drag and the latency from the last input event to the model of the final value being in
// place (medians of REPS drags). PAUSED=1 pauses the run first (the page then draws nothing;
// it still retrains in one worker, as FIT_SPLIT_AB=1 shows is as fast). Then one change after a quiet spell, started at
// once and, beside it, after the debounce. STOP_AB=1 compares the drags' ends with and without
// the stale job stopped in place. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-slider.mjs
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 3);
const BACKEND = process.env.BACKEND ?? 'webgpu';
const { page, close } = await openLab(chromium, BASE, { backend: BACKEND });
try {
  console.log(`backend ${BACKEND} (BACKEND=webgpu|webgl2)`);
  if (process.env.PAUSED === '1') await page.getByRole('button', { name: 'pause' }).click();
  // STOP_AB=1: each drag twice in turn, with the stale job stopped in place at the end of the
  // drag (the page's default where it is cross-origin isolated) and without (it is waited for,
  // or terminated after WAIT_FOR_JOB_MS, as where the page is not cross-origin isolated).
  const STOP_AB = process.env.STOP_AB === '1';
  for (const [key, from, to, finalValue] of process.env.SPLIT_AB === '1' || process.env.FIT_SPLIT_AB === '1' ? [] : [['tau', 1.5, 2.5, 2], ['dilation', 0.9, 1.6, 1.1]]) {
    const byMode = new Map();
    for (let r = 0; r < REPS; r++) for (const stop of STOP_AB ? [true, false] : [true]) {
      if (!byMode.has(stop)) byMode.set(stop, []);
      const rows = byMode.get(stop);
      rows.push(await page.evaluate(async ({ key, from, to, finalValue, stop }) => {
        const a = document.querySelector('cck-lab').app;
        a.stopInPlace = stop;
        const input = a.inputs[key].input;
        const settled = () => !a.busy && !a.debounce && !a.afterJob;
        while (!settled()) await new Promise((res) => setTimeout(res, 20));
        const models = () => a.jobs.done;
        const m0 = models();
        // The page's frames meanwhile: the canvas frames it drew, and the intervals between
        // animation frames (the main thread's pace while the worker retrains beside it).
        const f0 = a.framesDrawn;
        const gaps = [];
        let rafOn = true;
        let last = performance.now();
        const tick = (t) => { gaps.push(t - last); last = t; if (rafOn) requestAnimationFrame(tick); };
        requestAnimationFrame(tick);
        const steps = 188; // 3 s at 16 ms
        for (let i = 0; i <= steps; i++) {
          const s = i / steps;
          const v = i === steps ? finalValue : from + (to - from) * (0.5 - 0.5 * Math.cos(2 * Math.PI * s));
          input.value = String(Math.round(v * 100) / 100);
          input.dispatchEvent(new Event('input', { bubbles: true }));
          await new Promise((res) => setTimeout(res, 16));
        }
        const tLast = performance.now();
        const during = models() - m0;
        rafOn = false;
        const drawn = a.framesDrawn - f0;
        gaps.sort((x, y) => x - y);
        const frames = { drawn, p50: gaps[gaps.length >> 1], p95: gaps[Math.floor(0.95 * (gaps.length - 1))], max: gaps[gaps.length - 1] };
        const want = key === 'tau' ? 'tau' : 'epsilon';
        while (!(settled() && JSON.parse(a.lab.model_info())[want] === finalValue)) await new Promise((res) => setTimeout(res, 2));
        const out = { during, frames, latency: performance.now() - tLast, started: a.jobs.started, cancelled: a.jobs.cancelled, inPlace: a.jobs.stoppedInPlace };
        a.stopInPlace = true;
        return out;
      }, { key, from, to, finalValue, stop }));
    }
    const med = (v) => [...v].sort((x, y) => x - y)[(v.length - 1) >> 1];
    for (const [stop, rows] of byMode) {
      const lat = rows.map((r) => r.latency).sort((x, y) => x - y);
      console.log(`${key} slider, 3 s drag${STOP_AB ? (stop ? ', stale job stopped in place' : ', stale job waited for') : ''}: ${med(rows.map((r) => r.during))} models put in place during the drag, ` +
        `${med(lat).toFixed(0)} ms (${lat[0].toFixed(0)}–${lat[lat.length - 1].toFixed(0)}) from the last input to the final value's model (medians of ${rows.length}; ` +
        `jobs cancelled so far: ${rows[rows.length - 1].cancelled}, ${rows[rows.length - 1].inPlace} of them in place); ` +
        `canvas frames drawn during the drag ${med(rows.map((r) => r.frames.drawn))}, animation-frame gaps median ${med(rows.map((r) => r.frames.p50)).toFixed(0)}, p95 ${med(rows.map((r) => r.frames.p95)).toFixed(0)}, max ${Math.max(...rows.map((r) => r.frames.max)).toFixed(0)} ms`);
    }
  }
  // One change after a quiet spell (a click on the track, an arrow key): the time until its
  // model is in place. `leading: false` makes the change wait the debounce, as the page did
  // before, by marking the spell as not quiet; `extra` is added to the page's train request.
  const oneChange = (key, v, { leading = true, extra = null } = {}) => page.evaluate(async ({ key, v, leading, extra }) => {
    const a = document.querySelector('cck-lab').app;
    const settled = () => !a.busy && !a.debounce && !a.afterJob;
    while (!settled()) await new Promise((res) => setTimeout(res, 20));
    await new Promise((res) => setTimeout(res, 200));
    if (!leading) a.lastRequest = performance.now() + 1000;
    a.requestExtra = extra;
    const want = key === 'tau' ? 'tau' : 'epsilon';
    const t0 = performance.now();
    const input = a.inputs[key].input;
    input.value = String(v);
    input.dispatchEvent(new Event('input', { bubbles: true }));
    while (!(settled() && JSON.parse(a.lab.model_info())[want] === v)) await new Promise((res) => setTimeout(res, 2));
    a.requestExtra = null;
    return performance.now() - t0;
  }, { key, v, leading, extra });
  const summary = (v) => {
    const s = [...v].sort((x, y) => x - y);
    return `${s[(s.length - 1) >> 1].toFixed(0)} ms to its model (median of ${s.length}; ${s[0].toFixed(0)}–${s[s.length - 1].toFixed(0)})`;
  };
  // SPLIT_AB=1: one T or ε change with the k-means (and then the fit) split with the worker's
  // helper, forced (kmeans_split: true), against one worker (kmeans_split: false), alternating,
  // in place of the single changes below.
  if (process.env.SPLIT_AB === '1' || process.env.FIT_SPLIT_AB === '1') {
    // FIT_SPLIT_AB=1: the fit alone split with the helper (split: true, kmeans_split: false).
    const fitOnly = process.env.FIT_SPLIT_AB === '1';
    for (const key of ['tau', 'dilation']) {
      const rows = { split: [], one: [] };
      // Every run a real change (a value equal to the current one retrains nothing new), and
      // each way in both directions: split up, one down, one up, split down.
      for (let r = 0; r < 4 * REPS; r++) {
        const way = ['split', 'one', 'one', 'split'][r % 4];
        const v = key === 'tau' ? [2.5, 2, 2.5, 2][r % 4] : [1.2, 1.1, 1.2, 1.1][r % 4];
        const extra = fitOnly ? { split: way === 'split', kmeans_split: false } : { kmeans_split: way === 'split' };
        rows[way].push(await oneChange(key, v, { extra }));
      }
      for (const [way, v] of Object.entries(rows)) {
        const what = fitOnly ? 'the fit split with the helper (forced)' : 'k-means and fit split with the helper (forced)';
        console.log(`${key}, one change, ${way === 'split' ? what : 'one worker'}: ${summary(v)}`);
      }
    }
  } else {
    // Started at once and, beside it, after the debounce.
    for (const [key, values] of [['tau', [2.5, 2]], ['dilation', [1.2, 1.1]]]) {
      for (const leading of [true, false]) {
        const rows = [];
        for (let r = 0; r < 2 * REPS; r++) rows.push(await oneChange(key, values[r % 2], { leading }));
        console.log(`${key}, one change ${leading ? 'started at once (leading)' : 'after the 60 ms debounce'}: ${summary(rows)}`);
      }
    }
  }
} finally {
  await close();
}
