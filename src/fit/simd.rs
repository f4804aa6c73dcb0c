//! Explicit vector builds of [`StreamQr`](super::StreamQr)'s block update for a full block
//! (`BLOCK` = 64 rows). LLVM vectorises the portable `dot4` across the four columns in
//! two-lane pieces (broadcasts and unpacks, half the work in shuffles); here each column's eight
//! partial sums are one vector [`Oct`]: one AVX-512 register, two AVX2 or four simd128 ones, so
//! a 64-row dot is eight multiplies and adds. The arithmetic is the portable code's, lane for
//! lane: partial sum l adds the products of rows l, l + 8, … in order from 0.0, then
//! ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)) + 0.0 (the empty tail); the update is
//! x − t·v and v = x / v₀, nothing fused. So every build gives the same bits (tested in `fit`
//! and `tests/pipeline.rs`).
//!
//! The reflections go in panels of four ([`flush_panel`]): formed on their own columns, then
//! applied in order to groups of `SPAN` columns, so a group stays in L1 while the four pass
//! (the block is 56 KB at M = 50 and does not fit). Within a group each reflection goes over
//! all its columns, a few at a time (four with AVX2 and AVX-512, three in wasm), before the
//! next: consecutive applies are independent, which lets the core overlap one column's
//! dot–reduce–update chain with the next (four columns a step in place of two, and the group
//! order, made the AVX2 update 1.4–1.5× faster at M = 9 and M = 50). Each column still sees
//! the reflections one after another, and row k of R and W is touched by reflection k alone,
//! so the order of the columns does not change a bit.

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

/// Reflection k (v, τ) applied to the G columns from `c`: t = τ·(top + v·x), top −= t,
/// x −= t·v, column by column.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
unsafe fn apply<O: Oct, const G: usize>(r: &mut [f64], w: &mut [f64], base: *mut f64, (p, q): (usize, usize), k: usize, v: &[O; 8], tau: f64, c: usize) {
    let cols: [*mut f64; G] = std::array::from_fn(|m| base.add((c + m) * BLOCK));
    let mut acc = [O::splat(0.0); G];
    for (i, &vi) in v.iter().enumerate() {
        for (a, col) in acc.iter_mut().zip(&cols) {
            *a = a.add(vi.mul(O::load(col.add(8 * i))));
        }
    }
    for (m, (a, col)) in acc.iter().zip(&cols).enumerate() {
        let tp = top(r, w, p, q, k, c + m);
        let t = tau * (*tp + a.reduce());
        *tp -= t;
        let tv = O::splat(t);
        for (i, &vi) in v.iter().enumerate() {
            let y = col.add(8 * i);
            O::load(y).sub(tv.mul(vi)).store(y);
        }
    }
}

/// Reflections per panel.
const PANEL: usize = 4;

/// Columns per group in [`flush_panel`] (16 · 512 bytes; 8 to 64 measured the same).
const SPAN: usize = 16;

/// The block update of a full block, panel by panel, the remaining columns G at a time.
///
/// # Safety
/// The CPU must have `O`'s instruction set.
#[inline(always)]
unsafe fn flush_panel<O: Oct, const G: usize>(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
    assert!(block.len() >= BLOCK * (p + q) && r.len() >= p * p && w.len() >= p * q);
    let base = block.as_mut_ptr();
    let n = p + q;
    let mut j = 0;
    while j < p {
        let jb = PANEL.min(p - j);
        // Reflections j … j + jb − 1 (None: a zero column, skipped as in the portable code).
        let mut panel: [Option<([O; 8], f64)>; PANEL] = [None; PANEL];
        for k in j..j + jb {
            let ck = base.add(k * BLOCK);
            let x: [O; 8] = std::array::from_fn(|i| O::load(ck.add(8 * i)));
            let sigma = dot(&x, ck).reduce();
            if sigma == 0.0 {
                continue;
            }
            let (beta, v0, tau) = reflector(r[k * p + k], sigma);
            let d = O::splat(v0);
            let v = x.map(|xi| xi.div(d));
            r[k * p + k] = beta;
            for c in k + 1..j + jb {
                apply::<O, 1>(r, w, base, (p, q), k, &v, tau, c);
            }
            panel[k - j] = Some((v, tau));
        }
        // Column groups of SPAN: within a group the panel's reflections go one after another,
        // each over the whole group, so consecutive applies touch different columns and the
        // out-of-order core overlaps their dependent dot–reduce–update chains; the group
        // (SPAN · 512 bytes) stays in L1 while the panel passes.
        let mut lo = j + jb;
        while lo < n {
            let hi = (lo + SPAN).min(n);
            for (k, refl) in panel.iter().enumerate().take(jb) {
                if let Some((v, tau)) = refl {
                    let mut c = lo;
                    while c + G <= hi {
                        apply::<O, G>(r, w, base, (p, q), j + k, v, *tau, c);
                        c += G;
                    }
                    while c < hi {
                        apply::<O, 1>(r, w, base, (p, q), j + k, v, *tau, c);
                        c += 1;
                    }
                }
            }
            lo = hi;
        }
        j += jb;
    }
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

    /// The block update of a full block with AVX-512, four columns at a time.
    ///
    /// # Safety
    /// The CPU must have AVX-512 F and VL.
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(in crate::fit) unsafe fn flush_avx512(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        flush_panel::<Z, 4>(r, w, block, p, q)
    }

    /// The block update of a full block with AVX2, four columns at a time (v from L1: its 16
    /// registers would take every one the build has).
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

    /// The block update of a full block with simd128, three columns at a time: V8 gives
    /// wasm 16 vector registers on x86-64, and four columns' sums (16) spill. In Node at
    /// N = 50 000, M = 50 the fit took 173–186 ms with three, 199–210 ms with four, 190 with six.
    pub(in crate::fit) fn flush_simd128(r: &mut [f64], w: &mut [f64], block: &mut [f64], p: usize, q: usize) {
        // SAFETY: this build has simd128 (the cfg above); `flush_panel` checks the sizes.
        unsafe { flush_panel::<W, 3>(r, w, block, p, q) }
    }
}

#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(super) use wasm::flush_simd128;
