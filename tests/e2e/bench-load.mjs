// How soon a first visit shows a trained controller, for the README: REPS fresh headless
// Chromium profiles (nothing cached: the wasm core is fetched and compiled, its first retrain
// runs on V8's baseline code) each open the lab and wait for its first model. Prints the
// median and range of the time from navigation to the first model, of the worker round trip of
// that first retrain and of the stage times the worker reports. BACKEND=webgpu (the default:
// WebGPU on SwiftShader), webgl2 (the page asked for WebGL2) or fallback (Chromium without the
// WebGPU flags: the page finds no adapter and falls back to WebGL2). Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-load.mjs
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 6);
const BACKEND = process.env.BACKEND ?? 'webgpu';
if (!(Number.isInteger(REPS) && REPS >= 1)) {
  console.error(`REPS must be a positive integer (got ${process.env.REPS})`);
  process.exit(2);
}
if (!['webgpu', 'webgl2', 'fallback'].includes(BACKEND)) {
  console.error(`BACKEND must be webgpu, webgl2 or fallback (got ${BACKEND})`);
  process.exit(2);
}

const rows = [];
for (let r = 0; r < REPS; r++) {
  const dir = mkdtempSync(join(tmpdir(), 'cck-bench-load-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: chromiumArgs(BACKEND), viewport: { width: 1200, height: 800 } });
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    // When the first model is in place, on the page's clock (a mutation observer runs right
    // after the attribute is set; polling from here would wait for a busy main thread).
    await page.addInitScript(() => {
      new MutationObserver((records, obs) => {
        for (const r of records) {
          if (r.attributeName === 'data-model-version' && Number(r.target.getAttribute('data-model-version')) >= 1) {
            globalThis.__firstModelAt = performance.now();
            obs.disconnect();
            return;
          }
        }
      }).observe(document, { subtree: true, attributes: true, attributeFilter: ['data-model-version'] });
    });
    const url = `${BASE}index.html${BACKEND === 'webgl2' ? '?backend=webgl2' : ''}`;
    await page.goto(url, { waitUntil: 'commit' });
    await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: 120000 });
    // The page's clock starts at navigation; the progress line holds the first job's figures.
    rows.push(await page.evaluate(() => {
      const line = document.querySelector('.cck-progress')?.textContent ?? '';
      const num = (re) => Number(line.match(re)?.[1] ?? NaN);
      return {
        model: globalThis.__firstModelAt ?? NaN,
        roundtrip: num(/worker round trip (\d+) ms/),
        data: num(/data (\d+) ms/), centres: num(/centres (\d+) ms/), fit: num(/fit (\d+) ms/), dare: num(/DARE (\d+) ms/),
      };
    }));
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

const med = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
const span = (key) => {
  const xs = rows.map((x) => x[key]).filter(Number.isFinite);
  return xs.length ? `${Math.round(med(xs))} ms (${Math.round(Math.min(...xs))}–${Math.round(Math.max(...xs))})` : 'n/a';
};
console.log(`first visit, ${BACKEND}, ${REPS} fresh profiles: navigation to first model ${span('model')}; its worker round trip ${span('roundtrip')}; data ${span('data')} · centres ${span('centres')} · fit ${span('fit')} · DARE ${span('dare')}`);
