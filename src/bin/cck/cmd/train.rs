//! `cck train`: the whole pipeline (data, k-means++ centres, fit, DARE) into a model file.

use super::args::{parse_centers_from, parse_count, parse_kernel, parse_method, parse_nonneg, parse_pos, PlantArgs};
use super::io::bar;
use cck_lab::data::DataRanges;
use cck_lab::fit::FitMethod;
use cck_lab::observables::Kernel;
use cck_lab::pipeline::{native_clock, train, CentersFrom, Stage, TrainConfig};
use clap::Args;
use std::path::PathBuf;

/// The flags of `cck train`: the plant and the method's settings.
#[derive(Args)]
pub struct TrainArgs {
    #[command(flatten)]
    plant: PlantArgs,
    /// Number of RBF observables M (≥ 1).
    #[arg(long, value_parser = parse_count)]
    observables: usize,
    /// RBF dilation ε (> 0).
    #[arg(long, value_parser = parse_pos)]
    dilation: f64,
    /// Number of sampled states N.
    #[arg(long, default_value_t = 50_000, value_parser = parse_count)]
    samples: usize,
    /// Seed of the data and k-means++ (MATLAB rng).
    #[arg(long, default_value_t = 1)]
    seed: u32,
    /// cck (analytic B, passive data) or dmdc (B from passive + actuated data).
    #[arg(long, default_value = "cck", value_parser = parse_method)]
    method: FitMethod,
    /// Observable kernel: authors (exp(−‖v−c‖/ε²), the paper's) or gaussian (exp(−‖v−c‖²/ε²)).
    #[arg(long, default_value = "authors", value_parser = parse_kernel)]
    kernel: Kernel,
    /// Cluster the centres on next-states (the authors') or states.
    #[arg(long, default_value = "next-states", value_parser = parse_centers_from)]
    centers_on: CentersFrom,
    /// Tikhonov regularisation of the fit (0 = the paper's least squares).
    #[arg(long, default_value_t = 0.0, value_parser = parse_nonneg)]
    ridge: f64,
    /// Widen the data ranges about their centres by this factor (1 = the paper's).
    #[arg(long, default_value_t = 1.0, value_parser = parse_pos)]
    widen: f64,
    /// Maximum Lloyd iterations of k-means.
    #[arg(long, default_value_t = 100, value_parser = parse_count)]
    kmeans_max_iter: usize,
    /// Cluster only the first N samples (0 = all, as the authors and the page).
    #[arg(long, default_value_t = 0)]
    kmeans_sample: usize,
    /// Centre the observables, g(v) − g(0), so that u = 0 at the origin (beyond the paper).
    #[arg(long)]
    center_observables: bool,
    /// Scale each state by its standard deviation over the clustering samples before clustering
    /// and lifting, so that ε weighs x, θ, ẋ, θ̇ and F alike (beyond the paper).
    #[arg(long)]
    scale_states: bool,
    /// Output model file (JSON).
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: TrainArgs) -> Result<(), String> {
    let params = a.plant.params()?;
    let mut cfg = TrainConfig::paper(a.plant.scenario, a.plant.tau, a.observables, a.dilation, a.samples, a.seed);
    cfg.params = params;
    cfg.ranges = DataRanges::paper(&params).widened(a.widen);
    cfg.nox = !params.walls_enabled();
    cfg.integrator = a.plant.integrator;
    cfg.method = a.method;
    cfg.kernel = a.kernel;
    cfg.centers_from = a.centers_on;
    cfg.fit.ridge = a.ridge;
    cfg.kmeans_max_iter = a.kmeans_max_iter;
    cfg.kmeans_sample = a.kmeans_sample;
    cfg.centered = a.center_observables;
    cfg.scale_states = a.scale_states;
    let pb = bar(4, "training");
    let clock = native_clock();
    let result = train(&cfg, &clock, &mut |stage| {
        pb.set_message(match stage {
            Stage::Data => "data",
            Stage::Centers => "k-means++",
            Stage::Fit => "fit",
            Stage::Lqr => "DARE",
        });
        pb.inc(1);
    });
    pb.finish_and_clear();
    let trained = result.map_err(|e| e.to_string())?;
    std::fs::write(&a.out, trained.model.to_json()).map_err(|e| format!("cannot write --out '{}': {e}", a.out.display()))?;
    let t = trained.times;
    eprintln!(
        "trained {} model: T = {} s, M = {}, ε = {}, N = {}, seed {} → {}\n  data {:.1} ms · k-means++ {:.1} ms ({} iterations) · fit {:.1} ms · DARE {:.1} ms · total {:.1} ms\n  cond(Y0·Y0ᵀ) = {:.3e}{}, DARE residual {:.1e}, spectral radius of A − BK {:.6}",
        cfg.method,
        cfg.params.tau,
        cfg.observables,
        cck_lab::pipeline::short_num(cfg.dilation),
        cfg.samples,
        cfg.seed,
        a.out.display(),
        t.data_ms,
        t.centers_ms,
        trained.kmeans.iterations,
        t.fit_ms,
        t.lqr_ms,
        t.total_ms,
        trained.model.diagnostics.as_ref().and_then(|d| d.gram_condition).unwrap_or(f64::INFINITY),
        if trained.model.diagnostics.as_ref().is_some_and(|d| d.used_pinv) { " (pseudo-inverse)" } else { "" },
        trained.lqr.residual,
        trained.lqr.closed_loop_radius
    );
    for w in &trained.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}
