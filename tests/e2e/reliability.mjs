// The page under stress and its security, in real headless Chromium (playwright-core driving
// Debian's /usr/bin/chromium); `cargo xtask test` runs it once (WebGPU) after e2e.mjs.
// Env: BASE_URL (http://127.0.0.1:PORT/), CHROMIUM, ARTIFACTS (screenshots), BACKEND (webgpu|webgl2).
// Checks, in order:
//   security  the served index.html and embed.html carry the strict CSP (header and <meta>: no
//             'unsafe-eval' or 'unsafe-inline', 'wasm-unsafe-eval' only) and the page really runs
//             under it (eval is refused); no JS file inserts HTML (innerHTML & co.); markup in URL
//             parameters and file names shows as text and creates no element; no request leaves
//             the page's origin (every request of every page, workers included, is recorded)
//   worker    killed mid-retrain (silently terminated: the watchdog notices; crashed: the 'error'
//             event): restarted, the user told, the last good controller keeps running, the job
//             retried once and a later retrain succeeds
//   storm     200 slider changes in about 4 s start only a few jobs, never more than one running
//             and one pending, and the final model is the final slider value's
//   device    WebGPU device loss (device.destroy()): the renderer is re-created and draws again
//             (pixels); a second loss with no WebGPU retries left falls back to WebGL2
//   hidden    a hidden tab pauses the simulation and a visible one resumes it
//   diverged  a run that leaves the bounds pauses, says when and which quantity left which bound,
//             and its banner's reset runs it again
//   embed     two <cck-lab> elements share no mutable state (a slider in one leaves the other's
//             config, model and status untouched); bad attributes get the URL's warnings
import { chromium } from 'playwright-core';
import { mkdtempSync, rmSync, mkdirSync, readFileSync, readdirSync } from 'node:fs';
import { tmpdir } from 'node:os';
import { join, dirname } from 'node:path';
import { fileURLToPath } from 'node:url';
import { spawnSync } from 'node:child_process';
import { chromiumArgs, decodePng } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const ORIGIN = new URL(BASE).origin;
const BACKEND = process.env.BACKEND ?? 'webgpu';
const EXPECT = BACKEND === 'webgpu' ? 'WebGPU' : 'WebGL2';
const ART = process.env.ARTIFACTS ?? 'tests/artifacts';
const WEB = join(dirname(fileURLToPath(import.meta.url)), '..', '..', 'web');
const LONG = 120_000;
mkdirSync(ART, { recursive: true });

const args = chromiumArgs(BACKEND);

const t0 = Date.now();
// A page that stops answering must end the run, not hang it. Once, in CI, after a WebGPU device
// loss, the page and Chromium's GPU process went idle and the next call into the page never
// returned (not reproduced in the runs since). So: no progress (no log line) for STALL_MS ends
// the run with STALL_EXIT, which `cargo xtask test` takes as a stalled headless browser and
// answers by running this script once more. A failed check still fails at once.
const STALL_MS = 240_000;
const STALL_EXIT = 75;
let lastLine = '(the start)';
let userDataDir = ''; // the browser's profile directory (its processes name it)
let stall;
function armStall() {
  clearTimeout(stall);
  stall = setTimeout(() => {
    console.error(`[reliability ${BACKEND}] STALLED: no progress for ${STALL_MS / 1000} s after ${lastLine}`);
    if (userDataDir) {
      spawnSync('pkill', ['-f', userDataDir]); // the stalled browser, whatever it waits on
      rmSync(userDataDir, { recursive: true, force: true });
    }
    process.exit(STALL_EXIT);
  }, STALL_MS);
  stall.unref(); // it does not keep a finished run alive
}
armStall();
function log(...a) {
  const head = `[reliability ${BACKEND} ${((Date.now() - t0) / 1000).toFixed(1)} s]`;
  console.log(head, ...a);
  lastLine = `${head} ${a.join(' ').slice(0, 200)}`;
  armStall();
}
function check(ok, what) { if (!ok) throw new Error(what); }


// The picture is not blank: many pixels differ from the corner (sky) colour, in several colours.
function checkNotBlank(png, name) {
  const { w, h, bpp, px } = decodePng(png);
  const bg = [px[0], px[1], px[2]]; let diff = 0; const colours = new Set();
  for (let i = 0; i < w * h; i += 7) {
    const o = i * bpp; const d = Math.abs(px[o] - bg[0]) + Math.abs(px[o + 1] - bg[1]) + Math.abs(px[o + 2] - bg[2]);
    if (d > 40) diff++;
    colours.add((px[o] >> 4) << 8 | (px[o + 1] >> 4) << 4 | (px[o + 2] >> 4));
  }
  const frac = diff / Math.ceil(w * h / 7);
  log(`${name}: ${w}x${h}, ${(100 * frac).toFixed(1)} % non-background, ${colours.size} colours`);
  if (frac < 0.05 || colours.size < 5) throw new Error(`${name} looks blank (${(100 * frac).toFixed(1)} % non-background, ${colours.size} colours)`);
}

const STATUS = '[data-testid=model-status]';
const version = (page, i = 0) => page.$$eval(STATUS, (s, i) => Number(s[i].getAttribute('data-model-version')), i);
const statusText = (page, i = 0) => page.$$eval(STATUS, (s, i) => s[i].textContent, i);
async function waitStatus(page, v0, re, what, i = 0) {
  await page.waitForFunction(([v0, src, i]) => {
    const s = document.querySelectorAll('[data-testid=model-status]')[i];
    return Number(s?.getAttribute('data-model-version')) > v0 && new RegExp(src).test(s.textContent);
  }, [v0, re.source, i], { timeout: LONG, polling: 100 })
    .catch(async (e) => { throw new Error(`${what}: the status never matched ${re} (now: ${await statusText(page, i)}): ${e.message}`); });
  return statusText(page, i);
}
// Runs fn(app, arg) in the page on the first lab's LabApp (no eval: the page's CSP forbids it).
async function app(page, fn, arg) {
  const h = await page.evaluateHandle(() => document.querySelector('cck-lab').app);
  try { return await h.evaluate(fn, arg); } finally { await h.dispose(); }
}

// Until the page has no retrain running, waiting or pending.
function idle(page) {
  return page.waitForFunction(() => { const a = document.querySelector('cck-lab').app; return !a.busy && !a.afterJob && !a.reliability().pending; }, null, { timeout: LONG, polling: 100 });
}

async function main() {
  const dir = mkdtempSync(join(tmpdir(), 'cck-rel-'));
  userDataDir = dir;
  const ctx = await chromium.launchPersistentContext(dir, { executablePath: process.env.CHROMIUM ?? '/usr/bin/chromium', headless: true, args, viewport: { width: 1360, height: 900 } });
  const errors = [];
  // Console errors the checks provoke on purpose: the refused eval, the worker told to crash.
  const expected = [/unsafe-eval|Refused to evaluate|Refused to execute inline script/, /the worker crashed \(a test asked it to\)/,
    /debug panic requested by the page/];
  const requests = [];
  ctx.on('request', (r) => requests.push(r.url()));
  const watch = (page) => {
    page.on('console', (m) => { if (m.type() === 'error' && !expected.some((re) => re.test(m.text()))) errors.push(`console: ${m.text()}`); });
    page.on('pageerror', (e) => { if (!expected.some((re) => re.test(e.message))) errors.push(`pageerror: ${e.message}`); });
    page.on('worker', (w) => w.on('console', (m) => { if (m.type() === 'error' && !expected.some((re) => re.test(m.text()))) errors.push(`worker console: ${m.text()}`); }));
  };
  const newPage = async () => { const p = await ctx.newPage(); watch(p); return p; };
  try {
    // ---------- security: the policy, and no HTML from text ----------
    const page = ctx.pages()[0] ?? await ctx.newPage();
    watch(page);
    const resp = await page.goto(`${BASE}index.html?N=2000`, { waitUntil: 'load' });
    // The app must work under this policy, so it is the one the page must send: the same in the
    // header and the <meta>, eval refused, wasm compiled only through 'wasm-unsafe-eval'.
    const strictCsp = (csp, where) => {
      check(csp, `${where}: no Content-Security-Policy`);
      const d = Object.fromEntries(csp.split(';').map((x) => x.trim().split(/\s+/)).filter((x) => x[0]).map(([k, ...v]) => [k, v]));
      check(d['default-src']?.join(' ') === "'self'", `${where}: default-src is not 'self' (${csp})`);
      check(d['script-src']?.join(' ') === "'self' 'wasm-unsafe-eval'", `${where}: script-src must be exactly 'self' 'wasm-unsafe-eval' (${csp})`);
      check(!/'unsafe-eval'|'unsafe-inline'|\*/.test(csp), `${where}: the policy allows eval, inline code or any host (${csp})`);
      check(d['connect-src']?.join(' ') === "'self'", `${where}: connect-src is not 'self' (${csp})`);
      return csp;
    };
    const header = strictCsp(resp.headers()['content-security-policy'], 'index.html header');
    const meta = strictCsp(await page.getAttribute('meta[http-equiv=Content-Security-Policy]', 'content'), 'index.html <meta>');
    check(header.replace(/\s+/g, ' ') === meta.replace(/\s+/g, ' '), `index.html: header and <meta> policies differ:\n${header}\n${meta}`);
    for (const f of ['embed.html']) {
      const r = await ctx.request.get(`${BASE}${f}`);
      const h = strictCsp(r.headers()['content-security-policy'], `${f} header`);
      const m = strictCsp((await r.text()).match(/http-equiv="Content-Security-Policy" content="([^"]+)"/)?.[1], `${f} <meta>`);
      check(h.replace(/\s+/g, ' ') === m.replace(/\s+/g, ' '), `${f}: header and <meta> policies differ`);
    }
    // Code run by DevTools itself is exempt from the policy: try from a later task of the page's.
    const refused = await page.evaluate(() => new Promise((resolve) => setTimeout(() => {
      const out = {};
      try { (0, eval)('1'); out.eval = 'ran'; } catch (e) { out.eval = e.name; }
      try { new Function('return 1')(); out.fn = 'ran'; } catch (e) { out.fn = e.name; }
      const s = document.createElement('script');
      s.textContent = 'window.__inline = 1';
      document.head.append(s);
      out.inline = window.__inline === 1 ? 'ran' : 'refused';
      resolve(out);
    }, 0)));
    check(refused.eval === 'EvalError' && refused.fn === 'EvalError' && refused.inline === 'refused', `the page's policy does not refuse eval and inline script: ${JSON.stringify(refused)}`);
    log('CSP: header = <meta> on index.html and embed.html; eval, new Function and inline script refused');
    // No JS of the app turns text into markup.
    const jsFiles = ['cck-lab.js', ...readdirSync(join(WEB, 'js')).filter((f) => f.endsWith('.js')).map((f) => `js/${f}`), 'pkg/cck_lab.js'];
    for (const f of jsFiles) {
      const src = readFileSync(join(WEB, f), 'utf8');
      const bad = src.match(/\.(innerHTML|outerHTML)\b|insertAdjacentHTML|document\.write|createContextualFragment|\beval\s*\(|new Function\b|DOMParser/);
      check(!bad, `${f} uses ${bad?.[0]}: text from URLs or files must never be parsed as HTML`);
    }
    log(`no innerHTML/outerHTML/insertAdjacentHTML/document.write/eval in ${jsFiles.length} JS files`);

    // ---------- the worker dies mid-retrain ----------
    await page.waitForFunction(() => ['WebGPU', 'WebGL2', 'none'].includes(document.querySelector('[data-testid=backend]')?.textContent), null, { timeout: LONG });
    check(await page.textContent('[data-testid=backend]') === EXPECT, `backend is not ${EXPECT}`);
    await waitStatus(page, 0, /LQR ok/, 'first retrain');
    await app(page, (a) => {
      a.watchdogMs = 4000; // short, so the test waits seconds, not the default minute
      // What the user saw at each status change, and what was running then.
      window.__statusLog = [];
      new MutationObserver(() => window.__statusLog.push({ text: a.status.textContent, t: a.lab.t(), m: JSON.parse(a.lab.model_info()).m, playing: a.playing }))
        .observe(a.status, { attributes: true, attributeFilter: ['data-model-version'] });
    });
    {
      // Terminated silently at the start of the k-means stage, as a browser that kills a worker
      // does: no event reaches the page; the watchdog must notice.
      await app(page, (a) => {
        const orig = a.onWorkerMessage.bind(a);
        a.onWorkerMessage = (text) => {
          orig(text);
          const m = JSON.parse(text);
          if (m.type === 'progress' && m.stage === 'centres' && !a.__killed) { a.__killed = true; a.debugKillWorker(); }
        };
      });
      const jobs0 = (await app(page, (a) => a.reliability())).jobs;
      const t1 = await app(page, (a) => a.lab.t());
      const v0 = await version(page);
      await page.locator('[data-testid=slider-observables]').fill('7');
      const s2 = await waitStatus(page, v0, /M=7\b.*LQR ok/, 'retry after terminate');
      const seen = await page.evaluate(() => window.__statusLog);
      const lost = seen.find((x) => /retrying once/.test(x.text));
      log('worker terminated →', lost?.text);
      log('retried →', s2);
      check(lost && /stopped answering/.test(lost.text) && /still running (the last good controller \()?T=2 s · M=9\b/.test(lost.text), `worker terminated: the user was not told: ${JSON.stringify(seen)}`);
      // (At N = 2000 the controllers hold few starts: the status names the running one as such.)
      // Detected after about 4 s (the watchdog), while the old controller ran on.
      check(lost.m === 9 && lost.playing && lost.t > t1 + 2, `the last good controller did not keep running while the worker was dead: ${JSON.stringify(lost)} (t before ${t1})`);
      const r = await app(page, (a) => { delete a.onWorkerMessage; return a.reliability(); });
      check(r.jobs.workerLost === jobs0.workerLost + 1 && r.jobs.retried === jobs0.retried + 1, `worker terminated: counters ${JSON.stringify(r.jobs)}`);
    }
    {
      // Crashed: the worker throws an uncaught error instead of training ('error' event).
      const v0 = await version(page);
      await app(page, (a) => { window.__statusLog = []; a.debugKillWorker('crash'); });
      await page.locator('[data-testid=slider-observables]').fill('6');
      const s = await waitStatus(page, v0, /M=6\b.*LQR ok/, 'retry after crash');
      const seen = await page.evaluate(() => window.__statusLog);
      log('worker crashed →', seen.map((x) => x.text));
      check(seen.some((x) => /the retrain worker crashed/.test(x.text) && /retrying once/.test(x.text) && /still running (the last good controller \()?T=2 s · M=7\b/.test(x.text) && x.m === 7), `worker crash: the user was not told: ${JSON.stringify(seen)}`);
      // A later retrain on the restarted worker works as before.
      const v1 = await version(page);
      await page.locator('[data-testid=slider-observables]').fill('5');
      log('later retrain →', await waitStatus(page, v1, /M=5\b.*LQR ok/, 'retrain after the restarts'));
      void s;
    }

    // ---------- retrain storm ----------
    {
      const rel0 = await app(page, (a) => a.reliability());
      const before = rel0.jobs;
      const storm = await app(page, async (a) => {
        const input = a.inputs.tau.input;
        const t = performance.now();
        for (let i = 0; i < 200; i++) {
          input.value = String(1 + 0.01 * ((i * 37) % 300)); // jumps around 1…4 s, as a shaky hand
          if (i === 199) input.value = '2.37';
          input.dispatchEvent(new Event('input', { bubbles: true }));
          await new Promise((r) => setTimeout(r, 20));
        }
        return performance.now() - t;
      });
      await idle(page);
      const r = await app(page, (a) => ({ ...a.reliability(), info: JSON.parse(a.lab.model_info()), status: a.status.textContent, slider: a.inputs.tau.input.value }));
      const d = Object.fromEntries(Object.keys(before).map((k) => [k, r.jobs[k] - before[k]]));
      log(`storm: 200 changes in ${(storm / 1000).toFixed(1)} s → jobs ${JSON.stringify(d)}, max queued ${r.jobs.maxQueued}; ${r.status}`);
      check(d.requested === 200, `storm: ${d.requested} requests counted, expected 200`);
      // A drag retrains at most once a MAX_WAIT_MS, plus the leading one (the first change after
      // a quiet spell starts at once) and the final one: not one job per change.
      const most = Math.ceil(storm / r.maxWaitMs) + 2;
      check(d.started >= 1 && d.started <= most, `storm: ${d.started} jobs started for 200 changes in ${(storm / 1000).toFixed(1)} s (expected 1…${most})`);
      check(d.started === d.cancelled + d.done + d.failed, `storm: started ${d.started} ≠ cancelled + done + failed`);
      check(r.jobs.maxQueued <= 2, `storm: ${r.jobs.maxQueued} jobs queued at once (at most one running and one pending)`);
      check(r.slider === '2.37' && r.info.tau === 2.37 && /T=2.37 s .*LQR ok/.test(r.status), `storm: the final model is not the final slider value's (slider ${r.slider}, model T=${r.info.tau}, ${r.status})`);
      // The address bar: the final value within URL_SYNC_MS of the last change, written a few
      // times a second during the storm, not 200 times (browsers limit history.replaceState:
      // Chromium about 200 calls in 10 s, Firefox throws after 100).
      await page.waitForFunction((ms) => performance.now() - document.querySelector('cck-lab').app.lastRequest > ms + 50, r.urlSyncMs, { timeout: LONG, polling: 50 });
      const url = await app(page, (a) => ({ search: location.search, writes: a.reliability().urlWrites }));
      const writes = url.writes - rel0.urlWrites;
      log(`storm: the address bar written ${writes} times, now ${url.search}`);
      check(new URLSearchParams(url.search).get('T') === '2.37', `storm: the address bar says ${url.search}, not T=2.37`);
      const mostWrites = Math.ceil(storm / r.urlSyncMs) + 2;
      check(writes >= 1 && writes <= mostWrites, `storm: the address bar was written ${writes} times for 200 changes (expected 1…${mostWrites})`);
    }

    // A drag over jobs longer than the input spacing: N = 50 000 (tens of milliseconds a job)
    // and N = 200 000 with M = 25 (over half a second). The model follows the drag: a request
    // that MAX_WAIT_MS fires mid-drag waits for the running job, however long, and its model is
    // put in place; only the end of the drag (the input stopped) may flag one stale. Before,
    // the long drag's jobs were all ended and no model came until the drag stopped.
    for (const [samples, m, steps, fewest] of [[50000, 9, 90, 3], [200000, 25, 188, 1]]) {
      const m0 = await app(page, (a) => a.cfg.observables);
      await app(page, (a, [n, m]) => { a.onSetting('samples', n); a.onSetting('observables', m); }, [samples, m]);
      await idle(page);
      const before = (await app(page, (a) => a.reliability())).jobs;
      const final = Number((1.5 + 0.005 * steps).toFixed(3));
      const ms = await app(page, async (a, steps) => {
        const input = a.inputs.tau.input;
        const t = performance.now();
        for (let i = 0; i <= steps; i++) {
          input.value = (1.5 + 0.005 * i).toFixed(3);
          input.dispatchEvent(new Event('input', { bubbles: true }));
          await new Promise((r) => setTimeout(r, 16));
        }
        return performance.now() - t;
      }, steps);
      const during = (await app(page, (a) => a.jobs.done + a.jobs.failed)) - before.done - before.failed;
      await idle(page);
      const r = await app(page, (a) => ({ ...a.reliability(), info: JSON.parse(a.lab.model_info()), status: a.status.textContent }));
      const d = Object.fromEntries(Object.keys(before).map((k) => [k, r.jobs[k] - before[k]]));
      log(`drag over N = ${samples}, M = ${m} jobs: ${(ms / 1000).toFixed(1)} s, ${during} models (or named failures) during it, ${d.cancelRequests} stale flags, ${d.cancelled} cancelled; ${r.status}`);
      check(d.cancelRequests <= 1, `drag (N = ${samples}): ${d.cancelRequests} running jobs flagged stale (at most the one at the end)`);
      check(during >= fewest, `drag (N = ${samples}): ${during} models during a ${(ms / 1000).toFixed(1)} s drag (at least ${fewest})`);
      check(r.info.tau === final || new RegExp(`T=${final} s`).test(r.status), `drag (N = ${samples}): the last job is not the final slider value's T = ${final} (model T=${r.info.tau}, ${r.status})`);
      await app(page, (a, m0) => { a.onSetting('samples', 2000); a.onSetting('observables', m0); }, m0);
      await idle(page);
    }

    {
      // The first change after a quiet spell starts its job at once, without the debounce; two
      // sliders moved in one task still make one job, with both values.
      await idle(page);
      await page.waitForTimeout(150);
      const before = (await app(page, (a) => a.reliability())).jobs;
      const v0 = await version(page);
      const r = await app(page, async (a) => {
        const move = (key, v) => { const input = a.inputs[key].input; input.value = String(v); input.dispatchEvent(new Event('input', { bubbles: true })); };
        const t0 = performance.now();
        move('tau', 2.5); move('dilation', 1.2);
        await new Promise((res) => setTimeout(res, 0));
        return { busy: a.busy, ms: performance.now() - t0, jobs: { ...a.jobs } };
      });
      const s = await waitStatus(page, v0, /T=2.5 s .*ε=1.2\b.*LQR ok/, 'the leading change');
      const after = (await app(page, (a) => a.reliability())).jobs;
      const d = Object.fromEntries(Object.keys(before).map((k) => [k, after[k] - before[k]]));
      log(`leading change: job running ${r.busy} after ${r.ms.toFixed(1)} ms → ${s}; jobs ${JSON.stringify(d)}`);
      check(r.busy && r.jobs.started - before.started === 1 && r.jobs.leading - before.leading === 1, `leading change: the job did not start at once (${JSON.stringify(r)})`);
      check(d.started === 1 && d.requested === 2 && d.coalesced === 1 && d.done === 1 && (await version(page)) === v0 + 1, `leading change: expected one job for both sliders: ${JSON.stringify(d)}`);
    }

    {
      // A request due while a short job runs waits for it (no cancel, no fresh worker) and
      // runs right after it; the waiting is made long here so that a slow machine passes too.
      const before = (await app(page, (a) => a.reliability())).jobs;
      const v0 = await version(page);
      await app(page, (a) => {
        a.waitForJobMs = 30_000;
        a.cfg.samples = 2000; a.cfg.observables = 6; a.retrain();
        a.cfg.observables = 5; a.retrain(); // as the debounced request firing during the job
      });
      const s = await waitStatus(page, v0 + 1, /M=5\b.*LQR ok/, 'the waiting request');
      await page.waitForFunction(() => { const a = document.querySelector('cck-lab').app; return !a.busy && !a.afterJob; }, null, { timeout: LONG, polling: 50 });
      const r = await app(page, (a) => { a.waitForJobMs = 150; return a.reliability(); });
      const d = Object.fromEntries(Object.keys(before).map((k) => [k, r.jobs[k] - before[k]]));
      log(`request during a short job → ${s}; jobs ${JSON.stringify(d)}`);
      check(d.started === 2 && d.cancelled === 0 && d.done === 2 && (await version(page)) === v0 + 2, `waiting request: expected two jobs, none cancelled: ${JSON.stringify(d)}`);
    }

    {
      // A change while a long job runs: the debounced request (the input has stopped) flags the
      // stale job, which stops at its next check and leaves the same worker to the new job (the
      // page is cross-origin isolated). Where the flag cannot reach the job, it is terminated
      // after WAIT_FOR_JOB_MS instead; either way one job is cancelled and one done.
      const before = (await app(page, (a) => a.reliability())).jobs;
      const v0 = await version(page);
      const isolated = await page.evaluate(() => globalThis.crossOriginIsolated === true);
      await app(page, (a) => {
        a.cfg.samples = 400000; a.retrain(); // seconds of work: still running 250 ms later
        a.cfg.samples = 2000; a.onSetting('observables', 4);
        a.staleTestWorker = a.worker;
      });
      const s = await waitStatus(page, v0, /M=4\b.*LQR ok/, 'stale job cancelled');
      const r = await app(page, (a) => ({ ...a.reliability(), sameWorker: a.worker === a.staleTestWorker }));
      const d = Object.fromEntries(Object.keys(before).map((k) => [k, r.jobs[k] - before[k]]));
      log(`change during a job → ${s}; jobs ${JSON.stringify(d)}; same worker ${r.sameWorker} (cross-origin isolated ${isolated})`);
      check(d.started === 2 && d.cancelled === 1 && d.done === 1 && r.jobs.maxQueued <= 2 && (await version(page)) === v0 + 1, `stale job: not cancelled as expected: ${JSON.stringify(d)}`);
      if (isolated) {
        check(d.cancelRequests === 1 && d.stoppedInPlace === 1 && r.sameWorker, `stale job: not stopped in place: ${JSON.stringify(d)}, same worker ${r.sameWorker}`);
      }
    }

    // ---------- device loss ----------
    // The canvas alone: the HUD and banners over it are hidden for the shot (they change too).
    const canvasShot = async () => {
      await app(page, (a) => { for (const e of [a.hud, a.banner, a.divBanner]) e.style.visibility = 'hidden'; });
      try { return await page.locator('[data-testid=sim-canvas]').screenshot(); } finally { await app(page, (a) => { for (const e of [a.hud, a.banner, a.divBanner]) e.style.visibility = ''; }); }
    };
    checkNotBlank(await canvasShot(), 'canvas before the loss');
    for (const [i, expect] of [[1, EXPECT], [2, 'WebGL2']]) {
      if (i === 2) await app(page, (a) => { a.webgpuRetries = 1; }); // no WebGPU retry left: WebGL2 must take over
      const drawn0 = (await app(page, (a) => a.reliability())).framesDrawn;
      await app(page, (a) => a.debugLoseDevice());
      await page.waitForFunction((i) => Number(document.querySelector('cck-lab').getAttribute('data-render-recoveries')) >= i, i, { timeout: LONG, polling: 100 });
      const r = await app(page, (a) => ({ ...a.reliability(), note: a.banner.textContent, backend: a.backendEl.textContent }));
      log(`device loss ${i} →`, r.note);
      check(r.backend === expect && /graphics device was lost/.test(r.note), `device loss ${i}: backend ${r.backend} (expected ${expect}), note "${r.note}"`);
      // A settled picture is not redrawn (Renderer.draw skips it): a run from the seeded initial
      // state makes the new renderer draw (the small models trained above may have let the
      // last run diverge, which pauses it).
      await app(page, (a) => { a.reset(); a.setPlaying(true); a.kick(0.8, 0); });
      await page.waitForFunction((n) => document.querySelector('cck-lab').app.framesDrawn > n + 10, r.framesDrawn, { timeout: LONG, polling: 100 })
        .catch(async (e) => { throw new Error(`device loss ${i}: the new renderer presented no frames: ${JSON.stringify(await app(page, (a) => ({ ...a.reliability(), t: a.lab.t(), lost: a.renderer?.lost() ?? null })))} (${e.message})`); });
      const a1 = await canvasShot();
      checkNotBlank(a1, `canvas after device loss ${i} (${expect})`);
      await app(page, (a) => a.kick(0.8, 0)); // a settled cart-pole draws the same picture
      await page.waitForTimeout(400);
      check(!a1.equals(await canvasShot()), `device loss ${i}: the picture does not change any more`);
      check(r.framesDrawn >= drawn0, 'frame counter went back');
    }
    await page.screenshot({ path: join(ART, `reliability-${BACKEND}.png`) });

    // ---------- an unchanged picture is not drawn again ----------
    {
      // Paused, the lab does not change: no frame is presented (Renderer.draw returns false), so
      // an idle page costs no drawing. Moving the cart, setting the canvas size and playing draw again.
      const drawn = () => app(page, (a) => a.framesDrawn);
      await app(page, (a) => a.setPlaying(false));
      await page.waitForTimeout(300);
      const p0 = await drawn();
      await page.waitForTimeout(1000);
      const p1 = await drawn();
      check(p1 === p0, `paused: ${p1 - p0} frames presented in 1 s with nothing changed`);
      const before = await canvasShot();
      await app(page, (a) => { const s = a.lab.state(); a.lab.set_state([s[1] + 0.05, s[2], s[3], s[4], s[5]]); });
      await page.waitForFunction((n) => document.querySelector('cck-lab').app.framesDrawn > n, p1, { timeout: LONG, polling: 50 });
      const moved = await canvasShot();
      check(!moved.equals(before), 'paused: moving the cart did not change the picture');
      const p2 = await drawn();
      // Setting the canvas size (as the resize observer does) clears it, even to the same size.
      await app(page, (a) => a.resizeCanvas());
      await page.waitForFunction((n) => document.querySelector('cck-lab').app.framesDrawn > n, p2, { timeout: LONG, polling: 50 });
      checkNotBlank(await canvasShot(), 'paused: the canvas after its size was set');
      await app(page, (a) => a.setPlaying(true));
      await app(page, (a) => a.kick(0.8, 0));
      const p3 = await drawn();
      await page.waitForFunction((n) => document.querySelector('cck-lab').app.framesDrawn > n + 10, p3, { timeout: LONG, polling: 100 });
      log(`unchanged picture: paused, ${p1 - p0} frames in 1 s; moving the cart, setting the canvas size and playing drew again`);
    }

    // ---------- hidden tab ----------
    {
      // Headless Chromium keeps every page 'visible' (another tab in front, a minimized window,
      // Page.setWebLifecycleState: no change), so the test sets document.visibilityState and
      // fires the event the browser would: it checks the page's handler, not the browser.
      const setVisibility = (state) => page.evaluate((state) => {
        Object.defineProperty(document, 'visibilityState', { configurable: true, get: () => state });
        Object.defineProperty(document, 'hidden', { configurable: true, get: () => state === 'hidden' });
        document.dispatchEvent(new Event('visibilitychange'));
      }, state);
      check(await app(page, (a) => a.playing), 'hidden: the lab is not playing to begin with');
      await setVisibility('hidden');
      const h0 = await app(page, (a) => a.lab.t());
      await page.waitForTimeout(700);
      const h1 = await app(page, (a) => ({ t: a.lab.t(), ...a.reliability() }));
      check(h1.t === h0 && !h1.playing && h1.hiddenPaused, `hidden: the simulation did not pause (t ${h0} → ${h1.t}, playing ${h1.playing})`);
      await setVisibility('visible');
      // Frames can be slow on a busy machine: wait for the next ones rather than a fixed time.
      await page.waitForFunction((t) => document.querySelector('cck-lab').app.lab.t() > t + 0.1, h1.t, { timeout: 20_000, polling: 50 }).catch(() => {});
      const h2 = await app(page, (a) => ({ t: a.lab.t(), ...a.reliability() }));
      check(h2.t > h1.t && h2.playing && !h2.hiddenPaused, `visible: the simulation did not resume (t ${h1.t} → ${h2.t}; ${JSON.stringify(h2)})`);
      log(`hidden: t stayed ${h0.toFixed(2)} s for 0.7 s, visible: resumed to ${h2.t.toFixed(2)} s`);
      // A lab the user paused stays paused when the tab comes back.
      await app(page, (a) => a.setPlaying(false));
      await setVisibility('hidden'); await setVisibility('visible');
      check(!(await app(page, (a) => a.playing)), 'visible: a lab the user had paused started playing');
      await app(page, (a) => a.setPlaying(true));
      await page.evaluate(() => { delete document.visibilityState; delete document.hidden; });
    }

    // ---------- divergence ----------
    {
      // x one step short of the |x| < 1e4 m bound, moving outward.
      await app(page, (a) => a.lab.set_state([9999.99, 0, 5, 0, 0]));
      await page.waitForSelector('[data-testid=diverged]:not([hidden])', { timeout: LONG });
      const text = await page.textContent('[data-testid=diverged-text]');
      log('diverged →', text);
      check(/diverged at t = \d+\.\d\d s/.test(text) && /x = 1\.0000e4 m left the bound \|x\| < 1e4 m/.test(text), `diverged: the banner does not say when and why: ${text}`);
      const d0 = await app(page, (a) => ({ t: a.lab.t(), playing: a.playing }));
      await page.waitForTimeout(500);
      const d1 = await app(page, (a) => ({ t: a.lab.t(), playing: a.playing, attr: a.root.getAttribute('data-diverged') }));
      check(!d0.playing && !d1.playing && d1.t === d0.t && d1.attr, `diverged: the run did not pause (${JSON.stringify([d0, d1])})`);
      await page.click('[data-testid=diverged-reset]');
      await page.waitForFunction(() => document.querySelector('cck-lab').app.lab.t() > 0.1, null, { timeout: 20_000, polling: 50 }).catch(() => {});
      const d2 = await app(page, (a) => ({ t: a.lab.t(), playing: a.playing, div: a.lab.diverged_at(), hidden: a.divBanner.hidden }));
      check(d2.playing && d2.hidden && Number.isNaN(d2.div) && d2.t > 0 && d2.t < 5, `diverged: reset did not run it again (${JSON.stringify(d2)})`);
      // A non-finite command is named as such.
      await app(page, (a) => a.lab.set_state([0, 0, 0, 0, 1e308]));
      await page.waitForSelector('[data-testid=diverged]:not([hidden])', { timeout: LONG });
      const t2 = await page.textContent('[data-testid=diverged-text]');
      log('diverged (F) →', t2);
      check(/left the bound|not finite/.test(t2), `diverged: no reason given: ${t2}`);
      await page.keyboard.press('r');
      check(await app(page, (a) => a.playing && a.divBanner.hidden), 'r did not reset the diverged run');
      // Grabbing the cart of a diverged run starts it again, and the cart follows the pointer.
      await app(page, (a) => a.lab.set_state([9999.99, 0, 5, 0, 0]));
      await page.waitForSelector('[data-testid=diverged]:not([hidden])', { timeout: LONG });
      const box = await page.locator('[data-testid=sim-canvas]').boundingBox();
      await page.mouse.move(box.x + box.width / 2, box.y + box.height * 0.7);
      await page.mouse.down();
      for (let i = 1; i <= 10; i++) await page.mouse.move(box.x + box.width / 2 + 12 * i, box.y + box.height * 0.7);
      await page.waitForFunction(() => { const a = document.querySelector('cck-lab').app; return a.playing && a.divBanner.hidden && a.lab.dragging() && a.lab.t() > 0.1; }, null, { timeout: LONG, polling: 50 });
      await page.mouse.up();
      log('diverged: reset by its button, by r and by grabbing the cart');
    }

    // ---------- markup in URL parameters and file names stays text ----------
    {
      const p = await newPage();
      const evil = '<img src=x onerror="window.__xss=1">';
      await p.goto(`${BASE}index.html?N=2000&scenario=${encodeURIComponent(evil)}&T=${encodeURIComponent('<b>3</b>')}`, { waitUntil: 'load' });
      await waitStatus(p, 0, /LQR ok/, 'XSS page');
      const note = await p.getAttribute('cck-lab', 'data-warnings');
      const banner = await p.textContent('cck-lab .cck-banner');
      check(note.includes(`scenario=${evil} is unknown`) && banner.includes(evil) && note.includes('T=<b>3</b> is not a number'), `URL markup: not shown as text: ${note}`);
      const v0 = await version(p);
      await p.locator('input[type=file]').setInputFiles({ name: `${evil}.json`, mimeType: 'application/json', buffer: Buffer.from('{"not": "a model"}') });
      const s = await waitStatus(p, v0, /import of/, 'evil file name');
      check(s.includes(`import of "${evil}.json" failed`), `file name: not shown as text: ${s}`);
      const dom = await p.evaluate(() => ({ img: document.querySelectorAll('img').length, b: document.querySelectorAll('cck-lab b').length, xss: window.__xss }));
      check(dom.img === 0 && dom.b === 0 && dom.xss === undefined, `markup from the URL or a file name became elements: ${JSON.stringify(dom)}`);
      log('URL and file-name markup shown as text, no element created');
      await p.close();
    }

    // ---------- several labs on one page ----------
    {
      const p = await newPage();
      await p.goto(`${BASE}embed.html`, { waitUntil: 'load' });
      await p.waitForFunction(() => {
        const s = [...document.querySelectorAll('[data-testid=model-status]')];
        return s.length === 2 && s.every((e) => /loaded/.test(e.textContent));
      }, null, { timeout: LONG });
      const snap = (i) => p.evaluate((i) => {
        const a = document.querySelectorAll('cck-lab')[i].app;
        return { cfg: JSON.stringify(a.cfg), model: a.lab.model_json(), version: a.version, status: a.status.textContent,
                 tau: a.inputs.tau.input.value, jobs: JSON.stringify(a.jobs), worker: !!a.worker };
      }, i);
      const other0 = await snap(1);
      const v0 = await version(p, 0);
      await p.locator('[data-testid=slider-tau]').first().fill('3');
      const s = await waitStatus(p, v0, /T=3 s/, 'embed: lab 1 slider', 0);
      await p.waitForTimeout(300);
      const other1 = await snap(1);
      for (const k of Object.keys(other0)) check(other0[k] === other1[k], `embed: changing lab 1 changed lab 2's ${k}: ${String(other0[k]).slice(0, 120)} → ${String(other1[k]).slice(0, 120)}`);
      const first = await snap(0);
      check(first.model !== other1.model && JSON.parse(first.cfg).tau === 3, 'embed: lab 1 did not change');
      log(`embed: lab 1 → ${s}; lab 2 unchanged (config, model, status, version ${other1.version}, slider, jobs)`);
      // Bad attributes: the same warnings as the same values in the URL.
      const warned = await p.evaluate(() => new Promise((resolve) => {
        const e = document.createElement('cck-lab');
        for (const [k, v] of [['compact', ''], ['tau', 'abc'], ['observables', '0'], ['samples', '2000'], ['autoplay', 'false']]) e.setAttribute(k, v);
        document.body.append(e);
        const t = setInterval(() => { const w = e.getAttribute('data-warnings'); if (w) { clearInterval(t); resolve(w); } }, 50);
      }));
      log('bad attributes →', warned);
      check(/tau=abc is not a number; using the default 2/.test(warned) && /observables=0 is outside 1…60; using the default 9/.test(warned), `bad attributes: unexpected warnings ${warned}`);
      const q = await newPage();
      await q.goto(`${BASE}index.html?tau=abc&observables=0&N=2000`, { waitUntil: 'load' });
      await q.waitForFunction(() => document.querySelector('cck-lab')?.getAttribute('data-warnings'), null, { timeout: LONG });
      const fromUrl = await q.getAttribute('cck-lab', 'data-warnings');
      check(fromUrl === warned, `attributes and URL warn differently:\n${warned}\n${fromUrl}`);
      await q.close();
      await p.close();
    }

    // ---------- a panic inside wasm: a readable message, not a frozen page ----------
    {
      const p = await newPage();
      await p.goto(`${BASE}index.html?N=2000`, { waitUntil: 'load' });
      await p.waitForFunction(() => Number(document.querySelector('[data-testid=model-status]')?.getAttribute('data-model-version')) >= 1, null, { timeout: LONG });
      await p.evaluate(() => document.querySelector('cck-lab').app.debugPanic());
      await p.waitForSelector('[data-testid=internal-error]:not([hidden])', { timeout: LONG });
      const text = await p.textContent('[data-testid=internal-error-text]');
      check(/internal error: panicked at .*debug panic requested by the page/.test(text) && /Reload the page/.test(text), `panic: unexpected message ${text}`);
      // The page still answers: a control still works and the status line still updates.
      await p.locator('[data-testid=slider-observables]').fill('4');
      await p.waitForFunction(() => /M=4\b/.test(document.querySelector('[data-testid=model-status]').textContent), null, { timeout: LONG });
      log('panic →', text);
      await p.close();
    }

    // ---------- nothing left the origin ----------
    const foreign = requests.filter((u) => !u.startsWith('data:') && !u.startsWith('blob:') && new URL(u).origin !== ORIGIN);
    check(foreign.length === 0, `requests beyond ${ORIGIN}:\n${foreign.join('\n')}`);
    const paths = [...new Set(requests.map((u) => u.startsWith('data:') ? 'data:' : new URL(u).pathname))].sort();
    log(`${requests.length} requests, all to ${ORIGIN}: ${paths.join(' ')}`);
    if (errors.length) throw new Error(`console errors:\n${errors.join('\n')}`);
    log('ok');
  } catch (e) {
    if (errors.length) log(`console errors so far:\n${errors.join('\n')}`);
    throw e;
  } finally {
    await ctx.close();
    rmSync(dir, { recursive: true, force: true });
  }
}

main().catch((e) => { console.error(`[reliability ${BACKEND}] FAILED: ${e.stack ?? e}`); process.exit(1); });
