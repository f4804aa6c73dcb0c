// The lab in headless Chromium with each control law running (docs/method.md §16), for
// docs/performance.md: over 10 s of wall time after a 2 s start, the real-time factor (simulated
// seconds per wall second; the page asks for 1), the frame intervals and the page's own work a
// frame (median and p95), and the MPC's step times as its status line gives them. Model C (M = 9)
// at H = 30 and the §IV.B wall-aware controller (M = 25) at H = 50, each kicked every 2 s so
// that the bounds stay active. Not part of the tests.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-mpc-page.mjs
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const cases = [
  ['Model C, LQR', 'preset=C'],
  ['Model C, MPC H = 30, u_max = 3 N, F_max = 2 N', 'preset=C&ctrl=mpc&H=30&umax=3&fmax=2'],
  ['§IV.B wall-aware (M = 25), LQR', 'preset=aware&scenario=walls'],
  ['§IV.B wall-aware (M = 25), MPC H = 50, u_max = 20 N, F_max = 2 N', 'preset=aware&scenario=walls&ctrl=mpc&H=50&umax=20&fmax=2'],
];
console.log(`backend ${BACKEND}`);
for (const [label, query] of cases) {
  const { page, close } = await openLab(chromium, `${BASE}`, { backend: BACKEND, path: `index.html?${query}` });
  try {
    const r = await page.evaluate(async () => {
      const a = document.querySelector('cck-lab').app;
      const sleep = (ms) => new Promise((f) => setTimeout(f, ms));
      a.reset(); a.setPlaying(true);
      await sleep(2000);
      const kick = setInterval(() => a.kick(0.6, 0.8), 2000);
      a.frameTimes.length = 0; a.workTimes.length = 0;
      const t0 = a.lab.t(), w0 = performance.now();
      await sleep(10000);
      clearInterval(kick);
      const sim = a.lab.t() - t0, wall = (performance.now() - w0) / 1000;
      const s = a.stats(), c = JSON.parse(a.lab.control_status());
      return { rtf: sim / wall, median: s.median, p95: s.p95, workMedian: s.workMedian, workP95: s.workP95, c, diverged: a.divergedShown };
    });
    const mpc = r.c.controller === 'mpc' ? ` · MPC step ${r.c.solve_ms_p50?.toFixed(3)} ms median, ${r.c.solve_ms_max?.toFixed(2)} ms max, QP on ${Math.round(100 * r.c.qp_steps / Math.max(1, r.c.steps))} % of ${r.c.steps} steps` : '';
    console.log(`${label}: ${r.rtf.toFixed(2)}× real time · frames ${r.median.toFixed(1)} ms median, ${r.p95.toFixed(1)} ms p95 · the page's work ${r.workMedian.toFixed(2)} ms median, ${r.workP95.toFixed(2)} ms p95 a frame${mpc}${r.diverged ? ' · DIVERGED' : ''}`);
  } finally {
    await close();
  }
}
