// Browser test of what the scene and the plots explain (headless Chromium via playwright-core,
// as e2e.mjs): the simulated time, the legend of the arrows, the walls drawn at tip height with
// their compression and the contact force, the torsional spring, a fallen or diverged pole kept
// above the floor, "paused" in the HUD, MSAA, and plots with axes, units, labels and controller
// markers. `cargo xtask test` runs it with BACKEND=webgpu and BACKEND=webgl2.
// Env: BASE_URL, CHROMIUM, ARTIFACTS (screenshots), BACKEND; DOCS_SHOTS=1 also writes the lab's
// screenshots at 1360, 640 and 390 px to docs/screenshot.png, docs/screenshot-640.png and
// docs/screenshot-390.png (the README's).
import { chromium } from 'playwright-core';
import { join } from 'node:path';
import { inFreshBrowser, testEnv } from './common.mjs';

const { BASE, BACKEND, EXPECT, ART, LONG, log, check } = testEnv('scene');

const version = (page) => page.getAttribute('[data-testid=model-status]', 'data-model-version').then(Number);
async function waitVersionAbove(page, v, what) {
  await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) > v, v, { timeout: LONG, polling: 200 })
    .catch((e) => { throw new Error(`${what}: data-model-version did not advance past ${v}: ${e.message}`); });
}
// The scene's geometry as the renderer drew it (Renderer.scene_summary), after a frame.
async function summary(page) {
  await page.waitForTimeout(150);
  return page.evaluate(() => { const a = document.querySelector('cck-lab').app; return JSON.parse(a.renderer.scene_summary(a.lab)); });
}

async function main() {
  await inFreshBrowser(chromium, BACKEND, async ({ ctx, page, errors }) => {
    // Antialiasing on: its check below is of what the backend can do, not of how fast this
    // machine draws (with antialias=auto it may go off when frames come late, checked after).
    await page.goto(`${BASE}index.html?scenario=walls-spring&N=10000&antialias=on`, { waitUntil: 'load' });
    await page.waitForFunction(() => ['WebGPU', 'WebGL2', 'none'].includes(document.querySelector('[data-testid=backend]')?.textContent), null, { timeout: LONG });
    const backend = await page.textContent('[data-testid=backend]');
    check(backend === EXPECT, `backend is ${backend}, expected ${EXPECT}`);
    await waitVersionAbove(page, 0, 'first retrain');

    // The simulated time advances while playing; data-t is in seconds.
    const t0 = Number(await page.getAttribute('[data-testid=sim-time]', 'data-t'));
    await page.waitForFunction((t0) => Number(document.querySelector('[data-testid=sim-time]')?.getAttribute('data-t')) > t0 + 0.3, t0, { timeout: LONG });
    const t1 = Number(await page.getAttribute('[data-testid=sim-time]', 'data-t'));
    log(`sim-time ${t0} → ${t1} s`);

    // MSAA on this backend.
    const samples = await page.evaluate(() => document.querySelector('cck-lab').app.renderer.samples());
    log('MSAA samples', samples);
    check(samples === 4, `the picture is not antialiased: ${samples} sample(s) a pixel`);

    // Late frames (fed to the page's rule: intervals of 17 and 50 ms, p95 over both the 20 ms
    // budget and 1.5× the quickest frames') turn the plots to half rate, then antialias=auto
    // off; the picture keeps drawing. Frames on time, or a display that is slow but steady
    // (33 ms), change nothing; a forced antialias=on is never changed.
    // Runs the rule twice over three windows of `kind` frames from a fresh start.
    const adaptWith = (aa, kind) => page.evaluate(([aa, kind]) => {
      const a = document.querySelector('cck-lab').app;
      const root = document.querySelector('cck-lab');
      a.cfg.antialias = aa; a.antialiasFor = null; a.lateWindow = null; a.plotEvery = 1;
      root.removeAttribute('data-antialias'); root.removeAttribute('data-plot-rate'); a.backendEl.title = '';
      a.renderer.set_antialiasing(true);
      const interval = (i) => (kind === 'late' ? (i % 5 === 0 ? 50 : 16.7) : kind === 'steady' ? 33.3 : 16.7);
      const windows = () => { for (let i = 0; i < 3 * a.lateWindowFrames; i++) a.adaptToLateFrames(interval(i), 1); };
      windows();
      const first = { samples: a.renderer.samples(), plotEvery: a.plotEvery, attr: root.getAttribute('data-antialias'), title: a.backendEl.title };
      windows();
      return { first, second: { samples: a.renderer.samples(), plotEvery: a.plotEvery, rate: root.getAttribute('data-plot-rate'), title: a.backendEl.title } };
    }, [aa, kind]);
    const onTime = await adaptWith('auto', 'ontime');
    check(onTime.second.samples === 4 && onTime.second.plotEvery === 1, `frames on time change nothing (${JSON.stringify(onTime.second)})`);
    const steady = await adaptWith('auto', 'steady');
    check(steady.second.samples === 4 && steady.second.plotEvery === 1, `a steady 30 Hz display changes nothing (${JSON.stringify(steady.second)})`);
    const lateAuto = await adaptWith('auto', 'late');
    check(lateAuto.first.samples === 4 && lateAuto.first.plotEvery === 2 && /plots at half rate: frames came 50 ms apart \(p95\)/.test(lateAuto.first.title),
      `late frames turn the plots to half rate first, and the badge says why (${JSON.stringify(lateAuto.first)})`);
    check(lateAuto.second.samples === 1 && lateAuto.second.rate === 'half' && /antialiasing off: with it/.test(lateAuto.second.title)
      && await page.getAttribute('cck-lab', 'data-antialias') === 'off-late-frames', `then the antialiasing off (${JSON.stringify(lateAuto.second)})`);
    const forced = await adaptWith('on', 'late');
    check(forced.second.samples === 4 && forced.second.plotEvery === 2, `antialias=on keeps it whatever the frames (${JSON.stringify(forced.second)})`);
    const drawn0 = await page.evaluate(() => document.querySelector('cck-lab').app.framesDrawn);
    await page.waitForFunction((d) => document.querySelector('cck-lab').app.framesDrawn > d + 5, drawn0, { timeout: LONG });
    check(true, 'the picture keeps drawing');
    await page.evaluate(() => { const a = document.querySelector('cck-lab').app; a.cfg.antialias = 'on'; a.renderer.set_antialiasing(true); a.plotEvery = 1; });

    // The legend names both arrows with their units.
    const legend = await page.locator('[data-testid=scene-legend]');
    check(await legend.isVisible(), 'no legend over the scene');
    const lt = await legend.textContent();
    log('legend', lt);
    const num = '-?\\d+\\.\\d+(e[+-]\\d+)? N';
    check(new RegExp(`F filtered force.*${num}`).test(lt) && new RegExp(`u command.*${num}`).test(lt) && /torsional spring/.test(lt), `legend lacks F, u (N) or the spring: ${lt}`);

    // Pause: the HUD says so instead of a decaying real-time factor.
    await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(false));
    await page.waitForTimeout(1200);
    const hud = await page.textContent('.cck-hud');
    log('HUD after pause', hud);
    check(/paused/.test(hud) && !/× real time/.test(hud), `HUD after pause: ${hud}`);

    // The tip 3 cm into the left wall (x_left = −0.2 m): the pad at tip height is pushed in
    // 3 cm, the contact force k_w·0.03 = 0.3 N is shown next to the tip.
    await page.evaluate(() => document.querySelector('cck-lab').app.lab.set_state([0, Math.asin(0.23 / 0.5), 0, 0, 0]));
    const s = await summary(page);
    log('walls', JSON.stringify(s.walls), 'tip', s.tip);
    check(s.walls.length === 2, `walls drawn: ${s.walls.length}`);
    const [wl, wr] = s.walls;
    check(wl.y0 <= s.tip[1] && s.tip[1] <= wl.y1, `left wall drawn at y ${wl.y0}..${wl.y1} m, the tip is at ${s.tip[1]} m`);
    check(wl.y0 > s.pivot_y && wr.y0 > s.pivot_y, `a wall reaches down to the cart (y0 ${wl.y0}, pivot ${s.pivot_y})`);
    check(Math.abs(wl.compression - 0.03) < 1e-3 && Math.abs(wl.force - 0.3) < 1e-3 && wr.compression === 0, `compression ${wl.compression} m, force ${wl.force} N`);
    check(s.torsion_spring === true, 'the torsional spring is not drawn in walls-spring');
    const cf = page.locator('[data-testid=contact-force]');
    check(await cf.isVisible(), 'contact force not shown while the tip presses');
    const force = Number(await cf.getAttribute('data-force'));
    log('contact force', await cf.textContent());
    check(Math.abs(force - 0.3) < 1e-3, `contact force shows ${force} N, want 0.3 N`);
    const ruler = (await page.getAttribute('[data-testid=scene-ruler]', 'data-labels')).split(' ').map(Number);
    log('ruler', ruler);
    check(ruler.length >= 3 && ruler.includes(0), `ruler labels: ${ruler}`);
    await page.locator('.cck-stage').screenshot({ path: join(ART, `scene-contact-${BACKEND}.png`) });

    // A pole hanging down (θ = 3 rad) is drawn lying on the ground, not through it.
    await page.evaluate(() => document.querySelector('cck-lab').app.lab.set_state([0, 3, 0, 0, 0]));
    const down = await summary(page);
    check(down.tip[1] >= -1e-4, `fallen pole drawn through the floor: tip y ${down.tip[1]}`);
    check(await cf.isHidden(), 'contact force shown without contact');
    // A diverged run: the scene says so.
    await page.evaluate(() => { const lab = document.querySelector('cck-lab').app.lab; lab.set_state([2e4, 1, 0, 0, 0]); lab.advance(1); });
    await page.waitForSelector('[data-testid=scene-diverged]', { state: 'visible', timeout: LONG });
    const dv = await summary(page);
    check(dv.diverged && dv.tip[1] >= -1e-4, `diverged: ${JSON.stringify({ d: dv.diverged, tip: dv.tip })}`);
    check(/diverged/.test(await page.textContent('.cck-hud')), 'the HUD does not say diverged');
    await page.evaluate(() => document.querySelector('cck-lab').app.reset());
    await page.waitForSelector('[data-testid=scene-diverged]', { state: 'hidden', timeout: LONG });
    log('fallen and diverged poles stay above the floor');

    // The tip's trail, and none where the reader asks for reduced motion.
    await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(true));
    await page.waitForTimeout(600);
    const withTrail = (await summary(page)).trail_points;
    await page.emulateMedia({ reducedMotion: 'reduce' });
    const reduced = (await summary(page)).trail_points;
    await page.emulateMedia({ reducedMotion: 'no-preference' });
    log(`trail points ${withTrail}, with reduced motion ${reduced}`);
    check(withTrail > 10 && reduced === 0, `trail: ${withTrail} points, ${reduced} under reduced motion`);

    // Plots: every plot canvas is labelled and lists its series and units.
    await page.waitForTimeout(500);
    const plots = await page.$$eval('canvas.cck-plot', (cs) => cs.map((c) => ({ label: c.getAttribute('aria-label'), series: c.getAttribute('data-series'), units: c.getAttribute('data-units'), axes: c.getAttribute('data-axes') })));
    log('plots', JSON.stringify(plots));
    check(plots.length >= 5 && plots.every((p) => p.label && p.series && p.units && p.axes), `unlabelled plots: ${JSON.stringify(plots)}`);
    const units = plots.map((p) => `${p.series}:${p.units}`);
    for (const want of ['x θ:m rad', 'F u:N N']) check(units.includes(want), `no plot with ${want}: ${units}`);

    // A new controller: J restarts at 0 and the plots mark the change.
    const j0 = await page.evaluate(async () => {
      const a = document.querySelector('cck-lab').app; a.setPlaying(true);
      await new Promise((r) => setTimeout(r, 1000)); a.setPlaying(false); return a.lab.state()[7];
    });
    // A retrain that takes over the running (paused) simulation, as a slider does: a preset
    // or an import restarts the run instead, which clears the history.
    const v0 = await version(page);
    await page.evaluate(() => { const i = document.querySelector('cck-lab').app.inputs.dilation.input; i.value = '1.3'; i.dispatchEvent(new Event('input', { bubbles: true })); });
    await waitVersionAbove(page, v0, 'ε = 1.3');
    const after = await page.evaluate(() => { const a = document.querySelector('cck-lab').app; return { j: a.lab.state()[7], t: a.lab.state()[0], changes: a.lab.controller_changes() }; });
    log(`J before ${j0}, after the new controller ${after.j}; changes at ${after.changes}`);
    check(j0 > 0 && after.j === 0, `J did not restart: ${j0} → ${after.j}`);
    check(after.changes.some((c) => Math.abs(c - after.t) < 1e-9), `no controller change at t = ${after.t}: ${after.changes}`);
    await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(true));
    await page.waitForFunction(() => document.querySelector('canvas.cck-plot')?.getAttribute('data-marks')?.length > 0, null, { timeout: LONG });
    log('marks', await page.getAttribute('canvas.cck-plot', 'data-marks'));

    // Screenshots of the lab at three widths.
    // Screenshots of the lab at its defaults, three seconds into the seeded run.
    await page.close();
    const shot = await ctx.newPage();
    shot.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    shot.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    await shot.emulateMedia({ colorScheme: 'dark' }); // the dark theme's pictures (shell.mjs takes the light one's)
    await shot.goto(`${BASE}index.html`, { waitUntil: 'load' });
    await waitVersionAbove(shot, 0, 'the default controller');
    await shot.evaluate(() => document.querySelector('cck-lab').app.reset());
    await shot.waitForTimeout(3000);
    for (const width of [1360, 640, 390]) {
      await shot.setViewportSize({ width, height: width < 700 ? 1400 : 1000 });
      await shot.waitForTimeout(1200);
      const path = process.env.DOCS_SHOTS === '1' && BACKEND === 'webgpu' ? join('docs', width === 1360 ? 'screenshot.png' : `screenshot-${width}.png`) : join(ART, `lab-${width}-${BACKEND}.png`);
      await shot.screenshot({ path, fullPage: true });
      log('screenshot', path);
    }
    check(errors.length === 0, `console errors:\n${errors.join('\n')}`);
    log('ok');
  });
}

main().catch((e) => { console.error(`[scene ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
