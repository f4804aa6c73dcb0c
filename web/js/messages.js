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
