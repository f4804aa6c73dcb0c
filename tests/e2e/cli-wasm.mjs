// The page's control laws give the CLI's numbers (docs/method.md §16): the wasm core in Node
// against the native `cck` on the same model, starts and bounds.
// - A run: the live lab (`Lab`, as the page steps it) from a start against `cck simulate
//   --controller …` row by row: x, θ, ẋ, θ̇, F and u, for the paper's LQR, the clipped LQR and
//   the MPC (with u and F bounds, and from a start the force bound cannot meet).
// - A batch: the worker's health check (`check` request, as the page's check worker sends it)
//   against `cck evaluate` on the same trials: starts held, finite, the summed LQR cost and the
//   MPC's step counts.
// Equal to 1e-12 relative: the same arithmetic natively and in wasm (the parity fixture's
// closed loop is bit for bit; the largest difference found is printed).
//   node tests/e2e/cli-wasm.mjs      (after the native build and `cargo xtask build-web`;
//   CCK=path/to/cck, else target/release/cck)
import { readFileSync } from 'node:fs';
import { execFileSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';

const root = new URL('../../', import.meta.url);
const pkg = process.env.PKG ? new URL(`file://${process.env.PKG.replace(/\/?$/, '/')}`) : new URL('web/pkg/', root);
const { initSync, handle_request, Lab, stride } = await import(new URL('cck_lab.js', pkg).href);
initSync({ module: readFileSync(new URL('cck_lab_bg.wasm', pkg)) });
const CCK = process.env.CCK ?? fileURLToPath(new URL('target/release/cck', root));
const S = stride();
const TOL = 1e-12;

function log(...a) { console.log('[cli-wasm]', ...a); }
function check(ok, what) { if (!ok) { console.error('[cli-wasm] FAILED:', what); process.exit(1); } log('ok:', what); }
const cck = (args) => execFileSync(CCK, args, { encoding: 'utf8', cwd: fileURLToPath(root), stdio: ['ignore', 'pipe', 'pipe'] });
const close = (a, b) => Math.abs(a - b) <= TOL * Math.max(1, Math.abs(a), Math.abs(b));
const relDiff = (a, b) => (a === b ? 0 : Math.abs(a - b) / Math.max(1, Math.abs(a), Math.abs(b)));

const MODEL_C = 'reference/models/cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json';
const MODEL_WALLS = 'reference/models/cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json';
// [what, model, scenario, start, law for Lab.set_control, flags for cck]
const runs = [
  ['the LQR', MODEL_C, 'walls-spring', [0.1, 0.2, 0, 0, 0], ['lqr', 0, Infinity, Infinity], []],
  ['the clipped LQR (u_max = 2 N)', MODEL_C, 'walls-spring', [0.1, 0.2, 0, 0, 0], ['lqr', 0, 2, Infinity], ['--u-max', '2']],
  ['the MPC (H = 30, u_max = 3 N, F_max = 2 N)', MODEL_C, 'walls-spring', [0.1, 0.2, 0, 0, 0], ['mpc', 30, 3, 2], ['--controller', 'mpc', '--horizon', '30', '--u-max', '3', '--f-max', '2']],
  ['the MPC from |F₀| = 6 N over F_max = 1 N (softened)', MODEL_C, 'walls-spring', [0.02, 0.1, 0, 0, 6], ['mpc', 20, 5, 1], ['--controller', 'mpc', '--horizon', '20', '--u-max', '5', '--f-max', '1']],
  ['the MPC on the §IV.B walls model (M = 25, H = 50, u_max = 20 N)', MODEL_WALLS, 'walls', [-0.05, 0.15, 0, 0, 0], ['mpc', 50, 20, Infinity], ['--controller', 'mpc', '--horizon', '50', '--u-max', '20']],
];
const STEPS = 400;
for (const [what, file, scenario, z0, law, flags] of runs) {
  const csv = cck(['simulate', '--scenario', scenario, '--tau', '2', '--x0', z0.join(','), '--steps', String(STEPS), '--model', file, ...flags]).trim().split('\n').slice(1).map((l) => l.split(',').map(Number));
  const lab = new Lab(scenario, 2);
  lab.set_model_json(readFileSync(new URL(file, root), 'utf8'));
  lab.set_control(...law);
  lab.set_state(z0);
  const h0 = lab.history().length / S;
  lab.advance(STEPS - 1);
  const h = lab.history();
  // Lab sample j holds z_j and the u applied at sample j − 1; the CLI's row k holds z_k and u_k.
  let worst = 0, bad = null;
  for (let k = 0; k < STEPS; k++) {
    const j = h0 - 1 + k;
    const z = Array.from(h.slice(j * S + 1, j * S + 6));
    const row = csv[k];
    const pairs = z.map((v, i) => [v, row[2 + i]]);
    if (k < STEPS - 1) pairs.push([h[(j + 1) * S + 6], row[7]]);
    for (const [a, b] of pairs) {
      worst = Math.max(worst, relDiff(a, b));
      if (!close(a, b) && !bad) bad = `sample ${k}: wasm ${a}, cck ${b}`;
    }
  }
  const s = JSON.parse(lab.control_status());
  check(csv.length === STEPS && !bad, `${what}: the lab's run is cck simulate's over ${STEPS} samples (largest relative difference ${worst.toExponential(1)}${s.controller === 'mpc' ? `; ${s.qp_steps} QP steps, ${s.infeasible_steps} softened` : ''})${bad ? `: ${bad}` : ''}`);
  lab.free();
}

// Batches: the check request against cck evaluate, 20 starts × 6 s.
const batches = [
  ['the clipped LQR (u_max = 2 N)', { controller: 'lqr', u_max: 2 }, ['--u-max', '2']],
  ['the MPC (H = 30, u_max = 3 N, F_max = 2 N)', { controller: 'mpc', horizon: 30, u_max: 3, f_max: 2 }, ['--controller', 'mpc', '--horizon', '30', '--u-max', '3', '--f-max', '2']],
  ['the MPC (H = 30, u_max = 1 N)', { controller: 'mpc', horizon: 30, u_max: 1 }, ['--controller', 'mpc', '--horizon', '30', '--u-max', '1']],
];
const model = readFileSync(new URL(MODEL_C, root), 'utf8');
for (const [what, control, flags] of batches) {
  const cli = JSON.parse(cck(['evaluate', '--model', MODEL_C, '--scenario', 'walls-spring', '--tau', '2', '--ics', 'walls-spring', '--trials', '20', '--steps', '600', ...flags]));
  const r = JSON.parse(handle_request(JSON.stringify({ type: 'check', id: 1, model, scenario: 'walls-spring', control, first: 0, trials: 20 }), () => performance.now(), () => {}));
  check(r.type === 'checked', `${what}: the check answers (${r.message ?? r.type})`);
  const held = Math.round(cli.frac_mse_below_1 * cli.trials);
  const same = r.health.trials === cli.trials && r.health.held === held && r.health.finite === cli.finite && close(r.lqr_cost_sum, cli.lqr_cost_sum)
    && (control.controller !== 'mpc' || (r.mpc.qp_steps === cli.mpc_qp_steps && r.mpc.infeasible_steps === cli.infeasible_steps && r.mpc.failed_steps === cli.mpc_failed_steps));
  check(same, `${what}: the page's health check is cck evaluate's batch (held ${r.health.held}/${held}, finite ${r.health.finite}/${cli.finite}, cost ${r.lqr_cost_sum}/${cli.lqr_cost_sum}${r.mpc ? `, QP steps ${r.mpc.qp_steps}/${cli.mpc_qp_steps}, softened ${r.mpc.infeasible_steps}/${cli.infeasible_steps}` : ''})`);
}
log('all checks passed');
