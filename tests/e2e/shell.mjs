// The page's shell in headless Chromium: layout at a phone's and a documentation column's width,
// the lab's styles kept inside the element, themes, focus, tooltips, the embed page's keys, and
// labs that pause out of view. `cargo xtask test` serves web/ and runs it (BACKEND=webgpu).
// It leaves screenshots of the lab at 1360, 640 and 390 px in ARTIFACTS (docs/ holds copies).
// Env: BASE_URL (http://127.0.0.1:PORT/), CHROMIUM, BACKEND, ARTIFACTS.
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync, mkdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';
import { chromiumArgs } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const BACKEND = process.env.BACKEND ?? 'webgpu';
const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
const LONG = 240_000;
mkdirSync(ART, { recursive: true });

function log(...a) { console.log(`[shell ${BACKEND}]`, ...a); }
function check(ok, what) { if (!ok) throw new Error(what); log('ok:', what); }

// Host pages served from the page's folder (relative URLs to cck-lab.js), with no lab styles.
const HOST_STYLE = 'body { margin: 0; background: rgb(250, 240, 230); color: rgb(10, 20, 30); font: 17px/1.5 Georgia, serif; }'
  + ' a { color: rgb(0, 100, 0); } button { background: rgb(200, 0, 0); font: 15px serif; } .col { max-width: 620px; margin: 0 auto; padding: 0 10px; }'
  + ' .pair { display: grid; grid-template-columns: repeat(auto-fit, minmax(min(100%, 280px), 1fr)); gap: 12px; }';
const host = (body) => `<!doctype html><html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,"><style>${HOST_STYLE}</style><script type="module" src="cck-lab.js"></script></head><body>${body}</body></html>`;
const PAGES = {
  'shell-column.html': host(`<div class="col"><p>A documentation column. <a href="#x">a link</a> <button type="button" id="host-button">host</button></p>
<cck-lab compact N="10000" seed="1"></cck-lab>
<div class="pair"><cck-lab compact N="10000" seed="2"></cck-lab><cck-lab compact N="10000" seed="3"></cck-lab></div>
<cck-lab N="10000" seed="4"></cck-lab></div>`),
  'shell-scroll.html': host(`<div class="col"><cck-lab compact N="10000" seed="1"></cck-lab><div style="height: 1600px"></div>
<cck-lab compact N="10000" seed="2"></cck-lab><div style="height: 1600px"></div>
<cck-lab compact N="10000" seed="3"></cck-lab><div style="height: 400px"></div></div>`),
};

const allTrained = () => [...document.querySelectorAll('cck-lab')].every((l) => Number(l.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1);
async function waitTrained(page) { await page.waitForFunction(allTrained, null, { timeout: LONG, polling: 200 }); }

// Nothing wider than the window: the page does not scroll sideways, and each lab's stage,
// canvas and plots fit inside the lab's box and the window.
async function checkFits(page, what) {
  const r = await page.evaluate(() => {
    const labs = [...document.querySelectorAll('cck-lab')].map((l) => {
      const box = l.getBoundingClientRect();
      const parts = [...l.querySelectorAll('.cck-stage, .cck-canvas, .cck-plot, .cck-controls, .cck-search')].map((e) => e.getBoundingClientRect())
        .filter((b) => b.width > 0);
      return { box: [box.left, box.right], worst: Math.max(0, ...parts.map((b) => Math.max(box.left - b.left, b.right - box.right))), right: Math.max(0, ...parts.map((b) => b.right)) };
    });
    const c = document.querySelector('.cck-canvas')?.getBoundingClientRect();
    const s = document.querySelector('.cck-stage')?.getBoundingClientRect();
    return { scrollWidth: document.scrollingElement.scrollWidth, innerWidth, labs, canvas: c && [c.width, c.height], stage: s && [s.width, s.height] };
  });
  log(what, JSON.stringify(r));
  check(r.scrollWidth <= r.innerWidth, `${what}: no sideways scroll (scrollWidth ${r.scrollWidth} ≤ ${r.innerWidth})`);
  for (const [i, l] of r.labs.entries()) {
    check(l.worst <= 1.5 && l.right <= r.innerWidth + 0.5, `${what}: lab ${i}'s stage, canvas and plots fit in it (overhang ${l.worst.toFixed(1)} px)`);
  }
  check(Math.abs(r.canvas[0] - (r.stage[0] - 2)) <= 1.5 && Math.abs(r.canvas[1] - (r.stage[1] - 2)) <= 1.5, `${what}: the canvas fills its stage (${r.canvas} in ${r.stage})`);
}

async function main() {
  const dir = mkdtempSync(join(tmpdir(), 'cck-shell-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: chromiumArgs(BACKEND), viewport: { width: 390, height: 844 } });
  const errors = [];
  try {
    for (const [name, body] of Object.entries(PAGES)) await ctx.route(`${BASE}${name}`, (r) => r.fulfill({ contentType: 'text/html', body }));
    const page = ctx.pages()[0] ?? await ctx.newPage();
    page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    let wasmFetches = 0;
    page.on('request', (q) => { if (q.url().endsWith('.wasm')) wasmFetches++; });

    // A phone: the full lab at 390 px.
    await page.goto(`${BASE}index.html`, { waitUntil: 'load' });
    await waitTrained(page);
    await checkFits(page, 'index.html at 390 px');
    await page.emulateMedia({ colorScheme: 'dark' }); // the screenshots in the dark theme, as the scene
    for (const [w, h] of [[1360, 960], [640, 960], [390, 844]]) {
      await page.setViewportSize({ width: w, height: h });
      await page.waitForTimeout(1500);
      await page.screenshot({ path: join(ART, `lab-${w}.png`) });
    }
    await page.emulateMedia({ colorScheme: null });
    // The help opens on-screen and inside the stage (which clips what overflows it).
    await page.locator('body').press('h');
    const help = await page.evaluate(() => {
      const h = document.querySelector('.cck-help'); const b = h.getBoundingClientRect(); const s = document.querySelector('.cck-stage').getBoundingClientRect();
      return { hidden: h.hidden, b: [b.left, b.top, b.right, b.bottom], s: [s.left, s.top, s.right, s.bottom], innerWidth };
    });
    log('help', JSON.stringify(help));
    check(!help.hidden && help.b[0] >= 0 && help.b[2] <= help.innerWidth && help.b[0] >= help.s[0] && help.b[2] <= help.s[2] && help.b[1] >= help.s[1] && help.b[3] <= help.s[3] + 0.5,
      'the help opens on-screen at 390 px, inside the stage');
    await page.locator('body').press('Escape');

    // Tooltips with units for T, M, ε and N.
    const titles = await page.evaluate(() => Object.fromEntries(['slider-tau', 'slider-observables', 'slider-dilation', 'input-samples']
      .map((id) => [id, document.querySelector(`[data-testid=${id}]`)?.title ?? ''])));
    check(/seconds/.test(titles['slider-tau']) && /count/.test(titles['slider-observables']) && /units/.test(titles['slider-dilation']) && /Δt = 0\.01 s/.test(titles['input-samples']),
      `T, M, ε and N have tooltips with their units (${Object.values(titles).map((t) => t.slice(0, 28)).join(' | ')})`);

    // A long message keeps its reserved space: the plots do not move.
    await page.setViewportSize({ width: 1360, height: 900 });
    await page.waitForTimeout(300);
    const plotsTop = () => page.evaluate(() => document.querySelector('.cck-plots').getBoundingClientRect().top);
    const top0 = await plotsTop();
    await page.evaluate(() => { document.querySelector('[data-testid=model-status]').textContent = 'a long message about what went wrong and what to do about it. '.repeat(12); });
    const top1 = await plotsTop();
    check(Math.abs(top1 - top0) < 0.5, `a long status does not push the plots down (top ${top0} → ${top1})`);

    // The focus ring: Tab reaches the canvas, which then shows an outline.
    await page.reload({ waitUntil: 'load' });
    await waitTrained(page);
    let focused = '';
    for (let i = 0; i < 6 && focused !== 'sim-canvas'; i++) {
      await page.keyboard.press('Tab');
      focused = await page.evaluate(() => document.activeElement?.getAttribute('data-testid') ?? document.activeElement?.tagName);
    }
    const ring = await page.evaluate(() => { const s = getComputedStyle(document.activeElement); return [s.outlineStyle, s.outlineWidth]; });
    check(focused === 'sim-canvas' && ring[0] === 'solid' && parseFloat(ring[1]) >= 2, `the focused canvas shows a focus ring (${focused}: ${ring})`);

    // Themes: the light colours where the reader prefers light, the dark ones otherwise.
    const colours = () => page.evaluate(() => ({ body: getComputedStyle(document.body).backgroundColor, panel: getComputedStyle(document.querySelector('.cck-controls')).backgroundColor, scheme: getComputedStyle(document.querySelector('cck-lab')).colorScheme }));
    await page.emulateMedia({ colorScheme: 'light' });
    const light = await colours();
    await page.emulateMedia({ colorScheme: 'dark' });
    const dark = await colours();
    log('themes', JSON.stringify({ light, dark }));
    check(light.body === 'rgb(246, 248, 251)' && light.panel === 'rgb(255, 255, 255)' && light.scheme === 'light', 'prefers-color-scheme: light gives the light theme');
    check(dark.body === 'rgb(11, 15, 23)' && dark.panel === 'rgb(18, 26, 40)' && dark.scheme === 'dark', 'prefers-color-scheme: dark gives the dark theme');
    // Reduced motion: an attribute on the element, for the scene.
    const motion = (want) => page.waitForFunction((w) => document.querySelector('cck-lab').hasAttribute('data-reduced-motion') === w, want, { timeout: 5000 }).then(() => true, () => false);
    await page.emulateMedia({ reducedMotion: 'reduce' });
    check(await motion(true), 'prefers-reduced-motion marks the lab data-reduced-motion');
    await page.emulateMedia({ reducedMotion: 'no-preference' });
    check(await motion(false), 'no reduced-motion preference: no data-reduced-motion');

    // A 640 px window.
    await page.setViewportSize({ width: 640, height: 900 });
    await page.waitForTimeout(300);
    await checkFits(page, 'index.html at 640 px');

    // A host page: a 620 px documentation column with compact labs (one, then two side by side)
    // and a full one. The host keeps its own background, text, font, links and buttons.
    await page.setViewportSize({ width: 1200, height: 900 });
    wasmFetches = 0;
    await page.goto(`${BASE}shell-column.html`, { waitUntil: 'load' });
    await waitTrained(page);
    await checkFits(page, 'a 620 px documentation column');
    check(wasmFetches === 1, `four labs on one page fetch the wasm module once (${wasmFetches})`);
    const hostLook = await page.evaluate(() => {
      const b = getComputedStyle(document.body); const a = getComputedStyle(document.querySelector('a')); const btn = getComputedStyle(document.querySelector('#host-button'));
      return { bg: b.backgroundColor, color: b.color, font: b.fontFamily, margin: b.margin, link: a.color, button: btn.backgroundColor, buttonFont: btn.fontFamily, scheme: getComputedStyle(document.documentElement).colorScheme };
    });
    log('host', JSON.stringify(hostLook));
    check(hostLook.bg === 'rgb(250, 240, 230)' && hostLook.color === 'rgb(10, 20, 30)' && /Georgia/.test(hostLook.font) && hostLook.margin === '0px',
      "an embedding page keeps its body's background, colour and font");
    check(hostLook.link === 'rgb(0, 100, 0)' && hostLook.button === 'rgb(200, 0, 0)' && /serif/.test(hostLook.buttonFont) && hostLook.scheme === 'normal',
      'an embedding page keeps its links, buttons and colour scheme');
    const pair = await page.evaluate(() => [...document.querySelectorAll('.pair .cck-stage')].map((s) => Math.round(s.getBoundingClientRect().width)));
    check(pair.length === 2 && pair.every((w) => w < 320), `two compact labs fit side by side in the column (stages ${pair} px)`);

    // embed.html: the two columns stay aligned when one status wraps further; h opens the first
    // lab's help with no lab focused.
    await page.goto(`${BASE}embed.html`, { waitUntil: 'load' });
    await waitTrained(page);
    await page.evaluate(() => { document.querySelector('cck-lab [data-testid=model-status]').textContent = 'a status that wraps over several lines, longer than the other column’s. '.repeat(3); });
    const tops = await page.evaluate(() => [...document.querySelectorAll('.cck-plots')].map((p) => Math.round(p.getBoundingClientRect().top)));
    check(tops.length === 2 && tops[0] === tops[1], `embed.html's two columns stay aligned (plots at ${tops})`);
    await page.evaluate(() => document.activeElement?.blur());
    await page.keyboard.press('h');
    const embedHelp = await page.evaluate(() => [...document.querySelectorAll('.cck-help')].map((h) => !h.hidden));
    check(embedHelp[0] === true && embedHelp[1] === false, `h on embed.html opens the first lab's help with no lab focused (${embedHelp})`);
    await page.keyboard.press('Escape');
    check(await page.evaluate(() => document.querySelector('.cck-help').hidden), 'Escape closes it');

    // Labs out of view pause (simulation and drawing) and resume when scrolled in.
    await page.setViewportSize({ width: 800, height: 800 });
    await page.goto(`${BASE}shell-scroll.html`, { waitUntil: 'load' });
    await waitTrained(page);
    const steps = () => page.evaluate(() => [...document.querySelectorAll('cck-lab')].map((l) => ({ steps: l.app.reliability().simSteps, frames: l.app.reliability().framesDrawn, off: l.hasAttribute('data-offscreen'), t: l.app.lab.t() })));
    await page.waitForTimeout(500);
    const a0 = await steps(); await page.waitForTimeout(1500); const a1 = await steps();
    log('at the top', JSON.stringify(a0), JSON.stringify(a1));
    check(!a1[0].off && a1[0].steps > a0[0].steps, 'the lab in view runs');
    check(a1[2].off && a1[2].steps === a0[2].steps && a1[1].steps === a0[1].steps, 'the labs out of view are paused (their simulated time stands still)');
    check(a1[2].frames >= 1 && a1[2].frames === a0[2].frames && a1[1].frames === a0[1].frames, `the labs out of view drew their first picture, then stopped drawing (frames ${a0[2].frames} → ${a1[2].frames})`);
    await page.evaluate(() => document.querySelectorAll('cck-lab')[2].scrollIntoView());
    await page.waitForTimeout(500);
    const b0 = await steps(); await page.waitForTimeout(1500); const b1 = await steps();
    log('scrolled down', JSON.stringify(b0), JSON.stringify(b1));
    check(!b1[2].off && b1[2].steps > b0[2].steps, 'the last lab, scrolled into view, resumes');
    check(b1[0].off && b1[0].steps === b0[0].steps, 'the first lab, scrolled out of view, pauses');
    check(b1[2].t - b0[2].t < 2.5, `the resumed lab goes on from where it stopped (no catch-up jump: ${(b1[2].t - b0[2].t).toFixed(2)} s in 1.5 s)`);

    if (errors.length) throw new Error(`console errors:\n${errors.join('\n')}`);
    log('PASS');
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e) => { console.error(`[shell ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
