// End-to-end test of the browser lab in real headless Chromium (playwright-core driving
// Debian's /usr/bin/chromium). `cargo xtask test` serves web/ and runs this twice:
//   BACKEND=webgpu  (WebGPU on SwiftShader)   and   BACKEND=webgl2 (no WebGPU: the WebGL2 path).
// Env: BASE_URL (http://127.0.0.1:PORT/), CHROMIUM, ARTIFACTS (screenshots), BACKEND.
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync, writeFileSync, mkdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs, decodePng } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const EXPECT = BACKEND === 'webgpu' ? 'WebGPU' : 'WebGL2';
const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
const LONG = 240_000; // SwiftShader and a busy 2-core machine are slow: be generous.
mkdirSync(ART, { recursive: true });

const args = chromiumArgs(BACKEND);

function log(...a) { console.log(`[e2e ${BACKEND}]`, ...a); }


// The picture is not blank: many pixels differ from the corner (sky) colour, in several colours.
function checkNotBlank(png, name) {
  const { w, h, bpp, px } = decodePng(png);
  const bg = [px[0], px[1], px[2]]; let diff = 0; const colours = new Set();
  for (let i = 0; i < w * h; i += 7) {
    const o = i * bpp; const d = Math.abs(px[o] - bg[0]) + Math.abs(px[o + 1] - bg[1]) + Math.abs(px[o + 2] - bg[2]);
    if (d > 40) diff++;
    colours.add((px[o] >> 4) << 8 | (px[o + 1] >> 4) << 4 | (px[o + 2] >> 4));
  }
  const frac = diff / Math.ceil(w * h / 7);
  log(`${name}: ${w}x${h}, ${(100 * frac).toFixed(1)} % non-background, ${colours.size} colours`);
  if (frac < 0.05 || colours.size < 5) throw new Error(`${name} looks blank (${(100 * frac).toFixed(1)} % non-background, ${colours.size} colours)`);
}

const version = (page) => page.getAttribute('[data-testid=model-status]', 'data-model-version').then(Number);
async function waitVersionAbove(page, v, what) {
  await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) > v, v, { timeout: LONG, polling: 200 })
    .catch((e) => { throw new Error(`${what}: data-model-version did not advance past ${v}: ${e.message}`); });
}
const statusText = (page) => page.textContent('[data-testid=model-status]');

async function main() {
  const dir = mkdtempSync(join(tmpdir(), 'cck-e2e-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args, viewport: { width: 1360, height: 900 } });
  const errors = [];
  const watch = (page) => {
    page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
  };
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    watch(page);
    await page.goto(`${BASE}index.html?N=10000`, { waitUntil: 'load' });
    await page.waitForFunction(() => ['WebGPU', 'WebGL2', 'none'].includes(document.querySelector('[data-testid=backend]')?.textContent), null, { timeout: LONG });
    const backend = await page.textContent('[data-testid=backend]');
    log('backend', backend);
    if (backend !== EXPECT) throw new Error(`backend is ${backend}, expected ${EXPECT}`);
    await waitVersionAbove(page, 0, 'first retrain');
    log('status', await statusText(page));
    if (!/LQR ok/.test(await statusText(page))) throw new Error(`first retrain failed: ${await statusText(page)}`);
    await page.waitForTimeout(500); // let a few frames draw (the check itself is by pixels)
    checkNotBlank(await page.locator('[data-testid=sim-canvas]').screenshot(), 'canvas');

    for (const [id, value, expect] of [['slider-tau', '3', /T=3 s/], ['slider-observables', '7', /M=7\b/], ['slider-dilation', '1.5', /ε=1.5\b/]]) {
      const v0 = await version(page);
      await page.locator(`[data-testid=${id}]`).fill(value);
      await waitVersionAbove(page, v0, id);
      await page.waitForFunction((src) => new RegExp(src).test(document.querySelector('[data-testid=model-status]').textContent), expect.source, { timeout: LONG });
      log(id, '→', await statusText(page));
    }
    // The slider's extreme: T's minimum is above Δt = 0.01 s, a value the pipeline accepts.
    {
      const v0 = await version(page);
      await page.locator('[data-testid=slider-tau]').fill('0.01');
      await waitVersionAbove(page, v0, 'T minimum');
      const s = await statusText(page);
      log('T minimum →', s);
      if (/not allowed/.test(s) || !/T=0\.05 s/.test(s)) throw new Error(`T at the minimum: unexpected status ${s}`);
    }
    // Drag the cart with the mouse: the cart follows the pointer.
    const box = await page.locator('[data-testid=sim-canvas]').boundingBox();
    const x0 = await page.evaluate(() => document.querySelector('cck-lab').app.lab.state()[1]);
    await page.mouse.move(box.x + box.width / 2, box.y + box.height * 0.7);
    await page.mouse.down();
    for (let i = 1; i <= 10; i++) await page.mouse.move(box.x + box.width / 2 + 12 * i, box.y + box.height * 0.7);
    await page.waitForFunction((x0) => {
      const lab = document.querySelector('cck-lab').app.lab; return lab.dragging() && Math.abs(lab.state()[1] - x0) > 0.02;
    }, x0, { timeout: LONG });
    await page.mouse.up();
    await page.waitForFunction(() => !document.querySelector('cck-lab').app.lab.dragging(), null, { timeout: LONG });
    log('drag moved the cart');
    // A malformed model file: a clear message, the running controller stays.
    {
      const v0 = await version(page);
      await page.locator('input[type=file]').setInputFiles({ name: 'broken.json', mimeType: 'application/json', buffer: Buffer.from('{"format": "cck-lab-model/1", "a": [[1, 2]]') });
      await waitVersionAbove(page, v0, 'malformed import');
      const s = await statusText(page);
      log('malformed import →', s);
      if (!/import of "broken.json" failed/.test(s) || !/last good controller/.test(s)) throw new Error(`malformed import: unexpected status ${s}`);
    }
    // A preset from the authors' files.
    {
      const v0 = await version(page);
      await page.locator('[data-testid=preset]').selectOption('C');
      await waitVersionAbove(page, v0, 'preset C');
      const s = await statusText(page);
      log('preset C →', s);
      if (!/Model C/.test(s)) throw new Error(`preset C: unexpected status ${s}`);
    }
    await page.screenshot({ path: join(ART, `page-${BACKEND}.png`) });
    // Bad URL parameters: a readable note, defaults used, no error.
    {
      const p3 = await ctx.newPage();
      watch(p3);
      await p3.goto(`${BASE}index.html?T=abc&M=9999&scenario=moon&N=10000`, { waitUntil: 'load' });
      await p3.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      const note = await p3.getAttribute('cck-lab', 'data-warnings');
      log('bad URL →', note);
      if (!/T=abc is not a number/.test(note) || !/scenario=moon is unknown/.test(note)) throw new Error(`bad URL: unexpected note ${note}`);
      // Out of range falls back to the default (a clamp may land on a value that does not train).
      if (!/M=9999 is outside 1…60; using the default 9/.test(note) || !/M=9\b/.test(await statusText(p3))) throw new Error(`bad URL: M did not fall back to the default: ${note} / ${await statusText(p3)}`);
      await p3.close();
    }
    // A model without a stabilizing LQR solution: the page says so and why.
    {
      const p4 = await ctx.newPage();
      watch(p4);
      await p4.goto(`${BASE}index.html?T=10&M=40&eps=0.1&N=2000&seed=1`, { waitUntil: 'load' });
      await p4.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      const s = await statusText(p4);
      log('no LQR solution →', s);
      if (!/no stabilizing solution/.test(s) || !/cannot reach/.test(s)) throw new Error(`LQR failure: unexpected status ${s}`);
      await p4.close();
    }
    // State scaling (beyond the paper) from the URL: the walls-spring controller of docs/results.md.
    {
      const p6 = await ctx.newPage();
      watch(p6);
      await p6.goto(`${BASE}index.html?scenario=walls-spring&T=2&M=9&eps=0.5&N=50000&seed=2&scale=1`, { waitUntil: 'load' });
      await p6.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      const s = await statusText(p6);
      const info = await p6.evaluate(() => JSON.parse(document.querySelector('cck-lab').app.lab.model_info()));
      const box = await p6.isChecked('[data-testid=scale-states]');
      log('scaled states →', s, info.scaled, box);
      if (!/LQR ok/.test(s) || info.scaled !== true || !box) throw new Error(`scale=1: unexpected ${s} / scaled ${info.scaled} / checkbox ${box}`);
      await p6.close();
    }
    // The k-means subsample (beyond the authors, for speed at large N) from the URL: said in
    // the status and shown in its field; one below M is refused with the reason.
    {
      const p7 = await ctx.newPage();
      watch(p7);
      await p7.goto(`${BASE}index.html?scenario=walls-spring&T=2&M=9&eps=1.1&N=20000&seed=1&kmeans=5000`, { waitUntil: 'load' });
      await p7.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      const s = await statusText(p7);
      const field = await p7.inputValue('[data-testid=input-kmeans]');
      log('k-means subsample →', s, field);
      if (!/LQR ok/.test(s) || !/k-means on 5000 of 20000 samples/.test(s) || field !== '5000') throw new Error(`kmeans=5000: unexpected ${s} / field ${field}`);
      await p7.goto(`${BASE}index.html?scenario=walls-spring&T=2&M=9&eps=1.1&N=20000&seed=1&kmeans=3`, { waitUntil: 'load' });
      await p7.waitForFunction(() => /cannot hold/.test(document.querySelector('[data-testid=model-status]')?.textContent ?? ''), null, { timeout: LONG });
      log('k-means subsample below M →', await statusText(p7));
      await p7.close();
    }
    // A model that trains but with a warning (redundant observables): said, with the remedy.
    {
      const p5 = await ctx.newPage();
      watch(p5);
      await p5.goto(`${BASE}index.html?scenario=walls&T=2&M=3&eps=0.1&N=2000&seed=1`, { waitUntil: 'load' });
      await p5.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      const s = await statusText(p5);
      log('warning →', s);
      if (!/LQR ok/.test(s) || !/note: .*singular/.test(s) || !/fewer observables/.test(s)) throw new Error(`warning: unexpected status ${s}`);
      await p5.close();
    }

    if (BACKEND === 'webgpu') {
      // The split checks' worker: a retrain worker of the page's own kind (js/wasm.js), and
      // job(extra), a fresh retrain of a small setting (extra's fields added) that resolves with
      // the reply.
      await page.evaluate(() => {
        window.cckSplitJobs = async () => {
          const { startWorker } = await import('./js/wasm.js');
          const w = startWorker();
          let id = 0;
          const job = (extra) => new Promise((resolve) => {
            const my = ++id;
            w.onmessage = (ev) => { const m = JSON.parse(ev.data); if ((m.type === 'trained' || m.type === 'failed') && m.id === my) resolve(m); };
            w.postMessage(JSON.stringify({ type: 'train', id: my, fresh: true, config: { scenario: 'walls-spring', tau: 2, observables: 9, dilation: 1.1, samples: 12000, seed: 2, method: 'cck' }, ...extra }));
          });
          return { job, w };
        };
      });
      // The retrain worker's fit split with a helper worker (web/js/worker.js): forced on (this
      // machine has too few cores for the page to split by itself), with a helper that answers
      // and one that is lost mid-job (the worker waits a second, then lifts its chunks itself); each
      // gives the one-worker model.
      const split = await page.evaluate(async () => {
        const { job, w } = await window.cckSplitJobs();
        const one = await job({ split: false });
        const two = await job({ split: true });
        const crashed = await job({ split: true, debug: 'helper-lost' });
        const again = await job({ split: true });
        // A large fit (N·(5 + M)² ≥ 4·10⁸) splits by itself on two cores or more: no "split" asked.
        const large = await job({ config: { scenario: 'walls-spring', tau: 2, observables: 60, dilation: 1.1, samples: 100000, seed: 2, method: 'cck', kmeans_sample: 2000 } });
        w.terminate();
        return { types: [one, two, crashed, again].map((m) => m.type), same: [two, crashed, again].every((m) => m.model === one.model), fit: [one, two].map((m) => m.times?.fit_ms),
          large: { type: large.type, split: large.split ?? 'not split', fit: large.times?.fit_ms, cores: navigator.hardwareConcurrency } };
      });
      log('fit split', JSON.stringify(split));
      if (!split.types.every((t) => t === 'trained') || !split.same) throw new Error(`fit split: ${JSON.stringify(split)}`);
      if (split.large.cores >= 2 && split.large.split !== 'helper') throw new Error(`fit split: a large fit on ${split.large.cores} cores was not split: ${JSON.stringify(split.large)}`);

      // The k-means split: the worker and its helper each run the Lloyd passes on half of the
      // chunks and swap their cluster sums once a pass through a SharedArrayBuffer (the page is
      // cross-origin isolated by the server's COOP/COEP headers), then the helper lifts half of
      // the fit. Forced on ("kmeans_split": true), without and with the fit split after it;
      // with a helper that never takes its side (the worker waits 2 s, then clusters alone);
      // and by the worker's own rule (four or more cores). Each gives the one-worker model.
      const km = await page.evaluate(async () => {
        const { job, w } = await window.cckSplitJobs();
        const pause = () => new Promise((r) => setTimeout(r, 500)); // a new helper says hello
        const one = await job({ split: false });
        // A forced split's first job starts the helper (a worker busy in the core cannot start
        // one) and clusters alone.
        const first = await job({ kmeans_split: true });
        await pause();
        // On a loaded 2-core machine a helper can still be too slow for the first swap's 2 s
        // (the worker then clusters alone, as it must): such a job is tried once more, and
        // the log says so. A split that never happens still fails below.
        const retried = [];
        const splitJob = async (name, opts) => {
          const r = await job(opts);
          if (r.kmeans_split !== 'alone' || !/did not answer in time/.test(r.kmeans_split_error ?? '')) return r;
          retried.push(name);
          // The worker dropped that helper and started a new one: give it time to say hello.
          await new Promise((r) => setTimeout(r, 2000));
          return job(opts);
        };
        const runs = { first, kmeans: await splitJob('kmeans', { kmeans_split: true, fit_split: false }), both: await splitJob('both', { kmeans_split: true }), lost: await job({ kmeans_split: true, debug: 'kmeans-helper-silent' }) };
        await pause();
        runs.rule = await job({});
        w.terminate();
        const brief = Object.fromEntries(Object.entries(runs).map(([k, m]) => [k, { type: m.type, kmeans: m.kmeans_split ?? 'one worker', fit: m.split ?? 'one worker', same: m.model === one.model, why: m.kmeans_split_error }]));
        return { isolated: self.crossOriginIsolated, cores: navigator.hardwareConcurrency, one: one.type, runs: brief, retried };
      });
      log('k-means split', JSON.stringify(km));
      if (km.retried.length) log('k-means split', `tried again after a helper too slow for the first swap: ${km.retried.join(', ')}`);
      // (On four or more cores the helper starts with the worker, and the first job splits too.)
      const want = { first: km.cores >= 4 ? ['helper', 'helper'] : ['one worker', 'one worker'], kmeans: ['helper', 'one worker'], both: ['helper', 'helper'], lost: ['alone', 'alone'], rule: km.cores >= 4 ? ['helper', 'helper'] : km.cores >= 3 ? ['one worker', 'helper'] : ['one worker', 'one worker'] };
      if (!km.isolated) throw new Error('k-means split: the page is not cross-origin isolated (COOP/COEP headers)');
      for (const [k, [kmeans, fit]] of Object.entries(want)) {
        const r = km.runs[k];
        if (r.type !== 'trained' || !r.same || r.kmeans !== kmeans || r.fit !== fit) throw new Error(`k-means split, ${k}: want k-means ${kmeans}, fit ${fit}, the one-worker model; got ${JSON.stringify(r)}`);
      }

      // The embedding example: two independent labs.
      const p2 = await ctx.newPage();
      watch(p2);
      await p2.goto(`${BASE}embed.html`, { waitUntil: 'load' });
      await p2.waitForFunction(() => {
        const s = [...document.querySelectorAll('[data-testid=model-status]')];
        return s.length === 2 && s.every((e) => Number(e.getAttribute('data-model-version')) >= 1);
      }, null, { timeout: LONG });
      const st = await p2.$$eval('[data-testid=model-status]', (s) => s.map((e) => e.textContent));
      log('embed', st);
      if (!st.every((s) => /loaded/.test(s))) throw new Error(`embed presets did not load: ${st}`);
      await p2.waitForTimeout(500);
      await p2.screenshot({ path: join(ART, 'embed.png') });
      await p2.close();
    }
    if (errors.length) throw new Error(`console errors:\n${errors.join('\n')}`);
    log('ok');
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e) => { console.error(`[e2e ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
