// What the open page costs the machine when nobody touches it, for the README: the share of all
// cores busy (from /proc/stat, so every Chromium process counts: page, GPU process, compositor)
// and the frames the canvas presented, over 6 s playing and 6 s paused. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-idle.mjs
// EXTRA_ARGS="--disable-gpu-compositing" adds Chromium flags (say, to composite in software, as
// Chromium does on a machine without a usable GPU, instead of through SwiftShader's emulated GPU).
import { chromium } from 'playwright-core';
import { readFileSync } from 'node:fs';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const extra = process.env.EXTRA_ARGS ? process.env.EXTRA_ARGS.split(/\s+/).filter(Boolean) : [];
const cpu = () => {
  const v = readFileSync('/proc/stat', 'utf8').split('\n')[0].trim().split(/\s+/).slice(1).map(Number);
  return { busy: v[0] + v[1] + v[2] + v[5] + v[6], all: v.reduce((a, b) => a + b, 0) };
};
const { page, close } = await openLab(chromium, BASE, { backend: BACKEND, extra });
try {
  const app = async (fn) => { const h = await page.evaluateHandle(() => document.querySelector('cck-lab').app); try { return await h.evaluate(fn); } finally { await h.dispose(); } };
  const measure = async (label) => {
    await page.waitForTimeout(2000);
    const f0 = await app((a) => a.framesDrawn);
    const c0 = cpu();
    await page.waitForTimeout(6000);
    const c1 = cpu();
    const f1 = await app((a) => a.framesDrawn);
    const work = await app((a) => a.stats().workMedian);
    console.log(`${label}: ${(100 * (c1.busy - c0.busy) / (c1.all - c0.all)).toFixed(1)} % of all cores busy, ${((f1 - f0) / 6).toFixed(1)} canvas frames/s presented, the page's own work ${work.toFixed(2)} ms a frame (median)`);
  };
  console.log(`backend ${BACKEND} (BACKEND=webgpu|webgl2); Chromium flags added: ${extra.join(' ') || 'none'}`);
  await measure('playing');
  await app((a) => a.setPlaying(false));
  await measure('paused');
} finally {
  await close();
}
