//! The shard files of `cck search` on disk: written whole, checked before a shard is skipped,
//! merged ([`cck_lab::search::shards`] reads and checks them).

use cck_lab::search::Grid;
use std::path::{Path, PathBuf};

/// Whether `out` already holds every row of shard `i/n` of `grid` (`--skip-complete`); says so,
/// or why the shard runs again.
pub fn complete(out: &Path, grid: &Grid, (i, n): (usize, usize), indices: &[usize]) -> bool {
    let Ok(text) = std::fs::read_to_string(out) else { return false };
    match cck_lab::search::shards::holds(&out.display().to_string(), &text, grid, indices) {
        Ok(()) => {
            eprintln!("'{}' already holds shard {i}/{n} ({} rows): skipped", out.display(), indices.len());
            true
        }
        Err(why) => {
            eprintln!("{why}: running shard {i}/{n} again");
            false
        }
    }
}

/// Writes `--out`. A file is written whole, then renamed into place: a job killed mid-write
/// leaves no `--out` that looks finished. Anything else (/dev/stdout, a pipe) is written directly.
pub fn write(out: &Path, text: &str) -> Result<(), String> {
    let cannot = |e: std::io::Error| format!("cannot write --out '{}': {e}", out.display());
    if out.exists() && !out.is_file() {
        return std::fs::write(out, text).map_err(cannot);
    }
    let partial = PathBuf::from(format!("{}.partial", out.display()));
    std::fs::write(&partial, text).map_err(|e| format!("cannot write '{}' (for --out): {e}", partial.display()))?;
    std::fs::rename(&partial, out).map_err(cannot)
}

/// `cck search merge`: lines ordered by their grid `index`, a repeated index kept once; a
/// truncated or incomplete shard file is refused by name.
pub fn merge(files: &[PathBuf], out: &Path) -> Result<(), String> {
    let texts = files
        .iter()
        .map(|f| std::fs::read_to_string(f).map(|t| (f.display().to_string(), t)).map_err(|e| format!("cannot read '{}': {e}", f.display())))
        .collect::<Result<Vec<_>, _>>()?;
    let m = cck_lab::search::shards::merge(&texts)?;
    std::fs::write(out, &m.text).map_err(|e| format!("cannot write --out '{}': {e}", out.display()))?;
    let gaps = if m.gaps > 0 { format!("; {} indices in that range are missing", m.gaps) } else { String::new() };
    eprintln!("merged {} rows from {} files → {}{gaps}", m.rows, files.len(), out.display());
    Ok(())
}
