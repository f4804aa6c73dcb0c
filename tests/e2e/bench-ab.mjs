// Two builds of the wasm core, alternated in one Node process, for an A/B of a change to the
// numerics (not part of `cargo xtask test`):
//   node tests/e2e/bench-ab.mjs PKG_A PKG_B [REPS] [SEED]
// PKG_A and PKG_B are wasm-bindgen `--target web` output folders (say, web/pkg copied before
// and after a change). Each repetition runs a fresh retrain at the paper's settings
// (walls-spring, T = 2, M = 9, ε = 1.1, N = 50 000; seed SEED, default 1) on A and then on B, so
// both builds see the same minutes of a noisy host; the first repetition of each is left out
// (compilation). Prints the medians (and minima) of the stage times the core measures, and
// fails if the two builds' models differ (after printing the largest difference of their
// numbers, relative to the largest magnitude of that field). M=…, EPS=… and N=… in the environment
// change the observables, the dilation and the samples, KMEANS=… sets the k-means subsample and
// SCENARIO=… the scenario.
import { readFileSync } from 'node:fs';

const [dirA, dirB] = process.argv.slice(2, 4);
if (!dirA || !dirB) {
  console.error('usage: node tests/e2e/bench-ab.mjs PKG_A PKG_B [REPS] [SEED]');
  process.exit(2);
}
const reps = Number(process.argv[4] ?? 15);
const seed = Number(process.argv[5] ?? 1);
if (!(Number.isInteger(reps) && reps >= 2) || !Number.isInteger(seed)) {
  console.error(`REPS must be an integer of at least 2 and SEED an integer (got ${process.argv[4]}, ${process.argv[5]})`);
  process.exit(2);
}
const load = async (dir) => {
  const pkg = new URL(`file://${dir.replace(/\/?$/, '/')}`);
  // The query makes each build its own module instance (its own wasm memory).
  const m = await import(`${new URL('cck_lab.js', pkg).href}?build=${encodeURIComponent(dir)}`);
  m.initSync({ module: readFileSync(new URL('cck_lab_bg.wasm', pkg)) });
  return m.handle_request;
};
const builds = [await load(dirA), await load(dirB)];
const config = { scenario: process.env.SCENARIO ?? 'walls-spring', tau: 2, observables: Number(process.env.M ?? 9), dilation: Number(process.env.EPS ?? 1.1), samples: Number(process.env.N ?? 50000), seed, method: 'cck', ...(process.env.KMEANS ? { kmeans_sample: Number(process.env.KMEANS) } : {}) };
const times = [[], []];
const models = ['', ''];
for (let r = 0; r < reps; r++) {
  for (const b of [0, 1]) {
    const out = JSON.parse(builds[b](JSON.stringify({ type: 'train', id: r, fresh: true, config }), () => performance.now(), () => {}));
    if (out.type !== 'trained' || typeof out.model !== 'string') throw new Error(`${[dirA, dirB][b]}: ${out.message ?? 'no model in the reply'}`);
    if (r > 0) times[b].push(out.times);
    models[b] = JSON.stringify(out.model);
  }
}
const stat = (b, key) => {
  // Builds from before the wire said "centres" report `centers_ms`.
  const v = times[b].map((t) => t[key] ?? t[key.replace('centres', 'centers')]).sort((x, y) => x - y);
  return `${v[v.length >> 1].toFixed(2)} (min ${v[0].toFixed(2)})`;
};
for (const b of [0, 1]) {
  console.log(`${[dirA, dirB][b]}: data ${stat(b, 'data_ms')} · k-means++ ${stat(b, 'centres_ms')} · fit ${stat(b, 'fit_ms')} · DARE ${stat(b, 'lqr_ms')} · total ${stat(b, 'total_ms')} ms`);
}
if (models[0] !== models[1]) {
  // The largest difference of each numeric field, relative to the field's largest magnitude.
  const flat = (v, out = []) => (typeof v === 'number' ? out.push(v) : v && typeof v === 'object' ? Object.values(v).forEach((x) => flat(x, out)) : null, out);
  const [ma, mb] = models.map((m) => JSON.parse(JSON.parse(m)));
  for (const key of Object.keys(ma)) {
    const [xa, xb] = [flat(ma[key]), flat(mb[key])];
    if (xa.length !== xb.length || xa.length === 0) continue;
    const scale = Math.max(...xa.map(Math.abs));
    const diff = Math.max(...xa.map((x, i) => Math.abs(x - xb[i])));
    if (diff > 0) console.error(`${key}: largest difference ${(diff / (scale || 1)).toExponential(2)} of its largest magnitude`);
  }
  console.error('the two builds gave different models');
  process.exit(1);
}
console.log('the two builds gave the same model');
