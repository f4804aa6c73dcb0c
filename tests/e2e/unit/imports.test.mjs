// The page's modules (web/cck-lab.js, web/js/*.js) import each other without circles.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { readFileSync, readdirSync } from 'node:fs';

const web = new URL('../../../web/', import.meta.url);
const files = ['cck-lab.js', ...readdirSync(new URL('js/', web)).filter((f) => f.endsWith('.js')).map((f) => `js/${f}`)];

test('the import graph of the page has no circles', () => {
  const edges = new Map();
  for (const f of files) {
    const src = readFileSync(new URL(f, web), 'utf8');
    const to = [...src.matchAll(/^import[^'"]*['"](\.[^'"]+)['"]/gm)].map((m) => new URL(m[1], new URL(f, web)).href.slice(web.href.length))
      .filter((p) => files.includes(p));
    edges.set(f, to);
  }
  assert.ok(edges.get('js/app.js').length >= 5, 'app.js imports its parts');
  const state = new Map(); // 1: on the path, 2: done
  const visit = (f, path) => {
    if (state.get(f) === 2) return;
    assert.notEqual(state.get(f), 1, `import circle: ${[...path, f].join(' → ')}`);
    state.set(f, 1);
    for (const g of edges.get(f)) visit(g, [...path, f]);
    state.set(f, 2);
  };
  for (const f of files) visit(f, []);
});

test('no page module is over 900 lines', () => {
  for (const f of files) {
    const n = readFileSync(new URL(f, web), 'utf8').split('\n').length;
    assert.ok(n <= 900, `${f}: ${n} lines`);
  }
});
