// Browser benchmarks of the lab (not part of `cargo xtask test`; numbers go to docs/web-benchmarks.md):
//   retrain time in the worker at the paper's settings (walls-spring, T=2, M=9, ε=1.1, N=50000),
//   frame times while retraining, and a screenshot of the page (docs/screenshot.png).
// Usage: BASE_URL=http://127.0.0.1:8080/ node tests/e2e/bench.mjs [screenshot.png]
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const args = chromiumArgs(BACKEND);

const dir = mkdtempSync(join(tmpdir(), 'cck-bench-'));
const ctx = await chromium.launchPersistentContext(dir, { executablePath: '/usr/bin/chromium', headless: true, args, viewport: { width: 1360, height: 960 } });
try {
  const page = ctx.pages()[0] ?? await ctx.newPage();
  await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
  const ver = () => page.getAttribute('[data-testid=model-status]', 'data-model-version').then(Number);
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]').getAttribute('data-model-version')) >= 1, null, { timeout: 300000 });
  const idle = await page.evaluate(async () => {
    const app = document.querySelector('cck-lab').app; app.frameTimes.length = 0; app.workTimes.length = 0;
    await new Promise((r) => setTimeout(r, 3000)); return app.stats();
  });
  const runs = [];
  for (const seed of [2, 3, 4, 5, 6]) {
    const v0 = await ver();
    await page.evaluate(() => { const a = document.querySelector('cck-lab').app; a.frameTimes.length = 0; a.workTimes.length = 0; });
    await page.locator('[data-testid=input-seed]').fill(String(seed));
    await page.locator('[data-testid=input-seed]').dispatchEvent('change');
    await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]').getAttribute('data-model-version')) > v, v0, { timeout: 300000 });
    const r = await page.evaluate(() => ({ status: document.querySelector('[data-testid=model-status]').textContent,
      progress: document.querySelector('.cck-progress').textContent, stats: document.querySelector('cck-lab').app.stats() }));
    runs.push(r);
    console.log(JSON.stringify(r));
  }
  console.log(JSON.stringify({ idle }));
  await page.locator('[data-testid=input-seed]').fill('1');
  await page.locator('[data-testid=input-seed]').dispatchEvent('change');
  await page.waitForTimeout(6000);
  if (process.argv[2]) await page.screenshot({ path: process.argv[2] });
} finally {
  await ctx.close();
  rmSync(dir, { recursive: true, force: true });
}
