//! `cck reproduce`: runs the binary on the authors' models and checks the outputs and the
//! paper's headline claims (SPEC §11): Fig. 5 strictly increasing over T = 2…9, Fig. 9
//! J(1) < J(2) < J(4), §IV.B within ±3 points of 27.4 / 69.5 / 100 / 16.5 %.

use std::path::PathBuf;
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

#[test]
fn reproduce_writes_every_figure_and_meets_the_paper_claims() {
    let out = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_reproduce_out");
    let _ = std::fs::remove_dir_all(&out);
    let models = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/reference/models");
    let run = Command::new(env!("CARGO_BIN_EXE_cck"))
        .arg("reproduce")
        .arg("--out")
        .arg(&out)
        .arg("--models")
        .arg(&models)
        .output()
        .expect("run cck");
    let stdout = String::from_utf8_lossy(&run.stdout);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        run.status.success(),
        "cck reproduce failed\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(
        stdout.contains("Fig. 5"),
        "stdout lacks the summary:\n{stdout}"
    );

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
