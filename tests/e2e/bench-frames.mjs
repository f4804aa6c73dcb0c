// Frame intervals of the lab in headless Chromium (software GPU: SwiftShader), for
// docs/performance.md "Frames": the page playing while a search grid runs in the pool (one
// worker on two cores; 80 cells at N = 100 000, 1000 trials, so that it runs through the whole
// measurement), with the scene's antialiasing as the page chooses it (auto: off once frames
// come late with it, then the plots at half rate), forced on and forced off. Each run: a fresh
// page, 12 s for the page to settle (its steps take 3 late windows of 1 s each), then 6 s
// measured: the frame intervals' median and p95, the share of frames over 20 ms, the page's own
// work a frame (p95) and the steps the page took. `RUNS` runs each (default 3); `AA=auto,on,off`
// picks the settings; `BACKEND=webgpu|webgl2`. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-frames.mjs
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const RUNS = Number(process.env.RUNS ?? 3);
const SETTINGS = (process.env.AA ?? 'auto,on,off').split(',');
console.log(`backend ${BACKEND}; a search running; ${RUNS} runs a setting`);
for (const aa of SETTINGS) {
  for (let run = 0; run < RUNS; run++) {
    const { page, close } = await openLab(chromium, BASE, { backend: BACKEND, viewport: { width: 1360, height: 900 }, path: `index.html?antialias=${aa}` });
    try {
      await page.evaluate(() => { document.querySelector('[data-testid=search-panel]').open = true; });
      await page.fill('[data-testid=search-m]', '5,7,9,11,13,15,17,19,21,23');
      await page.fill('[data-testid=search-eps]', '0.6,0.8,1,1.2,1.4,1.6,1.8,2');
      await page.fill('[data-testid=search-trials]', '1000');
      await page.fill('[data-testid=search-n]', '100000');
      const r = await page.evaluate(async () => {
        const a = document.querySelector('cck-lab').app;
        const root = document.querySelector('cck-lab');
        const sleep = (ms) => new Promise((f) => setTimeout(f, ms));
        a.setPlaying(true);
        a.search.start();
        await sleep(12000);
        a.frameTimes.length = 0; a.workTimes.length = 0;
        await sleep(6000);
        const late = a.frameTimes.filter((t) => t > 20).length;
        return { ...a.stats(), late, samples: a.renderer.samples(), plotEvery: a.plotEvery, aa: root.getAttribute('data-antialias'),
                 state: document.querySelector('[data-testid=search-panel]').getAttribute('data-state') };
      });
      console.log(`antialias=${aa} run ${run + 1}: frames ${r.median.toFixed(1)} ms median, ${r.p95.toFixed(1)} ms p95, ${(100 * r.late / r.frames).toFixed(1)} % over 20 ms (${r.late} of ${r.frames}) · the page's work ${r.workP95.toFixed(2)} ms p95 · ${r.samples} MSAA samples, a plot every ${r.plotEvery} frame(s)${r.state === 'running' ? '' : ` · the search was ${r.state} at the end`}`);
    } finally {
      await close();
    }
  }
}
