// The lab's settings from the URL or attributes (web/js/config.js): only trainable values are
// offered, and a bad value falls back to the default with a notice, never to a clamp.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseConfig, toQuery, DEFAULTS, LIMITS } from '../../../web/js/config.js';

const parse = (query) => { const q = new URLSearchParams(query); return parseConfig((k) => q.get(k)); };

test("T's range starts above Δt = 0.01 s (T ≤ Δt never trains)", () => {
  assert.ok(LIMITS.tau.min > 0.01);
  assert.ok(LIMITS.tau.min >= LIMITS.tau.step);
});

test('bad URL values fall back to the defaults, each with a notice', () => {
  const { config, warnings } = parse('T=-5&M=abc&eps=0');
  assert.equal(config.tau, DEFAULTS.tau);
  assert.equal(config.observables, DEFAULTS.observables);
  assert.equal(config.dilation, DEFAULTS.dilation);
  assert.equal(warnings.length, 3);
  assert.match(warnings[0], /^T=-5 is outside 0\.05…10; using the default 2$/);
  assert.match(warnings[1], /^M=abc is not a number; using the default 9$/);
  assert.match(warnings[2], /^eps=0 is outside 0\.1…20; using the default 1\.1$/);
  for (const q of ['T=0.01', 'T=', 'T=%20', 'T=Infinity', 'M=9999', 'N=1e9', 'eps=NaN']) {
    const r = parse(q);
    assert.deepEqual(r.config, DEFAULTS, q);
    assert.equal(r.warnings.length, 1, q);
  }
});

test('good values are kept, without a notice', () => {
  const { config, warnings } = parse('T=0.05&M=12&eps=20&N=20000');
  assert.deepEqual([config.tau, config.observables, config.dilation, config.samples], [0.05, 12, 20, 20000]);
  assert.deepEqual(warnings, []);
  const r = parse('M=7.6');
  assert.equal(r.config.observables, 8);
  assert.match(r.warnings[0], /must be a whole number; using 8/);
});

test('attributes fall back to the base they are read over', () => {
  const base = { ...DEFAULTS, tau: 3 };
  const { config, warnings } = parseConfig((k) => ({ tau: '-1' })[k] ?? null, { base });
  assert.equal(config.tau, 3);
  assert.match(warnings[0], /using the default 3$/);
});

test('the query string round-trips the settings', () => {
  const cfg = { ...DEFAULTS, tau: 0.5, observables: 20, dilation: 3.1 };
  assert.deepEqual(parse(toQuery(cfg)).config, cfg);
  assert.equal(toQuery(DEFAULTS), '');
});

test('numbers in the URL are rounded to what the controls show', () => {
  assert.equal(toQuery({ ...DEFAULTS, tau: 1.9999999999999543, preset: 'D' }), 'preset=D');
  assert.equal(toQuery({ ...DEFAULTS, tau: 0.30000000000000004, dilation: 6.000000000000001 }), 'T=0.3&eps=6');
  assert.equal(toQuery({ ...DEFAULTS, dilation: 1.25, samples: 12345 }), 'eps=1.25&N=12345');
});
