// The lab's settings from the URL or attributes (web/js/config.js): only trainable values are
// offered, and a bad value falls back to the default with a notice, never to a clamp.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { parseConfig, toQuery, DEFAULTS, LIMITS, controlArgs, controlMessage, describeControl } from '../../../web/js/config.js';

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

test('the control law is read, checked and written back', () => {
  const { config, warnings } = parse('ctrl=mpc&H=50&umax=5&fmax=2.5');
  assert.deepEqual([config.controller, config.horizon, config.umax, config.fmax], ['mpc', 50, 5, 2.5]);
  assert.deepEqual(warnings, []);
  assert.equal(toQuery(config), 'ctrl=mpc&H=50&umax=5&fmax=2.5');
  assert.deepEqual(controlArgs(config), ['mpc', 50, 5, 2.5]);
  assert.deepEqual(controlMessage(config), { controller: 'mpc', horizon: 50, u_max: 5, f_max: 2.5 });
  assert.equal(describeControl(config), 'MPC (H = 50, |u| ≤ 5 N, |F| ≤ 2.5 N)');
  // No bound: Infinity for the lab, absent in the protocol; F_max and H belong to the MPC alone.
  const lqr = { ...DEFAULTS, umax: 3, fmax: 2 };
  assert.deepEqual(controlArgs(DEFAULTS), ['lqr', 0, Infinity, Infinity]);
  assert.deepEqual(controlArgs(lqr), ['lqr', 0, 3, Infinity]);
  assert.deepEqual(controlMessage(lqr), { controller: 'lqr', u_max: 3 });
  assert.equal(describeControl(lqr), 'LQR clipped at |u| ≤ 3 N');
  assert.equal(describeControl(DEFAULTS), 'LQR');
  // Bad values fall back to the defaults, each with a notice naming what is allowed.
  const bad = parse('ctrl=pid&H=0&umax=-1&fmax=x');
  assert.deepEqual([bad.config.controller, bad.config.horizon, bad.config.umax, bad.config.fmax], ['lqr', 30, 0, 0]);
  assert.equal(bad.warnings.length, 4);
  assert.match(bad.warnings[0], /ctrl=pid is unknown \(allowed: lqr, mpc\)/);
  assert.match(bad.warnings.join(' '), /H=0 is outside 1…100/);
  assert.match(bad.warnings.join(' '), /umax=-1 is outside 0…50/);
});

test('the antialiasing setting is auto, on or off', () => {
  assert.equal(parse('').config.antialias, 'auto');
  assert.equal(parse('antialias=off').config.antialias, 'off');
  assert.equal(toQuery(parse('antialias=on').config), 'antialias=on');
  const bad = parse('antialias=2x');
  assert.equal(bad.config.antialias, 'auto');
  assert.match(bad.warnings[0], /antialias=2x is unknown \(allowed: auto, on, off\)/);
});
