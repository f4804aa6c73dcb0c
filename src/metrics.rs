//! The paper's metrics (docs/method.md §11): LQR cost sums (Figs. 5, 9), the §IV.B thresholds on the
//! final second, the mean curves of Figs. 4 and 8, and eigenvalues of A and A − BK (Fig. 7).

use crate::closed_loop::{Trajectory, Trial};
use crate::observables::{Observables, N_STATE};
use nalgebra::{Complex, DMatrix};
use serde::Serialize;

/// Samples in the "final second" of §IV.B (t = 5.00 … 5.99 s for a 6-s trial).
pub const FINAL_WINDOW: usize = 100;

/// Per-trial numbers (§IV.B definitions).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrialMetrics {
    pub finite: bool,
    /// J = Σ_{k=0}^{N−1} ψ_kᵀ Q ψ_k + R·u_k², with u_{N−1} = 0 (docs/method.md §11.1, §14.19).
    pub lqr_cost: f64,
    /// Mean over the final 100 samples of (x² + θ² + ẋ² + θ̇²)/4 (the mean over the 4 plant
    /// states, docs/method.md §14.18; the plain sum does not reproduce the paper).
    pub mse_full: f64,
    /// Mean over the final 100 samples of x².
    pub mse_pos: f64,
    /// ‖q‖² = x² + θ² + ẋ² + θ̇² at the last sample ("settled" when below 1e-3).
    pub final_sq_norm: f64,
}

/// ‖q‖² = x² + θ² + ẋ² + θ̇², the paper's "MSE" of Figs. 4/8 (a squared norm, docs/method.md §14.17).
#[inline]
pub fn sq_norm_q(z: &[f64; 5]) -> f64 {
    z[0] * z[0] + z[1] * z[1] + z[2] * z[2] + z[3] * z[3]
}

pub fn trial_metrics(t: &Trajectory, q_diag: &[f64], r: f64, obs: &Observables) -> TrialMetrics {
    let n = t.z.len();
    if !t.finite() || n == 0 {
        return TrialMetrics {
            finite: false,
            lqr_cost: f64::NAN,
            mse_full: f64::NAN,
            mse_pos: f64::NAN,
            final_sq_norm: f64::NAN,
        };
    }
    // Q weights only the plant states in every model of the paper; lift only when it must.
    let lifted_weights = q_diag.iter().skip(N_STATE).any(|&q| q != 0.0);
    let mut psi = vec![0.0; obs.lifted_dim()];
    let mut cost = 0.0;
    for (z, &u) in t.z.iter().zip(&t.u) {
        let mut s = 0.0;
        if lifted_weights {
            obs.lift_into(z, &mut psi);
            for (q, p) in q_diag.iter().zip(&psi) {
                s += q * p * p;
            }
        } else {
            for i in 0..N_STATE {
                s += q_diag[i] * z[i] * z[i];
            }
        }
        cost += s + r * u * u;
    }
    let w = FINAL_WINDOW.min(n);
    let tail = &t.z[n - w..];
    let mse_full = tail.iter().map(|z| sq_norm_q(z) / 4.0).sum::<f64>() / w as f64;
    let mse_pos = tail.iter().map(|z| z[0] * z[0]).sum::<f64>() / w as f64;
    let finite = cost.is_finite() && mse_full.is_finite();
    TrialMetrics {
        finite,
        lqr_cost: cost,
        mse_full,
        mse_pos,
        final_sq_norm: sq_norm_q(&t.z[n - 1]),
    }
}

/// The batch summary printed by `cck evaluate` (docs/method.md §11; non-finite trials fail every threshold).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BatchSummary {
    pub trials: usize,
    pub finite: usize,
    /// Σ of the per-trial LQR costs over the finite trials (Figs. 5, 9).
    pub lqr_cost_sum: f64,
    pub frac_mse_below_1: f64,
    pub frac_mse_below_10: f64,
    #[serde(rename = "frac_pos_mse_below_0.1")]
    pub frac_pos_mse_below_0_1: f64,
    pub frac_all_three: f64,
    /// Fraction of trials whose final ‖q‖² is below 1e-3 ("settled").
    pub frac_settled: f64,
}

pub fn summarize(trials: &[Trial]) -> BatchSummary {
    let n = trials.len();
    let frac = |f: &dyn Fn(&TrialMetrics) -> bool| {
        if n == 0 {
            0.0
        } else {
            trials
                .iter()
                .filter(|t| t.metrics.finite && f(&t.metrics))
                .count() as f64
                / n as f64
        }
    };
    BatchSummary {
        trials: n,
        finite: trials.iter().filter(|t| t.metrics.finite).count(),
        lqr_cost_sum: trials
            .iter()
            .filter(|t| t.metrics.finite)
            .map(|t| t.metrics.lqr_cost)
            .sum(),
        frac_mse_below_1: frac(&|m| m.mse_full < 1.0),
        frac_mse_below_10: frac(&|m| m.mse_full < 10.0),
        frac_pos_mse_below_0_1: frac(&|m| m.mse_pos < 0.1),
        // All three of §IV.B: MSE < 1 (hence < 10) and position MSE < 0.1.
        frac_all_three: frac(&|m| m.mse_full < 1.0 && m.mse_pos < 0.1),
        frac_settled: frac(&|m| m.final_sq_norm < 1e-3),
    }
}

/// Mean curves of Figs. 4/8 over the finite trials: mean ‖q_k‖² and mean |u_k| per sample.
pub fn mean_curves(trials: &[Trial]) -> (Vec<f64>, Vec<f64>, usize) {
    let trajs: Vec<&Trajectory> = trials
        .iter()
        .filter(|t| t.metrics.finite)
        .filter_map(|t| t.trajectory.as_ref())
        .collect();
    let Some(first) = trajs.first() else {
        return (vec![], vec![], 0);
    };
    let n = first.z.len();
    let mut q = vec![0.0; n];
    let mut u = vec![0.0; n];
    for t in &trajs {
        for k in 0..n {
            q[k] += sq_norm_q(&t.z[k]);
            u[k] += t.u[k].abs();
        }
    }
    let c = trajs.len() as f64;
    q.iter_mut().for_each(|v| *v /= c);
    u.iter_mut().for_each(|v| *v /= c);
    (q, u, trajs.len())
}

/// Eigenvalues of a square matrix, sorted by decreasing modulus (then by decreasing imaginary
/// part, so a conjugate pair lists +i first, as the reference files do). The matrix is balanced
/// first, as MATLAB's `eig` does: badly scaled models (|K| up to 5·10⁴) otherwise lose digits.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex<f64>> {
    let mut ev: Vec<Complex<f64>> = balance(a).complex_eigenvalues().iter().copied().collect();
    ev.sort_by(|x, y| {
        y.norm()
            .partial_cmp(&x.norm())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(y.im.partial_cmp(&x.im).unwrap_or(std::cmp::Ordering::Equal))
    });
    ev
}

/// Spectral radius max |λ_i|.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    balance(a)
        .complex_eigenvalues()
        .iter()
        .map(|c| c.norm())
        .fold(0.0, f64::max)
}

/// Diagonal similarity D⁻¹·A·D with D a power of 2 per row (Parlett–Reinsch, as LAPACK's
/// `dgebal` without permutations): exact in floating point, same eigenvalues, rows and columns
/// of comparable norm.
pub fn balance(a: &DMatrix<f64>) -> DMatrix<f64> {
    let n = a.nrows();
    let mut b = a.clone();
    if !b.iter().all(|v| v.is_finite()) {
        return b;
    }
    const RADIX: f64 = 2.0;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += b[(j, i)].abs();
                    r += b[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let (mut cc, mut rr) = (c, r);
            while cc < rr / RADIX {
                cc *= RADIX;
                rr /= RADIX;
                f *= RADIX;
            }
            while cc >= rr * RADIX {
                cc /= RADIX;
                rr *= RADIX;
                f /= RADIX;
            }
            if (cc + rr) < 0.95 * s {
                converged = false;
                for j in 0..n {
                    b[(i, j)] /= f;
                    b[(j, i)] *= f;
                }
            }
        }
    }
    b
}
