//! The solver glue of the MPC (docs/method.md §16): the condensed QP in the form of the Clarabel
//! interior-point solver, minimise ½xᵀ𝐏x + qᵀx subject to 𝐀x + s = b, s ≥ 0.
//!
//! Two problems per setting: the QP in x = U, and, for a start that cannot meet the force bound,
//! the least-violation LP in x = (U, s): minimise s subject to the u rows and |F_k| ≤ F_max + s,
//! s ≥ 0. 𝐏 and 𝐀 depend only on the model and the setting; a step changes q = 2𝐋z₀ and the
//! force rows of b. So each run makes its solvers once and a step only overwrites q and b: the
//! solver keeps its equilibration, the symbolic factorisation of its KKT system and its memory.
//! An interior-point method restarts from its own central point at every solve, so there is no
//! warm start of the iterates.

use super::condensed::Condensed;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use nalgebra::{DMatrix, DVector};

/// The KKT residuals of a solve, each relative (docs/method.md §16): stationarity
/// ‖𝐏x + q + 𝐀ᵀz‖∞, primal feasibility ‖max(𝐀x − b, 0)‖∞, dual feasibility ‖max(−z, 0)‖∞ and
/// complementarity |zᵀ(b − 𝐀x)|, each over the size of its terms (at least 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Kkt {
    pub stationarity: f64,
    pub primal: f64,
    pub dual: f64,
    pub complementarity: f64,
}

impl Kkt {
    /// The largest of the four residuals.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.dual).max(self.complementarity)
    }
}

pub(super) enum Outcome {
    Solved { x: Vec<f64>, iterations: u32, kkt: Kkt },
    /// Infeasible, or the solver stopped without a solution.
    Failed,
}

/// One QP of a run, with its solver.
pub(super) struct Qp {
    solver: Option<DefaultSolver<f64>>,
    soft: bool,
    horizon: usize,
    u_max: Option<f64>,
    f_max: Option<f64>,
    /// Dense copies of 𝐏 and 𝐀 for the KKT residuals.
    p: DMatrix<f64>,
    a: DMatrix<f64>,
    q: Vec<f64>,
    b: Vec<f64>,
}

/// A dense matrix as a compressed-column one holding the entries `keep(i, j)` says are part of
/// the pattern (zeros included, so that later updates keep the structure).
fn csc(m: &DMatrix<f64>, keep: impl Fn(usize, usize) -> bool) -> CscMatrix<f64> {
    let (rows, cols) = m.shape();
    let (mut colptr, mut rowval, mut nzval) = (vec![0], vec![], vec![]);
    for j in 0..cols {
        for i in 0..rows {
            if keep(i, j) {
                rowval.push(i);
                nzval.push(m[(i, j)]);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(rows, cols, colptr, rowval, nzval)
}

impl Qp {
    /// The QP of `c`'s setting, or (`soft`) its least-violation LP.
    pub(super) fn new(c: &Condensed, soft: bool) -> Qp {
        let s = c.settings;
        let h = s.horizon;
        let nv = h + usize::from(soft);
        let mut p = DMatrix::zeros(nv, nv);
        if !soft {
            p.view_mut((0, 0), (h, h)).copy_from(&(&c.hessian * 2.0));
        }
        // Rows: u ≤ u_max, −u ≤ u_max; 𝐆U − s ≤ F_max − 𝐅z₀, −𝐆U − s ≤ F_max + 𝐅z₀; −s ≤ 0.
        let mut blocks: Vec<DMatrix<f64>> = Vec::new();
        if s.u_max.is_some() {
            for sign in [1.0, -1.0] {
                let mut blk = DMatrix::zeros(h, nv);
                blk.view_mut((0, 0), (h, h)).copy_from(&(DMatrix::identity(h, h) * sign));
                blocks.push(blk);
            }
        }
        if s.f_max.is_some() {
            for sign in [1.0, -1.0] {
                let mut blk = DMatrix::zeros(h, nv);
                blk.view_mut((0, 0), (h, h)).copy_from(&(&c.f_forced * sign));
                if soft {
                    blk.column_mut(h).fill(-1.0);
                }
                blocks.push(blk);
            }
        }
        if soft {
            let mut blk = DMatrix::zeros(1, nv);
            blk[(0, h)] = -1.0;
            blocks.push(blk);
        }
        let m: usize = blocks.iter().map(|b| b.nrows()).sum();
        let mut a = DMatrix::zeros(m, nv);
        let mut row = 0;
        for blk in &blocks {
            a.view_mut((row, 0), (blk.nrows(), nv)).copy_from(blk);
            row += blk.nrows();
        }
        // The pattern: the u-bound rows' diagonals, the lower triangle of 𝐆, the slack column.
        let u_rows = if s.u_max.is_some() { 2 * h } else { 0 };
        let keep_a = |i: usize, j: usize| {
            if j == h {
                return true;
            }
            if i < u_rows {
                return i % h == j;
            }
            let k = (i - u_rows) % h;
            i < u_rows + if s.f_max.is_some() { 2 * h } else { 0 } && j <= k
        };
        let p_csc = csc(&p, |i, j| !soft && i <= j);
        let a_csc = csc(&a, keep_a);
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .build()
            .expect("the settings are valid");
        let mut q = vec![0.0; nv];
        if soft {
            q[h] = 1.0;
        }
        let b = vec![0.0; m];
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let solver = DefaultSolver::new(&p_csc, &q, &a_csc, &b, &cones[..usize::from(m > 0)], settings).ok();
        Qp { solver, soft, horizon: h, u_max: s.u_max, f_max: s.f_max, p, a, q, b }
    }

    /// Solves the QP with q = 2𝐋z₀ (`gradient` = 𝐋z₀) and the force rows set by 𝐅z₀ (`f_start`)
    /// and the bound F_max + `widen`; the LP ignores `gradient` and `widen`.
    ///
    /// The solver sees x̃ = x/σ, with σ the size of the solution expected (`sigma` ≥ 1): the cost
    /// over σ², ½x̃ᵀ𝐏x̃ + (q/σ)ᵀx̃, and the rows 𝐀x̃ ≤ b/σ. 𝐏 and 𝐀 stay as they are, and a
    /// model whose commands reach 10⁴ N (the §IV.B walls model) gives the solver numbers of the
    /// same size as one whose commands stay near 1 N; unscaled, its size misled the solver's
    /// infeasibility test.
    pub(super) fn solve(&mut self, gradient: &[f64], f_start: &[f64], widen: f64, sigma: f64) -> Outcome {
        let h = self.horizon;
        if !self.soft {
            for i in 0..h {
                self.q[i] = 2.0 * gradient[i] / sigma;
            }
        }
        let widen = if self.soft { 0.0 } else { widen };
        let mut row = 0;
        if let Some(u_max) = self.u_max {
            self.b[..2 * h].fill(u_max);
            row = 2 * h;
        }
        if let Some(f_max) = self.f_max {
            for k in 0..h {
                self.b[row + k] = f_max + widen - f_start[k];
                self.b[row + h + k] = f_max + widen + f_start[k];
            }
            row += 2 * h;
        }
        if self.soft {
            self.b[row] = 0.0;
        }
        self.b.iter_mut().for_each(|b| *b /= sigma);
        let Some(solver) = self.solver.as_mut() else {
            return Outcome::Failed;
        };
        if (!self.soft && solver.update_q(&self.q).is_err()) || solver.update_b(&self.b).is_err() {
            return Outcome::Failed;
        }
        solver.solve();
        let sol = &solver.solution;
        match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved if sol.x.iter().all(|v| v.is_finite()) => {
                let (x, z, iterations) = (sol.x.clone(), sol.z.clone(), sol.iterations);
                let kkt = self.kkt(&x, &z);
                Outcome::Solved { x: x.iter().map(|v| v * sigma).collect(), iterations, kkt }
            }
            _ => Outcome::Failed,
        }
    }

    /// The KKT residuals of (x̃, z) for the problem the solver was given (each relative, so σ
    /// leaves them alone), from its data before the solver's own equilibration.
    fn kkt(&self, x: &[f64], z: &[f64]) -> Kkt {
        let x = DVector::from_column_slice(x);
        let z = DVector::from_column_slice(z);
        let q = DVector::from_column_slice(&self.q);
        let b = DVector::from_column_slice(&self.b);
        let px = &self.p * &x;
        let atz = self.a.transpose() * &z;
        let ax = &self.a * &x;
        let size = |v: &DVector<f64>| v.amax();
        let stationarity = (&px + &q + &atz).amax() / 1f64.max(size(&px)).max(size(&q)).max(size(&atz));
        let primal = (&ax - &b).iter().fold(0.0f64, |m, v| m.max(*v)) / 1f64.max(size(&ax)).max(size(&b));
        let dual = z.iter().fold(0.0f64, |m, v| m.max(-v)) / 1f64.max(size(&z));
        let gap = z.dot(&(&b - &ax)).abs();
        let cost = x.dot(&px).abs().max(q.dot(&x).abs()).max(1.0);
        Kkt { stationarity, primal, dual, complementarity: gap / cost }
    }
}
