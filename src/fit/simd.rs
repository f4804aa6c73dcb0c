//! Explicit vector builds of [`StreamQr`](super::StreamQr)'s block update for a full block
//! (`BLOCK` = 64 rows). Each dot's eight partial sums are one vector [`Oct`]: one AVX-512
//! register, two AVX2 or four simd128 ones, so a 64-row dot is eight multiplies and adds. The
//! arithmetic is the portable code's (`StreamQr::flush_portable`), lane for lane: partial sum l
//! adds the products of rows l, l + 8, … in order from 0.0, then
//! ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)) + 0.0 (the empty tail); updates are
//! x − t·v, one product at a time, and v = x / v₀, nothing fused. So every build gives the same
//! bits (tested in `fit` and `tests/pipeline.rs`).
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
//! instead of four. Natively on one thread that made `stages/stream_qr_50k` 16.5–17.0 →
//! 14.6–15.1 ms and `stream_qr_50k_M50` 169–179 → 137–143 ms (AVX2, fifteenth session).

use super::BLOCK;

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

/// Eight f64 lanes (rows 8i … 8i + 7 of a block column) in whatever registers an instruction
/// set has. Every method is one IEEE operation per lane. The methods are `unsafe`: they need the
/// instruction set, and the pointers must hold eight values.
trait Oct: Copy {
    unsafe fn load(p: *const f64) -> Self;
    unsafe fn store(self, p: *mut f64);
    unsafe fn splat(x: f64) -> Self;
    unsafe fn add(self, o: Self) -> Self;
    unsafe fn sub(self, o: Self) -> Self;
    unsafe fn mul(self, o: Self) -> Self;
    unsafe fn div(self, o: Self) -> Self;
    /// ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)) + 0.0: the portable `dot`'s sum.
    unsafe fn reduce(self) -> f64;
}

/// The eight partial sums of column `col` against the reflector `v` (the portable `dot`).
#[inline(always)]
unsafe fn dot<O: Oct>(v: &[O; 8], col: *const f64) -> O {
    let mut acc = O::splat(0.0);
    for (i, &vi) in v.iter().enumerate() {
        acc = acc.add(vi.mul(O::load(col.add(8 * i))));
    }
    acc
}

/// Reflection k (v, τ) applied to column `c`: t = τ·(top + v·x), top −= t, x −= t·v (within a
/// panel, where each reflection is formed on the column the previous ones left).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn apply<O: Oct>(r: &mut [f64], w: &mut [f64], base: *mut f64, (p, q): (usize, usize), k: usize, v: &[O; 8], tau: f64, c: usize) {
    let col = base.add(c * BLOCK);
    let tp = top(r, w, p, q, k, c);
    let t = tau * (*tp + dot(v, col).reduce());
    *tp -= t;
    let tv = O::splat(t);
    for (i, &vi) in v.iter().enumerate() {
        let y = col.add(8 * i);
        O::load(y).sub(tv.mul(vi)).store(y);
    }
}

/// The eight partial sums of NA reflectors against one column, in one sweep over it.
#[inline(always)]
unsafe fn dots<O: Oct, const NA: usize>(vs: [&[O; 8]; NA], col: *const f64) -> [O; NA] {
    let mut acc = [O::splat(0.0); NA];
    for i in 0..8 {
        let x = O::load(col.add(8 * i));
        for (a, v) in acc.iter_mut().zip(&vs) {
            *a = a.add(v[i].mul(x));
        }
    }
    acc
}

/// x −= t₀·v₀, then −= t₁·v₁, … for NA reflectors, in one sweep over the column.
#[inline(always)]
unsafe fn update<O: Oct, const NA: usize>(vs: [&[O; 8]; NA], ts: [f64; NA], col: *mut f64) {
    let tv = ts.map(|t| O::splat(t));
    for i in 0..8 {
        let y = col.add(8 * i);
        let mut x = O::load(y);
        for (v, t) in vs.iter().zip(&tv) {
            x = x.sub(t.mul(v[i]));
        }
        x.store(y);
    }
}

/// Reflections per panel: the panel's reflections reach each later column together (two
/// sweeps over it for the four, [`flush_panel`]). Part of the arithmetic: every build uses it.
pub(super) const PANEL: usize = 4;

/// One panel's formed reflections: row k of R they start at, the reflector's block part v and
/// τ, in order (a zero column's reflection is skipped, as in the portable code).
struct Panel<O> {
    k: [usize; PANEL],
    v: [[O; 8]; PANEL],
    tau: [f64; PANEL],
    n: usize,
    /// g[a][b] = v_a·v_b (b < a), the dot's sum.
    g: [[f64; PANEL]; PANEL],
}

/// The panel applied to column c: the dots d_a = v_a·x of the column as it is (S reflectors a
/// sweep), then in order t_a = τ_a·((top_a + d_a) − t_0·g_a0 − … − t_(a−1)·g_a(a−1)) and
/// top_a −= t_a, then x −= t_0·v_0, … in one sweep. The same reflections as applying them one
/// by one (v_a·(x − Σ t_b·v_b) = d_a − Σ t_b·g_ab; row a of R is touched by reflection a only),
/// rounded differently, with the column read three times instead of eight and written once
/// instead of four.
#[inline(always)]
unsafe fn apply_panel<O: Oct, const S: usize>(r: &mut [f64], w: &mut [f64], base: *mut f64, pq: (usize, usize), pn: &Panel<O>, c: usize) {
    let col = base.add(c * BLOCK);
    let n = pn.n;
    let mut d = [0.0f64; PANEL];
    let mut a = 0;
    while a < n {
        let m = S.min(n - a);
        let v = &pn.v;
        match m {
            4 => dots::<O, 4>([&v[a], &v[a + 1], &v[a + 2], &v[a + 3]], col).iter().enumerate().for_each(|(i, s)| d[a + i] = s.reduce()),
            3 => dots::<O, 3>([&v[a], &v[a + 1], &v[a + 2]], col).iter().enumerate().for_each(|(i, s)| d[a + i] = s.reduce()),
            2 => dots::<O, 2>([&v[a], &v[a + 1]], col).iter().enumerate().for_each(|(i, s)| d[a + i] = s.reduce()),
            _ => d[a] = dots::<O, 1>([&v[a]], col)[0].reduce(),
        }
        a += m;
    }
    let mut t = [0.0f64; PANEL];
    for a in 0..n {
        let tp = top(r, w, pq.0, pq.1, pn.k[a], c);
        let mut s = *tp + d[a];
        for b in 0..a {
            s -= t[b] * pn.g[a][b];
        }
        t[a] = pn.tau[a] * s;
        *tp -= t[a];
    }
    let v = &pn.v;
    match n {
        4 => update::<O, 4>([&v[0], &v[1], &v[2], &v[3]], [t[0], t[1], t[2], t[3]], col),
        3 => update::<O, 3>([&v[0], &v[1], &v[2]], [t[0], t[1], t[2]], col),
        2 => update::<O, 2>([&v[0], &v[1]], [t[0], t[1]], col),
        1 => update::<O, 1>([&v[0]], [t[0]], col),
        _ => {}
    }
}

/// The block update of a full block, panel by panel: a panel's reflections are formed on its
/// own columns one after another, then reach every later column together ([`apply_panel`]),
/// S of their dots a sweep.
///
/// # Safety
/// The CPU must have `O`'s instruction set.
#[inline(always)]
unsafe fn flush_panel<O: Oct, const S: usize>(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
    assert!(block.len() >= BLOCK * (p + q) && r.len() >= p * p && w.len() >= p * q);
    let base = block.as_mut_ptr();
    let n = p + q;
    let mut j = 0;
    while j < p {
        let jb = PANEL.min(p - j);
        let mut pn = Panel { k: [0; PANEL], v: [[O::splat(0.0); 8]; PANEL], tau: [0.0; PANEL], n: 0, g: [[0.0; PANEL]; PANEL] };
        for k in j..j + jb {
            let ck = base.add(k * BLOCK);
            let x: [O; 8] = std::array::from_fn(|i| O::load(ck.add(8 * i)));
            let sigma = dot(&x, ck).reduce();
            if sigma == 0.0 {
                continue;
            }
            let (beta, v0, tau) = reflector(r[k * p + k], sigma);
            let dv = O::splat(v0);
            let v = x.map(|xi| xi.div(dv));
            r[k * p + k] = beta;
            for c in k + 1..j + jb {
                apply::<O>(r, w, base, (p, q), k, &v, tau, c);
            }
            let a = pn.n;
            for b in 0..a {
                pn.g[a][b] = dot_vv(&v, &pn.v[b]).reduce();
            }
            (pn.k[a], pn.v[a], pn.tau[a]) = (k, v, tau);
            pn.n += 1;
        }
        for c in j + jb..n {
            apply_panel::<O, S>(r, w, base, (p, q), &pn, c);
        }
        j += jb;
    }
}

/// The eight partial sums of two reflectors' dot (the portable `dot`).
#[inline(always)]
unsafe fn dot_vv<O: Oct>(a: &[O; 8], b: &[O; 8]) -> O {
    let mut acc = O::splat(0.0);
    for (x, y) in a.iter().zip(b) {
        acc = acc.add(x.mul(*y));
    }
    acc
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{flush_panel, Oct};
    use std::arch::x86_64::*;

    /// ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)) + 0.0 of `lo` = s0..s3, `hi` = s4..s7.
    #[inline(always)]
    unsafe fn reduce(lo: __m256d, hi: __m256d) -> f64 {
        let s = _mm256_add_pd(lo, hi);
        // (s0 + s1, s0 + s1, s2 + s3, s2 + s3): IEEE addition commutes, so these are the bits.
        let h = _mm256_hadd_pd(s, s);
        let x = _mm_add_sd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd::<1>(h));
        _mm_cvtsd_f64(x) + 0.0
    }

    /// One AVX-512 register.
    #[derive(Clone, Copy)]
    struct Z(__m512d);

    impl Oct for Z {
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Z {
            Z(_mm512_loadu_pd(p))
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            _mm512_storeu_pd(p, self.0)
        }
        #[inline(always)]
        unsafe fn splat(x: f64) -> Z {
            Z(_mm512_set1_pd(x))
        }
        #[inline(always)]
        unsafe fn add(self, o: Z) -> Z {
            Z(_mm512_add_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Z) -> Z {
            Z(_mm512_sub_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Z) -> Z {
            Z(_mm512_mul_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn div(self, o: Z) -> Z {
            Z(_mm512_div_pd(self.0, o.0))
        }
        #[inline(always)]
        unsafe fn reduce(self) -> f64 {
            reduce(_mm512_castpd512_pd256(self.0), _mm512_extractf64x4_pd::<1>(self.0))
        }
    }

    /// Two AVX2 registers: rows 8i … 8i + 3 and 8i + 4 … 8i + 7.
    #[derive(Clone, Copy)]
    struct Y(__m256d, __m256d);

    impl Oct for Y {
        #[inline(always)]
        unsafe fn load(p: *const f64) -> Y {
            Y(_mm256_loadu_pd(p), _mm256_loadu_pd(p.add(4)))
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            _mm256_storeu_pd(p, self.0);
            _mm256_storeu_pd(p.add(4), self.1);
        }
        #[inline(always)]
        unsafe fn splat(x: f64) -> Y {
            Y(_mm256_set1_pd(x), _mm256_set1_pd(x))
        }
        #[inline(always)]
        unsafe fn add(self, o: Y) -> Y {
            Y(_mm256_add_pd(self.0, o.0), _mm256_add_pd(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn sub(self, o: Y) -> Y {
            Y(_mm256_sub_pd(self.0, o.0), _mm256_sub_pd(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn mul(self, o: Y) -> Y {
            Y(_mm256_mul_pd(self.0, o.0), _mm256_mul_pd(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn div(self, o: Y) -> Y {
            Y(_mm256_div_pd(self.0, o.0), _mm256_div_pd(self.1, o.1))
        }
        #[inline(always)]
        unsafe fn reduce(self) -> f64 {
            reduce(self.0, self.1)
        }
    }

    /// The block update of a full block with AVX-512, a panel's four dots in one sweep.
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and VL.
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(in crate::fit) unsafe fn flush_avx512(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_panel::<Z, 4>(r, w, block, p, q)
    }

    /// The block update of a full block with AVX2, a panel's four dots in one sweep (their
    /// sums take eight of the 16 registers; the reflectors come from L1).
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[target_feature(enable = "avx2")]
    pub(in crate::fit) unsafe fn flush_avx2(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_panel::<Y, 4>(r, w, block, p, q)
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) use x86::{flush_avx2, flush_avx512};

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
mod wasm {
    use super::{flush_panel, Oct};
    use std::arch::wasm32::*;

    /// Four simd128 registers: rows (8i, 8i + 1), (8i + 2, 8i + 3), …
    #[derive(Clone, Copy)]
    struct W(v128, v128, v128, v128);

    impl Oct for W {
        #[inline(always)]
        unsafe fn load(p: *const f64) -> W {
            let v = |i: usize| v128_load(p.add(i) as *const v128);
            W(v(0), v(2), v(4), v(6))
        }
        #[inline(always)]
        unsafe fn store(self, p: *mut f64) {
            v128_store(p as *mut v128, self.0);
            v128_store(p.add(2) as *mut v128, self.1);
            v128_store(p.add(4) as *mut v128, self.2);
            v128_store(p.add(6) as *mut v128, self.3);
        }
        #[inline(always)]
        unsafe fn splat(x: f64) -> W {
            let s = f64x2_splat(x);
            W(s, s, s, s)
        }
        #[inline(always)]
        unsafe fn add(self, o: W) -> W {
            W(f64x2_add(self.0, o.0), f64x2_add(self.1, o.1), f64x2_add(self.2, o.2), f64x2_add(self.3, o.3))
        }
        #[inline(always)]
        unsafe fn sub(self, o: W) -> W {
            W(f64x2_sub(self.0, o.0), f64x2_sub(self.1, o.1), f64x2_sub(self.2, o.2), f64x2_sub(self.3, o.3))
        }
        #[inline(always)]
        unsafe fn mul(self, o: W) -> W {
            W(f64x2_mul(self.0, o.0), f64x2_mul(self.1, o.1), f64x2_mul(self.2, o.2), f64x2_mul(self.3, o.3))
        }
        #[inline(always)]
        unsafe fn div(self, o: W) -> W {
            W(f64x2_div(self.0, o.0), f64x2_div(self.1, o.1), f64x2_div(self.2, o.2), f64x2_div(self.3, o.3))
        }
        #[inline(always)]
        unsafe fn reduce(self) -> f64 {
            let lo = f64x2_add(self.0, self.2);
            let hi = f64x2_add(self.1, self.3);
            (f64x2_extract_lane::<0>(lo) + f64x2_extract_lane::<1>(lo)) + (f64x2_extract_lane::<0>(hi) + f64x2_extract_lane::<1>(hi)) + 0.0
        }
    }

    /// The block update of a full block with simd128, a panel's four dots in one sweep. Their
    /// sums take all 16 vector registers V8 gives wasm on x86-64, so some spill; two dots a
    /// sweep (no spills, the column read twice) was slower in Node: the fit at M = 9 took
    /// 29.9–30.3 ms against 27.9–29.6 ms.
    pub(in crate::fit) fn flush_simd128(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        // SAFETY: this build has simd128 (the cfg above); `flush_panel` checks the sizes.
        unsafe { flush_panel::<W, 4>(r, w, block, p, q) }
    }
}

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(super) use wasm::flush_simd128;
