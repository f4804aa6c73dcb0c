//! Model identification (docs/method.md §8): CCK — A by least squares on passive data, B analytic
//! (Δt/T in the filter row, paper eq. 45) — and DMDc, [A B] from actuated data.
//!
//! The regression is `X = Y1·pinv(Y0)`, with the columns of Y0 the regressors w = ψ(z_t) (plus
//! u for DMDc) and those of Y1 the targets y = ψ(z_{t+1}) ([`reference::regress`] says it in
//! those words). The fast path never holds Y0: [`accumulate`] lifts the samples chunk by chunk
//! straight into a streamed Householder QR ([`StreamQr`], `stream.rs`) whose triangular factor R
//! has RᵀR = Y0·Y0ᵀ, and [`StreamQr::solve`] solves from R. The chunks are fixed and merged in
//! chunk order, so the result does not depend on the number of threads, and native and wasm
//! agree. The block update has vector builds behind [`crate::isa::Isa`] (`simd.rs`), each giving the
//! portable bits.

use crate::data::Pairs;
use crate::observables::Observables;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

mod accumulate;
pub mod reference;
mod simd;
mod stream;
#[cfg(test)]
mod tests;

pub use accumulate::{accumulate, accumulate_isa, accumulate_part, bytes, chunk_count, merge_parts, CHUNK};
pub use stream::{Solve, StreamQr};

/// Which identification: the paper's CCK (analytic B) or the DMDc comparison (B from data).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FitMethod {
    #[default]
    Cck,
    Dmdc,
}

impl std::str::FromStr for FitMethod {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "cck" => Ok(FitMethod::Cck),
            "dmdc" => Ok(FitMethod::Dmdc),
            _ => Err(format!("unknown fit method '{s}'; allowed: cck, dmdc")),
        }
    }
}

impl std::fmt::Display for FitMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FitMethod::Cck => "cck",
            FitMethod::Dmdc => "dmdc",
        })
    }
}

/// Result of an identification: the lifted model and how its regression went.
#[derive(Clone, Debug)]
pub struct Fit {
    pub a: DMatrix<f64>,
    /// Input column (5 + M) × 1.
    pub b: DMatrix<f64>,
    pub solve: Solve,
}

/// Options outside the paper (all off by default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// Tikhonov regularisation of the Gram matrix.
    pub ridge: f64,
}

/// CCK (docs/method.md §8.1–8.3): A by least squares from passive pairs; B = Δt/T in the filter row.
/// With `nox` the x row is inserted: x⁺ = x + Δt·ẋ.
pub fn fit_cck(
    obs: &Observables,
    pairs: &Pairs,
    tau: f64,
    dt: f64,
    opts: &FitOptions,
) -> Result<Fit, String> {
    check_data(obs, pairs, false)?;
    fit_cck_from(obs, accumulate(obs, pairs, false), tau, dt, opts)
}

/// [`fit_cck`] from the accumulated stream ([`accumulate`], or [`merge_parts`] of parts).
pub fn fit_cck_from(obs: &Observables, mut qr: StreamQr, tau: f64, dt: f64, opts: &FitOptions) -> Result<Fit, String> {
    let solve = qr.solve(opts.ridge)?;
    let n = obs.lifted_dim();
    let a = embed(obs.nox, n, &solve.x, dt);
    let mut b = DMatrix::zeros(n, 1);
    b[(4, 0)] = dt / tau;
    Ok(Fit { a, b, solve })
}

/// DMDc (docs/method.md §8.5): [A B] = Y1·pinv([Y0; U]) from passive plus actuated pairs. With `nox`
/// (not in the authors' code) the x row is inserted as in CCK and B's x entry is 0.
pub fn fit_dmdc(
    obs: &Observables,
    pairs: &Pairs,
    dt: f64,
    opts: &FitOptions,
) -> Result<Fit, String> {
    check_data(obs, pairs, true)?;
    fit_dmdc_from(obs, accumulate(obs, pairs, true), dt, opts)
}

/// [`fit_dmdc`] from the accumulated stream (with the input column).
pub fn fit_dmdc_from(obs: &Observables, mut qr: StreamQr, dt: f64, opts: &FitOptions) -> Result<Fit, String> {
    let solve = qr.solve(opts.ridge)?;
    let n = obs.lifted_dim();
    let q = solve.x.nrows();
    let ax = solve.x.columns(0, q).into_owned();
    let a = embed(obs.nox, n, &ax, dt);
    let mut b = DMatrix::zeros(n, 1);
    let off = usize::from(obs.nox);
    for i in 0..q {
        b[(i + off, 0)] = solve.x[(i, q)];
    }
    Ok(Fit { a, b, solve })
}

/// Whether the data can determine the model (enough samples; for DMDc, `with_u`, some
/// actuation), with the reason when not.
pub fn check_data(obs: &Observables, pairs: &Pairs, with_u: bool) -> Result<(), String> {
    check_pairs(obs, pairs)?;
    if with_u && pairs.u.iter().all(|&u| u == 0.0) {
        return Err(
            "DMDc needs actuated data: every command u in the data is 0, so B cannot be identified"
                .into(),
        );
    }
    Ok(())
}

fn check_pairs(obs: &Observables, pairs: &Pairs) -> Result<(), String> {
    if pairs.is_empty() {
        return Err("no training pairs: at least one sample is needed".into());
    }
    if pairs.len() < obs.lifted_dim() {
        return Err(format!(
            "{} samples cannot determine a {}-dimensional model: use at least 5 + M = {} samples (many more in practice)",
            pairs.len(),
            obs.lifted_dim(),
            obs.lifted_dim()
        ));
    }
    Ok(())
}

/// Places the regressed block into the full A; with `nox`, row 1 is x⁺ = x + Δt·ẋ and column 1
/// is zero below it (docs/method.md §8.1).
fn embed(nox: bool, n: usize, x: &DMatrix<f64>, dt: f64) -> DMatrix<f64> {
    if !nox {
        return x.clone();
    }
    let mut a = DMatrix::zeros(n, n);
    a[(0, 0)] = 1.0;
    a[(0, 2)] = dt;
    a.view_mut((1, 1), (n - 1, n - 1)).copy_from(x);
    a
}
