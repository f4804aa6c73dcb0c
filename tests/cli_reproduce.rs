//! `cck reproduce`: runs the binary on the authors' models and checks the outputs and the
//! paper's headline claims (docs/method.md §11): Fig. 5 strictly increasing over T = 2…9,
//! Fig. 9 J(1) < J(2) < J(4), §IV.B within ±3 points of 27.4 / 69.5 / 100 / 16.5 %; once with
//! the models built into the binary, run from an empty folder, and once with `--models`.

use std::path::{Path, PathBuf};
use std::process::Command;

const FILES: [&str; 16] = [
    "fig4.svg",
    "fig4.csv",
    "fig5.svg",
    "fig5.csv",
    "fig6.svg",
    "fig6.csv",
    "fig7.svg",
    "fig7.csv",
    "fig8.svg",
    "fig8.csv",
    "fig9.svg",
    "fig9.csv",
    "table_ivb.csv",
    "table_ivb.md",
    "summary.md",
    "summary.json",
];

fn num(v: &serde_json::Value, what: &str) -> f64 {
    v.as_f64()
        .unwrap_or_else(|| panic!("{what} is not a number: {v}"))
}

/// A fresh, empty folder under the test's temporary directory.
fn empty_dir(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `cck reproduce --out out [extra…]` in `cwd`; returns stdout (asserting success).
fn reproduce(cwd: &Path, extra: &[&str]) -> String {
    let run = Command::new(env!("CARGO_BIN_EXE_cck"))
        .current_dir(cwd)
        .args(["reproduce", "--out", "out"])
        .args(extra)
        .output()
        .expect("run cck");
    let stdout = String::from_utf8_lossy(&run.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "cck reproduce failed\nstdout:\n{stdout}\nstderr:\n{stderr}");
    stdout
}

/// The built-in models, from a folder with nothing in it: what an installed `cck` does.
#[test]
fn reproduce_from_an_empty_folder_passes_every_check() {
    let cwd = empty_dir("reproduce_embedded");
    let stdout = reproduce(&cwd, &[]);
    // Every headline line, each with its verdict.
    for line in ["Fig. 5  J(T), T = 2..9 strictly increasing: PASS", "Fig. 9  J(1) < J(2) < J(4): PASS"] {
        assert!(stdout.contains(line), "missing '{line}' in:\n{stdout}");
    }
    assert!(stdout.contains("Fig. 6  matches the authors' 7 saved runs"), "{stdout}");
    assert!(stdout.contains("): PASS; C stabilises: PASS;"), "Fig. 6 line:\n{stdout}");
    assert!(stdout.lines().any(|l| l.trim_start().starts_with("§IV.B") && l.ends_with("PASS")), "§IV.B line:\n{stdout}");
    assert!(!stdout.contains("FAIL"), "a check failed:\n{stdout}");
    check_outputs(&cwd.join("out"));
}

/// `--models DIR` reads the same files from a folder: the same summary.
#[test]
fn reproduce_with_a_models_folder_gives_the_same_summary() {
    let cwd = empty_dir("reproduce_models_dir");
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/models");
    reproduce(&cwd, &["--models", models.to_str().unwrap()]);
    check_outputs(&cwd.join("out"));
    let embedded = empty_dir("reproduce_models_dir_embedded");
    reproduce(&embedded, &[]);
    let summary = |d: &Path| std::fs::read_to_string(d.join("out/summary.json")).unwrap();
    assert_eq!(summary(&cwd), summary(&embedded));
}

/// A folder without the models: a message naming the file and the remedy, exit 1, nothing written.
#[test]
fn reproduce_with_a_folder_lacking_the_models_says_which() {
    let cwd = empty_dir("reproduce_missing_models");
    std::fs::create_dir_all(cwd.join("empty")).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_cck"))
        .current_dir(&cwd)
        .args(["reproduce", "--out", "out", "--models", "empty"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("cartpole__tau_2_obs_3_eps_6.json") && stderr.contains("leave it out"), "{stderr}");
    assert!(!cwd.join("out").exists(), "output written despite the error");
}

fn check_outputs(out: &Path) {

    for f in FILES {
        let path = out.join(f);
        let meta = std::fs::metadata(&path).unwrap_or_else(|e| panic!("{f} missing: {e}"));
        assert!(meta.len() > 0, "{f} is empty");
        if f.ends_with(".svg") {
            let text = std::fs::read_to_string(&path).unwrap();
            assert!(text.contains("<svg"), "{f} is not an SVG");
            assert!(
                text.contains("<text"),
                "{f} has no text (font not registered?)"
            );
        }
    }

    // CSV shapes.
    let header = |f: &str| -> Vec<String> {
        let text = std::fs::read_to_string(out.join(f)).unwrap();
        text.lines()
            .next()
            .unwrap()
            .split(',')
            .map(str::to_owned)
            .collect()
    };
    let h4 = header("fig4.csv");
    assert_eq!(h4.len(), 1 + 2 * 8);
    assert_eq!(
        (h4[0].as_str(), h4[1].as_str(), h4[9].as_str()),
        ("t", "msq_T2", "u_T2")
    );
    assert_eq!(header("fig5.csv"), ["T", "lqr_cost_sum", "finite"]);
    assert_eq!(header("fig7.csv"), ["model", "T", "kind", "re", "im"]);
    assert_eq!(header("fig8.csv").len(), 1 + 2 * 3);
    let rows4 = std::fs::read_to_string(out.join("fig4.csv"))
        .unwrap()
        .lines()
        .count();
    assert_eq!(rows4, 1 + 1200);

    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
            .expect("summary.json is JSON");
    let checks = &summary["checks"];
    assert_eq!(
        checks["fig5_strictly_increasing"], true,
        "Fig. 5: {}",
        summary["fig5"]
    );
    assert_eq!(
        checks["fig9_increasing"], true,
        "Fig. 9: {}",
        summary["fig9"]
    );
    assert_eq!(
        checks["ivb_within_3_points"], true,
        "§IV.B: {}",
        summary["table_ivb"]
    );

    // The numbers themselves, not only the flags.
    let fig5: Vec<f64> = summary["fig5"]["lqr_cost_sum"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| num(v, "fig5 cost"))
        .collect();
    assert_eq!(fig5.len(), 8);
    assert!(
        fig5.windows(2).all(|w| w[0] < w[1]),
        "Fig. 5 costs {fig5:?}"
    );
    let fig9: Vec<f64> = summary["fig9"]["lqr_cost_sum"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| num(v, "fig9 cost"))
        .collect();
    assert_eq!(fig9.len(), 3);
    assert!(
        fig9[0] < fig9[1] && fig9[1] < fig9[2],
        "Fig. 9 costs {fig9:?}"
    );

    let ivb = &summary["table_ivb"];
    let within = |got: f64, paper: f64, what: &str| {
        assert!(
            (got - paper).abs() <= 3.0,
            "§IV.B {what}: {got} % vs paper {paper} %"
        );
    };
    within(
        num(&ivb["aware"]["frac_mse_below_1"], "aware < 1"),
        27.4,
        "aware MSE < 1",
    );
    within(
        num(&ivb["aware"]["frac_mse_below_10"], "aware < 10"),
        69.5,
        "aware MSE < 10",
    );
    within(
        num(&ivb["aware"]["frac_pos_mse_below_0.1"], "aware pos"),
        100.0,
        "aware position MSE < 0.1",
    );
    within(
        num(&ivb["unaware"]["frac_all_three"], "unaware all"),
        16.5,
        "unaware all three",
    );
    assert_eq!(ivb["aware"]["trials"], 1000);
}
