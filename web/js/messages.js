// The lab's words for the user: a setting in one line, and why a retrain failed. No DOM.
import { fmt, LIMITS } from './config.js';

export function describe(cfg) {
  const sub = cfg.kmeans > 0 && cfg.kmeans < cfg.samples ? ` · k-means on ${cfg.kmeans} of ${cfg.samples} samples` : '';
  return `T=${fmt(cfg.tau)} s · M=${cfg.observables} · ε=${fmt(cfg.dilation)}${cfg.scale ? ' · scaled states' : ''}${sub}`;
}

// The core's remedies ("try fewer observables, a larger ε or another seed") as they fit the
// setting: no remedy that points past a limit (a larger ε at ε = 20, fewer observables at
// M = 1, more samples at the page's largest N) or against what the search has shown
// (`largerEpsFails`: every larger ε scored at this M failed). `cfg`: the lab's settings.
export function fitRemedies(message, cfg, { largerEpsFails = false } = {}) {
  if (!cfg) return message;
  return message.replace(/(try|use) (fewer observables(?:, a larger ε)?(?:,? (?:or )?(?:a larger ε|another seed|more samples))*)$/, (_, verb, list) => {
    const offered = [
      ['fewer observables', cfg.observables > LIMITS.observables.min],
      ['a larger ε', cfg.dilation < LIMITS.dilation.max && !largerEpsFails],
      ['more samples', cfg.samples < LIMITS.samples.max],
      ['another seed', true],
    ].filter(([r, ok]) => ok && list.includes(r)).map(([r]) => r);
    if (!offered.length) offered.push('another seed');
    const words = offered.length > 1 ? `${offered.slice(0, -1).join(', ')} or ${offered[offered.length - 1]}` : offered[0];
    return `${verb} ${words}`;
  });
}

// A model file the core could not read, in plain words with the remedy (`message`: the core's,
// e.g. "not valid JSON: expected ident at line 1 column 2").
export function plainModelError(message) {
  const remedy = 'load a model exported from this lab or written by `cck train --out`, or one of the authors\' model files';
  const json = /^not valid JSON: (.*?)(?: at line (\d+) column (\d+))?$/.exec(message);
  if (json) {
    const at = json[2] ? ` (line ${json[2]}, column ${json[3]})` : '';
    const why = /EOF while parsing/.test(json[1]) ? 'it is not valid JSON: it ends too early' : 'it is not valid JSON';
    return `this file is not a model: ${why}${at}; ${remedy}`;
  }
  return `this file is not a model the lab can read: ${message}; ${remedy}`;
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

// Who the health speaks of (h.law, src/mpc ControlLaw's JSON): nothing for the paper's LQR,
// "LQR clipped at ±5 N", "MPC".
export function lawName(law) {
  if (law && typeof law === 'object' && law['clipped-lqr']) return `LQR clipped at ±${fmt(law['clipped-lqr'].u_max)} N`;
  if (law && typeof law === 'object' && law.mpc) return 'MPC';
  return '';
}

// "holds 19 of 20 starts (MSE < 1)", "MPC holds 7 of 8 starts so far (MSE < 1), checking 20…",
// with what a start is in its title.
export function healthText(h) {
  const who = lawName(h.law);
  if (h.error) return `${who || 'the controller'}: the health check failed (${h.error.replace(/^MPC: /, '')})`;
  // The MPC could not run with this model (h.instead says why): the health is the LQR's that runs.
  if (h.instead) return `no MPC for this model; ${who || 'the LQR'} runs and holds ${h.held} of ${h.trials} starts (MSE < 1)`;
  if (h.checking && !h.trials) return `${who || 'LQR'}: checking on ${h.of} starts…`;
  const text = `${who ? `${who} ` : ''}holds ${h.held} of ${h.trials} starts`;
  return h.checking ? `${text} so far (MSE < 1), checking ${h.of}…` : `${text} (MSE < 1)`;
}

export function healthTitle(h) {
  const who = lawName(h.law) || 'the controller';
  if (h.error) return `${who} could not be checked on the true plant: ${h.error}`;
  if (h.instead) return `the MPC cannot run with this model (${h.instead}); ${who} runs instead, checked from ${h.trials} seeded starts: ${h.held} end with a full-state MSE below 1`;
  return `${who} run on the true plant from ${h.checking ? `${h.trials} of ${h.of}` : h.trials} seeded starts of this scenario, ${fmt(h.seconds)} s each: ` +
    `${h.held} end with a full-state MSE below 1 (docs/method.md §11), ${h.finite} stay finite; checked in ${Math.round(h.ms)} ms`;
}
