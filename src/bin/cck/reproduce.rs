//! `cck reproduce --out DIR [--models DIR]`: regenerates the paper's Figs. 4–9 and the §IV.B
//! table from the authors' saved models (docs/method.md §10, §11, §13), as SVG + CSV, and writes
//! `summary.md` / `summary.json` with each claim of the paper next to what was computed.

use crate::plot::{color, Figure, Kind, Legend, Marker, Panel, Series};
use cck_lab::closed_loop::{SimConfig, Trajectory};
use cck_lab::evaluate::{mean_curves, run_batch_with_progress, summarize, Trial};
use cck_lab::metrics::{eigenvalues, sq_norm_q, BatchSummary};
use cck_lab::model::Model;
use cck_lab::plant::{time, tip_x, Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Complex;
use serde_json::{json, Value};
use std::fmt::Write as _;
use crate::reference::Models;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Figs. 4–5: the canonical models, T = 2…9 (docs/method.md §11.1).
const FIG4_TAUS: [u32; 8] = [2, 3, 4, 5, 6, 7, 8, 9];
fn fig4_model(t: u32) -> String {
    format!("cartpole__tau_{t}_obs_3_eps_6.json")
}

/// Figs. 7–9: the tors models with M = 9, ε = 1.1 that stabilise, T = 1, 2, 4 (docs/method.md §11.3).
const TORS: [(f64, &str); 3] = [
    (
        1.0,
        "cartpole_tors_walls__tau_1.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    ),
    (
        2.0,
        "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    ),
    (
        4.0,
        "cartpole_tors_walls__tau_4.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    ),
];

/// Fig. 6: Models A–D (docs/method.md §11.3), each with the authors' saved trajectories (seed, file).
struct Fig6Model {
    name: &'static str,
    what: &'static str,
    file: &'static str,
    authors: &'static [(u32, &'static str)],
}
const FIG6: [Fig6Model; 4] = [
    Fig6Model {
        name: "A",
        what: "canonical CCK (no walls, no spring)",
        file: "cartpole_tors_walls__tau_2_obs_3_eps_6_NOWALLS_NOSPRING.json",
        authors: &[
            (0, "klqr_nowalls_nospring_rng0.csv"),
            (5, "klqr_nowalls_nospring_rng5.csv"),
        ],
    },
    Fig6Model {
        name: "B",
        what: "CCK with spring, no walls",
        file: "cartpole_tors_walls__tau_2_obs_9_eps_1.1_0_wall_0_2_0.05.json",
        authors: &[(0, "klqr_nowalls_rng0.csv"), (5, "klqr_nowalls_rng5.csv")],
    },
    Fig6Model {
        name: "C",
        what: "CCK with spring and walls",
        file: "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
        authors: &[(0, "klqr_rng0.csv"), (5, "cck_lqr_rng5.csv")],
    },
    Fig6Model {
        name: "D",
        what: "DMDc with spring and walls",
        file: "cartpole_tors_walls__DMDc_tau_2_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
        authors: &[(5, "dmdc_lqr_rng5.csv")],
    },
];
const FIG6_SEEDS: [u32; 2] = [0, 5];

/// §IV.B controllers (docs/method.md §11.2).
const IVB_AWARE: &str = "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json";
const IVB_UNAWARE: &str = "cartpole_walls__tau_2_obs_3_eps_6.json";
/// The paper's §IV.B percentages: aware < 1, < 10, position < 0.1; unaware all three.
const IVB_PAPER: [f64; 4] = [27.4, 69.5, 100.0, 16.5];
/// Tolerance in percentage points (the wall-aware loop is chaotic, docs/method.md §11.2).
const IVB_TOL: f64 = 3.0;

/// Batch sizes and horizons (docs/method.md §10–§11).
const TRIALS: u32 = 100;
const IVB_TRIALS: u32 = 1000;
const STEPS_12S: usize = 1200;
const STEPS_6S: usize = 600;

/// A Fig.-6 run counts as stabilised when it stays finite and ends with ‖q‖² below this (the
/// loops settle at a small offset, docs/method.md §10, not exactly at 0).
const SETTLED_SQ_NORM: f64 = 1e-2;
/// Agreement with the authors' saved Fig.-6 trajectories (README: an exact re-implementation
/// reproduces them to 1e-11; the CSVs carry 15 significant digits).
const FIG6_MATCH_TOL: f64 = 1e-9;
/// Fig. 8 "settling time": the first time after which the mean ‖q‖² stays below this.
const SETTLE_LEVEL: f64 = 1e-2;

fn check(b: bool) -> &'static str {
    if b {
        "PASS"
    } else {
        "FAIL"
    }
}

/// Shortest round-trip decimal, or an empty CSV field for a non-finite value.
fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// A fraction as a percentage, without binary noise (0.286 → 28.6, not 28.599999999999998).
fn percent(frac: f64) -> f64 {
    (frac * 100.0 * 1e9).round() / 1e9
}

/// T as it appears in labels and column names: 2, 2.5.
fn tname(t: f64) -> String {
    format!("{t}")
}

/// A JSON number, or null when not finite.
fn jnum(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

struct Ctx {
    models: Models,
    out: PathBuf,
    pb: ProgressBar,
    written: Vec<String>,
}

impl Ctx {
    fn load(&self, file: &str) -> Result<Model, String> {
        let text = self.models.read(file)?;
        Model::from_json(&text).map_err(|e| format!("model '{file}' ({}): {e}", self.models.describe()))
    }

    #[allow(clippy::too_many_arguments)] // one experiment's full description
    fn batch(
        &self,
        scenario: Scenario,
        tau: f64,
        steps: usize,
        model: &Model,
        ics: IcGenerator,
        n: u32,
        keep: bool,
    ) -> Vec<Trial> {
        let cfg = SimConfig {
            params: Params::scenario(scenario, tau),
            integrator: Integrator::Euler,
            dt: DT,
            steps,
        };
        let seeds: Vec<u32> = (0..n).collect();
        run_batch_with_progress(&cfg, model, ics, &seeds, keep, &|| self.pb.inc(1))
    }

    fn write(&mut self, name: &str, text: &str) -> Result<(), String> {
        let path = self.out.join(name);
        std::fs::write(&path, text)
            .map_err(|e| format!("cannot write '{}': {e}", path.display()))?;
        self.written.push(name.to_string());
        Ok(())
    }

    fn svg(&mut self, name: &str, fig: &Figure) -> Result<(), String> {
        let path = self.out.join(name);
        fig.write_svg(&path)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        self.written.push(name.to_string());
        Ok(())
    }
}

/// Mean curves of one batch (Figs. 4, 8).
struct Curves {
    tau: f64,
    msq: Vec<f64>,
    u: Vec<f64>,
    finite: usize,
    summary: BatchSummary,
}

fn curves(tau: f64, trials: &[Trial]) -> Curves {
    let (msq, u, finite) = mean_curves(trials);
    Curves {
        tau,
        msq,
        u,
        finite,
        summary: summarize(trials),
    }
}

/// The first time after which `v` stays below `level` (None if it never settles).
fn settling_time(v: &[f64], level: f64) -> Option<f64> {
    // NaN counts as not settled.
    let last_above = v.iter().rposition(|&x| x >= level || x.is_nan());
    match last_above {
        None => Some(0.0),
        Some(k) if k + 1 < v.len() => Some(time(k + 1, DT)),
        Some(_) => None,
    }
}

/// Figs. 4 and 8: CSV and two-panel SVG of mean ‖q‖² and mean |u| against time.
fn mean_curve_outputs(
    ctx: &mut Ctx,
    stem: &str,
    title: &str,
    runs: &[Curves],
) -> Result<(), String> {
    let n = runs.iter().map(|c| c.msq.len()).max().unwrap_or(0);
    let mut csv = String::from("t");
    for c in runs {
        write!(csv, ",msq_T{}", tname(c.tau)).unwrap();
    }
    for c in runs {
        write!(csv, ",u_T{}", tname(c.tau)).unwrap();
    }
    csv.push('\n');
    for k in 0..n {
        csv.push_str(&num(time(k, DT)));
        for c in runs {
            csv.push(',');
            csv.push_str(&c.msq.get(k).map_or(String::new(), |&v| num(v)));
        }
        for c in runs {
            csv.push(',');
            csv.push_str(&c.u.get(k).map_or(String::new(), |&v| num(v)));
        }
        csv.push('\n');
    }
    ctx.write(&format!("{stem}.csv"), &csv)?;

    let label = |c: &Curves| {
        if c.finite == c.summary.trials {
            format!("T = {} s", tname(c.tau))
        } else {
            format!(
                "T = {} s ({}/{} finite)",
                tname(c.tau),
                c.finite,
                c.summary.trials
            )
        }
    };
    let series = |pick: &dyn Fn(&Curves) -> &Vec<f64>| -> Vec<Series> {
        runs.iter()
            .enumerate()
            .map(|(i, c)| {
                let pts = pick(c)
                    .iter()
                    .enumerate()
                    .map(|(k, &v)| (time(k, DT), v))
                    .collect();
                Series::line(label(c), color(i), pts)
            })
            .collect()
    };
    let trials = runs.first().map_or(0, |c| c.summary.trials);
    let mut top = Panel::new(
        format!("Mean squared state norm over {trials} trials (log scale)"),
        "t (s)",
        "mean ‖q‖² = x² + θ² + ẋ² + θ̇²",
    );
    top.series = series(&|c| &c.msq);
    top.log_y = true;
    top.x_range = Some((0.0, time(n, DT)));
    top.legend = Legend::None;
    let mut bottom = Panel::new(
        format!("Mean control effort over {trials} trials (log scale)"),
        "t (s)",
        "mean |u| (N)",
    );
    bottom.series = series(&|c| &c.u);
    bottom.log_y = true;
    bottom.x_range = top.x_range;
    bottom.legend = Legend::None;
    let legend = runs
        .iter()
        .enumerate()
        .map(|(i, c)| (label(c), color(i), Kind::Line(2)))
        .collect();
    let fig = Figure {
        title: title.into(),
        size: (1100, 920),
        grid: (2, 1),
        panels: vec![top, bottom],
        legend,
    };
    ctx.svg(&format!("{stem}.svg"), &fig)
}

/// Figs. 5 and 9: total LQR cost against T.
fn cost_outputs(ctx: &mut Ctx, stem: &str, title: &str, runs: &[Curves]) -> Result<(), String> {
    let mut csv = String::from("T,lqr_cost_sum,finite\n");
    for c in runs {
        writeln!(
            csv,
            "{},{},{}",
            tname(c.tau),
            num(c.summary.lqr_cost_sum),
            c.summary.finite
        )
        .unwrap();
    }
    ctx.write(&format!("{stem}.csv"), &csv)?;
    let pts: Vec<(f64, f64)> = runs
        .iter()
        .map(|c| (c.tau, c.summary.lqr_cost_sum))
        .collect();
    let trials = runs.first().map_or(0, |c| c.summary.trials);
    let mut p = Panel::new(
        format!("Total LQR cost J = Σ over {trials} trials of Σₖ (ψₖᵀQψₖ + R uₖ²)"),
        "pre-filter time constant T (s)",
        "total LQR cost J",
    );
    p.series = vec![Series::line("", color(0), pts).with_kind(Kind::LineMarkers(Marker::Dot, 5))];
    let (lo, hi) = (
        runs.iter().map(|c| c.tau).fold(f64::INFINITY, f64::min),
        runs.iter().map(|c| c.tau).fold(f64::NEG_INFINITY, f64::max),
    );
    let m = 0.05 * (hi - lo).max(1.0);
    p.x_range = Some((lo - m, hi + m));
    p.legend = Legend::None;
    let fig = Figure {
        title: title.into(),
        size: (900, 560),
        grid: (1, 1),
        panels: vec![p],
        legend: Vec::new(),
    };
    ctx.svg(&format!("{stem}.svg"), &fig)
}

fn strictly_increasing(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite()) && v.windows(2).all(|w| w[0] < w[1])
}

/// One Fig.-6 run.
struct Fig6Run {
    model: usize,
    seed: u32,
    traj: Trajectory,
    stabilised: bool,
    final_sq_norm: f64,
    max_abs_tip: f64,
    wall_contact: bool,
    /// Max |Δ| against the authors' saved trajectory, where one exists.
    vs_authors: Option<f64>,
}

/// Parses one of the authors' Fig.-6 CSVs (5 rows × N columns, no header).
fn read_authors_fig6(name: &str) -> Option<Vec<Vec<f64>>> {
    let text = crate::reference::fig6_run(name)?;
    let rows: Option<Vec<Vec<f64>>> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|s| s.trim().parse::<f64>().ok()).collect())
        .collect();
    rows.filter(|r| r.len() == 5)
}

fn max_dev(traj: &Trajectory, rows: &[Vec<f64>]) -> f64 {
    let n = traj.z.len().min(rows[0].len());
    let mut m = 0.0f64;
    for k in 0..n {
        for (i, row) in rows.iter().enumerate() {
            let d = (traj.z[k][i] - row[k]).abs();
            m = if d.is_nan() { f64::INFINITY } else { m.max(d) };
        }
    }
    m
}

/// Eigenvalue groups of one Fig.-7 model.
struct Eigs {
    tau: f64,
    prefilter: f64,
    rbf: Vec<Complex<f64>>,
    rest: Vec<Complex<f64>>,
    closed: Vec<Complex<f64>>,
    rho_a: f64,
    rho_cl: f64,
}

fn fig7_eigs(tau: f64, m: &Model) -> Eigs {
    let a = m.a_matrix();
    let n = a.nrows();
    let prefilter = a[(4, 4)];
    let rbf_block = a.view((5, 5), (n - 5, n - 5)).into_owned();
    let rbf = eigenvalues(&rbf_block);
    let mut all = eigenvalues(&a);
    // "The rest": the eigenvalues of A with the pre-filter pole taken out once (the F row of a
    // CCK model is (0, …, 0, 1 − Δt/T, 0, …), so 1 − Δt/T is an exact eigenvalue of A).
    if let Some(i) = all
        .iter()
        .enumerate()
        .min_by(|x, y| {
            (x.1 - Complex::new(prefilter, 0.0))
                .norm()
                .partial_cmp(&(y.1 - Complex::new(prefilter, 0.0)).norm())
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .map(|(i, _)| i)
    {
        all.remove(i);
    }
    let bk = m.b_matrix() * m.k_row();
    let closed = eigenvalues(&(&a - bk));
    let rho = |v: &[Complex<f64>]| v.iter().map(|c| c.norm()).fold(0.0, f64::max);
    let rho_a = rho(&all).max(prefilter.abs());
    let rho_cl = rho(&closed);
    Eigs {
        tau,
        prefilter,
        rbf,
        rest: all,
        closed,
        rho_a,
        rho_cl,
    }
}

fn cpoints(v: &[Complex<f64>]) -> Vec<(f64, f64)> {
    v.iter().map(|c| (c.re, c.im)).collect()
}

/// What the experiments hold at most: the models, one batch of kept trajectories (the mean
/// curves of Figs. 4 and 8), the Fig. 6 runs and the figures' text.
fn check_memory(models: &[&Model]) -> Result<(), String> {
    let model_bytes: u64 = models.iter().map(|m| cck_lab::model::bytes(m.lifted_dim() as u64, m.m() as u64, m.centers.first().map_or(5, Vec::len) as u64)).sum();
    let sample = (5 * 8 + 8) as u64;
    let trajectories = TRIALS as u64 * STEPS_12S as u64 * sample + (FIG6.len() * FIG6_SEEDS.len()) as u64 * STEPS_12S as u64 * sample;
    let figures = 32_000_000;
    let need = cck_lab::memory::Need { bytes: model_bytes + trajectories + figures, parts: vec![("models", model_bytes), ("trajectories", trajectories), ("figures", figures)], per_sample: 0 };
    cck_lab::memory::check("cck reproduce", &need, &cck_lab::memory::budget(), &["--max-memory where more memory is free".into()])
}

pub fn run(out: &Path, models: Models) -> Result<(), String> {
    let start = Instant::now();
    let total = (FIG4_TAUS.len() as u32 * TRIALS
        + TORS.len() as u32 * TRIALS
        + 2 * IVB_TRIALS
        + (FIG6.len() * FIG6_SEEDS.len()) as u32) as u64;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{msg:<28} [{bar:30}] {pos}/{len} trials ({eta})")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    let mut ctx = Ctx {
        models,
        out: out.to_path_buf(),
        pb,
        written: Vec::new(),
    };

    // Load every model first, so a missing file fails before any work.
    let fig4_models: Vec<(u32, Model)> = FIG4_TAUS
        .iter()
        .map(|&t| ctx.load(&fig4_model(t)).map(|m| (t, m)))
        .collect::<Result<_, _>>()?;
    let tors_models: Vec<(f64, Model)> = TORS
        .iter()
        .map(|&(t, f)| ctx.load(f).map(|m| (t, m)))
        .collect::<Result<_, _>>()?;
    let fig6_models: Vec<Model> = FIG6
        .iter()
        .map(|m| ctx.load(m.file))
        .collect::<Result<_, _>>()?;
    let aware = ctx.load(IVB_AWARE)?;
    let unaware = ctx.load(IVB_UNAWARE)?;
    let nominal = fig4_models
        .iter()
        .map(|(t, m)| (*t as f64, m))
        .chain(tors_models.iter().map(|(t, m)| (*t, m)))
        .chain(fig6_models.iter().map(|m| (2.0, m)))
        .chain([(2.0, &aware), (2.0, &unaware)]);
    for (t, m) in nominal {
        if (m.tau - t).abs() > 1e-9 * t {
            return Err(format!(
                "a model of the paper's T = {t} s has T = Δt/B₅ = {} s: not the authors' file?",
                m.tau
            ));
        }
    }
    check_memory(&fig4_models.iter().map(|(_, m)| m).chain(tors_models.iter().map(|(_, m)| m)).chain(&fig6_models).chain([&aware, &unaware]).collect::<Vec<_>>())?;
    std::fs::create_dir_all(out)
        .map_err(|e| format!("cannot create --out '{}': {e}", out.display()))?;

    // ---- Figs. 4 and 5: canonical, T = 2…9 ----
    ctx.pb.set_message("Figs. 4-5 (canonical)");
    let fig4: Vec<Curves> = fig4_models
        .iter()
        .map(|(t, m)| {
            // The plant runs with the model's T = Δt/B₅; labels use the T of the file name.
            let trials = ctx.batch(
                Scenario::Canonical,
                m.tau,
                STEPS_12S,
                m,
                IcGenerator::Canonical,
                TRIALS,
                true,
            );
            curves(*t as f64, &trials)
        })
        .collect();
    mean_curve_outputs(
        &mut ctx,
        "fig4",
        "Fig. 4 — canonical cart-pole (no walls, no spring), CCK LQR for T = 2…9 s",
        &fig4,
    )?;
    cost_outputs(
        &mut ctx,
        "fig5",
        "Fig. 5 — total LQR cost vs pre-filter T (canonical)",
        &fig4,
    )?;
    let fig5_costs: Vec<f64> = fig4.iter().map(|c| c.summary.lqr_cost_sum).collect();
    let fig5_ok = strictly_increasing(&fig5_costs);
    let fig5_all_finite = fig4.iter().all(|c| c.summary.finite == c.summary.trials);

    // ---- Fig. 6: walls + spring, Models A–D, seeds 0 and 5 ----
    ctx.pb.set_message("Fig. 6 (walls + spring)");
    let s3 = Params::scenario(Scenario::WallsSpring, 2.0);
    let mut fig6: Vec<Fig6Run> = Vec::new();
    for (mi, m) in fig6_models.iter().enumerate() {
        let seeds = FIG6_SEEDS;
        let cfg = SimConfig {
            params: s3,
            integrator: Integrator::Euler,
            dt: DT,
            steps: STEPS_12S,
        };
        let runs =
            run_batch_with_progress(&cfg, m, IcGenerator::Fig6, &seeds, true, &|| ctx.pb.inc(1));
        for t in runs {
            let traj = t.trajectory.expect("kept");
            let last = traj.z.last().copied().unwrap_or([f64::NAN; 5]);
            let final_sq_norm = sq_norm_q(&last);
            let max_abs_tip = traj
                .z
                .iter()
                .map(|z| tip_x(&s3, z).abs())
                .fold(
                    0.0,
                    |a: f64, b| if b.is_nan() { f64::INFINITY } else { a.max(b) },
                );
            let vs_authors = FIG6[mi]
                .authors
                .iter()
                .find(|(s, _)| *s == t.seed)
                .and_then(|(_, f)| read_authors_fig6(f))
                .map(|rows| max_dev(&traj, &rows));
            fig6.push(Fig6Run {
                model: mi,
                seed: t.seed,
                stabilised: traj.finite() && final_sq_norm < SETTLED_SQ_NORM,
                final_sq_norm,
                max_abs_tip,
                wall_contact: max_abs_tip > s3.x_right,
                vs_authors,
                traj,
            });
        }
    }
    fig6_outputs(&mut ctx, &s3, &fig6)?;
    let fig6_cd_ok = fig6.iter().filter(|r| r.model >= 2).all(|r| r.stabilised);
    let fig6_c_ok = fig6.iter().filter(|r| r.model == 2).all(|r| r.stabilised);
    let fig6_compared = fig6.iter().filter(|r| r.vs_authors.is_some()).count();
    let fig6_max_dev = fig6.iter().filter_map(|r| r.vs_authors).fold(0.0, f64::max);
    let fig6_match = fig6_compared > 0 && fig6_max_dev < FIG6_MATCH_TOL;

    // ---- Fig. 7: eigenvalues of the T = 1, 2, 4 tors models ----
    let eigs: Vec<Eigs> = tors_models.iter().map(|(t, m)| fig7_eigs(*t, m)).collect();
    fig7_outputs(&mut ctx, &eigs)?;
    let fig7_prefilter_ok = eigs
        .iter()
        .all(|e| (e.prefilter - (1.0 - DT / e.tau)).abs() < 1e-12);
    let fig7_cl_stable = eigs.iter().all(|e| e.rho_cl < 1.0);

    // ---- Figs. 8 and 9: walls + spring, T = 1, 2, 4 ----
    ctx.pb.set_message("Figs. 8-9 (walls + spring)");
    let fig8: Vec<Curves> = tors_models
        .iter()
        .map(|(t, m)| {
            let trials = ctx.batch(
                Scenario::WallsSpring,
                m.tau,
                STEPS_12S,
                m,
                IcGenerator::WallsSpring,
                TRIALS,
                true,
            );
            curves(*t, &trials)
        })
        .collect();
    mean_curve_outputs(
        &mut ctx,
        "fig8",
        "Fig. 8 — cart-pole with walls (±0.2 m) and torsional spring, CCK LQR for T = 1, 2, 4 s",
        &fig8,
    )?;
    cost_outputs(
        &mut ctx,
        "fig9",
        "Fig. 9 — total LQR cost vs pre-filter T (walls + spring)",
        &fig8,
    )?;
    let fig9_costs: Vec<f64> = fig8.iter().map(|c| c.summary.lqr_cost_sum).collect();
    let fig9_ok = strictly_increasing(&fig9_costs);
    let settle: Vec<Option<f64>> = fig8
        .iter()
        .map(|c| settling_time(&c.msq, SETTLE_LEVEL))
        .collect();
    let fastest = settle
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.map(|s| (i, s)))
        .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal))
        .map(|(i, _)| fig8[i].tau);
    let fig8_t4_fastest = fastest == Some(4.0);

    // ---- §IV.B: walls, 1000 trials of 6 s ----
    ctx.pb.set_message("§IV.B (walls)");
    let aware_s = summarize(&ctx.batch(
        Scenario::Walls,
        2.0,
        STEPS_6S,
        &aware,
        IcGenerator::Walls,
        IVB_TRIALS,
        false,
    ));
    let unaware_s = summarize(&ctx.batch(
        Scenario::Walls,
        2.0,
        STEPS_6S,
        &unaware,
        IcGenerator::Walls,
        IVB_TRIALS,
        false,
    ));
    ctx.pb.finish_and_clear();
    let pct = |s: &BatchSummary| {
        [
            percent(s.frac_mse_below_1),
            percent(s.frac_mse_below_10),
            percent(s.frac_pos_mse_below_0_1),
            percent(s.frac_all_three),
        ]
    };
    let (pa, pu) = (pct(&aware_s), pct(&unaware_s));
    let ivb_got = [pa[0], pa[1], pa[2], pu[3]];
    let ivb_each: Vec<bool> = ivb_got
        .iter()
        .zip(IVB_PAPER)
        .map(|(g, p)| (g - p).abs() <= IVB_TOL)
        .collect();
    let ivb_ok = ivb_each.iter().all(|&b| b);
    ivb_outputs(&mut ctx, &aware_s, &unaware_s, &ivb_each)?;

    // ---- summary.json / summary.md ----
    let checks = json!({
        "fig5_strictly_increasing": fig5_ok,
        "fig9_increasing": fig9_ok,
        "ivb_within_3_points": ivb_ok,
        "fig6_c_d_stabilise": fig6_cd_ok,
        "fig6_c_stabilises": fig6_c_ok,
        "fig6_matches_authors": fig6_match,
        "fig7_prefilter_pole_exact": fig7_prefilter_ok,
        "fig7_closed_loop_stable": fig7_cl_stable,
        "fig8_t4_settles_fastest": fig8_t4_fastest,
    });
    // The headline: the paper's quantitative claims (Figs. 5, 9, §IV.B) and Fig. 6 as the authors
    // saved it. "D stabilises" is reported separately (their own saved D run does not settle).
    let all_pass = fig5_ok && fig9_ok && ivb_ok && fig6_match && fig6_c_ok;
    let batch_json = |runs: &[Curves]| {
        json!({
            "T": runs.iter().map(|c| c.tau).collect::<Vec<_>>(),
            "lqr_cost_sum": runs.iter().map(|c| jnum(c.summary.lqr_cost_sum)).collect::<Vec<_>>(),
            "finite": runs.iter().map(|c| c.summary.finite).collect::<Vec<_>>(),
            "trials": runs.first().map_or(0, |c| c.summary.trials),
            "frac_settled": runs.iter().map(|c| c.summary.frac_settled).collect::<Vec<_>>(),
        })
    };
    let ivb_json = |s: &BatchSummary, file: &str| {
        let p = pct(s);
        json!({
            "model": file,
            "trials": s.trials,
            "finite": s.finite,
            "frac_mse_below_1": p[0],
            "frac_mse_below_10": p[1],
            "frac_pos_mse_below_0.1": p[2],
            "frac_all_three": p[3],
        })
    };
    let mut fig8_json = batch_json(&fig8);
    fig8_json["settling_time_s"] = json!(settle);
    fig8_json["settle_level"] = json!(SETTLE_LEVEL);
    let summary = json!({
        "checks": checks,
        "all_pass": all_pass,
        "fig4": batch_json(&fig4),
        "fig5": {
            "T": fig4.iter().map(|c| c.tau).collect::<Vec<_>>(),
            "lqr_cost_sum": fig5_costs.iter().map(|&v| jnum(v)).collect::<Vec<_>>(),
            "finite": fig4.iter().map(|c| c.summary.finite).collect::<Vec<_>>(),
            "strictly_increasing": fig5_ok,
        },
        "fig6": fig6.iter().map(|r| json!({
            "model": FIG6[r.model].name,
            "file": FIG6[r.model].file,
            "seed": r.seed,
            "finite": r.traj.finite(),
            "final_sq_norm": jnum(r.final_sq_norm),
            "stabilised": r.stabilised,
            "max_abs_tip_x": jnum(r.max_abs_tip),
            "wall_contact": r.wall_contact,
            "max_abs_dev_vs_authors": r.vs_authors.map(jnum),
        })).collect::<Vec<_>>(),
        "fig6_authors_comparison": {
            "runs_compared": fig6_compared,
            "max_abs_dev": fig6_max_dev,
            "tolerance": FIG6_MATCH_TOL,
        },
        "fig7": eigs.iter().map(|e| json!({
            "T": e.tau,
            "prefilter_pole": e.prefilter,
            "spectral_radius_A": e.rho_a,
            "spectral_radius_A_minus_BK": e.rho_cl,
        })).collect::<Vec<_>>(),
        "fig8": fig8_json,
        "fig9": {
            "T": fig8.iter().map(|c| c.tau).collect::<Vec<_>>(),
            "lqr_cost_sum": fig9_costs.iter().map(|&v| jnum(v)).collect::<Vec<_>>(),
            "finite": fig8.iter().map(|c| c.summary.finite).collect::<Vec<_>>(),
            "increasing": fig9_ok,
        },
        "table_ivb": {
            "aware": ivb_json(&aware_s, IVB_AWARE),
            "unaware": ivb_json(&unaware_s, IVB_UNAWARE),
            "paper": {
                "aware_frac_mse_below_1": IVB_PAPER[0],
                "aware_frac_mse_below_10": IVB_PAPER[1],
                "aware_frac_pos_mse_below_0.1": IVB_PAPER[2],
                "unaware_frac_all_three": IVB_PAPER[3],
            },
            "tolerance_points": IVB_TOL,
            "within_tolerance": ivb_each,
        },
    });
    ctx.write(
        "summary.json",
        &(serde_json::to_string_pretty(&summary).unwrap() + "\n"),
    )?;

    let md = summary_md(SummaryInput {
        fig4: &fig4,
        fig5_ok,
        fig5_all_finite,
        fig6: &fig6,
        fig6_cd_ok,
        fig6_c_ok,
        fig6_match,
        fig6_compared,
        fig6_max_dev,
        eigs: &eigs,
        fig7_prefilter_ok,
        fig7_cl_stable,
        fig8: &fig8,
        settle: &settle,
        fig8_t4_fastest,
        fig9_ok,
        aware: &aware_s,
        unaware: &unaware_s,
        ivb_each: &ivb_each,
    });
    ctx.write("summary.md", &md)?;

    let secs = start.elapsed().as_secs_f64();
    let costs = |v: &[f64]| {
        v.iter()
            .map(|c| format!("{c:.4e}"))
            .collect::<Vec<_>>()
            .join(" < ")
    };
    println!(
        "cck reproduce: {} files in {} ({secs:.1} s)",
        ctx.written.len(),
        out.display()
    );
    println!(
        "  Fig. 5  J(T), T = 2..9 strictly increasing: {}  [{}]",
        check(fig5_ok),
        costs(&fig5_costs)
    );
    println!(
        "  Fig. 6  matches the authors' {fig6_compared} saved runs (max |Δ| {fig6_max_dev:.1e}): {}; C stabilises: {}; D (DMDc) {} (informational)",
        check(fig6_match),
        check(fig6_c_ok),
        if fig6_cd_ok { "stabilises too" } else { "keeps bouncing between the walls, as in the authors' saved run" }
    );
    println!(
        "  Fig. 9  J(1) < J(2) < J(4): {}  [{}]",
        check(fig9_ok),
        costs(&fig9_costs)
    );
    println!(
        "  §IV.B   aware {:.1} / {:.1} / {:.1} %, unaware all-three {:.1} % (paper 27.4 / 69.5 / 100 / 16.5, ±3): {}",
        pa[0],
        pa[1],
        pa[2],
        pu[3],
        check(ivb_ok)
    );
    println!("  see {}", out.join("summary.md").display());
    Ok(())
}

fn fig6_label(model: usize) -> String {
    format!("Model {}: {}", FIG6[model].name, FIG6[model].what)
}

fn fig6_outputs(ctx: &mut Ctx, p: &Params, runs: &[Fig6Run]) -> Result<(), String> {
    let n = runs.iter().map(|r| r.traj.z.len()).max().unwrap_or(0);
    let mut csv = String::from("t");
    for r in runs {
        for c in ["x", "theta", "xdot", "thetadot", "F", "u", "tipx"] {
            write!(csv, ",{c}_{}_seed{}", FIG6[r.model].name, r.seed).unwrap();
        }
    }
    csv.push('\n');
    for k in 0..n {
        csv.push_str(&num(time(k, DT)));
        for r in runs {
            let z = r.traj.z.get(k).copied().unwrap_or([f64::NAN; 5]);
            let u = r.traj.u.get(k).copied().unwrap_or(f64::NAN);
            for v in [z[0], z[1], z[2], z[3], z[4], u, tip_x(p, &z)] {
                csv.push(',');
                csv.push_str(&num(v));
            }
        }
        csv.push('\n');
    }
    ctx.write("fig6.csv", &csv)?;

    // Rows: x, θ, tip x; one column per seed.
    type Pick = fn(&Params, &[f64; 5]) -> f64;
    let rows: [(&str, &str, Pick); 3] = [
        ("cart position", "x (m)", |_, z| z[0]),
        ("pole angle", "θ (rad)", |_, z| z[1]),
        ("pole-tip position", "x − l·sin θ (m)", |p, z| {
            tip_x(p, z)
        }),
    ];
    let mut panels = Vec::new();
    for (ri, (what, ylab, pick)) in rows.iter().enumerate() {
        for &seed in &FIG6_SEEDS {
            let mut panel = Panel::new(format!("{what}, seed {seed}"), "t (s)", *ylab);
            for r in runs.iter().filter(|r| r.seed == seed) {
                let mut pts: Vec<(f64, f64)> = r
                    .traj
                    .z
                    .iter()
                    .enumerate()
                    .map(|(k, z)| (time(k, DT), pick(p, z)))
                    .collect();
                // Keep a runaway trajectory from flattening the others: clip the view.
                for q in pts.iter_mut() {
                    if q.1.abs() > 50.0 {
                        q.1 = f64::NAN;
                    }
                }
                panel
                    .series
                    .push(Series::line(fig6_label(r.model), color(r.model), pts));
            }
            panel.x_range = Some((0.0, time(n, DT)));
            if ri == 2 {
                panel.hlines = vec![
                    (p.x_left, "left wall".into()),
                    (p.x_right, "right wall".into()),
                ];
            }
            panel.legend = Legend::None;
            panels.push(panel);
        }
    }
    let legend = (0..FIG6.len())
        .map(|i| (fig6_label(i), color(i), Kind::Line(2)))
        .collect();
    let fig = Figure {
        title: "Fig. 6 — cart-pole with walls (±0.2 m) and torsional spring, T = 2 s: Models A–D"
            .into(),
        size: (1500, 1250),
        grid: (3, 2),
        panels,
        legend,
    };
    ctx.svg("fig6.svg", &fig)
}

fn fig7_outputs(ctx: &mut Ctx, eigs: &[Eigs]) -> Result<(), String> {
    let mut csv = String::from("model,T,kind,re,im\n");
    for (e, (_, file)) in eigs.iter().zip(TORS.iter()) {
        let mut row = |kind: &str, c: Complex<f64>| {
            writeln!(
                csv,
                "{file},{},{kind},{},{}",
                tname(e.tau),
                num(c.re),
                num(c.im)
            )
            .unwrap();
        };
        row("prefilter", Complex::new(e.prefilter, 0.0));
        e.rbf.iter().for_each(|&c| row("rbf_block", c));
        e.rest.iter().for_each(|&c| row("rest", c));
        e.closed.iter().for_each(|&c| row("closed_loop", c));
    }
    ctx.write("fig7.csv", &csv)?;

    // One window for all panels: every eigenvalue in view, with margins (equal axis scales
    // then widen the shorter range).
    let all = eigs.iter().flat_map(|e| {
        e.rbf
            .iter()
            .chain(&e.rest)
            .chain(&e.closed)
            .copied()
            .chain([Complex::new(e.prefilter, 0.0)])
    });
    let (mut x0, mut x1, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, 0.0f64);
    for c in all.filter(|c| c.re.is_finite() && c.im.is_finite()) {
        x0 = x0.min(c.re);
        x1 = x1.max(c.re.max(1.0));
        y1 = y1.max(c.im.abs());
    }
    let pad = 0.08 * (x1 - x0).max(2.0 * y1).max(1e-3);
    let (xr, yr) = ((x0 - pad, x1 + pad), (-(y1 + pad), y1 + pad));
    let open_legend: Vec<(String, plotters::style::RGBColor, Kind)> = vec![
        (
            "eig(A), rest (pre-filter pole removed)".into(),
            color(0),
            Kind::Points(Marker::Circle, 5),
        ),
        (
            "eig of the RBF block A[5.., 5..]".into(),
            color(2),
            Kind::Points(Marker::Cross, 5),
        ),
        (
            "pre-filter pole A[4][4] = 1 − Δt/T".into(),
            color(3),
            Kind::Points(Marker::Triangle, 5),
        ),
        (
            "eig(A − BK), closed loop".into(),
            color(4),
            Kind::Points(Marker::Dot, 4),
        ),
        (
            "unit circle".into(),
            plotters::style::RGBColor(120, 120, 120),
            Kind::Line(1),
        ),
    ];
    let mut panels = Vec::new();
    for e in eigs {
        let mut p = Panel::new(
            format!("open loop, T = {} s: ρ(A) = {:.4}", tname(e.tau), e.rho_a),
            "Re λ",
            "Im λ",
        );
        p.series = vec![
            Series::points("", color(0), Marker::Circle, cpoints(&e.rest)),
            Series::points("", color(2), Marker::Cross, cpoints(&e.rbf)),
            Series::points("", color(3), Marker::Triangle, vec![(e.prefilter, 0.0)]),
        ];
        p.unit_circle = true;
        p.x_range = Some(xr);
        p.y_range = Some(yr);
        p.legend = Legend::None;
        panels.push(p);
    }
    for e in eigs {
        let mut p = Panel::new(
            format!(
                "closed loop, T = {} s: ρ(A − BK) = {:.4}",
                tname(e.tau),
                e.rho_cl
            ),
            "Re λ",
            "Im λ",
        );
        p.series = vec![
            Series::points("", color(4), Marker::Dot, cpoints(&e.closed))
                .with_kind(Kind::Points(Marker::Dot, 4)),
        ];
        p.unit_circle = true;
        p.x_range = Some(xr);
        p.y_range = Some(yr);
        p.legend = Legend::None;
        panels.push(p);
    }
    let fig = Figure {
        title: "Fig. 7 — eigenvalues of the walls + spring models (M = 9, ε = 1.1), T = 1, 2, 4 s"
            .into(),
        size: (1500, 1060),
        grid: (2, 3),
        panels,
        legend: open_legend,
    };
    ctx.svg("fig7.svg", &fig)
}

fn ivb_outputs(
    ctx: &mut Ctx,
    aware: &BatchSummary,
    unaware: &BatchSummary,
    ok: &[bool],
) -> Result<(), String> {
    let row = |name: &str, file: &str, s: &BatchSummary| {
        format!(
            "{name},{file},{},{},{},{},{},{}\n",
            s.trials,
            s.finite,
            num(percent(s.frac_mse_below_1)),
            num(percent(s.frac_mse_below_10)),
            num(percent(s.frac_pos_mse_below_0_1)),
            num(percent(s.frac_all_three))
        )
    };
    let csv = format!(
        "controller,model,trials,finite,frac_mse_below_1,frac_mse_below_10,frac_pos_mse_below_0.1,frac_all_three\n{}{}",
        row("wall-aware", IVB_AWARE, aware),
        row("wall-unaware", IVB_UNAWARE, unaware)
    );
    ctx.write("table_ivb.csv", &csv)?;

    let mut md = String::new();
    md.push_str("# §IV.B — compliant walls at ±0.2 m (k_w = 10 N/m), T = 2 s\n\n");
    writeln!(
        md,
        "{} trials of 6 s (600 samples), ICs from the S2 generator with MATLAB rng(seed), seeds 0…{}; \
         per trial over the final second (last 100 samples): full-state MSE = mean of (x² + θ² + ẋ² + θ̇²)/4, \
         position MSE = mean of x². Non-finite trials count as failures. Percentages of all trials.\n",
        aware.trials,
        aware.trials.saturating_sub(1)
    )
    .unwrap();
    md.push_str(
        "| controller | trials | finite | MSE < 1 | MSE < 10 | pos. MSE < 0.1 | all three |\n",
    );
    md.push_str("|---|---:|---:|---:|---:|---:|---:|\n");
    for (name, s) in [
        ("wall-aware (M = 25, ε = 2.1)", aware),
        ("wall-unaware (canonical M = 3, ε = 6)", unaware),
    ] {
        writeln!(
            md,
            "| {name} | {} | {} | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
            s.trials,
            s.finite,
            percent(s.frac_mse_below_1),
            percent(s.frac_mse_below_10),
            percent(s.frac_pos_mse_below_0_1),
            percent(s.frac_all_three)
        )
        .unwrap();
    }
    md.push('\n');
    let got = [
        percent(aware.frac_mse_below_1),
        percent(aware.frac_mse_below_10),
        percent(aware.frac_pos_mse_below_0_1),
        percent(unaware.frac_all_three),
    ];
    ivb_comparison(&mut md, &got, ok);
    md.push_str(
        "\nThe wall-aware closed loop is chaotic (docs/method.md §11.2): 1e-15 perturbations of the ICs move its \
         percentages by a few points, so 27.4 % and 69.5 % count as reproduced within ±3 points; the 100 % \
         and the unaware 16.5 % are robust.\n",
    );
    ctx.write("table_ivb.md", &md)
}

struct SummaryInput<'a> {
    fig4: &'a [Curves],
    fig5_ok: bool,
    fig5_all_finite: bool,
    fig6: &'a [Fig6Run],
    fig6_cd_ok: bool,
    fig6_c_ok: bool,
    fig6_match: bool,
    fig6_compared: usize,
    fig6_max_dev: f64,
    eigs: &'a [Eigs],
    fig7_prefilter_ok: bool,
    fig7_cl_stable: bool,
    fig8: &'a [Curves],
    settle: &'a [Option<f64>],
    fig8_t4_fastest: bool,
    fig9_ok: bool,
    aware: &'a BatchSummary,
    unaware: &'a BatchSummary,
    ivb_each: &'a [bool],
}

fn summary_md(s: SummaryInput<'_>) -> String {
    let mut md = String::new();
    md.push_str("# cck reproduce — paper claims vs. this implementation\n\n");
    md.push_str(
        "All runs use the authors' saved models and gains (`K_stored`), the true nonlinear plant with forward \
         Euler at Δt = 0.01 s, the plant's T equal to the model's T (T = Δt/B₅; the canonical `tau_2` file runs \
         with T = 2 as in the paper) and MATLAB-compatible initial conditions by seed (docs/method.md §10–§11).\n\n",
    );
    let all = [
        s.fig5_ok,
        s.fig9_ok,
        s.ivb_each.iter().all(|&b| b),
        s.fig6_match,
        s.fig6_c_ok,
    ];
    md.push_str("| item | paper | computed | check |\n|---|---|---|---|\n");
    let costs = |runs: &[Curves]| {
        runs.iter()
            .map(|c| format!("{:.4e}", c.summary.lqr_cost_sum))
            .collect::<Vec<_>>()
            .join(" < ")
    };
    writeln!(
        md,
        "| Fig. 5 | total LQR cost increases with T (T = 2…9) | {} | {} |",
        costs(s.fig4),
        check(s.fig5_ok)
    )
    .unwrap();
    writeln!(
        md,
        "| Fig. 9 | total LQR cost: J(1) < J(2) < J(4) | {} | {} |",
        costs(s.fig8),
        check(s.fig9_ok)
    )
    .unwrap();
    let pa = [
        percent(s.aware.frac_mse_below_1),
        percent(s.aware.frac_mse_below_10),
        percent(s.aware.frac_pos_mse_below_0_1),
    ];
    writeln!(
        md,
        "| §IV.B | aware 27.4 % / 69.5 % / 100 %; unaware all-three 16.5 % | aware {:.1} % / {:.1} % / {:.1} %; unaware {:.1} % | {} (±3 points) |",
        pa[0],
        pa[1],
        pa[2],
        percent(s.unaware.frac_all_three),
        check(s.ivb_each.iter().all(|&b| b))
    )
    .unwrap();
    let status = |name: &str| {
        s.fig6
            .iter()
            .filter(|r| FIG6[r.model].name == name)
            .map(|r| {
                format!(
                    "seed {}: {}",
                    r.seed,
                    if r.stabilised {
                        "settles"
                    } else {
                        "does not settle"
                    }
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    writeln!(
        md,
        "| Fig. 6 | the trajectories of the authors' saved Fig.-6 runs | max \\|Δ\\| = {:.1e} over {} saved runs | {} |",
        s.fig6_max_dev,
        s.fig6_compared,
        check(s.fig6_match)
    )
    .unwrap();
    writeln!(
        md,
        "| Fig. 6 | model C (CCK, walls + spring) stabilises despite the walls | C {} | {} |",
        status("C"),
        check(s.fig6_c_ok)
    )
    .unwrap();
    writeln!(
        md,
        "| Fig. 6 | the other controllers (informational; the authors' saved runs behave the same) | D {} (A {}; B {}) | informational |",
        status("D"),
        status("A"),
        status("B")
    )
    .unwrap();
    let settle_str = s
        .fig8
        .iter()
        .zip(s.settle)
        .map(|(c, t)| match t {
            Some(t) => format!("T = {}: {t:.2} s", tname(c.tau)),
            None => format!("T = {}: never", tname(c.tau)),
        })
        .collect::<Vec<_>>()
        .join(", ");
    writeln!(
        md,
        "| Fig. 8 | the T = 4 controller settles fastest | mean ‖q‖² < {SETTLE_LEVEL} from {settle_str} | {} (informational) |",
        check(s.fig8_t4_fastest)
    )
    .unwrap();
    let poles = s
        .eigs
        .iter()
        .map(|e| format!("T = {}: {}", tname(e.tau), e.prefilter))
        .collect::<Vec<_>>()
        .join(", ");
    writeln!(
        md,
        "| Fig. 7 | pre-filter pole A(5,5) = 1 − Δt/T; A − BK Schur stable | {poles}; ρ(A − BK) = {} | {} / {} (informational) |",
        s.eigs.iter().map(|e| format!("{:.4}", e.rho_cl)).collect::<Vec<_>>().join(", "),
        check(s.fig7_prefilter_ok),
        check(s.fig7_cl_stable)
    )
    .unwrap();
    writeln!(
        md,
        "\n**Headline checks (Figs. 5, 9, §IV.B; Fig. 6 reproduction and model C): {}**\n",
        if all.iter().all(|&b| b) {
            "all PASS"
        } else {
            "some FAIL"
        }
    )
    .unwrap();

    // Per-figure sections.
    md.push_str("## Fig. 4 — canonical, mean ‖q‖² and mean |u| (T = 2…9)\n\n");
    md.push_str("![Fig. 4](fig4.svg)\n\n[fig4.svg](fig4.svg) · [fig4.csv](fig4.csv). Plant S1 (no walls, no spring) with the model's T, 100 trials (seeds 0…99) of 12 s, ICs from the S1 generator. Curves average the finite trials.\n\n");
    md.push_str("| T (s) | finite trials | settled (final ‖q‖² < 1e-3) |\n|---:|---:|---:|\n");
    for c in s.fig4 {
        writeln!(
            md,
            "| {} | {}/{} | {:.0} % |",
            tname(c.tau),
            c.finite,
            c.summary.trials,
            percent(c.summary.frac_settled)
        )
        .unwrap();
    }
    md.push_str("\n## Fig. 5 — total LQR cost vs T (canonical)\n\n![Fig. 5](fig5.svg)\n\n[fig5.svg](fig5.svg) · [fig5.csv](fig5.csv). J = Σ over the trials of Σₖ (100‖qₖ‖² + uₖ²), the last u = 0 (docs/method.md §11.1).\n\n");
    md.push_str("| T (s) | J | finite |\n|---:|---:|---:|\n");
    for c in s.fig4 {
        writeln!(
            md,
            "| {} | {:.6e} | {} |",
            tname(c.tau),
            c.summary.lqr_cost_sum,
            c.summary.finite
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nPaper: J increases with T. Computed: strictly increasing over T = 2…9: **{}**{}.\n",
        check(s.fig5_ok),
        if s.fig5_all_finite {
            " (all trials finite)"
        } else {
            " (note: some trials diverged and are left out of J)"
        }
    )
    .unwrap();

    md.push_str("## Fig. 6 — walls + spring, Models A–D, seeds 0 and 5 (T = 2)\n\n![Fig. 6](fig6.svg)\n\n[fig6.svg](fig6.svg) · [fig6.csv](fig6.csv). Plant S3 (walls ±0.2 m, k_t = 2, b_t = 0.05), 12 s, ICs from the Fig.-6 script's generator (F₀ = r₅ − ½).\n\n");
    md.push_str("| model | seed | finite | final ‖q‖² | settled | max \\|tip x\\| (m) | wall contact | max \\|Δ\\| vs authors' CSV |\n|---|---:|---|---:|---|---:|---|---:|\n");
    for r in s.fig6 {
        let m = &FIG6[r.model];
        writeln!(
            md,
            "| {} — {} | {} | {} | {:.3e} | {} | {:.4} | {} | {} |",
            m.name,
            m.what,
            r.seed,
            if r.traj.finite() { "yes" } else { "no" },
            r.final_sq_norm,
            if r.stabilised { "yes" } else { "no" },
            r.max_abs_tip,
            if r.wall_contact { "yes" } else { "no" },
            r.vs_authors.map_or("—".to_string(), |d| format!("{d:.1e}"))
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nEvery run that the authors saved (`data/authors_fig6/*.csv`, {} of the 8) is reproduced to {:.1e} (max \\|Δ\\| over the \
         5 states and 1200 samples): **{}**. Settled = finite with final ‖q‖² < {SETTLED_SQ_NORM}.\n\n\
         Model C (CCK, trained with walls and spring) is the paper's controller; A (trained without walls and spring), \
         B (without walls) and D (DMDc, B identified from data) are its comparisons. Computed: C settles on both seeds \
         (**{}**); D {} (C and D both settling: {}); A {}; B {}.{}\n",
        s.fig6_compared,
        s.fig6_max_dev,
        check(s.fig6_match),
        check(s.fig6_c_ok),
        status("D"),
        check(s.fig6_cd_ok),
        status("A"),
        status("B"),
        if s.fig6_cd_ok {
            ""
        } else {
            " Model D keeps bouncing its pole tip between the walls (a sustained oscillation) instead of \
             settling; the authors' own saved D run (`dmdc_lqr_rng5.csv`) shows the same, since it agrees with this \
             simulation to the precision above."
        }
    )
    .unwrap();

    md.push_str("## Fig. 7 — eigenvalues (T = 1, 2, 4)\n\n![Fig. 7](fig7.svg)\n\n[fig7.svg](fig7.svg) · [fig7.csv](fig7.csv). Kinds: `prefilter` = A(5,5) (1-based), `rbf_block` = eigenvalues of A(6:end, 6:end), `rest` = eigenvalues of the full A with the pre-filter pole taken out once (it is an exact eigenvalue: the F row of A is (0, …, 1 − Δt/T, …, 0)), `closed_loop` = eigenvalues of A − BK.\n\n");
    md.push_str(
        "| T (s) | pre-filter pole | 1 − Δt/T | ρ(A) | ρ(A − BK) |\n|---:|---:|---:|---:|---:|\n",
    );
    for e in s.eigs {
        writeln!(
            md,
            "| {} | {} | {} | {:.6} | {:.6} |",
            tname(e.tau),
            e.prefilter,
            1.0 - DT / e.tau,
            e.rho_a,
            e.rho_cl
        )
        .unwrap();
    }
    md.push_str("\n## Fig. 8 — walls + spring, mean ‖q‖² and mean |u| (T = 1, 2, 4)\n\n![Fig. 8](fig8.svg)\n\n[fig8.svg](fig8.svg) · [fig8.csv](fig8.csv). Plant S3 with the model's T, 100 trials (seeds 0…99) of 12 s, ICs from the S3 batch generator (F₀ = r₅).\n\n");
    md.push_str("| T (s) | finite trials | mean ‖q‖² stays below 1e-2 from |\n|---:|---:|---:|\n");
    for (c, t) in s.fig8.iter().zip(s.settle) {
        writeln!(
            md,
            "| {} | {}/{} | {} |",
            tname(c.tau),
            c.finite,
            c.summary.trials,
            t.map_or("never".to_string(), |t| format!("{t:.2} s"))
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nPaper: the T = 4 controller settles fastest. Computed: **{}** (informational).\n",
        check(s.fig8_t4_fastest)
    )
    .unwrap();
    md.push_str("## Fig. 9 — total LQR cost vs T (walls + spring)\n\n![Fig. 9](fig9.svg)\n\n[fig9.svg](fig9.svg) · [fig9.csv](fig9.csv).\n\n| T (s) | J | finite |\n|---:|---:|---:|\n");
    for c in s.fig8 {
        writeln!(
            md,
            "| {} | {:.6e} | {} |",
            tname(c.tau),
            c.summary.lqr_cost_sum,
            c.summary.finite
        )
        .unwrap();
    }
    writeln!(
        md,
        "\nPaper: 1 < 2 < 4 although T = 4 settles fastest. Computed: **{}**.\n",
        check(s.fig9_ok)
    )
    .unwrap();
    md.push_str("## §IV.B — walls\n\nSee [table_ivb.md](table_ivb.md) · [table_ivb.csv](table_ivb.csv).\n\n");
    let got = [pa[0], pa[1], pa[2], percent(s.unaware.frac_all_three)];
    ivb_comparison(&mut md, &got, s.ivb_each);
    writeln!(
        md,
        "\nFinite trials: aware {}/{}, unaware {}/{}.",
        s.aware.finite, s.aware.trials, s.unaware.finite, s.unaware.trials
    )
    .unwrap();
    md
}

/// The §IV.B comparison table: each number beside the paper's, with its ±3-point check.
fn ivb_comparison(md: &mut String, got: &[f64; 4], ok: &[bool]) {
    md.push_str("| quantity | paper | computed | within ±3 points |\n|---|---:|---:|---|\n");
    let names = ["aware, MSE < 1", "aware, MSE < 10", "aware, position MSE < 0.1", "unaware, all three"];
    for i in 0..4 {
        writeln!(md, "| {} | {:.1} % | {:.1} % | {} |", names[i], IVB_PAPER[i], got[i], check(ok[i])).unwrap();
    }
}
