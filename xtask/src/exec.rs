//! How the tasks run commands: in the repository root, echoed first, failing with the command
//! and its status.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root (the folder above xtask/).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Runs a command in the repository root, echoing it; Err if it fails.
pub fn run(cmd: &str, args: &[&str]) -> Result<(), String> {
    run_env(cmd, args, &[])
}

/// [`run`] with extra environment variables.
pub fn run_env(cmd: &str, args: &[&str], env: &[(&str, &str)]) -> Result<(), String> {
    eprintln!("xtask: $ {cmd} {}", args.join(" "));
    let status = Command::new(cmd)
        .args(args)
        .envs(env.iter().copied())
        .current_dir(root())
        .status()
        .map_err(|e| format!("cannot start '{cmd}': {e}"))?;
    if status.success() {
        Ok(())
    } else {
        Err(format!("'{cmd} {}' failed ({status})", args.join(" ")))
    }
}
