//! The problem the MPC solves (docs/method.md §16): its settings, and the condensed QP of one
//! model — the cost's Hessian 𝐇 and linear map 𝐋, the force rows 𝐅 and 𝐆 — built once per
//! model and shared by every step.

use crate::lqr::{dlqr, mul, LqrError};
use crate::model::Model;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// Index of the filter state F in the lifted state ψ = (x, θ, ẋ, θ̇, F, g₁ … g_M) (§6.2, §14.2).
pub const F_INDEX: usize = 4;
/// The horizon when none is given.
pub const DEFAULT_HORIZON: usize = 30;
/// The longest horizon: building the condensed QP costs O(H³·(5 + M)).
pub const MAX_HORIZON: usize = 200;
/// The relative margin by which a softened force bound is widened beyond the least violation.
pub(super) const WIDEN_MARGIN: f64 = 1e-6;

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
    pub(super) a: DMatrix<f64>,
    pub(super) b: DVector<f64>,
    /// Terminal weight P: the stabilising solution of the model's DARE (§9).
    pub terminal: DMatrix<f64>,
    /// The LQR gain of that DARE, K = (R + BᵀPB)⁻¹BᵀPA: the MPC's first move with no active bound.
    pub lqr_gain: Vec<f64>,
    /// 𝐇 (H × H): J(U) = Uᵀ𝐇U + 2(𝐋z₀)ᵀU + const.
    pub hessian: DMatrix<f64>,
    /// 𝐋 (H × n).
    pub linear: DMatrix<f64>,
    /// 𝐇⁻¹𝐋 (H × n): the unconstrained plan is U* = −𝐇⁻¹𝐋 z₀.
    pub(super) free_gain: DMatrix<f64>,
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
