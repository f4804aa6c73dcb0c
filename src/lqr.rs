//! Discrete-time infinite-horizon LQR (docs/method.md §7, §9; MATLAB `dlqr`):
//!
//! `S = AᵀSA − AᵀSB(R + BᵀSB)⁻¹BᵀSA + Q`, `K = (R + BᵀSB)⁻¹BᵀSA`, `u = −K·ψ`.
//!
//! The stabilizing solution is found by the structured doubling algorithm (SDA, Chu, Fan & Lin
//! 2005), which needs neither A invertible nor a QZ decomposition (nalgebra has none) and
//! converges quadratically whenever the symplectic pencil has no eigenvalue on the unit
//! circle. Written here because no crate solves the DARE on nalgebra types. The result is
//! checked — finite, small Riccati residual, A − BK Schur stable — and on failure the PBH test
//! names the mode that makes the problem unsolvable.

use crate::metrics::{eigenvalues, spectral_radius};
use nalgebra::{Complex, DMatrix};

/// Weights of the paper: Q = diag(100, 100, 100, 100, 0, …, 0), R = 1 (docs/method.md §7).
pub fn paper_q_diag(lifted_dim: usize) -> Vec<f64> {
    (0..lifted_dim)
        .map(|i| if i < 4 { 100.0 } else { 0.0 })
        .collect()
}
pub const PAPER_R: f64 = 1.0;

#[derive(Clone, Debug)]
pub struct LqrSolution {
    /// Stabilizing solution S of the DARE.
    pub s: DMatrix<f64>,
    /// Gain K (m × n).
    pub k: DMatrix<f64>,
    /// ‖Riccati residual‖_F / max(1, ‖S‖_F).
    pub residual: f64,
    pub iterations: usize,
    /// Spectral radius of A − BK (< 1).
    pub closed_loop_radius: f64,
}

/// Why no stabilizing LQR gain exists (or none was found).
#[derive(Clone, Debug, PartialEq)]
pub enum LqrError {
    /// Dimensions or values of A, B, Q, R are not usable.
    BadInput(String),
    /// An eigenvalue of A on or outside the unit circle that B cannot reach (PBH test).
    NotStabilizable { eigenvalue: Complex<f64> },
    /// An eigenvalue of A on the unit circle that Q does not see: the Riccati pencil has a
    /// unit-circle eigenvalue and no stabilizing solution exists.
    UnitCircleUnobservable { eigenvalue: Complex<f64> },
    /// The doubling iteration did not converge.
    NoConvergence { iterations: usize },
    /// The iteration produced NaN or infinity (A, B or Q too ill-conditioned).
    NonFinite,
    /// A solution was found but A − BK is not Schur stable.
    ClosedLoopUnstable { radius: f64 },
}

fn fmt_c(c: &Complex<f64>) -> String {
    if c.im.abs() < 1e-12 {
        format!("{:.6}", c.re)
    } else {
        format!(
            "{:.6} {} {:.6}i",
            c.re,
            if c.im < 0.0 { '-' } else { '+' },
            c.im.abs()
        )
    }
}

impl std::fmt::Display for LqrError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LqrError::BadInput(s) => write!(f, "LQR gain not obtainable: {s}"),
            LqrError::NotStabilizable { eigenvalue } => write!(
                f,
                "LQR gain not obtainable: the model has a mode with eigenvalue {} (|λ| = {:.6} ≥ 1) that the input \
                 cannot reach, so no controller can stabilise it; try fewer observables, a larger ε or another seed",
                fmt_c(eigenvalue),
                eigenvalue.norm()
            ),
            LqrError::UnitCircleUnobservable { eigenvalue } => write!(
                f,
                "LQR gain not obtainable: the model has a mode on the unit circle (eigenvalue {}) that the cost does \
                 not weigh, so the Riccati equation has no stabilizing solution; try fewer observables, a larger ε or \
                 another seed",
                fmt_c(eigenvalue)
            ),
            LqrError::NoConvergence { iterations } => write!(
                f,
                "LQR gain not obtainable: the Riccati iteration did not converge in {iterations} steps (a mode is \
                 numerically on the unit circle); try fewer observables or a larger ε"
            ),
            LqrError::NonFinite => write!(
                f,
                "LQR gain not obtainable: the Riccati iteration overflowed (the model is too ill-conditioned); try \
                 fewer observables or a larger ε"
            ),
            LqrError::ClosedLoopUnstable { radius } => write!(
                f,
                "LQR gain not obtainable: the computed gain leaves the model unstable (spectral radius of A − BK = \
                 {radius:.6}); try fewer observables, a larger ε or another seed"
            ),
        }
    }
}
impl std::error::Error for LqrError {}

/// ‖AᵀSA − AᵀSB(R + BᵀSB)⁻¹BᵀSA + Q − S‖_F / max(1, ‖S‖_F).
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    s: &DMatrix<f64>,
) -> f64 {
    let sa = mul(s, a);
    let bsa = mul(&b.transpose(), &sa);
    let rbsb = r + mul(&mul(&b.transpose(), s), b);
    let Some(lu) = rbsb.lu().try_inverse() else {
        return f64::INFINITY;
    };
    let res = mul(&a.transpose(), &sa) - mul(&mul(&bsa.transpose(), &lu), &bsa) + q - s;
    res.norm() / s.norm().max(1.0)
}

const MAX_ITER: usize = 100;

/// Solves the DARE for the stabilizing S and returns K. `b` is n × m, `r` is m × m.
pub fn dlqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<LqrSolution, LqrError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n
        || b.nrows() != n
        || q.shape() != (n, n)
        || r.shape() != (m, m)
        || n == 0
        || m == 0
    {
        return Err(LqrError::BadInput(format!(
            "A is {}×{}, B {}×{}, Q {}×{}, R {}×{}: A and Q must be n×n, B n×m and R m×m",
            a.nrows(),
            a.ncols(),
            b.nrows(),
            b.ncols(),
            q.nrows(),
            q.ncols(),
            r.nrows(),
            r.ncols()
        )));
    }
    if a.iter()
        .chain(b.iter())
        .chain(q.iter())
        .chain(r.iter())
        .any(|v| !v.is_finite())
    {
        return Err(LqrError::BadInput(
            "A, B, Q or R has a non-finite entry".into(),
        ));
    }
    let Some(rinv) = r.clone().cholesky().map(|c| c.inverse()) else {
        return Err(LqrError::BadInput(
            "R must be symmetric positive definite".into(),
        ));
    };
    let eye = DMatrix::<f64>::identity(n, n);
    let mut ak = a.clone();
    let mut gk = mul(&mul(b, &rinv), &b.transpose());
    let mut hk = q.clone();
    let mut iterations = 0;
    let mut converged = false;
    while iterations < MAX_ITER {
        iterations += 1;
        let w = &eye + mul(&gk, &hk);
        let lu = w.lu();
        let (Some(x1), Some(x2)) = (lu.solve(&ak), lu.solve(&gk)) else {
            return Err(diagnose(a, b, q).unwrap_or(LqrError::NonFinite));
        };
        let h_new = &hk + mul(&mul(&ak.transpose(), &hk), &x1);
        let g_new = &gk + mul(&mul(&ak, &x2), &ak.transpose());
        ak = mul(&ak, &x1);
        let dh = (&h_new - &hk).norm();
        hk = symmetrize(h_new);
        gk = symmetrize(g_new);
        if !hk.iter().all(|v| v.is_finite()) {
            return Err(diagnose(a, b, q).unwrap_or(LqrError::NonFinite));
        }
        if dh <= 1e-14 * hk.norm() {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(diagnose(a, b, q).unwrap_or(LqrError::NoConvergence { iterations }));
    }
    let s = hk;
    let bs = mul(&b.transpose(), &s);
    let rbsb = r + mul(&bs, b);
    let Some(k) = rbsb.lu().solve(&mul(&bs, a)) else {
        return Err(diagnose(a, b, q).unwrap_or(LqrError::NonFinite));
    };
    let closed = a - mul(b, &k);
    let radius = spectral_radius(&closed);
    if radius.is_nan() || radius >= 1.0 || !k.iter().all(|v| v.is_finite()) {
        return Err(diagnose(a, b, q).unwrap_or(LqrError::ClosedLoopUnstable { radius }));
    }
    let residual = dare_residual(a, b, q, r, &s);
    Ok(LqrSolution {
        s,
        k,
        residual,
        iterations,
        closed_loop_radius: radius,
    })
}

/// The memory of [`dlqr`] for a lifted dimension n, at its peak: the doubling iteration's
/// matrices and their products, or the PBH diagnosis's complex matrices and SVDs (n × 2n).
pub fn bytes(n: u64) -> u64 {
    let m = n.saturating_mul(n).saturating_mul(8);
    m.saturating_mul(40).saturating_add(n.saturating_mul(1024))
}

/// A·B with each entry summed over k in order from 0.0, one product and one sum at a time.
/// nalgebra hands products of matrices larger than 5 × 5 to `matrixmultiply`, whose native
/// kernels fuse multiply and add (FMA) where the CPU has it and block the sums by its
/// micro-kernel, while wasm has neither: the gain then differed from the page's in its last
/// bits (4e-15 of K at the paper's settings; at M = 50, where the DARE is ill-conditioned, the
/// closed-loop spectral radius read 1.07 natively and 1.26 in wasm). This product gives the same
/// bits everywhere, at sizes (n ≤ 5 + M) where its speed does not matter.
pub fn mul(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    assert_eq!(a.ncols(), b.nrows(), "mul: A is {}×{}, B {}×{}", a.nrows(), a.ncols(), b.nrows(), b.ncols());
    let (n, m) = (a.nrows(), b.ncols());
    let mut c = DMatrix::zeros(n, m);
    // Column-major: column j of C gathers the columns of A, each scaled by B(k, j), k in order
    // (entry by entry the same sum; the loop over i vectorises without reassociating).
    let (av, cv) = (a.as_slice(), c.as_mut_slice());
    for j in 0..m {
        let cj = &mut cv[j * n..(j + 1) * n];
        for k in 0..a.ncols() {
            let bkj = b[(k, j)];
            for (x, &aik) in cj.iter_mut().zip(&av[k * n..(k + 1) * n]) {
                *x += aik * bkj;
            }
        }
    }
    c
}

fn symmetrize(m: DMatrix<f64>) -> DMatrix<f64> {
    (&m + m.transpose()) * 0.5
}

/// PBH tests on the modes of A with |λ| ≥ 1: a mode B cannot reach (rank [A − λI, B] < n),
/// or a unit-circle mode Q cannot see (rank [A − λI; Q] < n).
pub fn diagnose(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>) -> Option<LqrError> {
    let n = a.nrows();
    let scale = a.norm().max(b.norm()).max(1.0);
    let tol = 1e-9 * scale;
    let ac = a.map(|v| Complex::new(v, 0.0));
    for lam in eigenvalues(a) {
        let modulus = lam.norm();
        if modulus < 1.0 - 1e-9 {
            continue;
        }
        let shifted = &ac - DMatrix::<Complex<f64>>::identity(n, n) * lam;
        let mut ctrb = DMatrix::<Complex<f64>>::zeros(n, n + b.ncols());
        ctrb.view_mut((0, 0), (n, n)).copy_from(&shifted);
        ctrb.view_mut((0, n), (n, b.ncols()))
            .copy_from(&b.map(|v| Complex::new(v, 0.0)));
        let smin = ctrb
            .singular_values()
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if smin < tol {
            return Some(LqrError::NotStabilizable { eigenvalue: lam });
        }
        if (modulus - 1.0).abs() < 1e-9 {
            let mut obsv = DMatrix::<Complex<f64>>::zeros(2 * n, n);
            obsv.view_mut((0, 0), (n, n)).copy_from(&shifted);
            obsv.view_mut((n, 0), (n, n))
                .copy_from(&q.map(|v| Complex::new(v, 0.0)));
            let smin = obsv
                .singular_values()
                .iter()
                .copied()
                .fold(f64::INFINITY, f64::min);
            if smin < tol {
                return Some(LqrError::UnitCircleUnobservable { eigenvalue: lam });
            }
        }
    }
    None
}
