//! What an experiment of `cck reproduce` is and what it may use: the [`Experiment`] trait, the
//! [`Outcome`] it returns, the [`Context`] it runs in (models, output folder, progress bar) and
//! the number formats the figures and the summary share.

use cck_lab::closed_loop::SimConfig;
use cck_lab::evaluate::{run_batch_with_progress, Trial};
use cck_lab::model::Model;
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::presets::PRESETS;
use cck_lab::rng::IcGenerator;
use indicatif::ProgressBar;
use serde_json::{json, Value};
use std::path::PathBuf;

/// The trials of a mean-curve batch (Figs. 4, 8; docs/method.md §10–§11).
pub const TRIALS: u32 = 100;
/// 12 s of samples: the horizon of Figs. 4, 6 and 8.
pub const STEPS_12S: usize = 1200;

/// Bytes of one kept trajectory sample: the state and the command.
pub const SAMPLE_BYTES: u64 = 5 * 8 + 8;

/// One figure or table of the paper, reproduced.
pub trait Experiment {
    /// What it reproduces, shown beside the progress bar.
    fn name(&self) -> &str;
    /// The model files it runs, each with the T the paper gives it.
    fn models(&self) -> Vec<(String, f64)>;
    /// The closed-loop trials it runs (for the progress bar).
    fn trials(&self) -> u64;
    /// The most memory it holds at once beyond the models: its kept trajectories.
    fn memory(&self) -> u64;
    /// Runs it, writing its files under `ctx`'s folder.
    fn run(&self, ctx: &Context) -> Result<Outcome, String>;
}

/// What an experiment found and wrote.
#[derive(Default)]
pub struct Outcome {
    /// Its checks against the paper, under `checks` in summary.json.
    pub checks: Vec<Check>,
    /// Its rows of the summary table at the top of summary.md.
    pub rows: Vec<Row>,
    /// Its lines of the command's output, a verdict each.
    pub lines: Vec<String>,
    /// Its section of summary.md.
    pub section: String,
    /// Its entries of summary.json.
    pub json: Vec<(&'static str, Value)>,
    /// The files it wrote, relative to the output folder.
    pub files: Vec<String>,
}

/// One check of a claim of the paper.
pub struct Check {
    /// Its key in summary.json.
    pub key: &'static str,
    pub pass: bool,
    /// Whether it counts for the headline verdict (`all_pass`): the paper's quantitative
    /// claims and Fig. 6 as the authors saved it; the others are informational.
    pub headline: bool,
}

/// One row of the summary table: item | paper | computed | check.
pub struct Row {
    /// Its place in the table, lowest first: the paper's numbers (Figs. 5, 9, §IV.B), then
    /// Fig. 6, then the informational rows.
    pub rank: u8,
    pub text: String,
}

/// One closed-loop trial batch of an experiment, on the paper's plant with forward Euler.
pub struct Batch {
    pub scenario: Scenario,
    /// The plant's pre-filter time constant.
    pub tau: f64,
    pub steps: usize,
    pub ics: IcGenerator,
    pub trials: u32,
    /// Keep each trial's trajectory (for mean curves and plots).
    pub keep: bool,
}

/// What the experiments share: the loaded models, the output folder, the progress bar.
pub struct Context {
    /// Every experiment's models, by file name.
    pub models: Vec<(String, Model)>,
    /// The output folder.
    pub out: PathBuf,
    /// Counts the trials run.
    pub pb: ProgressBar,
}

impl Context {
    /// A model named by an experiment's [`Experiment::models`], loaded before any ran.
    pub fn model(&self, file: &str) -> Result<&Model, String> {
        self.models
            .iter()
            .find(|(n, _)| n == file)
            .map(|(_, m)| m)
            .ok_or_else(|| format!("model '{file}' was not loaded: its experiment does not list it"))
    }

    /// Runs `b` with `model` for seeds 0, 1, …, counting each trial on the progress bar.
    pub fn batch(&self, b: &Batch, model: &Model) -> Vec<Trial> {
        let cfg = SimConfig {
            params: Params::scenario(b.scenario, b.tau),
            integrator: Integrator::Euler,
            dt: DT,
            steps: b.steps,
        };
        let seeds: Vec<u32> = (0..b.trials).collect();
        run_batch_with_progress(&cfg, model, b.ics, &seeds, b.keep, &|| self.pb.inc(1))
    }

    /// Writes `text` to file `name` of the output folder; returns the name.
    pub fn write(&self, name: &str, text: &str) -> Result<String, String> {
        let path = self.out.join(name);
        std::fs::write(&path, text).map_err(|e| format!("cannot write '{}': {e}", path.display()))?;
        Ok(name.to_string())
    }

    /// Writes `fig` as SVG to file `name` of the output folder; returns the name.
    pub fn svg(&self, name: &str, fig: &crate::plot::Figure) -> Result<String, String> {
        let path = self.out.join(name);
        fig.write_svg(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(name.to_string())
    }
}

/// The file of preset `key` (`cck_lab::presets`), found at compile time: an unknown key does
/// not build.
pub const fn preset_file(key: &str) -> &'static str {
    let key = key.as_bytes();
    let mut i = 0;
    while i < PRESETS.len() {
        let k = PRESETS[i].key.as_bytes();
        if k.len() == key.len() {
            let mut j = 0;
            while j < k.len() && k[j] == key[j] {
                j += 1;
            }
            if j == k.len() {
                return PRESETS[i].file;
            }
        }
        i += 1;
    }
    panic!("no preset of that key in cck_lab::presets::PRESETS")
}

pub fn check(b: bool) -> &'static str {
    if b {
        "PASS"
    } else {
        "FAIL"
    }
}

/// Shortest round-trip decimal, or an empty CSV field for a non-finite value.
pub fn num(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// A fraction as a percentage, without binary noise (0.286 → 28.6, not 28.599999999999998).
pub fn percent(frac: f64) -> f64 {
    (frac * 100.0 * 1e9).round() / 1e9
}

/// T as it appears in labels and column names: 2, 2.5.
pub fn tname(t: f64) -> String {
    format!("{t}")
}

/// A JSON number, or null when not finite.
pub fn jnum(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// Costs as the summary prints them: 1.2345e3 < 2.3456e3 < …
pub fn costs(v: impl IntoIterator<Item = f64>) -> String {
    v.into_iter().map(|c| format!("{c:.4e}")).collect::<Vec<_>>().join(" < ")
}

