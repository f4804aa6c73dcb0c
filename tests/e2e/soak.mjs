// Soak test of the browser lab (`cargo xtask test --long`; headless Chromium via playwright-core):
// an hour of simulated time at speed and a thousand retrains in a loop, with the wasm memory (page
// and worker), the JS heap and the frame time sampled at the start and the end. Fails on growth
// beyond the tolerances below; prints the figures.
// Env: BASE_URL (http://127.0.0.1:PORT/), CHROMIUM, BACKEND (webgpu|webgl2), SOAK_HOURS (1),
// SOAK_RETRAINS (1000).
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const HOURS = Number(process.env.SOAK_HOURS ?? 1);
const RETRAINS = Number(process.env.SOAK_RETRAINS ?? 1000);
const DT = 0.01;
const TURBO = 3000; // steps a frame while soaking: 30 s of simulated time each frame
const LONG = 240_000;
// Tolerances. wasm memory grows in 64 KiB pages and never shrinks, so after the warm-up (the
// first N = 50 000 retrain sets the worker's high-water mark, the first frames the page's) any
// page of growth is a leak; a few pages of slack allow for allocator fragmentation.
const MEM_SLACK = 1 << 20; // bytes, page and worker each
const HEAP_SLACK = 8 << 20; // bytes of JS heap after a forced GC
const FRAME_FACTOR = 1.5, FRAME_SLACK_MS = 2; // end median ≤ 1.5 × start + 2 ms

const args = chromiumArgs(BACKEND);

const t0 = Date.now();
const wall = () => (Date.now() - t0) / 1000;
function log(...a) { console.log(`[soak ${BACKEND} ${wall().toFixed(0)} s]`, ...a); }
const mib = (b) => `${(b / 1048576).toFixed(2)} MiB`;

async function app(page, fn, arg) {
  const h = await page.evaluateHandle(() => document.querySelector('cck-lab').app);
  try { return await h.evaluate(fn, arg); } finally { await h.dispose(); }
}

async function main() {
  const dir = mkdtempSync(join(tmpdir(), 'cck-soak-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args, viewport: { width: 1360, height: 900 } });
  const errors = [];
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    const cdp = await ctx.newCDPSession(page);
    const heap = async () => { await cdp.send('HeapProfiler.collectGarbage'); return (await cdp.send('Runtime.getHeapUsage')).usedSize; };

    // The paper's settings (walls-spring, T = 2, M = 9, ε = 1.1, N = 50 000, seed 1): a controller
    // that holds the pole, so the simulated hour is an hour of control, not of resets.
    await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
    await page.waitForFunction(() => /LQR ok/.test(document.querySelector('[data-testid=model-status]')?.textContent ?? ''), null, { timeout: LONG });
    log('status', await page.textContent('[data-testid=model-status]'));
    const backend = await page.textContent('[data-testid=backend]');

    // Frame time at real-time speed over a few seconds: the interval between frames and the
    // main-thread work a frame (simulation, drawing, plots).
    const frames = async (what) => {
      await app(page, (a) => { a.debugTurbo(0); a.frameTimes.length = 0; a.workTimes.length = 0; });
      await page.waitForTimeout(4000);
      const s = await app(page, (a) => a.stats());
      log(`${what}: ${s.frames} frames, interval median ${s.median.toFixed(1)} ms (p95 ${s.p95.toFixed(1)}), work median ${s.workMedian.toFixed(2)} ms (p95 ${s.workP95.toFixed(2)})`);
      return s;
    };
    const mem = async (what) => {
      const r = await app(page, (a) => a.reliability());
      const m = { page: r.wasmMemBytes, worker: r.workerMemBytes, heap: await heap() };
      log(`${what}: wasm memory page ${mib(m.page)}, worker ${mib(m.worker)}; JS heap ${mib(m.heap)}`);
      return m;
    };
    await page.waitForTimeout(2000); // warm-up
    const f0 = await frames('frames at the start');
    const m0 = await mem('memory at the start');

    // An hour of simulated time, TURBO steps a frame.
    const steps = Math.round(HOURS * 3600 / DT);
    const sim0 = await app(page, (a, n) => { a.debugTurbo(n); return a.simSteps; }, TURBO);
    const ts = Date.now();
    let resets = 0;
    for (;;) {
      await page.waitForTimeout(1000);
      const r = await app(page, (a) => { const r = a.reliability(); if (r.diverged) a.reset(); return r; });
      if (r.diverged) resets++;
      if (r.simSteps - sim0 >= steps) break;
      if (Date.now() - ts > 20 * 60_000) throw new Error(`the simulated hour did not finish in 20 min (${((r.simSteps - sim0) * DT / 3600).toFixed(2)} h)`);
    }
    const simH = ((await app(page, (a) => { a.debugTurbo(0); return a.simSteps; })) - sim0) * DT / 3600;
    log(`simulated ${simH.toFixed(3)} h in ${((Date.now() - ts) / 1000).toFixed(1)} s wall (${TURBO} steps a frame), ${resets} divergence resets`);
    const m1 = await mem('memory after the simulated hour');

    // A thousand retrains in a loop (N = 2000, a new seed each), the simulation running at speed
    // meanwhile; each new controller takes over the running simulation.
    const tr = Date.now();
    const loop = await app(page, async (a, n) => {
      a.debugTurbo(200);
      const samples = [];
      let ok = 0, failed = 0, resets = 0;
      const j0 = { ...a.jobs };
      for (let i = 0; i < n; i++) {
        const v = a.version;
        a.cfg.samples = 2000;
        a.cfg.seed = 1000 + i;
        a.retrain();
        const t = performance.now();
        while (a.version === v) {
          await new Promise((r) => setTimeout(r, 2));
          if (performance.now() - t > 60_000) throw new Error(`retrain ${i} gave no answer in 60 s`);
        }
        if (/LQR ok/.test(a.status.textContent)) ok++; else failed++;
        if (a.divergedShown) { a.reset(); resets++; }
        if ((i + 1) % 100 === 0) samples.push({ i: i + 1, page: a.wasm.memory.buffer.byteLength, worker: a.workerMemBytes });
      }
      a.debugTurbo(0);
      const jobs = Object.fromEntries(Object.keys(j0).map((k) => [k, a.jobs[k] - j0[k]]));
      return { ok, failed, resets, samples, jobs };
    }, RETRAINS);
    const retrainS = (Date.now() - tr) / 1000;
    log(`${RETRAINS} retrains in ${retrainS.toFixed(1)} s: ${loop.ok} LQR ok, ${loop.failed} failed (named), ${loop.resets} divergence resets; jobs ${JSON.stringify(loop.jobs)}`);
    log('memory every 100 retrains:', loop.samples.map((s) => `#${s.i} page ${mib(s.page)} worker ${mib(s.worker)}`).join(' · '));

    // The start's controller again, so the end's frames do the same work as the start's.
    const back = await app(page, async (a) => {
      const v = a.version;
      a.cfg.samples = 50000; a.cfg.seed = 1; a.retrain();
      while (a.version === v || a.busy) await new Promise((r) => setTimeout(r, 20));
      a.reset();
      return a.status.textContent;
    });
    log('the start\'s controller again:', back);
    const f1 = await frames('frames at the end');
    const m2 = await mem('memory at the end');

    const fails = [];
    const grow = (what, a, b, slack) => { log(`growth of ${what}: ${mib(b - a)} (tolerance ${mib(slack)})`); if (b - a > slack) fails.push(`${what} grew by ${mib(b - a)} (tolerance ${mib(slack)})`); };
    grow('page wasm memory', m0.page, m2.page, MEM_SLACK);
    // The worker's baseline is after its first hundred loop retrains (the loop's settings warm it).
    const w0 = loop.samples[0]?.worker ?? m1.worker;
    grow('worker wasm memory', w0, m2.worker, MEM_SLACK);
    grow('JS heap', m0.heap, m2.heap, HEAP_SLACK);
    for (const [what, a, b] of [['frame interval median', f0.median, f1.median], ['frame work median', f0.workMedian, f1.workMedian]]) {
      const lim = FRAME_FACTOR * a + FRAME_SLACK_MS;
      log(`${what}: ${a.toFixed(2)} → ${b.toFixed(2)} ms (limit ${lim.toFixed(2)} ms)`);
      if (b > lim) fails.push(`${what} went from ${a.toFixed(2)} to ${b.toFixed(2)} ms (limit ${lim.toFixed(2)} ms)`);
    }
    if (simH < HOURS) fails.push(`only ${simH.toFixed(3)} h simulated`);
    if (loop.ok + loop.failed !== RETRAINS) fails.push(`${loop.ok + loop.failed} of ${RETRAINS} retrains answered`);
    if (errors.length) fails.push(`console errors:\n${errors.join('\n')}`);
    log(`summary (${backend}): ${simH.toFixed(2)} h simulated (wasm page ${mib(m1.page)} after it), ${RETRAINS} retrains; wasm page ${mib(m0.page)} → ${mib(m2.page)}, worker ${mib(w0)} → ${mib(m2.worker)}; ` +
      `JS heap ${mib(m0.heap)} → ${mib(m2.heap)}; frame work median ${f0.workMedian.toFixed(2)} → ${f1.workMedian.toFixed(2)} ms, interval ${f0.median.toFixed(1)} → ${f1.median.toFixed(1)} ms; wall ${wall().toFixed(0)} s`);
    if (fails.length) throw new Error(fails.join('\n'));
    log('ok');
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e) => { console.error(`[soak ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
