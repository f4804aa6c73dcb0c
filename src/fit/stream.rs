//! The streamed least squares of the fit: a Householder QR of the regressor rows, updated a
//! block of rows at a time, that keeps only R and Qᵀ·E (docs/method.md §8.4).

use super::simd;
use crate::isa::Isa;
use crate::observables::Observables;
use nalgebra::DMatrix;

/// Block length of the streamed QR update (rows of the block, stored column-major).
pub(super) const BLOCK: usize = crate::observables::LIFT_BLOCK;

/// Streamed least squares `min ‖D·Xᵀ − E‖` with D = [w_sᵀ] (N × p) and E = [y_sᵀ] (N × q),
/// by a Householder QR updated block by block: it keeps R (p × p, upper triangular, with
/// RᵀR = Y0·Y0ᵀ, the Gram matrix) and W = Qᵀ·E (p × q), never the lifted data. Unlike the
/// normal equations it does not square the condition number, so on the authors' data
/// (cond(Y0·Y0ᵀ) ≈ 10⁴–10⁵) the fit agrees with MATLAB's `Y1·pinv(Y0)` to ~1e-14.
#[derive(Clone, Debug)]
pub struct StreamQr {
    pub p: usize,
    pub q: usize,
    /// R, row-major p × p.
    pub(super) r: Vec<f64>,
    /// W = Qᵀ·E, row-major p × q.
    pub(super) w: Vec<f64>,
    /// Pending rows, column-major BLOCK × (p + q).
    pub(super) block: Vec<f64>,
    pub(super) filled: usize,
    pub samples: usize,
    /// The build of the block update (one this CPU has: [`Isa::available`]).
    pub(super) isa: Isa,
}

impl StreamQr {
    pub fn new(p: usize, q: usize) -> StreamQr {
        StreamQr {
            p,
            q,
            r: vec![0.0; p * p],
            w: vec![0.0; p * q],
            block: vec![0.0; BLOCK * (p + q)],
            filled: 0,
            samples: 0,
            isa: Isa::best(),
        }
    }

    /// An empty stream of the widths the regression of these observables has (with the DMDc
    /// input column when `with_u`).
    pub fn new_for(obs: &Observables, with_u: bool) -> StreamQr {
        let (p, q) = widths(obs, with_u);
        StreamQr::new(p, q)
    }

    /// Adds one sample: regressor w (length p) and target y (length q).
    #[inline(always)]
    pub fn push(&mut self, w: &[f64], y: &[f64]) {
        let b = self.filled;
        for (j, &v) in w.iter().enumerate() {
            self.block[j * BLOCK + b] = v;
        }
        for (j, &v) in y.iter().enumerate() {
            self.block[(self.p + j) * BLOCK + b] = v;
        }
        self.filled += 1;
        self.samples += 1;
        if self.filled == BLOCK {
            self.flush();
        }
    }

    /// Folds the pending rows into R and W: Householder reflections on [R W; block], each
    /// touching row j of R and the block rows only (R is already triangular). A full block
    /// goes to the vector build of this stream's [`Isa`] (the same bits, `fit::simd`).
    #[inline(always)]
    pub(super) fn flush(&mut self) {
        if self.filled == BLOCK {
            let (r, w, block, p, q) = (&mut self.r, &mut self.w, &mut self.block, self.p, self.q);
            let done = match self.isa {
                // SAFETY: `isa` is one the CPU has (set from `Isa::best` or a checked choice).
                #[cfg(target_arch = "x86_64")]
                Isa::Avx512 => {
                    unsafe { simd::flush_avx512(r, w, block, p, q) };
                    true
                }
                #[cfg(target_arch = "x86_64")]
                Isa::Avx2 => {
                    unsafe { simd::flush_avx2(r, w, block, p, q) };
                    true
                }
                #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
                Isa::Simd128 => {
                    simd::flush_simd128(r, w, block, p, q);
                    true
                }
                _ => false,
            };
            if done {
                self.filled = 0;
                return;
            }
        }
        self.flush_portable();
    }

    /// [`flush`](Self::flush) in plain Rust (any block length): the arithmetic of every build
    /// (`fit::simd`'s note). The reflections go in panels of [`simd::PANEL`]: formed one after
    /// another on the panel's own columns, then applied to each later column together, from the
    /// dots of the column as it is and the panel's reflector dots g_ab = v_a·v_b.
    #[inline(always)]
    fn flush_portable(&mut self) {
        const P: usize = simd::PANEL;
        let (p, q, nb) = (self.p, self.q, self.filled);
        if nb == 0 {
            return;
        }
        let mut v = [[0.0f64; BLOCK]; P];
        let mut j = 0;
        while j < p {
            let jb = P.min(p - j);
            // The panel's formed reflections: (row k, τ), reflector a in v[a], g[a][b] = v_a·v_b.
            let (mut ks, mut taus, mut g, mut na) = ([0usize; P], [0.0f64; P], [[0.0f64; P]; P], 0);
            for k in j..j + jb {
                let col = &self.block[k * BLOCK..k * BLOCK + nb];
                let sigma = dot(col, col);
                if sigma == 0.0 {
                    continue;
                }
                let (beta, v0, tau) = simd::reflector(self.r[k * p + k], sigma);
                for (vb, x) in v[na][..nb].iter_mut().zip(col) {
                    *vb = x / v0;
                }
                self.r[k * p + k] = beta;
                for c in k + 1..j + jb {
                    let top = simd::top(&mut self.r, &mut self.w, p, q, k, c);
                    let colc = &mut self.block[c * BLOCK..c * BLOCK + nb];
                    let t = tau * (*top + dot(&v[na][..nb], colc));
                    *top -= t;
                    for (vb, x) in v[na][..nb].iter().zip(colc.iter_mut()) {
                        *x -= t * vb;
                    }
                }
                for b in 0..na {
                    g[na][b] = dot(&v[na][..nb], &v[b][..nb]);
                }
                (ks[na], taus[na]) = (k, tau);
                na += 1;
            }
            for c in j + jb..p + q {
                let colc = &mut self.block[c * BLOCK..c * BLOCK + nb];
                let mut t = [0.0f64; P];
                for a in 0..na {
                    let top = simd::top(&mut self.r, &mut self.w, p, q, ks[a], c);
                    let mut s = *top + dot(&v[a][..nb], colc);
                    for b in 0..a {
                        s -= t[b] * g[a][b];
                    }
                    t[a] = taus[a] * s;
                    *top -= t[a];
                }
                for (i, x) in colc.iter_mut().enumerate() {
                    for a in 0..na {
                        *x -= t[a] * v[a][i];
                    }
                }
            }
            j += jb;
        }
        self.filled = 0;
    }

    /// Appends another stream's rows (TSQR: the rows of [R_b W_b] stand for its samples).
    pub fn merge(&mut self, mut other: StreamQr) {
        other.flush();
        let samples = self.samples + other.samples;
        for i in 0..other.p {
            let (ri, wi) = (
                &other.r[i * other.p..(i + 1) * other.p],
                &other.w[i * other.q..(i + 1) * other.q],
            );
            if ri.iter().any(|&x| x != 0.0) || wi.iter().any(|&x| x != 0.0) {
                self.push(ri, wi);
            }
        }
        self.samples = samples;
    }

    /// The stream as numbers, for another worker: [p, q, samples, R row by row, W row by row]
    /// (pending rows folded in first).
    pub fn to_flat(&mut self) -> Vec<f64> {
        self.flush();
        let mut v = vec![self.p as f64, self.q as f64, self.samples as f64];
        v.extend_from_slice(&self.r);
        v.extend_from_slice(&self.w);
        v
    }

    /// [`to_flat`](Self::to_flat)'s inverse; an error names what does not fit.
    pub fn from_flat(v: &[f64]) -> Result<StreamQr, String> {
        let bad = || "a fit part from the other worker is malformed".to_string();
        let int = |x: f64| (x >= 0.0 && x.fract() == 0.0 && x < 1e12).then_some(x as usize);
        let (Some(p), Some(q), Some(samples)) = (v.first().copied().and_then(int), v.get(1).copied().and_then(int), v.get(2).copied().and_then(int)) else {
            return Err(bad());
        };
        if p == 0 || p > 4096 || q > 4096 || v.len() != 3 + p * p + p * q {
            return Err(bad());
        }
        let mut st = StreamQr::new(p, q);
        st.r.copy_from_slice(&v[3..3 + p * p]);
        st.w.copy_from_slice(&v[3 + p * p..]);
        st.samples = samples;
        Ok(st)
    }

    /// Streams written one after another by [`to_flat`](Self::to_flat) (each header gives its
    /// length), as a worker sends its fit parts in one array; an error if any does not fit.
    pub fn many_from_flat(mut v: &[f64]) -> Result<Vec<StreamQr>, String> {
        let mut out = Vec::new();
        while !v.is_empty() {
            let int = |x: Option<&f64>| x.filter(|x| **x >= 0.0 && x.fract() == 0.0 && **x <= 4096.0).map(|&x| x as usize);
            let len = match (int(v.first()), int(v.get(1))) {
                (Some(p), Some(q)) => 3 + p * p + p * q,
                _ => return Err("a fit part from the other worker is malformed".into()),
            };
            let (one, rest) = v.split_at(len.min(v.len()));
            out.push(StreamQr::from_flat(one)?);
            v = rest;
        }
        Ok(out)
    }

    /// The triangular factor R (RᵀR = Σ w wᵀ) and W = Qᵀ·E.
    pub fn factors(&mut self) -> (DMatrix<f64>, DMatrix<f64>) {
        self.flush();
        (
            DMatrix::from_row_slice(self.p, self.p, &self.r),
            DMatrix::from_row_slice(self.p, self.q, &self.w),
        )
    }

    /// Solves for X (q × p): back substitution when R has full numerical rank, otherwise the
    /// minimum-norm solution with MATLAB's `pinv` truncation, tolerance max(N, p)·σ_max·eps on
    /// the singular values of Y0 (= those of R). `ridge` adds Tikhonov regularisation λ·I to
    /// the Gram matrix (0 = the paper's plain least squares).
    pub fn solve(&mut self, ridge: f64) -> Result<Solve, String> {
        if ridge > 0.0 {
            let s = ridge.sqrt();
            let zeros = vec![0.0; self.q];
            let mut e = vec![0.0; self.p];
            let n = self.samples;
            for i in 0..self.p {
                e.iter_mut().for_each(|x| *x = 0.0);
                e[i] = s;
                self.push(&e, &zeros);
            }
            self.samples = n;
        }
        let (r, w) = self.factors();
        if r.iter().chain(w.iter()).any(|v| !v.is_finite()) {
            return Err(
                "the regression is not finite (the data or the observables overflow)".into(),
            );
        }
        let p = self.p;
        let svd = r.clone().svd(true, true);
        let smax = svd.singular_values.iter().copied().fold(0.0, f64::max);
        let smin = svd
            .singular_values
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        if smax <= 0.0 {
            return Err("the regression matrix is zero: every observable vanishes on the data (ε is too small for the \
                        data, or there are no samples)"
                .into());
        }
        let tol = self.samples.max(p) as f64 * smax * f64::EPSILON;
        let condition = if smin > 0.0 {
            (smax / smin).powi(2)
        } else {
            f64::INFINITY
        };
        if smin > tol {
            if let Some(xt) = r.solve_upper_triangular(&w) {
                return Ok(Solve {
                    x: xt.transpose(),
                    condition,
                    used_pinv: false,
                    rank: p,
                });
            }
        }
        let (u, vt) = (svd.u.as_ref().unwrap(), svd.v_t.as_ref().unwrap());
        let mut xt = DMatrix::zeros(p, self.q);
        let mut rank = 0;
        for (k, &s) in svd.singular_values.iter().enumerate() {
            if s > tol {
                rank += 1;
                // R⁺ = Σ_k v_k u_kᵀ / σ_k, so Xᵀ = R⁺·W.
                let coef = u.column(k).transpose() * &w / s;
                xt += vt.row(k).transpose() * coef;
            }
        }
        Ok(Solve {
            x: xt.transpose(),
            condition,
            used_pinv: true,
            rank,
        })
    }
}

/// Dot product with four partial sums: breaks the add-latency chain so the loop runs at
/// vector throughput (the summation order is fixed, so results stay deterministic): partial
/// sum l adds the products of rows l, l + 4, … in order from 0.0, then
/// ((s0 + s2) + (s1 + s3)) + the rest in order. The block update's vector builds form the same
/// sums (`fit::simd`).
#[inline(always)]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    ((acc[0] + acc[2]) + (acc[1] + acc[3])) + tail
}

/// How the least-squares problem was solved.
#[derive(Clone, Debug, PartialEq)]
pub struct Solve {
    /// X = Y1·pinv(Y0) (q × p).
    pub x: DMatrix<f64>,
    /// cond(Y0·Y0ᵀ) = (σ_max/σ_min)² (∞ when singular).
    pub condition: f64,
    pub used_pinv: bool,
    pub rank: usize,
}

/// The regressor and target widths (p, q) of the stream for these observables.
pub(super) fn widths(obs: &Observables, with_u: bool) -> (usize, usize) {
    let n = obs.lifted_dim();
    let off = usize::from(obs.nox);
    (n - off + usize::from(with_u), n - off)
}
