//! Stage and whole-retrain benchmarks at the paper's settings (walls-spring, T = 2, M = 9,
//! ε = 1.1, N = 50 000), and 100 closed-loop trials of 12 s. `cargo bench --bench pipeline`.

use cck_lab::closed_loop::SimConfig;
use cck_lab::evaluate::run_batch;
use cck_lab::fit::{accumulate, fit_cck, FitOptions};
use cck_lab::kmeans::{reference, KMeansConfig};
use cck_lab::lqr::{dlqr, paper_q_diag};
use cck_lab::observables::Observables;
use cck_lab::pipeline::{centers, train, training_data, TrainConfig};
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::rng::{IcGenerator, MatlabRng};
use criterion::{criterion_group, Criterion};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;

fn paper() -> TrainConfig {
    TrainConfig::paper(Scenario::WallsSpring, 2.0, 9, 1.1, 50_000, 1)
}

fn stages(c: &mut Criterion) {
    let cfg = paper();
    let mut g = c.benchmark_group("stages");
    g.sample_size(20);
    g.bench_function("data_50k", |b| b.iter(|| training_data(&cfg, &mut MatlabRng::new(1))));
    let mut rng = MatlabRng::new(1);
    let pairs = training_data(&cfg, &mut rng);
    let rng_after = rng.clone();
    g.bench_function("kmeans_hamerly_M9", |b| b.iter(|| centers(&cfg, &pairs, &mut rng_after.clone()).unwrap()));
    // The plain k-means (the tests' oracle) on the same samples, for scale.
    let skip = usize::from(cfg.nox);
    let flat: Vec<f64> = pairs.x_tp1.iter().flat_map(|z| z[skip..].to_vec()).collect();
    let kcfg = KMeansConfig { k: cfg.observables, max_iter: cfg.kmeans_max_iter };
    g.bench_function("kmeans_reference_M9", |b| b.iter(|| reference::kmeans(&flat, 5 - skip, &kcfg, &mut rng_after.clone()).unwrap()));
    let km = centers(&cfg, &pairs, &mut rng_after.clone()).unwrap();
    let obs = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km.rows()).unwrap();
    g.bench_function("lift_50k_pairs", |b| {
        let mut psi = vec![0.0; obs.lifted_dim()];
        b.iter(|| {
            let mut s = 0.0;
            for (z0, z1) in pairs.x_t.iter().zip(&pairs.x_tp1) {
                obs.lift_into(z0, &mut psi);
                s += psi[5];
                obs.lift_into(z1, &mut psi);
                s += psi[5];
            }
            black_box(s)
        })
    });
    g.bench_function("stream_qr_50k", |b| b.iter(|| accumulate(&obs, &pairs, false)));
    // The same lift and streamed QR with M = 50 (110 block columns: the block leaves L1).
    let cfg50 = TrainConfig { observables: 50, ..cfg.clone() };
    let km50 = centers(&cfg50, &pairs, &mut rng_after.clone()).unwrap();
    let obs50 = Observables::new(cfg.kernel, cfg.dilation, cfg.nox, &km50.rows()).unwrap();
    g.bench_function("stream_qr_50k_M50", |b| b.iter(|| accumulate(&obs50, &pairs, false)));
    g.bench_function("fit_cck_50k", |b| b.iter(|| fit_cck(&obs, &pairs, 2.0, DT, &FitOptions::default()).unwrap()));
    let fit = fit_cck(&obs, &pairs, 2.0, DT, &FitOptions::default()).unwrap();
    let q = DMatrix::from_diagonal(&DVector::from_vec(paper_q_diag(obs.lifted_dim())));
    let r = DMatrix::from_element(1, 1, 1.0);
    g.bench_function("dare_n14", |b| b.iter(|| dlqr(&fit.a, &fit.b, &q, &r).unwrap()));
    g.finish();
}

fn whole(c: &mut Criterion) {
    let mut g = c.benchmark_group("whole");
    g.sample_size(10);
    let cfg = paper();
    g.bench_function("retrain_walls_spring_N50k_M9", |b| b.iter(|| train(&cfg, &|| 0.0, &mut |_| {}).unwrap()));
    let trained = train(&cfg, &|| 0.0, &mut |_| {}).unwrap();
    let sim = SimConfig { params: Params::scenario(Scenario::WallsSpring, 2.0), integrator: Integrator::Euler, dt: DT, steps: 1200 };
    let seeds: Vec<u32> = (0..100).collect();
    g.bench_function("closed_loop_100x12s_M9", |b| {
        b.iter(|| run_batch(&sim, &trained.model, IcGenerator::WallsSpring, &seeds, false))
    });
    g.finish();
}

criterion_group!(benches, stages, whole);

// criterion_main! with the CLI's process settings first (`par::keep_freed_memory`, `par::join_pool`).
fn main() {
    cck_lab::par::keep_freed_memory();
    cck_lab::par::join_pool();
    benches();
    Criterion::default().configure_from_args().final_summary();
}
