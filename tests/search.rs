//! `cck search`: the grid, its shards and their merge (a merged search equals the unsharded
//! one, line for line), and the authors' loss (docs/method.md §12).

use cck_lab::closed_loop::{closed_loop, Controller, SimConfig};
use cck_lab::fit::FitMethod;
use cck_lab::pipeline::train;
use cck_lab::plant::{Integrator, Params, Scenario, DT};
use cck_lab::rng::IcGenerator;
use cck_lab::search::{score, Grid};
use std::process::Command;

fn cck(args: &[&str]) -> (i32, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_cck")).args(args).output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8(out.stderr).unwrap())
}

#[test]
fn merged_shards_equal_the_unsharded_search() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("search");
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_owned();
    let grid = ["--scenario", "walls", "--tau", "2", "--observables", "3,6", "--dilation", "1.1,2.1", "--samples", "3000", "--seed", "1,2", "--trials", "10"];
    let run = |extra: &[&str]| {
        let mut a = vec!["search"];
        a.extend_from_slice(&grid);
        a.extend_from_slice(extra);
        let (code, err) = cck(&a);
        assert_eq!(code, 0, "{err}");
    };
    let all = p("all.jsonl");
    run(&["--out", &all]);
    let (s0, s1) = (p("s0.jsonl"), p("s1.jsonl"));
    run(&["--shard", "0/2", "--out", &s0]);
    run(&["--shard", "1/2", "--out", &s1]);
    let merged = p("merged.jsonl");
    let (code, err) = cck(&["search", "merge", &s1, &s0, "--out", &merged]);
    assert_eq!(code, 0, "{err}");
    let (a, m) = (std::fs::read_to_string(&all).unwrap(), std::fs::read_to_string(&merged).unwrap());
    assert_eq!(a.lines().count(), 8);
    assert_eq!(a, m);
    for (i, line) in a.lines().enumerate() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert_eq!(v["index"], i);
        assert!(v["loss"].as_f64().unwrap() > 0.0);
    }
    // Shards are disjoint and cover the grid.
    let n0 = std::fs::read_to_string(&s0).unwrap().lines().count();
    let n1 = std::fs::read_to_string(&s1).unwrap().lines().count();
    assert_eq!(n0 + n1, 8);
}

/// A shard file cut mid-row or at a row's end, an emptied one and a missing one are refused by
/// name; `--skip-complete` keeps a whole shard file and reruns a cut one.
#[test]
fn truncated_or_incomplete_shards_are_refused_by_name() {
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("search-cut");
    std::fs::create_dir_all(&dir).unwrap();
    let p = |n: &str| dir.join(n).to_str().unwrap().to_owned();
    let grid = ["--scenario", "walls", "--tau", "2", "--observables", "3", "--dilation", "1.1,2.1", "--samples", "2000", "--seed", "1,2,3", "--trials", "2"];
    let shard = |k: usize, extra: &[&str]| {
        let (s, out) = (format!("{k}/3"), p(&format!("s{k}.jsonl")));
        let mut a = vec!["search"];
        a.extend_from_slice(&grid);
        a.extend_from_slice(&["--shard", &s, "--out", &out]);
        a.extend_from_slice(extra);
        let (code, err) = cck(&a);
        assert_eq!(code, 0, "{err}");
        err
    };
    for k in 0..3 {
        shard(k, &[]);
    }
    let (s0, s1, s2, merged) = (p("s0.jsonl"), p("s1.jsonl"), p("s2.jsonl"), p("merged.jsonl"));
    let merge = |files: &[&str]| {
        let mut a = vec!["search", "merge"];
        a.extend_from_slice(files);
        a.extend_from_slice(&["--out", &merged]);
        cck(&a)
    };
    let (code, err) = merge(&[&s2, &s0, &s1]);
    assert_eq!(code, 0, "{err}");
    let whole = std::fs::read_to_string(&merged).unwrap();
    assert_eq!(whole.lines().count(), 6);
    assert!(whole.lines().all(|l| l.contains("\"grid_points\":6")), "{whole}");
    let text1 = std::fs::read_to_string(&s1).unwrap();
    assert_eq!(text1.lines().count(), 2);
    let refused = |files: &[&str], want: &[&str]| {
        let _ = std::fs::remove_file(&merged);
        let (code, err) = merge(files);
        assert_eq!(code, 1, "{err}");
        for w in want {
            assert!(err.contains(w), "'{w}' not in: {err}");
        }
        assert!(!std::path::Path::new(&merged).exists(), "a refused merge wrote --out");
    };
    // Cut mid-row, as a job killed while writing leaves it.
    std::fs::write(&s1, &text1[..text1.len() - 40]).unwrap();
    refused(&[&s0, &s1, &s2], &[&format!("'{s1}' is truncated: its last line (line 2) stops mid-row"), "--shard"]);
    // Cut at a row's end: only the grid's size tells.
    std::fs::write(&s1, text1.lines().next().unwrap().to_owned() + "\n").unwrap();
    refused(&[&s0, &s1, &s2], &[&format!("'{s1}' is incomplete: it holds 1 of the 2 rows of shard 1/3")]);
    std::fs::write(&s1, "").unwrap();
    refused(&[&s0, &s1, &s2], &[&format!("'{s1}' holds no rows")]);
    refused(&[&s0, &s2], &["2 of the grid's 6 points are in no file given (indices 1, 4): the file of shard 1/3 is missing"]);
    // Resumed: the whole shard 0 is kept as it is, the emptied shard 1 runs again.
    let before = std::fs::metadata(&s0).unwrap().modified().unwrap();
    assert!(shard(0, &["--skip-complete"]).contains("already holds shard 0/3 (2 rows): skipped"));
    assert_eq!(std::fs::metadata(&s0).unwrap().modified().unwrap(), before);
    assert!(shard(1, &["--skip-complete"]).contains("holds 0 of the shard's 2 rows: running shard 1/3 again"));
    let (code, err) = merge(&[&s0, &s1, &s2]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read_to_string(&merged).unwrap(), whole);
    // A shard file of another grid (here N differs) is not taken for this one's.
    let mut other = vec!["search"];
    other.extend(grid.iter().map(|&a| if a == "2000" { "2500" } else { a }));
    other.extend_from_slice(&["--shard", "2/3", "--skip-complete", "--out", &s2]);
    let (code, err) = cck(&other);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("has samples = 2000, this shard's has 2500: running shard 2/3 again"), "{err}");
}

#[test]
fn bad_shards_and_lists_are_named() {
    let (code, err) = cck(&["search", "--scenario", "walls", "--tau", "2", "--observables", "3", "--dilation", "1", "--shard", "2/2", "--out", "/tmp/x"]);
    assert_eq!(code, 2);
    assert!(err.contains("i/n with 0 <= i < n"), "{err}");
    let (code, err) = cck(&["search", "--scenario", "walls", "--tau", "2,x", "--observables", "3", "--dilation", "1", "--out", "/tmp/x"]);
    assert_eq!(code, 2);
    assert!(err.contains("--tau") && err.contains("'x' is not a number"), "{err}");
}

#[test]
fn the_loss_is_the_authors_weighted_mean_absolute_state() {
    let grid = Grid {
        scenario: Scenario::WallsSpring,
        taus: vec![2.0],
        observables: vec![9],
        dilations: vec![1.1],
        seeds: vec![3],
        samples: 8000,
        method: FitMethod::Cck,
        trials: 0,
        options: Default::default(),
    };
    let row = score(&grid, &grid.point(0));
    assert!(row.lqr_ok && row.metrics.is_none());
    // Recompute: rng(0), rng(1), rng(2) trials of 12 s concatenated, w = (50, 30, 1, 1).
    let model = train(&grid.config(&grid.point(0)), &|| 0.0, &mut |_| {}).unwrap().model;
    let sim = SimConfig { params: Params::scenario(Scenario::WallsSpring, 2.0), integrator: Integrator::Euler, dt: DT, steps: 1200 };
    let ctrl = Controller::from_model(&model);
    let mut m = [0.0; 4];
    for seed in 0..3 {
        for z in closed_loop(&sim, &ctrl, IcGenerator::WallsSpring.generate(seed)).z {
            for j in 0..4 {
                m[j] += z[j].abs() / 3600.0;
            }
        }
    }
    let w = [50.0, 30.0, 1.0, 1.0];
    let loss = (0..4).map(|j| (w[j] * m[j]).powi(2)).sum::<f64>().sqrt();
    assert!((row.loss - loss).abs() <= 1e-12 * loss, "{} vs {loss}", row.loss);
}

#[test]
fn one_point_grids_score_as_the_search_and_return_the_model() {
    use cck_lab::pipeline::TrainConfig;
    use cck_lab::search::score_with_model;
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 4, 2.0, 3000, 1);
    let single = Grid::single(&cfg, 4);
    let (row, model) = score_with_model(&single, &single.point(0));
    // The same point of a larger grid scores the same (up to its index).
    let grid = Grid { observables: vec![3, 4], dilations: vec![1.1, 2.0], ..single.clone() };
    let mut other = score(&grid, &grid.point(3));
    assert_eq!((other.point.observables, other.point.dilation), (4, 2.0));
    other.point.index = 0;
    assert_eq!(other.grid_points, 4);
    other.grid_points = 1;
    assert_eq!(row, other);
    assert_eq!(row, score(&single, &single.point(0)));
    // The returned model is the one the pipeline trains for that setting.
    let trained = train(&cfg, &|| 0.0, &mut |_| {}).unwrap();
    assert_eq!(model.unwrap().k, trained.model.k);
    assert_eq!(row.metrics.unwrap().trials, 4);
}

/// docs/results.md, "State scaling": two of its rows, with 100 trials instead of 1000 (the
/// first 100 seeds of the same protocol). Walls-spring settles, walls keeps the MSE below 1.
#[test]
fn scaled_states_reach_the_targets_of_docs_results() {
    let grid = |scenario, m, eps| Grid {
        scenario,
        taus: vec![2.0],
        observables: vec![m],
        dilations: vec![eps],
        seeds: vec![2],
        samples: 50_000,
        method: FitMethod::Cck,
        trials: 100,
        options: cck_lab::search::Options { scale_states: true, ..Default::default() },
    };
    let g = grid(Scenario::WallsSpring, 9, 0.5);
    let row = score(&g, &g.point(0));
    let m = row.metrics.as_ref().unwrap_or_else(|| panic!("{:?}", row.error));
    assert!(m.frac_settled >= 0.95, "walls-spring settled {}", m.frac_settled);
    assert!((row.loss - 1.88).abs() < 0.01, "loss {} (docs/results.md: 1.88)", row.loss);
    let g = grid(Scenario::Walls, 9, 1.1);
    let row = score(&g, &g.point(0));
    let m = row.metrics.as_ref().unwrap();
    assert!(m.frac_mse_below_1 >= 0.9, "walls mse<1 {}", m.frac_mse_below_1);
    assert!((row.loss - 12.07).abs() < 0.01, "loss {} (docs/results.md: 12.07)", row.loss);
}

/// The search runs the ε values of a (T, M, seed) one after another and keeps their data and
/// centres; every row is still the row of an independent run of that point.
#[test]
fn a_search_that_reuses_data_and_centres_scores_each_point_as_alone() {
    use cck_lab::pipeline::TrainConfig;
    use cck_lab::search::run;
    let cfg = TrainConfig::paper(Scenario::Walls, 2.0, 4, 2.0, 2000, 1);
    let grid = Grid { observables: vec![3, 4], dilations: vec![0.8, 1.1, 2.0], seeds: vec![1, 2], ..Grid::single(&cfg, 3) };
    let all: Vec<usize> = (0..grid.len()).collect();
    // A scrambled order and a shard, as `cck search` may ask.
    let order: Vec<usize> = all.iter().rev().copied().collect();
    let shard = grid.shard(1, 3);
    for indices in [all.clone(), order, shard] {
        let rows = run(&grid, &indices, &|| {});
        assert_eq!(rows.len(), indices.len());
        for (row, &i) in rows.iter().zip(&indices) {
            assert_eq!(*row, score(&grid, &grid.point(i)), "point {i}");
        }
    }
}

/// The merge's checks on the rows themselves: grids of two sizes are not merged, and rows
/// without `grid_points` (older files) merge with their gaps counted.
#[test]
fn shard_rows_of_other_grids_or_without_a_size_are_named() {
    use cck_lab::search::shards::merge;
    let row = |i: usize, n: Option<usize>| match n {
        Some(n) => format!("{{\"index\":{i},\"grid_points\":{n},\"loss\":1.0}}\n"),
        None => format!("{{\"index\":{i},\"loss\":1.0}}\n"),
    };
    let file = |name: &str, rows: &[(usize, Option<usize>)]| (name.to_owned(), rows.iter().map(|&(i, n)| row(i, n)).collect::<String>());
    let e = merge(&[file("a", &[(0, Some(4)), (2, Some(4))]), file("b", &[(1, Some(6)), (3, Some(6))])]).unwrap_err();
    assert_eq!(e, "'a' is from a grid of 4 points and 'b' from one of 6: merge the shards of one search");
    let e = merge(&[file("a", &[(0, None)]), file("b", &[(1, Some(2))])]).unwrap_err();
    assert!(e.contains("'a' has rows without \"grid_points\" and 'b' rows with"), "{e}");
    let e = merge(&[file("a", &[(5, Some(4))])]).unwrap_err();
    assert!(e.contains("'a' line 1: grid index 5 is outside its grid of 4 points"), "{e}");
    let m = merge(&[file("a", &[(0, None), (3, None)]), file("b", &[(1, None), (0, None)])]).unwrap();
    assert_eq!((m.rows, m.gaps), (3, 1));
    assert_eq!(m.text, [row(0, None), row(1, None), row(3, None)].concat());
    // A size that no search could have is an answer, not a long count or an allocation.
    let e = merge(&[file("a", &[(0, Some(1 << 60)), (7, Some(1 << 60))])]).unwrap_err();
    assert!(e.starts_with("'a' is incomplete: it holds 2 of the 164703072086692426 rows of shard 0/7"), "{e}");
    let e = merge(&[file("a", &[(0, Some(1 << 60))])]).unwrap_err();
    assert_eq!(e, "1152921504606846975 of the grid's 1152921504606846976 points are in no file given (indices 1, 2, 3, 4, 5, 6, 7, 8, …): give the file of every shard");
    // Whole shards of a grid merge, in index order, whatever the order of the files.
    let m = merge(&[file("b", &[(1, Some(3))]), file("a", &[(0, Some(3)), (2, Some(3))])]).unwrap();
    assert_eq!((m.rows, m.gaps), (3, 0));
}

/// Files of one row each do not tell the shard count: a missing point is listed, not pinned on
/// a shard, and no file is called incomplete for it.
#[test]
fn one_row_shard_files_list_the_missing_points() {
    use cck_lab::search::shards::merge;
    let file = |name: &str, i: usize| (name.to_owned(), format!("{{\"index\":{i},\"grid_points\":4,\"loss\":1.0}}\n"));
    let e = merge(&[file("s0", 0), file("s1", 1), file("s2", 2)]).unwrap_err();
    assert_eq!(e, "1 of the grid's 4 points is in no file given (indices 3): give the file of every shard");
}
