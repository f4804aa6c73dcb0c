// What the open page costs the machine when nobody touches it, for the README: the share of all
// cores busy (from /proc/stat, so every Chromium process counts: page, GPU process, compositor)
// and the frames the canvas presented, over 6 s playing and 6 s paused. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-idle.mjs
// EXTRA_ARGS="--disable-gpu-compositing" adds Chromium flags (say, to composite in software, as
// Chromium does on a machine without a usable GPU, instead of through SwiftShader's emulated GPU).
import { chromium } from 'playwright-core';
import { mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const extra = process.env.EXTRA_ARGS ? process.env.EXTRA_ARGS.split(/\s+/).filter(Boolean) : [];
const args = [...extra, '--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--no-first-run', '--disable-quic', '--disable-dev-shm-usage', '--hide-scrollbars', '--use-angle=swiftshader'];
const cpu = () => {
  const v = readFileSync('/proc/stat', 'utf8').split('\n')[0].trim().split(/\s+/).slice(1).map(Number);
  return { busy: v[0] + v[1] + v[2] + v[5] + v[6], all: v.reduce((a, b) => a + b, 0) };
};
const dir = mkdtempSync(join(tmpdir(), 'cck-bench-idle-'));
const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args, viewport: { width: 1200, height: 800 } });
try {
  const page = ctx.pages()[0] ?? await ctx.newPage();
  await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
  await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: 300000 });
  const app = async (fn) => { const h = await page.evaluateHandle(() => document.querySelector('cck-lab').app); try { return await h.evaluate(fn); } finally { await h.dispose(); } };
  const measure = async (label) => {
    await page.waitForTimeout(2000);
    const f0 = await app((a) => a.framesDrawn);
    const c0 = cpu();
    await page.waitForTimeout(6000);
    const c1 = cpu();
    const f1 = await app((a) => a.framesDrawn);
    console.log(`${label}: ${(100 * (c1.busy - c0.busy) / (c1.all - c0.all)).toFixed(1)} % of all cores busy, ${((f1 - f0) / 6).toFixed(1)} canvas frames/s presented`);
  };
  console.log(`Chromium flags added: ${extra.join(' ') || 'none'}`);
  await measure('playing');
  await app((a) => a.setPlaying(false));
  await measure('paused');
} finally {
  await ctx.close();
  rmSync(dir, { recursive: true, force: true });
}
