//! `cargo xtask test-slurm`: the job-array scripts of examples/slurm/ on a real one-node Slurm
//! cluster on localhost. Installs Debian's slurm-wlm and munge when missing; everything it makes
//! (munge key and socket, slurm.conf, state, spool, logs, shard files) lives under target/slurm/,
//! and every daemon it starts is stopped again, also on failure ([`Cluster`]'s Drop).
//!
//! What it checks: the array of 4 shards and its dependent merge job give the unsharded
//! `cck search` of the same grid line for line; with one array task cancelled mid-run and
//! another shard file cut mid-row, `cck search merge` refuses the cut file by name, the merge job
//! never runs, and the resubmitted array reruns only those two shards (the complete ones are
//! skipped) and again merges to the unsharded search.

use crate::exec::{root, run, run_env};
use crate::setup;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// The grid of the test: 8 points, a few seconds of work.
const GRID: &[&str] = &[
    "--scenario", "walls", "--tau", "2", "--observables", "5,9", "--dilation", "1.1,1.5", "--samples", "20000", "--seed", "1,2", "--trials", "100",
];
const SHARDS: usize = 4;
/// The longest a job may take to finish (the work itself takes seconds).
const JOB_WAIT: Duration = Duration::from_secs(180);

fn on_path(cmd: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path).chain(["/usr/sbin".into(), "/sbin".into()]).map(|d| d.join(cmd)).find(|p| p.is_file())
}

/// slurm-wlm and munge from apt when a daemon or client is missing.
fn install() -> Result<(), String> {
    let need = ["slurmctld", "slurmd", "slurmstepd", "sbatch", "squeue", "scancel", "sinfo", "munged"];
    if need.iter().all(|c| on_path(c).is_some()) {
        return Ok(());
    }
    setup::apt_install(
        "Slurm with MUNGE (the one-node cluster of test-slurm)",
        &["slurm-wlm", "munge"],
        "Slurm (slurmctld, slurmd and the client commands, 22.05 or newer) and MUNGE",
    )
}

fn output(cmd: &str, args: &[&str], env: &[(&str, &str)]) -> Result<String, String> {
    let out = Command::new(cmd).args(args).envs(env.iter().copied()).current_dir(root()).output().map_err(|e| format!("cannot start '{cmd}': {e}"))?;
    if out.status.success() {
        Ok(String::from_utf8_lossy(&out.stdout).into_owned())
    } else {
        Err(format!("'{cmd} {}' failed ({}): {}", args.join(" "), out.status, String::from_utf8_lossy(&out.stderr).trim()))
    }
}

fn free_port() -> Result<u16, String> {
    let l = std::net::TcpListener::bind("127.0.0.1:0").map_err(|e| format!("no free local port: {e}"))?;
    l.local_addr().map(|a| a.port()).map_err(|e| e.to_string())
}

fn write(path: &Path, text: &str) -> Result<(), String> {
    std::fs::write(path, text).map_err(|e| format!("cannot write '{}': {e}", path.display()))
}

fn read(path: &Path) -> Result<String, String> {
    std::fs::read_to_string(path).map_err(|e| format!("cannot read '{}': {e}", path.display()))
}

fn chmod(path: &Path, mode: &str) -> Result<(), String> {
    output("chmod", &[mode, &path.display().to_string()], &[]).map(drop)
}

/// A daemon's pid from its pid file, if that process still runs the daemon.
fn live_pid(pid_file: &Path, name: &str) -> Option<u32> {
    let pid: u32 = std::fs::read_to_string(pid_file).ok()?.trim().parse().ok()?;
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    String::from_utf8_lossy(&cmdline).contains(name).then_some(pid)
}

/// Stops a daemon by its pid file: SIGTERM, up to 10 s, then SIGKILL.
fn stop(pid_file: &Path, name: &str) {
    let Some(pid) = live_pid(pid_file, name) else { return };
    eprintln!("xtask: stopping {name} (pid {pid})");
    let _ = Command::new("kill").arg(pid.to_string()).status();
    let t0 = Instant::now();
    while live_pid(pid_file, name).is_some() {
        if t0.elapsed() > Duration::from_secs(10) {
            let _ = Command::new("kill").args(["-KILL", &pid.to_string()]).status();
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The running cluster: munged, slurmctld and slurmd, stopped when dropped.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

/// The daemons in the order they start (they stop in the reverse one).
const DAEMONS: [&str; 3] = ["munged", "slurmctld", "slurmd"];

impl Cluster {
    fn pid_file(dir: &Path, daemon: &str) -> PathBuf {
        dir.join("run").join(format!("{daemon}.pid"))
    }

    /// Stops what a previous run left running (by its pid files) and starts afresh.
    fn start(dir: &Path) -> Result<Cluster, String> {
        for d in DAEMONS.iter().rev() {
            stop(&Self::pid_file(dir, d), d);
        }
        if dir.exists() {
            std::fs::remove_dir_all(dir).map_err(|e| format!("cannot clear '{}': {e}", dir.display()))?;
        }
        for sub in ["munge", "run", "state", "spool", "log", "shards"] {
            std::fs::create_dir_all(dir.join(sub)).map_err(|e| format!("cannot create '{}': {e}", dir.join(sub).display()))?;
        }
        // munged wants its key private and its socket's folder open to all.
        chmod(&dir.join("munge"), "700")?;
        chmod(&dir.join("run"), "755")?;
        let key = dir.join("munge/munge.key");
        let mut random = vec![0u8; 1024];
        {
            use std::io::Read;
            std::fs::File::open("/dev/urandom").and_then(|mut f| f.read_exact(&mut random)).map_err(|e| format!("cannot read /dev/urandom: {e}"))?;
        }
        std::fs::write(&key, &random).map_err(|e| format!("cannot write '{}': {e}", key.display()))?;
        chmod(&key, "400")?;
        let socket = dir.join("run/munge.socket");
        let host = output("hostname", &["-s"], &[])?.trim().to_owned();
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        let ctld_port = free_port()?;
        let mut d_port = free_port()?;
        while d_port == ctld_port {
            d_port = free_port()?;
        }
        let p = |s: &str| dir.join(s).display().to_string();
        let conf_text = format!(
            "# Generated by cargo xtask test-slurm: a one-node cluster on localhost, run as root.\n\
             ClusterName=cck-test\nSlurmctldHost={host}(127.0.0.1)\nSlurmUser=root\nSlurmdUser=root\n\
             SlurmctldPort={ctld_port}\nSlurmdPort={d_port}\n\
             AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket={socket}\n\
             StateSaveLocation={state}\nSlurmdSpoolDir={spool}\n\
             SlurmctldPidFile={ctld_pid}\nSlurmdPidFile={d_pid}\n\
             SlurmctldLogFile={log}/slurmctld.log\nSlurmdLogFile={log}/slurmd.log\n\
             # No cgroups here: processes tracked by their parents, no task binding, no accounting.\n\
             ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\nJobAcctGatherType=jobacct_gather/none\n\
             AccountingStorageType=accounting_storage/none\nJobCompType=jobcomp/none\nMpiDefault=none\n\
             SelectType=select/cons_tres\nSelectTypeParameters=CR_Core\nSchedulerType=sched/backfill\n\
             ReturnToService=2\nMinJobAge=600\nMailProg=/bin/true\n\
             NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} State=UNKNOWN\n\
             PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
            socket = socket.display(),
            state = p("state"),
            spool = p("spool"),
            ctld_pid = Self::pid_file(dir, "slurmctld").display(),
            d_pid = Self::pid_file(dir, "slurmd").display(),
            log = p("log"),
        );
        let conf = p("slurm.conf");
        write(Path::new(&conf), &conf_text)?;
        // From here on, Drop stops whatever has started.
        let cluster = Cluster { dir: dir.to_owned(), conf };
        let munged_args = [
            format!("--key-file={}", key.display()),
            format!("--socket={}", socket.display()),
            format!("--pid-file={}", Self::pid_file(dir, "munged").display()),
            format!("--log-file={}", p("log/munged.log")),
            format!("--seed-file={}", p("munge/munged.seed")),
        ];
        let since = Instant::now();
        run("munged", &munged_args.iter().map(String::as_str).collect::<Vec<_>>())?;
        cluster.env_run("slurmctld", &[])?;
        cluster.env_run("slurmd", &[])?;
        cluster.wait_idle(since)?;
        Ok(cluster)
    }

    fn env(&self) -> [(&str, &str); 1] {
        [("SLURM_CONF", self.conf.as_str())]
    }

    fn env_run(&self, cmd: &str, args: &[&str]) -> Result<(), String> {
        run_env(cmd, args, &self.env())
    }

    fn out(&self, cmd: &str, args: &[&str]) -> Result<String, String> {
        output(cmd, args, &self.env())
    }

    /// The node idle, within 60 s of the daemons' start (`t0`).
    fn wait_idle(&self, t0: Instant) -> Result<(), String> {
        loop {
            let state = self.out("sinfo", &["-h", "-o", "%T"]).unwrap_or_default();
            if state.trim() == "idle" {
                eprintln!("xtask: one-node cluster up in {:.1} s", t0.elapsed().as_secs_f64());
                return Ok(());
            }
            if t0.elapsed() > Duration::from_secs(60) {
                return Err(format!("the node is '{}', not idle, 60 s after slurmd started: see {}/log/", state.trim(), self.dir.display()));
            }
            std::thread::sleep(Duration::from_millis(300));
        }
    }

    /// `sbatch --parsable`, with extra environment; the job id.
    fn sbatch(&self, args: &[&str], env: &[(&str, &str)]) -> Result<String, String> {
        eprintln!("xtask: $ sbatch {}", args.join(" "));
        let mut all = vec!["--parsable"];
        all.extend_from_slice(args);
        let env: Vec<(&str, &str)> = self.env().into_iter().chain(env.iter().copied()).collect();
        let id = output("sbatch", &all, &env)?;
        Ok(id.trim().split(';').next().unwrap_or_default().to_owned())
    }

    /// Each job (array tasks one by one) of `jobs`: its state and reason, ids as `7` or `7_2`.
    fn states(&self, jobs: &[&str]) -> Result<BTreeMap<String, (String, String)>, String> {
        let text = self.out("squeue", &["-h", "-r", "-t", "all", "-j", &jobs.join(","), "-o", "%i %T %r"])?;
        Ok(text
            .lines()
            .filter_map(|l| {
                let mut w = l.split_whitespace();
                Some((w.next()?.to_owned(), (w.next()?.to_owned(), w.next().unwrap_or("").to_owned())))
            })
            .collect())
    }

    /// Polls until `done` holds for the states of `jobs`, at most [`JOB_WAIT`].
    fn wait_for(&self, jobs: &[&str], what: &str, done: impl Fn(&BTreeMap<String, (String, String)>) -> bool) -> Result<BTreeMap<String, (String, String)>, String> {
        let t0 = Instant::now();
        loop {
            let s = self.states(jobs)?;
            if done(&s) {
                return Ok(s);
            }
            if t0.elapsed() > JOB_WAIT {
                return Err(format!("{what}: not reached within {} s; the jobs are {s:?} (logs in {}/log/)", JOB_WAIT.as_secs(), self.dir.display()));
            }
            std::thread::sleep(Duration::from_millis(500));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        // Jobs first (a job outlives slurmd otherwise), for at most 15 s; then the daemons.
        if let Ok(jobs) = self.out("squeue", &["-h", "-o", "%i"]) {
            let ids: Vec<&str> = jobs.split_whitespace().collect();
            if !ids.is_empty() {
                let mut args = vec!["--full"];
                args.extend(&ids);
                let _ = self.env_run("scancel", &args);
                let t0 = Instant::now();
                while t0.elapsed() < Duration::from_secs(15) && self.out("squeue", &["-h", "-o", "%i"]).is_ok_and(|s| !s.trim().is_empty()) {
                    std::thread::sleep(Duration::from_millis(300));
                }
            }
        }
        for d in DAEMONS.iter().rev() {
            stop(&Self::pid_file(&self.dir, d), d);
        }
    }
}

fn finished(state: &str) -> bool {
    !matches!(state, "PENDING" | "RUNNING" | "CONFIGURING" | "COMPLETING" | "SUSPENDED" | "REQUEUED" | "RESIZING")
}

fn all_completed(s: &BTreeMap<String, (String, String)>, n: usize) -> Result<(), String> {
    if s.len() == n && s.values().all(|(st, _)| st == "COMPLETED") {
        Ok(())
    } else {
        Err(format!("expected {n} completed jobs, got {s:?}"))
    }
}

/// Line-for-line equality of two JSONL files, naming the first differing line.
fn same_lines(what: &str, got: &Path, want: &Path) -> Result<(), String> {
    let (g, w) = (read(got)?, read(want)?);
    let (gl, wl): (Vec<&str>, Vec<&str>) = (g.lines().collect(), w.lines().collect());
    if let Some(k) = (0..gl.len().max(wl.len())).find(|&k| gl.get(k) != wl.get(k)) {
        return Err(format!(
            "{what}: '{}' differs from the unsharded '{}' at line {} ({} and {} lines)",
            got.display(),
            want.display(),
            k + 1,
            gl.len(),
            wl.len()
        ));
    }
    eprintln!("xtask: {what}: {} lines, equal to the unsharded search", gl.len());
    Ok(())
}

/// The test; `build_cck`: build target/release/cck first (false where the native tests have
/// just built it: a plain build of it after them compiles the crate again, with other features).
pub fn test(build_cck: bool) -> Result<(), String> {
    let t0 = Instant::now();
    if output("id", &["-u"], &[]).map(|u| u.trim() != "0").unwrap_or(true) {
        return Err("test-slurm starts slurmd, which runs the jobs and needs root: run it as root (in a container or VM)".into());
    }
    install()?;
    if build_cck {
        run("cargo", &["build", "--release", "--bin", "cck"])?;
    }
    let root = root();
    let cck = root.join("target/release/cck");
    if !cck.is_file() {
        return Err(format!("'{}' is missing: build it with `cargo build --release`", cck.display()));
    }
    let dir = root.join("target/slurm");
    let cluster = Cluster::start(&dir)?;
    let d = |s: &str| dir.join(s).display().to_string();

    // The reference: the same grid unsharded.
    let unsharded = dir.join("unsharded.jsonl");
    let mut args = vec!["search"];
    args.extend_from_slice(GRID);
    let out = unsharded.display().to_string();
    args.extend_from_slice(&["--out", &out]);
    run(&cck.display().to_string(), &args)?;

    let search_script = root.join("examples/slurm/search.sbatch").display().to_string();
    let merge_script = root.join("examples/slurm/merge.sbatch").display().to_string();
    let shards = SHARDS.to_string();
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get()).min(2).to_string();
    let submit = |cck: &str, array: &str, cpus: &str, merged: &str| -> Result<(String, String), String> {
        let (shard_dir, search_log, merge_log) = (d("shards"), d("log/search-%A_%a.log"), d("log/merge-%j.log"));
        let env = [("CCK", cck), ("CCK_SHARDS", shards.as_str()), ("CCK_DIR", &shard_dir)];
        let mut a = vec![array, "--cpus-per-task", cpus, "-o", &search_log, &search_script];
        a.extend_from_slice(GRID);
        let array_job = cluster.sbatch(&a, &env)?;
        let dep = format!("--dependency=afterok:{array_job}");
        let merge_job = cluster.sbatch(&[&dep, "-o", &merge_log, &merge_script, merged], &env)?;
        Ok((array_job, merge_job))
    };
    let cck_s = cck.display().to_string();

    // 1. The array and its merge.
    let merged = dir.join("merged.jsonl");
    let (a, m) = submit(&cck_s, "--array=0-3", &cpus, &merged.display().to_string())?;
    let s = cluster.wait_for(&[&a, &m], "the array and its merge", |s| s.len() == SHARDS + 1 && s.values().all(|(st, _)| finished(st)))?;
    all_completed(&s, SHARDS + 1)?;
    let log0 = read(&dir.join(format!("log/search-{a}_0.log")))?;
    if !log0.contains(&format!("shard 0/{SHARDS} on {cpus} thread")) {
        return Err(format!("the log of task 0 does not say it ran on --cpus-per-task = {cpus} threads:\n{log0}"));
    }
    same_lines("the merge job's file", &merged, &unsharded)?;

    // 2. Faults: task 2 cancelled while it runs (a wrapper holds it before cck starts), and
    // shard 1's file cut mid-row afterwards.
    std::fs::remove_dir_all(dir.join("shards")).map_err(|e| e.to_string())?;
    let slow = dir.join("slow-cck");
    write(&slow, &format!("#!/bin/sh\ncase \" $* \" in *\" --shard 2/{SHARDS} \"*) sleep 600;; esac\nexec '{}' \"$@\"\n", cck.display()))?;
    chmod(&slow, "755")?;
    let faulted = dir.join("faulted.jsonl");
    let (a2, m2) = submit(&slow.display().to_string(), "--array=0-3", "1", &faulted.display().to_string())?;
    let task2 = format!("{a2}_2");
    let others = [0, 1, 3].map(|k| format!("{a2}_{k}"));
    cluster.wait_for(&[&a2], "task 2 running, the others done", |s| {
        s.get(&task2).is_some_and(|t| t.0 == "RUNNING") && others.iter().all(|o| s.get(o).is_some_and(|t| t.0 == "COMPLETED"))
    })?;
    cluster.env_run("scancel", &[&task2])?;
    let s = cluster.wait_for(&[&a2, &m2], "task 2 cancelled, the merge held", |s| {
        s.get(&task2).is_some_and(|t| t.0 == "CANCELLED") && s.get(&m2).is_some_and(|t| t.0 == "PENDING" && t.1.contains("DependencyNeverSatisfied"))
    })?;
    eprintln!("xtask: task {task2} cancelled; the merge job {m2} waits: {:?}", s[&m2]);
    cluster.env_run("scancel", &[&m2])?;
    let shard = |k: usize| dir.join(format!("shards/shard-{k}-of-{SHARDS}.jsonl"));
    if shard(2).exists() || faulted.exists() {
        return Err("the cancelled task left a shard file, or the merge ran".into());
    }
    let text1 = read(&shard(1))?;
    let cut = (0..=text1.len() * 2 / 3).rev().find(|&k| text1.is_char_boundary(k)).unwrap_or(0);
    write(&shard(1), &text1[..cut])?;
    let files: Vec<String> = (0..SHARDS).filter(|&k| k != 2).map(|k| shard(k).display().to_string()).collect();
    let mut margs = vec!["search", "merge"];
    margs.extend(files.iter().map(String::as_str));
    let refused = d("refused.jsonl");
    margs.extend(["--out", &refused]);
    let o = Command::new(&cck).args(&margs).output().map_err(|e| e.to_string())?;
    let err = String::from_utf8_lossy(&o.stderr);
    let name1 = shard(1).display().to_string();
    if o.status.success() || !err.contains(&format!("'{name1}' is truncated")) {
        return Err(format!("cck search merge did not refuse the cut '{name1}' by name: {err}"));
    }
    eprintln!("xtask: the cut shard is refused: {}", err.trim());
    let kept = [0, 3].map(|k| std::fs::metadata(shard(k)).and_then(|m| m.modified()).map_err(|e| e.to_string()));
    // Resubmitted whole: shards 0 and 3 are complete and skipped, 1 and 2 run again.
    let (a3, m3) = submit(&cck_s, "--array=0-3", "1", &faulted.display().to_string())?;
    let s = cluster.wait_for(&[&a3, &m3], "the resubmitted array and its merge", |s| s.len() == SHARDS + 1 && s.values().all(|(st, _)| finished(st)))?;
    all_completed(&s, SHARDS + 1)?;
    for (k, before) in [0, 3].into_iter().zip(kept) {
        let log = read(&dir.join(format!("log/search-{a3}_{k}.log")))?;
        let now = std::fs::metadata(shard(k)).and_then(|m| m.modified()).map_err(|e| e.to_string())?;
        if !log.contains("skipped") || before? != now {
            return Err(format!("the complete shard {k} was not skipped on resubmission:\n{log}"));
        }
    }
    for k in [1, 2] {
        let log = read(&dir.join(format!("log/search-{a3}_{k}.log")))?;
        if log.contains("skipped") {
            return Err(format!("shard {k}, cut or cancelled, was skipped on resubmission:\n{log}"));
        }
    }
    same_lines("after the faults, the merge job's file", &faulted, &unsharded)?;
    drop(cluster);
    eprintln!("xtask: test-slurm passed in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}
