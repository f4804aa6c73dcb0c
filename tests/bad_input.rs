//! Every bad input the CLI can be given, one row each: the process exits non-zero, stderr says
//! what is wrong and what is allowed, and nothing panics. docs/reliability.md lists these rows
//! (by their names here) beside the page's and the fuzz targets'.

mod common;
use std::path::PathBuf;
use std::process::Command;

fn cck(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cck")).args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("bad_input");
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

fn write(name: &str, text: &str) -> String {
    let p = tmp(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn reference_model(name: &str) -> String {
    common::reference_dir().join("models").join(name).display().to_string()
}

/// Runs a case; checks the exit code, that stderr holds every expected piece, and no panic.
#[track_caller]
fn expect(name: &str, args: &[&str], code: i32, pieces: &[&str]) {
    let (got, err) = cck(args);
    assert!(!err.contains("panicked"), "{name}: panic: {err}");
    assert_eq!(got, code, "{name}: exit code {got}, stderr: {err}");
    for p in pieces {
        assert!(err.contains(p), "{name}: stderr lacks {p:?}: {err}");
    }
}

const HEADER: &str = "x,theta,xdot,thetadot,F,u,x_next,theta_next,xdot_next,thetadot_next,F_next";

fn fit_args<'a>(data: &'a str, model: &'a str) -> Vec<&'a str> {
    vec!["fit", "--data", data, "--centers-from", model, "--tau", "2"]
}

#[test]
fn bad_data_csvs_are_named_by_line_and_column() {
    let model = reference_model("cartpole__tau_2_obs_3_eps_6.json");
    let row = "0.1,0.2,0,0,1,0,0.1,0.2,0.01,0.02,0.9";
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("csv_empty", write("empty.csv", ""), vec!["the data file is empty", "header"]),
        ("csv_header_only", write("header.csv", &format!("{HEADER}\n")), vec!["has a header but no rows"]),
        ("csv_wrong_columns", write("cols.csv", "x,theta\n1,2\n"), vec!["lacks column 'xdot'", HEADER]),
        ("csv_ragged_row", write("ragged.csv", &format!("{HEADER}\n{row}\n1,2,3\n")), vec!["line 3", "3 fields", "11"]),
        ("csv_nan", write("nan.csv", &format!("{HEADER}\n{}\n", row.replacen("0.2", "NaN", 1))), vec!["line 2", "'theta'", "finite"]),
        ("csv_infinite", write("inf.csv", &format!("{HEADER}\n{}\n", row.replacen("0.1", "1e999", 1))), vec!["line 2", "'x'", "finite"]),
        ("csv_text", write("text.csv", &format!("{HEADER}\n{}\n", row.replacen("0.1", "abc", 1))), vec!["line 2", "'abc' is not a number"]),
    ];
    for (name, path, pieces) in &cases {
        expect(name, &fit_args(path, &model), 1, pieces);
    }
    // A huge file: refused by its size before it is read (a sparse file, so the test is cheap).
    let huge = tmp("huge.csv");
    std::fs::File::create(&huge).unwrap().set_len(5_000_000_000).unwrap();
    expect("csv_huge", &fit_args(huge.to_str().unwrap(), &model), 1, &["5000.0 MB", "at most 4000 MB"]);
    let _ = std::fs::remove_file(&huge);
    expect("csv_missing_file", &fit_args("/nonexistent/pairs.csv", &model), 1, &["cannot read --data"]);
}

#[test]
fn bad_model_files_say_what_is_wrong() {
    let good = std::fs::read_to_string(reference_model("cartpole__tau_2_obs_3_eps_6.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&good).unwrap();
    let with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut m = v.clone();
        f(&mut m);
        serde_json::to_string(&m).unwrap()
    };
    // Our own format, trained here, for the cases that only it has (kernel, format).
    let own_path = tmp("own.json");
    let (code, err) = cck(&["train", "--scenario", "walls", "--tau", "2", "--observables", "2", "--dilation", "3", "--samples", "500", "--seed", "1", "--out", own_path.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let own: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&own_path).unwrap()).unwrap();
    let own_with = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut m = own.clone();
        f(&mut m);
        serde_json::to_string(&m).unwrap()
    };
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        ("model_not_json", "{\"A\": [[1, 2]".into(), vec!["not valid JSON"]),
        ("model_not_object", "[1, 2, 3]".into(), vec!["must be a JSON object"]),
        ("model_unknown_format", "{\"hello\": 1}".into(), vec!["unknown model format", "cck-lab-model/1", "K_stored"]),
        ("model_wrong_dimensions", with(&|m| { m["A"].as_array_mut().unwrap().pop(); }), vec!["A must be 8×8", "3 centres"]),
        ("model_k_too_short", with(&|m| { m["K_stored"].as_array_mut().unwrap().pop(); }), vec!["K has 7 entries", "it must have 8"]),
        ("model_infinite_entry", with(&|m| m["A"][0][0] = serde_json::json!("INF")).replace("\"INF\"", "1e999"), vec!["not valid JSON", "out of range"]),
        ("model_nan_entry", with(&|m| m["A"][0][0] = serde_json::json!("NaN")), vec!["'A'", "holds a non-number"]),
        ("model_missing_field", with(&|m| { m.as_object_mut().unwrap().remove("epsilon"); }), vec!["epsilon"]),
        ("model_bad_epsilon", with(&|m| m["epsilon"] = serde_json::json!(0.0)), vec!["epsilon = 0 is not allowed", "> 0"]),
        ("model_unknown_kernel", own_with(&|m| m["kernel"] = serde_json::json!("cauchy")), vec!["unknown variant `cauchy`", "authors", "gaussian"]),
        ("model_bad_state_scale", own_with(&|m| m["state_scale"] = serde_json::json!([1.0, 0.0, 1.0, 1.0, 1.0])), vec!["state scale 0 is not allowed", "> 0"]),
        ("model_own_missing_k", own_with(&|m| { m.as_object_mut().unwrap().remove("K"); }), vec!["missing field `K`"]),
    ];
    for (name, text, pieces) in &cases {
        let path = write(&format!("{name}.json"), text);
        let args = ["evaluate", "--model", &path, "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "2", "--steps", "10"];
        expect(name, &args, 1, pieces);
    }
    // The authors' old file without nox_bool loads (nox = 1, as their code assumed).
    let old = write("no_nox.json", &with(&|m| { m.as_object_mut().unwrap().remove("nox_bool"); }));
    let (code, err) = cck(&["evaluate", "--model", &old, "--scenario", "walls-spring", "--tau", "2", "--ics", "walls-spring", "--trials", "2", "--steps", "10"]);
    assert_eq!(code, 0, "model_without_nox_bool: {err}");
    let huge = tmp("huge.json");
    std::fs::File::create(&huge).unwrap().set_len(100_000_000).unwrap();
    expect("model_huge", &["evaluate", "--model", huge.to_str().unwrap(), "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "2", "--steps", "10"], 1, &["100.0 MB", "at most 64 MB"]);
    let _ = std::fs::remove_file(&huge);
}

#[test]
fn bad_training_settings_name_the_flag_and_the_remedy() {
    let out = tmp("t.json").display().to_string();
    // walls, seed 1, and the case's flags (T = 2 unless the case sets --tau).
    let cases: &[(&str, &[&str], i32, &[&str])] = &[
        ("train_m_zero", &["--observables", "0", "--dilation", "1", "--samples", "2000"], 2, &["--observables", "at least 1"]),
        ("train_m_at_least_n", &["--observables", "9", "--dilation", "1.1", "--samples", "10"], 1, &["N = 10 samples is not allowed", "at least 5 + M = 14"]),
        ("train_n_one", &["--observables", "9", "--dilation", "1.1", "--samples", "1"], 1, &["N = 1 samples"]),
        ("train_eps_nan", &["--observables", "3", "--dilation", "nan", "--samples", "2000"], 2, &["--dilation", "finite"]),
        ("train_eps_zero", &["--observables", "3", "--dilation", "0", "--samples", "2000"], 2, &["--dilation", "it must be > 0"]),
        ("train_eps_underflow", &["--observables", "9", "--dilation", "0.001", "--samples", "2000"], 1, &["all", "underflows", "use ε ≥"]),
        ("train_tau_at_dt", &["--observables", "3", "--dilation", "3", "--samples", "2000", "--tau", "0.01"], 2, &["--tau", "> Δt"]),
        ("train_unstabilizable", &["--observables", "40", "--dilation", "0.1", "--samples", "2000"], 1, &["cannot reach", "fewer observables, a larger ε or another seed"]),
        ("train_unknown_method", &["--observables", "3", "--dilation", "3", "--samples", "2000", "--method", "magic"], 2, &["--method", "cck", "dmdc"]),
        ("train_unknown_kernel", &["--observables", "3", "--dilation", "3", "--samples", "2000", "--kernel", "cauchy"], 2, &["--kernel", "authors, gaussian"]),
        ("train_negative_ridge", &["--observables", "3", "--dilation", "3", "--samples", "2000", "--ridge", "-1"], 2, &["--ridge", "-1"]),
        ("train_eps_negative", &["--observables", "3", "--dilation", "-1", "--samples", "2000"], 2, &["--dilation", "it must be > 0"]),
        ("train_kmeans_sample_below_m", &["--observables", "9", "--dilation", "1.1", "--samples", "2000", "--kmeans-sample", "3"], 1, &["k-means subsample of 3", "at least M"]),
    ];
    for (name, extra, code, pieces) in cases {
        let mut args = vec!["train", "--scenario", "walls", "--seed", "1", "--out", &out];
        if !extra.contains(&"--tau") {
            args.extend(["--tau", "2"]);
        }
        args.extend_from_slice(extra);
        expect(name, &args, *code, pieces);
    }
}
