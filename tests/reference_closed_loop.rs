//! The authors' own saved closed-loop trajectories of Fig. 6 (walls-spring plant, T = 2,
//! ICs from MATLAB rng(0)/rng(5), each model with its K_stored), reproduced to 1e-11.

mod common;
use cck_lab::closed_loop::{closed_loop, Controller, SimConfig};
use cck_lab::model::Model;
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;

const MODEL_A: &str = "cartpole_tors_walls__tau_2_obs_3_eps_6_NOWALLS_NOSPRING.json";
const MODEL_B: &str = "cartpole_tors_walls__tau_2_obs_9_eps_1.1_0_wall_0_2_0.05.json";
const MODEL_C: &str = "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json";
const MODEL_D: &str = "cartpole_tors_walls__DMDc_tau_2_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json";

fn check(csv: &str, model: &str, seed: u32) {
    let rows = common::csv_plain(&format!("data/authors_fig6/{csv}"));
    assert_eq!(rows.len(), 5);
    let n = rows[0].len();
    assert_eq!(n, 1200);
    let m = Model::from_json(&common::read(&format!("models/{model}"))).unwrap();
    let cfg = SimConfig {
        params: Params::scenario(Scenario::WallsSpring, 2.0),
        integrator: Integrator::Euler,
        dt: DT,
        steps: n,
    };
    let z0 = IcGenerator::Fig6.generate(seed);
    for i in 0..5 {
        // The CSVs hold 15 significant digits (MATLAB writematrix).
        assert!((z0[i] - rows[i][0]).abs() <= 1e-14, "{csv}: initial state component {i}");
    }
    let t = closed_loop(&cfg, &Controller::from_model(&m), z0);
    assert!(t.finite());
    let mut worst = 0.0f64;
    for k in 0..n {
        for i in 0..5 {
            worst = worst.max((t.z[k][i] - rows[i][k]).abs());
        }
    }
    println!("{csv}: max |error| {worst:.2e}");
    assert!(worst <= 1e-11, "{csv}: max error {worst:e}");
}

#[test]
fn model_a_rng0() {
    check("klqr_nowalls_nospring_rng0.csv", MODEL_A, 0);
}
#[test]
fn model_a_rng5() {
    check("klqr_nowalls_nospring_rng5.csv", MODEL_A, 5);
}
#[test]
fn model_b_rng0() {
    check("klqr_nowalls_rng0.csv", MODEL_B, 0);
}
#[test]
fn model_b_rng5() {
    check("klqr_nowalls_rng5.csv", MODEL_B, 5);
}
#[test]
fn model_c_rng0() {
    check("klqr_rng0.csv", MODEL_C, 0);
}
#[test]
fn model_c_rng5() {
    check("cck_lqr_rng5.csv", MODEL_C, 5);
}
#[test]
fn model_d_rng5() {
    check("dmdc_lqr_rng5.csv", MODEL_D, 5);
}

#[test]
fn the_first_three_x_samples_do_not_depend_on_the_controller() {
    // The two-cycle delay (docs/method.md §3): u_k reaches x only at k + 3.
    let a = common::csv_plain("data/authors_fig6/klqr_nowalls_nospring_rng5.csv");
    let c = common::csv_plain("data/authors_fig6/cck_lqr_rng5.csv");
    for k in 0..3 {
        assert_eq!(a[0][k], c[0][k]);
    }
    assert_ne!(a[0][3], c[0][3]);
}
