//! How a whole retrain grows with the work: time against the number of samples N (M = 9) and
//! against the number of observables M (N = 50 000), walls-spring, T = 2, ε = 1.1, seed 1;
//! the authors' k-means on all samples and on a 10 000-sample subsample. Median of 5 runs.
//!
//! `cargo bench --bench scaling` writes target/scaling/scaling.{csv,svg} and prints the table.
//! Where the DARE finds no stabilizing gain (`gain` = none in the CSV), the stage times come
//! from the progress stamps and the DARE's is the time until it failed.

#[allow(dead_code)]
#[path = "../src/bin/cck/plot.rs"]
mod plot;

use cck_lab::pipeline::{native_clock, train, StageTimes, TrainConfig};
use cck_lab::plant::Scenario;
use plot::{color, Figure, Kind, Legend, Marker, Panel, Series};
use std::fmt::Write;

/// The median of 5 runs by total time, and whether the DARE found a stabilizing gain.
fn median_run(n: usize, m: usize, sample: usize) -> (StageTimes, bool) {
    let mut cfg = TrainConfig::paper(Scenario::WallsSpring, 2.0, m, 1.1, n, 1);
    cfg.kmeans_sample = sample;
    let mut runs: Vec<(StageTimes, bool)> = (0..5)
        .map(|_| {
            let clock = native_clock();
            // When each stage started, for a run that fails in the DARE.
            let mut at = [f64::NAN; 4];
            let r = train(&cfg, &clock, &mut |stage| {
                at[stage as usize] = clock();
            });
            match r {
                Ok(t) => (t.times, true),
                // Large M may have no stabilizing gain; the stages before the DARE still ran,
                // and the DARE's time is the time until it failed.
                Err(_) => {
                    let end = clock();
                    let span = |i: usize, next: f64| if at[i].is_finite() && next.is_finite() { next - at[i] } else { 0.0 };
                    let t = StageTimes { data_ms: span(0, at[1]), centers_ms: span(1, at[2]), fit_ms: span(2, at[3]), lqr_ms: span(3, end), total_ms: end };
                    (t, false)
                }
            }
        })
        .collect();
    runs.sort_by(|a, b| a.0.total_ms.total_cmp(&b.0.total_ms));
    runs[runs.len() / 2]
}

fn main() {
    cck_lab::par::keep_freed_memory();
    cck_lab::par::join_pool();
    // `cargo bench` passes --bench; `cargo test --benches` runs this once quickly.
    let quick = !std::env::args().any(|a| a == "--bench");
    let ns: &[usize] = if quick { &[2_000, 5_000] } else { &[5_000, 10_000, 20_000, 50_000, 100_000, 200_000, 500_000] };
    let ms: &[usize] = if quick { &[3, 9] } else { &[3, 5, 9, 15, 25, 35, 50] };
    let mut csv = String::from("sweep,N,M,kmeans_sample,data_ms,centers_ms,fit_ms,lqr_ms,total_ms,gain\n");
    let mut series = [Vec::new(), Vec::new(), Vec::new(), Vec::new()];
    for (sweep, values) in [("N", ns), ("M", ms)] {
        for &v in values {
            let (n, m) = if sweep == "N" { (v, 9) } else { (50_000, v) };
            for (k, sample) in [0usize, 10_000].into_iter().enumerate() {
                let (t, gain) = median_run(n, m, sample);
                let gain = if gain { "found" } else { "none" };
                writeln!(csv, "{sweep},{n},{m},{sample},{:.3},{:.3},{:.3},{:.3},{:.3},{gain}", t.data_ms, t.centers_ms, t.fit_ms, t.lqr_ms, t.total_ms).unwrap();
                println!("{sweep} sweep: N = {n:>6}, M = {m:>2}, k-means on {:>6}: total {:>8.1} ms (data {:.1}, k-means {:.1}, fit {:.1}, DARE {:.1}; stabilizing gain {gain})",
                    if sample == 0 { n } else { sample.min(n) }, t.total_ms, t.data_ms, t.centers_ms, t.fit_ms, t.lqr_ms);
                let idx = if sweep == "N" { k } else { 2 + k };
                series[idx].push((v as f64, t.total_ms));
            }
        }
    }
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("target/scaling");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("scaling.csv"), csv).unwrap();
    let panel = |title: &str, x: &str, a: &[(f64, f64)], b: &[(f64, f64)]| {
        let mut p = Panel::new(title, x, "whole retrain (ms)");
        p.log_y = true;
        p.series.push(Series::line("k-means on all samples (the authors')", color(0), a.to_vec()).with_kind(Kind::LineMarkers(Marker::Circle, 4)));
        p.series.push(Series::line("k-means on a 10 000-sample subsample", color(1), b.to_vec()).with_kind(Kind::LineMarkers(Marker::Square, 4)));
        p.legend = Legend::UpperLeft;
        p
    };
    let fig = Figure {
        title: "Retrain time (data, k-means++, lift + fit, DARE), walls-spring, T = 2 s, ε = 1.1".into(),
        size: (1200, 480),
        grid: (1, 2),
        panels: vec![
            panel("against N (M = 9)", "training samples N", &series[0], &series[1]),
            panel("against M (N = 50 000)", "observables M", &series[2], &series[3]),
        ],
        legend: vec![],
    };
    fig.write_svg(&dir.join("scaling.svg")).unwrap();
    println!("wrote {}", dir.join("scaling.svg").display());
}
