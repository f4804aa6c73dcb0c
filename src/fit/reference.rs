//! The plain fit: the regression matrices built whole and solved as the authors' MATLAB does,
//! `X = Y1·pinv(Y0)` (docs/method.md §8). It holds all N lifted samples, so it serves as the
//! oracle the streamed fit is tested against (to rounding: the two solve the same least
//! squares by different factorisations), not as a path the pipeline takes.

use super::{embed, Fit};
use crate::data::Pairs;
use crate::observables::Observables;
use nalgebra::DMatrix;

/// Y0 (p × N: the lifted states ψ(z_t), without x under `nox`, and the command u below them
/// when `with_u`) and Y1 (q × N: the lifted next states).
pub fn matrices(obs: &Observables, pairs: &Pairs, with_u: bool) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = obs.lifted_dim();
    let off = usize::from(obs.nox);
    let (p, q) = (n - off + usize::from(with_u), n - off);
    let mut y0 = DMatrix::zeros(p, pairs.len());
    let mut y1 = DMatrix::zeros(q, pairs.len());
    let (mut psi0, mut psi1) = (vec![0.0; n], vec![0.0; n]);
    for s in 0..pairs.len() {
        obs.lift_into(&pairs.x_t[s], &mut psi0);
        obs.lift_into(&pairs.x_tp1[s], &mut psi1);
        for i in 0..q {
            y0[(i, s)] = psi0[off + i];
            y1[(i, s)] = psi1[off + i];
        }
        if with_u {
            y0[(q, s)] = pairs.u[s];
        }
    }
    (y0, y1)
}

/// MATLAB's `pinv(M)`: the SVD's singular values above max(rows, cols)·σ_max·eps inverted, the
/// rest dropped.
pub fn pinv(m: &DMatrix<f64>) -> DMatrix<f64> {
    let svd = m.clone().svd(true, true);
    let smax = svd.singular_values.iter().copied().fold(0.0, f64::max);
    let tol = m.nrows().max(m.ncols()) as f64 * smax * f64::EPSILON;
    let (u, vt) = (svd.u.as_ref().expect("asked for U"), svd.v_t.as_ref().expect("asked for Vᵀ"));
    let mut out = DMatrix::zeros(m.ncols(), m.nrows());
    for (k, &s) in svd.singular_values.iter().enumerate() {
        if s > tol {
            out += vt.row(k).transpose() * u.column(k).transpose() / s;
        }
    }
    out
}

/// X = Y1·pinv(Y0) (q × p).
pub fn regress(obs: &Observables, pairs: &Pairs, with_u: bool) -> DMatrix<f64> {
    let (y0, y1) = matrices(obs, pairs, with_u);
    y1 * pinv(&y0)
}

/// CCK: A = Y1·pinv(Y0) from passive pairs (with the x row inserted under `nox`), B = Δt/T in
/// the filter row (paper eq. 45).
pub fn fit_cck(obs: &Observables, pairs: &Pairs, tau: f64, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = obs.lifted_dim();
    let a = embed(obs.nox, n, &regress(obs, pairs, false), dt);
    let mut b = DMatrix::zeros(n, 1);
    b[(4, 0)] = dt / tau;
    (a, b)
}

/// DMDc: [A B] = Y1·pinv([Y0; U]).
pub fn fit_dmdc(obs: &Observables, pairs: &Pairs, dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = obs.lifted_dim();
    let x = regress(obs, pairs, true);
    let q = x.nrows();
    let a = embed(obs.nox, n, &x.columns(0, q).into_owned(), dt);
    let mut b = DMatrix::zeros(n, 1);
    let off = usize::from(obs.nox);
    for i in 0..q {
        b[(i + off, 0)] = x[(i, q)];
    }
    (a, b)
}

/// The largest difference between a fitted model and the reference's, relative to the
/// reference's largest entry.
pub fn relative_error(fit: &Fit, (a, b): &(DMatrix<f64>, DMatrix<f64>)) -> f64 {
    let scale = a.amax().max(b.amax());
    (&fit.a - a).amax().max((&fit.b - b).amax()) / scale
}
