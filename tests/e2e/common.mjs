// What the browser tests share: Chromium's flags (as root, headless, no background network
// extras; SwiftShader WebGPU for BACKEND=webgpu) and a PNG decoder for pixel checks.
import { inflateSync } from 'node:zlib';
import { mkdtempSync, mkdirSync, rmSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

export function chromiumArgs(backend) {
  const args = ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--no-first-run', '--disable-quic', '--disable-dev-shm-usage', '--hide-scrollbars'];
  if (backend === 'webgpu') args.push('--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=swiftshader', '--use-angle=swiftshader');
  return args;
}

// What a browser test script reads from its environment (BASE_URL, BACKEND, ARTIFACTS, made if
// missing), the backend badge it expects, a generous timeout for SwiftShader on a busy 2-core
// machine, and `log`, `check` (throws `what` when not `ok`, logs it when it holds) under the
// script's `name`.
export function testEnv(name) {
  const BACKEND = process.env.BACKEND ?? 'webgpu';
  const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
  mkdirSync(ART, { recursive: true });
  const log = (...a) => console.log(`[${name} ${BACKEND}]`, ...a);
  const check = (ok, what) => { if (!ok) throw new Error(what); log('ok:', what); };
  return { BASE: process.env.BASE_URL ?? 'http://127.0.0.1:8080/', BACKEND, EXPECT: BACKEND === 'webgpu' ? 'WebGPU' : 'WebGL2', ART, LONG: 240_000, log, check };
}

// Runs `body({ ctx, page, errors })` in a fresh headless Chromium profile (the flags above for
// `backend`), removed afterwards; `errors` collects the first page's uncaught errors and, with
// `consoleErrors`, its console errors.
export async function inFreshBrowser(chromium, backend, body, { viewport = { width: 1360, height: 900 }, consoleErrors = true } = {}) {
  const dir = mkdtempSync(join(tmpdir(), 'cck-e2e-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: chromiumArgs(backend), viewport });
  const errors = [];
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    page.on('pageerror', (e) => errors.push(`pageerror: ${e.message}`));
    if (consoleErrors) page.on('console', (m) => { if (m.type() === 'error') errors.push(`console: ${m.text()}`); });
    return await body({ ctx, page, errors });
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

// For the benchmarks: opens BASE's index.html (or `path`; `init` runs before the page's scripts) in a fresh headless Chromium (the flags above for
// `backend`, then `extra`) and waits for the page's first model. Returns the page and close().
export async function openLab(chromium, base, { backend = 'webgpu', extra = [], viewport = { width: 1200, height: 800 }, path = 'index.html', init = null } = {}) {
  const dir = mkdtempSync(join(tmpdir(), 'cck-bench-'));
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args: [...extra, ...chromiumArgs(backend)], viewport });
  const close = async () => { await ctx.close(); rmSync(dir, { recursive: true, force: true }); };
  try {
    const page = ctx.pages()[0] ?? await ctx.newPage();
    if (init) await page.addInitScript(init);
    await page.goto(`${base}${path}`, { waitUntil: 'load' });
    await page.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: 300000 });
    return { page, close };
  } catch (e) { await close(); throw e; }
}

// Minimal PNG decoder (8-bit RGB/RGBA, non-interlaced): enough for screenshots.
export function decodePng(buf) {
  let pos = 8, w = 0, h = 0, ct = 0; const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos); const type = buf.toString('ascii', pos + 4, pos + 8);
    const data = buf.subarray(pos + 8, pos + 8 + len);
    if (type === 'IHDR') { w = data.readUInt32BE(0); h = data.readUInt32BE(4); ct = data[9]; if (data[8] !== 8 || data[12] !== 0) throw new Error('unsupported PNG'); }
    else if (type === 'IDAT') idat.push(data);
    else if (type === 'IEND') break;
    pos += 12 + len;
  }
  const bpp = ct === 6 ? 4 : ct === 2 ? 3 : (() => { throw new Error(`PNG colour type ${ct}`); })();
  const raw = inflateSync(Buffer.concat(idat)); const stride = w * bpp; const out = Buffer.alloc(h * stride);
  for (let y = 0; y < h; y++) {
    const f = raw[y * (stride + 1)]; const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= bpp ? out[y * stride + x - bpp] : 0; const b = y > 0 ? out[(y - 1) * stride + x] : 0;
      const c = x >= bpp && y > 0 ? out[(y - 1) * stride + x - bpp] : 0; let v = line[x];
      if (f === 1) v += a; else if (f === 2) v += b; else if (f === 3) v += (a + b) >> 1;
      else if (f === 4) { const p = a + b - c; const pa = Math.abs(p - a), pb = Math.abs(p - b), pc = Math.abs(p - c); v += pa <= pb && pa <= pc ? a : pb <= pc ? b : c; }
      out[y * stride + x] = v & 255;
    }
  }
  return { w, h, bpp, px: out };
}
