// Fuzz target for the page's URL-query / element-attribute parser (web/js/config.js). That parser
// is JavaScript, so libFuzzer cannot instrument it: this is a seeded mutational fuzzer in node
// (no coverage feedback) that grows inputs from the corpus in fuzz/corpus/url_query by byte and
// token mutations and splices, and checks on every input that
//   - parseConfig never throws, for the URL (URLSearchParams) and for attributes (a Map);
//   - every value it returns is allowed: a known scenario, method, preset, control law and
//     antialiasing, numbers finite, within LIMITS, whole where they must be;
//   - every warning is one line of text that names the offending key;
//   - the configuration round-trips: parseConfig(toQuery(c)) gives c again, without warnings.
// A failing input is written to fuzz/artifacts/url_query/ and the process exits 1.
// Usage: node fuzz/url_query.mjs [seconds=20] [seed=1]
import { readdirSync, readFileSync, mkdirSync, writeFileSync } from 'node:fs';
import { dirname, join } from 'node:path';
import { fileURLToPath } from 'node:url';
import { DEFAULTS, LIMITS, SCENARIOS, METHODS, parseConfig, toQuery } from '../web/js/config.js';

const here = dirname(fileURLToPath(import.meta.url));
// The preset names, from their one list in the core (the page reads it from the wasm module).
const PRESETS = [...readFileSync(join(here, '..', 'src', 'presets.rs'), 'utf8').matchAll(/key: "([^"]+)"/g)].map((m) => m[1]);
if (PRESETS.length < 2) throw new Error('no presets found in src/presets.rs');
const seconds = Number(process.argv[2] ?? 20);
let state = (Number(process.argv[3] ?? 1) >>> 0) || 1;
const rand = () => { state ^= state << 13; state >>>= 0; state ^= state >>> 17; state ^= state << 5; state >>>= 0; return state / 4294967296; };
const pick = (xs) => xs[Math.floor(rand() * xs.length)];

const corpusDir = join(here, 'corpus', 'url_query');
const corpus = readdirSync(corpusDir).map((f) => readFileSync(join(corpusDir, f), 'utf8'));
const KEYS = ['scenario', 'T', 'tau', 'M', 'observables', 'eps', 'dilation', 'epsilon', 'N', 'samples', 'kmeans', 'kmeans_sample', 'seed', 'method', 'preset', 'speed', 'scale', 'backend', 'autoplay',
  'ctrl', 'controller', 'H', 'horizon', 'umax', 'u_max', 'u-max', 'fmax', 'f_max', 'f-max', 'antialias', 'aa'];
const VALUES = ['', '0', '-0', '1', '2', '0.01', '0.009', '10', '10.0001', '40', '41', '1e308', '1e400', '-1e400', '5e-324', 'NaN', 'Infinity',
  '-Infinity', '0x10', '0b1', '1_000', ' 5', '5 ', '\u0663', '1,5', '2.5', '4294967295', '4294967296', '-1', 'walls', 'canonical', 'walls-spring',
  'cck', 'DMDc', 'A', 'aware', 'true', 'off', 'YES', 'lqr', 'MPC', 'auto', 'on', '0.5', '50', '50.5', '100', '101', 'toString', '__proto__', 'constructor', 'hasOwnProperty', '<img src=x onerror=alert(1)>', '%', '%zz', '%00', '\u{1F600}', '\ud800'];
const CHARS = ['&', '=', '%', '+', '#', '?', ';', ' ', '.', '-', 'e', '0', '9', '\n', '\u0000', 'é', '\u202e'];

function mutate(s) {
  const n = 1 + Math.floor(rand() * 4);
  for (let i = 0; i < n; i++) {
    const at = Math.floor(rand() * (s.length + 1));
    switch (Math.floor(rand() * 7)) {
      case 0: s = s.slice(0, at) + pick(CHARS) + s.slice(at); break;
      case 1: s = s.slice(0, at) + s.slice(at + 1 + Math.floor(rand() * 4)); break;
      case 2: { const v = pick(VALUES); s = `${s}&${pick(KEYS)}=${v.isWellFormed() ? encodeURIComponent(v) : v}`; break; }
      case 3: s = `${s}&${pick(KEYS)}=${pick(VALUES)}`; break;
      case 4: s = s.slice(0, at) + pick(corpus).slice(Math.floor(rand() * 8)); break;
      case 5: s = s.slice(0, at) + String.fromCharCode(Math.floor(rand() * 0x3000)) + s.slice(at); break;
      default: s = s.replace(/=[^&]*/, `=${pick(VALUES)}`);
    }
  }
  return s.length > 4000 ? s.slice(0, 4000) : s;
}

const INTEGER = { observables: true, samples: true, kmeans: true, seed: true, horizon: true };
function check(config, warnings) {
  const problems = [];
  for (const k of Object.keys(DEFAULTS)) if (!(k in config)) problems.push(`missing ${k}`);
  if (!SCENARIOS.some(([id]) => id === config.scenario)) problems.push(`scenario ${config.scenario}`);
  if (!METHODS.some(([id]) => id === config.method)) problems.push(`method ${config.method}`);
  if (config.preset !== '' && !PRESETS.includes(config.preset)) problems.push(`preset ${config.preset}`);
  if (typeof config.scale !== 'boolean') problems.push(`scale ${config.scale}`);
  if (!['lqr', 'mpc'].includes(config.controller)) problems.push(`controller ${config.controller}`);
  if (!['auto', 'on', 'off'].includes(config.antialias)) problems.push(`antialias ${config.antialias}`);
  for (const [k, lim] of Object.entries(LIMITS)) {
    const v = config[k];
    if (typeof v !== 'number' || !Number.isFinite(v) || v < lim.min || v > lim.max) problems.push(`${k} = ${v} outside ${lim.min}…${lim.max}`);
    if (INTEGER[k] && !Number.isInteger(v)) problems.push(`${k} = ${v} is not whole`);
  }
  for (const w of warnings) {
    if (typeof w !== 'string' || !w.length) problems.push(`warning ${w}`);
    else if (!KEYS.some((k) => w.startsWith(`${k}=`))) problems.push(`warning does not name its key: ${w}`);
  }
  return problems;
}

function runOne(q) {
  const problems = [];
  let parsed;
  try {
    const p = new URLSearchParams(q);
    parsed = parseConfig((k) => p.get(k), { presets: PRESETS });
    const attrs = new Map([...p.entries()]);
    check(parseConfig((k) => attrs.get(k) ?? null, { presets: PRESETS }).config, []).forEach((x) => problems.push(`attributes: ${x}`));
  } catch (e) {
    return [`threw ${e?.stack ?? e}`];
  }
  problems.push(...check(parsed.config, parsed.warnings));
  const back = new URLSearchParams(toQuery(parsed.config));
  const again = parseConfig((k) => back.get(k), { presets: PRESETS });
  if (again.warnings.length) problems.push(`round trip warns: ${again.warnings.join('; ')}`);
  for (const k of Object.keys(DEFAULTS)) {
    if (!Object.is(again.config[k], parsed.config[k])) problems.push(`round trip changed ${k}: ${parsed.config[k]} → ${again.config[k]}`);
  }
  return problems;
}

const t0 = Date.now();
let runs = 0;
const pool = [...corpus];
while ((Date.now() - t0) / 1000 < seconds) {
  const q = runs < corpus.length ? corpus[runs] : mutate(pick(pool));
  const problems = runOne(q);
  runs++;
  if (problems.length) {
    const dir = join(here, 'artifacts', 'url_query');
    mkdirSync(dir, { recursive: true });
    const file = join(dir, `crash-${runs}`);
    writeFileSync(file, q);
    console.error(`url_query: FAILED on ${JSON.stringify(q)} (saved to ${file}):\n  ${problems.join('\n  ')}`);
    process.exit(1);
  }
  if (pool.length < 5000 && rand() < 0.01) pool.push(q); // keep some mutants as parents
}
console.log(`url_query: ${runs} inputs in ${((Date.now() - t0) / 1000).toFixed(1)} s, no failure (corpus ${corpus.length} seeds)`);
