// The page's shell in headless Chromium: layout at a phone's and a documentation column's width,
// the lab's styles kept inside the element, themes (the scene's and the plots' pixels in both,
// switched at runtime on the same graphics device, kept after a device loss; the HUD and the
// scene's labels readable),
// focus, tooltips, the embed page's keys, and labs that pause out of view. `cargo xtask test`
// serves web/ and runs it with BACKEND=webgpu and BACKEND=webgl2.
// It leaves screenshots of the lab at 1360, 640 and 390 px, and of the light theme at 1360 and
// 390 px, in ARTIFACTS (docs/ holds copies; DOCS_SHOTS=1 with BACKEND=webgpu writes the light
// ones there: docs/screenshot-light.png, docs/screenshot-light-390.png).
// Env: BASE_URL (http://127.0.0.1:PORT/), CHROMIUM, BACKEND, ARTIFACTS, DOCS_SHOTS.
import { chromium } from 'playwright-core';
import { join } from 'node:path';
import { decodePng, inFreshBrowser, testEnv } from './common.mjs';

const { BASE, BACKEND, EXPECT, ART, LONG, log, check } = testEnv('shell');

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

// The most common colour of a screenshot's rows [y0, y1) (fractions of its height), as [r, g, b]:
// a picture's background.
function modeColour(png, y0 = 0, y1 = 1) {
  const counts = new Map();
  for (let y = Math.floor(y0 * png.h); y < Math.floor(y1 * png.h); y += 2) {
    for (let x = 0; x < png.w; x += 2) {
      const o = (y * png.w + x) * png.bpp;
      const k = (png.px[o] << 16) | (png.px[o + 1] << 8) | png.px[o + 2];
      counts.set(k, (counts.get(k) ?? 0) + 1);
    }
  }
  const [k] = [...counts].reduce((a, b) => (b[1] > a[1] ? b : a));
  return [k >> 16, (k >> 8) & 255, k & 255];
}
const hexRgb = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
const near = (a, b, tol = 4) => a.every((v, i) => Math.abs(v - b[i]) <= tol);
const luma = ([r, g, b]) => 0.2126 * r + 0.7152 * g + 0.0722 * b;
// WCAG 2.1 contrast ratio of two colours (0–255 RGB).
function contrast(a, b) {
  const lum = (c) => c.map((v) => { v /= 255; return v <= 0.04045 ? v / 12.92 : ((v + 0.055) / 1.055) ** 2.4; })
    .reduce((s, v, i) => s + v * [0.2126, 0.7152, 0.0722][i], 0);
  const [la, lb] = [lum(a), lum(b)];
  return (Math.max(la, lb) + 0.05) / (Math.min(la, lb) + 0.05);
}
// A CSS colour "rgb(…)"/"rgba(…)" composited over the opaque `under` ([r, g, b]).
function over(css, under) {
  const [r, g, b, a = 1] = css.match(/[\d.]+/g).map(Number);
  return [r, g, b].map((v, i) => v * a + under[i] * (1 - a));
}

// The first lab of the page in the theme `want` ('light' or 'dark'): its data-scene-theme and
// renderer palette, the scene's background above the ground and the first plot's background
// (screenshots of the canvases: light bright, dark dark, each the theme's colour exactly), the
// HUD, the legend and the ruler's numbers readable on the picture (contrast ≥ 4.5), the legend's
// swatches in the picture's colours. Waits (up to 10 s) for the redraw after a switch.
async function checkTheme(page, want, what) {
  const palettes = await page.evaluate(async () => {
    const { scene_palette } = await import('./pkg/cck_lab.js');
    const { PLOT_THEMES } = await import('./js/plots.js');
    return Object.fromEntries(['light', 'dark'].map((t) => [t, { scene: JSON.parse(scene_palette(t)), plot: PLOT_THEMES[t] }]));
  });
  const pal = palettes[want];
  let got;
  for (let i = 0; i < 50; i++) {
    const attrs = await page.evaluate(() => { const l = document.querySelector('cck-lab'); return { theme: l.getAttribute('data-scene-theme'), renderer: l.app.renderer?.theme() }; });
    const scene = modeColour(decodePng(await page.locator('.cck-canvas').first().screenshot()), 0, 0.6);
    const plot = modeColour(decodePng(await page.locator('.cck-plot').first().screenshot()));
    got = { ...attrs, scene, plot };
    if (attrs.theme === want && attrs.renderer === want && near(scene, hexRgb(pal.scene.sky)) && near(plot, hexRgb(pal.plot.bg))) break;
    await page.waitForTimeout(200);
  }
  log(what, JSON.stringify(got));
  check(got.theme === want && got.renderer === want, `${what}: the lab is marked data-scene-theme=${want} and its renderer draws in the ${want} palette (${got.theme}, ${got.renderer})`);
  check(near(got.scene, hexRgb(pal.scene.sky)) && (want === 'light' ? luma(got.scene) > 200 : luma(got.scene) < 50),
    `${what}: the scene's background is the ${want} sky ${pal.scene.sky} (rgb ${got.scene})`);
  check(near(got.plot, hexRgb(pal.plot.bg)) && (want === 'light' ? luma(got.plot) > 200 : luma(got.plot) < 50),
    `${what}: the plot's background is the ${want} one ${pal.plot.bg} (rgb ${got.plot})`);
  const css = await page.evaluate(() => {
    const st = (q) => { const e = document.querySelector(q); const c = e && getComputedStyle(e); return c && { color: c.color, bg: c.backgroundColor }; };
    const swatch = document.querySelector('[data-testid=scene-legend] span');
    return { hud: st('.cck-hud'), legend: st('[data-testid=scene-legend]'), ruler: st('[data-testid=scene-ruler] span'), swatch: swatch && getComputedStyle(swatch).backgroundColor };
  });
  const sky = hexRgb(pal.scene.sky), ground = hexRgb(pal.scene.ground);
  const hud = contrast(over(css.hud.color, sky), over(css.hud.bg, sky));
  const legend = contrast(over(css.legend.color, sky), over(css.legend.bg, sky));
  const ruler = contrast(over(css.ruler.color, ground), ground);
  check(hud >= 4.5 && legend >= 4.5 && ruler >= 4.5,
    `${what}: the HUD, the legend and the ruler's numbers are readable on the picture (contrast ${hud.toFixed(1)}, ${legend.toFixed(1)}, ${ruler.toFixed(1)})`);
  check(near(over(css.swatch, sky), hexRgb(pal.scene.arrow_f), 1), `${what}: the legend's F swatch is the picture's F arrow colour ${pal.scene.arrow_f} (${css.swatch})`);
}

async function main() {
  await inFreshBrowser(chromium, BACKEND, async ({ ctx, page, errors }) => {
    for (const [name, body] of Object.entries(PAGES)) await ctx.route(`${BASE}${name}`, (r) => r.fulfill({ contentType: 'text/html', body }));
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
    // The scene and the plots follow the theme, switched at runtime on the same renderer: by
    // prefers-color-scheme, then by the element's theme attribute either way.
    check(await page.textContent('[data-testid=backend]') === EXPECT, `the picture is drawn with ${EXPECT}`);
    await page.evaluate(() => { window.firstRenderer = document.querySelector('cck-lab').app.renderer; });
    await checkTheme(page, 'dark', 'prefers-color-scheme: dark');
    await page.emulateMedia({ colorScheme: 'light' });
    await checkTheme(page, 'light', 'switched to prefers-color-scheme: light');
    await page.evaluate(() => document.querySelector('cck-lab').setAttribute('theme', 'dark'));
    await checkTheme(page, 'dark', 'theme="dark" set on the element under a light preference');
    await page.emulateMedia({ colorScheme: 'dark' });
    await page.evaluate(() => document.querySelector('cck-lab').setAttribute('theme', 'light'));
    await checkTheme(page, 'light', 'theme="light" set on the element under a dark preference');
    await page.evaluate(() => document.querySelector('cck-lab').removeAttribute('theme'));
    await checkTheme(page, 'dark', 'the attribute removed: the dark preference again');
    const same = await page.evaluate(() => { const l = document.querySelector('cck-lab'); return { same: l.app.renderer === window.firstRenderer, recoveries: l.getAttribute('data-render-recoveries') }; });
    check(same.same && same.recoveries === null, `the theme switches kept the renderer and its device (same object: ${same.same}, recoveries: ${same.recoveries})`);
    // The light theme's screenshots, from the seeded start.
    await page.emulateMedia({ colorScheme: 'light' });
    await page.evaluate(() => { document.activeElement?.blur(); document.querySelector('cck-lab').app.reset(); }); // no focus ring in the pictures
    await page.waitForTimeout(3000);
    for (const width of [1360, 390]) {
      await page.setViewportSize({ width, height: width < 700 ? 1400 : 1000 });
      await page.waitForTimeout(1200);
      const name = width === 1360 ? 'screenshot-light.png' : `screenshot-light-${width}.png`;
      const path = process.env.DOCS_SHOTS === '1' && BACKEND === 'webgpu' ? join('docs', name) : join(ART, `lab-light-${width}-${BACKEND}.png`);
      await page.screenshot({ path, fullPage: true });
      log('screenshot', path);
    }
    await checkTheme(page, 'light', 'the light theme at 390 px');
    // A renderer made after a lost device draws in the theme too (the test build's hook).
    await page.evaluate(() => document.querySelector('cck-lab').app.debugLoseDevice());
    await page.waitForFunction(() => Number(document.querySelector('cck-lab').getAttribute('data-render-recoveries')) >= 1, null, { timeout: LONG, polling: 100 });
    await page.evaluate(() => { const a = document.querySelector('cck-lab').app; a.reset(); a.setPlaying(true); });
    await checkTheme(page, 'light', 'the renderer made after a device loss');
    await page.emulateMedia({ colorScheme: null });
    await page.setViewportSize({ width: 1360, height: 900 });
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
  }, { viewport: { width: 390, height: 844 } });
}

main().catch((e) => { console.error(`[shell ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
