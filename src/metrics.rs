//! The paper's metrics (docs/method.md §11): LQR cost sums (Figs. 5, 9), the §IV.B thresholds on the
//! final second, the mean curves of Figs. 4 and 8, and eigenvalues of A and A − BK (Fig. 7).

use crate::closed_loop::Trajectory;
use crate::observables::{Observables, N_STATE};
use crate::plant::State;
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

/// The metrics of a run ([`Running`] fed with its samples).
pub fn trial_metrics(t: &Trajectory, q_diag: &[f64], r: f64, obs: &Observables) -> TrialMetrics {
    if !t.finite() {
        return TrialMetrics::failed();
    }
    let mut m = Running::new(q_diag, r, obs);
    for (z, &u) in t.z.iter().zip(&t.u) {
        m.push(z, u);
    }
    m.finish()
}

impl TrialMetrics {
    /// A run that diverged: it fails every threshold.
    pub fn failed() -> TrialMetrics {
        TrialMetrics { finite: false, lqr_cost: f64::NAN, mse_full: f64::NAN, mse_pos: f64::NAN, final_sq_norm: f64::NAN }
    }
}

/// A run's metrics, sample by sample: the cost summed in sample order and the last
/// [`FINAL_WINDOW`] states kept, so a run of any length needs no trajectory.
pub struct Running<'a> {
    q_diag: &'a [f64],
    r: f64,
    obs: &'a Observables,
    /// Q weights lifted components too: lift each sample (no model of the paper does).
    lifted_weights: bool,
    psi: Vec<f64>,
    cost: f64,
    tail: [State; FINAL_WINDOW],
    n: usize,
}

impl<'a> Running<'a> {
    pub fn new(q_diag: &'a [f64], r: f64, obs: &'a Observables) -> Running<'a> {
        let lifted_weights = q_diag.iter().skip(N_STATE).any(|&q| q != 0.0);
        let psi = if lifted_weights { vec![0.0; obs.lifted_dim()] } else { Vec::new() };
        Running { q_diag, r, obs, lifted_weights, psi, cost: 0.0, tail: [[0.0; 5]; FINAL_WINDOW], n: 0 }
    }

    /// Adds sample z_k with its command u_k.
    #[inline]
    pub fn push(&mut self, z: &State, u: f64) {
        let mut s = 0.0;
        if self.lifted_weights {
            self.obs.lift_into(z, &mut self.psi);
            for (q, p) in self.q_diag.iter().zip(&self.psi) {
                s += q * p * p;
            }
        } else {
            for i in 0..N_STATE {
                s += self.q_diag[i] * z[i] * z[i];
            }
        }
        self.cost += s + self.r * u * u;
        self.tail[self.n % FINAL_WINDOW] = *z;
        self.n += 1;
    }

    /// The metrics of the samples pushed (the final window oldest first, as in the trajectory).
    pub fn finish(&self) -> TrialMetrics {
        let n = self.n;
        if n == 0 {
            return TrialMetrics::failed();
        }
        let w = FINAL_WINDOW.min(n);
        let tail = (n - w..n).map(|k| &self.tail[k % FINAL_WINDOW]);
        let (mut full, mut pos) = (0.0, 0.0);
        for z in tail {
            full += sq_norm_q(z) / 4.0;
            pos += z[0] * z[0];
        }
        let mse_full = full / w as f64;
        let mse_pos = pos / w as f64;
        TrialMetrics {
            finite: self.cost.is_finite() && mse_full.is_finite(),
            lqr_cost: self.cost,
            mse_full,
            mse_pos,
            final_sq_norm: sq_norm_q(&self.tail[(n - 1) % FINAL_WINDOW]),
        }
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

/// Counts for a [`BatchSummary`], trial by trial in seed order (so a batch summarised in blocks
/// gives the bits of one summarised at once).
#[derive(Clone, Debug, PartialEq)]
pub struct Tally {
    pub trials: usize,
    pub finite: usize,
    lqr_cost_sum: f64,
    below_1: usize,
    below_10: usize,
    pos_below_0_1: usize,
    all_three: usize,
    settled: usize,
}

impl Default for Tally {
    fn default() -> Tally {
        // The cost sum starts where `Iterator::sum` starts, -0.0: a batch without a finite
        // trial reports -0.0, as it always has.
        Tally { trials: 0, finite: 0, lqr_cost_sum: -0.0, below_1: 0, below_10: 0, pos_below_0_1: 0, all_three: 0, settled: 0 }
    }
}

impl Tally {
    pub fn add(&mut self, m: &TrialMetrics) {
        self.trials += 1;
        if !m.finite {
            return;
        }
        self.finite += 1;
        self.lqr_cost_sum += m.lqr_cost;
        self.below_1 += usize::from(m.mse_full < 1.0);
        self.below_10 += usize::from(m.mse_full < 10.0);
        self.pos_below_0_1 += usize::from(m.mse_pos < 0.1);
        // All three of §IV.B: MSE < 1 (hence < 10) and position MSE < 0.1.
        self.all_three += usize::from(m.mse_full < 1.0 && m.mse_pos < 0.1);
        self.settled += usize::from(m.final_sq_norm < 1e-3);
    }

    pub fn summary(&self) -> BatchSummary {
        let frac = |c: usize| if self.trials == 0 { 0.0 } else { c as f64 / self.trials as f64 };
        BatchSummary {
            trials: self.trials,
            finite: self.finite,
            lqr_cost_sum: self.lqr_cost_sum,
            frac_mse_below_1: frac(self.below_1),
            frac_mse_below_10: frac(self.below_10),
            frac_pos_mse_below_0_1: frac(self.pos_below_0_1),
            frac_all_three: frac(self.all_three),
            frac_settled: frac(self.settled),
        }
    }
}

/// The summary of trials' metrics, in the order given.
pub fn summarize<'a>(metrics: impl IntoIterator<Item = &'a TrialMetrics>) -> BatchSummary {
    let mut t = Tally::default();
    metrics.into_iter().for_each(|m| t.add(m));
    t.summary()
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
