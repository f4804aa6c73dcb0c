// The lab's words (web/js/messages.js): remedies that fit the setting, plain words for a model
// file the core cannot read, the closed-loop health's level.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { fitRemedies, plainModelError, healthLevel, healthText, healthTitle } from '../../../web/js/messages.js';
import { DEFAULTS, LIMITS } from '../../../web/js/config.js';

const LQR = 'LQR gain not obtainable: the computed gain leaves the model unstable (spectral radius of A − BK = 1.02); try fewer observables, a larger ε or another seed';
const PINV = 'the Gram matrix of the lifted data is singular (rank 6 of 14): some observables are redundant on these data — use fewer observables, a larger ε or more samples';

test('remedies do not point past a limit', () => {
  assert.equal(fitRemedies(LQR, { ...DEFAULTS }), LQR);
  assert.match(fitRemedies(LQR, { ...DEFAULTS, dilation: LIMITS.dilation.max }), /; try fewer observables or another seed$/);
  assert.match(fitRemedies(LQR, { ...DEFAULTS, observables: 1 }), /; try a larger ε or another seed$/);
  assert.match(fitRemedies(LQR, { ...DEFAULTS, observables: 1, dilation: 20 }), /; try another seed$/);
  assert.match(fitRemedies('x; try fewer observables or a larger ε', { ...DEFAULTS, dilation: 20 }), /; try fewer observables$/);
  assert.match(fitRemedies(PINV, { ...DEFAULTS, dilation: 20, samples: LIMITS.samples.max }), /— use fewer observables$/);
  assert.match(fitRemedies(PINV, { ...DEFAULTS, dilation: 20 }), /— use fewer observables or more samples$/);
});

test('a search that shows larger ε failing drops "a larger ε"', () => {
  assert.match(fitRemedies(LQR, { ...DEFAULTS }, { largerEpsFails: true }), /; try fewer observables or another seed$/);
});

test('messages without remedies are left alone', () => {
  const m = 'T = 0.01 s is not allowed: the pre-filter time constant must be larger than Δt = 0.01 s';
  assert.equal(fitRemedies(m, { ...DEFAULTS }), m);
});

test('a model file that is not JSON is said in plain words', () => {
  const s = plainModelError('not valid JSON: expected ident at line 1 column 2');
  assert.match(s, /^this file is not a model: it is not valid JSON \(line 1, column 2\); load a model/);
  assert.doesNotMatch(s, /expected ident/);
  assert.match(plainModelError('not valid JSON: EOF while parsing an object at line 3 column 7'), /it ends too early \(line 3, column 7\)/);
  assert.match(plainModelError('a model file must be a JSON object'), /^this file is not a model the lab can read: a model file must be a JSON object; /);
});

test('the health level follows the starts held', () => {
  const h = (held) => ({ trials: 20, held, finite: 20, seconds: 6, ms: 5 });
  assert.deepEqual([20, 15, 14, 6, 5, 0].map((n) => healthLevel(h(n))), ['ok', 'ok', 'some', 'some', 'few', 'few']);
  assert.equal(healthLevel(null), 'few');
  assert.equal(healthText(h(19)), 'holds 19 of 20 starts (MSE < 1)');
});

test('the health names the law it ran and counts up while an MPC is checked', () => {
  const base = { trials: 20, held: 18, finite: 20, seconds: 6, ms: 900 };
  assert.equal(healthText({ ...base, law: 'lqr' }), 'holds 18 of 20 starts (MSE < 1)');
  assert.equal(healthText({ ...base, law: { 'clipped-lqr': { u_max: 5 } } }), 'LQR clipped at ±5 N holds 18 of 20 starts (MSE < 1)');
  assert.equal(healthText({ ...base, law: { mpc: { horizon: 30, u_max: 5, f_max: null } } }), 'MPC holds 18 of 20 starts (MSE < 1)');
  const mpc = { mpc: { horizon: 30, u_max: 3, f_max: 2 } };
  assert.equal(healthText({ law: mpc, trials: 0, held: 0, checking: true, of: 20 }), 'MPC: checking on 20 starts…');
  assert.equal(healthText({ law: mpc, trials: 6, held: 5, checking: true, of: 20 }), 'MPC holds 5 of 6 starts so far (MSE < 1), checking 20…');
  assert.match(healthText({ law: mpc, trials: 0, held: 0, error: 'MPC: no terminal cost' }), /^MPC: the health check failed \(no terminal cost\)$/);
  assert.equal(healthText({ ...base, law: { 'clipped-lqr': { u_max: 3 } }, instead: 'the condensed Hessian …' }), 'no MPC for this model; LQR clipped at ±3 N runs and holds 18 of 20 starts (MSE < 1)');
  assert.match(healthTitle({ ...base, law: mpc, trials: 6, checking: true, of: 20 }), /^MPC run on the true plant from 6 of 20 seeded starts/);
});
