//! Installs what the tasks need and the machine lacks, and nothing else: each tool is checked
//! first, and a missing one is named, with the command that installs it, before that command
//! runs. Where the command cannot run (no apt-get, not root, no npm) the task stops with a message
//! saying what to install by hand.

use crate::exec::run;
use std::path::{Path, PathBuf};
use std::process::Command;

fn output_of(cmd: &str, args: &[&str]) -> Option<String> {
    let out = Command::new(cmd).args(args).output().ok()?;
    out.status.success().then(|| String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Whether a command answers `--version`, and what it says.
pub fn version_of(cmd: &str) -> Option<String> {
    output_of(cmd, &["--version"])
}

/// Says what is missing and how it is installed, before installing it.
pub fn announce(what: &str, how: &str) {
    eprintln!("xtask: {what} is missing; installing it: {how}");
}

fn is_root() -> bool {
    output_of("id", &["-u"]).is_some_and(|u| u.trim() == "0")
}

/// `apt-get install` of Debian packages, as root; otherwise an error that names them.
pub fn apt_install(what: &str, packages: &[&str], otherwise: &str) -> Result<(), String> {
    let list = packages.join(" ");
    if version_of("apt-get").is_none() {
        return Err(format!(
            "{what} is missing and this system has no apt-get to install it: install {otherwise}, then run the task again"
        ));
    }
    if !is_root() {
        return Err(format!(
            "{what} is missing: install it with `sudo apt-get install -y {list}` (the task does not ask for root itself), \
             or install {otherwise}, then run the task again"
        ));
    }
    announce(what, &format!("apt-get install -y {list}"));
    run("apt-get", &["update", "-q"])?;
    let mut args = vec!["install", "-y", "-q", "--no-install-recommends"];
    args.extend_from_slice(packages);
    crate::exec::run_env("apt-get", &args, &[("DEBIAN_FRONTEND", "noninteractive")])
}

/// `cargo install NAME --version VERSION` unless `check` already holds.
pub fn cargo_install(name: &str, version: &str, installed: bool) -> Result<(), String> {
    cargo_install_with(name, version, installed, &[])
}

/// [`cargo_install`] with more `cargo install` arguments (features, profile).
pub fn cargo_install_with(name: &str, version: &str, installed: bool, extra: &[&str]) -> Result<(), String> {
    if installed {
        return Ok(());
    }
    let mut args = vec!["install", name, "--version", version];
    args.extend_from_slice(extra);
    announce(&format!("{name} {version}"), &format!("cargo {}", args.join(" ")));
    run("cargo", &args)
}

/// `rustup target add wasm32-unknown-unknown` unless it is installed.
pub fn wasm_target() -> Result<(), String> {
    let installed = output_of("rustup", &["target", "list", "--installed"]);
    match installed {
        Some(list) if list.contains("wasm32-unknown-unknown") => Ok(()),
        Some(_) => {
            announce("the wasm32-unknown-unknown target", "rustup target add wasm32-unknown-unknown");
            run("rustup", &["target", "add", "wasm32-unknown-unknown"])
        }
        // Not rustup: a toolchain that has the target builds anyway; one without says so itself.
        None => Ok(()),
    }
}

/// The headless browser the tests drive: Chromium and its WebDriver.
pub struct Browser {
    pub chromium: PathBuf,
    pub chromedriver: PathBuf,
}

/// Chromium and ChromeDriver: `$CHROMIUM` and `$CHROMEDRIVER` where set, else Debian's
/// /usr/bin/chromium and /usr/bin/chromedriver (installed from apt when missing).
pub fn browser() -> Result<Browser, String> {
    let from_env = |var: &str, default: &str| std::env::var_os(var).map(PathBuf::from).unwrap_or_else(|| PathBuf::from(default));
    let b = Browser { chromium: from_env("CHROMIUM", "/usr/bin/chromium"), chromedriver: from_env("CHROMEDRIVER", "/usr/bin/chromedriver") };
    let present = |p: &Path| p.is_file();
    if present(&b.chromium) && present(&b.chromedriver) {
        return Ok(b);
    }
    if std::env::var_os("CHROMIUM").is_some() || std::env::var_os("CHROMEDRIVER").is_some() {
        return Err(format!(
            "CHROMIUM={} or CHROMEDRIVER={} does not name a file: point both at a Chromium (or Chrome) and its matching ChromeDriver",
            b.chromium.display(),
            b.chromedriver.display()
        ));
    }
    apt_install(
        "Chromium with ChromeDriver (the browser tests' headless browser)",
        &["chromium", "chromium-driver"],
        "Chromium or Chrome and the matching ChromeDriver and set CHROMIUM=/path/to/chromium CHROMEDRIVER=/path/to/chromedriver",
    )?;
    Ok(b)
}

/// Node.js and npm, which the browser tests and wasm-opt run on.
pub fn node() -> Result<(), String> {
    if version_of("node").is_some() && version_of("npm").is_some() {
        return Ok(());
    }
    apt_install("Node.js with npm", &["nodejs", "npm"], "Node.js 18 or newer with npm (https://nodejs.org)")
}
