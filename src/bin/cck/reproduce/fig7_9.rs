//! Figs. 7–9: the walls + spring models with M = 9, ε = 1.1 that stabilise, T = 1, 2, 4 s
//! (docs/method.md §11.3): their eigenvalues, open and closed loop (Fig. 7), mean ‖q‖² and |u|
//! over 100 trials (Fig. 8, where T = 4 settles fastest) and the total LQR cost, which the
//! paper finds increasing in T all the same (Fig. 9).

use super::curves::{batch_json, cost_json, cost_outputs, cost_sums, cost_table, curves, mean_curve_outputs, strictly_increasing, Curves};
use super::experiment::{check, costs, num, tname, Batch, Check, Context, Experiment, Outcome, Row, SAMPLE_BYTES, STEPS_12S, TRIALS};
use crate::plot::{color, Figure, Kind, Legend, Marker, Panel, Series};
use cck_lab::metrics::eigenvalues;
use cck_lab::model::Model;
use cck_lab::plant::{time, Scenario, DT};
use cck_lab::rng::IcGenerator;
use nalgebra::Complex;
use serde_json::json;
use std::fmt::Write as _;

/// The models, by T.
const MODELS: [(f64, &str); 3] = [
    (1.0, "cartpole_tors_walls__tau_1.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json"),
    (2.0, "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json"),
    (4.0, "cartpole_tors_walls__tau_4.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json"),
];

/// Fig. 8 "settling time": the first time after which the mean ‖q‖² stays below this.
const SETTLE_LEVEL: f64 = 1e-2;

pub struct Fig7To9;

impl Experiment for Fig7To9 {
    fn name(&self) -> &str {
        "Figs. 7-9 (walls + spring)"
    }

    fn models(&self) -> Vec<(String, f64)> {
        MODELS.iter().map(|&(t, f)| (f.to_string(), t)).collect()
    }

    fn trials(&self) -> u64 {
        MODELS.len() as u64 * TRIALS as u64
    }

    fn memory(&self) -> u64 {
        TRIALS as u64 * STEPS_12S as u64 * SAMPLE_BYTES
    }

    fn run(&self, ctx: &Context) -> Result<Outcome, String> {
        let models: Vec<(f64, &Model)> = MODELS.iter().map(|&(t, f)| ctx.model(f).map(|m| (t, m))).collect::<Result<_, _>>()?;

        // Fig. 7: eigenvalues.
        let eigs: Vec<Eigs> = models.iter().map(|&(t, m)| eigs(t, m)).collect();
        let mut files = fig7_outputs(ctx, &eigs)?;
        let prefilter_ok = eigs.iter().all(|e| (e.prefilter - (1.0 - DT / e.tau)).abs() < 1e-12);
        let cl_stable = eigs.iter().all(|e| e.rho_cl < 1.0);

        // Figs. 8 and 9: trial batches.
        let mut runs = Vec::new();
        for &(t, m) in &models {
            let batch = Batch { scenario: Scenario::WallsSpring, tau: m.tau, steps: STEPS_12S, ics: IcGenerator::WallsSpring, trials: TRIALS, keep: true };
            runs.push(curves(t, &ctx.batch(&batch, m)));
        }
        files.extend(mean_curve_outputs(
            ctx,
            "fig8",
            "Fig. 8 — cart-pole with walls (±0.2 m) and torsional spring, CCK LQR for T = 1, 2, 4 s",
            &runs,
        )?);
        files.extend(cost_outputs(ctx, "fig9", "Fig. 9 — total LQR cost vs pre-filter T (walls + spring)", &runs)?);
        let fig9_ok = strictly_increasing(&cost_sums(&runs));
        let settle: Vec<Option<f64>> = runs.iter().map(|c| settling_time(&c.msq, SETTLE_LEVEL)).collect();
        let fastest = settle
            .iter()
            .enumerate()
            .filter_map(|(i, s)| s.map(|s| (i, s)))
            .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal))
            .map(|(i, _)| runs[i].tau);
        let t4_fastest = fastest == Some(4.0);

        let settle_str = runs
            .iter()
            .zip(&settle)
            .map(|(c, t)| match t {
                Some(t) => format!("T = {}: {t:.2} s", tname(c.tau)),
                None => format!("T = {}: never", tname(c.tau)),
            })
            .collect::<Vec<_>>()
            .join(", ");
        let poles = eigs.iter().map(|e| format!("T = {}: {}", tname(e.tau), e.prefilter)).collect::<Vec<_>>().join(", ");
        let mut fig8_json = batch_json(&runs);
        fig8_json["settling_time_s"] = json!(settle);
        fig8_json["settle_level"] = json!(SETTLE_LEVEL);
        Ok(Outcome {
            checks: vec![
                Check { key: "fig9_increasing", pass: fig9_ok, headline: true },
                Check { key: "fig7_prefilter_pole_exact", pass: prefilter_ok, headline: false },
                Check { key: "fig7_closed_loop_stable", pass: cl_stable, headline: false },
                Check { key: "fig8_t4_settles_fastest", pass: t4_fastest, headline: false },
            ],
            rows: vec![
                Row { rank: 2, text: format!("| Fig. 9 | total LQR cost: J(1) < J(2) < J(4) | {} | {} |", costs(cost_sums(&runs)), check(fig9_ok)) },
                Row {
                    rank: 7,
                    text: format!("| Fig. 8 | the T = 4 controller settles fastest | mean ‖q‖² < {SETTLE_LEVEL} from {settle_str} | {} (informational) |", check(t4_fastest)),
                },
                Row {
                    rank: 8,
                    text: format!(
                        "| Fig. 7 | pre-filter pole A(5,5) = 1 − Δt/T; A − BK Schur stable | {poles}; ρ(A − BK) = {} | {} / {} (informational) |",
                        eigs.iter().map(|e| format!("{:.4}", e.rho_cl)).collect::<Vec<_>>().join(", "),
                        check(prefilter_ok),
                        check(cl_stable)
                    ),
                },
            ],
            lines: vec![format!("Fig. 9  J(1) < J(2) < J(4): {}  [{}]", check(fig9_ok), costs(cost_sums(&runs)))],
            section: section(&eigs, &runs, &settle, t4_fastest, fig9_ok),
            json: vec![
                (
                    "fig7",
                    json!(eigs
                        .iter()
                        .map(|e| json!({
                            "T": e.tau,
                            "prefilter_pole": e.prefilter,
                            "spectral_radius_A": e.rho_a,
                            "spectral_radius_A_minus_BK": e.rho_cl,
                        }))
                        .collect::<Vec<_>>()),
                ),
                ("fig8", fig8_json),
                ("fig9", cost_json(&runs, "increasing", fig9_ok)),
            ],
            files,
        })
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

/// Eigenvalue groups of one model.
struct Eigs {
    tau: f64,
    prefilter: f64,
    rbf: Vec<Complex<f64>>,
    rest: Vec<Complex<f64>>,
    closed: Vec<Complex<f64>>,
    rho_a: f64,
    rho_cl: f64,
}

fn eigs(tau: f64, m: &Model) -> Eigs {
    let a = m.a_matrix();
    let n = a.nrows();
    let prefilter = a[(4, 4)];
    let rbf_block = a.view((5, 5), (n - 5, n - 5)).into_owned();
    let rbf = eigenvalues(&rbf_block);
    let mut all = eigenvalues(&a);
    // "The rest": the eigenvalues of A with the pre-filter pole taken out once (the F row of a
    // CCK model is (0, …, 0, 1 − Δt/T, 0, …), so 1 − Δt/T is an exact eigenvalue of A).
    let pole = Complex::new(prefilter, 0.0);
    if let Some(i) = all
        .iter()
        .enumerate()
        .min_by(|x, y| (x.1 - pole).norm().partial_cmp(&(y.1 - pole).norm()).unwrap_or(std::cmp::Ordering::Equal))
        .map(|(i, _)| i)
    {
        all.remove(i);
    }
    let bk = m.b_matrix() * m.k_row();
    let closed = eigenvalues(&(&a - bk));
    let rho = |v: &[Complex<f64>]| v.iter().map(|c| c.norm()).fold(0.0, f64::max);
    let rho_a = rho(&all).max(prefilter.abs());
    let rho_cl = rho(&closed);
    Eigs { tau, prefilter, rbf, rest: all, closed, rho_a, rho_cl }
}

fn cpoints(v: &[Complex<f64>]) -> Vec<(f64, f64)> {
    v.iter().map(|c| (c.re, c.im)).collect()
}

fn section(eigs: &[Eigs], runs: &[Curves], settle: &[Option<f64>], t4_fastest: bool, fig9_ok: bool) -> String {
    let mut md = String::new();
    md.push_str("## Fig. 7 — eigenvalues (T = 1, 2, 4)\n\n![Fig. 7](fig7.svg)\n\n[fig7.svg](fig7.svg) · [fig7.csv](fig7.csv). Kinds: `prefilter` = A(5,5) (1-based), `rbf_block` = eigenvalues of A(6:end, 6:end), `rest` = eigenvalues of the full A with the pre-filter pole taken out once (it is an exact eigenvalue: the F row of A is (0, …, 1 − Δt/T, …, 0)), `closed_loop` = eigenvalues of A − BK.\n\n");
    md.push_str("| T (s) | pre-filter pole | 1 − Δt/T | ρ(A) | ρ(A − BK) |\n|---:|---:|---:|---:|---:|\n");
    for e in eigs {
        writeln!(md, "| {} | {} | {} | {:.6} | {:.6} |", tname(e.tau), e.prefilter, 1.0 - DT / e.tau, e.rho_a, e.rho_cl).unwrap();
    }
    md.push_str("\n## Fig. 8 — walls + spring, mean ‖q‖² and mean |u| (T = 1, 2, 4)\n\n![Fig. 8](fig8.svg)\n\n[fig8.svg](fig8.svg) · [fig8.csv](fig8.csv). Plant S3 with the model's T, 100 trials (seeds 0…99) of 12 s, ICs from the S3 batch generator (F₀ = r₅).\n\n");
    md.push_str("| T (s) | finite trials | mean ‖q‖² stays below 1e-2 from |\n|---:|---:|---:|\n");
    for (c, t) in runs.iter().zip(settle) {
        writeln!(md, "| {} | {}/{} | {} |", tname(c.tau), c.finite, c.summary.trials, t.map_or("never".to_string(), |t| format!("{t:.2} s"))).unwrap();
    }
    writeln!(md, "\nPaper: the T = 4 controller settles fastest. Computed: **{}** (informational).\n", check(t4_fastest)).unwrap();
    md.push_str("## Fig. 9 — total LQR cost vs T (walls + spring)\n\n![Fig. 9](fig9.svg)\n\n[fig9.svg](fig9.svg) · [fig9.csv](fig9.csv).\n\n| T (s) | J | finite |\n|---:|---:|---:|\n");
    cost_table(&mut md, runs);
    writeln!(md, "\nPaper: 1 < 2 < 4 although T = 4 settles fastest. Computed: **{}**.\n", check(fig9_ok)).unwrap();
    md
}

/// fig7.csv and fig7.svg; returns the files written.
fn fig7_outputs(ctx: &Context, eigs: &[Eigs]) -> Result<Vec<String>, String> {
    let mut csv = String::from("model,T,kind,re,im\n");
    for (e, (_, file)) in eigs.iter().zip(MODELS.iter()) {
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
    let csv_file = ctx.write("fig7.csv", &csv)?;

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
    Ok(vec![csv_file, ctx.svg("fig7.svg", &fig)?])
}
