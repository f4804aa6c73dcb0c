// What the browser tests share: Chromium's flags (as root, headless, no background network
// extras; SwiftShader WebGPU for BACKEND=webgpu) and a PNG decoder for pixel checks.
import { inflateSync } from 'node:zlib';

export function chromiumArgs(backend) {
  const args = ['--no-sandbox', '--disable-background-networking', '--disable-component-update', '--disable-sync',
    '--no-first-run', '--disable-quic', '--disable-dev-shm-usage', '--hide-scrollbars'];
  if (backend === 'webgpu') args.push('--enable-unsafe-webgpu', '--enable-features=Vulkan', '--use-vulkan=swiftshader', '--use-angle=swiftshader');
  return args;
}

// For the benchmarks: opens BASE's index.html (or `path`; `init` runs before the page's scripts) in a fresh headless Chromium (the flags above for
// `backend`, then `extra`) and waits for the page's first model. Returns the page and close().
export async function openLab(chromium, base, { backend = 'webgpu', extra = [], viewport = { width: 1200, height: 800 }, path = 'index.html', init = null } = {}) {
  const { mkdtempSync, rmSync } = await import('node:fs');
  const { tmpdir } = await import('node:os');
  const { join } = await import('node:path');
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
