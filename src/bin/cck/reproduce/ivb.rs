//! §IV.B: compliant walls at ±0.2 m (k_w = 10 N/m), T = 2 s; 1000 trials of 6 s under the
//! wall-aware controller (M = 25, ε = 2.1) and the wall-unaware canonical one (M = 3, ε = 6),
//! scored over the final second (docs/method.md §11.2).

use super::experiment::{check, num, percent, preset_file, Batch, Check, Context, Experiment, Outcome, Row};
use cck_lab::evaluate::summarize;
use cck_lab::metrics::BatchSummary;
use cck_lab::plant::Scenario;
use cck_lab::rng::IcGenerator;
use serde_json::json;
use std::fmt::Write as _;

const AWARE: &str = preset_file("aware");
const UNAWARE: &str = preset_file("unaware");
/// The paper's percentages: aware < 1, < 10, position < 0.1; unaware all three.
const PAPER: [f64; 4] = [27.4, 69.5, 100.0, 16.5];
/// Tolerance in percentage points (the wall-aware loop is chaotic, docs/method.md §11.2).
const TOL: f64 = 3.0;
const TRIALS: u32 = 1000;
const STEPS_6S: usize = 600;

/// The four percentages the paper gives, in the order of [`PAPER`].
fn got(aware: &BatchSummary, unaware: &BatchSummary) -> [f64; 4] {
    [
        percent(aware.frac_mse_below_1),
        percent(aware.frac_mse_below_10),
        percent(aware.frac_pos_mse_below_0_1),
        percent(unaware.frac_all_three),
    ]
}

pub struct TableIvB;

impl Experiment for TableIvB {
    fn name(&self) -> &str {
        "§IV.B (walls)"
    }

    fn models(&self) -> Vec<(String, f64)> {
        vec![(AWARE.to_string(), 2.0), (UNAWARE.to_string(), 2.0)]
    }

    fn trials(&self) -> u64 {
        2 * TRIALS as u64
    }

    fn memory(&self) -> u64 {
        0
    }

    fn run(&self, ctx: &Context) -> Result<Outcome, String> {
        let batch = Batch { scenario: Scenario::Walls, tau: 2.0, steps: STEPS_6S, ics: IcGenerator::Walls, trials: TRIALS, keep: false };
        let aware = summarize(&ctx.batch(&batch, ctx.model(AWARE)?));
        let unaware = summarize(&ctx.batch(&batch, ctx.model(UNAWARE)?));
        let got = got(&aware, &unaware);
        let each: Vec<bool> = got.iter().zip(PAPER).map(|(g, p)| (g - p).abs() <= TOL).collect();
        let ok = each.iter().all(|&b| b);
        let files = outputs(ctx, &aware, &unaware, &each)?;
        let mut section = String::from("## §IV.B — walls\n\nSee [table_ivb.md](table_ivb.md) · [table_ivb.csv](table_ivb.csv).\n\n");
        comparison(&mut section, &got, &each);
        writeln!(section, "\nFinite trials: aware {}/{}, unaware {}/{}.", aware.finite, aware.trials, unaware.finite, unaware.trials).unwrap();
        let entry = |s: &BatchSummary, file: &str| {
            json!({
                "model": file,
                "trials": s.trials,
                "finite": s.finite,
                "frac_mse_below_1": percent(s.frac_mse_below_1),
                "frac_mse_below_10": percent(s.frac_mse_below_10),
                "frac_pos_mse_below_0.1": percent(s.frac_pos_mse_below_0_1),
                "frac_all_three": percent(s.frac_all_three),
            })
        };
        Ok(Outcome {
            checks: vec![Check { key: "ivb_within_3_points", pass: ok, headline: true }],
            rows: vec![Row {
                rank: 3,
                text: format!(
                    "| §IV.B | aware 27.4 % / 69.5 % / 100 %; unaware all-three 16.5 % | aware {:.1} % / {:.1} % / {:.1} %; unaware {:.1} % | {} (±3 points) |",
                    got[0],
                    got[1],
                    got[2],
                    got[3],
                    check(ok)
                ),
            }],
            lines: vec![format!(
                "§IV.B   aware {:.1} / {:.1} / {:.1} %, unaware all-three {:.1} % (paper 27.4 / 69.5 / 100 / 16.5, ±3): {}",
                got[0],
                got[1],
                got[2],
                got[3],
                check(ok)
            )],
            section,
            json: vec![(
                "table_ivb",
                json!({
                    "aware": entry(&aware, AWARE),
                    "unaware": entry(&unaware, UNAWARE),
                    "paper": {
                        "aware_frac_mse_below_1": PAPER[0],
                        "aware_frac_mse_below_10": PAPER[1],
                        "aware_frac_pos_mse_below_0.1": PAPER[2],
                        "unaware_frac_all_three": PAPER[3],
                    },
                    "tolerance_points": TOL,
                    "within_tolerance": each,
                }),
            )],
            files,
        })
    }
}

/// table_ivb.csv and table_ivb.md; returns the files written.
fn outputs(ctx: &Context, aware: &BatchSummary, unaware: &BatchSummary, ok: &[bool]) -> Result<Vec<String>, String> {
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
        row("wall-aware", AWARE, aware),
        row("wall-unaware", UNAWARE, unaware)
    );
    let csv_file = ctx.write("table_ivb.csv", &csv)?;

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
    md.push_str("| controller | trials | finite | MSE < 1 | MSE < 10 | pos. MSE < 0.1 | all three |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|\n");
    for (name, s) in [("wall-aware (M = 25, ε = 2.1)", aware), ("wall-unaware (canonical M = 3, ε = 6)", unaware)] {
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
    comparison(&mut md, &got(aware, unaware), ok);
    md.push_str(
        "\nThe wall-aware closed loop is chaotic (docs/method.md §11.2): 1e-15 perturbations of the ICs move its \
         percentages by a few points, so 27.4 % and 69.5 % count as reproduced within ±3 points; the 100 % \
         and the unaware 16.5 % are robust.\n",
    );
    Ok(vec![csv_file, ctx.write("table_ivb.md", &md)?])
}

/// The comparison table: each number beside the paper's, with its ±3-point check.
fn comparison(md: &mut String, got: &[f64; 4], ok: &[bool]) {
    md.push_str("| quantity | paper | computed | within ±3 points |\n|---|---:|---:|---|\n");
    let names = ["aware, MSE < 1", "aware, MSE < 10", "aware, position MSE < 0.1", "unaware, all three"];
    for i in 0..4 {
        writeln!(md, "| {} | {:.1} % | {:.1} % | {} |", names[i], PAPER[i], got[i], check(ok[i])).unwrap();
    }
}
