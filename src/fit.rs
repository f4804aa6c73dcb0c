//! Model identification (docs/method.md §8): CCK — A by least squares on passive data, B analytic
//! (Δt/T in the filter row, paper eq. 45) — and DMDc, [A B] from actuated data.
//!
//! The regression `A = Y1·pinv(Y0)` (w = ψ(z_t), plus u for DMDc; y = ψ(z_{t+1})) is solved
//! from the streamed triangular factor of the Gram matrix Y0·Y0ᵀ ([`StreamQr`]), so the lifted
//! data set is never held. Samples are taken in fixed chunks merged in order, so the result
//! does not depend on the number of threads (and native and wasm agree).

use crate::data::Pairs;
use crate::isa::Isa;
use crate::observables::Observables;
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

mod simd;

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

/// Block length of the streamed QR update (rows of the block, stored column-major).
const BLOCK: usize = crate::observables::LIFT_BLOCK;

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
    r: Vec<f64>,
    /// W = Qᵀ·E, row-major p × q.
    w: Vec<f64>,
    /// Pending rows, column-major BLOCK × (p + q).
    block: Vec<f64>,
    filled: usize,
    pub samples: usize,
    /// The build of the block update (one this CPU has: [`Isa::available`]).
    isa: Isa,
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
    fn flush(&mut self) {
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
fn dot(a: &[f64], b: &[f64]) -> f64 {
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

/// Chunk size of the streamed accumulation (fixed, so results do not depend on threads).
pub const CHUNK: usize = 4096;

/// Streams the regression over `pairs` (chunks in parallel natively, merged in order). With
/// `nox` the x row and column are dropped (docs/method.md §8.1); with `with_u` the command is appended to
/// the regressor (DMDc).
pub fn accumulate(obs: &Observables, pairs: &Pairs, with_u: bool) -> StreamQr {
    accumulate_with(obs, pairs, with_u, true)
}

/// As [`accumulate`]; `wide` allows the vector builds of the chunk loop where the CPU has them
/// ([`Isa::best`]), otherwise the portable one. All builds give the same bits (no fused
/// operations, the same per-lane arithmetic; tested).
pub fn accumulate_with(obs: &Observables, pairs: &Pairs, with_u: bool, wide: bool) -> StreamQr {
    accumulate_isa(obs, pairs, with_u, if wide { Isa::best() } else { Isa::Portable })
}

/// As [`accumulate`] with a chosen build (one this CPU lacks runs the portable one). The
/// chunks are lifted a window at a time and merged in chunk order as each window ends, so that
/// only a window's streams are held, whatever N.
pub fn accumulate_isa(obs: &Observables, pairs: &Pairs, with_u: bool, isa: Isa) -> StreamQr {
    let (p, q) = widths(obs, with_u);
    let mut total = StreamQr::new(p, q);
    let chunks = chunk_count(pairs);
    let window = window(crate::par::threads());
    let mut first = true;
    for lo in (0..chunks).step_by(window) {
        for st in accumulate_part_isa(obs, pairs, with_u, lo..(lo + window).min(chunks), isa) {
            // Merge with the parts' build, so a portable accumulation stays portable throughout.
            if std::mem::take(&mut first) {
                total.isa = st.isa;
            }
            total.merge(st);
        }
    }
    total
}

/// Chunks lifted between two merges: enough for every thread to have work several times.
fn window(threads: usize) -> usize {
    8 * threads.max(1)
}

/// The memory of a fit with regressor and target widths p and q, at its peak: the streams of
/// a window of chunks (each with its block while it is lifted), the merged stream, and the
/// solve's SVD and the fitted matrices.
pub fn bytes(p: u64, q: u64, threads: u64) -> u64 {
    let stream = (p * p + p * q) * 8;
    let block = BLOCK as u64 * (p + q) * 8;
    let window = window(threads as usize) as u64;
    let lifting = window * (stream + block) + stream + block;
    let solve = (10 * p * p + 6 * p * q + 4 * q * q) * 8;
    lifting.max(solve + stream)
}

/// The number of fixed chunks the accumulation is split into ([`accumulate_part`]).
pub fn chunk_count(pairs: &Pairs) -> usize {
    pairs.len().div_ceil(CHUNK)
}

/// The regressor and target widths (p, q) of the stream for these observables.
fn widths(obs: &Observables, with_u: bool) -> (usize, usize) {
    let n = obs.lifted_dim();
    let off = usize::from(obs.nox);
    (n - off + usize::from(with_u), n - off)
}

/// The streams of chunks `chunks` (each flushed), for another worker to [`merge_parts`] with
/// the rest in chunk order: a page's second worker lifts half the samples. Merged in order,
/// the parts give [`accumulate`]'s bits wherever they were computed.
pub fn accumulate_part(obs: &Observables, pairs: &Pairs, with_u: bool, chunks: std::ops::Range<usize>) -> Vec<StreamQr> {
    accumulate_part_isa(obs, pairs, with_u, chunks, Isa::best())
}

fn accumulate_part_isa(obs: &Observables, pairs: &Pairs, with_u: bool, chunks: std::ops::Range<usize>, isa: Isa) -> Vec<StreamQr> {
    let isa = if Isa::available().contains(&isa) { isa } else { Isa::Portable };
    let (p, q) = widths(obs, with_u);
    let idx: Vec<usize> = chunks.filter(|&c| c * CHUNK < pairs.len()).collect();
    crate::par::map(&idx, |&ci| {
        let lo = ci * CHUNK;
        let hi = (lo + CHUNK).min(pairs.len());
        // A stale retrain (`crate::cancel`) skips its remaining chunks: the stream then holds
        // fewer samples than the data, and `pipeline::finish` reports the retrain cancelled.
        if crate::cancel::requested() {
            return StreamQr::new(p, q);
        }
        let mut st = match isa {
            // SAFETY: the CPU has the features (`Isa::available` above).
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { chunk_avx512(obs, pairs, lo, hi, p, q) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { chunk_avx2(obs, pairs, lo, hi, p, q) },
            _ => chunk(obs, pairs, lo, hi, p, q, isa),
        };
        st.flush();
        // A flushed stream's block is empty scratch: not kept until the merge.
        st.block = Vec::new();
        st
    })
}

/// The streams of consecutive chunks merged in order (TSQR): [`accumulate`]'s result.
pub fn merge_parts(obs: &Observables, with_u: bool, parts: Vec<StreamQr>) -> StreamQr {
    let (p, q) = widths(obs, with_u);
    let mut total = StreamQr::new(p, q);
    // Merge with the parts' build, so a portable accumulation stays portable throughout.
    if let Some(first) = parts.first() {
        total.isa = first.isa;
    }
    for st in parts {
        total.merge(st);
    }
    total
}

/// Lift and QR-update samples `lo..hi` (one chunk): each block of rows is lifted straight into
/// the QR block, a column (one lifted component over the block's samples) at a time.
#[inline(always)]
fn chunk(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize, isa: Isa) -> StreamQr {
    let off = usize::from(obs.nox);
    let with_u = p > q;
    let mut st = StreamQr::new(p, q);
    st.isa = isa;
    let mut scratch = [[0.0; BLOCK]; crate::observables::N_STATE];
    let mut s = lo;
    while s < hi {
        let nb = (hi - s).min(BLOCK);
        debug_assert_eq!(st.filled, 0);
        obs.lift_columns_in(&pairs.x_t[s..s + nb], off, &mut st.block, BLOCK, &mut scratch);
        if with_u {
            st.block[q * BLOCK..q * BLOCK + nb].copy_from_slice(&pairs.u[s..s + nb]);
        }
        obs.lift_columns_in(&pairs.x_tp1[s..s + nb], off, &mut st.block[p * BLOCK..], BLOCK, &mut scratch);
        st.filled = nb;
        st.samples += nb;
        if nb == BLOCK {
            st.flush();
        }
        s += nb;
    }
    st
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn chunk_avx2(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize) -> StreamQr {
    chunk(obs, pairs, lo, hi, p, q, Isa::Avx2)
}

/// Eight-lane vectors for the lift's exp, √ and division and the QR's dots and updates.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
unsafe fn chunk_avx512(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize) -> StreamQr {
    chunk(obs, pairs, lo, hi, p, q, Isa::Avx512)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook block update: each reflection applied to every later column before the
    /// next is formed (the update before the panels).
    fn flush_plain(st: &mut StreamQr) {
        let (p, q, nb) = (st.p, st.q, st.filled);
        let mut v = [0.0f64; BLOCK];
        for j in 0..p {
            let col = &st.block[j * BLOCK..j * BLOCK + nb];
            let sigma = dot(col, col);
            if sigma == 0.0 {
                continue;
            }
            let alpha = st.r[j * p + j];
            let norm = (alpha * alpha + sigma).sqrt();
            let beta = if alpha > 0.0 { -norm } else { norm };
            let v0 = alpha - beta;
            let tau = (beta - alpha) / beta;
            for (vb, x) in v[..nb].iter_mut().zip(col) {
                *vb = x / v0;
            }
            st.r[j * p + j] = beta;
            for c in j + 1..p + q {
                let top = if c < p { &mut st.r[j * p + c] } else { &mut st.w[j * q + (c - p)] };
                let colc = &mut st.block[c * BLOCK..c * BLOCK + nb];
                let t = tau * (*top + dot(&v[..nb], colc));
                *top -= t;
                for (vb, x) in v[..nb].iter().zip(colc.iter_mut()) {
                    *x -= t * vb;
                }
            }
        }
        st.filled = 0;
    }

    /// The chunk loop lifts whole blocks into the QR block; pushing the samples one at a time
    /// through `lift_into` must give the same factors bit for bit (CCK and DMDc, nox or not).
    #[test]
    fn block_lift_equals_sample_by_sample_pushes() {
        use crate::observables::Kernel;
        for (nox, with_u, m, n) in [(true, false, 3, 1000), (false, false, 9, 4096 + 130), (false, true, 20, 777), (true, true, 1, 64)] {
            let mut rng = crate::rng::MatlabRng::new(m as u32);
            let mut pairs = Pairs { x_t: Vec::new(), x_tp1: Vec::new(), u: Vec::new() };
            for _ in 0..n {
                let z: [f64; 5] = std::array::from_fn(|_| rng.uniform(-2.0, 2.0));
                pairs.x_tp1.push(z.map(|v| v * 0.9 + 0.01));
                pairs.x_t.push(z);
                pairs.u.push(if with_u { rng.uniform(-5.0, 5.0) } else { 0.0 });
            }
            let d = if nox { 4 } else { 5 };
            let centers: Vec<Vec<f64>> = (0..m).map(|_| (0..d).map(|_| rng.uniform(-2.0, 2.0)).collect()).collect();
            for obs in [
                Observables::new(Kernel::Authors, 1.3, nox, &centers).unwrap(),
                Observables::new(Kernel::Gaussian, 0.7, nox, &centers).unwrap().centered(),
                Observables::new(Kernel::Authors, 0.9, nox, &centers).unwrap().with_scale(&vec![0.5; d]).unwrap(),
            ] {
                let mut fast = accumulate(&obs, &pairs, with_u);
                let nl = obs.lifted_dim();
                let off = usize::from(nox);
                let (p, q) = (nl - off + usize::from(with_u), nl - off);
                let mut slow = StreamQr::new(p, q);
                let mut part = StreamQr::new(p, q);
                let (mut psi0, mut psi1) = (vec![0.0; nl + 1], vec![0.0; nl]);
                for s in 0..n {
                    obs.lift_into(&pairs.x_t[s], &mut psi0[..nl]);
                    obs.lift_into(&pairs.x_tp1[s], &mut psi1);
                    psi0[nl] = pairs.u[s];
                    part.push(&psi0[off..off + p], &psi1[off..]);
                    if (s + 1) % CHUNK == 0 || s + 1 == n {
                        slow.merge(std::mem::replace(&mut part, StreamQr::new(p, q)));
                    }
                }
                assert_eq!(fast.factors(), slow.factors(), "nox {nox}, u {with_u}, M {m}");
            }
        }
    }

    #[test]
    fn every_build_of_the_panel_update_gives_the_portable_bits_and_the_textbook_factors() {
        // Every build of the block update (portable, AVX2, AVX-512, simd128: whichever this CPU
        // or wasm build has) against the portable one, bit for bit, and against the textbook
        // update (reflection after reflection) to rounding; p not a multiple of the panel,
        // p + q odd, a last block not a multiple of 8 rows, zero columns (skipped reflections,
        // also the first of a panel) and signed zeros.
        for isa in Isa::available() {
            for (p, q, n) in [(14, 14, 1000), (8, 7, 333), (55, 55, 700), (3, 1, 67), (6, 5, 128), (9, 2, 200)] {
                let mut rng = crate::rng::MatlabRng::new(p as u32);
                let rows: Vec<(Vec<f64>, Vec<f64>)> = (0..n)
                    .map(|s| {
                        let mut w: Vec<f64> = (0..p).map(|_| rng.uniform(-1.0, 1.0)).collect();
                        // Columns that are zero in the first blocks, and a -0.0 now and then.
                        if s < 200 {
                            w[p / 2] = if s % 3 == 0 { -0.0 } else { 0.0 };
                            if p > 4 {
                                w[4] = 0.0;
                            }
                        }
                        (w, (0..q).map(|_| rng.uniform(-1.0, 1.0)).collect())
                    })
                    .collect();
                let (mut a, mut port, mut b) = (StreamQr::new(p, q), StreamQr::new(p, q), StreamQr::new(p, q));
                a.isa = isa;
                port.isa = Isa::Portable;
                for (w, y) in &rows {
                    a.push(w, y);
                    port.push(w, y);
                    // The textbook reference: fill b's block by hand and flush it the plain way.
                    let k = b.filled;
                    for (j, &x) in w.iter().enumerate() {
                        b.block[j * BLOCK + k] = x;
                    }
                    for (j, &x) in y.iter().enumerate() {
                        b.block[(p + j) * BLOCK + k] = x;
                    }
                    b.filled += 1;
                    b.samples += 1;
                    if b.filled == BLOCK {
                        flush_plain(&mut b);
                    }
                }
                a.flush();
                port.flush();
                flush_plain(&mut b);
                let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a.r), bits(&port.r), "{isa:?}: p = {p}, q = {q}");
                assert_eq!(bits(&a.w), bits(&port.w), "{isa:?}: p = {p}, q = {q}");
                // The same factors as the textbook order to rounding (both are Householder QRs
                // with the same reflections), relative to the largest entry.
                for (x, y) in [(&a.r, &b.r), (&a.w, &b.w)] {
                    let scale = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    let err = x.iter().zip(y.iter()).fold(0.0f64, |m, (u, v)| m.max((u - v).abs()));
                    assert!(err <= 1e-13 * scale, "{isa:?}: p = {p}, q = {q}: {err:e} against {scale:e}");
                }
                // And a QR of the rows: RᵀR = DᵀD, RᵀW = DᵀE.
                let d = DMatrix::from_fn(n, p, |i, j| rows[i].0[j]);
                let e = DMatrix::from_fn(n, q, |i, j| rows[i].1[j]);
                let r = DMatrix::from_row_slice(p, p, &a.r);
                let wm = DMatrix::from_row_slice(p, q, &a.w);
                let (g, h) = (d.transpose() * &d, d.transpose() * &e);
                assert!((r.transpose() * &r - &g).amax() <= 1e-12 * g.amax(), "{isa:?}: p = {p}: RᵀR");
                assert!((r.transpose() * &wm - &h).amax() <= 1e-12 * g.amax(), "{isa:?}: p = {p}: RᵀW");
            }
        }
    }
}
