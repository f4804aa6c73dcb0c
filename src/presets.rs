//! The paper's controllers as the authors saved them (`reference/models/`, docs/method.md §11):
//! one list, read by the `cck` command, the build of the page (`cargo xtask build-web` copies
//! every file named here) and the page itself (the wasm core exports it).

/// A controller of the paper, offered by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Preset {
    /// Short name, as in the URL (`?preset=C`) and the `<cck-lab preset>` attribute.
    pub key: &'static str,
    /// What it is, for a menu.
    pub label: &'static str,
    /// The plant it was trained for (a `Scenario` name).
    pub scenario: &'static str,
    /// File name under `reference/models/`.
    pub file: &'static str,
}

/// Fig. 6 Models A–D (§11.3) and the two §IV.B controllers (§11.2).
pub const PRESETS: [Preset; 6] = [
    Preset {
        key: "A",
        label: "Fig. 6 Model A — canonical model (no walls, no spring)",
        scenario: "walls-spring",
        file: "cartpole_tors_walls__tau_2_obs_3_eps_6_NOWALLS_NOSPRING.json",
    },
    Preset {
        key: "B",
        label: "Fig. 6 Model B — spring, no walls",
        scenario: "walls-spring",
        file: "cartpole_tors_walls__tau_2_obs_9_eps_1.1_0_wall_0_2_0.05.json",
    },
    Preset {
        key: "C",
        label: "Fig. 6 Model C — spring + walls (CCK)",
        scenario: "walls-spring",
        file: "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    },
    Preset {
        key: "D",
        label: "Fig. 6 Model D — spring + walls (DMDc B)",
        scenario: "walls-spring",
        file: "cartpole_tors_walls__DMDc_tau_2_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    },
    Preset {
        key: "aware",
        label: "§IV.B wall-aware controller (M=25, ε=2.1)",
        scenario: "walls",
        file: "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json",
    },
    Preset {
        key: "unaware",
        label: "§IV.B wall-unaware controller (M=3, ε=6)",
        scenario: "walls",
        file: "cartpole_walls__tau_2_obs_3_eps_6.json",
    },
];

/// The preset called `key`, if there is one.
pub fn preset(key: &str) -> Option<&'static Preset> {
    PRESETS.iter().find(|p| p.key == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_preset_names_a_reference_model_of_its_scenario() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("reference/models");
        for p in &PRESETS {
            let text = std::fs::read_to_string(dir.join(p.file)).unwrap_or_else(|e| panic!("{}: {e}", p.file));
            assert!(text.contains("\"A\""), "{} is not a model file", p.file);
            assert!(p.scenario.parse::<crate::plant::Scenario>().is_ok(), "{}: unknown scenario {}", p.key, p.scenario);
        }
        assert_eq!(preset("C").map(|p| p.key), Some("C"));
        assert!(preset("E").is_none());
    }
}
