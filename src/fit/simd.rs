//! Explicit vector builds of [`StreamQr`](super::StreamQr)'s block update for a full block
//! (`BLOCK` = 64 rows). Each dot's four partial sums are one vector [`Quad`]: one AVX2
//! register (also in the AVX-512 build) or two simd128 ones, so a 64-row dot is sixteen
//! multiplies and adds. The arithmetic is the portable code's (`StreamQr::flush_portable`),
//! lane for lane: partial sum l adds the products of rows l, l + 4, … in order from 0.0, then
//! ((s0 + s2) + (s1 + s3)) + 0.0 (the empty tail); updates are x − t·v, one product at a
//! time, and v = x / v₀, nothing fused. So every build gives the same bits (tested in `fit` and
//! `tests/pipeline.rs`). Four partial sums rather than eight: a panel's four dots then take
//! eight simd128 registers, where with eight sums they took all 16 that V8 gives wasm and
//! spilled (docs/performance.md, "Why the code is shaped so").
//!
//! The reflections go in panels of [`PANEL`] = 4 ([`flush_panel`]). A panel's reflections are
//! formed one after another on its own columns (reflection k from column k as the earlier ones
//! left it, and applied to the panel's later columns). Then they reach every later column
//! together ([`apply_panel`]): one sweep forms the four dots d_a = v_a·x of the column as it
//! is; the scalars t_a = τ_a·((top_a + d_a) − Σ_{b<a} t_b·g_ab) follow in order, with the
//! panel's reflector dots g_ab = v_a·v_b formed once a block; a second sweep subtracts
//! t_0·v_0, …, t_3·v_3. These are the same reflections as applied one by one (the textbook
//! order, blocked Householder in the manner of the compact WY form): v_a·(x − Σ_b t_b·v_b) =
//! d_a − Σ_b t_b·g_ab, and row a of R and W is touched by reflection a alone. They round
//! differently (the tests check the factors against the textbook order to 10⁻¹³ and against
//! RᵀR = DᵀD), and they read a column twice a panel instead of eight times and write it once
//! instead of four (docs/performance.md has what that gained).

use crate::observables::LIFT_BLOCK as BLOCK;

/// The scalar part of one reflection: from R(j, j) = α and σ = ‖block column j‖², the new
/// diagonal β, the divisor v₀ of the reflector and τ (every build, the portable one included).
#[inline(always)]
pub(super) fn reflector(alpha: f64, sigma: f64) -> (f64, f64, f64) {
    let norm = (alpha * alpha + sigma).sqrt();
    let beta = if alpha > 0.0 { -norm } else { norm };
    (beta, alpha - beta, (beta - alpha) / beta)
}

/// R(j, c) for c < p, else W(j, c − p): the top entry the reflection of column c updates.
#[inline(always)]
pub(super) fn top<'a>(r: &'a mut [f64], w: &'a mut [f64], p: usize, q: usize, j: usize, c: usize) -> &'a mut f64 {
    if c < p {
        &mut r[j * p + c]
    } else {
        &mut w[j * q + (c - p)]
    }
}

/// Four f64 lanes (rows 4i … 4i + 3 of a block column) in whatever registers an instruction
/// set has. Every method is one IEEE operation per lane. The methods are `unsafe`: they need the
/// instruction set, and the pointers must hold four values.
trait Quad: Copy {
    unsafe fn load(p: *const f64) -> Self;
    unsafe fn store(self, p: *mut f64);
    unsafe fn splat(x: f64) -> Self;
    unsafe fn add(self, o: Self) -> Self;
    unsafe fn sub(self, o: Self) -> Self;
    unsafe fn mul(self, o: Self) -> Self;
    unsafe fn div(self, o: Self) -> Self;
    /// ((s0 + s2) + (s1 + s3)) + 0.0: the portable `dot`'s sum.
    unsafe fn reduce(self) -> f64;
}

/// Quads in a block column.
const G: usize = BLOCK / 4;

/// A column or a reflector's block part as quads.
type Col<Q> = [Q; G];

/// The four partial sums of column `col` against the reflector `v` (the portable `dot`).
#[inline(always)]
unsafe fn dot<Q: Quad>(v: &Col<Q>, col: *const f64) -> Q {
    let mut acc = Q::splat(0.0);
    for (i, &vi) in v.iter().enumerate() {
        acc = acc.add(vi.mul(Q::load(col.add(4 * i))));
    }
    acc
}

/// The four partial sums of two reflectors' dot (the portable `dot`).
#[inline(always)]
unsafe fn dot_vv<Q: Quad>(a: &Col<Q>, b: &Col<Q>) -> Q {
    let mut acc = Q::splat(0.0);
    for (x, y) in a.iter().zip(b) {
        acc = acc.add(x.mul(*y));
    }
    acc
}

/// Reflection k (v, τ) applied to column `c`: t = τ·(top + v·x), top −= t, x −= t·v (within a
/// panel, where each reflection is formed on the column the previous ones left).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn apply<Q: Quad>(r: &mut [f64], w: &mut [f64], base: *mut f64, (p, q): (usize, usize), k: usize, v: &Col<Q>, tau: f64, c: usize) {
    let col = base.add(c * BLOCK);
    let tp = top(r, w, p, q, k, c);
    let t = tau * (*tp + dot(v, col).reduce());
    *tp -= t;
    let tv = Q::splat(t);
    for (i, &vi) in v.iter().enumerate() {
        let y = col.add(4 * i);
        Q::load(y).sub(tv.mul(vi)).store(y);
    }
}

/// Reflections per panel: the panel's reflections reach each later column together
/// ([`flush_panel`]). Part of the arithmetic: every build uses it.
pub(super) const PANEL: usize = 4;

/// One panel's formed reflections: row k of R they start at, the reflector's block part v and
/// τ, in order (a zero column's reflection is skipped, as in the portable code).
struct Panel<Q> {
    k: [usize; PANEL],
    v: [Col<Q>; PANEL],
    tau: [f64; PANEL],
    n: usize,
    /// g[a][b] = v_a·v_b (b < a), the dot's sum.
    g: [[f64; PANEL]; PANEL],
}

/// The panel's NA reflections applied to the NC columns `cols` (indices into the block): for
/// each column, the dots d_a = v_a·x of the column as it is, in one sweep (the sums in
/// registers); then in order t_a = τ_a·((top_a + d_a) − t_0·g_a0 − … − t_(a−1)·g_a(a−1)) and
/// top_a −= t_a; then one sweep x −= t_0·v_0, −= t_1·v_1, … The same reflections as applied
/// one by one (v_a·(x − Σ t_b·v_b) = d_a − Σ t_b·g_ab; row a of R is touched by reflection a
/// only), rounded differently, with the column read twice instead of eight times and written
/// once instead of four.
#[inline(always)]
unsafe fn apply_panel<Q: Quad, const NA: usize, const NC: usize, const SWEEP: usize>(r: &mut [f64], w: &mut [f64], base: *mut f64, pq: (usize, usize), pn: &Panel<Q>, cols: [usize; NC]) {
    let ptr: [*mut f64; NC] = cols.map(|c| base.add(c * BLOCK));
    // The dots, SWEEP reflections a sweep over the NC columns: each dot's sums are the same
    // either way (the rows in order into its own accumulator); only the registers a sweep holds
    // differ.
    let mut acc = [[Q::splat(0.0); NA]; NC];
    for s in 0..NA.div_ceil(SWEEP) {
        let mut part = [[Q::splat(0.0); SWEEP]; NC];
        for i in 0..G {
            let x: [Q; NC] = ptr.map(|p| Q::load(p.add(4 * i)));
            for k in 0..SWEEP {
                let a = s * SWEEP + k;
                if a < NA {
                    let v = pn.v[a][i];
                    for (pc, &xc) in part.iter_mut().zip(&x) {
                        pc[k] = pc[k].add(v.mul(xc));
                    }
                }
            }
        }
        for (accc, pc) in acc.iter_mut().zip(&part) {
            for k in 0..SWEEP {
                if s * SWEEP + k < NA {
                    accc[s * SWEEP + k] = pc[k];
                }
            }
        }
    }
    let mut t = [[0.0f64; NA]; NC];
    for (m, &c) in cols.iter().enumerate() {
        for a in 0..NA {
            let tp = top(r, w, pq.0, pq.1, pn.k[a], c);
            let mut s = *tp + acc[m][a].reduce();
            for b in 0..a {
                s -= t[m][b] * pn.g[a][b];
            }
            t[m][a] = pn.tau[a] * s;
            *tp -= t[m][a];
        }
    }
    // The updates column by column (their t in registers, the reflectors reloaded).
    for (p, tc) in ptr.iter().zip(&t) {
        let tv = tc.map(|x| Q::splat(x));
        for i in 0..G {
            let y = p.add(4 * i);
            let mut x = Q::load(y);
            for a in 0..NA {
                x = x.sub(tv[a].mul(pn.v[a][i]));
            }
            x.store(y);
        }
    }
}

/// [`apply_panel`] for the panel's number of reflections (1 to 4).
#[inline(always)]
unsafe fn apply_panel_n<Q: Quad, const NC: usize, const SWEEP: usize>(r: &mut [f64], w: &mut [f64], base: *mut f64, pq: (usize, usize), pn: &Panel<Q>, cols: [usize; NC]) {
    match pn.n {
        4 => apply_panel::<Q, 4, NC, SWEEP>(r, w, base, pq, pn, cols),
        3 => apply_panel::<Q, 3, NC, SWEEP>(r, w, base, pq, pn, cols),
        2 => apply_panel::<Q, 2, NC, SWEEP>(r, w, base, pq, pn, cols),
        1 => apply_panel::<Q, 1, NC, SWEEP>(r, w, base, pq, pn, cols),
        _ => {}
    }
}

/// The shape of [`flush_panel`]'s sweeps: NC columns at a time, the dots of SWEEP of a panel's
/// reflections a sweep over them (the arithmetic is the same for every shape).
///
/// Natively one column, all four dots a sweep: two columns at a time (their eight dots in
/// registers, each reflector quad loaded once for both) ran slower there.
///
/// In wasm two columns, two dots a sweep: with one column and four dots V8 kept two of the
/// eight sums on the stack (the loop's hottest instruction was the reload of one), as LLVM
/// loads a step's five quads before its products; two columns and two dots hold eight sums,
/// four column quads and four reflector quads, and each reflector quad serves both columns.
/// docs/performance.md has the shapes measured against each other.
#[cfg(not(target_arch = "wasm32"))]
const SHAPE: (usize, usize) = (1, PANEL);
#[cfg(target_arch = "wasm32")]
const SHAPE: (usize, usize) = (2, 2);

/// The block update of a full block, panel by panel: a panel's reflections are formed on its
/// own columns one after another, then reach every later column together ([`apply_panel`]).
///
/// # Safety
/// The CPU must have `Q`'s instruction set.
#[inline(always)]
unsafe fn flush_panel<Q: Quad, const NC: usize, const SWEEP: usize>(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
    assert!(block.len() >= BLOCK * (p + q) && r.len() >= p * p && w.len() >= p * q);
    let base = block.as_mut_ptr();
    let n = p + q;
    // One panel record for the whole block (2 kB: zeroed for every panel it was 8 kB of
    // memset a block). Only its first `n` reflections are read, each written first.
    let mut pn = Panel { k: [0; PANEL], v: [[Q::splat(0.0); G]; PANEL], tau: [0.0; PANEL], n: 0, g: [[0.0; PANEL]; PANEL] };
    let mut j = 0;
    while j < p {
        let jb = PANEL.min(p - j);
        pn.n = 0;
        for k in j..j + jb {
            let ck = base.add(k * BLOCK);
            let x: Col<Q> = std::array::from_fn(|i| Q::load(ck.add(4 * i)));
            let sigma = dot(&x, ck).reduce();
            if sigma == 0.0 {
                continue;
            }
            let (beta, v0, tau) = reflector(r[k * p + k], sigma);
            let dv = Q::splat(v0);
            let v = x.map(|xi| xi.div(dv));
            r[k * p + k] = beta;
            for c in k + 1..j + jb {
                apply::<Q>(r, w, base, (p, q), k, &v, tau, c);
            }
            let a = pn.n;
            for b in 0..a {
                pn.g[a][b] = dot_vv(&v, &pn.v[b]).reduce();
            }
            (pn.k[a], pn.v[a], pn.tau[a]) = (k, v, tau);
            pn.n += 1;
        }
        let mut c = j + jb;
        while c + NC <= n {
            apply_panel_n::<Q, NC, SWEEP>(r, w, base, (p, q), &pn, std::array::from_fn(|m| c + m));
            c += NC;
        }
        while c < n {
            apply_panel_n::<Q, 1, SWEEP>(r, w, base, (p, q), &pn, [c]);
            c += 1;
        }
        j += jb;
    }
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{flush_panel, Quad, SHAPE};
    use std::arch::x86_64::*;

    /// One AVX2 register.
    #[derive(Clone, Copy)]
    struct Y(__m256d);

    impl Quad for Y {
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Y {
            Y(_mm256_loadu_pd(p))
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            _mm256_storeu_pd(p, self.0)
        }
        #[inline(always)]
        unsafe fn splat(x: f64) -> Y {
            Y(_mm256_set1_pd(x))
        }
        #[inline(always)]
        unsafe fn add(self, o: Y) -> Y {
            Y(_mm256_add_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Y) -> Y {
            Y(_mm256_sub_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Y) -> Y {
            Y(_mm256_mul_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Y) -> Y {
            Y(_mm256_div_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn reduce(self) -> f64 {
            // (s0 + s2, s1 + s3), then their sum.
            let h = _mm_add_pd(_mm256_castpd256_pd128(self.0), _mm256_extractf128_pd::<1>(self.0));
            let x = _mm_add_sd(h, _mm_unpackhi_pd(h, h));
            _mm_cvtsd_f64(x) + 0.0
        }
    }

    /// The block update of a full block with AVX-512 (VL: the AVX2 code with 32 registers).
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and VL.
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(in crate::fit) unsafe fn flush_avx512(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_panel::<Y, { SHAPE.0 }, { SHAPE.1 }>(r, w, block, p, q)
    }

    /// The block update of a full block with AVX2.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(in crate::fit) unsafe fn flush_avx2(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_avx2_shaped::<{ SHAPE.0 }, { SHAPE.1 }>(r, w, block, p, q)
    }

    /// [`flush_avx2`] in any sweep shape (NC columns, SWEEP dots a sweep), for the tests: the
    /// shape the wasm build uses runs natively too.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(in crate::fit) unsafe fn flush_avx2_shaped<const NC: usize, const SWEEP: usize>(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_panel::<Y, NC, SWEEP>(r, w, block, p, q)
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use x86::{flush_avx2, flush_avx512};

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod wasm {
    use super::{flush_panel, Quad, SHAPE};
    use std::arch::wasm32::*;

    /// Two simd128 registers: rows (4i, 4i + 1) and (4i + 2, 4i + 3).
    #[derive(Clone, Copy)]
    struct W(v128, v128);

    impl Quad for W {
        #[inline(always)]
        unsafe fn load(p: *const f64) -> W {
            W(v128_load(p as *const v128), v128_load(p.add(2) as *const v128))
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            v128_store(p as *mut v128, self.0);
            v128_store(p.add(2) as *mut v128, self.1);
        }
        #[inline(always)]
        unsafe fn splat(x: f64) -> W {
            let s = f64x2_splat(x);
            W(s, s)
        }
        #[inline(always)]
        unsafe fn add(self, o: W) -> W {
            W(f64x2_add(self.0, o.0), f64x2_add(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn sub(self, o: W) -> W {
            W(f64x2_sub(self.0, o.0), f64x2_sub(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn mul(self, o: W) -> W {
            W(f64x2_mul(self.0, o.0), f64x2_mul(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn div(self, o: W) -> W {
            W(f64x2_div(self.0, o.0), f64x2_div(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn reduce(self) -> f64 {
            let h = f64x2_add(self.0, self.1);
            (f64x2_extract_lane::<0>(h) + f64x2_extract_lane::<1>(h)) + 0.0
        }
    }

    /// The block update of a full block with simd128: the four dots' sums are eight of the 16
    /// vector registers V8 gives wasm on x86-64 (with eight partial sums a dot, the sixteen
    /// spilled).
    pub(in crate::fit) fn flush_simd128(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        // SAFETY: this build has simd128 (the cfg above); `flush_panel` checks the sizes.
        unsafe { flush_panel::<W, { SHAPE.0 }, { SHAPE.1 }>(r, w, block, p, q) }
    }
}

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(super) use wasm::flush_simd128;

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::x86::flush_avx2_shaped;
    use super::*;

    /// A block update of some shape (R, W, block, p, q).
    type Flush = unsafe fn(&mut [f64], &mut [f64], &mut [f64], usize, usize);

    /// Every sweep shape gives the bits of the native one (which `fit`'s tests hold to the
    /// portable update): the wasm build's shape among them, and column counts that leave a
    /// remainder.
    #[test]
    fn every_sweep_shape_gives_the_same_bits() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        for (p, q) in [(14, 14), (55, 55), (56, 55), (9, 2), (3, 1), (6, 5)] {
            let mut rng = crate::rng::MatlabRng::new((p * 100 + q) as u32);
            let mut r0: Vec<f64> = (0..p * p).map(|k| if k / p <= k % p { rng.uniform(-2.0, 2.0) } else { 0.0 }).collect();
            let mut w0: Vec<f64> = (0..p * q).map(|_| rng.uniform(-2.0, 2.0)).collect();
            let mut b0: Vec<f64> = (0..BLOCK * (p + q)).map(|_| rng.uniform(-1.0, 1.0)).collect();
            // A zero column (a skipped reflection).
            b0[2 * BLOCK..3 * BLOCK].iter_mut().for_each(|x| *x = 0.0);
            let start = (r0.clone(), w0.clone(), b0.clone());
            unsafe { flush_avx2_shaped::<1, PANEL>(&mut r0, &mut w0, &mut b0, p, q) };
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            let shapes: [(usize, usize, Flush); 6] = [
                (2, 2, flush_avx2_shaped::<2, 2>),
                (2, 1, flush_avx2_shaped::<2, 1>),
                (1, 2, flush_avx2_shaped::<1, 2>),
                (2, 4, flush_avx2_shaped::<2, 4>),
                (3, 3, flush_avx2_shaped::<3, 3>),
                (1, 1, flush_avx2_shaped::<1, 1>),
            ];
            for (nc, sweep, f) in shapes {
                let (mut r, mut w, mut b) = start.clone();
                unsafe { f(&mut r, &mut w, &mut b, p, q) };
                assert_eq!(bits(&r), bits(&r0), "R: p = {p}, q = {q}, {nc} columns, {sweep} dots a sweep");
                assert_eq!(bits(&w), bits(&w0), "W: p = {p}, q = {q}, {nc} columns, {sweep} dots a sweep");
            }
        }
    }
}
