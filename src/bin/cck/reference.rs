//! The authors' reference files that `cck reproduce` needs, compiled into the binary, so that an
//! installed `cck` reproduces the paper from any folder. `reference/README.md` says where they
//! come from. `--models DIR` reads the models from a folder instead.

use std::path::PathBuf;

/// Files of `reference/models/`, by name.
macro_rules! embed {
    ($dir:literal: $($name:literal),+ $(,)?) => {
        &[$(($name, include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/reference/", $dir, "/", $name)))),+]
    };
}

/// The models the experiments run (Figs. 4–9, §IV.B), as the authors saved them.
const MODELS: &[(&str, &str)] = embed!["models":
    "cartpole__tau_2_obs_3_eps_6.json",
    "cartpole__tau_3_obs_3_eps_6.json",
    "cartpole__tau_4_obs_3_eps_6.json",
    "cartpole__tau_5_obs_3_eps_6.json",
    "cartpole__tau_6_obs_3_eps_6.json",
    "cartpole__tau_7_obs_3_eps_6.json",
    "cartpole__tau_8_obs_3_eps_6.json",
    "cartpole__tau_9_obs_3_eps_6.json",
    "cartpole_tors_walls__tau_1.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_tors_walls__tau_4.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_tors_walls__tau_2_obs_3_eps_6_NOWALLS_NOSPRING.json",
    "cartpole_tors_walls__tau_2_obs_9_eps_1.1_0_wall_0_2_0.05.json",
    "cartpole_tors_walls__DMDc_tau_2_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json",
    "cartpole_walls__tau_2_obs_3_eps_6.json",
];

/// The authors' own saved Fig.-6 trajectories (5 rows × 1200 samples each).
const FIG6_RUNS: &[(&str, &str)] = embed!["data/authors_fig6":
    "klqr_nowalls_nospring_rng0.csv",
    "klqr_nowalls_nospring_rng5.csv",
    "klqr_nowalls_rng0.csv",
    "klqr_nowalls_rng5.csv",
    "klqr_rng0.csv",
    "cck_lqr_rng5.csv",
    "dmdc_lqr_rng5.csv",
];

/// Where the models come from.
pub enum Models {
    /// The copies compiled into the binary (the default).
    Embedded,
    /// A folder given with `--models`.
    Dir(PathBuf),
}

impl Models {
    /// The text of model file `name`, with a message naming the file when it cannot be read.
    pub fn read(&self, name: &str) -> Result<String, String> {
        match self {
            Models::Embedded => MODELS
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, text)| text.to_string())
                .ok_or_else(|| format!("model '{name}' is not among the models built into cck")),
            Models::Dir(dir) => {
                let path = dir.join(name);
                let len = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
                if len > crate::cmd::io::MODEL_LIMIT {
                    return Err(format!("model '{}' is {:.1} MB; at most {} MB is allowed", path.display(), len as f64 / 1e6, crate::cmd::io::MODEL_LIMIT / 1_000_000));
                }
                std::fs::read_to_string(&path).map_err(|e| {
                    format!(
                        "cannot read model '{}': {e} (--models names the folder of the authors' models; \
                         leave it out to use the copies built into cck)",
                        path.display()
                    )
                })
            }
        }
    }

    /// Where a model came from, for messages and the summary.
    pub fn describe(&self) -> String {
        match self {
            Models::Embedded => "the authors' models built into cck".into(),
            Models::Dir(d) => format!("the models in '{}'", d.display()),
        }
    }
}

/// One of the authors' saved Fig.-6 trajectories, by file name.
pub fn fig6_run(name: &str) -> Option<&'static str> {
    FIG6_RUNS.iter().find(|(n, _)| *n == name).map(|(_, text)| *text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_is_built_into_cck() {
        for p in &cck_lab::presets::PRESETS {
            assert!(MODELS.iter().any(|(n, _)| *n == p.file), "preset {}: '{}' is not embedded", p.key, p.file);
            assert!(Models::Embedded.read(p.file).is_ok_and(|t| t.contains("\"A\"")), "preset {}: '{}' is not a model", p.key, p.file);
        }
    }

    #[test]
    fn the_authors_fig6_runs_are_built_in() {
        assert_eq!(FIG6_RUNS.len(), 7);
        assert!(fig6_run("klqr_rng0.csv").is_some_and(|t| t.lines().count() == 5));
        assert!(fig6_run("nothing.csv").is_none());
    }
}
