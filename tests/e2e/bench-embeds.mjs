// How soon a page of three embedded labs shows all three first models: REPS fresh headless
// Chromium profiles (nothing cached) each open a host page with three <cck-lab compact>
// elements side by side (the lift chapter's three: the walls-and-spring plant, T = 2 s, M = 9,
// ε = 0.3, 1.1 and 6, at the paper's N = 50 000) and wait until every element's model-status has
// data-model-version ≥ 1. Prints the median and range of the time from navigation to the last
// of the three first models (and to the first of them), and how often the page fetched the wasm
// module (once: the labs share it). LABS=1 or 2: the same page with fewer labs. BACKEND=webgpu (the default: WebGPU on SwiftShader) or
// webgl2. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-embeds.mjs
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 6);
const BACKEND = process.env.BACKEND ?? 'webgpu';
const LABS = Number(process.env.LABS ?? 3); // LABS=1: the same page with the first lab only, for comparison
if (![1, 2, 3].includes(LABS)) {
  console.error(`LABS must be 1, 2 or 3 (got ${process.env.LABS})`);
  process.exit(2);
}
if (!(Number.isInteger(REPS) && REPS >= 1)) {
  console.error(`REPS must be a positive integer (got ${process.env.REPS})`);
  process.exit(2);
}
if (!['webgpu', 'webgl2'].includes(BACKEND)) {
  console.error(`BACKEND must be webgpu or webgl2 (got ${BACKEND})`);
  process.exit(2);
}

const backendAttr = BACKEND === 'webgl2' ? ' backend="webgl2"' : '';
const lab = (eps) => `<cck-lab compact scenario="walls-spring" T="2" M="9" eps="${eps}" seed="1"${backendAttr}></cck-lab>`;
const PAGE = `<!doctype html><html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">
<style>body { margin: 0 auto; max-width: 1100px; font: 16px serif; } .labs { display: grid; grid-template-columns: repeat(3, minmax(0, 1fr)); gap: 12px; }</style>
<script type="module" src="cck-lab.js"></script></head>
<body><h1>Labs</h1><div class="labs">${[0.3, 1.1, 6].slice(0, LABS).map(lab).join('')}</div></body></html>`;

const rows = [];
for (let r = 0; r < REPS; r++) {
  const dir = mkdtempSync(join(tmpdir(), 'cck-bench-embeds-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: chromiumArgs(BACKEND), viewport: { width: 1200, height: 800 } });
  try {
    await ctx.route(`${BASE}bench-embeds.html`, (q) => q.fulfill({ contentType: 'text/html', body: PAGE }));
    const page = ctx.pages()[0] ?? await ctx.newPage();
    let wasm = 0;
    page.on('request', (q) => { if (q.url().endsWith('.wasm')) wasm++; });
    // Each element's first model, on the page's clock (navigation is its zero).
    await page.addInitScript(() => {
      globalThis.__firstModels = new Map();
      new MutationObserver((records) => {
        for (const r of records) {
          const labEl = r.target.closest?.('cck-lab');
          if (r.attributeName === 'data-model-version' && labEl && !globalThis.__firstModels.has(labEl) && Number(r.target.getAttribute('data-model-version')) >= 1) {
            globalThis.__firstModels.set(labEl, { at: performance.now(), failed: r.target.classList.contains('cck-failed') });
          }
        }
      }).observe(document, { subtree: true, attributes: true, attributeFilter: ['data-model-version'] });
    });
    await page.goto(`${BASE}bench-embeds.html`, { waitUntil: 'commit' });
    await page.waitForFunction((n) => globalThis.__firstModels?.size === n, LABS, { timeout: 120000, polling: 50 });
    const m = await page.evaluate(() => [...globalThis.__firstModels.values()]);
    if (m.some((x) => x.failed)) throw new Error('a lab failed to train its first model');
    const backends = await page.evaluate(() => [...document.querySelectorAll('[data-testid=backend]')].map((b) => b.textContent));
    rows.push({ last: Math.max(...m.map((x) => x.at)), first: Math.min(...m.map((x) => x.at)), wasm, backends: backends.join('/') });
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

const med = (xs) => { const s = [...xs].sort((a, b) => a - b); return s[Math.floor(s.length / 2)]; };
const span = (key) => {
  const xs = rows.map((x) => x[key]);
  return `${Math.round(med(xs))} ms (${Math.round(Math.min(...xs))}–${Math.round(Math.max(...xs))})`;
};
console.log(`${LABS} embed(s), ${BACKEND} (${[...new Set(rows.map((x) => x.backends))].join(', ')}), ${REPS} fresh profiles: navigation to every first model ${span('last')}; to the first of them ${span('first')}; wasm fetched ${[...new Set(rows.map((x) => x.wasm))].join('/')} time(s) a page`);
