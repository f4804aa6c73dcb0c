//! Project tasks, the Rust convention (`cargo xtask …`, alias in .cargo/config.toml).
//!
//! - `cargo xtask test`  — every test: native (unit, reference, CLI, pipeline), the wasm build
//!   of the core, and whatever the browser layer adds. Installs what a fresh machine lacks.
//! - `cargo xtask serve` — builds the browser app and serves it on http://127.0.0.1:$PORT.
//! - `cargo xtask dist` — the static site in dist/ (the lab, the element, the book); `cargo
//!   xtask book` the book alone; `cargo xtask test-dist` dist/ tested as a plain server serves it.
//! - `cargo xtask test-slurm` — the job-array scripts of examples/slurm/ on a one-node Slurm
//!   cluster it starts on localhost (installs slurm-wlm and munge when missing; needs root).
//! - `cargo xtask fuzz [SECONDS]` — every fuzz target for SECONDS each (default 60).
//! - `cargo xtask bench-web` — the browser benchmarks (worker stage times, idle page, slider).
//! - `cargo xtask bench-baseline` — the native stage benches beside `bench/baseline.py` (numpy,
//!   scipy, scikit-learn in a virtual environment it makes), with the speed-ups.
//!
//! Only std, so that the task runner itself builds in seconds.

use std::process::ExitCode;

mod baseline;
mod dist;
mod exec;
mod fuzz;
mod serve;
mod server;
mod setup;
mod slurm;
mod web;

use exec::run;

fn test(args: &[String]) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    setup::wasm_target()?;
    // Native: unit tests, the reference reproductions, the CLI contract, benches compile.
    run("cargo", &["test", "--workspace", "--release", "--all-targets"])?;
    run("cargo", &["test", "--release", "--doc"])?;
    // The core is platform-free: it must build for the browser. The web steps build it with the
    // browser's profile (wasm-release) anyway, so the plain release check only runs without them.
    if args.iter().any(|a| a == "--no-web") {
        run("cargo", &["build", "--lib", "--release", "--target", "wasm32-unknown-unknown"])?;
        eprintln!("xtask: --no-web: skipping the browser tests");
    } else {
        // The browser layer: the app build, wasm-bindgen tests in headless Chromium, then the
        // end-to-end test (WebGPU and WebGL2).
        web::test(false)?;
        // dist/ as a plain static server serves it: the lab and every book page with a lab.
        dist::test()?;
    }
    // The cluster path: the examples/slurm/ job array on a one-node Slurm cluster, with the
    // cck that the native tests built.
    slurm::test(false)?;
    // Fuzzing of the untrusted-input parsers, bounded: 20 s a target (10 minutes in --long).
    let long = args.iter().any(|a| a == "--long");
    fuzz::fuzz(if long { 600 } else { 20 })?;
    if long {
        eprintln!("xtask: long mode: seed sweep of the fresh pipeline");
        run("cargo", &["test", "--release", "--test", "pipeline", "--", "--ignored"])?;
        if !args.iter().any(|a| a == "--no-web") {
            eprintln!("xtask: long mode: browser soak test");
            web::soak()?;
        }
    }
    eprintln!("xtask: all tests passed in {:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}

fn usage() -> String {
    "usage: cargo xtask <test [--long] [--no-web] | serve [--port PORT] | dist | book | test-dist | build-web | test-web | test-slurm | e2e | bench-web | bench-baseline | fuzz [SECONDS]>".into()
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.first().map(String::as_str) {
        Some("test") => test(&args[1..]),
        Some("serve") => serve::serve(&args[1..]),
        Some("test-web") => web::test(true),
        Some("test-slurm") => slurm::test(true),
        Some("e2e") => setup::browser().and_then(|b| web::build_tests().and_then(|()| web::e2e(&b))),
        Some("build-web") => web::build(),
        Some("dist") => dist::dist(),
        Some("book") => dist::book_only(),
        Some("test-dist") => dist::test(),
        Some("bench-web") => web::bench(),
        Some("bench-baseline") => baseline::bench(),
        Some("fuzz") => {
            let secs = args.get(1).map(|s| s.parse::<u32>().map_err(|_| format!("cargo xtask fuzz SECONDS: '{s}' is not a whole number"))).transpose();
            secs.and_then(|s| fuzz::fuzz(s.unwrap_or(60)))
        }
        _ => Err(usage()),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}
