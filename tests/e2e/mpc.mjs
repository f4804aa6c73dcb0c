// Browser checks of the control law in the lab (docs/method.md §16; headless Chromium,
// playwright-core, as e2e.mjs):
// - the controller menu switches between the paper's LQR and the constrained MPC without a
//   retrain; the u_max, F_max and horizon sliders apply at once (F_max and H only to the MPC);
// - under the MPC the run honours |u| ≤ u_max on the true plant, the status line gives the
//   step times and counts (data-testid controller-status), the forecast plot draws the MPC's
//   plan with its bounds, the u and F plots draw the bounds;
// - the closed-loop health is checked under the MPC in the check worker, counting up to all
//   starts, and named as the MPC's; the clipped LQR's at once;
// - the law is in the URL and read back from it; bad values fall back with a notice.
// `cargo xtask e2e` serves web/ and runs it. Env: BASE_URL, CHROMIUM, BACKEND, ARTIFACTS; DOCS_SHOTS=1
// writes docs/screenshot-mpc.png.
import { chromium } from 'playwright-core';
import { join } from 'node:path';
import { inFreshBrowser, testEnv } from './common.mjs';

const { BASE, BACKEND, ART: ARTIFACTS, LONG, log, check } = testEnv('mpc');

const firstModel = (page) => page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
const control = (page) => page.evaluate(() => {
  const e = document.querySelector('[data-testid=controller-status]');
  const n = (k) => (e.getAttribute(k) === '' ? NaN : Number(e.getAttribute(k)));
  return { text: e.textContent, controller: e.getAttribute('data-controller'), running: e.getAttribute('data-running'), steps: n('data-steps'), qp: n('data-qp-steps'),
           infeasible: n('data-infeasible-steps'), p50: n('data-solve-ms-p50'), max: n('data-solve-ms-max') };
});
const health = (page) => page.evaluate(() => {
  const e = document.querySelector('[data-testid=closed-loop-health]');
  return { trials: Number(e.getAttribute('data-trials')), held: Number(e.getAttribute('data-held')), level: e.getAttribute('data-level'), text: e.textContent };
});
// The largest |u| and |F| of the lab's history since `t0` (the core's STRIDE: t, x, θ, ẋ, θ̇, F, u, …).
const extremes = (page, t0) => page.evaluate((t0) => {
  const app = document.querySelector('cck-lab').app;
  const h = app.lab.history(), S = app.core.STRIDE;
  let u = 0, f = 0, n = 0;
  for (let i = 0; i < h.length; i += S) if (h[i] > t0) { u = Math.max(u, Math.abs(h[i + 6])); f = Math.max(f, Math.abs(h[i + 5])); n++; }
  return { u, f, n, t: app.lab.t() };
}, t0);

async function main() {
  await inFreshBrowser(chromium, BACKEND, async ({ ctx, page, errors }) => {
    await page.goto(`${BASE}index.html${BACKEND === 'webgl2' ? '?backend=webgl2' : ''}`, { waitUntil: 'load' });
    await firstModel(page);
    const c0 = await control(page);
    check(c0.controller === 'lqr' && /^control: LQR \(the paper's u = −Kψ\)$/.test(c0.text), `the default law is the paper's LQR: ${c0.text}`);
    check(await page.locator('[data-testid=slider-fmax]').isDisabled() && await page.locator('[data-testid=slider-horizon]').isDisabled(),
      'F_max and the horizon are off under the LQR (the LQR cannot bound F, has no horizon)');

    // The clipped LQR: u_max = 5 N applies at once (no retrain), its health is checked at once.
    const v0 = await page.getAttribute('[data-testid=model-status]', 'data-model-version');
    await page.locator('[data-testid=slider-umax]').fill('5');
    await page.waitForFunction(() => /clipped at ±5 N holds \d+ of 20/.test(document.querySelector('[data-testid=closed-loop-health]').textContent), null, { timeout: LONG });
    check(/^control: LQR clipped at \|u\| ≤ 5 N$/.test((await control(page)).text), 'the status names the clipped LQR');
    check(await page.getAttribute('[data-testid=model-status]', 'data-model-version') === v0, 'a law change retrains nothing');
    check(new URL(page.url()).searchParams.get('umax') === '5' || await page.waitForFunction(() => new URL(location.href).searchParams.get('umax') === '5', null, { timeout: 5000 }).then(() => true),
      'u_max is in the URL');

    // The MPC with u_max = 3 N and F_max = 2 N from a kicked start.
    await page.selectOption('[data-testid=controller]', 'mpc');
    await page.locator('[data-testid=slider-umax]').fill('3');
    await page.locator('[data-testid=slider-fmax]').fill('2');
    check(!(await page.locator('[data-testid=slider-fmax]').isDisabled()), 'F_max applies under the MPC');
    const t0 = await page.evaluate(() => { const a = document.querySelector('cck-lab').app; a.reset(); a.setPlaying(true); a.kick(0.6, 0); return a.lab.t(); });
    await page.waitForFunction(() => document.querySelector('cck-lab').app.lab.t() > 3, null, { timeout: LONG });
    const c = await control(page);
    log('status:', c.text);
    check(c.controller === 'mpc' && c.running === 'true' && c.steps > 100, `the MPC runs: ${c.steps} steps`);
    check(Number.isFinite(c.p50) && c.p50 >= 0 && Number.isFinite(c.max) && c.max >= c.p50, `the status gives its step times (median ${c.p50} ms, max ${c.max} ms)`);
    check(/^control: MPC \(H = 30, \|u\| ≤ 3 N, \|F\| ≤ 2 N\) · step [\d.]+ ms median, [\d.]+ ms max \(last 10 s\) · QP on \d+ % of \d+ steps · \d+ softened/.test(c.text), `the status reads as a sentence: ${c.text}`);
    check(c.qp > 0, `the bounds were active: ${c.qp} of ${c.steps} steps solved a QP`);
    const ex = await extremes(page, t0);
    check(ex.n > 200 && ex.u <= 3 + 1e-9, `|u| ≤ u_max = 3 N on the true plant over ${ex.n} samples (largest ${ex.u.toFixed(6)} N)`);
    // F_max bounds F over the model's horizon; on the true plant F follows u through the exact filter row.
    check(ex.f <= 2 + 1e-6, `|F| ≤ F_max = 2 N on the true plant (largest ${ex.f.toFixed(6)} N)`);
    // The plots: the bounds on the u and F panels; the plan in the forecast.
    await page.waitForFunction(() => document.querySelectorAll('.cck-plot')[1].getAttribute('data-bounds') === 'F:2 u:3', null, { timeout: 20000 });
    check(true, 'the u and F plots draw the bounds (data-bounds "F:2 u:3")');
    const pred = await page.evaluate(() => { const e = document.querySelectorAll('.cck-plot')[3]; return { series: e.getAttribute('data-series'), steps: e.getAttribute('data-plan-steps'), bounds: e.getAttribute('data-bounds'), label: e.getAttribute('aria-label') }; });
    check(pred.series === 'x θ u' && pred.steps === '30' && pred.bounds === 'u:3' && /MPC's plan/.test(pred.label), `the forecast draws the MPC's plan over H = 30 with the u bound: ${JSON.stringify(pred)}`);
    const plan = await page.evaluate(() => { const a = document.querySelector('cck-lab').app; return Array.from(a.lab.plan()); });
    const stride = await page.evaluate(() => document.querySelector('cck-lab').app.core.PLAN_STRIDE);
    const us = plan.filter((_, i) => i % stride === 0);
    check(us.length === 30 && us.every((u) => Math.abs(u) <= 3 + 1e-9), 'the plan honours |u| ≤ 3 N over its horizon');

    // The health under the MPC: counted up in the check worker, named as the MPC's.
    await page.waitForFunction(() => /^MPC holds \d+ of 20 starts \(MSE < 1\)$/.test(document.querySelector('[data-testid=closed-loop-health]').textContent), null, { timeout: LONG });
    const h = await health(page);
    check(h.trials === 20 && h.held >= 0 && ['ok', 'some', 'few'].includes(h.level), `the MPC's health: ${h.text} (${h.level})`);

    // The horizon applies at once, and the URL holds the law; a reload gives it back.
    await page.locator('[data-testid=slider-horizon]').fill('50');
    await page.waitForFunction(() => document.querySelectorAll('.cck-plot')[3].getAttribute('data-plan-steps') === '50', null, { timeout: 20000 });
    check(true, 'the horizon slider sets the MPC\'s horizon (a 50-step plan)');
    await page.waitForFunction(() => document.querySelectorAll('.cck-plot')[1].getAttribute('data-marks') !== '', null, { timeout: 20000 });
    check(true, 'the law change is marked on the plots (data-marks)');
    await page.waitForFunction(() => new URL(location.href).searchParams.get('H') === '50', null, { timeout: 5000 });
    const q = new URL(page.url()).searchParams;
    check(q.get('ctrl') === 'mpc' && q.get('umax') === '3' && q.get('fmax') === '2' && q.get('H') === '50', `the URL holds the law: ${new URL(page.url()).search}`);
    // DOCS_SHOTS=1 (WebGPU) also writes the README's picture of the MPC, in the dark theme.
    await page.emulateMedia({ colorScheme: 'dark' });
    await page.evaluate(() => document.activeElement?.blur());
    await page.waitForFunction(() => /^MPC holds \d+ of 20 starts \(MSE < 1\)$/.test(document.querySelector('[data-testid=closed-loop-health]').textContent), null, { timeout: LONG });
    await page.waitForTimeout(800);
    const shot = process.env.DOCS_SHOTS === '1' && BACKEND === 'webgpu' ? join('docs', 'screenshot-mpc.png') : join(ARTIFACTS, `mpc-${BACKEND}.png`);
    await page.screenshot({ path: shot, fullPage: true });
    await page.emulateMedia({ colorScheme: null });
    await page.reload({ waitUntil: 'load' });
    await firstModel(page);
    await page.waitForFunction(() => document.querySelector('[data-testid=controller-status]').getAttribute('data-steps') > 10, null, { timeout: LONG });
    const r = await control(page);
    check(r.controller === 'mpc' && /H = 50, \|u\| ≤ 3 N, \|F\| ≤ 2 N/.test(r.text) && await page.inputValue('[data-testid=controller]') === 'mpc', `a reload runs the same law: ${r.text}`);

    // A model whose MPC cannot be built at this horizon (M = 25 at the paper's ε: its condensed
    // Hessian is not positive definite in floating point at H = 50): the status says why and
    // that the clipped LQR runs meanwhile; the health check says it failed.
    const v1 = Number(await page.getAttribute('[data-testid=model-status]', 'data-model-version'));
    await page.locator('[data-testid=slider-observables]').fill('25');
    await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]').getAttribute('data-model-version')) > v, v1, { timeout: LONG });
    await page.waitForFunction(() => document.querySelector('[data-testid=controller-status]').getAttribute('data-running') === 'false', null, { timeout: 20000 });
    const nb = await control(page);
    check(/cannot run with this model: the condensed Hessian is not positive definite.*try a shorter horizon; the LQR runs meanwhile, clipped at \|u\| ≤ 3 N$/.test(nb.text), `an MPC the model cannot carry is said, with the remedy: ${nb.text}`);
    await page.waitForFunction(() => /^no MPC for this model; LQR clipped at ±3 N runs and holds \d+ of 20 starts/.test(document.querySelector('[data-testid=closed-loop-health]').textContent), null, { timeout: LONG });
    check(true, `and the health is that of the LQR that runs: ${(await health(page)).text}`);
    await page.locator('[data-testid=slider-horizon]').fill('10');
    await page.waitForFunction(() => document.querySelector('[data-testid=controller-status]').getAttribute('data-running') === 'true', null, { timeout: 20000 });
    check(true, 'a shorter horizon (H = 10) runs the MPC on that model');

    // Bad values fall back to the defaults with a notice naming what is allowed.
    await page.goto(`${BASE}index.html?ctrl=pid&H=0&umax=-2${BACKEND === 'webgl2' ? '&backend=webgl2' : ''}`, { waitUntil: 'load' });
    await firstModel(page);
    const warn = await page.getAttribute('cck-lab', 'data-warnings');
    check(/ctrl=pid is unknown \(allowed: lqr, mpc\)/.test(warn) && /H=0 is outside 1…100/.test(warn) && /umax=-2 is outside 0…50/.test(warn), `bad law values are refused with a notice: ${warn}`);
    check((await control(page)).controller === 'lqr', 'and the lab runs the default law');
    check(errors.length === 0, `no console errors (${errors.join(' | ')})`);
  });
}

main().then(() => log('all checks passed'), (e) => { console.error(`[mpc ${BACKEND}] FAILED:`, e.message); process.exit(1); });
