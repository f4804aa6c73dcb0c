//! Figs. 4–5: the canonical cart-pole (no walls, no spring) under the CCK LQR for T = 2…9 s:
//! mean ‖q‖² and |u| over 100 trials (Fig. 4) and the total LQR cost against T, which the
//! paper finds increasing (Fig. 5; docs/method.md §11.1).

use super::curves::{batch_json, cost_json, cost_outputs, cost_sums, cost_table, curves, mean_curve_outputs, strictly_increasing, Curves};
use super::experiment::{check, costs, percent, tname, Batch, Check, Context, Experiment, Outcome, Row, SAMPLE_BYTES, STEPS_12S, TRIALS};
use cck_lab::plant::Scenario;
use cck_lab::rng::IcGenerator;
use std::fmt::Write as _;

/// The pre-filter time constants of the canonical models.
const TAUS: [u32; 8] = [2, 3, 4, 5, 6, 7, 8, 9];

fn model_file(t: u32) -> String {
    format!("cartpole__tau_{t}_obs_3_eps_6.json")
}

pub struct Fig4And5;

impl Experiment for Fig4And5 {
    fn name(&self) -> &str {
        "Figs. 4-5 (canonical)"
    }

    fn models(&self) -> Vec<(String, f64)> {
        TAUS.iter().map(|&t| (model_file(t), t as f64)).collect()
    }

    fn trials(&self) -> u64 {
        TAUS.len() as u64 * TRIALS as u64
    }

    fn memory(&self) -> u64 {
        TRIALS as u64 * STEPS_12S as u64 * SAMPLE_BYTES
    }

    fn run(&self, ctx: &Context) -> Result<Outcome, String> {
        let mut runs = Vec::new();
        for &t in &TAUS {
            let m = ctx.model(&model_file(t))?;
            // The plant runs with the model's T = Δt/B₅; labels use the T of the file name.
            let batch = Batch { scenario: Scenario::Canonical, tau: m.tau, steps: STEPS_12S, ics: IcGenerator::Canonical, trials: TRIALS, keep: true };
            runs.push(curves(t as f64, &ctx.batch(&batch, m)));
        }
        let mut files = mean_curve_outputs(ctx, "fig4", "Fig. 4 — canonical cart-pole (no walls, no spring), CCK LQR for T = 2…9 s", &runs)?;
        files.extend(cost_outputs(ctx, "fig5", "Fig. 5 — total LQR cost vs pre-filter T (canonical)", &runs)?);
        let ok = strictly_increasing(&cost_sums(&runs));
        Ok(Outcome {
            checks: vec![Check { key: "fig5_strictly_increasing", pass: ok, headline: true }],
            rows: vec![Row {
                rank: 1,
                text: format!("| Fig. 5 | total LQR cost increases with T (T = 2…9) | {} | {} |", costs(cost_sums(&runs)), check(ok)),
            }],
            lines: vec![format!("Fig. 5  J(T), T = 2..9 strictly increasing: {}  [{}]", check(ok), costs(cost_sums(&runs)))],
            section: section(&runs, ok),
            json: vec![("fig4", batch_json(&runs)), ("fig5", cost_json(&runs, "strictly_increasing", ok))],
            files,
        })
    }
}

fn section(runs: &[Curves], ok: bool) -> String {
    let mut md = String::new();
    md.push_str("## Fig. 4 — canonical, mean ‖q‖² and mean |u| (T = 2…9)\n\n");
    md.push_str("![Fig. 4](fig4.svg)\n\n[fig4.svg](fig4.svg) · [fig4.csv](fig4.csv). Plant S1 (no walls, no spring) with the model's T, 100 trials (seeds 0…99) of 12 s, ICs from the S1 generator. Curves average the finite trials.\n\n");
    md.push_str("| T (s) | finite trials | settled (final ‖q‖² < 1e-3) |\n|---:|---:|---:|\n");
    for c in runs {
        writeln!(md, "| {} | {}/{} | {:.0} % |", tname(c.tau), c.finite, c.summary.trials, percent(c.summary.frac_settled)).unwrap();
    }
    md.push_str("\n## Fig. 5 — total LQR cost vs T (canonical)\n\n![Fig. 5](fig5.svg)\n\n[fig5.svg](fig5.svg) · [fig5.csv](fig5.csv). J = Σ over the trials of Σₖ (100‖qₖ‖² + uₖ²), the last u = 0 (docs/method.md §11.1).\n\n");
    md.push_str("| T (s) | J | finite |\n|---:|---:|---:|\n");
    cost_table(&mut md, runs);
    let all_finite = runs.iter().all(|c| c.summary.finite == c.summary.trials);
    writeln!(
        md,
        "\nPaper: J increases with T. Computed: strictly increasing over T = 2…9: **{}**{}.\n",
        check(ok),
        if all_finite { " (all trials finite)" } else { " (note: some trials diverged and are left out of J)" }
    )
    .unwrap();
    md
}
