// End-to-end test of the search panel (web/js/search.js) in real headless Chromium, as e2e.mjs:
// a tiny (M, ε) grid scored in the page's worker pool, both heatmaps filled in, more than one
// worker used, a clicked cell's model running in the live simulation, the input checks, and a
// running grid cancelled when T changes. `cargo xtask test` runs it once (WebGPU) after e2e.mjs.
// Env: BASE_URL, CHROMIUM, ARTIFACTS (search.png), BACKEND (webgpu | webgl2).
//   SEARCH_BENCH=1  also times the grid with one worker against the pool (logs cells/s).
//   SEARCH_DOCS=1   also runs a larger grid and writes docs/search.png (the README's picture).
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync, mkdirSync, copyFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs, decodePng } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
const LONG = 120_000;
mkdirSync(ART, { recursive: true });

const args = chromiumArgs(BACKEND);

function log(...a) { console.log(`[search ${BACKEND}]`, ...a); }


// The heatmap is filled: a good share of its pixels are far from the background, and the cell
// colours are bright (the map's colours, not the dark "not scored" grey).
function checkHeatmap(png, name) {
  const { w, h, bpp, px } = decodePng(png);
  const bg = [px[0], px[1], px[2]]; let diff = 0, bright = 0; const colours = new Set(); let n = 0;
  for (let i = 0; i < w * h; i += 3, n++) {
    const o = i * bpp; const [r, g, b] = [px[o], px[o + 1], px[o + 2]];
    if (Math.abs(r - bg[0]) + Math.abs(g - bg[1]) + Math.abs(b - bg[2]) > 60) diff++;
    if (Math.max(r, g, b) > 80) bright++;
    colours.add((r >> 4) << 8 | (g >> 4) << 4 | (b >> 4));
  }
  log(`${name}: ${w}x${h}, ${(100 * diff / n).toFixed(1)} % non-background, ${(100 * bright / n).toFixed(1)} % bright, ${colours.size} colours`);
  if (diff / n < 0.3 || bright / n < 0.2 || colours.size < 8) throw new Error(`${name} is not filled in (${(100 * diff / n).toFixed(1)} % non-background, ${colours.size} colours)`);
}

const panelAttr = (page, a) => page.getAttribute('[data-testid=search-panel]', a);
const statusText = (page) => page.textContent('[data-testid=model-status]');
const version = (page) => page.getAttribute('[data-testid=model-status]', 'data-model-version').then(Number);

async function setGrid(page, { m, eps, n, trials, seed }) {
  if (m !== undefined) await page.fill('[data-testid=search-m]', m);
  if (eps !== undefined) await page.fill('[data-testid=search-eps]', eps);
  if (n !== undefined) await page.fill('[data-testid=search-n]', String(n));
  if (trials !== undefined) await page.fill('[data-testid=search-trials]', String(trials));
  if (seed !== undefined) await page.fill('[data-testid=search-seed]', String(seed));
}

// Runs the grid to the end; returns { secs, cells, rate, workersUsed }.
async function runGrid(page, opts = {}) {
  const t0 = Date.now();
  if (opts.workers) await page.evaluate((w) => document.querySelector('cck-lab').app.search.start({ workers: w }), opts.workers);
  else await page.click('[data-testid=search-start]');
  await page.waitForFunction(() => {
    const p = document.querySelector('[data-testid=search-panel]');
    return p.getAttribute('data-state') !== 'running' && Number(p.getAttribute('data-cells-total')) > 0;
  }, null, { timeout: LONG, polling: 100 }).catch(async (e) => {
    throw new Error(`the grid did not finish: ${await page.textContent('[data-testid=search-status]')} (${e.message})`);
  });
  const secs = (Date.now() - t0) / 1000;
  const state = await panelAttr(page, 'data-state');
  const done = Number(await panelAttr(page, 'data-cells-done')), total = Number(await panelAttr(page, 'data-cells-total'));
  const s = await page.textContent('[data-testid=search-status]');
  if (state !== 'done' || done !== total) throw new Error(`grid: state ${state}, ${done}/${total} cells: ${s}`);
  const inPage = await page.evaluate(() => document.querySelector('cck-lab').app.search.stats());
  return { secs, cells: total, rate: total / inPage.secs, workersUsed: inPage.workersUsed, status: s };
}

async function main() {
  const dir = mkdtempSync(join(tmpdir(), 'cck-search-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args, viewport: { width: 1360, height: 900 } });
  const errors = [];
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    await page.goto(`${BASE}index.html?scenario=walls&T=2&M=9&eps=1.1&N=2000`, { waitUntil: 'load' });
    await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) > 0, null, { timeout: LONG, polling: 200 });
    log('lab:', await statusText(page));
    const workers = Number(await panelAttr(page, 'data-workers'));
    log(`pool: ${workers} workers (navigator.hardwareConcurrency = ${await page.evaluate(() => navigator.hardwareConcurrency)})`);
    const cores = await page.evaluate(() => navigator.hardwareConcurrency);
    const want = Math.max(1, Math.min(cores - 1, 4));
    if (workers !== want) throw new Error(`the pool has ${workers} workers; ${want} expected (one core left for the page, at most 4)`);
    await page.click('[data-testid=search-panel] > summary');

    // Input checks: what is wrong and what is allowed; start is disabled until it is fixed.
    await setGrid(page, { m: '3, x', eps: '1.1, 99', n: 2000, trials: 0 });
    const msg = await page.textContent('[data-testid=search-errors]');
    log('bad inputs →', msg);
    for (const want of [/"x" is not a number/, /allowed: whole numbers 1…60/, /99 is outside 0\.1…20/, /trials per cell: "0" is not allowed \(allowed: a whole number 1…1000\)/]) {
      if (!want.test(msg)) throw new Error(`input checks: ${want} not in "${msg}"`);
    }
    if (!(await page.isDisabled('[data-testid=search-start]'))) throw new Error('start is enabled with bad inputs');

    // The grid: M ∈ {3, 5} × ε ∈ {1.1, 2} at N = 2000, 10 trials a cell.
    await setGrid(page, { m: '3, 5', eps: '1.1 2', n: 2000, trials: 10, seed: 1 });
    if (!(await page.isHidden('[data-testid=search-errors]'))) throw new Error(`errors still shown: ${await page.textContent('[data-testid=search-errors]')}`);
    const r = await runGrid(page, { workers: 2 });
    log(`grid: ${r.cells} cells in ${r.secs.toFixed(1)} s (${r.rate.toFixed(2)} cells/s, ${r.workersUsed} workers used) — ${r.status}`);
    if (r.workersUsed < 2) throw new Error(`only ${r.workersUsed} worker of the pool of 2 returned results`);
    const failed = Number(await panelAttr(page, 'data-cells-failed'));
    if (failed !== 0) throw new Error(`${failed} cells failed: ${r.status}`);
    const rows = await page.evaluate(() => document.querySelector('cck-lab').app.search.cells.map((c) => ({ m: c.m, e: c.e, loss: c.row.loss, mse1: c.row.metrics.frac_mse_below_1, trials: c.row.metrics.trials })));
    log('cells', JSON.stringify(rows));
    if (!rows.every((c) => c.loss > 0 && c.trials === 10)) throw new Error('cells without a loss or with the wrong trial count');
    await page.locator('[data-testid=search-panel]').scrollIntoViewIfNeeded();
    checkHeatmap(await page.locator('[data-testid=search-heatmap-loss]').screenshot(), 'loss heatmap');
    checkHeatmap(await page.locator('[data-testid=search-heatmap-success]').screenshot(), 'success heatmap');

    // A click on the cell (M = 5, ε = 2) runs its model in the live simulation.
    {
      const v0 = await version(page);
      await page.locator('[data-testid=search-heatmap-loss]').scrollIntoViewIfNeeded();
      const at = await page.evaluate(() => document.querySelector('cck-lab').app.search.cellCenter(5, 2));
      await page.mouse.click(at.x, at.y);
      await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]').getAttribute('data-model-version')) > v, v0, { timeout: LONG });
      const s = await statusText(page);
      log('clicked M=5, ε=2 →', s);
      if (!/M=5\b/.test(s) || !/ε=2\b/.test(s) || !/search cell/.test(s)) throw new Error(`the clicked cell's model is not running: ${s}`);
      const info = await page.evaluate(() => JSON.parse(document.querySelector('cck-lab').app.lab.model_info()));
      if (info.m !== 5 || info.epsilon !== 2 || info.tau !== 2) throw new Error(`live model: M=${info.m} ε=${info.epsilon} T=${info.tau}`);
      // It keeps running (no retrain replaces it).
      await page.waitForTimeout(1500);
      if (!/search cell/.test(await statusText(page))) throw new Error(`the cell's model was replaced: ${await statusText(page)}`);
    }
    await page.locator('[data-testid=search-panel]').screenshot({ path: join(ART, 'search.png') });
    await page.screenshot({ path: join(ART, 'search-page.png'), fullPage: true });

    // A cell without a stabilizing LQR gain is marked as failed, with the reason on hover.
    {
      await setGrid(page, { m: '40', eps: '0.2', n: 2000, trials: 10 });
      await runGrid(page);
      const failedN = Number(await panelAttr(page, 'data-cells-failed'));
      const at = await page.evaluate(() => document.querySelector('cck-lab').app.search.cellCenter(40, 0.2));
      await page.mouse.move(at.x, at.y);
      const title = await page.getAttribute('[data-testid=search-heatmap-loss]', 'title');
      // The failed cell's colour (dark red, hatched) a few pixels inside its corner.
      const px = await page.evaluate(() => {
        const s = document.querySelector('cck-lab').app.search, c = s.canvasLoss, l = s.layout(c), d = window.devicePixelRatio || 1;
        return [...c.getContext('2d').getImageData(Math.round((l.L + 4) * d), Math.round((l.T + 4) * d), 1, 1).data];
      });
      log('failed cell →', title, 'pixel', px);
      if (failedN !== 1 || !/failed/.test(title) || !/cannot reach/.test(title)) throw new Error(`the failed cell: ${failedN} failed, title "${title}"`);
      if (!(px[0] > px[1] + 15 && px[0] > px[2] + 10)) throw new Error(`the failed cell is not drawn as failed: pixel ${px}`);
    }

    if (process.env.SEARCH_BENCH) {
      await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(false));
      await setGrid(page, { m: '5, 9, 16', eps: '1.1, 2', n: 50000, trials: 200 });
      const one = await runGrid(page, { workers: 1 });
      const pool = await runGrid(page, { workers });
      log(`bench (N=50000, 200 trials, 6 cells, sim paused; from the first request to the last result, worker start-up included): 1 worker ${one.rate.toFixed(2)} cells/s, ${workers} workers ${pool.rate.toFixed(2)} cells/s (×${(pool.rate / one.rate).toFixed(2)})`);
      await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(true));
    }

    if (process.env.SEARCH_DOCS) {
      await setGrid(page, { m: '3, 5, 7, 9, 12, 16', eps: '0.5, 1.1, 1.5, 2.1, 3, 6', n: 10000, trials: 100 });
      const d = await runGrid(page);
      log(`docs grid: ${d.cells} cells in ${d.secs.toFixed(1)} s (${d.rate.toFixed(2)} cells/s)`);
      const best = await page.evaluate(() => { const b = document.querySelector('cck-lab').app.search.best(); return { m: b.m, e: b.e }; });
      const at = await page.evaluate((b) => document.querySelector('cck-lab').app.search.cellCenter(b.m, b.e), best);
      await page.mouse.click(at.x, at.y);
      await page.mouse.move(at.x, at.y);
      await page.waitForTimeout(800);
      await page.locator('[data-testid=search-panel]').screenshot({ path: join(ART, 'search-docs.png') });
      copyFileSync(join(ART, 'search-docs.png'), 'docs/search.png');
      log('wrote docs/search.png');
    }

    // Changing T cancels a running grid and terminates its workers.
    {
      await setGrid(page, { m: '3, 5, 7, 9', eps: '1.1, 2, 3', n: 20000, trials: 10 });
      await page.click('[data-testid=search-start]');
      if (await panelAttr(page, 'data-state') !== 'running') throw new Error('the second grid did not start');
      await page.locator('[data-testid=slider-tau]').fill('3');
      await page.waitForFunction(() => document.querySelector('[data-testid=search-panel]').getAttribute('data-state') === 'cancelled', null, { timeout: 10_000 });
      const s = await page.textContent('[data-testid=search-status]');
      const alive = await page.evaluate(() => document.querySelector('cck-lab').app.search.slots.length);
      log('T changed →', s);
      if (!/T changed to 3 s/.test(s) || alive !== 0) throw new Error(`cancel: ${s}, ${alive} workers left`);
    }
    if (errors.length) throw new Error(`console errors:\n${errors.join('\n')}`);
    log('ok');
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e) => { console.error(`[search ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
