//! Constrained Koopman MPC (docs/method.md §16), an option beyond the paper: the model's linear
//! predictor z⁺ = A·z + B·u (§8) as the prediction model of a receding-horizon controller that
//! honours an actuator's limits, in the condensed form of Korda & Mezić (2018, "Linear predictors
//! for nonlinear dynamical systems: Koopman operator meets model predictive control").
//!
//! At each sample, from z₀ = ψ(z_k) (§6.2), with U = (u₀, …, u_{H−1}):
//!
//! ```text
//! minimise   J(U) = Σ_{k=0}^{H−1} (z_kᵀ Q z_k + R u_k²) + z_Hᵀ P z_H
//! subject to z_{k+1} = A z_k + B u_k,   |u_k| ≤ u_max (k < H),   |F_k| ≤ F_max (1 ≤ k ≤ H)
//! ```
//!
//! Q and R are the model's LQR weights (§7) and P is the stabilising solution of the same DARE
//! (§9), so with no bound active the first move is the LQR's u = −K·ψ. The filter state F is
//! the 5th lifted coordinate (§14.2) and its row of A is exact (§8.3), so the force bound is a
//! linear state bound of the predictor. Eliminating z_1 … z_H (condensing) leaves a QP in U
//! alone, whose size is H whatever the lifted dimension 5 + M:
//!
//! ```text
//! J(U) = Uᵀ 𝐇 U + 2 (𝐋 z₀)ᵀ U + const,    F_k = (𝐅 z₀)_k + (𝐆 U)_k
//! ```
//!
//! with 𝐇 = R·I + Σ_k Γ_kᵀ Q_k Γ_k, 𝐋 = Σ_k Γ_kᵀ Q_k A^k, 𝐅_k = e_Fᵀ A^k and 𝐆_{kj} = e_Fᵀ A^{k−1−j} B
//! (Γ_k the map from U to z_k, Q_k = Q for k < H and P for k = H). [`Condensed`] builds these
//! once per model; a step costs O(H·(5 + M)) plus the QP.
//!
//! A step ([`Mpc::step`]) first takes the unconstrained minimiser U* = −𝐇⁻¹𝐋 z₀: the QP is
//! convex, so when U* meets every bound it is the solution. Otherwise the QP goes to the solver
//! (`qp.rs`). If the bounds cannot all be met (|F₀| > F_max with F out of reach in one step),
//! the force bound is softened by a slack: an LP finds the least violation s* (minimise s subject
//! to the u bounds and |F_k| ≤ F_max + s), and the QP is solved with |F_k| ≤ F_max + s*: the best
//! plan among those that violate the bound least, never a panic or a NaN; such steps are
//! counted. Should the solver fail, the clipped unconstrained plan is applied and the step
//! counted.
//!
//! The core keeps no clock: callers time the steps (natively with `std::time::Instant`, in the
//! page with `performance.now`).

mod qp;
mod stats;

pub use qp::Kkt;
pub use stats::{MpcStats, SolveTimes};

use crate::lqr::{dlqr, mul, LqrError};
use crate::model::Model;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Index of the filter state F in the lifted state ψ = (x, θ, ẋ, θ̇, F, g₁ … g_M) (§6.2, §14.2).
pub const F_INDEX: usize = 4;
/// The horizon when none is given.
pub const DEFAULT_HORIZON: usize = 30;
/// The longest horizon: building the condensed QP costs O(H³·(5 + M)).
pub const MAX_HORIZON: usize = 200;
/// The relative margin by which a softened force bound is widened beyond the least violation.
const WIDEN_MARGIN: f64 = 1e-6;

/// What the MPC is asked to do: its horizon H and bounds (None = no bound).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MpcSettings {
    pub horizon: usize,
    /// |u_k| ≤ u_max over the horizon (N).
    pub u_max: Option<f64>,
    /// |F_k| ≤ F_max over the horizon (N): a bound on the filtered force.
    pub f_max: Option<f64>,
}

impl Default for MpcSettings {
    fn default() -> Self {
        MpcSettings { horizon: DEFAULT_HORIZON, u_max: None, f_max: None }
    }
}

impl MpcSettings {
    /// Checks the settings; the message names the setting and what is allowed.
    pub fn validate(&self) -> Result<(), MpcError> {
        if self.horizon < 1 || self.horizon > MAX_HORIZON {
            return Err(MpcError::BadSettings(format!(
                "horizon {} is not allowed: it must be a whole number from 1 to {MAX_HORIZON}",
                self.horizon
            )));
        }
        for (name, v) in [("u_max", self.u_max), ("F_max", self.f_max)] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(MpcError::BadSettings(format!("{name} = {v} is not allowed: it must be a finite number > 0")));
                }
            }
        }
        Ok(())
    }
}

/// Why no MPC could be built.
#[derive(Clone, Debug, PartialEq)]
pub enum MpcError {
    BadSettings(String),
    /// The model's DARE has no stabilising solution, so there is no terminal cost P.
    Dare(LqrError),
    /// The condensed Hessian is not positive definite in floating point (the model is too
    /// ill-conditioned for this horizon).
    Hessian,
}

impl std::fmt::Display for MpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MpcError::BadSettings(s) => write!(f, "MPC: {s}"),
            MpcError::Dare(e) => write!(f, "MPC: no terminal cost: {e}"),
            MpcError::Hessian => write!(
                f,
                "MPC: the condensed Hessian is not positive definite in floating point (the model is too \
                 ill-conditioned for this horizon); try a shorter horizon"
            ),
        }
    }
}
impl std::error::Error for MpcError {}

/// The condensed QP of one model and one setting: everything a step needs that does not depend
/// on the state. Immutable, so one serves every trial of a batch.
#[derive(Clone, Debug)]
pub struct Condensed {
    pub settings: MpcSettings,
    /// The model's A and B, for the prediction drawn by the page ([`Condensed::predict`]).
    a: DMatrix<f64>,
    b: DVector<f64>,
    /// Terminal weight P: the stabilising solution of the model's DARE (§9).
    pub terminal: DMatrix<f64>,
    /// The LQR gain of that DARE, K = (R + BᵀPB)⁻¹BᵀPA: the MPC's first move with no active bound.
    pub lqr_gain: Vec<f64>,
    /// 𝐇 (H × H): J(U) = Uᵀ𝐇U + 2(𝐋z₀)ᵀU + const.
    pub hessian: DMatrix<f64>,
    /// 𝐋 (H × n).
    pub linear: DMatrix<f64>,
    /// 𝐇⁻¹𝐋 (H × n): the unconstrained plan is U* = −𝐇⁻¹𝐋 z₀.
    free_gain: DMatrix<f64>,
    /// 𝐅 (H × n): row k − 1 is e_Fᵀ A^k, the part of F_k set by z₀.
    pub f_free: DMatrix<f64>,
    /// 𝐆 (H × H, lower triangular): 𝐆_{k−1, j} = e_Fᵀ A^{k−1−j} B, the part of F_k set by U.
    pub f_forced: DMatrix<f64>,
}

impl Condensed {
    /// Condenses the model's predictor over the horizon (docs/method.md §16): the DARE for P,
    /// then 𝐇, 𝐋, 𝐅, 𝐆 by the recursions below, every product in a fixed order (`lqr::mul`),
    /// so the numbers are the same natively and in wasm.
    pub fn new(model: &Model, settings: MpcSettings) -> Result<Condensed, MpcError> {
        settings.validate()?;
        let (a, b) = (model.a_matrix(), model.b_matrix());
        let r = model.r;
        let q = &model.q_diag;
        let n = model.lifted_dim();
        let h = settings.horizon;
        let lqr = dlqr(&a, &b, &model.q_matrix(), &DMatrix::from_element(1, 1, r)).map_err(MpcError::Dare)?;
        let p = lqr.s;
        // w_i = A^i·B, i = 0 … H − 1: the response of z to a unit u applied i steps before.
        let mut w = vec![DVector::from_column_slice(b.as_slice())];
        for i in 1..h {
            w.push(DVector::from_column_slice(mul(&a, &DMatrix::from_column_slice(n, 1, w[i - 1].as_slice())).as_slice()));
        }
        // (Q_k w_i) for the stage weight Q (diagonal) and the terminal P.
        let qw: Vec<DVector<f64>> = w.iter().map(|wi| wi.zip_map(&DVector::from_column_slice(q), |x, qi| x * qi)).collect();
        let pw: Vec<DVector<f64>> = w.iter().map(|wi| DVector::from_column_slice(mul(&p, &DMatrix::from_column_slice(n, 1, wi.as_slice())).as_slice())).collect();
        // z_k = A^k z₀ + Σ_{j<k} w_{k−1−j} u_j, so
        // 𝐇_{ij} = R δ_ij + Σ_{k > max(i,j)} w_{k−1−i}ᵀ Q_k w_{k−1−j}.
        let mut hessian = DMatrix::zeros(h, h);
        for i in 0..h {
            for j in 0..=i {
                let mut s = 0.0;
                for k in i + 1..=h {
                    let (wa, wb) = (k - 1 - i, k - 1 - j);
                    let weighted = if k == h { &pw[wa] } else { &qw[wa] };
                    s += weighted.dot(&w[wb]);
                }
                if i == j {
                    s += r;
                }
                hessian[(i, j)] = s;
                hessian[(j, i)] = s;
            }
        }
        // 𝐋_i = Σ_{k > i} (Q_k w_{k−1−i})ᵀ A^k and 𝐅_{k−1} = e_Fᵀ A^k, with A^k built once.
        let mut linear = DMatrix::zeros(h, n);
        let mut f_free = DMatrix::zeros(h, n);
        let mut ak = a.clone();
        for k in 1..=h {
            for i in 0..k {
                let weighted = if k == h { &pw[k - 1 - i] } else { &qw[k - 1 - i] };
                let row = mul(&DMatrix::from_row_slice(1, n, weighted.as_slice()), &ak);
                for c in 0..n {
                    linear[(i, c)] += row[(0, c)];
                }
            }
            f_free.row_mut(k - 1).copy_from(&ak.row(F_INDEX));
            if k < h {
                ak = mul(&a, &ak);
            }
        }
        let f_forced = DMatrix::from_fn(h, h, |row, j| if j <= row { w[row - j][F_INDEX] } else { 0.0 });
        let chol = hessian.clone().cholesky().ok_or(MpcError::Hessian)?;
        let free_gain = chol.solve(&linear);
        if !free_gain.iter().chain(hessian.iter()).all(|v| v.is_finite()) {
            return Err(MpcError::Hessian);
        }
        Ok(Condensed {
            settings,
            a,
            b: DVector::from_column_slice(b.as_slice()),
            terminal: p,
            lqr_gain: lqr.k.iter().copied().collect(),
            hessian,
            linear,
            free_gain,
            f_free,
            f_forced,
        })
    }

    pub fn horizon(&self) -> usize {
        self.settings.horizon
    }

    /// The lifted states z₀ … z_H the model predicts from z₀ = ψ under the plan U (the page's
    /// forecast: x and θ are components 0 and 1).
    pub fn predict(&self, psi: &[f64], plan: &[f64]) -> Vec<Vec<f64>> {
        let mut z = DVector::from_column_slice(psi);
        let mut out = vec![z.as_slice().to_vec()];
        for &u in plan {
            z = &self.a * &z + &self.b * u;
            out.push(z.as_slice().to_vec());
        }
        out
    }

    /// The condensed cost J(U) − const = Uᵀ𝐇U + 2(𝐋z₀)ᵀU (for tests and diagnostics).
    pub fn cost(&self, psi: &[f64], plan: &[f64]) -> f64 {
        let u = DVector::from_column_slice(plan);
        let l = &self.linear * DVector::from_column_slice(psi);
        (u.transpose() * &self.hessian * &u)[(0, 0)] + 2.0 * l.dot(&u)
    }
}

/// How a step's plan was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StepKind {
    /// The unconstrained minimiser met every bound.
    Unconstrained,
    /// The QP with the bounds as given.
    Constrained,
    /// The bounds could not all be met: the force bound was softened by a slack.
    Softened,
    /// The solver failed: the unconstrained plan, clipped to ±u_max.
    Fallback,
}

/// One step's result: the command to apply and how it was found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// u₀ of the plan, within ±u_max.
    pub u: f64,
    pub kind: StepKind,
    /// The slack of a softened force bound (0 otherwise).
    pub slack: f64,
    /// Interior-point iterations (0 without a QP).
    pub iterations: u32,
    /// The KKT residuals of the QP solved (None without a QP).
    pub kkt: Option<Kkt>,
}

/// The MPC of one run: the condensed QP it shares (an `Arc`, so that the trials of a batch share
/// one and a page can keep an `Mpc` on its own), its solvers (made on first need and kept, see
/// `qp.rs`) and its last plan.
pub struct Mpc {
    condensed: Arc<Condensed>,
    hard: Option<qp::Qp>,
    soft: Option<qp::Qp>,
    plan: Vec<f64>,
    /// The unconstrained plan U* of the current step.
    free: Vec<f64>,
    /// 𝐅 z₀ of the current step.
    f_start: Vec<f64>,
    gradient: Vec<f64>,
}

impl Mpc {
    /// An MPC for a run, from a `Condensed` or an `Arc` of one.
    pub fn new(condensed: impl Into<Arc<Condensed>>) -> Mpc {
        let condensed = condensed.into();
        let h = condensed.horizon();
        Mpc { condensed, hard: None, soft: None, plan: vec![0.0; h], free: vec![0.0; h], f_start: vec![0.0; h], gradient: vec![0.0; h] }
    }

    pub fn condensed(&self) -> &Condensed {
        &self.condensed
    }

    /// The plan of the last step, u₀ … u_{H−1}.
    pub fn plan(&self) -> &[f64] {
        &self.plan
    }

    /// One receding-horizon step from z₀ = ψ (length 5 + M): the unconstrained plan if it meets
    /// the bounds, else the QP's (softened when it must be). Never NaN for a finite ψ.
    pub fn step(&mut self, psi: &[f64]) -> Step {
        self.prepare(psi);
        if self.feasible_plan() {
            return self.finish(Step { u: self.plan[0], kind: StepKind::Unconstrained, slack: 0.0, iterations: 0, kkt: None });
        }
        self.solve_qp()
    }

    /// The QP path of [`Mpc::step`] whatever the unconstrained plan (a test's way to check the
    /// solver where no bound is active); `step` calls it only when a bound is violated.
    pub fn step_qp(&mut self, psi: &[f64]) -> Step {
        self.prepare(psi);
        self.solve_qp()
    }

    /// U* = −𝐇⁻¹𝐋 z₀ into the plan; 𝐅 z₀ and the gradient term 𝐋 z₀.
    fn prepare(&mut self, psi: &[f64]) {
        let c = &*self.condensed;
        let n = psi.len();
        assert_eq!(n, c.linear.ncols(), "MPC: ψ has {n} components, the model {}", c.linear.ncols());
        for i in 0..c.horizon() {
            let (mut u, mut l, mut f) = (0.0, 0.0, 0.0);
            for (j, &p) in psi.iter().enumerate() {
                u -= c.free_gain[(i, j)] * p;
                l += c.linear[(i, j)] * p;
                f += c.f_free[(i, j)] * p;
            }
            self.plan[i] = u;
            self.free[i] = u;
            self.gradient[i] = l;
            self.f_start[i] = f;
        }
    }

    /// Whether the plan in hand meets every bound.
    fn feasible_plan(&self) -> bool {
        let s = self.condensed.settings;
        if let Some(u_max) = s.u_max {
            if self.plan.iter().any(|u| u.abs() > u_max) {
                return false;
            }
        }
        if let Some(f_max) = s.f_max {
            let g = &self.condensed.f_forced;
            for k in 0..self.plan.len() {
                let mut f = self.f_start[k];
                for j in 0..=k {
                    f += g[(k, j)] * self.plan[j];
                }
                if f.abs() > f_max {
                    return false;
                }
            }
        }
        true
    }

    fn solve_qp(&mut self) -> Step {
        let c = &*self.condensed;
        let s = c.settings;
        let h = s.horizon;
        // The size of the solution: U*'s, or u_max where U* is beyond it.
        let sigma = self.free.iter().fold(1.0f64, |m, u| m.max(u.abs())).min(s.u_max.unwrap_or(f64::INFINITY)).max(1.0);
        let hard = self.hard.get_or_insert_with(|| qp::Qp::new(c, false));
        if let qp::Outcome::Solved { x, iterations, kkt } = hard.solve(&self.gradient, &self.f_start, 0.0, sigma) {
            self.plan.copy_from_slice(&x[..h]);
            return self.finish(Step { u: self.plan[0], kind: StepKind::Constrained, slack: 0.0, iterations, kkt: Some(kkt) });
        }
        // Only a force bound can make the problem infeasible (u = 0 meets any u bound): find the
        // least violation s* (an LP), then solve the QP with the force bound widened to it.
        if let Some(f_max) = s.f_max {
            let lp = self.soft.get_or_insert_with(|| qp::Qp::new(c, true));
            if let qp::Outcome::Solved { x, iterations: lp_iterations, .. } = lp.solve(&self.gradient, &self.f_start, 0.0, sigma) {
                // A margin above s*, so that the widened QP keeps an interior.
                let least = x[h].max(0.0);
                let slack = least * (1.0 + WIDEN_MARGIN) + WIDEN_MARGIN * f_max;
                if let qp::Outcome::Solved { x, iterations, kkt } = hard.solve(&self.gradient, &self.f_start, slack, sigma) {
                    self.plan.copy_from_slice(&x[..h]);
                    let iterations = iterations + lp_iterations;
                    // s* within the margin: the bounds could be met, only the first solve failed.
                    let (kind, slack) = if least <= WIDEN_MARGIN * f_max { (StepKind::Constrained, 0.0) } else { (StepKind::Softened, slack) };
                    return self.finish(Step { u: self.plan[0], kind, slack, iterations, kkt: Some(kkt) });
                }
            }
        }
        // The solver gave up (numerically): the unconstrained plan, clipped.
        self.plan.copy_from_slice(&self.free);
        self.finish(Step { u: self.plan[0], kind: StepKind::Fallback, slack: 0.0, iterations: 0, kkt: None })
    }

    /// Clips the plan to ±u_max (removes the solver's tolerance from the bound) and replaces a
    /// non-finite command by 0.
    fn finish(&mut self, mut step: Step) -> Step {
        if let Some(u_max) = self.condensed.settings.u_max {
            self.plan.iter_mut().for_each(|u| *u = u.clamp(-u_max, u_max));
        }
        if !self.plan.iter().all(|u| u.is_finite()) {
            self.plan.iter_mut().for_each(|u| *u = 0.0);
            step.kind = StepKind::Fallback;
        }
        step.u = self.plan[0];
        step
    }
}
