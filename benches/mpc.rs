//! One step of the constrained MPC (docs/method.md §16): Model C (M = 9) at H = 30 and the
//! §IV.B walls model (M = 25) at H = 50, with the bounds active (the QP is solved) and with the
//! unconstrained plan feasible; and the condensing of each. `cargo bench --bench mpc`.

use cck_lab::closed_loop::{closed_loop, Controller, SimConfig};
use cck_lab::model::Model;
use cck_lab::mpc::{Condensed, Mpc, MpcSettings, StepKind};
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;
use criterion::{criterion_group, Criterion};
use std::hint::black_box;

fn model(name: &str) -> Model {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/models").join(name);
    Model::from_json(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// ψ of states along an LQR run: a step from each in turn.
fn states(m: &Model, scenario: Scenario, seed: u32) -> Vec<Vec<f64>> {
    let cfg = SimConfig { params: Params::scenario(scenario, 2.0), integrator: Integrator::Euler, dt: DT, steps: 120 };
    let obs = m.observables();
    let t = closed_loop(&cfg, &Controller::from_model(m), IcGenerator::for_scenario(scenario).generate(seed));
    t.z.iter()
        .filter(|z| z.iter().all(|v| v.is_finite()))
        .map(|z| {
            let mut psi = vec![0.0; obs.lifted_dim()];
            obs.lift_into(z, &mut psi);
            psi
        })
        .collect()
}

fn steps(c: &mut Criterion) {
    let mut g = c.benchmark_group("mpc");
    g.sample_size(30);
    let cases = [
        ("M9_H30", "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json", Scenario::WallsSpring, 30, 3.0),
        ("M25_H50", "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json", Scenario::Walls, 50, 20.0),
    ];
    for (name, file, scenario, horizon, u_max) in cases {
        let m = model(file);
        g.bench_function(format!("condense_{name}"), |b| {
            b.iter(|| Condensed::new(black_box(&m), MpcSettings { horizon, u_max: Some(u_max), f_max: Some(2.0) }).unwrap())
        });
        let psis = states(&m, scenario, 1);
        for (what, settings) in [
            ("u_bound", MpcSettings { horizon, u_max: Some(u_max), f_max: None }),
            ("u_and_f_bounds", MpcSettings { horizon, u_max: Some(u_max), f_max: Some(2.0) }),
        ] {
            let c = Condensed::new(&m, settings).unwrap();
            let mut mpc = Mpc::new(&c);
            // Only states where a bound is active: the QP is solved at every step measured.
            let active: Vec<&Vec<f64>> = psis.iter().filter(|p| mpc.step(p).kind != StepKind::Unconstrained).collect();
            assert!(!active.is_empty(), "{name}: no state activates the bounds");
            let mut i = 0;
            g.bench_function(format!("step_qp_{what}_{name}"), |b| {
                b.iter(|| {
                    i = (i + 1) % active.len();
                    black_box(mpc.step(active[i]).u)
                })
            });
        }
        let c = Condensed::new(&m, MpcSettings { horizon, u_max: None, f_max: None }).unwrap();
        let mut mpc = Mpc::new(&c);
        let mut i = 0;
        g.bench_function(format!("step_unconstrained_{name}"), |b| {
            b.iter(|| {
                i = (i + 1) % psis.len();
                black_box(mpc.step(&psis[i]).u)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, steps);

fn main() {
    cck_lab::par::join_pool();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
