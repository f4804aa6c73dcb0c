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

mod condensed;
mod qp;
mod stats;

pub use condensed::{Condensed, MpcError, MpcSettings, DEFAULT_HORIZON, F_INDEX, MAX_HORIZON};
pub use qp::Kkt;
pub use stats::{MpcStats, SolveTimes, StepKind};

use condensed::WIDEN_MARGIN;
use crate::closed_loop::Policy;
use crate::observables::Observables;
use crate::plant::State;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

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

/// The constrained MPC (docs/method.md §16) as a closed-loop policy: lifts z_k, takes one
/// receding-horizon step and counts it. `clock` gives milliseconds (the caller's: natively
/// `pipeline::native_clock`, `|| 0.0` where no time is wanted); each step is timed from after
/// the lift to the command.
pub struct MpcPolicy<'a, C: Fn() -> f64> {
    pub observables: &'a Observables,
    pub mpc: Mpc,
    pub stats: MpcStats,
    pub clock: C,
}

impl<'a, C: Fn() -> f64> MpcPolicy<'a, C> {
    pub fn new(observables: &'a Observables, condensed: impl Into<Arc<Condensed>>, clock: C) -> Self {
        MpcPolicy { observables, mpc: Mpc::new(condensed), stats: MpcStats::default(), clock }
    }
}

impl<C: Fn() -> f64> Policy for MpcPolicy<'_, C> {
    fn command(&mut self, z: &State, psi: &mut [f64]) -> f64 {
        self.observables.lift_into(z, psi);
        let t0 = (self.clock)();
        let step = self.mpc.step(psi);
        let t1 = (self.clock)();
        self.stats.add(step.kind, step.slack, t1 - t0);
        step.u
    }
    fn lifted_dim(&self) -> usize {
        self.observables.lifted_dim()
    }
}

/// Which controller closes the loop: the paper's LQR, the clipped LQR, or the constrained MPC
/// (docs/method.md §16).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControlLaw {
    Lqr,
    ClippedLqr { u_max: f64 },
    Mpc(MpcSettings),
}

impl ControlLaw {
    /// "lqr" (clipped or not) or "mpc".
    pub fn name(&self) -> &'static str {
        match self {
            ControlLaw::Lqr | ControlLaw::ClippedLqr { .. } => "lqr",
            ControlLaw::Mpc(_) => "mpc",
        }
    }
    pub fn u_max(&self) -> Option<f64> {
        match self {
            ControlLaw::Lqr => None,
            ControlLaw::ClippedLqr { u_max } => Some(*u_max),
            ControlLaw::Mpc(s) => s.u_max,
        }
    }
    pub fn f_max(&self) -> Option<f64> {
        match self {
            ControlLaw::Mpc(s) => s.f_max,
            _ => None,
        }
    }
    pub fn horizon(&self) -> Option<usize> {
        match self {
            ControlLaw::Mpc(s) => Some(s.horizon),
            _ => None,
        }
    }
    /// Checks the law's numbers; the message names the setting and what is allowed.
    pub fn validate(&self) -> Result<(), MpcError> {
        match self {
            ControlLaw::Lqr => Ok(()),
            ControlLaw::ClippedLqr { u_max } => MpcSettings { u_max: Some(*u_max), ..MpcSettings::default() }.validate(),
            ControlLaw::Mpc(s) => s.validate(),
        }
    }
}
