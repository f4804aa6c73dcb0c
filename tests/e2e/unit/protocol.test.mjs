// The page's worker messages (web/js/protocol.js) against the protocol the core parses
// (src/web/protocol.rs): every request type the page sends is a `Request` variant there, with
// the fields it names, and the replies the page reads are `Reply` variants.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync } from 'node:fs';
import * as msg from '../../../web/js/protocol.js';

const rust = readFileSync(new URL('../../../src/web/protocol.rs', import.meta.url), 'utf8');
// The variants of `pub enum NAME` (kebab-case, as serde renames them) with their field names.
function variants(name) {
  const body = rust.slice(rust.indexOf(`pub enum ${name} {`));
  const end = body.indexOf('\n}\n');
  const out = new Map();
  const kebab = (v) => v.replace(/([a-z0-9])([A-Z])/g, '$1-$2').toLowerCase();
  for (const m of body.slice(0, end).matchAll(/^    ([A-Z]\w*)(?: \{([^}]*)\}|\(|,)/gm)) {
    const fields = [...(m[2] ?? '').matchAll(/(\w+):/g)].map((f) => f[1]);
    out.set(kebab(m[1]), fields);
  }
  return out;
}
const requests = variants('Request');
const replies = variants('Reply');

test('every request the page builds is a Request variant with its fields', () => {
  const config = { scenario: 'walls', tau: 2, observables: 5, dilation: 1.1, samples: 3000, seed: 1, method: 'cck' };
  const built = [msg.train(1, config), msg.score(2, config, 5), msg.prepare(3, config), msg.fitPart(4, config, { centres: [[0, 0, 0, 0, 0]], lo: 0, hi: 1 }),
    msg.fitLocal(5), msg.fitFinish(6), msg.kmeansPart(7, config, true),
    msg.check(8, '{}', 'walls', { controller: 'mpc', horizon: 30, u_max: 5 }, 0, 2)].map((t) => JSON.parse(t));
  built.push(JSON.parse(msg.train(9, config, { control: { controller: 'lqr', u_max: 5 } })));
  assert.equal(new Set(built.map((m) => m.type)).size, requests.size, 'one builder a request');
  for (const m of built) {
    assert.ok(requests.has(m.type), `${m.type} is not a Request variant of src/web/protocol.rs`);
    for (const k of Object.keys(m)) if (k !== 'type') assert.ok(requests.get(m.type).includes(k), `${m.type}.${k} is not a field in src/web/protocol.rs`);
  }
});

test('the replies worker.js writes are Reply variants', () => {
  for (const t of [msg.failed(1, 'worker', 'x'), msg.cancelled(1), msg.progress(1, 'data', 0), msg.memory(1), msg.hello()]) {
    const m = JSON.parse(t);
    assert.ok(replies.has(m.type), `${m.type} is not a Reply variant`);
  }
  for (const t of ['trained', 'failed', 'cancelled', 'scored', 'fit-split', 'fit-parts', 'fit-local-done', 'kmeans-done']) assert.ok(replies.has(t), t);
});

test('extra fields of a train request go along and a non-JSON message parses as null', () => {
  const m = JSON.parse(msg.train(9, {}, { fresh: true, split: false }));
  assert.deepEqual([m.type, m.id, m.fresh, m.split], ['train', 9, true, false]);
  assert.equal(msg.parse('{not json'), null);
});
