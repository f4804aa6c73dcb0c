//! The browser layer's build and tests: tools a fresh machine lacks (Chromium + chromedriver from
//! apt, wasm-bindgen-cli pinned to the crate's wasm-bindgen, npm packages for wasm-opt and
//! playwright-core), the wasm build into web/pkg, the wasm-bindgen tests in headless Chromium
//! and the end-to-end test.

use crate::{root, run, run_env};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Must equal the `wasm-bindgen = "=…"` pin in Cargo.toml.
pub const WASM_BINDGEN: &str = "0.2.130";
const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

/// The authors' models the page offers as presets (copied from ../shared/reference/models).
pub const PRESETS: [&str; 6] = [
    "cartpole_tors_walls__tau_2_obs_3_eps_6_NOWALLS_NOSPRING.json",
    "cartpole_tors_walls__tau_2_obs_9_eps_1.1_0_wall_0_2_0.05.json",
    "cartpole_tors_walls__tau_2.0_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_tors_walls__DMDc_tau_2_obs_9_eps_1.1_-0.2_wall_0.2_2_0.05.json",
    "cartpole_walls__0theta_best_tau_2_obs_25_eps_2.1_-0.2_wall_0.2.json",
    "cartpole_walls__tau_2_obs_3_eps_6.json",
];

fn e2e_dir() -> PathBuf {
    root().join("tests").join("e2e")
}

fn node_bin(name: &str) -> PathBuf {
    e2e_dir().join("node_modules").join(".bin").join(name)
}

pub fn chromium() -> Result<(), String> {
    if Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists() {
        return Ok(());
    }
    run("apt-get", &["update"])?;
    run_env(
        "apt-get",
        &["install", "-y", "chromium", "chromium-driver"],
        &[("DEBIAN_FRONTEND", "noninteractive")],
    )
}

pub fn wasm_bindgen_cli() -> Result<(), String> {
    let ok = crate::setup::version_of("wasm-bindgen")
        .is_some_and(|v| v.trim().ends_with(WASM_BINDGEN))
        && crate::setup::version_of("wasm-bindgen-test-runner").is_some();
    if ok {
        return Ok(());
    }
    // Not --locked: the registry here lacks the locked webpki-roots (TOOLCHAIN.md §1).
    run("cargo", &["install", "wasm-bindgen-cli", "--version", WASM_BINDGEN])
}

/// `npm ci` in tests/e2e (playwright-core, binaryen for wasm-opt) unless already installed.
pub fn npm() -> Result<(), String> {
    if node_bin("wasm-opt").exists() && e2e_dir().join("node_modules/playwright-core").exists() {
        return Ok(());
    }
    let dir = e2e_dir();
    let dir = dir.to_str().ok_or("path is not UTF-8")?;
    run("npm", &["ci", "--prefix", dir, "--no-audit", "--no-fund"])
}

/// Cargo's target directory (CARGO_TARGET_DIR if set).
pub fn target_dir() -> PathBuf {
    match std::env::var_os("CARGO_TARGET_DIR") {
        Some(d) if !d.is_empty() => {
            let d = PathBuf::from(d);
            if d.is_absolute() { d } else { root().join(d) }
        }
        _ => root().join("target"),
    }
}

fn newer(a: &Path, b: &Path) -> bool {
    let m = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    match (m(a), m(b)) {
        (Some(a), Some(b)) => a > b,
        _ => true,
    }
}

/// Builds the wasm (profile wasm-release), runs wasm-bindgen (--target web) and wasm-opt -Oz
/// into web/pkg, and copies the preset models into web/models.
pub fn build() -> Result<(), String> {
    crate::setup::wasm_target()?;
    wasm_bindgen_cli()?;
    npm()?;
    run(
        "cargo",
        &["build", "--lib", "--profile", "wasm-release", "--target", "wasm32-unknown-unknown"],
    )?;
    let wasm = target_dir().join("wasm32-unknown-unknown/wasm-release/cck_lab.wasm");
    let pkg = root().join("web/pkg");
    let out = pkg.join("cck_lab_bg.wasm");
    if newer(&wasm, &out) {
        run(
            "wasm-bindgen",
            &[
                "--target",
                "web",
                "--no-typescript",
                "--out-dir",
                pkg.to_str().unwrap(),
                wasm.to_str().unwrap(),
            ],
        )?;
        let opt = node_bin("wasm-opt");
        let tmp = pkg.join("cck_lab_bg.opt.wasm");
        run(
            opt.to_str().unwrap(),
            &[
                "-Oz",
                "--enable-bulk-memory",
                "--enable-nontrapping-float-to-int",
                "--enable-sign-ext",
                "--enable-mutable-globals",
                "--enable-reference-types",
                "--enable-multivalue",
                "--enable-simd",
                out.to_str().unwrap(),
                "-o",
                tmp.to_str().unwrap(),
            ],
        )?;
        std::fs::rename(&tmp, &out).map_err(|e| format!("rename: {e}"))?;
    }
    copy_presets()?;
    let size = std::fs::metadata(&out).map(|m| m.len()).unwrap_or(0);
    eprintln!("xtask: web/pkg/cck_lab_bg.wasm is {size} bytes");
    Ok(())
}

fn copy_presets() -> Result<(), String> {
    let src = root().join("../shared/reference/models");
    let dst = root().join("web/models");
    std::fs::create_dir_all(&dst).map_err(|e| format!("mkdir web/models: {e}"))?;
    for f in PRESETS {
        let s = src.join(f);
        if s.exists() {
            // The reference files are read-only; a copy keeps that, so replace rather than overwrite.
            let _ = std::fs::remove_file(dst.join(f));
            std::fs::copy(&s, dst.join(f)).map_err(|e| format!("copy {f}: {e}"))?;
        } else if !dst.join(f).exists() {
            eprintln!("xtask: warning: preset {} is missing; the page will say so", s.display());
        }
    }
    Ok(())
}

/// The wasm-bindgen tests (src/web/tests.rs, lib tests) in headless Chromium with the WebGPU flags.
pub fn wasm_tests() -> Result<(), String> {
    let webdriver = root().join("webdriver.json");
    run_env(
        "cargo",
        &["test", "--profile", "wasm-test", "--target", "wasm32-unknown-unknown", "--lib"],
        &[
            ("CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER", "wasm-bindgen-test-runner"),
            ("CHROMEDRIVER", CHROMEDRIVER),
            ("WASM_BINDGEN_TEST_WEBDRIVER_JSON", webdriver.to_str().unwrap()),
            ("WASM_BINDGEN_TEST_TIMEOUT", "600"),
        ],
    )
}

/// The end-to-end test: serves web/ on a free port and drives real headless Chromium with
/// playwright-core, once with WebGPU and once with WebGL2.
pub fn e2e() -> Result<(), String> {
    let port = crate::serve::spawn_background(root().join("web"))?;
    let url = format!("http://127.0.0.1:{port}/");
    let artifacts = root().join("tests/artifacts");
    std::fs::create_dir_all(&artifacts).map_err(|e| e.to_string())?;
    for backend in ["webgpu", "webgl2"] {
        let status = Command::new("node")
            .arg(e2e_dir().join("e2e.mjs"))
            .env("BASE_URL", &url)
            .env("BACKEND", backend)
            .env("CHROMIUM", CHROMIUM)
            .env("ARTIFACTS", &artifacts)
            .current_dir(root())
            .status()
            .map_err(|e| format!("cannot start node: {e}"))?;
        if !status.success() {
            return Err(format!("the end-to-end test ({backend}) failed ({status})"));
        }
    }
    // The focused browser tests, once each (WebGPU): the page under stress and the search panel.
    for script in ["reliability.mjs", "search.mjs"] {
        node_script(script, &url, &artifacts, "webgpu")?;
    }
    Ok(())
}

/// The long browser checks (`cargo xtask test --long`): the soak test.
pub fn soak() -> Result<(), String> {
    build()?;
    let port = crate::serve::spawn_background(root().join("web"))?;
    let url = format!("http://127.0.0.1:{port}/");
    let artifacts = root().join("tests/artifacts");
    std::fs::create_dir_all(&artifacts).map_err(|e| e.to_string())?;
    node_script("soak.mjs", &url, &artifacts, "webgpu")
}

/// The browser benchmarks (`cargo xtask bench-web`, not part of the tests): the worker's stage
/// times (`bench-stages.mjs`), what the idle page costs the machine (`bench-idle.mjs`) and how
/// the model follows a dragged slider (`bench-slider.mjs`), the k-means split with the
/// helper worker against one worker (`bench-split.mjs`) and how soon a first visit has its
/// first model (`bench-load.mjs`), against the page served on a free port. `node tests/e2e/bench-node.mjs` times the wasm core alone.
pub fn bench() -> Result<(), String> {
    chromium()?;
    build()?;
    let port = crate::serve::spawn_background(root().join("web"))?;
    let url = format!("http://127.0.0.1:{port}/");
    let artifacts = root().join("tests/artifacts");
    std::fs::create_dir_all(&artifacts).map_err(|e| e.to_string())?;
    for script in ["bench-stages.mjs", "bench-idle.mjs", "bench-slider.mjs", "bench-split.mjs", "bench-load.mjs"] {
        node_script(script, &url, &artifacts, "webgpu")?;
    }
    Ok(())
}

/// Runs tests/e2e/SCRIPT with node against the served page, if the script exists.
fn node_script(script: &str, url: &str, artifacts: &Path, backend: &str) -> Result<(), String> {
    let path = e2e_dir().join(script);
    if !path.exists() {
        return Ok(());
    }
    let run = || {
        eprintln!("xtask: $ node tests/e2e/{script} ({backend})");
        Command::new("node")
            .arg(&path)
            .env("BASE_URL", url)
            .env("BACKEND", backend)
            .env("CHROMIUM", CHROMIUM)
            .env("ARTIFACTS", artifacts)
            .current_dir(root())
            .status()
            .map_err(|e| format!("cannot start node: {e}"))
    };
    let mut status = run()?;
    // Exit code 75 (`STALL_EXIT` in reliability.mjs): the page stopped answering, with the
    // browser idle; not a failed check. Once more, in a fresh browser.
    if status.code() == Some(STALL_EXIT) {
        eprintln!("xtask: tests/e2e/{script}: the headless browser stopped answering; running it once more");
        status = run()?;
    }
    if status.success() {
        Ok(())
    } else {
        Err(format!("tests/e2e/{script} failed ({status})"))
    }
}

/// The exit code of a browser test whose page stopped answering (see `node_script`).
const STALL_EXIT: i32 = 75;

/// Every browser-side step of `cargo xtask test`.
pub fn test() -> Result<(), String> {
    chromium()?;
    build()?;
    wasm_tests()?;
    e2e()
}
