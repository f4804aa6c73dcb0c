//! `cck search`: a grid search over T, M, ε and seeds, one JSON line per grid point, sharded
//! for job arrays; `cck search merge` combines the shards.

use super::args::{parse_centers_from, parse_count, parse_kernel, parse_method, parse_nonneg, parse_pos, parse_scenario, parse_shard, parse_tau};
use super::io::bar;
use cck_lab::fit::FitMethod;
use cck_lab::observables::Kernel;
use cck_lab::pipeline::CentersFrom;
use cck_lab::plant::Scenario;
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// The flags of `cck search`: a grid, or `merge`.
#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct SearchArgs {
    #[command(subcommand)]
    merge: Option<SearchCommand>,
    #[command(flatten)]
    grid: Option<GridArgs>,
}

#[derive(Subcommand)]
enum SearchCommand {
    /// Combine the JSONL slices of a sharded search (ordered by grid index, duplicates dropped; a truncated or incomplete shard file is refused by name).
    Merge {
        /// The shard files.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// The merged file.
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args)]
struct GridArgs {
    /// Scenario: canonical, walls, walls-spring.
    #[arg(long, value_parser = parse_scenario)]
    scenario: Scenario,
    /// Pre-filter time constants, comma separated (e.g. 1,2,4).
    #[arg(long, value_delimiter = ',', required = true, value_parser = parse_tau)]
    tau: Vec<f64>,
    /// Numbers of observables M, comma separated.
    #[arg(long, value_delimiter = ',', required = true, value_parser = parse_count)]
    observables: Vec<usize>,
    /// RBF dilations ε, comma separated.
    #[arg(long, value_delimiter = ',', required = true, value_parser = parse_pos)]
    dilation: Vec<f64>,
    /// Sampled states N per training.
    #[arg(long, default_value_t = 50_000, value_parser = parse_count)]
    samples: usize,
    /// Training seeds, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    seed: Vec<u32>,
    /// cck or dmdc.
    #[arg(long, default_value = "cck", value_parser = parse_method)]
    method: FitMethod,
    /// Trials of the metric evaluation per grid point (0 = only the authors' loss).
    #[arg(long, default_value_t = 100)]
    trials: usize,
    /// Observable kernel for every point: authors or gaussian.
    #[arg(long, default_value = "authors", value_parser = parse_kernel)]
    kernel: Kernel,
    /// Tikhonov regularisation of every fit.
    #[arg(long, default_value_t = 0.0, value_parser = parse_nonneg)]
    ridge: f64,
    /// Widen the data ranges by this factor.
    #[arg(long, default_value_t = 1.0, value_parser = parse_pos)]
    widen: f64,
    /// Cluster the centres on next-states (the authors') or states.
    #[arg(long, default_value = "next-states", value_parser = parse_centers_from)]
    centers_on: CentersFrom,
    /// Cluster only the first N samples (0 = all).
    #[arg(long, default_value_t = 0)]
    kmeans_sample: usize,
    /// Centre the observables, g(v) − g(0) (beyond the paper).
    #[arg(long)]
    center_observables: bool,
    /// Scale each state by its standard deviation before clustering and lifting (beyond the paper).
    #[arg(long)]
    scale_states: bool,
    /// Run only slice i of n of the grid (0-based i), e.g. --shard 3/16 for a job array.
    #[arg(long, value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Keep --out and do nothing when it already holds every row of this shard of this grid
    /// (a resubmitted job array reruns only the unfinished shards).
    #[arg(long)]
    skip_complete: bool,
    /// Output file, one JSON line per grid point.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: SearchArgs) -> Result<(), String> {
    if let Some(SearchCommand::Merge { files, out }) = a.merge {
        return crate::shards::merge(&files, &out);
    }
    let g = a.grid.ok_or("cck search needs --scenario, --tau, --observables, --dilation and --out (or `merge`)")?;
    let grid = cck_lab::search::Grid {
        scenario: g.scenario,
        taus: g.tau,
        observables: g.observables,
        dilations: g.dilation,
        seeds: g.seed,
        samples: g.samples,
        method: g.method,
        trials: g.trials,
        options: cck_lab::search::Options {
            kernel: g.kernel,
            ridge: g.ridge,
            widen: g.widen,
            centers_from: g.centers_on,
            kmeans_sample: g.kmeans_sample,
            centered: g.center_observables,
            scale_states: g.scale_states,
        },
    };
    let (i, n) = g.shard.unwrap_or((0, 1));
    let indices = grid.shard(i, n);
    if g.skip_complete && crate::shards::complete(&g.out, &grid, (i, n), &indices) {
        return Ok(());
    }
    check_search_memory(&grid, &indices)?;
    let pb = bar(indices.len() as u64, "grid points");
    let rows = cck_lab::search::run(&grid, &indices, &|| pb.inc(1));
    pb.finish_and_clear();
    let mut text = String::new();
    for r in &rows {
        text.push_str(&serde_json::to_string(r).unwrap());
        text.push('\n');
    }
    crate::shards::write(&g.out, &text)?;
    if let Some(best) = rows.iter().min_by(|x, y| x.loss.total_cmp(&y.loss)) {
        eprintln!(
            "{} of {} grid points (shard {i}/{n}) → {}; best loss {:.4} at T = {}, M = {}, ε = {}, seed {}",
            rows.len(),
            grid.len(),
            g.out.display(),
            best.loss,
            best.point.tau,
            best.point.observables,
            best.point.dilation,
            best.point.seed
        );
    }
    Ok(())
}

/// A search holds one retrain a thread at a time, each with its data and centres: the largest
/// point's need, times the threads.
fn check_search_memory(grid: &cck_lab::search::Grid, indices: &[usize]) -> Result<(), String> {
    let threads = cck_lab::par::threads().min(indices.len().max(1));
    let worst = indices
        .iter()
        .map(|&i| grid.config(&grid.point(i)))
        .max_by_key(|c| cck_lab::pipeline::memory_need(c, 1).bytes)
        .ok_or("the grid is empty")?;
    let one = cck_lab::pipeline::memory_need(&worst, 1);
    let need = cck_lab::memory::Need {
        bytes: one.bytes.saturating_mul(threads as u64),
        parts: vec![("a retrain on each thread", one.bytes)],
        per_sample: 0,
    };
    let plural = if threads == 1 { "" } else { "s" };
    let what = format!("a search at N = {} samples with M up to {} on {threads} thread{plural}", cck_lab::memory::grouped(grid.samples as u64), worst.observables);
    let budget = cck_lab::memory::budget();
    let fewer_n = cck_lab::memory::largest_fitting(&budget, worst.observables + 5, grid.samples, |n| {
        cck_lab::pipeline::memory_need(&cck_lab::pipeline::TrainConfig { samples: n, ..worst.clone() }, 1).bytes.saturating_mul(threads as u64)
    });
    let remedies = [
        fewer_n.map_or(String::new(), |n| format!("use at most N = {}", cck_lab::memory::grouped(n as u64))),
        "cluster a subsample (--kmeans-sample)".into(),
        if threads > 1 { "use fewer threads (RAYON_NUM_THREADS)".into() } else { String::new() },
        "--max-memory where more memory is free".into(),
    ];
    cck_lab::memory::check(&what, &need, &budget, &remedies)
}

