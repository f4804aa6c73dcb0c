// End-to-end test of dist/ (`cargo xtask dist`) as a plain static host serves it: python3's
// http.server, which sends no COOP/COEP, no CSP and no precompressed files, with the site under
// a sub-path (/some/path/). In headless Chromium (playwright-core) with an 800 × 900 window it
// opens the lab (index.html), embed.html and every book page that holds a <cck-lab>, and checks
// on each: every element trains or loads its model (data-model-version ≥ 1, "LQR ok") and draws
// (frames drawn, a canvas that is not blank), no console errors or failed requests, no request
// outside the sub-path (relative URLs only), the page not cross-origin isolated (so the one-worker
// k-means path is the one tested), and nothing wider than the window.
// Env: DIST (the folder, default dist), CHROMIUM, ARTIFACTS (screenshots of failures).
import { chromium } from 'playwright-core';
import { spawn } from 'node:child_process';
import { mkdtempSync, mkdirSync, readdirSync, readFileSync, rmSync, symlinkSync, writeFileSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, resolve, relative } from 'node:path';
import { chromiumArgs, decodePng } from './common.mjs';

const DIST = resolve(process.env.DIST ?? 'dist');
const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
const SUB = 'some/path/';
const WIDTH = 800;
const LONG = 240_000; // SwiftShader on a busy 2-core machine: be generous.
// The book's promise: at least this many chapters hold a live lab.
const MIN_BOOK_PAGES = 6;
mkdirSync(ART, { recursive: true });

function log(...a) { console.log('[dist]', ...a); }

// The pages to check: the lab, the embedding example, and every book page with an element
// (an unescaped "<cck-lab" tag in its HTML; code examples are escaped).
function pages() {
  const out = [{ path: 'index.html', labs: 1 }, { path: 'embed.html', labs: null }];
  const walk = (dir) => {
    for (const e of readdirSync(dir, { withFileTypes: true })) {
      const p = join(dir, e.name);
      if (e.isDirectory()) walk(p);
      else if (e.name.endsWith('.html')) {
        const n = (readFileSync(p, 'utf8').match(/<cck-lab[\s>]/g) ?? []).length;
        if (n > 0) out.push({ path: relative(DIST, p), labs: n, book: true });
      }
    }
  };
  walk(join(DIST, 'book'));
  const embed = (readFileSync(join(DIST, 'embed.html'), 'utf8').match(/<cck-lab[\s>]/g) ?? []).length;
  out[1].labs = embed;
  return out;
}

// Serves a temporary root whose some/path/ is dist/ (a symlink), on a free port.
async function serve() {
  const root = mkdtempSync(join(tmpdir(), 'cck-dist-'));
  mkdirSync(join(root, 'some'));
  symlinkSync(DIST, join(root, 'some', 'path'));
  const server = spawn('python3', ['-u', '-m', 'http.server', '0', '--bind', '127.0.0.1', '--directory', root], { stdio: ['ignore', 'pipe', 'pipe'] });
  const port = await new Promise((ok, fail) => {
    let text = '';
    const timer = setTimeout(() => fail(new Error(`python3 -m http.server did not start: ${text}`)), 30_000);
    server.stdout.on('data', (d) => {
      text += d;
      const m = /port (\d+)/.exec(text);
      if (m) { clearTimeout(timer); ok(Number(m[1])); }
    });
    server.on('exit', (code) => { clearTimeout(timer); fail(new Error(`python3 -m http.server exited (${code}): ${text}`)); });
  });
  server.stderr.on('data', () => {}); // its request log
  return { base: `http://127.0.0.1:${port}/${SUB}`, stop: () => { server.kill(); rmSync(root, { recursive: true, force: true }); } };
}

// A canvas screenshot that is not one flat colour: many pixels differ from the corner's.
function notBlank(png) {
  const { w, h, bpp, px } = decodePng(png);
  const bg = [px[0], px[1], px[2]]; let diff = 0; const colours = new Set();
  for (let i = 0; i < w * h; i += 5) {
    const o = i * bpp; const d = Math.abs(px[o] - bg[0]) + Math.abs(px[o + 1] - bg[1]) + Math.abs(px[o + 2] - bg[2]);
    if (d > 40) diff++;
    colours.add((px[o] >> 4) << 8 | (px[o + 1] >> 4) << 4 | (px[o + 2] >> 4));
  }
  const frac = diff / Math.ceil(w * h / 5);
  return { ok: frac >= 0.02 && colours.size >= 4, desc: `${w}x${h}, ${(100 * frac).toFixed(1)} % non-background, ${colours.size} colours` };
}

// Every visible element's box within the window, except mdBook's sidebar (hidden off-screen
// at this width) and what sits inside a box that scrolls or clips (a code block, a table).
function overflowing(width) {
  const bad = [];
  // Whether a box between e and `top` (the page's body by default) scrolls or clips e.
  const clips = (e, top = document.body) => {
    for (let a = e.parentElement; a && a !== top && a !== document.body && a !== document.documentElement; a = a.parentElement) {
      const ox = getComputedStyle(a).overflowX;
      if (ox !== 'visible') return true;
    }
    return false;
  };
  for (const e of document.body.querySelectorAll('*')) {
    if (e.closest('#sidebar, .sidebar, #mdbook-sidebar')) continue;
    const r = e.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) continue;
    if ((r.right > width + 1 || r.left < -1) && !clips(e)) {
      bad.push(`${e.tagName.toLowerCase()}${e.className && typeof e.className === 'string' ? '.' + e.className.trim().split(/\s+/).join('.') : ''} [${Math.round(r.left)}, ${Math.round(r.right)}]`);
    }
  }
  // Each lab stays in its own box: a part wider than its column would cover its neighbour.
  for (const [i, lab] of [...document.querySelectorAll('cck-lab')].entries()) {
    const box = lab.getBoundingClientRect();
    for (const e of lab.querySelectorAll('*')) {
      const r = e.getBoundingClientRect();
      if (r.width === 0 || r.height === 0 || clips(e, lab)) continue;
      if (r.right > box.right + 1 || r.left < box.left - 1) bad.push(`lab ${i + 1}: ${e.tagName.toLowerCase()}.${String(e.className).trim().split(/\s+/).join('.')} [${Math.round(r.left)}, ${Math.round(r.right)}] outside the lab [${Math.round(box.left)}, ${Math.round(box.right)}]`);
    }
  }
  const sw = document.documentElement.scrollWidth;
  if (sw > width + 1) bad.push(`the document is ${sw} px wide`);
  return bad.slice(0, 10);
}

async function checkPage(ctx, base, { path, labs }) {
  const t0 = Date.now();
  const page = await ctx.newPage();
  const errors = [];
  page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
  page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
  page.on('requestfailed', (r) => errors.push(`request failed: ${r.url()} (${r.failure()?.errorText})`));
  page.on('response', (r) => { if (r.status() >= 400) errors.push(`HTTP ${r.status()}: ${r.url()}`); });
  page.on('request', (r) => {
    const u = r.url();
    if (/^https?:/.test(u) && !u.startsWith(base)) errors.push(`request outside ${base}: ${u}`);
  });
  try {
    await page.goto(`${base}${path}`, { waitUntil: 'load' });
    const count = await page.locator('cck-lab').count();
    if (count !== labs) throw new Error(`${count} <cck-lab> elements on the page, ${labs} in its HTML`);
    // Trained (or loaded): every element's model status has a version and says the LQR is ok.
    await page.waitForFunction(() => [...document.querySelectorAll('cck-lab')].every((l) =>
      Number(l.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1), null, { timeout: LONG, polling: 250 })
      .catch(async (e) => {
        const st = await page.$$eval('cck-lab [data-testid=model-status]', (s) => s.map((x) => `${x.getAttribute('data-model-version')}: ${x.textContent}`));
        throw new Error(`not every lab has a model: ${st.join(' | ')} (${e.message})`);
      });
    const statuses = await page.$$eval('cck-lab [data-testid=model-status]', (s) => s.map((x) => ({ text: x.textContent, failed: x.classList.contains('cck-failed') })));
    statuses.forEach((s, i) => {
      if (s.failed || !/LQR ok/.test(s.text)) throw new Error(`lab ${i + 1}: no working controller: ${s.text}`);
    });
    // Drawn: the renderer came up and presented frames, and the picture is not blank.
    await page.waitForFunction(() => [...document.querySelectorAll('cck-lab')].every((l) => l.app?.reliability().framesDrawn > 0), null, { timeout: LONG, polling: 250 })
      .catch(async (e) => {
        const b = await page.$$eval('cck-lab [data-testid=backend]', (s) => s.map((x) => x.textContent));
        throw new Error(`not every lab drew a frame (backends ${b.join(', ')}): ${e.message}`);
      });
    const backends = await page.$$eval('cck-lab [data-testid=backend]', (s) => s.map((x) => x.textContent));
    for (let i = 0; i < count; i++) {
      if (!['WebGPU', 'WebGL2'].includes(backends[i])) throw new Error(`lab ${i + 1}: no renderer (${backends[i]})`);
      const shot = await page.locator('cck-lab [data-testid=sim-canvas]').nth(i).screenshot();
      const nb = notBlank(shot);
      if (!nb.ok) {
        writeFileSync(join(ART, `dist-blank-${path.replace(/\W+/g, '_')}-${i + 1}.png`), shot);
        throw new Error(`lab ${i + 1}: the canvas looks blank (${nb.desc})`);
      }
    }
    const isolated = await page.evaluate(() => globalThis.crossOriginIsolated === true);
    if (isolated) throw new Error('the page is cross-origin isolated: the server sent COOP/COEP, so the header-free path went untested');
    await page.evaluate(() => window.scrollTo(0, 0));
    const wide = await page.evaluate(overflowing, WIDTH);
    if (wide.length) {
      writeFileSync(join(ART, `dist-wide-${path.replace(/\W+/g, '_')}.png`), await page.screenshot({ fullPage: true }));
      throw new Error(`too wide for the ${WIDTH} px window or its column: ${wide.join('; ')}`);
    }
    if (errors.length) throw new Error(errors.join('\n  '));
    log(`${path}: ${count} lab${count > 1 ? 's' : ''} trained and drawn (${backends.join(', ')}) in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
  } finally {
    await page.close();
  }
}

async function main() {
  const t0 = Date.now();
  const list = pages();
  const book = list.filter((p) => p.book);
  if (book.length < MIN_BOOK_PAGES) throw new Error(`only ${book.length} book pages hold a lab (${book.map((p) => p.path).join(', ')}); the book promises ${MIN_BOOK_PAGES}`);
  const { base, stop } = await serve();
  const dir = mkdtempSync(join(tmpdir(), 'cck-dist-chromium-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true,
    args: chromiumArgs('webgl2'), viewport: { width: WIDTH, height: 900 } });
  const failures = [];
  try {
    log(`serving ${DIST} at ${base} (python3 -m http.server: no special headers)`);
    // The book's table of contents links every chapter, relatively.
    {
      const page = await ctx.newPage();
      await page.goto(`${base}book/index.html`, { waitUntil: 'load' });
      const links = await page.$$eval('a[href]', (as) => as.map((a) => a.href));
      await page.close();
      for (const p of book) {
        if (!links.some((l) => l.split('#')[0] === `${base}${p.path}`)) failures.push(`book/index.html does not link ${p.path}`);
      }
    }
    // The labs follow the book's theme (cck-theme.js): navy (the default) is dark, light is light.
    {
      const page = await ctx.newPage();
      await page.goto(`${base}${book[0].path}`, { waitUntil: 'load' });
      const themes = async () => page.$$eval('cck-lab', (ls) => ls.map((l) => l.getAttribute('theme')));
      const dark = await themes();
      await page.evaluate(() => { const r = document.documentElement; r.classList.remove('navy'); r.classList.add('light'); });
      await page.waitForFunction(() => [...document.querySelectorAll('cck-lab')].every((l) => l.getAttribute('theme') === 'light'), null, { timeout: 5000 }).catch(() => {});
      const light = await themes();
      await page.close();
      log(`labs' themes: navy ${dark.join(',')}, light ${light.join(',')}`);
      if (!(dark.length > 0 && dark.every((t) => t === 'dark') && light.every((t) => t === 'light'))) failures.push(`the labs do not follow the book's theme (navy: ${dark}, light: ${light})`);
    }
    for (const p of list) {
      try {
        await checkPage(ctx, base, p);
      } catch (e) {
        failures.push(`${p.path}: ${e.message}`);
        log(`${p.path}: FAILED: ${e.message}`);
      }
    }
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
    stop();
  }
  if (failures.length) {
    console.error(`[dist] ${failures.length} failure(s):\n  ${failures.join('\n  ')}`);
    process.exit(1);
  }
  log(`all ${list.length} pages passed (${book.length} book pages, ${list.reduce((a, p) => a + p.labs, 0)} labs) in ${((Date.now() - t0) / 1000).toFixed(0)} s`);
}

main().catch((e) => { console.error('[dist] error:', e); process.exit(1); });
