//! What Figs. 4–5 and 8–9 share: a trial batch per T reduced to its mean curves, drawn as
//! mean ‖q‖² and mean |u| against time (Figs. 4, 8) and as total LQR cost against T (Figs. 5, 9).

use super::experiment::{jnum, num, tname, Context};
use crate::plot::{color, Figure, Kind, Legend, Marker, Panel, Series};
use cck_lab::evaluate::{mean_curves, summarize, Trial};
use cck_lab::metrics::BatchSummary;
use cck_lab::plant::{time, DT};
use serde_json::{json, Value};
use std::fmt::Write as _;

/// Mean curves of one batch.
pub struct Curves {
    pub tau: f64,
    pub msq: Vec<f64>,
    pub u: Vec<f64>,
    pub finite: usize,
    pub summary: BatchSummary,
}

pub fn curves(tau: f64, trials: &[Trial]) -> Curves {
    let (msq, u, finite) = mean_curves(trials);
    Curves {
        tau,
        msq,
        u,
        finite,
        summary: summarize(trials),
    }
}

/// The total LQR costs, by T.
pub fn cost_sums(runs: &[Curves]) -> Vec<f64> {
    runs.iter().map(|c| c.summary.lqr_cost_sum).collect()
}

pub fn strictly_increasing(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite()) && v.windows(2).all(|w| w[0] < w[1])
}

/// Figs. 4 and 8: CSV and two-panel SVG of mean ‖q‖² and mean |u| against time; returns the
/// files written.
pub fn mean_curve_outputs(ctx: &Context, stem: &str, title: &str, runs: &[Curves]) -> Result<Vec<String>, String> {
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
    let csv_file = ctx.write(&format!("{stem}.csv"), &csv)?;

    let label = |c: &Curves| {
        if c.finite == c.summary.trials {
            format!("T = {} s", tname(c.tau))
        } else {
            format!("T = {} s ({}/{} finite)", tname(c.tau), c.finite, c.summary.trials)
        }
    };
    let series = |pick: &dyn Fn(&Curves) -> &Vec<f64>| -> Vec<Series> {
        runs.iter()
            .enumerate()
            .map(|(i, c)| {
                let pts = pick(c).iter().enumerate().map(|(k, &v)| (time(k, DT), v)).collect();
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
    let mut bottom = Panel::new(format!("Mean control effort over {trials} trials (log scale)"), "t (s)", "mean |u| (N)");
    bottom.series = series(&|c| &c.u);
    bottom.log_y = true;
    bottom.x_range = top.x_range;
    bottom.legend = Legend::None;
    let legend = runs.iter().enumerate().map(|(i, c)| (label(c), color(i), Kind::Line(2))).collect();
    let fig = Figure {
        title: title.into(),
        size: (1100, 920),
        grid: (2, 1),
        panels: vec![top, bottom],
        legend,
    };
    Ok(vec![csv_file, ctx.svg(&format!("{stem}.svg"), &fig)?])
}

/// Figs. 5 and 9: total LQR cost against T; returns the files written.
pub fn cost_outputs(ctx: &Context, stem: &str, title: &str, runs: &[Curves]) -> Result<Vec<String>, String> {
    let mut csv = String::from("T,lqr_cost_sum,finite\n");
    for c in runs {
        writeln!(csv, "{},{},{}", tname(c.tau), num(c.summary.lqr_cost_sum), c.summary.finite).unwrap();
    }
    let csv_file = ctx.write(&format!("{stem}.csv"), &csv)?;
    let pts: Vec<(f64, f64)> = runs.iter().map(|c| (c.tau, c.summary.lqr_cost_sum)).collect();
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
    Ok(vec![csv_file, ctx.svg(&format!("{stem}.svg"), &fig)?])
}

/// The table of total LQR cost by T in the Figs. 5 and 9 sections.
pub fn cost_table(md: &mut String, runs: &[Curves]) {
    for c in runs {
        writeln!(md, "| {} | {:.6e} | {} |", tname(c.tau), c.summary.lqr_cost_sum, c.summary.finite).unwrap();
    }
}

/// summary.json's entry for a batch per T (Figs. 4, 8).
pub fn batch_json(runs: &[Curves]) -> Value {
    json!({
        "T": runs.iter().map(|c| c.tau).collect::<Vec<_>>(),
        "lqr_cost_sum": runs.iter().map(|c| jnum(c.summary.lqr_cost_sum)).collect::<Vec<_>>(),
        "finite": runs.iter().map(|c| c.summary.finite).collect::<Vec<_>>(),
        "trials": runs.first().map_or(0, |c| c.summary.trials),
        "frac_settled": runs.iter().map(|c| c.summary.frac_settled).collect::<Vec<_>>(),
    })
}

/// summary.json's entry for the cost against T (Figs. 5, 9), with its verdict under `verdict`.
pub fn cost_json(runs: &[Curves], verdict: &str, pass: bool) -> Value {
    let mut v = json!({
        "T": runs.iter().map(|c| c.tau).collect::<Vec<_>>(),
        "lqr_cost_sum": cost_sums(runs).into_iter().map(jnum).collect::<Vec<_>>(),
        "finite": runs.iter().map(|c| c.summary.finite).collect::<Vec<_>>(),
    });
    v[verdict] = json!(pass);
    v
}
