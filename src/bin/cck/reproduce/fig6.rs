//! Fig. 6: the cart-pole with walls (±0.2 m) and torsional spring, T = 2 s, under Models A–D
//! on seeds 0 and 5 (docs/method.md §11.3): model C, the CCK controller trained with walls and
//! spring, stabilises; every run the authors saved is reproduced to [`MATCH_TOL`].

use super::experiment::{check, jnum, num, preset_file, Check, Context, Experiment, Outcome, Row, SAMPLE_BYTES, STEPS_12S};
use crate::plot::{color, Figure, Kind, Legend, Panel, Series};
use cck_lab::closed_loop::{SimConfig, Trajectory};
use cck_lab::evaluate::run_batch_with_progress;
use cck_lab::metrics::sq_norm_q;
use cck_lab::plant::{time, tip_x, Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;
use serde_json::json;
use std::fmt::Write as _;

/// One of Models A–D, with the authors' saved trajectories (seed, file).
struct Fig6Model {
    /// Its name in the paper and the figure, A–D, which is also its preset key.
    name: &'static str,
    what: &'static str,
    /// The preset's model file.
    file: &'static str,
    authors: &'static [(u32, &'static str)],
}

const MODELS: [Fig6Model; 4] = [
    Fig6Model {
        name: "A",
        what: "canonical CCK (no walls, no spring)",
        file: preset_file("A"),
        authors: &[(0, "klqr_nowalls_nospring_rng0.csv"), (5, "klqr_nowalls_nospring_rng5.csv")],
    },
    Fig6Model {
        name: "B",
        what: "CCK with spring, no walls",
        file: preset_file("B"),
        authors: &[(0, "klqr_nowalls_rng0.csv"), (5, "klqr_nowalls_rng5.csv")],
    },
    Fig6Model {
        name: "C",
        what: "CCK with spring and walls",
        file: preset_file("C"),
        authors: &[(0, "klqr_rng0.csv"), (5, "cck_lqr_rng5.csv")],
    },
    Fig6Model {
        name: "D",
        what: "DMDc with spring and walls",
        file: preset_file("D"),
        authors: &[(5, "dmdc_lqr_rng5.csv")],
    },
];
const SEEDS: [u32; 2] = [0, 5];

/// A run counts as stabilised when it stays finite and ends with ‖q‖² below this (the loops
/// settle at a small offset, docs/method.md §10, not exactly at 0).
const SETTLED_SQ_NORM: f64 = 1e-2;
/// Agreement with the authors' saved trajectories (README: an exact re-implementation
/// reproduces them to 1e-11; the CSVs carry 15 significant digits).
const MATCH_TOL: f64 = 1e-9;

/// One run: a model on a seed.
struct Run {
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
fn read_authors(name: &str) -> Option<Vec<Vec<f64>>> {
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

pub struct Fig6;

impl Experiment for Fig6 {
    fn name(&self) -> &str {
        "Fig. 6 (walls + spring)"
    }

    fn models(&self) -> Vec<(String, f64)> {
        MODELS.iter().map(|m| (m.file.to_string(), 2.0)).collect()
    }

    fn trials(&self) -> u64 {
        (MODELS.len() * SEEDS.len()) as u64
    }

    fn memory(&self) -> u64 {
        (MODELS.len() * SEEDS.len()) as u64 * STEPS_12S as u64 * SAMPLE_BYTES
    }

    fn run(&self, ctx: &Context) -> Result<Outcome, String> {
        let s3 = Params::scenario(Scenario::WallsSpring, 2.0);
        let cfg = SimConfig { params: s3, integrator: Integrator::Euler, dt: DT, steps: STEPS_12S };
        let mut runs: Vec<Run> = Vec::new();
        for (mi, fm) in MODELS.iter().enumerate() {
            let m = ctx.model(fm.file)?;
            for t in run_batch_with_progress(&cfg, m, IcGenerator::Fig6, &SEEDS, true, &|| ctx.pb.inc(1)) {
                let traj = t.trajectory.expect("kept");
                let last = traj.z.last().copied().unwrap_or([f64::NAN; 5]);
                let final_sq_norm = sq_norm_q(&last);
                let max_abs_tip = traj
                    .z
                    .iter()
                    .map(|z| tip_x(&s3, z).abs())
                    .fold(0.0, |a: f64, b| if b.is_nan() { f64::INFINITY } else { a.max(b) });
                let vs_authors = fm
                    .authors
                    .iter()
                    .find(|(s, _)| *s == t.seed)
                    .and_then(|(_, f)| read_authors(f))
                    .map(|rows| max_dev(&traj, &rows));
                runs.push(Run {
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
        let files = outputs(ctx, &s3, &runs)?;
        let settles = |names: &[&str]| runs.iter().filter(|r| names.contains(&MODELS[r.model].name)).all(|r| r.stabilised);
        let v = Verdict {
            cd_ok: settles(&["C", "D"]),
            c_ok: settles(&["C"]),
            compared: runs.iter().filter(|r| r.vs_authors.is_some()).count(),
            max_dev: runs.iter().filter_map(|r| r.vs_authors).fold(0.0, f64::max),
        };
        let matched = v.compared > 0 && v.max_dev < MATCH_TOL;
        let status = |name: &str| status(&runs, name);
        Ok(Outcome {
            checks: vec![
                Check { key: "fig6_c_d_stabilise", pass: v.cd_ok, headline: false },
                Check { key: "fig6_c_stabilises", pass: v.c_ok, headline: true },
                Check { key: "fig6_matches_authors", pass: matched, headline: true },
            ],
            rows: vec![
                Row {
                    rank: 4,
                    text: format!(
                        "| Fig. 6 | the trajectories of the authors' saved Fig.-6 runs | max \\|Δ\\| = {:.1e} over {} saved runs | {} |",
                        v.max_dev,
                        v.compared,
                        check(matched)
                    ),
                },
                Row { rank: 5, text: format!("| Fig. 6 | model C (CCK, walls + spring) stabilises despite the walls | C {} | {} |", status("C"), check(v.c_ok)) },
                Row {
                    rank: 6,
                    text: format!(
                        "| Fig. 6 | the other controllers (informational; the authors' saved runs behave the same) | D {} (A {}; B {}) | informational |",
                        status("D"),
                        status("A"),
                        status("B")
                    ),
                },
            ],
            lines: vec![format!(
                "Fig. 6  matches the authors' {} saved runs (max |Δ| {:.1e}): {}; C stabilises: {}; D (DMDc) {} (informational)",
                v.compared,
                v.max_dev,
                check(matched),
                check(v.c_ok),
                if v.cd_ok { "stabilises too" } else { "keeps bouncing between the walls, as in the authors' saved run" }
            )],
            section: section(&runs, &v, matched),
            json: vec![
                (
                    "fig6",
                    json!(runs
                        .iter()
                        .map(|r| json!({
                            "model": MODELS[r.model].name,
                            "file": MODELS[r.model].file,
                            "seed": r.seed,
                            "finite": r.traj.finite(),
                            "final_sq_norm": jnum(r.final_sq_norm),
                            "stabilised": r.stabilised,
                            "max_abs_tip_x": jnum(r.max_abs_tip),
                            "wall_contact": r.wall_contact,
                            "max_abs_dev_vs_authors": r.vs_authors.map(jnum),
                        }))
                        .collect::<Vec<_>>()),
                ),
                ("fig6_authors_comparison", json!({ "runs_compared": v.compared, "max_abs_dev": v.max_dev, "tolerance": MATCH_TOL })),
            ],
            files,
        })
    }
}

/// The verdicts of the runs.
struct Verdict {
    /// C and D both settle on both seeds.
    cd_ok: bool,
    /// C settles on both seeds.
    c_ok: bool,
    /// The runs with a saved trajectory of the authors'.
    compared: usize,
    /// The largest |Δ| against those.
    max_dev: f64,
}

/// "seed 0: settles, seed 5: does not settle" for model `name`.
fn status(runs: &[Run], name: &str) -> String {
    runs.iter()
        .filter(|r| MODELS[r.model].name == name)
        .map(|r| format!("seed {}: {}", r.seed, if r.stabilised { "settles" } else { "does not settle" }))
        .collect::<Vec<_>>()
        .join(", ")
}

fn label(model: usize) -> String {
    format!("Model {}: {}", MODELS[model].name, MODELS[model].what)
}

/// fig6.csv and fig6.svg; returns the files written.
fn outputs(ctx: &Context, p: &Params, runs: &[Run]) -> Result<Vec<String>, String> {
    let n = runs.iter().map(|r| r.traj.z.len()).max().unwrap_or(0);
    let mut csv = String::from("t");
    for r in runs {
        for c in ["x", "theta", "xdot", "thetadot", "F", "u", "tipx"] {
            write!(csv, ",{c}_{}_seed{}", MODELS[r.model].name, r.seed).unwrap();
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
    let csv_file = ctx.write("fig6.csv", &csv)?;

    // Rows: x, θ, tip x; one column per seed.
    type Pick = fn(&Params, &[f64; 5]) -> f64;
    let rows: [(&str, &str, Pick); 3] = [
        ("cart position", "x (m)", |_, z| z[0]),
        ("pole angle", "θ (rad)", |_, z| z[1]),
        ("pole-tip position", "x − l·sin θ (m)", |p, z| tip_x(p, z)),
    ];
    let mut panels = Vec::new();
    for (ri, (what, ylab, pick)) in rows.iter().enumerate() {
        for &seed in &SEEDS {
            let mut panel = Panel::new(format!("{what}, seed {seed}"), "t (s)", *ylab);
            for r in runs.iter().filter(|r| r.seed == seed) {
                let mut pts: Vec<(f64, f64)> = r.traj.z.iter().enumerate().map(|(k, z)| (time(k, DT), pick(p, z))).collect();
                // Keep a runaway trajectory from flattening the others: clip the view.
                for q in pts.iter_mut() {
                    if q.1.abs() > 50.0 {
                        q.1 = f64::NAN;
                    }
                }
                panel.series.push(Series::line(label(r.model), color(r.model), pts));
            }
            panel.x_range = Some((0.0, time(n, DT)));
            if ri == 2 {
                panel.hlines = vec![(p.x_left, "left wall".into()), (p.x_right, "right wall".into())];
            }
            panel.legend = Legend::None;
            panels.push(panel);
        }
    }
    let legend = (0..MODELS.len()).map(|i| (label(i), color(i), Kind::Line(2))).collect();
    let fig = Figure {
        title: "Fig. 6 — cart-pole with walls (±0.2 m) and torsional spring, T = 2 s: Models A–D".into(),
        size: (1500, 1250),
        grid: (3, 2),
        panels,
        legend,
    };
    Ok(vec![csv_file, ctx.svg("fig6.svg", &fig)?])
}

fn section(runs: &[Run], v: &Verdict, matched: bool) -> String {
    let mut md = String::new();
    md.push_str("## Fig. 6 — walls + spring, Models A–D, seeds 0 and 5 (T = 2)\n\n![Fig. 6](fig6.svg)\n\n[fig6.svg](fig6.svg) · [fig6.csv](fig6.csv). Plant S3 (walls ±0.2 m, k_t = 2, b_t = 0.05), 12 s, ICs from the Fig.-6 script's generator (F₀ = r₅ − ½).\n\n");
    md.push_str("| model | seed | finite | final ‖q‖² | settled | max \\|tip x\\| (m) | wall contact | max \\|Δ\\| vs authors' CSV |\n|---|---:|---|---:|---|---:|---|---:|\n");
    let yes = |b: bool| if b { "yes" } else { "no" };
    for r in runs {
        let m = &MODELS[r.model];
        writeln!(
            md,
            "| {} — {} | {} | {} | {:.3e} | {} | {:.4} | {} | {} |",
            m.name,
            m.what,
            r.seed,
            yes(r.traj.finite()),
            r.final_sq_norm,
            yes(r.stabilised),
            r.max_abs_tip,
            yes(r.wall_contact),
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
        v.compared,
        v.max_dev,
        check(matched),
        check(v.c_ok),
        status(runs, "D"),
        check(v.cd_ok),
        status(runs, "A"),
        status(runs, "B"),
        if v.cd_ok {
            ""
        } else {
            " Model D keeps bouncing its pole tip between the walls (a sustained oscillation) instead of \
             settling; the authors' own saved D run (`dmdc_lqr_rng5.csv`) shows the same, since it agrees with this \
             simulation to the precision above."
        }
    )
    .unwrap();
    md
}
