// Frame intervals of the lab in headless Chromium (software GPU: SwiftShader), for
// docs/performance.md "Frames": playing alone, then while a search grid runs in the pool (one
// worker on two cores; 64 cells at N = 100 000, 1000 trials, so that it runs through the whole
// measurement), with the scene's antialiasing as the page chooses it (auto: off once frames
// come late with it), forced on and forced off. Each: 6 s after a start of 3 s (8 s with the search); the frame
// intervals' median and p95, the page's own work a frame (p95), and the MSAA samples at the end.
// Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-frames.mjs
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
console.log(`backend ${BACKEND}`);
for (const aa of ['auto', 'on', 'off']) {
  const { page, close } = await openLab(chromium, BASE, { backend: BACKEND, viewport: { width: 1360, height: 900 }, path: `index.html?antialias=${aa}` });
  try {
    const measure = (search) => page.evaluate(async (search) => {
      const a = document.querySelector('cck-lab').app;
      const sleep = (ms) => new Promise((f) => setTimeout(f, ms));
      a.setPlaying(true);
      if (search) a.search.start();
      // Long enough for antialias=auto to have decided (three late windows of 1 s, after the
      // pool's worker has started).
      await sleep(search ? 8000 : 3000);
      a.frameTimes.length = 0; a.workTimes.length = 0;
      await sleep(6000);
      const s = a.stats();
      const state = document.querySelector('[data-testid=search-panel]')?.getAttribute('data-state');
      return { ...s, samples: a.renderer.samples(), state };
    }, search);
    const line = (label, r) => console.log(`antialias=${aa}, ${label}: frames ${r.median.toFixed(1)} ms median, ${r.p95.toFixed(1)} ms p95 (${r.frames} frames) · the page's work ${r.workP95.toFixed(2)} ms p95 · ${r.samples} MSAA samples${r.state === 'running' || label === 'playing' ? '' : ` (the search was ${r.state} at the end)`}`);
    line('playing', await measure(false));
    await page.evaluate(() => { document.querySelector('[data-testid=search-panel]').open = true; });
    await page.fill('[data-testid=search-m]', '5,7,9,11,13,15,17,19');
    await page.fill('[data-testid=search-eps]', '0.6,0.8,1,1.2,1.4,1.6,1.8,2');
    await page.fill('[data-testid=search-trials]', '1000');
    await page.fill('[data-testid=search-n]', '100000');
    line('a search running', await measure(true));
  } finally {
    await close();
  }
}
