//! `cck`: the command-line face of the core — simulate, evaluate, fit, train, reproduce.
//! Output contract: see README.md ("The `cck` CLI"). Data go to stdout, messages to stderr;
//! a bad flag exits with status 2 and a message that names it and what is allowed.

mod budget;
mod control;
mod plot;
mod reference;
mod reproduce;

use cck_lab::closed_loop::{open_loop_each, SimConfig};
use cck_lab::data::{read_pairs, DataRanges};
use cck_lab::fit::{fit_cck, fit_dmdc, FitMethod, FitOptions};
use cck_lab::lqr::{dlqr, paper_q_diag, PAPER_R};
use cck_lab::model::{pretty_json, rows_of, Diagnostics, Model, FORMAT};
use cck_lab::observables::Kernel;
use cck_lab::pipeline::{native_clock, train, CentersFrom, Stage, TrainConfig};
use cck_lab::plant::{time, Integrator, Params, Scenario, State, DT};
use cck_lab::rng::IcGenerator;
use clap::{Args, Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "cck", version, about = "Actuator pre-filtering for Control-Coherent Koopman (CCK) LQR: \
simulate the cart-pole with compliant walls, train and evaluate Koopman LQR controllers, reproduce the paper")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Memory the command may use (e.g. 4G, 500M, 2GiB); by default the smaller of physical
    /// memory and the address-space limit (ulimit -v). A setting that needs more is refused
    /// before anything is allocated.
    #[arg(long, global = true, value_name = "SIZE", value_parser = budget::parse_size)]
    max_memory: Option<u64>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate the true plant; prints CSV `k,t,x,theta,xdot,thetadot,F,u` (N rows).
    Simulate(SimulateArgs),
    /// Closed-loop trial batch by seed; prints the paper's metrics as JSON.
    Evaluate(EvaluateArgs),
    /// Fit A (and B for DMDc) on a pairs CSV with the centres of a model; prints the model JSON.
    Fit(FitArgs),
    /// The whole pipeline: data, k-means++ centres, fit, DARE; writes a model file.
    Train(TrainArgs),
    /// Regenerate the paper's figures (4–9) and the §IV.B table from the authors' models.
    Reproduce(ReproduceArgs),
    /// Grid search over T, M, ε and seeds, scored with the authors' loss and the paper's
    /// metrics; one JSON line per grid point. `cck search merge` combines shards.
    Search(SearchArgs),
}

#[derive(Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct SearchArgs {
    #[command(subcommand)]
    merge: Option<SearchCommand>,
    #[command(flatten)]
    grid: Option<GridArgs>,
}

#[derive(Subcommand)]
enum SearchCommand {
    /// Combine the JSONL slices of a sharded search (ordered by grid index, duplicates dropped).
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
    /// Output file, one JSON line per grid point.
    #[arg(long)]
    out: PathBuf,
}

/// Plant parameters; defaults are the paper's for the chosen scenario.
#[derive(Args, Clone)]
struct PlantArgs {
    /// Scenario: canonical, walls, walls-spring.
    #[arg(long, value_parser = parse_scenario)]
    scenario: Scenario,
    /// Pre-filter time constant T in seconds (> Δt = 0.01).
    #[arg(long, value_parser = parse_tau)]
    tau: f64,
    /// Integrator of the true plant: euler (the authors') or rk4.
    #[arg(long, default_value = "euler", value_parser = parse_integrator)]
    integrator: Integrator,
    /// Wall positions LEFT,RIGHT in m (0,0 disables the walls).
    #[arg(long, value_name = "LEFT,RIGHT", allow_hyphen_values = true, value_parser = parse_pair)]
    walls: Option<(f64, f64)>,
    /// Wall stiffness k_w in N/m.
    #[arg(long, value_parser = parse_nonneg)]
    k_wall: Option<f64>,
    /// Torsional spring k_t in N·m/rad.
    #[arg(long, value_parser = parse_nonneg)]
    k_t: Option<f64>,
    /// Torsional damper b_t in N·m·s/rad.
    #[arg(long, value_parser = parse_nonneg)]
    b_t: Option<f64>,
    /// Tip mass m_p in kg.
    #[arg(long, value_parser = parse_pos)]
    m_pole: Option<f64>,
    /// Cart mass m_c in kg.
    #[arg(long, value_parser = parse_pos)]
    m_cart: Option<f64>,
    /// Pole length l in m.
    #[arg(long, value_parser = parse_pos)]
    length: Option<f64>,
    /// Gravity g in m/s².
    #[arg(long, value_parser = parse_nonneg)]
    gravity: Option<f64>,
}

impl PlantArgs {
    fn params(&self) -> Result<Params, String> {
        let mut p = Params::scenario(self.scenario, self.tau);
        if let Some((l, r)) = self.walls {
            p.x_left = l;
            p.x_right = r;
        }
        macro_rules! set {
            ($f:ident, $v:expr) => {
                if let Some(v) = $v {
                    p.$f = v;
                }
            };
        }
        set!(k_w, self.k_wall);
        set!(k_t, self.k_t);
        set!(b_t, self.b_t);
        set!(m_p, self.m_pole);
        set!(m_c, self.m_cart);
        set!(l, self.length);
        set!(g, self.gravity);
        p.validate()?;
        Ok(p)
    }
}

#[derive(Args)]
struct SimulateArgs {
    #[command(flatten)]
    plant: PlantArgs,
    /// Initial state x,theta,xdot,thetadot,F (negative values as typed: --x0 -0.1,0.2,0,0,0).
    #[arg(long, allow_hyphen_values = true, value_parser = parse_state)]
    x0: State,
    /// Number of samples N (rows printed).
    #[arg(long, value_parser = parse_steps)]
    steps: usize,
    /// Open-loop command: zero, or sine:AMP:FREQ_HZ (u_k = AMP·sin(2π·FREQ·t_k)). Ignored with --model.
    #[arg(long, default_value = "zero", allow_hyphen_values = true, value_parser = parse_input)]
    input: Input,
    /// Close the loop with this model's gain (K, or K_stored in the authors' files).
    #[arg(long)]
    model: Option<PathBuf>,
    #[command(flatten)]
    control: control::ControlArgs,
}

#[derive(Clone, Copy)]
enum Input {
    Zero,
    Sine { amp: f64, freq: f64 },
}

#[derive(Args)]
struct EvaluateArgs {
    /// Model file (the project's or the authors' JSON).
    #[arg(long)]
    model: PathBuf,
    #[command(flatten)]
    plant: PlantArgs,
    /// Initial-condition generator: canonical, walls, walls-spring (F0 = r5), fig6 (F0 = r5 − ½).
    #[arg(long, value_parser = parse_ics)]
    ics: IcGenerator,
    /// First seed; trial i uses MATLAB rng(seed_from + i).
    #[arg(long, default_value_t = 0)]
    seed_from: u32,
    /// Number of trials.
    #[arg(long, value_parser = parse_count)]
    trials: usize,
    /// Samples per trial (1200 = 12 s, 600 = 6 s).
    #[arg(long, value_parser = parse_steps)]
    steps: usize,
    /// Also write one row per trial: seed,finite,lqr_cost,mse_full,mse_pos.
    #[arg(long)]
    per_trial: Option<PathBuf>,
    #[command(flatten)]
    control: control::ControlArgs,
}

#[derive(Args)]
struct FitArgs {
    /// Pairs CSV with header x,theta,xdot,thetadot,F,u,x_next,theta_next,xdot_next,thetadot_next,F_next.
    #[arg(long)]
    data: PathBuf,
    /// Model whose centres, ε, kernel and nox are used.
    #[arg(long)]
    centers_from: PathBuf,
    /// Pre-filter time constant T (s): B = Δt/T in the filter row (CCK).
    #[arg(long, value_parser = parse_tau)]
    tau: f64,
    /// cck (analytic B) or dmdc (B from the data's u column).
    #[arg(long, default_value = "cck", value_parser = parse_method)]
    method: FitMethod,
    /// Tikhonov regularisation of the fit (0 = the paper's least squares).
    #[arg(long, default_value_t = 0.0, value_parser = parse_nonneg)]
    ridge: f64,
    /// Write the model here as well as to stdout.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
struct TrainArgs {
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

#[derive(Args)]
struct ReproduceArgs {
    /// Output folder (created): figures as SVG + CSV, the §IV.B table, summary.md.
    #[arg(long)]
    out: PathBuf,
    /// Folder of the authors' model files (JSON) to use instead of the copies built into cck.
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
}

fn parse_scenario(s: &str) -> Result<Scenario, String> {
    s.parse()
}
fn parse_integrator(s: &str) -> Result<Integrator, String> {
    s.parse()
}
fn parse_ics(s: &str) -> Result<IcGenerator, String> {
    s.parse()
}
fn parse_method(s: &str) -> Result<FitMethod, String> {
    s.parse()
}
fn parse_kernel(s: &str) -> Result<Kernel, String> {
    s.parse()
}
fn parse_centers_from(s: &str) -> Result<CentersFrom, String> {
    match s {
        "next-states" => Ok(CentersFrom::NextStates),
        "states" => Ok(CentersFrom::States),
        _ => Err(format!("'{s}' is not allowed; use next-states or states")),
    }
}
fn parse_num(s: &str) -> Result<f64, String> {
    let v: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number"))?;
    if !v.is_finite() {
        return Err(format!("'{s}' is not finite; a finite number is required"));
    }
    Ok(v)
}
fn parse_pos(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v <= 0.0 {
        return Err(format!("{v} is not allowed: it must be > 0"));
    }
    Ok(v)
}
fn parse_nonneg(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v < 0.0 {
        return Err(format!("{v} is not allowed: it must be >= 0"));
    }
    Ok(v)
}
fn parse_tau(s: &str) -> Result<f64, String> {
    let v = parse_num(s)?;
    if v <= DT {
        return Err(format!(
            "T = {v} s is not allowed: the pre-filter time constant must be > Δt = {DT} s (at T ≤ Δt the Euler filter is unstable)"
        ));
    }
    Ok(v)
}
fn parse_count(s: &str) -> Result<usize, String> {
    let v: usize = s.trim().parse().map_err(|_| format!("'{s}' is not a whole number"))?;
    if v == 0 {
        return Err("0 is not allowed: it must be at least 1".into());
    }
    Ok(v)
}
fn parse_steps(s: &str) -> Result<usize, String> {
    let v = parse_count(s)?;
    if v > 100_000_000 {
        return Err(format!("{v} samples is not allowed: at most 100000000"));
    }
    Ok(v)
}
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let bad = || format!("'{s}' is not a shard; use i/n with 0 <= i < n, e.g. 0/4");
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}
fn parse_pair(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 2 {
        return Err(format!("'{s}' must be two numbers LEFT,RIGHT"));
    }
    Ok((parse_num(v[0])?, parse_num(v[1])?))
}
fn parse_state(s: &str) -> Result<State, String> {
    let v: Vec<&str> = s.split(',').collect();
    if v.len() != 5 {
        return Err(format!("'{s}' has {} values; the state needs 5: x,theta,xdot,thetadot,F", v.len()));
    }
    let mut z = [0.0; 5];
    for (i, t) in v.iter().enumerate() {
        z[i] = parse_num(t)?;
    }
    Ok(z)
}
fn parse_input(s: &str) -> Result<Input, String> {
    if s == "zero" {
        return Ok(Input::Zero);
    }
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() == 3 && parts[0] == "sine" {
        return Ok(Input::Sine { amp: parse_num(parts[1])?, freq: parse_num(parts[2])? });
    }
    Err(format!("'{s}' is not allowed; use zero or sine:AMP:FREQ_HZ (e.g. sine:5:0.5)"))
}

/// The size of a pairs CSV, refused over [`DATA_LIMIT`] before anything is read.
fn data_size(path: &Path) -> Result<u64, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read --data '{}': {e}", path.display()))?.len();
    if len > DATA_LIMIT {
        return Err(format!("--data '{}' is {:.1} MB; at most {} MB is allowed", path.display(), len as f64 / 1e6, DATA_LIMIT / 1_000_000));
    }
    Ok(len)
}

/// Rows of a CSV of `len` bytes, from the length of its first lines (an estimate: the reader
/// allocates fallibly, so a file of unusually short rows still ends in a message).
fn estimate_rows(path: &Path, len: u64) -> u64 {
    use std::io::Read;
    let mut head = vec![0u8; 64 * 1024];
    let got = std::fs::File::open(path).and_then(|mut f| f.read(&mut head)).unwrap_or(0);
    let lines = head[..got].iter().filter(|&&b| b == b'\n').count() as u64;
    if lines < 2 {
        return len / 20 + 1;
    }
    len * lines / got as u64 + 1
}

/// Reads a text file no larger than `limit` bytes: a huge or binary file gets a message, not an
/// out-of-memory abort.
fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read {what} '{}': {e}", path.display()))?.len();
    if len > limit {
        return Err(format!(
            "{what} '{}' is {:.1} MB; at most {} MB is allowed",
            path.display(),
            len as f64 / 1e6,
            limit / 1_000_000
        ));
    }
    std::fs::read_to_string(path).map_err(|e| format!("cannot read {what} '{}': {e}", path.display()))
}

/// A model is a few kB (M = 60: about 100 kB).
pub const MODEL_LIMIT: u64 = 64_000_000;
/// A pairs CSV row is about 250 bytes: 4 GB is over 10 million pairs.
const DATA_LIMIT: u64 = 4_000_000_000;

fn read_model(path: &Path) -> Result<Model, String> {
    let text = read_text(path, "model", MODEL_LIMIT)?;
    Model::from_json(&text).map_err(|e| format!("model '{}': {e}", path.display()))
}

fn check_model_tau(model: &Model, tau: f64) {
    if (model.tau - tau).abs() > 1e-9 * tau {
        eprintln!(
            "note: the model was built for T = {} s; the plant runs with --tau {} s",
            model.tau, tau
        );
    }
}

/// Writes a row to stdout; a closed pipe (`cck simulate … | head`) ends the process quietly.
fn write_row(w: &mut impl Write, row: std::fmt::Arguments) {
    if let Err(e) = w.write_fmt(row) {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(0);
        }
        eprintln!("error: writing output: {e}");
        std::process::exit(1);
    }
}

/// Prints the run as it is simulated (CSV, one row a sample), never holding it: a run of 10⁸
/// samples needs no more memory than one of 10.
fn simulate(a: SimulateArgs) -> Result<(), String> {
    let params = a.plant.params()?;
    control::check_flags(&a.control, a.model.is_some())?;
    let cfg = SimConfig { params, integrator: a.plant.integrator, dt: DT, steps: a.steps };
    let stdout = std::io::stdout();
    let mut w = std::io::BufWriter::new(stdout.lock());
    write_row(&mut w, format_args!("k,t,x,theta,xdot,thetadot,F,u\n"));
    // Rust's f64 Display is the shortest string that parses back to the same double.
    let mut row = |k: usize, z: &State, u: f64| {
        write_row(&mut w, format_args!("{k},{},{},{},{},{},{},{}\n", time(k, DT), z[0], z[1], z[2], z[3], z[4], u));
    };
    let diverged = match &a.model {
        Some(path) => {
            let model = read_model(path)?;
            check_model_tau(&model, a.plant.tau);
            let (end, stats) = control::prepare(&a.control, &model)?.run_each(&cfg, a.x0, &native_clock(), &mut row);
            control::report(stats.as_ref());
            end
        }
        None => match a.input {
            Input::Zero => open_loop_each(&cfg, a.x0, |_, _| 0.0, &mut row),
            Input::Sine { amp, freq } => open_loop_each(&cfg, a.x0, |_, t| amp * (2.0 * std::f64::consts::PI * freq * t).sin(), &mut row),
        },
    };
    // A diverged run's later rows are NaN, so that every run has N rows.
    if let Some(k) = diverged {
        for j in k..a.steps {
            row(j, &[f64::NAN; 5], f64::NAN);
        }
    }
    write_row(&mut w, format_args!(""));
    if let Err(e) = w.flush() {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            return Err(format!("writing output: {e}"));
        }
    }
    if let Some(k) = diverged {
        eprintln!("warning: the state became non-finite at sample {k} (t = {} s); later rows are NaN", time(k, DT));
    }
    Ok(())
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})").unwrap().progress_chars("=> "),
    );
    pb.set_message(what.to_owned());
    pb
}

/// A trial batch in constant memory: the trials run in blocks, each block's rows go to
/// `--per-trial` as soon as it ends, and Ctrl-C stops after the block in hand, with the summary
/// of the trials run and their rows kept (exit status 130).
fn evaluate(a: EvaluateArgs) -> Result<(), Failure> {
    let model = read_model(&a.model)?;
    let params = a.plant.params()?;
    check_model_tau(&model, a.plant.tau);
    let law = control::prepare(&a.control, &model)?;
    let last = a.seed_from as u64 + a.trials as u64 - 1;
    if last > u32::MAX as u64 {
        return Err(format!("--seed-from {} with --trials {} exceeds the largest seed {}", a.seed_from, a.trials, u32::MAX).into());
    }
    let cfg = SimConfig { params, integrator: a.plant.integrator, dt: DT, steps: a.steps };
    let mut rows = match &a.per_trial {
        Some(path) => {
            let f = std::fs::File::create(path).map_err(|e| format!("cannot write --per-trial '{}': {e}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(w, "seed,finite,lqr_cost,mse_full,mse_pos").and_then(|()| w.flush()).map_err(|e| format!("writing --per-trial: {e}"))?;
            Some((w, path))
        }
        None => None,
    };
    let stop = interrupt_flag();
    let pb = bar(a.trials as u64, "trials");
    let mut failed = None;
    let clock = native_clock();
    let (tally, stats) = cck_lab::evaluate::stream_law(&cfg, &model, &law, &clock, a.ics, a.seed_from, a.trials as u64, |block| {
        if let Some((w, path)) = rows.as_mut() {
            let wrote = block.iter().try_for_each(|(seed, m)| writeln!(w, "{seed},{},{},{},{}", u8::from(m.finite), m.lqr_cost, m.mse_full, m.mse_pos)).and_then(|()| w.flush());
            if let Err(e) = wrote {
                failed = Some(format!("cannot write --per-trial '{}': {e}", path.display()));
                return false;
            }
        }
        pb.inc(block.len() as u64);
        !stop.load(std::sync::atomic::Ordering::Relaxed)
    });
    pb.finish_and_clear();
    if let Some(e) = failed {
        return Err(e.into());
    }
    let interrupted = tally.trials < a.trials;
    let s = tally.summary();
    let mut v = serde_json::to_value(&s).unwrap();
    let o = v.as_object_mut().unwrap();
    o.insert("scenario".into(), a.plant.scenario.name().into());
    o.insert("tau".into(), a.plant.tau.into());
    o.insert("ics".into(), a.ics.name().into());
    o.insert("seed_from".into(), a.seed_from.into());
    o.insert("steps".into(), a.steps.into());
    o.insert("model".into(), a.model.display().to_string().into());
    o.extend(control::json_fields(&law.law, stats.as_ref()).into_iter().map(|(k, v)| (k.to_owned(), v)));
    control::report(stats.as_ref());
    if interrupted {
        o.insert("interrupted".into(), true.into());
        o.insert("trials_asked".into(), a.trials.into());
    }
    emit(&pretty_json(&v))?;
    if interrupted {
        let kept = a.per_trial.as_ref().map_or(String::new(), |p| format!("; their rows are in '{}'", p.display()));
        return Err(Failure { message: format!("interrupted after {} of {} trials: the summary above is theirs{kept}", tally.trials, a.trials), code: 130 });
    }
    Ok(())
}

/// Set when the user presses Ctrl-C (SIGINT), for a command that stops cleanly after the work
/// in hand instead of dying mid-write; a second Ctrl-C ends the process at once (exit 130,
/// with what was written so far). Without a handler (an error installing it), Ctrl-C ends the
/// process as usual.
fn interrupt_flag() -> std::sync::Arc<std::sync::atomic::AtomicBool> {
    use std::sync::atomic::Ordering;
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let f = flag.clone();
    let _ = ctrlc::set_handler(move || {
        if f.swap(true, Ordering::Relaxed) {
            std::process::exit(130);
        }
        eprintln!("\nstopping after the trials in hand (Ctrl-C again to stop at once)…");
    });
    flag
}

/// Why a command failed, and the exit status to give: 1 (an error), 130 (interrupted).
struct Failure {
    message: String,
    code: u8,
}

impl From<String> for Failure {
    fn from(message: String) -> Failure {
        Failure { message, code: 1 }
    }
}

impl From<&str> for Failure {
    fn from(message: &str) -> Failure {
        Failure { message: message.into(), code: 1 }
    }
}

/// Writes to stdout; a closed pipe (`cck … | head`) is not an error.
fn emit(text: &str) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("writing output: {e}")),
        _ => Ok(()),
    }
}

fn fit(a: FitArgs) -> Result<(), String> {
    let base = read_model(&a.centers_from)?;
    let obs = base.observables();
    let len = data_size(&a.data)?;
    // The pairs read from the file, estimated from the length of its first lines, and the fit.
    let rows = estimate_rows(&a.data, len);
    let n = obs.lifted_dim() as u64;
    let with_u = u64::from(a.method == FitMethod::Dmdc);
    let (p, q) = (n - u64::from(obs.nox) + with_u, n - u64::from(obs.nox));
    let pairs_bytes = cck_lab::data::bytes(rows);
    let fit_bytes = cck_lab::fit::bytes(p, q, cck_lab::par::threads() as u64)
        + cck_lab::lqr::bytes(n)
        + cck_lab::model::bytes(n, obs.m() as u64, obs.dim() as u64);
    let need = cck_lab::memory::Need { bytes: pairs_bytes + fit_bytes, parts: vec![("pairs", pairs_bytes), ("fit", fit_bytes)], per_sample: 0 };
    cck_lab::memory::check(
        &format!("the {} of --data '{}' (about {} rows)", cck_lab::memory::human(len), a.data.display(), cck_lab::memory::grouped(rows)),
        &need,
        &cck_lab::memory::budget(),
        &["use a smaller file".into(), "--max-memory where more memory is free".into()],
    )?;
    let file = std::fs::File::open(&a.data).map_err(|e| format!("cannot read --data '{}': {e}", a.data.display()))?;
    let pairs = read_pairs(std::io::BufReader::new(file)).map_err(|e| format!("--data '{}': {e}", a.data.display()))?;
    let opts = FitOptions { ridge: a.ridge };
    let fit = match a.method {
        FitMethod::Cck => fit_cck(&obs, &pairs, a.tau, DT, &opts),
        FitMethod::Dmdc => fit_dmdc(&obs, &pairs, DT, &opts),
    }
    .map_err(|e| format!("fit: {e}"))?;
    let n = obs.lifted_dim();
    let q_diag = paper_q_diag(n);
    let q = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&q_diag));
    let lqr = dlqr(&fit.a, &fit.b, &q, &nalgebra::DMatrix::from_element(1, 1, PAPER_R));
    let model = Model {
        format: FORMAT.into(),
        method: a.method,
        scenario: base.scenario,
        tau: a.tau,
        dt: DT,
        kernel: base.kernel,
        epsilon: base.epsilon,
        nox: base.nox,
        centered: base.centered,
        state_scale: base.state_scale.clone(),
        centers: base.centers.clone(),
        a: rows_of(&fit.a),
        b: fit.b.iter().copied().collect(),
        k: lqr.as_ref().map(|s| s.k.iter().copied().collect()).unwrap_or_default(),
        q_diag,
        r: PAPER_R,
        training: None,
        diagnostics: Some(Diagnostics {
            gram_condition: fit.solve.condition.is_finite().then_some(fit.solve.condition),
            used_pinv: fit.solve.used_pinv,
            rank: fit.solve.rank,
            dare_residual: lqr.as_ref().map(|s| s.residual).unwrap_or(f64::NAN),
            closed_loop_radius: lqr.as_ref().map(|s| s.closed_loop_radius).unwrap_or(f64::NAN),
        }),
        source: Some(format!("cck fit --data {}", a.data.display())),
    };
    let mut v = serde_json::to_value(&model).unwrap();
    if let Err(e) = &lqr {
        v["K"] = serde_json::Value::Null;
        v["lqr_error"] = e.to_string().into();
    }
    let text = pretty_json(&v);
    emit(&text)?;
    if let Some(out) = &a.out {
        std::fs::write(out, &text).map_err(|e| format!("cannot write --out '{}': {e}", out.display()))?;
    }
    match lqr {
        Ok(_) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}

fn train_cmd(a: TrainArgs) -> Result<(), String> {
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

fn search(a: SearchArgs) -> Result<(), String> {
    if let Some(SearchCommand::Merge { files, out }) = a.merge {
        return merge(&files, &out);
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
    check_search_memory(&grid, &indices)?;
    let pb = bar(indices.len() as u64, "grid points");
    let rows = cck_lab::search::run(&grid, &indices, &|| pb.inc(1));
    pb.finish_and_clear();
    let mut text = String::new();
    for r in &rows {
        text.push_str(&serde_json::to_string(r).unwrap());
        text.push('\n');
    }
    std::fs::write(&g.out, text).map_err(|e| format!("cannot write --out '{}': {e}", g.out.display()))?;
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
        .max_by_key(|c| cck_lab::memory::retrain(c, 1).bytes)
        .ok_or("the grid is empty")?;
    let one = cck_lab::memory::retrain(&worst, 1);
    let need = cck_lab::memory::Need {
        bytes: one.bytes.saturating_mul(threads as u64),
        parts: vec![("a retrain on each thread", one.bytes)],
        per_sample: 0,
    };
    let plural = if threads == 1 { "" } else { "s" };
    let what = format!("a search at N = {} samples with M up to {} on {threads} thread{plural}", cck_lab::memory::grouped(grid.samples as u64), worst.observables);
    let budget = cck_lab::memory::budget();
    let fewer_n = cck_lab::memory::largest_fitting(&budget, worst.observables + 5, grid.samples, |n| {
        cck_lab::memory::retrain(&cck_lab::pipeline::TrainConfig { samples: n, ..worst.clone() }, 1).bytes.saturating_mul(threads as u64)
    });
    let remedies = [
        fewer_n.map_or(String::new(), |n| format!("use at most N = {}", cck_lab::memory::grouped(n as u64))),
        "cluster a subsample (--kmeans-sample)".into(),
        if threads > 1 { "use fewer threads (RAYON_NUM_THREADS)".into() } else { String::new() },
        "--max-memory where more memory is free".into(),
    ];
    cck_lab::memory::check(&what, &need, &budget, &remedies)
}

/// Merges shard files: lines ordered by their grid `index`, a repeated index kept once.
fn merge(files: &[PathBuf], out: &Path) -> Result<(), String> {
    let mut rows: Vec<(u64, String)> = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(f).map_err(|e| format!("cannot read '{}': {e}", f.display()))?;
        for (ln, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
            let v: serde_json::Value = serde_json::from_str(line)
                .map_err(|e| format!("'{}' line {}: not a search row ({e})", f.display(), ln + 1))?;
            let idx = v["index"]
                .as_u64()
                .ok_or_else(|| format!("'{}' line {}: no grid \"index\"", f.display(), ln + 1))?;
            rows.push((idx, line.to_owned()));
        }
    }
    rows.sort_by_key(|r| r.0);
    rows.dedup_by_key(|r| r.0);
    let mut text = String::new();
    for (_, l) in &rows {
        text.push_str(l);
        text.push('\n');
    }
    std::fs::write(out, text).map_err(|e| format!("cannot write --out '{}': {e}", out.display()))?;
    if let (Some(first), Some(last)) = (rows.first(), rows.last()) {
        let missing = (last.0 + 1 - first.0) as usize - rows.len();
        eprintln!("merged {} rows (indices {}…{}) → {}{}", rows.len(), first.0, last.0, out.display(),
            if missing > 0 { format!("; {missing} indices in that range are missing") } else { String::new() });
    }
    Ok(())
}

/// Negative numbers are values, not flags, in every subcommand: `--ridge -1` gets "must be
/// ≥ 0" rather than "unexpected argument '-1'".
fn allow_negative(cmd: clap::Command) -> clap::Command {
    cmd.allow_negative_numbers(true).mut_subcommands(allow_negative)
}

fn main() -> ExitCode {
    use clap::{CommandFactory, FromArgMatches};
    cck_lab::par::keep_freed_memory();
    cck_lab::par::join_pool();
    let matches = allow_negative(Cli::command()).get_matches();
    let cli = Cli::from_arg_matches(&matches).unwrap_or_else(|e| e.exit());
    cck_lab::memory::set_budget(budget::of_process(cli.max_memory));
    let r: Result<(), Failure> = match cli.command {
        Command::Simulate(a) => simulate(a).map_err(Failure::from),
        Command::Evaluate(a) => evaluate(a),
        Command::Fit(a) => fit(a).map_err(Failure::from),
        Command::Train(a) => train_cmd(a).map_err(Failure::from),
        Command::Reproduce(a) => reproduce::run(&a.out, a.models.map_or(reference::Models::Embedded, reference::Models::Dir)).map_err(Failure::from),
        Command::Search(a) => search(a).map_err(Failure::from),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", e.message);
            ExitCode::from(e.code)
        }
    }
}
