// The page's DOM-free words and settings (web/js/messages.js, web/js/config.js).
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { describe, explain } from '../../../web/js/messages.js';
import { DEFAULTS, parseConfig, toQuery } from '../../../web/js/config.js';

test('a setting in one line, and a failure in words', () => {
  assert.equal(describe({ ...DEFAULTS, tau: 2.37 }), 'T=2.37 s · M=9 · ε=1.1');
  assert.equal(describe({ ...DEFAULTS, scale: true, kmeans: 1000 }), 'T=2 s · M=9 · ε=1.1 · scaled states · k-means on 1000 of 50000 samples');
  assert.match(explain('lqr', 'no gain'), /^The LQR has no stabilizing solution for this model: no gain$/);
  assert.match(explain('nonsense', 'x'), /^The retrain failed: x$/);
});

test('a preset is accepted only from the list given, with the list in the warning', () => {
  const get = (q) => { const p = new URLSearchParams(q); return (k) => p.get(k); };
  assert.equal(parseConfig(get('preset=C'), { presets: ['A', 'C'] }).config.preset, 'C');
  const bad = parseConfig(get('preset=constructor'), { presets: ['A', 'C'] });
  assert.equal(bad.config.preset, '');
  assert.deepEqual(bad.warnings, ['preset=constructor is unknown (allowed: A, C); ignoring it']);
  assert.equal(toQuery(parseConfig(get('preset=A&T=3'), { presets: ['A'] }).config), 'T=3&preset=A');
});
