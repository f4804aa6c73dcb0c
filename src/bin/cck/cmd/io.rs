//! What the commands read and write: files with a size limit, models, stdout, the progress
//! bar, and how a command fails (its message and exit status).

use cck_lab::model::Model;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::Path;

/// Reads a text file no larger than `limit` bytes: a huge or binary file gets a message, not an
/// out-of-memory abort.
fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read {what} '{}': {e}", path.display()))?.len();
    if len > limit {
        return Err(format!(
            "{what} '{}' is {:.1} MB; at most {} MB is allowed",
            path.display(),
            len as f64 / 1e6,
            limit / 1_000_000
        ));
    }
    std::fs::read_to_string(path).map_err(|e| format!("cannot read {what} '{}': {e}", path.display()))
}

/// A model is a few kB (M = 60: about 100 kB).
pub const MODEL_LIMIT: u64 = 64_000_000;

pub fn read_model(path: &Path) -> Result<Model, String> {
    let text = read_text(path, "model", MODEL_LIMIT)?;
    Model::from_json(&text).map_err(|e| format!("model '{}': {e}", path.display()))
}

pub fn check_model_tau(model: &Model, tau: f64) {
    if (model.tau - tau).abs() > 1e-9 * tau {
        eprintln!(
            "note: the model was built for T = {} s; the plant runs with --tau {} s",
            model.tau, tau
        );
    }
}

pub fn bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({eta})").unwrap().progress_chars("=> "),
    );
    pb.set_message(what.to_owned());
    pb
}

/// Why a command failed, and the exit status to give: 1 (an error), 130 (interrupted).
pub struct Failure {
    pub message: String,
    pub code: u8,
}

impl From<String> for Failure {
    fn from(message: String) -> Failure {
        Failure { message, code: 1 }
    }
}

impl From<&str> for Failure {
    fn from(message: &str) -> Failure {
        Failure { message: message.into(), code: 1 }
    }
}

/// Writes to stdout; a closed pipe (`cck … | head`) is not an error.
pub fn emit(text: &str) -> Result<(), String> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|_| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(format!("writing output: {e}")),
        _ => Ok(()),
    }
}
