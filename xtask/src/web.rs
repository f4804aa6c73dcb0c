//! The browser layer's build and tests: the tools they need (Chromium and ChromeDriver,
//! wasm-bindgen-cli pinned to the crate's wasm-bindgen, npm packages for wasm-opt and
//! playwright-core; see `setup`), the wasm build into web/pkg (the page's, or with the core's
//! test hooks for the end-to-end tests), the Node unit tests of the page's DOM-free JavaScript,
//! the wasm-bindgen tests in headless Chromium and the end-to-end tests.

use crate::setup::Browser;
use crate::exec::{root, run, run_env};
use std::path::{Path, PathBuf};
use std::process::Command;

/// Must equal the `wasm-bindgen = "=…"` pin in Cargo.toml.
pub const WASM_BINDGEN: &str = "0.2.130";

fn e2e_dir() -> PathBuf {
    root().join("tests").join("e2e")
}

fn node_bin(name: &str) -> PathBuf {
    e2e_dir().join("node_modules").join(".bin").join(name)
}

/// wasm-bindgen-cli at the version Cargo.toml pins (its test runner comes with it).
pub fn wasm_bindgen_cli() -> Result<(), String> {
    let ok = crate::setup::version_of("wasm-bindgen").is_some_and(|v| v.trim().ends_with(WASM_BINDGEN))
        && crate::setup::version_of("wasm-bindgen-test-runner").is_some();
    // Not --locked: its lock file names a webpki-roots release that crates.io mirrors may lack.
    crate::setup::cargo_install("wasm-bindgen-cli", WASM_BINDGEN, ok)
}

/// `npm ci` in tests/e2e (playwright-core, binaryen for wasm-opt) unless already installed.
pub fn npm() -> Result<(), String> {
    if node_bin("wasm-opt").exists() && e2e_dir().join("node_modules/playwright-core").exists() {
        return Ok(());
    }
    crate::setup::node()?;
    crate::setup::announce(
        "the browser tests' npm packages (playwright-core, binaryen for wasm-opt)",
        "npm ci --prefix tests/e2e (versions from tests/e2e/package-lock.json)",
    );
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

/// Builds the page's wasm (profile wasm-release), runs wasm-bindgen (--target web) and wasm-opt
/// -Oz into web/pkg, and copies the preset models into web/models.
pub fn build() -> Result<(), String> {
    build_with(false)
}

/// [`build`] with the core's test hooks (feature `test-hooks`), for the end-to-end tests.
pub fn build_tests() -> Result<(), String> {
    build_with(true)
}

fn build_with(test_hooks: bool) -> Result<(), String> {
    crate::setup::wasm_target()?;
    wasm_bindgen_cli()?;
    npm()?;
    let mut args = vec!["build", "--lib", "--profile", "wasm-release", "--target", "wasm32-unknown-unknown"];
    if test_hooks {
        args.extend(["--features", "test-hooks"]);
    }
    run("cargo", &args)?;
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

/// Copies the authors' models (`reference/models/*.json`) into web/models, where the page
/// loads its presets from.
fn copy_presets() -> Result<(), String> {
    let src = root().join("reference/models");
    let dst = root().join("web/models");
    std::fs::create_dir_all(&dst).map_err(|e| format!("mkdir web/models: {e}"))?;
    let entries = std::fs::read_dir(&src).map_err(|e| format!("cannot read {}: {e}", src.display()))?;
    let mut copied = 0;
    for entry in entries {
        let path = entry.map_err(|e| e.to_string())?.path();
        if path.extension().is_some_and(|e| e == "json") {
            let name = path.file_name().unwrap();
            // Replace rather than overwrite: a read-only copy stays replaceable.
            let _ = std::fs::remove_file(dst.join(name));
            std::fs::copy(&path, dst.join(name)).map_err(|e| format!("copy {}: {e}", path.display()))?;
            copied += 1;
        }
    }
    if copied == 0 {
        return Err(format!("no model files in {}: the page's presets need them", src.display()));
    }
    Ok(())
}

/// webdriver.json (the repository's, for `wasm-pack test`) with the browser's binary, in the
/// target directory.
fn webdriver_json(b: &Browser) -> Result<PathBuf, String> {
    let text = std::fs::read_to_string(root().join("webdriver.json")).map_err(|e| format!("webdriver.json: {e}"))?;
    let chromium = b.chromium.to_str().ok_or("the Chromium path is not UTF-8")?;
    let text = text.replace("\"/usr/bin/chromium\"", &format!("{chromium:?}"));
    let path = target_dir().join("xtask-webdriver.json");
    std::fs::create_dir_all(target_dir()).map_err(|e| e.to_string())?;
    std::fs::write(&path, text).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(path)
}

/// The wasm-bindgen tests (src/web/tests.rs, lib tests) in headless Chromium with the WebGPU flags.
pub fn wasm_tests(b: &Browser) -> Result<(), String> {
    let webdriver = webdriver_json(b)?;
    run_env(
        "cargo",
        &["test", "--profile", "wasm-test", "--target", "wasm32-unknown-unknown", "--lib"],
        &[
            ("CARGO_TARGET_WASM32_UNKNOWN_UNKNOWN_RUNNER", "wasm-bindgen-test-runner"),
            ("CHROMEDRIVER", b.chromedriver.to_str().ok_or("the ChromeDriver path is not UTF-8")?),
            ("WASM_BINDGEN_TEST_WEBDRIVER_JSON", webdriver.to_str().unwrap()),
            ("WASM_BINDGEN_TEST_TIMEOUT", "600"),
        ],
    )
}

/// Serves web/ on a free port; returns its URL and the artifacts folder for screenshots.
fn serve_web() -> Result<(String, PathBuf), String> {
    let port = crate::server::spawn_background(root().join("web"))?;
    let artifacts = root().join("tests/artifacts");
    std::fs::create_dir_all(&artifacts).map_err(|e| e.to_string())?;
    Ok((format!("http://127.0.0.1:{port}/"), artifacts))
}

/// The end-to-end test: serves web/ on a free port and drives real headless Chromium with
/// playwright-core, once with WebGPU and once with WebGL2: the lab (e2e.mjs), the scene
/// (scene.mjs), the control laws (mpc.mjs), the page's layout and themes (shell.mjs) and what
/// the lab tells (truth.mjs); then the focused browser tests, once each (WebGPU): the page under
/// stress and the search panel.
pub fn e2e(b: &Browser) -> Result<(), String> {
    let (url, artifacts) = serve_web()?;
    for backend in ["webgpu", "webgl2"] {
        for script in ["e2e.mjs", "scene.mjs", "mpc.mjs", "shell.mjs", "truth.mjs"] {
            node_script(b, script, &url, &artifacts, backend)?;
        }
    }
    for script in ["reliability.mjs", "search.mjs"] {
        node_script(b, script, &url, &artifacts, "webgpu")?;
    }
    Ok(())
}

/// The long browser checks (`cargo xtask test --long`): the soak test.
pub fn soak() -> Result<(), String> {
    let b = crate::setup::browser()?;
    build_tests()?;
    let (url, artifacts) = serve_web()?;
    node_script(&b, "soak.mjs", &url, &artifacts, "webgpu")
}

/// The browser benchmarks (`cargo xtask bench-web`, not part of the tests): the worker's stage
/// times (`bench-stages.mjs`), what the idle page costs (`bench-idle.mjs`), how the model follows
/// a dragged slider (`bench-slider.mjs`), the k-means split with the helper worker against one
/// worker (`bench-split.mjs`) and how soon a first visit has its first model (`bench-load.mjs`),
/// against the page served on a free port. `node tests/e2e/bench-node.mjs` times the wasm core
/// alone.
pub fn bench() -> Result<(), String> {
    let b = crate::setup::browser()?;
    build()?;
    let (url, artifacts) = serve_web()?;
    for script in ["bench-stages.mjs", "bench-idle.mjs", "bench-slider.mjs", "bench-split.mjs", "bench-load.mjs"] {
        node_script(&b, script, &url, &artifacts, "webgpu")?;
    }
    Ok(())
}

/// Runs tests/e2e/SCRIPT with node against the served page.
fn node_script(b: &Browser, script: &str, url: &str, artifacts: &Path, backend: &str) -> Result<(), String> {
    let path = e2e_dir().join(script);
    let run = || {
        eprintln!("xtask: $ node tests/e2e/{script} ({backend})");
        Command::new("node")
            .arg(&path)
            .env("BASE_URL", url)
            .env("BACKEND", backend)
            .env("CHROMIUM", &b.chromium)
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
        Err(format!("tests/e2e/{script} ({backend}) failed ({status})"))
    }
}

/// The exit code of a browser test whose page stopped answering (see `node_script`).
const STALL_EXIT: i32 = 75;

/// The page's DOM-free JavaScript (the retrain scheduler, the worker protocol's builders, the
/// import graph) in Node: tests/e2e/unit.
pub fn unit() -> Result<(), String> {
    crate::setup::node()?;
    run("node", &["--test", "tests/e2e/unit/"])
}

/// The page's control laws against the `cck` command on the same model and starts
/// (tests/e2e/cli-wasm.mjs: the wasm core in Node, no browser). `build_cck`: build
/// target/release/cck first (false where the native tests have just built it).
pub fn cli_wasm(build_cck: bool) -> Result<(), String> {
    if build_cck {
        run("cargo", &["build", "--release", "--bin", "cck"])?;
    }
    let cck = target_dir().join("release/cck");
    if !cck.is_file() {
        return Err(format!("'{}' is missing: build it with `cargo build --release`", cck.display()));
    }
    let cck = cck.to_str().ok_or("the target folder's path is not UTF-8")?;
    run_env("node", &["tests/e2e/cli-wasm.mjs"], &[("CCK", cck)])
}

/// Every browser-side step of `cargo xtask test` (`build_cck`: as [`cli_wasm`]).
pub fn test(build_cck: bool) -> Result<(), String> {
    unit()?;
    let b = crate::setup::browser()?;
    build_tests()?;
    cli_wasm(build_cck)?;
    wasm_tests(&b)?;
    e2e(&b)
}
