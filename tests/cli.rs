//! The `cck` command-line contract, end to end through the built binary.

mod common;
use std::process::Command;

fn cck(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cck")).args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stdout).unwrap(), String::from_utf8(out.stderr).unwrap())
}

fn model(name: &str) -> String {
    common::reference_dir().join("models").join(name).display().to_string()
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn parse_csv(s: &str) -> (String, Vec<Vec<f64>>) {
    let mut l = s.lines();
    let h = l.next().unwrap().to_owned();
    (h, l.map(|r| r.split(',').map(|x| x.parse().unwrap()).collect()).collect())
}

#[test]
fn simulate_open_loop_reproduces_the_reference_trajectory() {
    let (code, out, err) =
        cck(&["simulate", "--scenario", "walls", "--tau", "2", "--x0", "0,0.05,0,0,0", "--steps", "400", "--input", "sine:8:0.4"]);
    assert_eq!(code, 0, "{err}");
    let (h, rows) = parse_csv(&out);
    assert_eq!(h, "k,t,x,theta,xdot,thetadot,F,u");
    assert_eq!(rows.len(), 400);
    let (_, refr) = common::csv_with_header("data/openloop_walls_sine.csv");
    for (a, b) in rows.iter().zip(&refr) {
        assert_eq!(a[0], b[0]);
        assert!((a[1] - b[1]).abs() < 1e-12);
        for c in 2..8 {
            assert!((a[c] - b[c]).abs() <= 1e-10, "k = {}, column {c}: {} vs {}", a[0], a[c], b[c]);
        }
    }
}

#[test]
fn simulate_accepts_negative_values_as_typed_and_round_trips_numbers() {
    let (code, out, err) = cck(&["simulate", "--scenario", "canonical", "--tau", "3", "--x0", "-0.1,0.2,0,0,0", "--steps", "5"]);
    assert_eq!(code, 0, "{err}");
    let second = out.lines().nth(1).unwrap();
    assert!(second.starts_with("0,0,-0.1,0.2,0,0,0,0"), "{second}");
    // Every printed number parses back to a double that prints the same.
    for line in out.lines().skip(1) {
        for f in line.split(',') {
            let v: f64 = f.parse().unwrap();
            assert_eq!(format!("{v}"), f);
        }
    }
}

#[test]
fn simulate_closed_loop_with_an_authors_model_reproduces_fig6() {
    let z0 = cck_lab::rng::IcGenerator::Fig6.generate(5);
    let x0 = z0.iter().map(|v| format!("{v}")).collect::<Vec<_>>().join(",");
    let m = model("cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json");
    let (code, out, err) =
        cck(&["simulate", "--scenario", "walls-spring", "--tau", "2", "--x0", &x0, "--steps", "1200", "--model", &m]);
    assert_eq!(code, 0, "{err}");
    let (_, rows) = parse_csv(&out);
    let refr = common::csv_plain("data/authors_fig6/cck_lqr_rng5.csv");
    for (k, r) in rows.iter().enumerate() {
        for i in 0..5 {
            assert!((r[2 + i] - refr[i][k]).abs() <= 1e-11, "k = {k}, state {i}");
        }
    }
    assert_eq!(rows[1199][7], 0.0, "the last command is never computed");
}

#[test]
fn evaluate_prints_the_metrics_and_writes_per_trial_rows() {
    let per = tmp("per_trial.csv");
    let (code, out, err) = cck(&[
        "evaluate", "--model", &model("cartpole_walls__tau_2_obs_3_eps_6.json"), "--scenario", "walls", "--tau", "2",
        "--ics", "walls", "--seed-from", "0", "--trials", "1000", "--steps", "600", "--per-trial", per.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    for key in ["trials", "finite", "lqr_cost_sum", "frac_mse_below_1", "frac_mse_below_10", "frac_pos_mse_below_0.1", "frac_all_three"] {
        assert!(v.get(key).is_some(), "missing {key}");
    }
    assert_eq!(v["trials"], 1000);
    // The wall-unaware controller of §IV.B: all three thresholds in 16.5 % of the trials.
    assert!((v["frac_all_three"].as_f64().unwrap() - 0.165).abs() < 1e-9, "{}", v["frac_all_three"]);
    let text = std::fs::read_to_string(&per).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "seed,finite,lqr_cost,mse_full,mse_pos");
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 1000);
    assert_eq!(rows[0][0], "0");
    let finite = rows.iter().filter(|r| r[1] == "1").count();
    assert_eq!(finite as u64, v["finite"].as_u64().unwrap());
    let sum: f64 = rows.iter().filter(|r| r[1] == "1").map(|r| r[2].parse::<f64>().unwrap()).sum();
    let want = v["lqr_cost_sum"].as_f64().unwrap();
    assert!((sum - want).abs() <= 1e-9 * want.abs());
}

#[test]
fn fit_reproduces_the_regression_case() {
    let data = common::reference_dir().join("data/regression_canonical_data.csv");
    let (code, out, err) = cck(&[
        "fit", "--data", data.to_str().unwrap(), "--centers-from", &model("cartpole__tau_2_obs_3_eps_6.json"), "--tau", "2",
        "--method", "cck",
    ]);
    assert_eq!(code, 0, "{err}");
    let got: serde_json::Value = serde_json::from_str(&out).unwrap();
    let want = common::json("data/regression_canonical_result.json");
    let (ga, wa) = (common::rows(&got["A"]), common::rows(&want["A"]));
    for i in 0..8 {
        for j in 0..8 {
            assert!((ga[i][j] - wa[i][j]).abs() <= 1e-12);
        }
    }
    for (g, w) in common::f64s(&got["K"]).iter().zip(common::f64s(&want["K_dlqr"])) {
        assert!((g - w).abs() <= 1e-5 * w.abs().max(1.0));
    }
    assert_eq!(common::f64s(&got["B"])[4], 0.005);
}

#[test]
fn train_writes_a_model_that_simulate_and_evaluate_accept() {
    let out = tmp("trained.json");
    let (code, _, err) = cck(&[
        "train", "--scenario", "walls-spring", "--tau", "2", "--observables", "9", "--dilation", "1.1", "--samples", "20000",
        "--seed", "4", "--out", out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("DARE"), "{err}");
    let p = out.to_str().unwrap();
    let (code, sim, err) = cck(&["simulate", "--scenario", "walls-spring", "--tau", "2", "--x0", "0.05,0.3,0,0,0", "--steps", "600", "--model", p]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(sim.lines().count(), 601);
    let (code, ev, err) =
        cck(&["evaluate", "--model", p, "--scenario", "walls-spring", "--tau", "2", "--ics", "walls-spring", "--trials", "20", "--steps", "1200"]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&ev).unwrap();
    assert_eq!(v["finite"], 20);
}

#[test]
fn bad_flags_name_the_flag_and_what_is_allowed() {
    let (code, _, err) = cck(&["simulate", "--scenario", "moon", "--tau", "2", "--x0", "0,0,0,0,0", "--steps", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--scenario") && err.contains("canonical, walls, walls-spring"), "{err}");
    let (code, _, err) = cck(&["simulate", "--scenario", "walls", "--tau", "0.01", "--x0", "0,0,0,0,0", "--steps", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--tau") && err.contains("> Δt"), "{err}");
    let (code, _, err) = cck(&["simulate", "--scenario", "walls", "--tau", "2", "--x0", "0,0,0", "--steps", "3"]);
    assert_eq!(code, 2);
    assert!(err.contains("--x0") && err.contains("5"), "{err}");
    let (code, _, err) = cck(&["simulate", "--scenario", "walls", "--tau", "2", "--x0", "0,0,0,0,0", "--steps", "3", "--input", "square:1"]);
    assert_eq!(code, 2);
    assert!(err.contains("sine:AMP:FREQ_HZ"), "{err}");
    let (code, _, err) = cck(&["evaluate", "--model", "/nonexistent.json", "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "2", "--steps", "10"]);
    assert_eq!(code, 1);
    assert!(err.contains("cannot read model"), "{err}");
    let bad = tmp("bad_model.json");
    std::fs::write(&bad, r#"{"format":"cck-lab-model/1","method":"cck","scenario":"walls","tau":2.0,"dt":0.01,"kernel":"authors","epsilon":1.0,"nox":false,"centers":[[0,0,0,0,0]],"A":[[1]],"B":[0],"K":[0],"Q_diag":[0],"R":1.0}"#).unwrap();
    let (code, _, err) = cck(&["evaluate", "--model", bad.to_str().unwrap(), "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "2", "--steps", "10"]);
    assert_eq!(code, 1);
    assert!(err.contains("A must be 6×6"), "{err}");
    let (code, out, _) = cck(&["--help"]);
    assert_eq!(code, 0);
    assert!(out.contains("simulate") && out.contains("reproduce"));
}
