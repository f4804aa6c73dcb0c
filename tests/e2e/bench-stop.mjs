// A setting changed while a long retrain runs, as the user sees it (not part of the tests): the
// page at N = 300 000, M = 25 (a T change retrains every stage, about a second here), ε moved
// 200 ms into a T change's job; the time from the ε input to its model in place. Alternately
// with the stale job stopped in place (the page's default where it is cross-origin isolated)
// and without (waited for WAIT_FOR_JOB_MS, then its worker terminated and a fresh one started),
// REPS times each; medians and ranges.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-stop.mjs
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 4);
const { page, close } = await openLab(chromium, BASE, { backend: process.env.BACKEND ?? 'webgpu' });
try {
  await page.getByRole('button', { name: 'pause' }).click();
  const run = (stop, tau, eps) => page.evaluate(async ({ stop, tau, eps }) => {
    const a = document.querySelector('cck-lab').app;
    const settled = () => !a.busy && !a.debounce && !a.afterJob;
    while (!settled()) await new Promise((res) => setTimeout(res, 20));
    a.stopInPlace = stop;
    a.cfg.samples = 300000; a.cfg.observables = 25;
    a.cfg.tau = tau; a.retrain();
    await new Promise((res) => setTimeout(res, 200));
    const before = { ...a.jobs };
    const t0 = performance.now();
    a.onSetting('dilation', eps);
    // Its job ended (a model, or a failed LQR: the time is the same work).
    while (!(settled() && a.job?.cfg.dilation === eps && a.job?.cfg.tau === tau)) await new Promise((res) => setTimeout(res, 5));
    const ms = performance.now() - t0;
    a.stopInPlace = true;
    return { ms, inPlace: a.jobs.stoppedInPlace - before.stoppedInPlace, cancelled: a.jobs.cancelled - before.cancelled };
  }, { stop, tau, eps });
  await run(true, 2.2, 2.0); // warm: the first large job of the page
  const rows = { true: [], false: [] };
  for (let r = 0; r < REPS; r++) for (const stop of [true, false]) rows[stop].push(await run(stop, 2 + 0.1 * (2 * r + (stop ? 1 : 2)), 1.5 + 0.1 * ((r + (stop ? 0 : 1)) % 5)));
  for (const stop of [true, false]) {
    const ms = rows[stop].map((x) => x.ms).sort((x, y) => x - y);
    console.log(`ε moved 200 ms into a T change (N = 300 000, M = 25, paused), stale job ${stop ? 'stopped in place' : 'waited for, then its worker terminated'}: ` +
      `${ms[(ms.length - 1) >> 1].toFixed(0)} ms (${ms[0].toFixed(0)}–${ms[ms.length - 1].toFixed(0)}) to the ε model (median of ${ms.length}; ` +
      `in place ${rows[stop].map((x) => x.inPlace).join(',')}, cancelled ${rows[stop].map((x) => x.cancelled).join(',')})`);
  }
} finally {
  await close();
}
