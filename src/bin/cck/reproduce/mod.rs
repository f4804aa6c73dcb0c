//! `cck reproduce --out DIR [--models DIR]`: regenerates the paper's Figs. 4–9 and the §IV.B
//! table from the authors' saved models (docs/method.md §10, §11, §13), as SVG + CSV, and writes
//! `summary.md` / `summary.json` with each claim of the paper next to what was computed.
//!
//! Each figure or table is an [`Experiment`] in its own file; [`EXPERIMENTS`] lists them in the
//! order they run and their sections appear. The driver here loads every model first (a missing
//! or foreign file fails before any work), runs the experiments, and assembles what they return
//! (an [`Outcome`]) into the summary. Adding an experiment is adding a file and a line to
//! [`EXPERIMENTS`]; `experiment.rs` has what an experiment may use.

mod curves;
mod experiment;
mod fig4_5;
mod fig6;
mod fig7_9;
mod ivb;

use crate::reference::Models;
use cck_lab::model::Model;
use experiment::{Context, Experiment, Outcome, Row};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Map, Value};
use std::path::Path;
use std::time::Instant;

/// The experiments, in the order they run and their sections appear in summary.md.
const EXPERIMENTS: [&dyn Experiment; 4] = [&fig4_5::Fig4And5, &fig6::Fig6, &fig7_9::Fig7To9, &ivb::TableIvB];

/// Loads every experiment's models, and checks that each has the T the paper gives it.
fn load(models: &Models) -> Result<Vec<(String, Model)>, String> {
    let mut loaded: Vec<(String, Model)> = Vec::new();
    let mut nominal = Vec::new();
    for (file, t) in EXPERIMENTS.iter().flat_map(|e| e.models()) {
        if !loaded.iter().any(|(n, _)| *n == file) {
            let text = models.read(&file)?;
            let m = Model::from_json(&text).map_err(|e| format!("model '{file}' ({}): {e}", models.describe()))?;
            loaded.push((file.clone(), m));
        }
        nominal.push((file, t));
    }
    for (file, t) in nominal {
        let m = loaded.iter().find(|(n, _)| *n == file).map(|(_, m)| m);
        if let Some(m) = m.filter(|m| (m.tau - t).abs() > 1e-9 * t) {
            return Err(format!("a model of the paper's T = {t} s has T = Δt/B₅ = {} s: not the authors' file?", m.tau));
        }
    }
    Ok(loaded)
}

/// What the run holds at most: the models, the largest experiment's kept trajectories and the
/// figures' text.
fn check_memory(models: &[(String, Model)]) -> Result<(), String> {
    let model_bytes: u64 = models
        .iter()
        .map(|(_, m)| cck_lab::model::bytes(m.lifted_dim() as u64, m.m() as u64, m.centers.first().map_or(5, Vec::len) as u64))
        .sum();
    let trajectories = EXPERIMENTS.iter().map(|e| e.memory()).max().unwrap_or(0);
    let figures = 32_000_000;
    let need = cck_lab::memory::Need {
        bytes: model_bytes + trajectories + figures,
        parts: vec![("models", model_bytes), ("trajectories", trajectories), ("figures", figures)],
        per_sample: 0,
    };
    cck_lab::memory::check("cck reproduce", &need, &cck_lab::memory::budget(), &["--max-memory where more memory is free".into()])
}

/// Runs every experiment with `models`, writes their files and the summary into `out`, and
/// prints a verdict line per experiment.
pub fn run(out: &Path, models: Models) -> Result<(), String> {
    let start = Instant::now();
    let total: u64 = EXPERIMENTS.iter().map(|e| e.trials()).sum();
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{msg:<28} [{bar:30}] {pos}/{len} trials ({eta})")
            .map_err(|e| e.to_string())?
            .progress_chars("=> "),
    );
    let loaded = load(&models)?;
    check_memory(&loaded)?;
    std::fs::create_dir_all(out).map_err(|e| format!("cannot create --out '{}': {e}", out.display()))?;
    let ctx = Context { models: loaded, out: out.to_path_buf(), pb };
    let mut outcomes = Vec::new();
    for e in EXPERIMENTS {
        ctx.pb.set_message(e.name().to_string());
        outcomes.push(e.run(&ctx)?);
    }
    ctx.pb.finish_and_clear();

    let checks = outcomes.iter().flat_map(|o| &o.checks);
    let all_pass = checks.clone().filter(|c| c.headline).all(|c| c.pass);
    let mut summary = Map::new();
    summary.insert("checks".into(), Value::Object(checks.map(|c| (c.key.to_string(), json!(c.pass))).collect()));
    summary.insert("all_pass".into(), json!(all_pass));
    for (key, v) in outcomes.iter().flat_map(|o| &o.json) {
        summary.insert(key.to_string(), v.clone());
    }
    let mut files: Vec<String> = outcomes.iter().flat_map(|o| o.files.iter().cloned()).collect();
    files.push(ctx.write("summary.json", &(serde_json::to_string_pretty(&Value::Object(summary)).unwrap() + "\n"))?);
    files.push(ctx.write("summary.md", &summary_md(&outcomes, all_pass))?);

    let secs = start.elapsed().as_secs_f64();
    println!("cck reproduce: {} files in {} ({secs:.1} s)", files.len(), out.display());
    for line in outcomes.iter().flat_map(|o| &o.lines) {
        println!("  {line}");
    }
    println!("  see {}", out.join("summary.md").display());
    Ok(())
}

/// summary.md: the claims table, the headline verdict, then each experiment's section.
fn summary_md(outcomes: &[Outcome], all_pass: bool) -> String {
    let mut md = String::new();
    md.push_str("# cck reproduce — paper claims vs. this implementation\n\n");
    md.push_str(
        "All runs use the authors' saved models and gains (`K_stored`), the true nonlinear plant with forward \
         Euler at Δt = 0.01 s, the plant's T equal to the model's T (T = Δt/B₅; the canonical `tau_2` file runs \
         with T = 2 as in the paper) and MATLAB-compatible initial conditions by seed (docs/method.md §10–§11).\n\n",
    );
    md.push_str("| item | paper | computed | check |\n|---|---|---|---|\n");
    let mut rows: Vec<&Row> = outcomes.iter().flat_map(|o| &o.rows).collect();
    rows.sort_by_key(|r| r.rank);
    for r in rows {
        md.push_str(&r.text);
        md.push('\n');
    }
    md.push_str(&format!(
        "\n**Headline checks (Figs. 5, 9, §IV.B; Fig. 6 reproduction and model C): {}**\n\n",
        if all_pass { "all PASS" } else { "some FAIL" }
    ));
    for o in outcomes {
        md.push_str(&o.section);
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use cck_lab::presets::PRESETS;
    use experiment::{preset_file, Check};

    #[test]
    fn every_model_an_experiment_runs_is_built_into_cck() {
        for e in EXPERIMENTS {
            for (file, _) in e.models() {
                assert!(Models::Embedded.read(&file).is_ok(), "{}: '{file}' is not embedded", e.name());
            }
        }
    }

    #[test]
    fn presets_are_found_by_key() {
        assert_eq!(preset_file("C"), PRESETS[2].file);
        assert_eq!(preset_file("unaware"), PRESETS[5].file);
    }

    #[test]
    fn the_summary_table_follows_the_ranks_and_the_sections_the_experiments() {
        let outcome = |rank: u8, section: &str, pass: bool| Outcome {
            checks: vec![Check { key: "k", pass, headline: true }],
            rows: vec![Row { rank, text: format!("row {rank}") }],
            section: section.into(),
            ..Outcome::default()
        };
        let md = summary_md(&[outcome(2, "first\n", true), outcome(1, "second\n", true)], false);
        let (row1, row2) = (md.find("row 1").unwrap(), md.find("row 2").unwrap());
        assert!(row1 < row2, "{md}");
        assert!(md.find("first").unwrap() < md.find("second").unwrap(), "{md}");
        assert!(md.contains("some FAIL") && md.ends_with("second\n"), "{md}");
    }
}
