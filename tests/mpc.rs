//! The constrained Koopman MPC (docs/method.md §16): with no active bound it is the LQR; every
//! QP it solves meets its KKT conditions; its bounds hold on the true plant; an infeasible start
//! is softened, counted and survived; and the `cck` flags that choose it are checked.

mod common;
use cck_lab::closed_loop::{closed_loop, policy_loop, ClippedLqr, Controller, SimConfig};
use cck_lab::mpc::{ControlLaw, MpcPolicy};
use cck_lab::evaluate::{stream, stream_law, PreparedLaw};
use cck_lab::model::Model;
use cck_lab::mpc::{Condensed, Mpc, MpcSettings, StepKind, F_INDEX};
use cck_lab::pipeline::{train, TrainConfig};
use cck_lab::plant::{Integrator, Params, Scenario, State, DT};
use cck_lab::rng::IcGenerator;
use proptest::prelude::*;
use std::process::Command;
use std::sync::OnceLock;

const MODEL_C: &str = "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json";
const WALLS: &str = "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json";

fn reference(name: &str) -> Model {
    Model::from_json(&common::read(&format!("models/{name}"))).unwrap()
}

/// Model C, the §IV.B walls model and two freshly trained walls-spring models (M = 9 and 5).
fn models() -> &'static [Model] {
    static MODELS: OnceLock<Vec<Model>> = OnceLock::new();
    MODELS.get_or_init(|| {
        let trained = |m, eps, seed| train(&TrainConfig::paper(Scenario::WallsSpring, 2.0, m, eps, 4000, seed), &|| 0.0, &mut |_| {}).unwrap().model;
        vec![reference(MODEL_C), reference(WALLS), trained(9, 1.1, 3), trained(5, 2.0, 11)]
    })
}

fn sim(scenario: Scenario, steps: usize) -> SimConfig {
    SimConfig { params: Params::scenario(scenario, 2.0), integrator: Integrator::Euler, dt: DT, steps }
}

fn scenario_of(m: &Model) -> Scenario {
    m.scenario.unwrap_or(Scenario::WallsSpring)
}

/// States met along LQR runs from a few seeds (not only the ICs): the MPC must agree everywhere.
fn lqr_states(m: &Model, seeds: std::ops::Range<u32>, every: usize) -> Vec<State> {
    let s = scenario_of(m);
    let cfg = sim(s, 300);
    let ctrl = Controller::from_model(m);
    seeds
        .flat_map(|seed| {
            let t = closed_loop(&cfg, &ctrl, IcGenerator::for_scenario(s).generate(seed));
            t.z.into_iter().step_by(every).filter(|z| z.iter().all(|v| v.is_finite())).collect::<Vec<_>>()
        })
        .collect()
}

/// With no bound (or bounds far away) the MPC's first move is the LQR's u = −K·ψ of the same
/// DARE, to 1e-6 relative to Σ|K_i·ψ_i|, by the unconstrained path and by the QP solver alike.
#[test]
fn with_no_active_bound_the_mpc_is_the_lqr() {
    for (mi, m) in models().iter().enumerate() {
        let obs = m.observables();
        for settings in [MpcSettings::default(), MpcSettings { horizon: 12, u_max: Some(1e7), f_max: Some(1e7) }] {
            let c = Condensed::new(m, settings).unwrap();
            if mi >= 2 {
                // A trained model's K is this DARE's, bit for bit.
                assert_eq!(c.lqr_gain, m.k);
            }
            let mut mpc = Mpc::new(c.clone());
            let mut worst = 0.0f64;
            for z in lqr_states(m, 0..4, 7) {
                let mut psi = vec![0.0; obs.lifted_dim()];
                obs.lift_into(&z, &mut psi);
                let lqr: f64 = -c.lqr_gain.iter().zip(&psi).map(|(k, p)| k * p).sum::<f64>();
                let scale: f64 = c.lqr_gain.iter().zip(&psi).map(|(k, p)| (k * p).abs()).sum::<f64>().max(1e-300);
                let free = mpc.step(&psi);
                assert_eq!(free.kind, StepKind::Unconstrained);
                let qp = mpc.step_qp(&psi);
                assert_eq!(qp.kind, StepKind::Constrained, "model {mi}");
                worst = worst.max((free.u - lqr).abs() / scale).max((qp.u - lqr).abs() / scale);
            }
            println!("model {mi}, H = {}: worst relative difference {worst:.2e}", settings.horizon);
            assert!(worst <= 1e-6, "model {mi}, {settings:?}: {worst:e}");
        }
    }
}

/// Every QP solved along closed-loop runs with active bounds meets its KKT conditions.
#[test]
fn every_solve_meets_its_kkt_conditions() {
    for (mi, m) in models().iter().enumerate() {
        let s = scenario_of(m);
        let cfg = sim(s, 200);
        let obs = m.observables();
        for settings in [MpcSettings { horizon: 20, u_max: Some(4.0), f_max: None }, MpcSettings { horizon: 30, u_max: Some(10.0), f_max: Some(2.0) }] {
            let c = Condensed::new(m, settings).unwrap();
            let mut mpc = Mpc::new(c.clone());
            let mut z = IcGenerator::for_scenario(s).generate(1);
            let (mut solves, mut worst) = (0, 0.0f64);
            let mut psi = vec![0.0; obs.lifted_dim()];
            for _ in 0..cfg.steps {
                obs.lift_into(&z, &mut psi);
                let step = mpc.step(&psi);
                assert_ne!(step.kind, StepKind::Fallback, "model {mi}");
                if let Some(kkt) = step.kkt {
                    solves += 1;
                    worst = worst.max(kkt.max());
                }
                z = cck_lab::plant::step(&cfg.params, &z, step.u, DT, cfg.integrator);
            }
            println!("model {mi}, {settings:?}: {solves} solves, worst KKT residual {worst:.2e}");
            assert!(solves > 0, "model {mi}: the bounds were never active");
            assert!(worst <= 1e-6, "model {mi}: KKT residual {worst:e}");
        }
    }
}

/// A start with |F₀| far above F_max cannot meet the force bound: the MPC softens it, counts the
/// steps, and the run stays finite and comes back within the bound.
#[test]
fn an_infeasible_start_is_softened_counted_and_survived() {
    let m = &models()[0];
    let cfg = sim(Scenario::WallsSpring, 1200);
    let settings = MpcSettings { horizon: 30, u_max: Some(10.0), f_max: Some(1.0) };
    let c = Condensed::new(m, settings).unwrap();
    let obs = m.observables();
    let mut p = MpcPolicy::new(&obs, c.clone(), || 0.0);
    let t = policy_loop(&cfg, &mut p, [0.02, 0.1, 0.0, 0.0, 6.0]);
    assert!(t.finite());
    assert!(p.stats.infeasible_steps > 0 && p.stats.max_slack > 0.0, "{:?}", p.stats);
    assert_eq!(p.stats.failed_steps, 0);
    assert!(t.u.iter().all(|u| u.abs() <= 10.0));
    // F decays at the filter's pace (F⁺ = 0.995·F + 0.005·u): back within the bound, it stays.
    let back = t.z.iter().position(|z| z[F_INDEX].abs() <= 1.0 + 1e-9).unwrap();
    assert!(t.z[back..].iter().all(|z| z[F_INDEX].abs() <= 1.0 + 1e-6), "F left the bound after sample {back}");
    assert!(p.stats.infeasible_steps as usize <= back + 1);
    // A batch counts them too, and its runs stay finite.
    let law = PreparedLaw::new(m, ControlLaw::Mpc(settings)).unwrap();
    let (tally, stats) = stream_law(&sim(Scenario::WallsSpring, 100), m, &law, &|| 0.0, IcGenerator::WallsSpring, 0, 4, |_| true);
    assert_eq!(tally.trials, 4);
    assert!(stats.unwrap().steps == 4 * 99);
}

fn model_index() -> impl Strategy<Value = usize> {
    0usize..4
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]

    /// On the true plant: |u_k| ≤ u_max at every sample, and |F_k| ≤ F_max whenever the start
    /// meets the force bound (then no step needs the slack).
    #[test]
    fn the_bounds_hold_on_the_true_plant(
        mi in model_index(),
        u_max in 0.5f64..40.0,
        f_max in prop::option::of(0.3f64..15.0),
        horizon in 1usize..40,
        seed in 0u32..10_000,
    ) {
        let m = &models()[mi];
        let s = scenario_of(m);
        let cfg = sim(s, 250);
        let settings = MpcSettings { horizon, u_max: Some(u_max), f_max };
        let c = Condensed::new(m, settings).unwrap();
        let obs = m.observables();
        let mut p = MpcPolicy::new(&obs, c.clone(), || 0.0);
        let z0 = IcGenerator::for_scenario(s).generate(seed);
        let t = policy_loop(&cfg, &mut p, z0);
        prop_assert_eq!(p.stats.failed_steps, 0);
        for (k, u) in t.u.iter().enumerate() {
            prop_assert!(u.is_nan() || u.abs() <= u_max, "sample {}: u = {} > {}", k, u, u_max);
        }
        if let Some(f_max) = f_max {
            if z0[F_INDEX].abs() <= f_max {
                prop_assert_eq!(p.stats.infeasible_steps, 0);
                for (k, z) in t.z.iter().enumerate() {
                    prop_assert!(z[F_INDEX].is_nan() || z[F_INDEX].abs() <= f_max * (1.0 + 1e-6), "sample {}: F = {} > {}", k, z[F_INDEX], f_max);
                }
            }
        }
    }
}

/// The clipped LQR is the LQR while the clip is not reached, bit for bit; the LQR chosen as a
/// law runs the paper's loop bit for bit.
#[test]
fn the_lqr_laws_run_the_papers_loop() {
    let m = &models()[0];
    let cfg = sim(Scenario::WallsSpring, 1200);
    let ctrl = Controller::from_model(m);
    let z0 = IcGenerator::Fig6.generate(5);
    let lqr = closed_loop(&cfg, &ctrl, z0);
    let wide = policy_loop(&cfg, &mut ClippedLqr { lqr: &ctrl, u_max: 1e9 }, z0);
    assert_eq!(format!("{:?}", lqr.z), format!("{:?}", wide.z));
    let (as_law, stats) = PreparedLaw::new(m, ControlLaw::Lqr).unwrap().run(&cfg, z0, &|| 0.0);
    assert!(stats.is_none());
    assert_eq!(format!("{:?}", lqr.z), format!("{:?}", as_law.z));
    let clipped = policy_loop(&cfg, &mut ClippedLqr { lqr: &ctrl, u_max: 3.0 }, z0);
    assert!(clipped.u.iter().all(|u| u.abs() <= 3.0));
    assert!(lqr.u.iter().any(|u| u.abs() > 3.0));
    // A batch under the plain LQR law is the paper's batch.
    let short = sim(Scenario::WallsSpring, 300);
    let law = PreparedLaw::new(m, ControlLaw::Lqr).unwrap();
    let (a, _) = stream_law(&short, m, &law, &|| 0.0, IcGenerator::WallsSpring, 0, 50, |_| true);
    let b = stream(&short, m, IcGenerator::WallsSpring, 0, 50, |_| true);
    assert_eq!(format!("{:?}", a.summary()), format!("{:?}", b.summary()));
}

#[test]
fn bad_settings_are_named() {
    let m = &models()[0];
    for (s, word) in [
        (MpcSettings { horizon: 0, ..MpcSettings::default() }, "horizon"),
        (MpcSettings { horizon: 10_000, ..MpcSettings::default() }, "horizon"),
        (MpcSettings { u_max: Some(0.0), ..MpcSettings::default() }, "u_max"),
        (MpcSettings { f_max: Some(f64::NAN), ..MpcSettings::default() }, "F_max"),
    ] {
        let e = Condensed::new(m, s).unwrap_err().to_string();
        assert!(e.contains(word), "{e}");
    }
}

// ---- the `cck` flags ----

fn cck(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cck")).args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

fn model_path(name: &str) -> String {
    common::reference_dir().join("models").join(name).display().to_string()
}

const SIM: [&str; 8] = ["simulate", "--scenario", "walls-spring", "--tau", "2", "--x0", "0.05,0.3,0,0,0", "--steps"];

fn simulate(extra: &[&str]) -> (i32, String, String) {
    let model = model_path(MODEL_C);
    let mut args: Vec<&str> = SIM.to_vec();
    args.extend(["200", "--model", &model]);
    args.extend(extra);
    cck(&args)
}

#[test]
fn bad_controller_flags_are_refused_naming_the_flag() {
    for (extra, flag, says) in [
        (&["--controller", "pid"][..], "--controller", "lqr or mpc"),
        (&["--controller", "mpc", "--horizon", "0"], "--horizon", "from 1 to"),
        (&["--controller", "mpc", "--horizon", "2.5"], "--horizon", "whole number"),
        (&["--controller", "mpc", "--u-max", "0"], "--u-max", "> 0"),
        (&["--controller", "mpc", "--u-max", "-3"], "--u-max", "> 0"),
        (&["--controller", "mpc", "--u-max", "abc"], "--u-max", "not a number"),
        (&["--controller", "mpc", "--f-max", "inf"], "--f-max", "finite"),
        (&["--f-max", "5"], "--f-max", "not allowed with --controller lqr"),
        (&["--horizon", "20"], "--horizon", "not allowed with --controller lqr"),
    ] {
        let (code, out, err) = simulate(extra);
        assert_ne!(code, 0, "{extra:?}");
        assert!(out.is_empty(), "{extra:?}: output before the error");
        assert!(err.contains(flag) && err.contains(says), "{extra:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    for extra in [&["--controller", "mpc"][..], &["--u-max", "3"]] {
        let (code, out, err) = cck(&[&SIM[..], &["10"], extra].concat());
        assert_ne!(code, 0);
        assert!(out.is_empty() && err.contains("--model"), "{err}");
    }
}

#[test]
fn simulate_runs_the_mpc_within_its_bounds() {
    let (code, out, err) = simulate(&["--controller", "mpc", "--u-max", "3", "--f-max", "2", "--horizon", "25"]);
    assert_eq!(code, 0, "{err}");
    let rows: Vec<Vec<f64>> = out.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), 200);
    assert!(rows.iter().all(|r| r.iter().all(|v| v.is_finite())));
    assert!(rows.iter().all(|r| r[7].abs() <= 3.0 && r[6].abs() <= 2.0 * (1.0 + 1e-6)));
    assert!(rows.iter().any(|r| r[7].abs() > 2.9), "the bound was never reached");
    // The clipped LQR: the same CSV contract, clipped.
    let (code, out, err) = simulate(&["--u-max", "3"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.lines().skip(1).all(|l| l.rsplit(',').next().unwrap().parse::<f64>().unwrap().abs() <= 3.0));
}

#[test]
fn evaluate_reports_the_controller() {
    let model = model_path(MODEL_C);
    let base = ["evaluate", "--model", &model, "--scenario", "walls-spring", "--tau", "2", "--ics", "walls-spring", "--trials", "6", "--steps", "300"];
    let (code, out, err) = cck(&[&base[..], &["--controller", "mpc", "--u-max", "5", "--f-max", "0.5"]].concat());
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["controller"], "mpc");
    assert_eq!(v["horizon"], 30);
    assert_eq!(v["u_max"], 5.0);
    assert_eq!(v["f_max"], 0.5);
    // walls-spring ICs draw F₀ in [0, 1]: starts above 0.5 N are softened.
    assert!(v["infeasible_steps"].as_u64().unwrap() > 0, "{v}");
    assert!(v["mpc_solve_ms_p50"].as_f64().unwrap() > 0.0);
    assert!(v["mpc_solve_ms_max"].as_f64().unwrap() >= v["mpc_solve_ms_p50"].as_f64().unwrap());
    let (code, out, err) = cck(&base);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["controller"], "lqr");
    assert!(v["horizon"].is_null() && v["u_max"].is_null() && v["f_max"].is_null() && v["mpc_solve_ms_p50"].is_null());
    assert_eq!(v["infeasible_steps"], 0);
    let (_, out, _) = cck(&[&base[..], &["--u-max", "3"]].concat());
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["controller"], "lqr");
    assert_eq!(v["u_max"], 3.0);
}
