//! One step of the constrained MPC (docs/method.md §16): Model C (M = 9) at H = 30 and the
//! §IV.B walls model (M = 25) at H = 50, at states of the MPC's own closed loop where a bound is
//! active (the QP is solved), with the unconstrained plan feasible, and from a start the force
//! bound cannot meet (softened); and the condensing of each. `cargo bench --bench mpc`.

use cck_lab::closed_loop::{closed_loop, policy_loop, Controller, SimConfig};
use cck_lab::mpc::MpcPolicy;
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

fn sim(scenario: Scenario) -> SimConfig {
    SimConfig { params: Params::scenario(scenario, 2.0), integrator: Integrator::Euler, dt: DT, steps: 120 }
}

/// ψ of the states of a run (the MPC's own with `settings`, else the LQR's): a step from each in turn.
fn states(m: &Model, scenario: Scenario, seed: u32, settings: Option<MpcSettings>) -> Vec<Vec<f64>> {
    let cfg = sim(scenario);
    let obs = m.observables();
    let z0 = IcGenerator::for_scenario(scenario).generate(seed);
    let t = match settings {
        Some(s) => {
            let c = Condensed::new(m, s).unwrap();
            policy_loop(&cfg, &mut MpcPolicy::new(&obs, c.clone(), || 0.0), z0)
        }
        None => closed_loop(&cfg, &Controller::from_model(m), z0),
    };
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
        let psis = states(&m, scenario, 1, None);
        for (what, settings) in [
            ("u_bound", MpcSettings { horizon, u_max: Some(u_max), f_max: None }),
            ("u_and_f_bounds", MpcSettings { horizon, u_max: Some(u_max), f_max: Some(2.0) }),
        ] {
            let c = Condensed::new(&m, settings).unwrap();
            let mut mpc = Mpc::new(c.clone());
            // Only states where a bound is active and can be met: one QP at every step measured.
            let own = states(&m, scenario, 1, Some(settings));
            let active: Vec<&Vec<f64>> = own.iter().filter(|p| mpc.step(p).kind == StepKind::Constrained).collect();
            assert!(!active.is_empty(), "{name}: no state activates the bounds");
            let mut i = 0;
            g.bench_function(format!("step_qp_{what}_{name}"), |b| {
                b.iter(|| {
                    i = (i + 1) % active.len();
                    black_box(mpc.step(active[i]).u)
                })
            });
        }
        // A start 5 N above the force bound: the QP fails, the least-violation LP and the widened QP follow.
        let c = Condensed::new(&m, MpcSettings { horizon, u_max: Some(u_max), f_max: Some(1.0) }).unwrap();
        let mut mpc = Mpc::new(c.clone());
        let obs = m.observables();
        let mut psi = vec![0.0; obs.lifted_dim()];
        obs.lift_into(&[0.02, 0.1, 0.0, 0.0, 6.0], &mut psi);
        assert_eq!(mpc.step(&psi).kind, StepKind::Softened);
        g.bench_function(format!("step_softened_{name}"), |b| b.iter(|| black_box(mpc.step(black_box(&psi)).u)));
        let c = Condensed::new(&m, MpcSettings { horizon, u_max: None, f_max: None }).unwrap();
        let mut mpc = Mpc::new(c.clone());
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
