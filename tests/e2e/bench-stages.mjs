// Per-stage retrain times in the page's worker (web/js/worker.js, the wasm core the page uses), for
// the README's native-vs-wasm table and docs/web-benchmarks.md. Not part of `cargo xtask test`.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-stages.mjs
// It opens index.html (same origin, so a module Worker of js/worker.js may start), starts its own
// worker beside the page's and sends it the worker protocol's {"type":"train",…} requests:
// the paper's settings (walls-spring, T = 2, M = 9, ε = 1.1, N = 50 000) REPS times, ε alone moved
// seven times (the worker keeps data and centres), T alone moved seven times (the worker keeps
// the data and recomputes their filter row), then N = 500 000
// with M = 50 (where the DARE finds no stabilizing gain: the worker's progress stamps give the
// stages before it). It prints, per setting, the median (of an even count, the lower middle one) of the stage times the worker measures with
// performance.now around pipeline::train (data, k-means++, fit, DARE, total), the round trip seen
// by the page (post → reply), and the worker's wasm memory after the job (its peak: wasm memory
// never shrinks), plus the page's JS heap (performance.memory, Chromium).
// PAUSED=1 pauses the page's run first (the worker without the page's drawing beside it: on a
// machine without a GPU the page draws in software, on the same cores); QUICK=1 leaves out the
// N = 500 000 row and the first-job rows.
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 5);
// Repetitions of each N = 500 000 row (LARGE_REPS=…; each takes one to three seconds).
const LARGE_REPS = Number(process.env.LARGE_REPS ?? 3);
const args = ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--no-first-run', '--disable-quic', '--disable-dev-shm-usage', '--hide-scrollbars', '--use-angle=swiftshader'];
const paper = { scenario: 'walls-spring', tau: 2, observables: 9, dilation: 1.1, samples: 50000, seed: 1, method: 'cck' };
// `fresh`: every stage recomputed (the whole retrain); without it the worker keeps the data and
// centres of its last job, so the ε rows (moving the ε slider) cost the fit and the DARE only.
const QUICK = process.env.QUICK === '1';
const PAUSED = process.env.PAUSED === '1';
const settings = [
  { name: 'paper (N = 50 000, M = 9), whole retrain', config: paper, reps: REPS, fresh: true },
  { name: 'paper, ε slider (data and centres kept)', configs: [1.0, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7].map((dilation) => ({ ...paper, dilation })), fresh: false },
  { name: 'paper, T slider (data kept, their filter row recomputed; centres made again)', configs: [1.5, 2.5, 3.0, 1.8, 2.2, 2.7, 2.0].map((tau) => ({ ...paper, tau })), fresh: false },
  ...(QUICK ? [] : [
    // split: false, the one-worker rows: on two cores the page itself now splits fits this large.
    { name: 'N = 500 000, M = 50, whole retrain, one worker', config: { ...paper, samples: 500000, observables: 50 }, reps: LARGE_REPS, fresh: true, split: false },
    { name: 'N = 500 000, M = 50, whole retrain, fit split with a helper worker (forced)', config: { ...paper, samples: 500000, observables: 50 }, reps: LARGE_REPS, fresh: true, split: true },
    { name: 'N = 500 000, M = 50, k-means on 10 000 samples, whole retrain, one worker', config: { ...paper, samples: 500000, observables: 50, kmeans_sample: 10000 }, reps: LARGE_REPS, fresh: true, split: false },
    { name: 'N = 500 000, M = 50, k-means on 10 000 samples, fit split with a helper worker (forced)', config: { ...paper, samples: 500000, observables: 50, kmeans_sample: 10000 }, reps: LARGE_REPS, fresh: true, split: true },
  ]),
  // The fit split with the worker's helper (web/js/worker.js), which the page does by itself on
  // three or more cores only: forced here, beside the page's own drawing on a 2-core machine.
  { name: 'paper, whole retrain, fit split with a helper worker (forced)', config: paper, reps: REPS, fresh: true, split: true },
  { name: 'paper, ε slider, fit split with a helper worker (forced)', configs: [1.0, 1.2, 1.3, 1.4, 1.5, 1.6, 1.7].map((dilation) => ({ ...paper, dilation })), fresh: false, split: true },
];

const dir = mkdtempSync(join(tmpdir(), 'cck-bench-stages-'));
const ctx = await chromium.launchPersistentContext(dir, { executablePath: '/usr/bin/chromium', headless: true, args, viewport: { width: 1200, height: 800 } });
try {
  const page = ctx.pages()[0] ?? await ctx.newPage();
  await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
  // Let the page's own first retrain finish so that the two workers do not share the CPU.
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: 300000 });
  if (PAUSED) await page.getByRole('button', { name: 'pause' }).click();
  const results = await page.evaluate(async ({ settings, paper, QUICK, REPS }) => {
    let worker = new Worker('js/worker.js', { type: 'module' });
    let id = 0;
    const job = (config, fresh, split) => new Promise((resolve) => {
      const my = ++id;
      const t0 = performance.now();
      let reply = null;
      const stamps = {};
      worker.onmessage = (ev) => {
        const m = JSON.parse(ev.data);
        if (m.type === 'progress' && m.id === my) stamps[m.stage] = m.t;
        if ((m.type === 'trained' || m.type === 'failed') && m.id === my) {
          // A failed job has no times: the stage starts (worker clock) still give data, k-means, fit.
          const st = m.times ?? { data_ms: stamps.centres - stamps.data, centres_ms: stamps.fit - stamps.centres, fit_ms: stamps.lqr - stamps.fit };
          reply = { ...m, model: undefined, times: st, roundtrip_ms: performance.now() - t0 };
        }
        if (m.type === 'memory' && reply) resolve({ ...reply, wasm_bytes: m.bytes });
      };
      worker.postMessage(JSON.stringify({ type: 'train', id: my, config, fresh, split }));
    });
    // Warm-up, not measured: V8 runs a wasm function first from its baseline compiler and
    // tiers it up after the first calls, and the helper worker starts on its first split job.
    for (let r = 0; r < 2; r++) { await job(paper, true, false); await job(paper, true, true); }
    const out = [];
    // Alternating jobs without and with the split, for a comparison in the same minutes (this
    // machine's speed drifts by 1.5× within minutes).
    {
      const alt = [[], []];
      for (let r = 0; r < 2 * REPS; r++) for (const k of [0, 1]) alt[k].push(await job(paper, true, k === 1));
      out.push({ name: 'paper, whole retrain, alternating: one worker', runs: alt[0] });
      out.push({ name: 'paper, whole retrain, alternating: fit split with a helper worker (forced)', runs: alt[1] });
    }
    for (const s of settings) {
      const runs = [];
      const configs = s.configs ?? Array.from({ length: s.reps }, () => s.config);
      if (!s.fresh) await job(configs[0], true, s.split); // the job whose data and centres the row keeps
      for (const c of configs) runs.push(await job(c, s.fresh, s.split));
      out.push({ name: s.name, runs });
    }
    worker.terminate();
    // The first job of a new worker (as after a cancelled stale job): compiling the core itself,
    // or given the page's compiled core (js/wasm.js startWorker, what the page does).
    const { startWorker } = await import('./js/wasm.js');
    for (const [name, make] of QUICK ? [] : [['first job of a new worker that compiles the core itself', () => new Worker('js/worker.js', { type: 'module' })],
      ['first job of a new worker given the page\'s compiled core', () => startWorker()]]) {
      const runs = [];
      for (let r = 0; r < 3; r++) {
        worker = make();
        runs.push(await job(paper, true));
        worker.terminate();
      }
      out.push({ name, runs });
    }
    const heap = performance.memory ? performance.memory.usedJSHeapSize : null;
    return { out, heap };
  }, { settings, paper, QUICK, REPS });
  const range = (v) => `${Math.min(...v).toFixed(1)}–${Math.max(...v).toFixed(1)}`;
  const med = (v) => { const s = v.filter((x) => typeof x === 'number').sort((a, b) => a - b); return s.length ? s[(s.length - 1) >> 1] : NaN; };
  for (const { name, runs } of results.out) {
    const t = (k) => med(runs.map((r) => r.times?.[k])).toFixed(1);
    const kinds = [...new Set(runs.map((r) => r.type + (r.type === 'failed' ? ` at ${r.stage}: ${r.message}` : '')))].join('; ');
    console.log(`${name}: data ${t('data_ms')} · k-means++ ${t('centres_ms')} · fit ${t('fit_ms')} · DARE ${t('lqr_ms')} · total ${t('total_ms')} ms`
      + ` · round trip ${med(runs.map((r) => r.roundtrip_ms)).toFixed(1)} ms (${range(runs.map((r) => r.roundtrip_ms))}) · worker wasm memory ${(Math.max(...runs.map((r) => r.wasm_bytes)) / 2 ** 20).toFixed(1)} MiB`
      + ` (median of ${runs.length}; ${kinds})`);
  }
  if (results.heap !== null) console.log(`page JS heap: ${(results.heap / 2 ** 20).toFixed(1)} MiB`);
} finally {
  await ctx.close();
  rmSync(dir, { recursive: true, force: true });
}
