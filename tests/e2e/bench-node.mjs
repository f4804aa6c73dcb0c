// The wasm core's retrain in Node (one thread, nothing else on it), for docs/web-benchmarks.md:
//   node tests/e2e/bench-node.mjs [--large]   (after `cargo xtask build-web`)
// Seeds 2…6 at the paper's settings (stage times measured inside the core, as in the worker);
// with --large also N = 500 000, M = 50 (the DARE finds no stabilizing gain there: the progress
// callback's stage starts give the stages before it). Ends with the wasm memory size, which is
// the peak (wasm memory never shrinks). PKG=/path/to/pkg runs another build's core (say, an
// older commit's web/pkg, for an A/B in the same minutes).
import { readFileSync } from 'node:fs';

const pkg = process.env.PKG ? new URL(`file://${process.env.PKG.replace(/\/?$/, '/')}`) : new URL('../../web/pkg/', import.meta.url);
const { initSync, handle_request } = await import(new URL('cck_lab.js', pkg).href);
const wasm = initSync({ module: readFileSync(new URL('cck_lab_bg.wasm', pkg)) });
const mib = () => (wasm.memory.buffer.byteLength / 2 ** 20).toFixed(1);
for (const seed of [2, 3, 4, 5, 6]) {
  const req = JSON.stringify({ type: 'train', id: seed, fresh: true, config: { scenario: 'walls-spring', tau: 2, observables: 9, dilation: 1.1, samples: 50000, seed, method: 'cck' } });
  const out = JSON.parse(handle_request(req, () => performance.now(), () => {}));
  if (out.type !== 'trained') throw new Error(out.message);
  const t = out.times;
  console.log(`seed=${seed} data ${t.data_ms.toFixed(1)} ms · k-means++ ${t.centres_ms.toFixed(1)} ms (${out.kmeans_iterations} iterations) · fit ${t.fit_ms.toFixed(1)} ms · DARE ${t.lqr_ms.toFixed(1)} ms · total ${t.total_ms.toFixed(1)} ms`);
}
// Moving ε alone: the core keeps the last job's data and centres (seed 6 above).
for (const dilation of [1.0, 1.2, 1.3, 1.4, 1.5]) {
  const req = JSON.stringify({ type: 'train', id: 100, config: { scenario: 'walls-spring', tau: 2, observables: 9, dilation, samples: 50000, seed: 6, method: 'cck' } });
  const out = JSON.parse(handle_request(req, () => performance.now(), () => {}));
  if (out.type !== 'trained') throw new Error(out.message);
  const t = out.times;
  console.log(`ε=${dilation} (data, centres kept: ${out.reused.data}, ${out.reused.centres}) fit ${t.fit_ms.toFixed(1)} ms · DARE ${t.lqr_ms.toFixed(1)} ms · total ${t.total_ms.toFixed(1)} ms`);
}
// Moving T alone: the core keeps the data's draws and plant steps and recomputes their filter
// row (forward Euler); the centres are made again.
for (const tau of [1.5, 2.5, 3.0]) {
  const req = JSON.stringify({ type: 'train', id: 101, config: { scenario: 'walls-spring', tau, observables: 9, dilation: 1.1, samples: 50000, seed: 6, method: 'cck' } });
  const out = JSON.parse(handle_request(req, () => performance.now(), () => {}));
  if (out.type !== 'trained') throw new Error(out.message);
  const t = out.times;
  console.log(`T=${tau} (filter row recomputed) data ${t.data_ms.toFixed(2)} ms · k-means++ ${t.centres_ms.toFixed(1)} ms · fit ${t.fit_ms.toFixed(1)} ms · DARE ${t.lqr_ms.toFixed(1)} ms · total ${t.total_ms.toFixed(1)} ms`);
}
console.log(`wasm memory after the paper's settings: ${mib()} MiB`);
if (process.argv.includes('--large')) {
  for (const seed of [1, 2]) {
    const req = JSON.stringify({ type: 'train', id: seed, fresh: true, config: { scenario: 'walls-spring', tau: 2, observables: 50, dilation: 1.1, samples: 500000, seed, method: 'cck' } });
    const at = {};
    const t0 = performance.now();
    const out = JSON.parse(handle_request(req, () => performance.now(), (stage) => { at[stage] = performance.now(); }));
    const end = performance.now();
    console.log(`N=500000 M=50 seed=${seed}: data ${(at.centres - at.data).toFixed(0)} ms · k-means++ ${(at.fit - at.centres).toFixed(0)} ms · fit ${(at.lqr - at.fit).toFixed(0)} ms · DARE ${(end - at.lqr).toFixed(0)} ms · total ${(end - t0).toFixed(0)} ms (${out.type}${out.type === 'failed' ? ` at ${out.stage}` : ''}); wasm memory ${mib()} MiB`);
  }
}
