// The k-means split over a retrain worker and its helper (web/js/worker.js, src/kmeans.rs
// kmeans_split) against one worker, in the worker protocol, from a worker of its own beside the
// page (the page's retrain worker stays idle), alternating in the same minutes: one worker; the
// k-means split alone (fit_split: false); the k-means and then the fit split (the helper lifts
// half of the fit's chunks). Not part of `cargo xtask test`.
//   cargo xtask serve --port 8793 &   then   BASE_URL=http://127.0.0.1:8793/ node tests/e2e/bench-split.mjs
// PAUSED=1 pauses the page first; REPS (default 8) alternations of a whole retrain at the paper's
// settings and of a T change; LARGE=1 adds N = 500 000, M = 50 with the k-means subsample of
// 10 000 and on all samples (two each); SPINS=n adds a row whose workers spin n times before
// they sleep in Atomics.wait. Prints medians and ranges of the worker's stage times and of the
// time it waited for the helper, and checks that every way gives the same model.
import { chromium } from 'playwright-core';
import { openLab } from './common.mjs';

const BASE = process.env.BASE_URL ?? 'http://127.0.0.1:8080/';
const REPS = Number(process.env.REPS ?? 8);
const { page, close } = await openLab(chromium, BASE);
try {
  if (process.env.PAUSED === '1') await page.getByRole('button', { name: 'pause' }).click();
  const out = await page.evaluate(async ({ REPS, LARGE, SPINS }) => {
    const paper = { scenario: 'walls-spring', tau: 2, observables: 9, dilation: 1.1, samples: 50000, seed: 1, method: 'cck' };
    const worker = new Worker('js/worker.js', { type: 'module' });
    let id = 0;
    const job = (config, extra) => new Promise((resolve) => {
      const my = ++id;
      const t0 = performance.now();
      const stamps = {};
      worker.onmessage = (ev) => {
        const m = JSON.parse(ev.data);
        if (m.type === 'progress' && m.id === my) stamps[m.stage] = m.t;
        // A failed job (N = 500 000, M = 50: the DARE finds no stabilizing gain) has no times:
        // the worker's progress stamps give the stages before it.
        const times = m.times ?? { data_ms: stamps.centres - stamps.data, centres_ms: stamps.fit - stamps.centres, fit_ms: stamps.lqr - stamps.fit, total_ms: stamps.lqr - stamps.data };
        if ((m.type === 'trained' || m.type === 'failed') && m.id === my) resolve({ ...m, times, roundtrip: performance.now() - t0 });
      };
      worker.postMessage(JSON.stringify({ type: 'train', id: my, config, ...extra }));
    });
    const isolated = self.crossOriginIsolated;
    // One worker, and the split with the default spin before sleeping, and with SPINS if given.
    const WAYS = [['one worker', { kmeans_split: false }], ['k-means split', { kmeans_split: true, fit_split: false }], ['k-means and fit split', { kmeans_split: true }],
      ...(SPINS === null ? [] : [[`k-means and fit split, ${SPINS} spins`, { kmeans_split: true, swap_spins: SPINS }]])];
    for (let r = 0; r < 3; r++) { await job(paper, { fresh: true, kmeans_split: false }); await job(paper, { fresh: true, kmeans_split: true }); }
    const rows = {};
    const add = (name, m) => { (rows[name] ??= []).push(m); };
    const taus = [1.5, 2.5, 3.0, 1.8, 2.2, 2.7, 2.0, 1.6, 2.4, 2.9];
    for (let r = 0; r < REPS; r++) {
      for (const [label, extra] of WAYS) {
        add(`paper, whole retrain, ${label}`, await job(paper, { fresh: true, ...extra }));
        add(`paper, T changed, ${label}`, await job({ ...paper, tau: taus[r % taus.length] }, extra));
      }
    }
    if (LARGE) {
      for (const [label, extra] of [['k-means on 10 000', { kmeans_sample: 10000 }], ['k-means on all', {}]]) {
        for (let r = 0; r < 2; r++) for (const split of [false, true]) {
          add(`N = 500 000, M = 50, ${label}, ${split ? 'k-means split' : 'one worker'}`, await job({ ...paper, samples: 500000, observables: 50, ...extra }, { fresh: true, kmeans_split: split }));
        }
      }
    }
    worker.terminate();
    return { isolated, cores: navigator.hardwareConcurrency, rows };
  }, { REPS, LARGE: process.env.LARGE === '1', SPINS: process.env.SPINS ? Number(process.env.SPINS) : null });
  console.log(`crossOriginIsolated ${out.isolated}, ${out.cores} cores${process.env.PAUSED === '1' ? ', page paused' : ', page playing'}`);
  const med = (v) => { const s = [...v].sort((a, b) => a - b); return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2; };
  const fmt = (v) => `${med(v).toFixed(1)} (${Math.min(...v).toFixed(1)}–${Math.max(...v).toFixed(1)})`;
  const models = {};
  for (const [name, runs] of Object.entries(out.rows)) {
    const t = (k) => runs.map((m) => m.times?.[k] ?? NaN);
    const how = [...new Set(runs.map((m) => `k-means: ${m.kmeans_split ? `${m.kmeans_split}${m.kmeans_split_error ? ` (${m.kmeans_split_error})` : ''}` : 'one worker'}, fit: ${m.split ?? 'one worker'}`))].join('; ');
    const waits = runs.filter((m) => m.swap_wait_ms !== undefined);
    const wait = waits.length ? ` · waiting for the helper ${fmt(waits.map((m) => m.swap_wait_ms))} ms, ${fmt(waits.map((m) => m.swap_sleeps))} sleeps` : '';
    console.log(`${name}: total ${fmt(t('total_ms'))} ms · k-means ${fmt(t('centres_ms'))} · fit ${fmt(t('fit_ms'))} · data ${fmt(t('data_ms'))}${wait} [${how}; ${runs[0].type}]`);
    const key = name.replace(/, (one worker|k-means split|k-means and fit split.*)$/, '');
    (models[key] ??= new Set()).add(runs.map((m) => m.model ?? m.message).join('|'));
  }
  for (const [key, set] of Object.entries(models)) if (set.size !== 1) throw new Error(`${key}: the split gave another model than one worker: ${[...set].map((m) => m.slice(0, 300)).join(' ≠ ')}`);
  console.log('same models both ways: yes');
} finally {
  await close();
}
