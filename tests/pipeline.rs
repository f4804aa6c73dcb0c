//! The fresh pipeline end to end, without any stored model: data → k-means++ → fit → DARE →
//! closed loop on the true plant; model files round-trip; bad settings are named.

// A native test: `wasm-pack test` builds every test target for wasm32, where it is empty.
#![cfg(not(target_arch = "wasm32"))]

use cck_lab::closed_loop::SimConfig;
use cck_lab::evaluate::{run_batch, summarize};
use cck_lab::fit::FitMethod;
use cck_lab::model::Model;
use cck_lab::pipeline::{train, TrainConfig, TrainError};
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;

fn success(model: &Model, scenario: Scenario) -> f64 {
    let cfg = SimConfig { params: Params::scenario(scenario, model.tau), integrator: Integrator::Euler, dt: DT, steps: 1200 };
    let seeds: Vec<u32> = (0..100).collect();
    summarize(&run_batch(&cfg, model, IcGenerator::for_scenario(scenario), &seeds, false)).frac_mse_below_1
}

fn trained(cfg: &TrainConfig) -> Model {
    train(cfg, &|| 0.0, &mut |_| {}).unwrap_or_else(|e| panic!("{e}")).model
}

#[test]
fn walls_spring_paper_settings_stabilise_the_true_plant() {
    let m = trained(&TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 50_000, 1));
    assert!(!m.nox && m.m() == 9 && m.lifted_dim() == 14);
    // B is analytic: Δt/T in the filter row only (docs/method.md §8.3).
    assert_eq!(m.b.iter().filter(|&&b| b != 0.0).count(), 1);
    assert_eq!(m.b[4], DT / 2.0);
    // The regressed filter row is the exact Euler filter (passive data).
    assert!((m.a[4][4] - (1.0 - DT / 2.0)).abs() < 1e-12);
    let s = success(&m, Scenario::WallsSpring);
    assert!(s >= 0.9, "full-state MSE < 1 in only {:.0} % of trials", 100.0 * s);
}

#[test]
fn canonical_paper_settings_stabilise_the_true_plant() {
    let m = trained(&TrainConfig::paper(Scenario::Canonical, 2.0, 3, 6.0, 50_000, 1));
    assert!(m.nox);
    // x is not lifted: the inserted row x⁺ = x + Δt·ẋ and a zero first column (docs/method.md §8.1).
    assert_eq!(m.a[0][..3], [1.0, 0.0, DT]);
    assert!(m.a.iter().skip(1).all(|row| row[0] == 0.0));
    let s = success(&m, Scenario::Canonical);
    assert!(s >= 0.9, "full-state MSE < 1 in only {:.0} % of trials", 100.0 * s);
}

#[test]
fn dmdc_identifies_b_from_data() {
    let mut cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 20_000, 3);
    cfg.method = FitMethod::Dmdc;
    let m = trained(&cfg);
    // The filter equation is linear, so DMDc recovers B(5) = Δt/T exactly up to rounding.
    assert!((m.b[4] - DT / 2.0).abs() < 1e-10, "B(5) = {}", m.b[4]);
    assert!(m.k.iter().all(|k| k.is_finite()));
}

#[test]
fn retraining_is_deterministic_whatever_the_thread_count() {
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 6, 2.1, 12_000, 9);
    let a = trained(&cfg);
    let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    let b = one.install(|| trained(&cfg));
    assert_eq!(a, b);
}

#[test]
fn models_round_trip_through_json_exactly() {
    let m = trained(&TrainConfig::paper(Scenario::Walls, 2.0, 4, 2.1, 5_000, 2));
    let back = Model::from_json(&m.to_json()).unwrap();
    assert_eq!(m, back);
}

#[test]
fn bad_settings_are_named_with_what_is_allowed() {
    let base = TrainConfig::paper(Scenario::Canonical, 2.0, 3, 6.0, 1_000, 1);
    let err = |f: &dyn Fn(&mut TrainConfig)| {
        let mut c = base.clone();
        f(&mut c);
        match train(&c, &|| 0.0, &mut |_| {}) {
            Err(TrainError::Config(s)) => s,
            other => panic!("expected a config error, got {:?}", other.map(|t| t.model.m())),
        }
    };
    assert!(err(&|c| c.params.tau = 0.01).contains("larger than Δt"));
    assert!(err(&|c| c.observables = 0).contains("at least 1"));
    assert!(err(&|c| c.dilation = 0.0).contains("ε"));
    assert!(err(&|c| c.samples = 4).contains("at least 5 + M"));
    assert!(err(&|c| c.dilation = f64::NAN).contains("finite"));
}

#[test]
fn tiny_dilation_is_reported_not_silently_wrong() {
    // ε = 0.01: every RBF underflows to 0 on the data. Named, with the ε that would work.
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 5, 0.01, 2_000, 1);
    let e = train(&cfg, &|| 0.0, &mut |_| {}).map(|_| ()).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, TrainError::Fit(_)), "{msg}");
    assert!(msg.contains("all") && msg.contains("underflows") && msg.contains("use ε ≥"), "{msg}");
    // The suggested ε is enough: at it, the observables are no longer all zero.
    let need: f64 = msg.split("use ε ≥ ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
    let ok = TrainConfig { dilation: need * 1.01, ..cfg };
    match train(&ok, &|| 0.0, &mut |_| {}) {
        Ok(_) => {}
        Err(e) => assert!(!e.to_string().contains("underflows"), "{e}"),
    }
}

#[test]
fn observables_that_vanish_on_the_data_are_named() {
    // Centres far outside the data for some observables, inside for others.
    use cck_lab::observables::{Kernel, Observables};
    use cck_lab::pipeline::vanishing_observables;
    let mut rng = cck_lab::rng::MatlabRng::new(1);
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 3, 0.2, 500, 1);
    let pairs = cck_lab::pipeline::training_data(&cfg, &mut rng);
    let obs = Observables::new(Kernel::Authors, 0.2, false, &[vec![0.0; 5], vec![0.0, 0.0, 0.0, 0.0, 1e4], vec![0.0, 0.0, 0.0, 0.0, -1e4]]).unwrap();
    let v = vanishing_observables(&obs, &pairs);
    assert_eq!(v.iter().map(|x| x.0).collect::<Vec<_>>(), vec![1, 2]);
    assert!(v.iter().all(|x| x.1 > 9000.0));
}

/// The k-means lottery: how often a fresh training seed gives a controller that settles the
/// full-state MSE below 1 in ≥ 90 % of 100 trials. Slow (40 retrains): `cargo xtask test --long`.
#[test]
#[ignore]
fn seed_sweep_of_the_fresh_pipeline() {
    for (scenario, m, eps) in [(Scenario::WallsSpring, 9, 1.1), (Scenario::Canonical, 3, 6.0)] {
        let mut good = 0;
        let mut line = String::new();
        for seed in 1..=20 {
            let s = match train(&TrainConfig::paper(scenario, 2.0, m, eps, 50_000, seed), &|| 0.0, &mut |_| {}) {
                Ok(t) => success(&t.model, scenario),
                Err(_) => 0.0,
            };
            good += usize::from(s >= 0.9);
            line.push_str(&format!(" {seed}:{:.0}%", 100.0 * s));
        }
        println!("{scenario}: {good}/20 seeds reach ≥ 90 %;{line}");
        assert!(good >= 16, "{scenario}: only {good}/20 seeds give a controller that settles ≥ 90 % of trials");
    }
}

#[test]
fn every_build_of_the_fit_gives_the_portable_bits() {
    use cck_lab::fit::{accumulate, accumulate_isa};
    use cck_lab::isa::Isa;
    use cck_lab::observables::Observables;
    use cck_lab::pipeline::{centers, training_data};
    use cck_lab::rng::MatlabRng;
    // M = 50: 55 + 55 columns, thirteen full panels of the vector block update and a short one.
    for (scenario, m) in [(Scenario::WallsSpring, 9), (Scenario::Canonical, 3), (Scenario::WallsSpring, 50)] {
        let cfg = TrainConfig::paper(scenario, 2.0, m, 1.1, 9_000, 5);
        let mut rng = MatlabRng::new(5);
        let pairs = training_data(&cfg, &mut rng);
        let km = centers(&cfg, &pairs, &mut rng).unwrap();
        let obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).unwrap();
        let (mut a, mut b) = (accumulate(&obs, &pairs, false), accumulate_isa(&obs, &pairs, false, Isa::Portable));
        assert_eq!(a.factors(), b.factors());
        assert_eq!(a.solve(0.0).unwrap().x, b.solve(0.0).unwrap().x);
        // Every build this CPU has (AVX2, AVX-512), with and without the DMDc input column.
        for with_u in [false, true] {
            let mut portable = accumulate_isa(&obs, &pairs, with_u, Isa::Portable);
            for isa in Isa::available() {
                let mut fast = accumulate_isa(&obs, &pairs, with_u, isa);
                assert_eq!(fast.factors(), portable.factors(), "{scenario:?}, {isa:?}, with_u {with_u}");
            }
        }
    }
}

#[test]
fn centred_observables_put_the_equilibrium_at_the_origin() {
    let mut cfg = TrainConfig::paper(Scenario::Canonical, 2.0, 3, 6.0, 20_000, 2);
    cfg.centered = true;
    let m = trained(&cfg);
    assert!(m.centered);
    let ctrl = cck_lab::closed_loop::Controller::from_model(&m);
    let mut psi = vec![0.0; m.lifted_dim()];
    assert_eq!(ctrl.command(&[0.0; 5], &mut psi), 0.0, "u(0) must be 0 with the centred lift");
    let back = Model::from_json(&m.to_json()).unwrap();
    assert_eq!(back, m);
    // The authors' lift settles at a small offset; the centred one goes to the origin.
    let sim = SimConfig { params: Params::scenario(Scenario::Canonical, 2.0), integrator: Integrator::Euler, dt: DT, steps: 1200 };
    let seeds: Vec<u32> = (0..50).collect();
    let s = summarize(&run_batch(&sim, &m, IcGenerator::Canonical, &seeds, false));
    assert!(s.frac_settled >= 0.95, "settled {}", s.frac_settled);
}

#[test]
fn scaled_states_cluster_and_lift_in_units_of_the_data_spread() {
    let base = TrainConfig::paper(Scenario::Walls, 2.0, 9, 1.1, 20_000, 1);
    let mut cfg = base.clone();
    cfg.scale_states = true;
    let m = trained(&cfg);
    let plain = trained(&base);
    assert!(plain.state_scale.is_empty(), "off by default: the paper's unscaled states");
    // Walls: the RBFs see all five states; each scale is the spread of its coordinate in the
    // clustering samples (the filter force F spreads far wider than the cart position x).
    assert_eq!(m.state_scale.len(), 5);
    assert!(m.state_scale.iter().all(|s| *s > 0.0), "{:?}", m.state_scale);
    assert!(m.state_scale[4] > 10.0 * m.state_scale[0], "{:?}", m.state_scale);
    // The centres are in scaled units: every coordinate within a few spreads of 0.
    assert!(m.centers.iter().flatten().all(|c| c.abs() < 5.0), "{:?}", m.centers);
    let back = Model::from_json(&m.to_json()).unwrap();
    assert_eq!(back, m);
    // The lift of z with the scale equals the unscaled lift of z / s with the same centres.
    let obs = m.observables();
    let z = [0.05, -0.1, 0.3, -0.2, 7.0];
    let zs: [f64; 5] = std::array::from_fn(|j| z[j] / m.state_scale[j]);
    let unscaled = cck_lab::observables::Observables::new(m.kernel, m.epsilon, m.nox, &m.centers).unwrap();
    assert_eq!(obs.lift(&z)[5..], unscaled.lift(&zs)[5..]);
    assert_eq!(obs.lift(&z)[..5], z);
    // A controller comes out of it and the closed loop stays finite.
    assert!(m.k.iter().all(|k| k.is_finite()));
}

#[test]
fn a_singular_gram_matrix_is_reported_with_its_remedy() {
    // ε = 0.05: the RBFs are ~e^(−400·r), numerically redundant; the fit falls back to MATLAB's
    // truncated pseudo-inverse (as the authors' code would) and the retrain says so.
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 3, 0.05, 2_000, 1);
    let t = train(&cfg, &|| 0.0, &mut |_| {}).unwrap();
    assert!(t.model.diagnostics.as_ref().unwrap().used_pinv);
    assert!(t.warnings.iter().any(|w| w.contains("singular (rank 5 of 8)") && w.contains("fewer observables")), "{:?}", t.warnings);
    // The paper's setting has no warning.
    let ok = train(&TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 20_000, 1), &|| 0.0, &mut |_| {}).unwrap();
    assert!(ok.warnings.is_empty(), "{:?}", ok.warnings);
}

#[test]
fn empty_clusters_are_reseeded_counted_and_never_nan() {
    use cck_lab::kmeans::{kmeans, reference, KMeansConfig};
    // Three distinct points, each 10 times, and four centres: some cluster must come up empty.
    let mut flat = Vec::new();
    for p in [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]] {
        for _ in 0..10 {
            flat.extend_from_slice(&p);
        }
    }
    for run in [reference::kmeans, kmeans] {
        let mut rng = cck_lab::rng::MatlabRng::new(3);
        let r = run(&flat, 2, &KMeansConfig { k: 4, max_iter: 100 }, &mut rng).unwrap();
        assert!(r.rows().iter().flatten().all(|v| v.is_finite()), "{:?}", r.rows());
        assert!(r.reseeds > 0, "an empty cluster must be re-seeded and counted");
    }
}

/// The options beyond the paper, each doing what it says (each is off by default: the paper's
/// settings stay reproducible, see `TrainConfig::paper`).
#[test]
fn options_beyond_the_paper_do_what_they_say() {
    use cck_lab::observables::Kernel;
    use cck_lab::pipeline::CentersFrom;
    let base = TrainConfig::paper(Scenario::Walls, 2.0, 5, 1.5, 5_000, 3);
    assert_eq!((base.kernel, base.fit.ridge, base.centers_from, base.scale_states, base.centered),
               (Kernel::Authors, 0.0, CentersFrom::NextStates, false, false));
    let plain = trained(&base);
    // Tikhonov: the fitted A shrinks as the ridge weight grows (ridge regression's norm is
    // non-increasing in λ), and λ = 0 is the paper's least squares.
    let norm = |m: &Model| m.a.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
    let mut last = norm(&plain);
    for lambda in [1e1, 1e3, 1e5] {
        let mut c = base.clone();
        c.fit.ridge = lambda;
        let n = norm(&train(&c, &|| 0.0, &mut |_| {}).map(|t| t.model).unwrap_or_else(|e| panic!("λ = {lambda}: {e}")));
        assert!(n < last, "‖A‖ = {n} at λ = {lambda}, {last} before");
        last = n;
    }
    // Centres on the sampled states X_t instead of the next states: other centres, recorded.
    let mut c = base.clone();
    c.centers_from = CentersFrom::States;
    let on_states = trained(&c);
    assert_ne!(on_states.centers, plain.centers);
    assert_eq!(on_states.training.as_ref().unwrap().centers_from, "states");
    // Wider data: the ranges in the model file are the paper's scaled about their centres.
    let mut c = base.clone();
    c.ranges = c.ranges.widened(2.0);
    let wide = trained(&c);
    for (w, p) in wide.training.as_ref().unwrap().ranges.iter().zip(plain.training.as_ref().unwrap().ranges.iter()) {
        assert!(((w.1 - w.0) - 2.0 * (p.1 - p.0)).abs() < 1e-12 && ((w.0 + w.1) - (p.0 + p.1)).abs() < 1e-12, "{w:?} vs {p:?}");
    }
    // The Gaussian kernel: a model that says so and lifts with exp(−r²/ε²).
    let mut c = base.clone();
    c.kernel = Kernel::Gaussian;
    let g = trained(&c);
    assert_eq!(g.kernel, Kernel::Gaussian);
    let obs = g.observables();
    let z = [0.01, 0.1, 0.0, 0.0, 1.0];
    let r2: f64 = g.centers[0].iter().zip(&z).map(|(c, v)| (v - c) * (v - c)).sum();
    assert!((obs.lift(&z)[5] - (-r2 / (1.5 * 1.5)).exp()).abs() < 1e-12);
}

#[test]
fn a_retrain_that_reuses_data_and_centres_gives_the_fresh_model() {
    use cck_lab::observables::Kernel;
    use cck_lab::pipeline::{train_reusing, Reuse, Reused};
    let base = TrainConfig::paper(Scenario::Walls, 2.0, 5, 1.5, 3_000, 4);
    let with = |f: &dyn Fn(&mut TrainConfig)| {
        let mut c = base.clone();
        f(&mut c);
        c
    };
    let no = Reused { data: false, centers: false };
    let data = Reused { data: true, centers: false };
    let both = Reused { data: true, centers: true };
    // A run of slider moves: each step and what it may take over from the step before.
    let steps: Vec<(TrainConfig, Reused)> = vec![
        (base.clone(), no),
        (with(&|c| c.dilation = 0.9), both),
        (with(&|c| {
            c.dilation = 0.9;
            c.kernel = Kernel::Gaussian;
            c.centered = true;
            c.fit.ridge = 1e-6;
        }), both),
        (with(&|c| c.observables = 7), data),
        (with(&|c| c.observables = 7), both),
        (with(&|c| {
            c.observables = 7;
            c.scale_states = true;
        }), data),
        (with(&|c| c.kmeans_sample = 1000), data),
        (with(&|c| c.seed = 5), no),
        (base.clone(), no),
        (with(&|c| c.params = Params::scenario(Scenario::Walls, 3.0)), no),
        (with(&|c| c.method = FitMethod::Dmdc), no),
        (with(&|c| c.samples = 2_999), no),
        // A new T alone recomputes the kept data's filter row (also for actuated DMDc data);
        // under RK4 the data are generated again. Either way, the fresh model.
        (with(&|c| c.params = Params::scenario(Scenario::Walls, 0.7)), no),
        (with(&|c| c.method = FitMethod::Dmdc), no),
        (with(&|c| {
            c.method = FitMethod::Dmdc;
            c.params = Params::scenario(Scenario::Walls, 3.0);
        }), no),
        (with(&|c| c.integrator = Integrator::Rk4), no),
        (with(&|c| {
            c.integrator = Integrator::Rk4;
            c.params = Params::scenario(Scenario::Walls, 3.0);
        }), no),
    ];
    let mut reuse = Reuse::default();
    for (i, (cfg, want)) in steps.iter().enumerate() {
        let got = train_reusing(cfg, &mut reuse, &|| 0.0, &mut |_| {}).unwrap_or_else(|e| panic!("step {i}: {e}"));
        assert_eq!(got.reused, *want, "step {i}");
        assert_eq!(got.model, trained(cfg), "step {i}: the reused stages changed the model");
    }
    // A failing retrain keeps what it made, and the next one still gives the fresh model.
    let bad = with(&|c| c.dilation = 1e-3);
    assert!(train_reusing(&bad, &mut reuse, &|| 0.0, &mut |_| {}).is_err());
    let got = train_reusing(&base, &mut reuse, &|| 0.0, &mut |_| {}).unwrap();
    assert_eq!(got.reused, both);
    assert_eq!(got.model, trained(&base));
}

#[test]
fn the_fit_split_into_parts_anywhere_and_merged_in_order_gives_the_same_bits() {
    // The page's two workers each lift a range of the fit's chunks; merged in chunk order (after
    // a trip through JSON, as between workers) they give the one-worker regression and model.
    use cck_lab::fit::{accumulate, accumulate_part, chunk_count, merge_parts, StreamQr};
    use cck_lab::observables::Observables;
    use cck_lab::pipeline::{centers, finish, prepare_reusing, training_data, Reuse};
    use cck_lab::rng::MatlabRng;
    for (scenario, method) in [(Scenario::WallsSpring, FitMethod::Cck), (Scenario::Canonical, FitMethod::Dmdc)] {
        let mut cfg = TrainConfig::paper(scenario, 2.0, 7, 1.1, 21_000, 6);
        cfg.method = method;
        let mut rng = MatlabRng::new(6);
        let pairs = training_data(&cfg, &mut rng);
        let km = centers(&cfg, &pairs, &mut rng).unwrap();
        let obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).unwrap();
        let with_u = method == FitMethod::Dmdc;
        let mut whole = accumulate(&obs, &pairs, with_u);
        let n = chunk_count(&pairs);
        assert!(n >= 4);
        for split in 0..=n {
            let mut theirs: Vec<Vec<f64>> = accumulate_part(&obs, &pairs, with_u, split..n).iter_mut().map(StreamQr::to_flat).collect();
            theirs = serde_json::from_str(&serde_json::to_string(&theirs).unwrap()).unwrap();
            let mut parts = accumulate_part(&obs, &pairs, with_u, 0..split);
            parts.extend(theirs.iter().map(|v| StreamQr::from_flat(v).unwrap()));
            assert_eq!(merge_parts(&obs, with_u, parts).factors(), whole.factors(), "{scenario:?}, split at {split} of {n}");
        }
        // prepare + finish with the merged parts = train.
        let mut reuse = Reuse::default();
        let prep = prepare_reusing(&cfg, &mut reuse, &|| 0.0, &mut |_| {}).unwrap();
        let pairs = reuse.pairs().unwrap();
        let parts = accumulate_part(&prep.obs, pairs, with_u, 0..2).into_iter().chain(accumulate_part(&prep.obs, pairs, with_u, 2..n)).collect();
        let qr = merge_parts(&prep.obs, with_u, parts);
        let staged = finish(&cfg, prep, pairs, qr, &|| 0.0, &mut |_| {}).unwrap();
        assert_eq!(staged.model, train(&cfg, &|| 0.0, &mut |_| {}).unwrap().model, "{scenario:?}");
    }
    assert!(StreamQr::from_flat(&[2.0, 2.0, 5.0]).is_err());
    assert!(StreamQr::from_flat(&[]).is_err());
}

/// A retrain the page cancels (`cck_lab::cancel`) stops at the next check, before a stage or a
/// Lloyd pass: it answers `Cancelled`, keeps only the stages it finished, and the next retrain
/// on the same `Reuse` gives the uncancelled model bit for bit.
#[test]
fn a_cancelled_retrain_stops_keeps_its_finished_stages_and_changes_no_result() {
    use cck_lab::pipeline::{train_reusing, Reuse};
    use std::cell::Cell;
    use std::rc::Rc;
    let cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 5000, 3);
    let fresh = train(&cfg, &|| 0.0, &mut |_| {}).expect("the uncancelled retrain");
    let passes = fresh.kmeans.iterations;
    assert!(passes >= 3, "the k-means ran {passes} passes");
    // The checks on the calling thread: before the centres, before each pass, before the fit.
    for (stale_after, keeps_centres) in [(0, false), (3, false), (1 + passes, true)] {
        let calls = Rc::new(Cell::new(0usize));
        let c = calls.clone();
        cck_lab::cancel::set_hook(Some(Rc::new(move || {
            c.set(c.get() + 1);
            c.get() > stale_after
        })));
        let mut reuse = Reuse::default();
        let got = train_reusing(&cfg, &mut reuse, &|| 0.0, &mut |_| {});
        cck_lab::cancel::set_hook(None);
        assert!(matches!(got, Err(TrainError::Cancelled)), "stale after {stale_after} checks: {:?}", got.map(|t| t.kmeans.iterations));
        assert_eq!(calls.get(), stale_after + 1, "it stopped at the first stale check");
        assert!(reuse.pairs().is_some(), "the data are kept");
        assert_eq!(reuse.keeps_centers(&cfg), keeps_centres, "stale after {stale_after} checks");
        let again = train_reusing(&cfg, &mut reuse, &|| 0.0, &mut |_| {}).expect("the retrain after the cancelled one");
        assert_eq!((again.reused.data, again.reused.centers), (true, keeps_centres));
        assert_eq!(again.model.to_json(), fresh.model.to_json(), "stale after {stale_after} checks");
    }
    // A fit whose chunks were skipped is reported cancelled, not fitted from part of the data.
    let prep_reuse = &mut Reuse::default();
    let prep = cck_lab::pipeline::prepare_reusing(&cfg, prep_reuse, &|| 0.0, &mut |_| {}).expect("prepared");
    let pairs = prep_reuse.pairs().unwrap();
    let parts = cck_lab::fit::accumulate_part(&prep.obs, pairs, false, 0..1);
    let partial = cck_lab::fit::merge_parts(&prep.obs, false, parts);
    let r = cck_lab::pipeline::finish(&cfg, prep, pairs, partial, &|| 0.0, &mut |_| {});
    assert!(matches!(&r, Err(TrainError::Fit(m)) if m.contains("of the 5000 samples")), "{:?}", r.err());
}
