//! Fuzzing of the parsers of untrusted input, for a bounded time: the model-file and pairs-CSV
//! parsers with cargo-fuzz (libFuzzer), and the page's URL-query parser (JavaScript) with the
//! mutational fuzzer in fuzz/url_query.mjs. The seed corpus lives in fuzz/corpus/<target>; what a
//! run adds goes to target/fuzz-corpus/<target> (kept between local runs, never committed).

use crate::exec::{root, run, run_env};

/// Pinned so that a fresh machine gets the version this was tried with.
const CARGO_FUZZ: &str = "0.13.1";
/// The libFuzzer targets (fuzz/fuzz_targets/*.rs).
pub const TARGETS: [&str; 2] = ["model_json", "pairs_csv"];

fn cargo_fuzz() -> Result<(), String> {
    let ok = crate::setup::version_of("cargo-fuzz").is_some_and(|v| v.contains(CARGO_FUZZ));
    crate::setup::cargo_install("cargo-fuzz", CARGO_FUZZ, ok)
}

/// Runs every fuzz target for `seconds` each; Err (with the crashing input's path in the
/// output) if any finds a failure.
pub fn fuzz(seconds: u32) -> Result<(), String> {
    cargo_fuzz()?;
    // libFuzzer's instrumentation flags are unstable rustc options: RUSTC_BOOTSTRAP lets the
    // stable toolchain accept them (no nightly toolchain needed). No sanitizer: the core is
    // safe Rust, and ASan would double the build time of a CI step that starts from nothing.
    let env = [("RUSTC_BOOTSTRAP", "1")];
    let fuzz_dir = root().join("fuzz");
    let fuzz_dir = fuzz_dir.to_str().ok_or("path is not UTF-8")?;
    run_env("cargo", &["fuzz", "build", "--fuzz-dir", fuzz_dir, "-O", "-s", "none"], &env)?;
    let time = format!("-max_total_time={seconds}");
    for t in TARGETS {
        let work = root().join("target/fuzz-corpus").join(t);
        std::fs::create_dir_all(&work).map_err(|e| format!("mkdir {}: {e}", work.display()))?;
        let seeds = root().join("fuzz/corpus").join(t);
        run_env(
            "cargo",
            &[
                "fuzz", "run", "--fuzz-dir", fuzz_dir, "-O", "-s", "none", t,
                work.to_str().unwrap(), seeds.to_str().unwrap(), "--",
                &time, "-max_len=16384", "-print_final_stats=1",
            ],
            &env,
        )
        .map_err(|e| format!("fuzz target {t} found a failure (input under fuzz/artifacts/{t}/): {e}"))?;
    }
    run("node", &["fuzz/url_query.mjs", &seconds.to_string(), "1"])
        .map_err(|e| format!("fuzz target url_query found a failure (input under fuzz/artifacts/url_query/): {e}"))
}
