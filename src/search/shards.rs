//! Shard files of a search (docs/method.md §12): reading them back, checking that one holds its
//! whole shard (a resubmitted job array skips those), and merging them into the unsharded file.
//!
//! Every row carries `grid_points`, the size of its grid, which does not depend on the shard: a
//! merge then knows how many rows it must end with, and a shard file cut at a line boundary (not
//! only one cut mid-row) is found and named.

use super::Grid;
use serde_json::Value;

/// One row of a shard file: its grid index, its grid's size (absent in files written before rows
/// carried it) and the line as written, which the merge copies unchanged.
#[derive(Clone, Debug, PartialEq)]
pub struct ShardRow<'a> {
    pub index: usize,
    pub grid_points: Option<usize>,
    pub line: &'a str,
}

fn rerun(name: &str) -> String {
    format!("run the search of '{name}' again (the same --shard and --out)")
}

/// The rows of a shard file, `name` naming it in messages. A last line that is not a whole row
/// and has no line end is a truncated file (its writer stopped mid-row).
pub fn read<'a>(name: &str, text: &'a str) -> Result<Vec<ShardRow<'a>>, String> {
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let mut rows = Vec::new();
    for (k, raw) in lines.iter().enumerate() {
        let line = raw.trim_end_matches(['\n', '\r']);
        if line.trim().is_empty() {
            continue;
        }
        let last_cut = k + 1 == lines.len() && !raw.ends_with('\n');
        let v: Value = match serde_json::from_str(line) {
            Ok(v) => v,
            Err(_) if last_cut => {
                return Err(format!("'{name}' is truncated: its last line (line {}) stops mid-row, after {} whole row{}", k + 1, rows.len(), if rows.len() == 1 { "" } else { "s" }))
            }
            Err(e) => return Err(format!("'{name}' line {}: not a search row ({e})", k + 1)),
        };
        let index = v["index"].as_u64().ok_or_else(|| format!("'{name}' line {}: no grid \"index\"", k + 1))? as usize;
        let grid_points = match &v["grid_points"] {
            Value::Null => None,
            g => Some(g.as_u64().ok_or_else(|| format!("'{name}' line {}: \"grid_points\" is {g}, not a count", k + 1))? as usize),
        };
        if let Some(n) = grid_points.filter(|&n| index >= n) {
            return Err(format!("'{name}' line {}: grid index {index} is outside its grid of {n} points", k + 1));
        }
        rows.push(ShardRow { index, grid_points, line });
    }
    Ok(rows)
}

/// Whether `text` holds exactly the rows `cck search` writes for `indices` of `grid`: each index
/// once, in order, with that point's T, M, ε, seed, the grid's scenario, N, method, size and
/// trial count. Err says what is wrong, for a message before the shard is run again.
pub fn holds(name: &str, text: &str, grid: &Grid, indices: &[usize]) -> Result<(), String> {
    let rows = read(name, text)?;
    if rows.len() != indices.len() {
        return Err(format!("'{name}' holds {} of the shard's {} rows", rows.len(), indices.len()));
    }
    for (r, &i) in rows.iter().zip(indices) {
        let v: Value = serde_json::from_str(r.line).map_err(|e| e.to_string())?;
        let p = grid.point(i);
        let want = [
            ("index", Value::from(i)),
            ("grid_points", Value::from(grid.len())),
            ("tau", Value::from(p.tau)),
            ("observables", Value::from(p.observables)),
            ("dilation", Value::from(p.dilation)),
            ("seed", Value::from(p.seed)),
            ("scenario", serde_json::to_value(grid.scenario).map_err(|e| e.to_string())?),
            ("samples", Value::from(grid.samples)),
            ("method", serde_json::to_value(grid.method).map_err(|e| e.to_string())?),
        ];
        if let Some((key, w)) = want.iter().find(|(key, w)| v[*key] != *w) {
            return Err(format!("'{name}' row {} has {key} = {}, this shard's has {w}", r.index, v[*key]));
        }
        let trials = v["metrics"]["trials"].as_u64().unwrap_or(0) as usize;
        if v["lqr_ok"] == Value::Bool(true) && trials != grid.trials {
            return Err(format!("'{name}' row {} was scored on {trials} trials, this search on {}", r.index, grid.trials));
        }
    }
    Ok(())
}

/// The merged file and what the merge found.
#[derive(Clone, Debug, PartialEq)]
pub struct Merged {
    /// One line per grid index, in index order, as the shards wrote them.
    pub text: String,
    pub rows: usize,
    /// Indices between the first and the last that no file holds (only for rows without
    /// `grid_points`, where the grid's size is unknown; otherwise a gap is an error).
    pub gaps: usize,
}

/// Merges shard files given as (name, text): rows ordered by grid index, a repeated index kept
/// once. Refused, naming the file: one truncated mid-row, one with no rows, and (when the rows
/// carry `grid_points`) one that holds fewer rows than its shard of the `--shard i/n` scheme
/// (every n-th index from i), rows of grids of different sizes, and indices that no file holds.
pub fn merge(files: &[(String, String)]) -> Result<Merged, String> {
    let mut read_files = Vec::with_capacity(files.len());
    for (name, text) in files {
        let rows = read(name, text).map_err(|e| if e.contains("is truncated") { format!("{e}; {}", rerun(name)) } else { e })?;
        if rows.is_empty() {
            return Err(format!("'{name}' holds no rows: its shard never finished or the file was emptied; {}", rerun(name)));
        }
        read_files.push((name.as_str(), rows));
    }
    let mut sizes = read_files.iter().flat_map(|(name, rows)| rows.iter().map(move |r| (*name, r.grid_points)));
    let first_size = sizes.next().and_then(|(name, g)| g.map(|g| (name, g)));
    let size = match first_size {
        Some((a, n)) => {
            if let Some((b, m)) = sizes.find(|(_, g)| *g != Some(n)) {
                return Err(match m {
                    Some(m) => format!("'{a}' is from a grid of {n} points and '{b}' from one of {m}: merge the shards of one search"),
                    None => format!("'{b}' has rows without \"grid_points\" and '{a}' rows with: merge the shards of one search"),
                });
            }
            Some(n)
        }
        None => {
            if let Some((b, _)) = sizes.find(|(_, g)| g.is_some()) {
                let a = read_files[0].0;
                return Err(format!("'{a}' has rows without \"grid_points\" and '{b}' rows with: merge the shards of one search"));
            }
            None
        }
    };
    if let Some(size) = size {
        check_complete(&read_files, size)?;
    }
    let mut rows: Vec<(usize, &str)> = read_files.iter().flat_map(|(_, rows)| rows.iter().map(|r| (r.index, r.line))).collect();
    rows.sort_by_key(|r| r.0);
    rows.dedup_by_key(|r| r.0);
    let gaps = match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => b.0 + 1 - a.0 - rows.len(),
        _ => 0,
    };
    let mut text = String::new();
    for (_, l) in &rows {
        text.push_str(l);
        text.push('\n');
    }
    Ok(Merged { text, rows: rows.len(), gaps })
}

/// The indices i, i + n, … below `size`: how many rows shard i/n has.
fn shard_rows(i: usize, n: usize, size: usize) -> usize {
    if i < size {
        (size - i - 1) / n + 1
    } else {
        0
    }
}

/// Every index of a grid of `size` points in some file, and each file of the i/n scheme whole.
/// Work in proportion to the rows, not to `size` (which a file states).
fn check_complete(files: &[(&str, Vec<ShardRow>)], size: usize) -> Result<(), String> {
    // n of the i/n scheme: the common stride of the files that hold two rows or more. Without
    // one (no such file, or files of several n) no file is judged on its own.
    let strides: Vec<usize> = files.iter().filter(|(_, r)| r.len() >= 2).map(|(_, r)| r[1].index.saturating_sub(r[0].index)).collect();
    let n = match strides.first() {
        Some(&s) if s > 0 && strides.iter().all(|&t| t == s) => Some(s),
        _ => None,
    };
    let mut problems = Vec::new();
    for (name, rows) in files {
        let Some(n) = n else { break };
        let i = rows[0].index;
        let of_scheme = i < n && rows.iter().enumerate().all(|(k, r)| r.index == i + k * n);
        let want = shard_rows(i, n, size);
        if of_scheme && rows.len() < want {
            problems.push(format!(
                "'{name}' is incomplete: it holds {} of the {want} rows of shard {i}/{n} (the file was cut or its job stopped early); {}",
                rows.len(),
                rerun(name)
            ));
        }
    }
    let seen: std::collections::BTreeSet<usize> = files.iter().flat_map(|(_, rows)| rows.iter().map(|r| r.index)).collect();
    if problems.is_empty() && seen.len() < size {
        let list = |v: &[usize], more: bool| v.iter().map(|k| k.to_string()).collect::<Vec<_>>().join(", ") + if more { ", …" } else { "" };
        // The first few missing indices: among the first seen + 8 there are 8 (or all).
        let missing: Vec<usize> = (0..size).filter(|k| !seen.contains(k)).take(8).collect();
        let count = size - seen.len();
        let whose = match n {
            Some(n) => {
                // A shard misses rows when it holds fewer than its share. One that holds its
                // share has a row, so the first 9 short ones lie within the first seen + 9.
                let mut held: std::collections::BTreeMap<usize, usize> = std::collections::BTreeMap::new();
                for k in &seen {
                    *held.entry(k % n).or_default() += 1;
                }
                let mut shards = (0..n).filter(|r| held.get(r).copied().unwrap_or(0) < shard_rows(*r, n, size));
                let first: Vec<usize> = shards.by_ref().take(8).collect();
                let more = shards.next().is_some();
                if first.len() == 1 {
                    format!("the file of shard {}/{n} is missing", first[0])
                } else {
                    format!("the files of shards {} (of {n}) are missing", list(&first, more))
                }
            }
            None => "give the file of every shard".into(),
        };
        let are = if count == 1 { "is" } else { "are" };
        problems.push(format!("{count} of the grid's {size} points {are} in no file given (indices {}): {whose}", list(&missing, count > missing.len())));
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("\n"))
    }
}
