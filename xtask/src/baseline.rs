//! `cargo xtask bench-baseline`: cck-lab's native stage times beside `bench/baseline.py` (numpy,
//! scipy, scikit-learn) in the same run, and the speed-up of each stage. The Python packages go
//! into a virtual environment under the target directory, pinned, so that a fresh machine gets
//! the same baseline.

use crate::web::target_dir;
use crate::exec::{root, run};
use std::path::{Path, PathBuf};
use std::process::Command;

/// The baseline's packages (the versions the README's figures were measured with).
const PACKAGES: [&str; 3] = ["numpy==2.4.6", "scipy==1.17.1", "scikit-learn==1.9.1"];

/// (criterion id under target/criterion, baseline.py's key, what the row is).
const ROWS: [(&str, &str, &str); 6] = [
    ("stages/data_50k", "data_ms", "training data (50 000 pairs)"),
    ("stages/kmeans_hamerly_M9", "kmeans_ms", "k-means++ centres (M = 9)"),
    ("stages/fit_cck_50k", "fit_ms", "lift + least-squares fit of A"),
    ("stages/dare_n14", "dare_ms", "DARE and gain"),
    ("whole/retrain_walls_spring_N50k_M9", "retrain_ms", "whole retrain"),
    ("whole/closed_loop_100x12s_M9", "closed_loop_ms", "100 closed-loop trials of 12 s"),
];

/// A Python with the pinned packages: target/baseline-venv, made and filled if missing.
fn python() -> Result<PathBuf, String> {
    let venv = target_dir().join("baseline-venv");
    let py = venv.join("bin").join("python");
    let ready = |py: &Path| {
        Command::new(py)
            .args(["-c", "import numpy, scipy, sklearn"])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if ready(&py) {
        return Ok(py);
    }
    let dir = venv.to_str().ok_or("the target directory's path is not UTF-8")?;
    crate::setup::version_of("python3").ok_or("the baseline needs Python 3 (python3) with its venv module: install it, then run the task again")?;
    if run("python3", &["-m", "venv", dir]).is_err() {
        // Debian splits venv off python3.
        crate::setup::apt_install("Python's venv module", &["python3-venv"], "Python 3 with its venv module")?;
        run("python3", &["-m", "venv", dir])?;
    }
    let pip = venv.join("bin").join("pip");
    crate::setup::announce(
        "the baseline's Python packages",
        &format!("pip install {} into {}", PACKAGES.join(" "), venv.display()),
    );
    let mut args = vec!["install", "--quiet"];
    args.extend(PACKAGES);
    run(pip.to_str().unwrap(), &args)?;
    if ready(&py) { Ok(py) } else { Err(format!("{} cannot import numpy, scipy and sklearn after pip install", py.display())) }
}

/// The first number after `"key":` in a JSON text (the two files read here are flat enough).
fn number_after(text: &str, key: &str) -> Option<f64> {
    let rest = &text[text.find(&format!("\"{key}\""))? + key.len() + 2..];
    let rest = rest.trim_start().strip_prefix(':')?.trim_start();
    let end = rest.find(|c: char| !(c.is_ascii_digit() || "+-.eE".contains(c))).unwrap_or(rest.len());
    rest[..end].parse().ok()
}

/// Criterion's median of a benchmark, in ms.
fn criterion_median_ms(id: &str) -> Option<f64> {
    let path = target_dir().join("criterion").join(id).join("new").join("estimates.json");
    let text = std::fs::read_to_string(path).ok()?;
    let median = &text[text.find("\"median\"")?..];
    Some(number_after(median, "point_estimate")? / 1e6)
}

fn baseline(py: &Path, one_thread: bool, extra: &[&str]) -> Result<String, String> {
    let mut cmd = Command::new(py);
    cmd.current_dir(root()).args(["bench/baseline.py"]).args(extra);
    if one_thread {
        cmd.envs([("OMP_NUM_THREADS", "1"), ("OPENBLAS_NUM_THREADS", "1"), ("MKL_NUM_THREADS", "1")]);
    }
    eprintln!("xtask: $ {} bench/baseline.py {}{}", py.display(), extra.join(" "), if one_thread { " (one thread)" } else { "" });
    let out = cmd.output().map_err(|e| format!("cannot start {}: {e}", py.display()))?;
    if !out.status.success() {
        return Err(format!("bench/baseline.py failed: {}", String::from_utf8_lossy(&out.stderr)));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Rounds of the interleaved whole-retrain comparison.
const ROUNDS: usize = 5;

/// The median of some numbers (they are finite timings).
fn median(v: &[f64]) -> f64 {
    let mut v = v.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

/// The whole retrain, cck-lab and the baseline in turn, ROUNDS times: a shared host's speed
/// drifts within minutes (docs/performance.md), so a ratio of two figures measured minutes
/// apart (the stage table) moves with it. Each round's ratio compares figures taken within seconds of
/// each other; the median of the rounds' ratios is the figure to report.
fn interleaved(py: &Path) -> Result<(), String> {
    let id = "whole/retrain_walls_spring_N50k_M9";
    let (mut ours, mut one, mut all) = (Vec::new(), Vec::new(), Vec::new());
    for round in 1..=ROUNDS {
        eprintln!("xtask: interleaved round {round} of {ROUNDS}");
        run("cargo", &["bench", "--bench", "pipeline", "--", &format!("^{id}$"), "--warm-up-time", "1", "--measurement-time", "3", "--noplot"])?;
        let o = criterion_median_ms(id).ok_or_else(|| format!("no criterion estimate for {id}"))?;
        let args = ["--repeat", "3", "--retrain-only"];
        let b1 = number_after(&baseline(py, true, &args)?, "retrain_ms").ok_or("bench/baseline.py printed no retrain_ms")?;
        let b2 = number_after(&baseline(py, false, &args)?, "retrain_ms").ok_or("bench/baseline.py printed no retrain_ms")?;
        ours.push(o);
        one.push(b1);
        all.push(b2);
    }
    let r1: Vec<f64> = one.iter().zip(&ours).map(|(b, o)| b / o).collect();
    let r2: Vec<f64> = all.iter().zip(&ours).map(|(b, o)| b / o).collect();
    let list = |v: &[f64], unit: &str| v.iter().map(|x| format!("{x:.1}{unit}")).collect::<Vec<_>>().join(", ");
    println!("
Whole retrain, cck-lab and the baseline in turn ({ROUNDS} rounds; criterion median, 3 s, against the median of 3 baseline runs):
");
    println!("| round figures | cck-lab | baseline, 1 thread | baseline, default threads |");
    println!("|---|---|---|---|");
    println!("| time | {} | {} | {} |", list(&ours, " ms"), list(&one, " ms"), list(&all, " ms"));
    println!("| speed-up | | {} | {} |", list(&r1, "×"), list(&r2, "×"));
    println!("
Median speed-up of the rounds: **{:.1}×** against the 1-thread baseline, **{:.1}×** against default threads (cck-lab's median {:.2} ms).", median(&r1), median(&r2), median(&ours));
    Ok(())
}

pub fn bench() -> Result<(), String> {
    let py = python()?;
    let filter = ROWS.iter().map(|r| r.0).collect::<Vec<_>>().join("|");
    run("cargo", &["bench", "--bench", "pipeline", "--", &format!("^({filter})$")])?;
    let one = baseline(&py, true, &["--repeat", "5"])?;
    let all = baseline(&py, false, &["--repeat", "5"])?;
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| t.lines().find(|l| l.starts_with("model name")).map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string()))
        .unwrap_or_else(|| "unknown CPU".into());
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("\ncck-lab (criterion median) against bench/baseline.py (median of 5), {cpu}, {cores} cores:\n");
    println!("| stage | cck-lab | baseline, 1 thread | baseline, default threads | speed-up (1 thread) | speed-up (default) |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (id, key, what) in ROWS {
        let ours = criterion_median_ms(id);
        let (b1, b2) = (number_after(&one, key), number_after(&all, key));
        let ms = |v: Option<f64>| v.map_or("–".into(), |v| format!("{v:.2} ms"));
        let ratio = |b: Option<f64>| match (ours, b) {
            (Some(o), Some(b)) if o > 0.0 => format!("{:.1}×", b / o),
            _ => "–".into(),
        };
        println!("| {what} | {} | {} | {} | {} | {} |", ms(ours), ms(b1), ms(b2), ratio(b1), ratio(b2));
    }
    let iters = number_after(&one, "kmeans_iterations").map_or("?".into(), |v| format!("{v}"));
    println!("\nThe baseline's k-means ran {iters} Lloyd iterations (median); cck-lab's runs until no assignment changes, at most 100.");
    interleaved(&py)
}

#[cfg(test)]
mod tests {
    use super::number_after;

    #[test]
    fn the_median_takes_the_middle_or_the_mean_of_the_two_middles() {
        assert_eq!(super::median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(super::median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(super::median(&[7.0]), 7.0);
    }

    #[test]
    fn numbers_are_read_after_their_key() {
        let t = r#"{"mean":{"point_estimate":1.5},"median":{"confidence_interval":{"lower_bound":2.0},"point_estimate":2.5e6,"x":3}}"#;
        let m = &t[t.find("\"median\"").unwrap()..];
        assert_eq!(number_after(m, "point_estimate"), Some(2.5e6));
        assert_eq!(number_after("{\n \"kmeans_ms\": 53.7,\n \"fit_ms\": 65\n}", "fit_ms"), Some(65.0));
        assert_eq!(number_after("{\"a\": 1}", "b"), None);
    }
}
