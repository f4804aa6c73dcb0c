// The lab's words for the user: a setting in one line, and why a retrain failed. No DOM.
import { fmt } from './config.js';

export function describe(cfg) {
  const sub = cfg.kmeans > 0 && cfg.kmeans < cfg.samples ? ` · k-means on ${cfg.kmeans} of ${cfg.samples} samples` : '';
  return `T=${fmt(cfg.tau)} s · M=${cfg.observables} · ε=${fmt(cfg.dilation)}${cfg.scale ? ' · scaled states' : ''}${sub}`;
}

// Student-readable explanation of a failed retrain.
export function explain(stage, message) {
  const why = {
    config: 'This setting cannot be trained',
    centres: 'The observables could not be placed',
    fit: 'The Koopman model could not be fitted',
    lqr: 'The LQR has no stabilizing solution for this model',
    worker: 'The retrain stopped',
    memory: 'This setting needs more memory than the page\'s worker has',
  }[stage] ?? 'The retrain failed';
  return `${why}: ${message}`;
}

// The closed-loop health's level (docs/method.md §11: starts that end with MSE < 1): 'ok' when
// it holds at least three starts in four, 'some' when more than one in four, 'few' below.
export function healthLevel(h) {
  if (!h || !(h.trials > 0)) return 'few';
  if (4 * h.held >= 3 * h.trials) return 'ok';
  if (4 * h.held > h.trials) return 'some';
  return 'few';
}

// "holds 19 of 20 starts (MSE < 1)", with what a start is in its title.
export function healthText(h) {
  return `holds ${h.held} of ${h.trials} starts (MSE < 1)`;
}

export function healthTitle(h) {
  return `the controller run on the true plant from ${h.trials} seeded starts of this scenario, ${fmt(h.seconds)} s each: ` +
    `${h.held} end with a full-state MSE below 1 (docs/method.md §11), ${h.finite} stay finite; checked in ${Math.round(h.ms)} ms`;
}
