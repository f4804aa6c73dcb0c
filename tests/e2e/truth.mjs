// Browser checks that the lab tells the truth (headless Chromium, playwright-core, as e2e.mjs):
// - each controller's closed-loop health on the true plant is shown beside the DARE's verdict
//   (data-testid closed-loop-health, data-trials, data-held): most starts held at the paper's
//   settings, few at ε = 0.1 (DARE solved, live run diverges), red at once when the run
//   diverges; the last good controller is one that holds most starts, and it runs again when a
//   later retrain fails;
// - bad URL values fall back to the defaults with a notice; T's slider starts above Δt; a
//   rejected value does not block the other sliders.
// `cargo xtask e2e` serves web/ and runs it on each backend. Env: BASE_URL, CHROMIUM, BACKEND
// (webgpu, webgl2: Chromium's flags, common.mjs; the page then draws with WebGPU or WebGL2).
import { chromium } from 'playwright-core';
import { inFreshBrowser, testEnv } from './common.mjs';

const { BASE, BACKEND, EXPECT, LONG, log, check } = testEnv('truth');

const version = (page) => page.getAttribute('[data-testid=model-status]', 'data-model-version').then(Number);
async function waitVersionAbove(page, v, what) {
  await page.waitForFunction((v) => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) > v, v, { timeout: LONG, polling: 100 })
    .catch((e) => { throw new Error(`${what}: data-model-version did not advance past ${v}: ${e.message}`); });
}
const statusText = (page) => page.textContent('[data-testid=model-status]');
const health = (page) => page.evaluate(() => {
  const e = document.querySelector('[data-testid=closed-loop-health]');
  return { trials: Number(e.getAttribute('data-trials')), held: Number(e.getAttribute('data-held')), level: e.getAttribute('data-level'),
           live: e.getAttribute('data-live'), hidden: e.hidden, text: e.textContent, colour: getComputedStyle(e).color };
});

async function setSlider(page, id, value) {
  const v0 = await version(page);
  await page.locator(`[data-testid=${id}]`).fill(String(value));
  await waitVersionAbove(page, v0, `${id} = ${value}`);
  const s = await statusText(page);
  log(`${id} = ${value} →`, s);
  return s;
}

async function main() {
  await inFreshBrowser(chromium, BACKEND, async ({ ctx, page, errors }) => {

    // The paper's settings: the DARE is solved and the controller holds most starts, in green.
    await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
    await waitVersionAbove(page, 0, 'first retrain');
    check(await page.textContent('[data-testid=backend]') === EXPECT, `the picture is drawn with ${EXPECT}`);
    check(/LQR ok/.test(await statusText(page)), `the paper's settings train: ${await statusText(page)}`);
    let h = await health(page);
    log('health', h);
    check(!h.hidden && h.trials >= 20 && h.held >= 0.75 * h.trials && h.level === 'ok', `the paper's settings hold most starts (${h.text})`);
    check(/^holds \d+ of \d+ starts \(MSE < 1\)/.test(h.text), `the health reads "holds … of … starts (MSE < 1)": ${h.text}`);
    const green = h.colour;

    // ε = 0.1: the DARE is solved ("LQR ok"), but the controller holds few starts, in red; the
    // live run diverges and the health says so at once.
    let s = await setSlider(page, 'slider-dilation', 0.1);
    check(/ε=0\.1\b/.test(s) && /LQR ok/.test(s), 'ε = 0.1 trains (the DARE is solved)');
    h = await health(page);
    check(h.held <= 0.25 * h.trials && h.level === 'few' && h.colour !== green, `ε = 0.1 holds few starts, not in green (${h.text}, ${h.colour})`);
    await page.waitForFunction(() => document.querySelector('cck-lab')?.hasAttribute('data-diverged'), null, { timeout: LONG });
    h = await health(page);
    check(h.live === 'diverged' && h.level === 'few' && /diverged/.test(h.text), `the live divergence shows in the health (${h.text})`);

    // M = 60 at ε = 0.1 has no stabilising gain: the lab goes back to the last good controller
    // (the paper's, not ε = 0.1's, which holds few starts) and restarts it.
    s = await setSlider(page, 'slider-observables', 60);
    check(/last good controller \(T=2 s · M=9 · ε=1\.1\)/.test(s), `a failed retrain keeps the last controller that holds most starts: ${s}`);
    h = await health(page);
    check(h.level === 'ok' && h.live === null, `the health is that of the controller that runs again (${h.text})`);
    const running = await page.evaluate(() => { const a = document.querySelector('cck-lab').app; return JSON.parse(a.lab.model_info()).epsilon; });
    check(running === 1.1, `the lab runs the last good controller again (ε = ${running})`);

    // At ε = 20, the slider's end, the remedies do not say "a larger ε".
    s = await setSlider(page, 'slider-dilation', 20);
    check(/fewer observables/.test(s) && !/larger ε/.test(s), `no remedy points past ε's limit: ${s}`);

    // A model file that is not JSON: plain words, with the remedy.
    {
      const v0 = await version(page);
      await page.locator('input[type=file]').setInputFiles({ name: 'typo.json', mimeType: 'application/json', buffer: Buffer.from('{bad json') });
      await waitVersionAbove(page, v0, 'import of a file that is not JSON');
      s = await statusText(page);
      log('not JSON →', s);
      check(/this file is not a model: it is not valid JSON \(line 1, column 2\); load a model exported from this lab/.test(s) && !/expected ident/.test(s), 'a bad import says in plain words what is wrong');
    }

    // "link copied" is a success, styled as one.
    await ctx.grantPermissions(['clipboard-read', 'clipboard-write'], { origin: new URL(BASE).origin });
    await page.click('button:has-text("copy link")');
    await page.waitForFunction(() => /link copied/.test(document.querySelector('.cck-banner:not([hidden])')?.textContent ?? ''), null, { timeout: LONG });
    const kind = await page.evaluate(() => { const b = [...document.querySelectorAll('.cck-banner')].find((e) => /link copied/.test(e.textContent)); return [b.classList.contains('msg-ok'), b.getAttribute('data-kind')]; });
    check(kind[0] && kind[1] === 'ok', `"link copied" has the success class msg-ok (${kind})`);

    // A search whose cell diverges: the loss cap is explained where it shows.
    await page.evaluate(() => { document.querySelector('[data-testid=search-panel]').open = true; });
    await page.fill('[data-testid=search-m]', '9');
    await page.fill('[data-testid=search-eps]', '0.1, 1.1');
    await page.fill('[data-testid=search-n]', '50000');
    await page.fill('[data-testid=search-trials]', '10');
    await page.click('[data-testid=search-start]');
    await page.waitForFunction(() => { const p = document.querySelector('[data-testid=search-panel]'); return p.getAttribute('data-state') !== 'running' && Number(p.getAttribute('data-cells-done')) === 2; }, null, { timeout: LONG, polling: 100 });
    const cap = await page.evaluate(() => { const e = document.querySelector('[data-testid=search-loss-cap]'); return { hidden: e.hidden, text: e.textContent }; });
    log('loss cap →', cap.text);
    check(!cap.hidden && /^loss 5\d{4} is the cap: one of the cell's three loss trials diverged/.test(cap.text), 'the loss cap is explained beside the heatmap');

    // Presets restart from the same seeded start, and say so; the URL holds T as shown.
    await page.evaluate(() => document.querySelector('cck-lab').app.setPlaying(false));
    const menuText = () => page.evaluate(() => { const s = document.querySelector('[data-testid=preset]'); return s.selectedOptions[0]?.textContent ?? ''; });
    const loadPreset = async (id) => {
      const v0 = await version(page);
      await page.selectOption('[data-testid=preset]', id);
      await waitVersionAbove(page, v0, `preset ${id}`);
      const r = await page.evaluate(() => { const a = document.querySelector('cck-lab').app; return { t: a.lab.t(), z: Array.from(a.lab.state()).slice(0, 5), status: a.status.textContent }; });
      log(`preset ${id} →`, r.status);
      return r;
    };
    const c = await loadPreset('C');
    await page.evaluate(() => document.querySelector('cck-lab').app.lab.advance(150));
    const d = await loadPreset('D');
    check(/restarted from the seeded start \(seed 1\)/.test(d.status), 'a preset says it restarted from the seeded start');
    check(c.t === 0 && d.t === 0 && JSON.stringify(c.z) === JSON.stringify(d.z), `presets C and D start from the same state (${c.z} / ${d.z})`);
    await page.waitForFunction(() => /preset=D/.test(location.search), null, { timeout: LONG });
    const search = await page.evaluate(() => location.search);
    check(!/\d\.\d{4,}/.test(search), `the URL's numbers are as the controls show them: ${search}`);
    // An import: the controller menu names the file, not "trained here"; a slider then trains here.
    const modelText = await page.evaluate(() => document.querySelector('cck-lab').app.lab.model_json());
    {
      const v0 = await version(page);
      await page.locator('input[type=file]').setInputFiles({ name: 'mine.json', mimeType: 'application/json', buffer: Buffer.from(modelText) });
      await waitVersionAbove(page, v0, 'import');
      const menu = await menuText();
      check(/^imported: mine\.json$/.test(menu), `after an import the controller menu names the file: "${menu}"`);
      check(/restarted from the seeded start/.test(await statusText(page)), 'an import restarts from the seeded start');
    }
    await setSlider(page, 'slider-dilation', 1.2);
    check(/^trained here/.test(await menuText()), `a slider after an import trains here: "${await menuText()}"`);
    // A search cell: its controller restarts from the seeded start and the lab scrolls into view.
    {
      const v0 = await version(page);
      const [before, inView] = await page.evaluate(async () => {
        const a = document.querySelector('cck-lab').app;
        const shown = () => { const r = a.root.querySelector('.cck-stage').getBoundingClientRect(); return r.bottom > 0 && r.top < innerHeight; };
        a.search.root.open = true;
        document.body.style.paddingBottom = '3000px'; // room to scroll the lab away at any layout
        window.scrollTo(0, document.documentElement.scrollHeight);
        await new Promise((r) => requestAnimationFrame(r));
        const was = shown();
        a.search.choose(a.search.cells.find((c) => c.e === 1.1));
        await new Promise((r) => setTimeout(r, 1500)); // the smooth scroll
        return [was, shown()];
      });
      await waitVersionAbove(page, v0, 'search cell');
      check(!before && inView, `choosing a search cell scrolls the lab into view (in view before: ${before}, after: ${inView})`);
      check(/restarted from the seeded start/.test(await statusText(page)) && /^search cell: M=9, ε=1\.1$/.test(await menuText()), `a search cell restarts from the seeded start and names itself: ${await statusText(page)} / ${await menuText()}`);
    }

    // Bad URL values fall back to the defaults with a notice, and the page trains.
    const p2 = await ctx.newPage();
    p2.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    await p2.goto(`${BASE}index.html?T=-5&M=abc&eps=0`, { waitUntil: 'load' });
    await waitVersionAbove(p2, 0, 'first retrain from a bad URL');
    const warned = await p2.getAttribute('cck-lab', 'data-warnings');
    log('bad URL →', warned);
    check(/T=-5 is outside 0\.05…10; using the default 2/.test(warned) && /M=abc is not a number; using the default 9/.test(warned) && /eps=0 is outside 0\.1…20; using the default 1\.1/.test(warned), 'bad URL values are named, with the defaults used');
    s = await statusText(p2);
    check(/^T=2 s · M=9 · ε=1\.1 .*LQR ok/.test(s), `a bad URL trains the defaults: ${s}`);
    const tauMin = Number(await p2.getAttribute('[data-testid=slider-tau]', 'min'));
    check(tauMin > 0.01, `T's slider starts above Δt (${tauMin} s)`);
    // A value outside the range is refused at once; the other sliders keep training.
    await p2.evaluate(() => document.querySelector('cck-lab').app.onSetting('tau', 0.01));
    const kept = await p2.evaluate(() => ({ tau: document.querySelector('cck-lab').app.cfg.tau, slider: document.querySelector('[data-testid=slider-tau]').value }));
    check(kept.tau === 2 && kept.slider === '2', `T = 0.01 is refused, T stays 2 (${JSON.stringify(kept)})`);
    s = await setSlider(p2, 'slider-dilation', 1.5);
    check(/^T=2 s · M=9 · ε=1\.5 .*LQR ok/.test(s), `ε trains after a refused T: ${s}`);
    s = await setSlider(p2, 'slider-tau', 0.01);
    check(/^T=0\.05 s .*LQR ok/.test(s), `T's slider at its minimum trains: ${s}`);
    await p2.close();

    if (errors.length) throw new Error(`page errors:\n${errors.join('\n')}`);
    log('PASS');
  }, { consoleErrors: false });
}

main().catch((e) => { console.error(`[truth ${BACKEND}] FAIL:`, e.message); process.exit(1); });
