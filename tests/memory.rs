//! No input exhausts the machine: under a 4 GB address-space limit (`ulimit -v`, as on a laptop or
//! a shared cluster node), every command that would need more is refused before it allocates,
//! with the figure and the remedy, exit status 1 and nothing written; an allocation that fails
//! although the estimate allowed it ends in the same kind of message, never an abort; a trial
//! batch of any size runs in constant memory and stops cleanly on Ctrl-C.
#![cfg(unix)]

mod common;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The address-space limit of the children: 4 GB.
const LIMIT: u64 = 4_000_000_000;

/// `cck ARGS` with RLIMIT_AS set to `limit` in the child only.
fn cck_limited(args: &[&str], limit: u64) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cck"));
    c.args(args);
    // SAFETY: setrlimit is async-signal-safe; the closure allocates nothing.
    unsafe {
        c.pre_exec(move || {
            let r = libc::rlimit { rlim_cur: limit as libc::rlim_t, rlim_max: limit as libc::rlim_t };
            if libc::setrlimit(libc::RLIMIT_AS, &r) == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
        });
    }
    c
}

fn run(args: &[&str]) -> Output {
    cck_limited(args, LIMIT).output().expect("run cck")
}

fn tmp(name: &str) -> PathBuf {
    let d = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("memory");
    std::fs::create_dir_all(&d).unwrap();
    let p = d.join(name);
    let _ = std::fs::remove_file(&p);
    p
}

/// Exit status 1, each piece in stderr, no panic, backtrace or allocator abort.
#[track_caller]
fn refused(out: &Output, pieces: &[&str]) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "exit status {:?}, stderr: {err}", out.status);
    for bad in ["panicked", "memory allocation of", "backtrace"] {
        assert!(!err.contains(bad), "stderr has {bad:?}: {err}");
    }
    for p in pieces {
        assert!(err.contains(p), "stderr lacks {p:?}: {err}");
    }
}

#[test]
fn a_retrain_too_large_is_refused_with_the_largest_n_that_fits() {
    let out = tmp("huge.json");
    let o = run(&["train", "--scenario", "walls-spring", "--tau", "2", "--observables", "9", "--dilation", "1.1", "--samples", "2000000000", "--out", out.to_str().unwrap()]);
    refused(&o, &["N = 2 000 000 000 samples with M = 9 would need 291 GB", "training pairs 176 GB", "the address-space limit, ulimit -v", "use at most N = ", "--kmeans-sample", "--max-memory"]);
    assert!(!out.exists(), "a model file was written");
    // The N it names trains within the limit (N = 21 000 000 or so: too slow for a test; the
    // core's tests check that the named N fits the estimate and the estimate the heap).
}

#[test]
fn too_many_observables_are_refused_with_the_largest_m_that_fits() {
    let out = tmp("wide.json");
    let o = run(&["train", "--scenario", "walls", "--tau", "2", "--observables", "200000", "--dilation", "1.1", "--samples", "400000000", "--out", out.to_str().unwrap()]);
    refused(&o, &["N = 400 000 000 samples with M = 200000 would need", "TB", "use fewer samples N and fewer observables M"]);
    let o = run(&["train", "--scenario", "walls", "--tau", "2", "--observables", "30000", "--dilation", "1.1", "--samples", "40000", "--out", out.to_str().unwrap()]);
    refused(&o, &["use at most M = 3000 observables"]);
    assert!(!out.exists());
}

#[test]
fn a_search_too_large_is_refused_before_any_point_runs() {
    let out = tmp("search.jsonl");
    let o = run(&["search", "--scenario", "walls", "--tau", "2", "--observables", "9", "--dilation", "1.1", "--samples", "3000000000", "--out", out.to_str().unwrap()]);
    refused(&o, &["a search at N = 3 000 000 000 samples with M up to 9", "would need", "use at most N = "]);
    assert!(!out.exists());
}

#[test]
fn a_pairs_file_larger_than_the_budget_is_refused_before_it_is_read() {
    let data = common::reference_dir().join("data/regression_canonical_data.csv");
    let model = common::reference_dir().join("models/cartpole__tau_2_obs_3_eps_6.json");
    let o = run(&["--max-memory", "100k", "fit", "--data", data.to_str().unwrap(), "--centers-from", model.to_str().unwrap(), "--tau", "2"]);
    refused(&o, &["of --data", "rows) would need", "the memory available is 100 kB (--max-memory)", "use a smaller file"]);
    assert!(o.stdout.is_empty(), "a model was printed");
    // Within the budget it fits as usual.
    let o = run(&["--max-memory", "1G", "fit", "--data", data.to_str().unwrap(), "--centers-from", model.to_str().unwrap(), "--tau", "2"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn cck_reproduce_checks_its_memory_too() {
    let dir = tmp("reproduce");
    let o = run(&["--max-memory", "1M", "reproduce", "--out", dir.to_str().unwrap()]);
    refused(&o, &["cck reproduce would need", "--max-memory"]);
    assert!(!dir.exists(), "the output folder was made");
}

/// A budget larger than what the limit allows passes the estimate; the allocation that then
/// fails says so, and the process exits with status 1 rather than aborting.
#[test]
fn an_allocation_that_fails_after_the_estimate_is_a_message_not_an_abort() {
    let out = tmp("alloc.json");
    let o = run(&["--max-memory", "1T", "train", "--scenario", "walls-spring", "--tau", "2", "--observables", "9", "--dilation", "1.1", "--samples", "2000000000", "--out", out.to_str().unwrap()]);
    refused(&o, &["out of memory while allocating", "for the training pairs", "use a smaller setting"]);
    assert!(!out.exists());
    let o = run(&["--max-memory", "1T", "train", "--scenario", "walls-spring", "--tau", "2", "--observables", "9", "--dilation", "1.1", "--samples", "30000000", "--out", out.to_str().unwrap()]);
    refused(&o, &["out of memory while allocating"]);
    assert!(!out.exists());
}

fn resident_kb(child: &Child) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{}/status", child.id())).unwrap_or_default();
    status.lines().find(|l| l.starts_with("VmRSS:")).and_then(|l| l.split_whitespace().nth(1)?.parse().ok()).unwrap_or(0)
}

fn interrupt(child: &Child) {
    // SAFETY: kill sends a signal to the child we started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGINT) };
}

/// Waits for the child, at most `secs`; its output.
fn finish(mut child: Child, secs: u64) -> (Option<i32>, String, String) {
    let t0 = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let (mut out, mut err) = (String::new(), String::new());
            child.stdout.take().unwrap().read_to_string(&mut out).unwrap();
            child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            return (status.code(), out, err);
        }
        if t0.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("cck did not stop within {secs} s of Ctrl-C");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// 10⁸ trials: constant memory, rows as they finish, and Ctrl-C keeps what was done.
#[test]
fn a_huge_trial_batch_runs_in_constant_memory_and_stops_on_ctrl_c() {
    let model = common::reference_dir().join("models/cartpole_walls__tau_2_obs_3_eps_6.json");
    let rows = tmp("trials.csv");
    let args = ["evaluate", "--model", model.to_str().unwrap(), "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "100000000", "--steps", "1000", "--per-trial", rows.to_str().unwrap()];
    let child = cck_limited(&args, LIMIT).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    // Wait until several blocks of trials have been written.
    let t0 = Instant::now();
    while std::fs::read_to_string(&rows).map_or(0, |t| t.lines().count()) < 20_000 {
        assert!(t0.elapsed() < Duration::from_secs(60), "no trials written");
        std::thread::sleep(Duration::from_millis(50));
    }
    let rss = resident_kb(&child);
    assert!(rss > 0 && rss < 64_000, "resident memory {rss} kB");
    interrupt(&child);
    let (code, out, err) = finish(child, 30);
    assert_eq!(code, Some(130), "stderr: {err}");
    assert!(err.contains("interrupted after") && err.contains("of 100000000 trials"), "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    assert_eq!(v["interrupted"], true);
    let done = v["trials"].as_u64().unwrap();
    let text = std::fs::read_to_string(&rows).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len() as u64, done + 1, "the file has a row for every trial summarised");
    assert!(text.ends_with('\n') && lines.iter().all(|l| l.split(',').count() == 5), "a row was written half");
    assert_eq!(lines.last().unwrap().split(',').next().unwrap(), (done - 1).to_string());
}

/// Trials of 10⁸ samples each: still constant memory; a second Ctrl-C stops at once.
#[test]
fn long_trials_hold_no_trajectory_and_a_second_ctrl_c_stops_at_once() {
    let model = common::reference_dir().join("models/cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json");
    let args = ["evaluate", "--model", model.to_str().unwrap(), "--scenario", "walls", "--tau", "2", "--ics", "walls", "--trials", "100000000", "--steps", "100000000"];
    let child = cck_limited(&args, LIMIT).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let rss = resident_kb(&child);
    assert!(rss > 0 && rss < 64_000, "resident memory {rss} kB");
    interrupt(&child);
    std::thread::sleep(Duration::from_millis(200));
    interrupt(&child);
    let (code, _, err) = finish(child, 10);
    assert_eq!(code, Some(130), "stderr: {err}");
}

/// A simulation of 10⁸ samples streams its rows: what it holds does not grow with them.
#[test]
fn a_long_simulation_streams_its_rows() {
    let mut child = cck_limited(&["simulate", "--scenario", "walls", "--tau", "2", "--x0", "0,0.1,0,0,0", "--steps", "100000000"], LIMIT)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stdout = child.stdout.take().unwrap();
    let mut buf = vec![0u8; 1 << 20];
    let mut read = 0usize;
    while read < 200 << 20 {
        read += stdout.read(&mut buf).unwrap();
    }
    let rss = resident_kb(&child);
    let _ = child.kill();
    let _ = child.wait();
    assert!(rss > 0 && rss < 64_000, "resident memory {rss} kB after {} MB of rows", read >> 20);
}
