//! `cck fit`: A (and B for DMDc) fitted on a pairs CSV with the centres of a model, then the
//! DARE and gain; prints the model JSON.

use super::args::{parse_method, parse_nonneg, parse_tau};
use super::io::{emit, read_model};
use cck_lab::data::read_pairs;
use cck_lab::fit::{fit_cck, fit_dmdc, FitMethod, FitOptions};
use cck_lab::lqr::{dlqr, paper_q_diag, PAPER_R};
use cck_lab::model::{pretty_json, rows_of, Diagnostics, Model, FORMAT};
use cck_lab::plant::DT;
use clap::Args;
use std::path::{Path, PathBuf};

/// The flags of `cck fit`.
#[derive(Args)]
pub struct FitArgs {
    /// Pairs CSV with header x,theta,xdot,thetadot,F,u,x_next,theta_next,xdot_next,thetadot_next,F_next.
    #[arg(long)]
    data: PathBuf,
    /// Model whose centres, ε, kernel and nox are used.
    #[arg(long)]
    centers_from: PathBuf,
    /// Pre-filter time constant T (s): B = Δt/T in the filter row (CCK).
    #[arg(long, value_parser = parse_tau)]
    tau: f64,
    /// cck (analytic B) or dmdc (B from the data's u column).
    #[arg(long, default_value = "cck", value_parser = parse_method)]
    method: FitMethod,
    /// Tikhonov regularisation of the fit (0 = the paper's least squares).
    #[arg(long, default_value_t = 0.0, value_parser = parse_nonneg)]
    ridge: f64,
    /// Write the model here as well as to stdout.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The size of a pairs CSV, refused over [`DATA_LIMIT`] before anything is read.
fn data_size(path: &Path) -> Result<u64, String> {
    let len = std::fs::metadata(path).map_err(|e| format!("cannot read --data '{}': {e}", path.display()))?.len();
    if len > DATA_LIMIT {
        return Err(format!("--data '{}' is {:.1} MB; at most {} MB is allowed", path.display(), len as f64 / 1e6, DATA_LIMIT / 1_000_000));
    }
    Ok(len)
}

/// Rows of a CSV of `len` bytes, from the length of its first lines (an estimate: the reader
/// allocates fallibly, so a file of unusually short rows still ends in a message).
fn estimate_rows(path: &Path, len: u64) -> u64 {
    use std::io::Read;
    let mut head = vec![0u8; 64 * 1024];
    let got = std::fs::File::open(path).and_then(|mut f| f.read(&mut head)).unwrap_or(0);
    let lines = head[..got].iter().filter(|&&b| b == b'\n').count() as u64;
    if lines < 2 {
        return len / 20 + 1;
    }
    len * lines / got as u64 + 1
}

/// A pairs CSV row is about 250 bytes: 4 GB is over 10 million pairs.
const DATA_LIMIT: u64 = 4_000_000_000;

pub fn run(a: FitArgs) -> Result<(), String> {
    let base = read_model(&a.centers_from)?;
    let obs = base.observables();
    let len = data_size(&a.data)?;
    // The pairs read from the file, estimated from the length of its first lines, and the fit.
    let rows = estimate_rows(&a.data, len);
    let n = obs.lifted_dim() as u64;
    let with_u = u64::from(a.method == FitMethod::Dmdc);
    let (p, q) = (n - u64::from(obs.nox) + with_u, n - u64::from(obs.nox));
    let pairs_bytes = cck_lab::data::bytes(rows);
    let fit_bytes = cck_lab::fit::bytes(p, q, cck_lab::par::threads() as u64)
        + cck_lab::lqr::bytes(n)
        + cck_lab::model::bytes(n, obs.m() as u64, obs.dim() as u64);
    let need = cck_lab::memory::Need { bytes: pairs_bytes + fit_bytes, parts: vec![("pairs", pairs_bytes), ("fit", fit_bytes)], per_sample: 0 };
    cck_lab::memory::check(
        &format!("the {} of --data '{}' (about {} rows)", cck_lab::memory::human(len), a.data.display(), cck_lab::memory::grouped(rows)),
        &need,
        &cck_lab::memory::budget(),
        &["use a smaller file".into(), "--max-memory where more memory is free".into()],
    )?;
    let file = std::fs::File::open(&a.data).map_err(|e| format!("cannot read --data '{}': {e}", a.data.display()))?;
    let pairs = read_pairs(std::io::BufReader::new(file)).map_err(|e| format!("--data '{}': {e}", a.data.display()))?;
    let opts = FitOptions { ridge: a.ridge };
    let fit = match a.method {
        FitMethod::Cck => fit_cck(&obs, &pairs, a.tau, DT, &opts),
        FitMethod::Dmdc => fit_dmdc(&obs, &pairs, DT, &opts),
    }
    .map_err(|e| format!("fit: {e}"))?;
    let n = obs.lifted_dim();
    let q_diag = paper_q_diag(n);
    let q = nalgebra::DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(&q_diag));
    let lqr = dlqr(&fit.a, &fit.b, &q, &nalgebra::DMatrix::from_element(1, 1, PAPER_R));
    let model = Model {
        format: FORMAT.into(),
        method: a.method,
        scenario: base.scenario,
        tau: a.tau,
        dt: DT,
        kernel: base.kernel,
        epsilon: base.epsilon,
        nox: base.nox,
        centered: base.centered,
        state_scale: base.state_scale.clone(),
        centers: base.centers.clone(),
        a: rows_of(&fit.a),
        b: fit.b.iter().copied().collect(),
        k: lqr.as_ref().map(|s| s.k.iter().copied().collect()).unwrap_or_default(),
        q_diag,
        r: PAPER_R,
        training: None,
        diagnostics: Some(Diagnostics {
            gram_condition: fit.solve.condition.is_finite().then_some(fit.solve.condition),
            used_pinv: fit.solve.used_pinv,
            rank: fit.solve.rank,
            dare_residual: lqr.as_ref().map(|s| s.residual).unwrap_or(f64::NAN),
            closed_loop_radius: lqr.as_ref().map(|s| s.closed_loop_radius).unwrap_or(f64::NAN),
        }),
        source: Some(format!("cck fit --data {}", a.data.display())),
    };
    let mut v = serde_json::to_value(&model).unwrap();
    if let Err(e) = &lqr {
        v["K"] = serde_json::Value::Null;
        v["lqr_error"] = e.to_string().into();
    }
    let text = pretty_json(&v);
    emit(&text)?;
    if let Some(out) = &a.out {
        std::fs::write(out, &text).map_err(|e| format!("cannot write --out '{}': {e}", out.display()))?;
    }
    match lqr {
        Ok(_) => Ok(()),
        Err(e) => Err(e.to_string()),
    }
}
