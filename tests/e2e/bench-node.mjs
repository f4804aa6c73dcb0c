// The wasm core's retrain in Node (one thread, nothing else on it), for docs/web-benchmarks.md:
//   node tests/e2e/bench-node.mjs   (after `cargo xtask build-web`)
import { readFileSync } from 'node:fs';
import { initSync, handle_request } from '../../web/pkg/cck_lab.js';

initSync({ module: readFileSync(new URL('../../web/pkg/cck_lab_bg.wasm', import.meta.url)) });
for (const seed of [2, 3, 4, 5, 6]) {
  const req = JSON.stringify({ type: 'train', id: seed, config: { scenario: 'walls-spring', tau: 2, observables: 9, dilation: 1.1, samples: 50000, seed, method: 'cck' } });
  const out = JSON.parse(handle_request(req, () => performance.now(), () => {}));
  if (out.type !== 'trained') throw new Error(out.message);
  const t = out.times;
  console.log(`seed=${seed} data ${t.data_ms.toFixed(1)} ms · k-means++ ${t.centers_ms.toFixed(1)} ms (${out.kmeans_iterations} iterations) · fit ${t.fit_ms.toFixed(1)} ms · DARE ${t.lqr_ms.toFixed(1)} ms · total ${t.total_ms.toFixed(1)} ms`);
}
