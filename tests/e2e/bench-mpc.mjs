// One step of the constrained MPC (docs/method.md §16) in the page's wasm core, in Node (one
// thread, nothing else on it), beside `cargo bench --bench mpc` (the same models, horizons and
// bounds), for docs/performance.md:
//   node tests/e2e/bench-mpc.mjs        (after `cargo xtask build-web`)
// The live lab (`Lab`) runs its MPC's own closed loop from seed 1 for 12 s, three times; each
// step is timed by the lab (performance.now around `Mpc::step`, the lift excluded, as the native
// bench) and counted by kind: the medians over the steps that solved a QP with a bound active
// ("constrained"), over those that needed none, and the largest. Then the condensing, a start
// the force bound cannot meet (softened), the closed-loop health check under the MPC (20 starts
// × 6 s, the worker's `check` request) and under the LQR, and the lab's real-time margin: the
// wall time of 1 s of simulated time.
import { readFileSync } from 'node:fs';

const pkg = process.env.PKG ? new URL(`file://${process.env.PKG.replace(/\/?$/, '/')}`) : new URL('../../web/pkg/', import.meta.url);
const { initSync, handle_request, Lab } = await import(new URL('cck_lab.js', pkg).href);
initSync({ module: readFileSync(new URL('cck_lab_bg.wasm', pkg)) });
const models = new URL('../../reference/models/', import.meta.url);
const clock = () => performance.now();
const median = (v) => { const s = [...v].sort((a, b) => a - b); return s.length ? s[Math.floor(s.length / 2)] : NaN; };
const ms = (v) => (Number.isFinite(v) ? `${v.toFixed(3)} ms` : '—');

const cases = [
  ['M = 9, H = 30 (Model C)', 'cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json', 'walls-spring', 30, 3],
  ['M = 25, H = 50 (§IV.B walls)', 'cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json', 'walls', 50, 20],
];
for (const [name, file, scenario, horizon, uMax] of cases) {
  const model = readFileSync(new URL(file, models), 'utf8');
  for (const [what, fMax] of [['u bound', Infinity], ['u and F bounds (F_max = 2)', 2]]) {
    const lab = new Lab(scenario, 2);
    lab.set_model_json(model);
    let t0 = performance.now();
    lab.set_control('mpc', horizon, uMax, fMax);
    const condense = performance.now() - t0;
    const qp = [], free = [];
    let worst = 0, wall = 0, sim = 0;
    for (let run = 0; run < 3; run++) {
      lab.reset(1);
      lab.set_control('lqr', 0, Infinity, Infinity);
      lab.set_control('mpc', horizon, uMax, fMax);
      t0 = performance.now();
      for (let k = 0; k < 1200 && lab.advance(1); k++) {
        const s = JSON.parse(lab.control_status());
        (s.last_kind === 'constrained' ? qp : free).push(s.solve_ms_last);
        worst = Math.max(worst, s.solve_ms_last);
      }
      wall += performance.now() - t0;
      sim += lab.t();
    }
    // The softened start of the native bench: |F₀| = 6 N over F_max = 1.
    lab.set_control('mpc', horizon, uMax, 1);
    lab.set_state([0.02, 0.1, 0, 0, 6]);
    const soft = [];
    for (let i = 0; i < 20; i++) {
      lab.set_state([0.02, 0.1, 0, 0, 6]);
      lab.advance(1);
      const s = JSON.parse(lab.control_status());
      if (s.last_kind === 'softened') soft.push(s.solve_ms_last);
    }
    console.log(`${name}, ${what}: condensing ${condense.toFixed(2)} ms · ${qp.length} of ${qp.length + free.length} steps solved a QP: median ${ms(median(qp))}, without a QP ${ms(median(free))}, largest ${ms(worst)} · softened start: median ${ms(median(soft))} (${soft.length} of 20 softened) · lab: ${(1000 * sim / wall).toFixed(0)} s simulated a second (the page needs 1)`);
    const control = { controller: 'mpc', horizon, u_max: uMax, ...(Number.isFinite(fMax) ? { f_max: fMax } : {}) };
    const check = JSON.parse(handle_request(JSON.stringify({ type: 'check', id: 1, model, scenario, control }), clock, () => {}));
    if (check.type !== 'checked') throw new Error(check.message);
    console.log(`  health check under the MPC: holds ${check.health.held} of ${check.health.trials} starts, ${check.health.ms.toFixed(0)} ms`);
    lab.free();
  }
  const lqr = JSON.parse(handle_request(JSON.stringify({ type: 'check', id: 2, model, scenario, control: { controller: 'lqr' } }), clock, () => {}));
  console.log(`${name}: health check under the LQR: holds ${lqr.health.held} of ${lqr.health.trials} starts, ${lqr.health.ms.toFixed(1)} ms`);
}
