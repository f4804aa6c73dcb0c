//! Shared helpers of the integration tests: where the reference data live and how to read them.
#![allow(dead_code)]

use std::path::PathBuf;

/// The authors' reference files, `reference/` in the repository (see its README).
pub fn reference_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference")
}

pub fn read(rel: &str) -> String {
    let p = reference_dir().join(rel);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("reading {}: {e}", p.display()))
}

pub fn json(rel: &str) -> serde_json::Value {
    serde_json::from_str(&read(rel)).unwrap()
}

/// All model files of the authors, by file name.
pub fn model_files() -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(reference_dir().join("models"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".json"))
        .collect();
    v.sort();
    v
}

/// A CSV with a header line: (header, rows of numbers).
pub fn csv_with_header(rel: &str) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = read(rel);
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

/// A headerless numeric CSV.
pub fn csv_plain(rel: &str) -> Vec<Vec<f64>> {
    read(rel)
        .lines()
        .filter(|l| !l.is_empty())
        .map(|l| l.split(',').map(|x| x.trim().parse().unwrap()).collect())
        .collect()
}

pub fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

pub fn rows(v: &serde_json::Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(f64s).collect()
}
