//! RBF centres by seeded k-means++ (docs/method.md §6.3): MATLAB `kmeans(data, M)` defaults — k-means++
//! seeding, squared Euclidean distance, batch (Lloyd) iterations, at most 100, one replicate,
//! an empty cluster re-seeded with the point farthest from its centroid.
//!
//! Two assignment steps give the same clustering: the straightforward one (every point against
//! every centre) and distance bounds (skip a point whose assigned centre is provably the
//! nearest; Hamerly's idea with Elkan-style per-centre drift, see [`kmeans`]). The bounds are
//! the default; `tests/kmeans_equivalence.rs` checks the two agree bit for bit.
//! Written here because the crates (linfa-clustering and others) bring ndarray and their own
//! RNG, and the pipeline needs the seeded MATLAB stream and bit-identical native/wasm results.

pub use crate::isa::Isa;
use crate::rng::MatlabRng;

mod coarse;

/// Assignment strategy of the Lloyd iterations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Assignment {
    /// Every point against every centre.
    Naive,
    /// Bounds (Hamerly 2010, with per-centre drift as in Elkan 2003): per point an upper bound
    /// on the distance to its centre and lower bounds on the second- and third-nearest.
    #[default]
    Hamerly,
}

#[derive(Clone, Copy, Debug)]
pub struct KMeansConfig {
    pub k: usize,
    pub max_iter: usize,
    pub assignment: Assignment,
}

#[derive(Clone, Debug, PartialEq)]
pub struct KMeansResult {
    /// Centres, row-major k × d.
    pub centers: Vec<f64>,
    pub d: usize,
    pub iterations: usize,
    pub converged: bool,
    /// How often an empty cluster was re-seeded.
    pub reseeds: usize,
}

impl KMeansResult {
    pub fn rows(&self) -> Vec<Vec<f64>> {
        self.centers.chunks(self.d).map(<[f64]>::to_vec).collect()
    }
}

#[inline]
fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    sqdist_n::<0>(a, b)
}

/// Squared distance with the dimension fixed at compile time (D > 0) so the loop unrolls;
/// D = 0 takes the slices' length.
#[inline(always)]
fn sqdist_n<const D: usize>(a: &[f64], b: &[f64]) -> f64 {
    let n = if D == 0 { a.len() } else { D };
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = 0.0;
    for j in 0..n {
        let e = a[j] - b[j];
        s += e * e;
    }
    s
}

/// The three nearest centres of x: (nearest, second nearest, the three smallest squared
/// distances). The first minimum wins ties, as in a plain scan; with fewer centres the missing
/// distances are infinite. (Branches: after the first few centres they are well predicted,
/// which measured faster than selects.)
#[inline(always)]
fn nearest_three<const D: usize>(x: &[f64], centers: &[f64], d: usize) -> (usize, usize, f64, f64, f64) {
    let (mut i1, mut i2) = (0usize, 0usize);
    let (mut b1, mut b2, mut b3) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let d = if D == 0 { d } else { D };
    for (j, c) in centers.chunks_exact(d).enumerate() {
        let s = sqdist_n::<D>(x, c);
        if s < b3 {
            if s < b2 {
                b3 = b2;
                if s < b1 {
                    (b2, i2, b1, i1) = (b1, i1, s, j);
                } else {
                    (b2, i2) = (s, j);
                }
            } else {
                b3 = s;
            }
        }
    }
    (i1, i2, b1, b2, b3)
}

/// Lanes of [`nearest_three_x`]: points searched together (two AVX2 vectors, four wasm ones:
/// independent chains, so the compare-and-blend latency overlaps).
const LANES: usize = 8;

/// The exact search's result for a group of points, lane by lane: nearest centre a, second
/// nearest b (as f64), the inflated distance u to a, and the distances l2 to b and l3 to the
/// third nearest.
struct Found {
    a: [f64; LANES],
    b: [f64; LANES],
    u: [f64; LANES],
    l2: [f64; LANES],
    l3: [f64; LANES],
}

/// The inflated upper bound on a point's distance to its centre, from the squared distance.
#[inline(always)]
fn upper(b1: f64) -> f64 {
    b1.sqrt() * (1.0 + SLACK) + SLACK_ABS
}

/// [`nearest_three`] for `LANES` points at once (`xs[j][l]`: coordinate j of lane l's point),
/// then the bounds of [`Pass::settle`]: each centre's distance to all lanes in one vector, and
/// branch-free updates of the three smallest (selects instead of the scalar version's
/// branches, which mispredict on a fresh point). Per lane the same arithmetic in the same
/// order and the same comparisons as the scalar search, so the same result bit for bit. AVX2
/// or wasm simd128 where available (LLVM does not vectorise the select chains by itself),
/// otherwise lane by lane.
#[inline(always)]
fn nearest_three_x<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize, wide: bool) -> Found {
    #[cfg(target_arch = "x86_64")]
    if wide && std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        return unsafe { simd::nearest_three_avx2::<D>(xs, centers, d) };
    }
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    if wide {
        return simd::nearest_three_wasm::<D>(xs, centers, d);
    }
    let _ = wide;
    let mut f = Found { a: [0.0; LANES], b: [0.0; LANES], u: [0.0; LANES], l2: [0.0; LANES], l3: [0.0; LANES] };
    for l in 0..LANES {
        let (a, b, b1, b2, b3) = nearest_three::<D>(&[xs[0][l], xs[1][l], xs[2][l], xs[3][l], xs[4][l]][..d], centers, d);
        (f.a[l], f.b[l], f.u[l], f.l2[l], f.l3[l]) = (a as f64, b as f64, upper(b1), b2.sqrt(), b3.sqrt());
    }
    f
}

/// The vector builds of [`nearest_three_x`]. Indices are carried as f64 (exact for any
/// realistic M) so that one blend moves a distance and its index alike.
mod simd {
    use super::{Found, LANES, SLACK, SLACK_ABS};
    #[cfg(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128")))]
    use super::{Chunk, Pass, WAKE_SLACK};
    #[cfg(any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128")))]
    use super::PairDrifts;

    /// One centre's squared distances `s` (its index as `cf`) into the three smallest so far,
    /// lane by lane: the compare-and-blend form of [`super::nearest_three`]'s branches, the
    /// same values and indices (blendv(a, b, m) = m ? b : a). Inlined into AVX2 callers only.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    unsafe fn keep_three_x86(
        s: std::arch::x86_64::__m256d,
        cf: std::arch::x86_64::__m256d,
        b1: &mut std::arch::x86_64::__m256d,
        b2: &mut std::arch::x86_64::__m256d,
        b3: &mut std::arch::x86_64::__m256d,
        i1: &mut std::arch::x86_64::__m256d,
        i2: &mut std::arch::x86_64::__m256d,
    ) {
        use std::arch::x86_64::*;
        let lt1 = _mm256_cmp_pd::<_CMP_LT_OQ>(s, *b1);
        let lt2 = _mm256_cmp_pd::<_CMP_LT_OQ>(s, *b2);
        let lt3 = _mm256_cmp_pd::<_CMP_LT_OQ>(s, *b3);
        *b3 = _mm256_blendv_pd(_mm256_blendv_pd(*b3, s, lt3), *b2, lt2);
        *b2 = _mm256_blendv_pd(_mm256_blendv_pd(*b2, s, lt2), *b1, lt1);
        *i2 = _mm256_blendv_pd(_mm256_blendv_pd(*i2, cf, lt2), *i1, lt1);
        *b1 = _mm256_blendv_pd(*b1, s, lt1);
        *i1 = _mm256_blendv_pd(*i1, cf, lt1);
    }

    /// [`keep_three_x86`] for wasm simd128: the distances by a min/max network (b1 ≤ b2 ≤ b3
    /// throughout; pmin and pmax are one instruction each, a bitselect three), the same values
    /// as the compare-and-select chain, ties included; the indices by bitselect
    /// (bitselect(a, b, m) = m ? a : b).
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn keep_three_wasm(
        s: std::arch::wasm32::v128,
        cf: std::arch::wasm32::v128,
        b1: &mut std::arch::wasm32::v128,
        b2: &mut std::arch::wasm32::v128,
        b3: &mut std::arch::wasm32::v128,
        i1: &mut std::arch::wasm32::v128,
        i2: &mut std::arch::wasm32::v128,
    ) {
        use std::arch::wasm32::*;
        let (lt1, lt2) = (f64x2_lt(s, *b1), f64x2_lt(s, *b2));
        *b3 = f64x2_pmin(f64x2_pmax(s, *b2), *b3);
        *b2 = f64x2_pmin(f64x2_pmax(s, *b1), *b2);
        *b1 = f64x2_pmin(*b1, s);
        *i2 = v128_bitselect(*i1, v128_bitselect(cf, *i2, lt2), lt1);
        *i1 = v128_bitselect(cf, *i1, lt1);
    }

    /// The squared distances of two points (lanes; their first `d` of `X` coordinates) to the
    /// centre `cen`, the coordinates summed in order from 0.0 as [`super::sqdist_n`] does.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn sqdist_pair_wasm<const X: usize>(x: &[std::arch::wasm32::v128; X], cen: &[f64], d: usize) -> std::arch::wasm32::v128 {
        use std::arch::wasm32::*;
        let mut s = f64x2_splat(0.0);
        for j in 0..d.min(X) {
            let e = f64x2_sub(x[j], f64x2_splat(cen[j]));
            s = f64x2_add(s, f64x2_mul(e, e));
        }
        s
    }

    /// The three smallest squared distances of two points (lanes) to every centre, in centre
    /// order, and the indices of the first two: `(b1, b2, b3, i1, i2)`. Two points at a time
    /// over all centres keeps their coordinates and the five running values in ten of the 16
    /// vector registers V8 gives wasm on x86-64; taking all `LANES` points a centre (the
    /// earlier order) needed 45 and spilled. The same operations per lane, so the same bits.
    /// Reads the first `d` of the `X` coordinates (`d ≤ X`).
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn nearest_pair_wasm<const X: usize>(
        x: &[std::arch::wasm32::v128; X],
        centers: &[f64],
        d: usize,
    ) -> (std::arch::wasm32::v128, std::arch::wasm32::v128, std::arch::wasm32::v128, std::arch::wasm32::v128, std::arch::wasm32::v128) {
        use std::arch::wasm32::*;
        let inf = f64x2_splat(f64::INFINITY);
        let (mut b1, mut b2, mut b3) = (inf, inf, inf);
        let (mut i1, mut i2) = (f64x2_splat(0.0), f64x2_splat(0.0));
        for (c, cen) in centers.chunks_exact(d).enumerate() {
            let s = sqdist_pair_wasm(x, cen, d);
            keep_three_wasm(s, f64x2_splat(c as f64), &mut b1, &mut b2, &mut b3, &mut i1, &mut i2);
        }
        (b1, b2, b3, i1, i2)
    }

    /// The three smallest of two points' squared distances to every centre with the centre's
    /// index packed into the low `bits` bits (see [`search_wasm`]): a min/max network alone
    /// keeps them, with no index selects. Packed values of different centres differ, and for
    /// non-negative doubles the order of the bits is the order of the values.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn nearest_pair_packed_wasm<const X: usize>(
        x: &[std::arch::wasm32::v128; X],
        centers: &[f64],
        d: usize,
        bits: u32,
    ) -> (std::arch::wasm32::v128, std::arch::wasm32::v128, std::arch::wasm32::v128) {
        use std::arch::wasm32::*;
        let inf = f64x2_splat(f64::INFINITY);
        let (hi, max) = (i64x2_splat(-1i64 << bits), f64x2_splat(f64::MAX));
        let (mut b1, mut b2, mut b3) = (inf, inf, inf);
        for (c, cen) in centers.chunks_exact(d).enumerate() {
            let s = sqdist_pair_wasm(x, cen, d);
            // An overflowed distance (inf) would pack into a NaN: clamp it to the largest
            // finite value, where it ties with the others and gets the exact search.
            let p = v128_or(v128_and(f64x2_pmin(s, max), hi), i64x2_splat(c as i64));
            b3 = f64x2_pmin(f64x2_pmax(p, b2), b3);
            b2 = f64x2_pmin(f64x2_pmax(p, b1), b2);
            b1 = f64x2_pmin(b1, p);
        }
        (b1, b2, b3)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn nearest_three_avx2<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize) -> Found {
        use std::arch::x86_64::*;
        const V: usize = LANES / 4;
        let d = if D == 0 { d } else { D };
        let x: [[__m256d; V]; 5] = std::array::from_fn(|j| std::array::from_fn(|h| _mm256_loadu_pd(xs[j][4 * h..].as_ptr())));
        let inf = _mm256_set1_pd(f64::INFINITY);
        let (mut b1, mut b2, mut b3) = ([inf; V], [inf; V], [inf; V]);
        let (mut i1, mut i2) = ([_mm256_setzero_pd(); V], [_mm256_setzero_pd(); V]);
        for (c, cen) in centers.chunks_exact(d).enumerate() {
            let cf = _mm256_set1_pd(c as f64);
            for h in 0..V {
                let mut s = _mm256_setzero_pd();
                for j in 0..d {
                    let e = _mm256_sub_pd(x[j][h], _mm256_set1_pd(cen[j]));
                    s = _mm256_add_pd(s, _mm256_mul_pd(e, e));
                }
                keep_three_x86(s, cf, &mut b1[h], &mut b2[h], &mut b3[h], &mut i1[h], &mut i2[h]);
            }
        }
        let mut f = Found { a: [0.0; LANES], b: [0.0; LANES], u: [0.0; LANES], l2: [0.0; LANES], l3: [0.0; LANES] };
        let (one, abs) = (_mm256_set1_pd(1.0 + SLACK), _mm256_set1_pd(SLACK_ABS));
        for h in 0..V {
            let o = 4 * h;
            _mm256_storeu_pd(f.a[o..].as_mut_ptr(), i1[h]);
            _mm256_storeu_pd(f.b[o..].as_mut_ptr(), i2[h]);
            _mm256_storeu_pd(f.u[o..].as_mut_ptr(), _mm256_add_pd(_mm256_mul_pd(_mm256_sqrt_pd(b1[h]), one), abs));
            _mm256_storeu_pd(f.l2[o..].as_mut_ptr(), _mm256_sqrt_pd(b2[h]));
            _mm256_storeu_pd(f.l3[o..].as_mut_ptr(), _mm256_sqrt_pd(b3[h]));
        }
        f
    }

    /// [`Pass::search_pending`] for 4- and 5-D points (the RBF inputs), AVX2. Each group's
    /// eight points are loaded as rows and transposed in registers (no trip through memory),
    /// the three nearest centres found with their indices packed into the distances' low bits
    /// (as in [`search_wasm`], whose comment says why the assignments stay the naive ones; the
    /// compare-and-blend form of [`nearest_three_avx2`] for k > 256), and the new bounds
    /// ([`Pass::settle`]'s formulas) computed in vectors; only the stores into the chunk and
    /// the moves stay scalar. The AVX-512 build keeps the compare-and-blend search.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn search_avx2<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
        search_x86::<D>(pass, base, ch)
    }

    /// A group's new bounds and centres into the chunk (its first n lanes), recording moves.
    /// SAFETY (caller): every `idx[l]`, l < n, is a point of the chunk.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn store_group(ch: &mut Chunk, idx: &[usize; LANES], n: usize, due_ab: &[f64; LANES], due_rest: &[f64; LANES], ia: &[i32; LANES], ib: &[i32; LANES]) {
        for l in 0..n {
            let j = idx[l];
            *ch.due_ab.get_unchecked_mut(j) = due_ab[l];
            *ch.due_rest.get_unchecked_mut(j) = due_rest[l];
            *ch.second.get_unchecked_mut(j) = ib[l] as u32;
            let a = ia[l] as u32;
            *ch.pair.get_unchecked_mut(j) = super::pack_pair(a, ib[l] as u32);
            let old = ch.assign.get_unchecked_mut(j);
            if *old != a {
                ch.moves.push((j as u32, *old, a));
                *old = a;
            }
        }
    }

    /// Prefetches the rows and first bounds of the points of group gi + 1: the due points are
    /// scattered, so their loads miss the cache; this overlaps them with group gi's search.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    pub(super) unsafe fn prefetch_next(pending: &[u32], gi: usize, data: *const f64, d: usize, ch: &Chunk) {
        use std::arch::x86_64::*;
        for &j in pending.get((gi + 1) * LANES..(gi + 2) * LANES).unwrap_or(&[]) {
            let j = j as usize;
            _mm_prefetch::<_MM_HINT_T0>(data.add(j * d).cast());
            _mm_prefetch::<_MM_HINT_T0>(ch.due_ab.as_ptr().add(j).cast());
        }
    }

    /// [`search_avx2`] with the eight lanes in one AVX-512 register per coordinate (half the
    /// instructions of two AVX2 halves) and mask blends: per lane the same operations in the
    /// same order, so the same bits (tested against the portable build).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn search_avx512<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
        use std::arch::x86_64::*;
        assert!(pass.d == D && (D == 4 || D == 5));
        let pending = std::mem::take(&mut ch.pending);
        let len = ch.assign.len();
        assert!(pass.data.len() >= (base + len) * D && pass.drift.len() * D == pass.centers.len());
        let data = pass.data.as_ptr().add(base * D);
        let table = drift_table(pass);
        let inf = _mm512_set1_pd(f64::INFINITY);
        let (one, abs) = (_mm512_set1_pd(1.0 + SLACK), _mm512_set1_pd(SLACK_ABS));
        let dm = _mm512_set1_pd(pass.drift_max);
        for (gi, group) in pending.chunks(LANES).enumerate() {
            let n = group.len();
            // A short last group repeats its last point.
            let idx: [usize; LANES] = std::array::from_fn(|l| group[l.min(n - 1)] as usize);
            debug_assert!(idx.iter().all(|&j| j < len));
            prefetch_next(&pending, gi, data, D, ch);
            // Rows transposed in two 4×4 halves, joined into one register per coordinate; a
            // fifth coordinate is gathered.
            let mut x = [_mm512_setzero_pd(); D];
            let mut half = [[_mm256_setzero_pd(); 2]; 4];
            for h in 0..2 {
                let p: [*const f64; 4] = std::array::from_fn(|l| data.add(idx[4 * h + l] * D));
                let r: [__m256d; 4] = std::array::from_fn(|l| _mm256_loadu_pd(p[l]));
                let t0 = _mm256_unpacklo_pd(r[0], r[1]);
                let t1 = _mm256_unpackhi_pd(r[0], r[1]);
                let t2 = _mm256_unpacklo_pd(r[2], r[3]);
                let t3 = _mm256_unpackhi_pd(r[2], r[3]);
                half[0][h] = _mm256_permute2f128_pd::<0x20>(t0, t2);
                half[1][h] = _mm256_permute2f128_pd::<0x20>(t1, t3);
                half[2][h] = _mm256_permute2f128_pd::<0x31>(t0, t2);
                half[3][h] = _mm256_permute2f128_pd::<0x31>(t1, t3);
            }
            for j in 0..4 {
                x[j] = _mm512_insertf64x4::<1>(_mm512_castpd256_pd512(half[j][0]), half[j][1]);
            }
            if D == 5 {
                let off: [i64; LANES] = std::array::from_fn(|l| (idx[l] * D + 4) as i64);
                x[D - 1] = _mm512_i64gather_pd::<8>(_mm512_loadu_si512(off.as_ptr().cast()), data);
            }
            let (mut b1, mut b2, mut b3) = (inf, inf, inf);
            let (mut i1, mut i2) = (_mm512_setzero_pd(), _mm512_setzero_pd());
            for (c, cen) in pass.centers.chunks_exact(D).enumerate() {
                let cf = _mm512_set1_pd(c as f64);
                let mut s = _mm512_setzero_pd();
                for j in 0..D {
                    let e = _mm512_sub_pd(x[j], _mm512_set1_pd(cen[j]));
                    s = _mm512_add_pd(s, _mm512_mul_pd(e, e));
                }
                // keep_three_x86 with masks (blend(k, a, b) = k ? b : a).
                let lt1 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(s, b1);
                let lt2 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(s, b2);
                let lt3 = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(s, b3);
                b3 = _mm512_mask_blend_pd(lt2, _mm512_mask_blend_pd(lt3, b3, s), b2);
                b2 = _mm512_mask_blend_pd(lt1, _mm512_mask_blend_pd(lt2, b2, s), b1);
                i2 = _mm512_mask_blend_pd(lt1, _mm512_mask_blend_pd(lt2, i2, cf), i1);
                b1 = _mm512_mask_blend_pd(lt1, b1, s);
                i1 = _mm512_mask_blend_pd(lt1, i1, cf);
            }
            // The new bounds, as `Pass::settle` computes them.
            let u = _mm512_add_pd(_mm512_mul_pd(_mm512_sqrt_pd(b1), one), abs);
            let l2 = _mm512_sqrt_pd(b2);
            let l3 = _mm512_sqrt_pd(b3);
            let (a, b) = (_mm512_cvttpd_epi32(i1), _mm512_cvttpd_epi32(i2));
            let (da, db) = (drift_of(pass, table, a), drift_of(pass, table, b));
            let mut due_ab = [0.0f64; LANES];
            let mut due_rest = [0.0f64; LANES];
            let mut ia = [0i32; LANES];
            let mut ib = [0i32; LANES];
            _mm512_storeu_pd(due_ab.as_mut_ptr(), _mm512_add_pd(_mm512_add_pd(da, db), _mm512_sub_pd(l2, u)));
            _mm512_storeu_pd(due_rest.as_mut_ptr(), _mm512_add_pd(_mm512_add_pd(da, dm), _mm512_sub_pd(l3, u)));
            _mm256_storeu_si256(ia.as_mut_ptr().cast(), a);
            _mm256_storeu_si256(ib.as_mut_ptr().cast(), b);
            store_group(ch, &idx, n, &due_ab, &due_rest, &ia, &ib);
        }
        ch.pending = pending;
        ch.pending.clear();
    }

    /// Lanes 4h..4h + 4's squared distances to the centre `cv` (broadcast coordinates), the
    /// coordinates summed in order from 0.0 as [`super::sqdist_n`] does.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn sqdist_x86<const D: usize, const V: usize>(x: &[[std::arch::x86_64::__m256d; V]; D], h: usize, cv: &[std::arch::x86_64::__m256d; D]) -> std::arch::x86_64::__m256d {
        use std::arch::x86_64::*;
        let mut s = _mm256_setzero_pd();
        for j in 0..D {
            let e = _mm256_sub_pd(x[j][h], cv[j]);
            s = _mm256_add_pd(s, _mm256_mul_pd(e, e));
        }
        s
    }

    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn search_x86<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
        use std::arch::x86_64::*;
        const V: usize = LANES / 4;
        assert!(pass.d == D && (D == 4 || D == 5));
        let pending = std::mem::take(&mut ch.pending);
        let len = ch.assign.len();
        assert!(pass.data.len() >= (base + len) * D && pass.drift.len() * D == pass.centers.len());
        let data = pass.data.as_ptr().add(base * D);
        let drift = pass.drift.as_ptr();
        let inf = _mm256_set1_pd(f64::INFINITY);
        let (one, abs) = (_mm256_set1_pd(1.0 + SLACK), _mm256_set1_pd(SLACK_ABS));
        let dm = _mm256_set1_pd(pass.drift_max);
        // The index bits of the packed search (as `search_wasm`), for k ≤ 256 centres.
        let k = pass.centers.len() / D;
        let packed = (k <= 256).then(|| super::index_bits(k));
        let bits = packed.unwrap_or(0);
        let (hi, lo) = (_mm256_set1_epi64x(-1i64 << bits), _mm256_set1_epi64x(!(-1i64 << bits)));
        let (hi_pd, unit, max) = (_mm256_castsi256_pd(hi), _mm256_set1_epi64x(1i64 << bits), _mm256_set1_pd(f64::MAX));
        // The low 32 bits of four 64-bit lanes into the low 128 bits.
        let low32 = _mm256_setr_epi32(0, 2, 4, 6, 0, 2, 4, 6);
        for (gi, group) in pending.chunks(LANES).enumerate() {
            let n = group.len();
            // A short last group repeats its last point.
            let idx: [usize; LANES] = std::array::from_fn(|l| group[l.min(n - 1)] as usize);
            debug_assert!(idx.iter().all(|&j| j < len));
            prefetch_next(&pending, gi, data, D, ch);
            // Rows r_l = the first four coordinates of point l; 4×4 transposes give x[j][h] =
            // coordinate j of lanes 4h..4h+4; a fifth coordinate is gathered.
            let mut x = [[_mm256_setzero_pd(); V]; D];
            for h in 0..V {
                let p: [*const f64; 4] = std::array::from_fn(|l| data.add(idx[4 * h + l] * D));
                let r: [__m256d; 4] = std::array::from_fn(|l| _mm256_loadu_pd(p[l]));
                let t0 = _mm256_unpacklo_pd(r[0], r[1]);
                let t1 = _mm256_unpackhi_pd(r[0], r[1]);
                let t2 = _mm256_unpacklo_pd(r[2], r[3]);
                let t3 = _mm256_unpackhi_pd(r[2], r[3]);
                x[0][h] = _mm256_permute2f128_pd::<0x20>(t0, t2);
                x[1][h] = _mm256_permute2f128_pd::<0x20>(t1, t3);
                x[2][h] = _mm256_permute2f128_pd::<0x31>(t0, t2);
                x[3][h] = _mm256_permute2f128_pd::<0x31>(t1, t3);
                if D == 5 {
                    x[D - 1][h] = _mm256_set_pd(*p[3].add(4), *p[2].add(4), *p[1].add(4), *p[0].add(4));
                }
            }
            let (mut b1, mut b2, mut b3) = ([inf; V], [inf; V], [inf; V]);
            let (mut i1, mut i2) = ([_mm256_setzero_pd(); V], [_mm256_setzero_pd(); V]);
            let mut tie = 0u32;
            if packed.is_some() {
                // Each distance with its centre's index in the low bits: a min/max network
                // keeps the three smallest with their indices (see `search_wasm`).
                for (c, cen) in pass.centers.chunks_exact(D).enumerate() {
                    let cf = _mm256_castsi256_pd(_mm256_set1_epi64x(c as i64));
                    let cv: [__m256d; D] = std::array::from_fn(|j| _mm256_set1_pd(cen[j]));
                    for h in 0..V {
                        let s = sqdist_x86::<D, V>(&x, h, &cv);
                        // inf (an overflow) would pack into a NaN: clamped, it ties instead.
                        let p = _mm256_or_pd(_mm256_and_pd(_mm256_min_pd(s, max), hi_pd), cf);
                        b3[h] = _mm256_min_pd(_mm256_max_pd(p, b2[h]), b3[h]);
                        b2[h] = _mm256_min_pd(_mm256_max_pd(p, b1[h]), b2[h]);
                        b1[h] = _mm256_min_pd(b1[h], p);
                    }
                }
            } else {
                for (c, cen) in pass.centers.chunks_exact(D).enumerate() {
                    let cf = _mm256_set1_pd(c as f64);
                    let cv: [__m256d; D] = std::array::from_fn(|j| _mm256_set1_pd(cen[j]));
                    for h in 0..V {
                        keep_three_x86(sqdist_x86::<D, V>(&x, h, &cv), cf, &mut b1[h], &mut b2[h], &mut b3[h], &mut i1[h], &mut i2[h]);
                    }
                }
            }
            // The new bounds, as `Pass::settle` computes them.
            let mut due_ab = [0.0f64; LANES];
            let mut due_rest = [0.0f64; LANES];
            let mut ia = [0i32; LANES];
            let mut ib = [0i32; LANES];
            for h in 0..V {
                let o = 4 * h;
                let (u, l2, l3, a, b) = if packed.is_some() {
                    // Lower bounds from the truncated values, the nearest's upper bound one
                    // index unit up; equal truncations leave the nearest in doubt.
                    let (t1, t2, t3) = (_mm256_and_pd(b1[h], hi_pd), _mm256_and_pd(b2[h], hi_pd), _mm256_and_pd(b3[h], hi_pd));
                    tie |= (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(t1, t2)) as u32) << o;
                    let idx_of = |v: __m256d| _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(_mm256_and_si256(_mm256_castpd_si256(v), lo), low32));
                    let t1_up = _mm256_castsi256_pd(_mm256_add_epi64(_mm256_castpd_si256(t1), unit));
                    (_mm256_add_pd(_mm256_mul_pd(_mm256_sqrt_pd(t1_up), one), abs), _mm256_sqrt_pd(t2), _mm256_sqrt_pd(t3), idx_of(b1[h]), idx_of(b2[h]))
                } else {
                    let u = _mm256_add_pd(_mm256_mul_pd(_mm256_sqrt_pd(b1[h]), one), abs);
                    (u, _mm256_sqrt_pd(b2[h]), _mm256_sqrt_pd(b3[h]), _mm256_cvttpd_epi32(i1[h]), _mm256_cvttpd_epi32(i2[h]))
                };
                let da = _mm256_i32gather_pd::<8>(drift, a);
                let db = _mm256_i32gather_pd::<8>(drift, b);
                _mm256_storeu_pd(due_ab[o..].as_mut_ptr(), _mm256_add_pd(_mm256_add_pd(da, db), _mm256_sub_pd(l2, u)));
                _mm256_storeu_pd(due_rest[o..].as_mut_ptr(), _mm256_add_pd(_mm256_add_pd(da, dm), _mm256_sub_pd(l3, u)));
                _mm_storeu_si128(ia[o..].as_mut_ptr().cast(), a);
                _mm_storeu_si128(ib[o..].as_mut_ptr().cast(), b);
            }
            if tie == 0 {
                store_group(ch, &idx, n, &due_ab, &due_rest, &ia, &ib);
            } else {
                // The points in doubt get the exact search, in lane (index) order as every move.
                for l in 0..n {
                    if tie & (1 << l) != 0 {
                        #[cfg(test)]
                        super::PACKED_TIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        pass.search::<D>(base, idx[l], ch);
                    } else {
                        let one_lane: [usize; LANES] = [idx[l]; LANES];
                        let pick = |v: &[f64; LANES]| [v[l]; LANES];
                        store_group(ch, &one_lane, 1, &pick(&due_ab), &pick(&due_rest), &[ia[l]; LANES], &[ib[l]; LANES]);
                    }
                }
            }
        }
        ch.pending = pending;
        ch.pending.clear();
    }

    /// The centres' drifts for eight centre indices: one two-table permute while k ≤ 16, a
    /// gather otherwise.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn drift_of(pass: &Pass, table: Option<(std::arch::x86_64::__m512d, std::arch::x86_64::__m512d)>, c: std::arch::x86_64::__m256i) -> std::arch::x86_64::__m512d {
        use std::arch::x86_64::*;
        match table {
            Some((lo, hi)) => _mm512_permutex2var_pd(lo, _mm512_cvtepu32_epi64(c), hi),
            None => _mm512_i32gather_pd::<8>(c, pass.drift.as_ptr()),
        }
    }

    /// The drift table for [`drift_of`] (padded with zeros), if k ≤ 16.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn drift_table(pass: &Pass) -> Option<(std::arch::x86_64::__m512d, std::arch::x86_64::__m512d)> {
        use std::arch::x86_64::*;
        (pass.drift.len() <= 16).then(|| {
            let mut t = [0.0f64; 16];
            t[..pass.drift.len()].copy_from_slice(pass.drift);
            (_mm512_loadu_pd(t.as_ptr()), _mm512_loadu_pd(t[8..].as_ptr()))
        })
    }

    /// The points from j on of a vector [`Pass::rebuild_candidates`] (fewer than a vector's
    /// worth), scalar; n candidates and nd due points so far. Returns both counts.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn rebuild_tail(pass: &Pass, ch: &mut Chunk, h: f64, j: usize, mut n: usize, mut nd: usize) -> (usize, usize) {
        let (drift, drift_max, g) = (pass.drift, pass.drift_max, 2.0 * pass.drift_max);
        for j in j..ch.assign.len() {
            let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
            let slack = super::min2(ch.due_ab[j] - (da + db), ch.due_rest[j] - (da + drift_max));
            let w = g + slack - WAKE_SLACK;
            ch.cand[n] = j as u32;
            n += usize::from(w <= h);
            ch.due[nd] = j as u32;
            nd += usize::from((da + db >= ch.due_ab[j]) | (da + drift_max >= ch.due_rest[j]));
        }
        (n, nd)
    }

    /// The candidates from t on of a vector [`Pass::collect_due`], scalar; n due so far.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    fn collect_tail(pass: &Pass, ch: &mut Chunk, t: usize, mut n: usize) -> usize {
        let (drift, drift_max) = (pass.drift, pass.drift_max);
        for t in t..ch.cand.len() {
            let j = ch.cand[t] as usize;
            let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
            ch.due[n] = j as u32;
            n += usize::from((da + db >= ch.due_ab[j]) | (da + drift_max >= ch.due_rest[j]));
        }
        n
    }

    /// [`Pass::rebuild_candidates`], eight points a step: the same operations lane by lane
    /// (`min2(x, y)` is `_mm512_min_pd(y, x)`), the candidates and the due points
    /// compress-stored.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn rebuild_avx512(pass: &Pass, ch: &mut Chunk, h: f64) -> (usize, usize) {
        use std::arch::x86_64::*;
        let len = ch.assign.len();
        assert!(ch.second.len() == len && ch.due_ab.len() == len && ch.due_rest.len() == len && ch.cand.len() == len && ch.due.len() == len);
        let table = drift_table(pass);
        let (dm, g, ws, hv) = (_mm512_set1_pd(pass.drift_max), _mm512_set1_pd(2.0 * pass.drift_max), _mm512_set1_pd(WAKE_SLACK), _mm512_set1_pd(h));
        let step = _mm256_set1_epi32(8);
        let mut iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let (assign, second, due_ab, due_rest, cand, due) = (ch.assign.as_ptr(), ch.second.as_ptr(), ch.due_ab.as_ptr(), ch.due_rest.as_ptr(), ch.cand.as_mut_ptr(), ch.due.as_mut_ptr());
        let (mut n, mut nd) = (0usize, 0usize);
        let mut j = 0;
        while j + 8 <= len {
            let da = drift_of(pass, table, _mm256_loadu_si256(assign.add(j).cast()));
            let db = drift_of(pass, table, _mm256_loadu_si256(second.add(j).cast()));
            let (dab, drs) = (_mm512_loadu_pd(due_ab.add(j)), _mm512_loadu_pd(due_rest.add(j)));
            let (sab, srs) = (_mm512_add_pd(da, db), _mm512_add_pd(da, dm));
            let x = _mm512_sub_pd(dab, sab);
            let y = _mm512_sub_pd(drs, srs);
            let w = _mm512_sub_pd(_mm512_add_pd(g, _mm512_min_pd(y, x)), ws);
            let m = _mm512_cmp_pd_mask::<_CMP_LE_OQ>(w, hv);
            _mm256_mask_compressstoreu_epi32(cand.add(n).cast(), m, iota);
            n += m.count_ones() as usize;
            let md = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(sab, dab) | _mm512_cmp_pd_mask::<_CMP_GE_OQ>(srs, drs);
            _mm256_mask_compressstoreu_epi32(due.add(nd).cast(), md, iota);
            nd += md.count_ones() as usize;
            iota = _mm256_add_epi32(iota, step);
            j += 8;
        }
        rebuild_tail(pass, ch, h, j, n, nd)
    }

    /// [`Pass::collect_due`], eight candidates a step (contiguous loads when every point is a
    /// candidate, gathers otherwise), the due points compress-stored.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn collect_due_avx512(pass: &Pass, ch: &mut Chunk) -> usize {
        use std::arch::x86_64::*;
        let len = ch.assign.len();
        let nc = ch.cand.len();
        assert!(nc <= len && ch.due.len() == len && ch.second.len() == len && ch.due_ab.len() == len && ch.due_rest.len() == len);
        debug_assert!(ch.cand.iter().all(|&j| (j as usize) < len));
        let dense = nc == len; // then the candidates are 0, 1, …, len − 1
        let table = drift_table(pass);
        let dm = _mm512_set1_pd(pass.drift_max);
        let (assign, second, due_ab, due_rest, cand, due) = (ch.assign.as_ptr(), ch.second.as_ptr(), ch.due_ab.as_ptr(), ch.due_rest.as_ptr(), ch.cand.as_ptr(), ch.due.as_mut_ptr());
        let mut n = 0usize;
        let mut t = 0;
        while t + 8 <= nc {
            let idx = _mm256_loadu_si256(cand.add(t).cast());
            let (a, b, dab, drs) = if dense {
                (
                    _mm256_loadu_si256(assign.add(t).cast()),
                    _mm256_loadu_si256(second.add(t).cast()),
                    _mm512_loadu_pd(due_ab.add(t)),
                    _mm512_loadu_pd(due_rest.add(t)),
                )
            } else {
                (
                    _mm256_i32gather_epi32::<4>(assign.cast(), idx),
                    _mm256_i32gather_epi32::<4>(second.cast(), idx),
                    _mm512_i32gather_pd::<8>(idx, due_ab.cast()),
                    _mm512_i32gather_pd::<8>(idx, due_rest.cast()),
                )
            };
            let da = drift_of(pass, table, a);
            let db = drift_of(pass, table, b);
            let m = _mm512_cmp_pd_mask::<_CMP_GE_OQ>(_mm512_add_pd(da, db), dab) | _mm512_cmp_pd_mask::<_CMP_GE_OQ>(_mm512_add_pd(da, dm), drs);
            _mm256_mask_compressstoreu_epi32(due.add(n).cast(), m, idx);
            n += m.count_ones() as usize;
            t += 8;
        }
        collect_tail(pass, ch, t, n)
    }

    /// For each 8-bit mask, the lane indices of its set bits first (the rest 0): a compress
    /// store for AVX2, which has no compress instruction, by one permute.
    #[cfg(target_arch = "x86_64")]
    const COMPRESS8: [[u32; 8]; 256] = {
        let mut t = [[0u32; 8]; 256];
        let mut m = 0;
        while m < 256 {
            let (mut n, mut l) = (0, 0);
            while l < 8 {
                if m & (1 << l) != 0 {
                    t[m][n] = l as u32;
                    n += 1;
                }
                l += 1;
            }
            m += 1;
        }
        t
    };

    /// Stores the lanes of `v` that `m` selects, in order, at `out` (eight lanes written: the
    /// caller has room for them); returns how many were selected.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn compress_store_avx2(out: *mut u32, m: u32, v: std::arch::x86_64::__m256i) -> usize {
        use std::arch::x86_64::*;
        let perm = _mm256_loadu_si256(COMPRESS8[m as usize].as_ptr().cast());
        _mm256_storeu_si256(out.cast(), _mm256_permutevar8x32_epi32(v, perm));
        m.count_ones() as usize
    }

    /// Four points' entries of the pair table (their bytes `p`), as the vectors D_a + D_b and
    /// D_a + D_max: four 16-byte loads and two unpacks instead of two gathers of the drifts
    /// and two adds (gathers are slow on AMD's cores).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn pair_sums4(t: &PairDrifts, p: [u8; 4]) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
        use std::arch::x86_64::*;
        let e = |i: usize| t.0[p[i] as usize].as_ptr();
        let v02 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(e(0))), _mm_loadu_pd(e(2)));
        let v13 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(e(1))), _mm_loadu_pd(e(3)));
        (_mm256_unpacklo_pd(v02, v13), _mm256_unpackhi_pd(v02, v13))
    }

    /// The drifts of the centres in the four 32-bit indices `c` (a gather: AVX2 has no
    /// two-table permute of f64).
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn drift4(pass: &Pass, c: std::arch::x86_64::__m128i) -> std::arch::x86_64::__m256d {
        std::arch::x86_64::_mm256_i32gather_pd::<8>(pass.drift.as_ptr(), c)
    }

    /// [`Pass::rebuild_candidates`] for AVX2, eight points a step in two halves: the same
    /// operations lane by lane (`min2(x, y)` is `_mm256_min_pd(y, x)`), the candidates and
    /// the due points compress-stored by a permute. The sums D_a + D_b and D_a + D_max come
    /// from the pair table for k ≤ 16 (four 16-byte loads: gathers are slow on AMD's cores),
    /// otherwise from two gathers of the drifts.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn rebuild_avx2(pass: &Pass, ch: &mut Chunk, h: f64) -> (usize, usize) {
        use std::arch::x86_64::*;
        let len = ch.assign.len();
        assert!(ch.second.len() == len && ch.pair.len() == len && ch.due_ab.len() == len && ch.due_rest.len() == len && ch.cand.len() == len && ch.due.len() == len);
        debug_assert!(ch.assign.iter().chain(&ch.second).all(|&c| (c as usize) < pass.drift.len()));
        let dm = _mm256_set1_pd(pass.drift_max);
        let (assign, second, pair) = (ch.assign.as_ptr(), ch.second.as_ptr(), ch.pair.as_ptr());
        // The body reads four points from o on (o + 4 ≤ len).
        match pass.pairs {
            Some(t) => rebuild_body_avx2(pass, ch, h, |o| pair_sums4(t, pair.add(o).cast::<[u8; 4]>().read_unaligned())),
            None => rebuild_body_avx2(pass, ch, h, |o| {
                let da = drift4(pass, _mm_loadu_si128(assign.add(o).cast()));
                let db = drift4(pass, _mm_loadu_si128(second.add(o).cast()));
                (_mm256_add_pd(da, db), _mm256_add_pd(da, dm))
            }),
        }
    }

    /// [`rebuild_avx2`]'s loop, with `sums(o)` = (D_a + D_b, D_a + D_max) of points o … o + 3.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn rebuild_body_avx2(
        pass: &Pass,
        ch: &mut Chunk,
        h: f64,
        sums: impl Fn(usize) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d),
    ) -> (usize, usize) {
        use std::arch::x86_64::*;
        let len = ch.assign.len();
        let (g, ws, hv) = (_mm256_set1_pd(2.0 * pass.drift_max), _mm256_set1_pd(WAKE_SLACK), _mm256_set1_pd(h));
        let step = _mm256_set1_epi32(8);
        let mut iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let (due_ab, due_rest, cand, due) = (ch.due_ab.as_ptr(), ch.due_rest.as_ptr(), ch.cand.as_mut_ptr(), ch.due.as_mut_ptr());
        let (mut n, mut nd) = (0usize, 0usize);
        let mut j = 0;
        while j + 8 <= len {
            let (mut m, mut md) = (0u32, 0u32);
            for half in 0..2 {
                let o = j + 4 * half;
                let (sab, srs) = sums(o);
                let (dab, drs) = (_mm256_loadu_pd(due_ab.add(o)), _mm256_loadu_pd(due_rest.add(o)));
                let x = _mm256_sub_pd(dab, sab);
                let y = _mm256_sub_pd(drs, srs);
                let w = _mm256_sub_pd(_mm256_add_pd(g, _mm256_min_pd(y, x)), ws);
                m |= (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(w, hv)) as u32) << (4 * half);
                let hit = _mm256_or_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(sab, dab), _mm256_cmp_pd::<_CMP_GE_OQ>(srs, drs));
                md |= (_mm256_movemask_pd(hit) as u32) << (4 * half);
            }
            // n, nd ≤ j, so the eight lanes written stay within cand and due (len ≥ j + 8).
            n += compress_store_avx2(cand.add(n), m, iota);
            nd += compress_store_avx2(due.add(nd), md, iota);
            iota = _mm256_add_epi32(iota, step);
            j += 8;
        }
        rebuild_tail(pass, ch, h, j, n, nd)
    }

    /// [`Pass::collect_due`] for AVX2, eight candidates a step in two halves, the due points
    /// compress-stored. Every point a candidate: contiguous loads. Otherwise the candidates'
    /// values by index: for k ≤ 16 the pair bytes and thresholds by scalar loads and the sums
    /// from the pair table (four loads and two inserts cost less than a gather on AMD's
    /// cores), for larger k by gathers.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn collect_due_avx2(pass: &Pass, ch: &mut Chunk) -> usize {
        use std::arch::x86_64::*;
        let len = ch.assign.len();
        let nc = ch.cand.len();
        assert!(nc <= len && ch.due.len() == len && ch.second.len() == len && ch.pair.len() == len && ch.due_ab.len() == len && ch.due_rest.len() == len);
        debug_assert!(ch.cand.iter().all(|&j| (j as usize) < len));
        debug_assert!(ch.assign.iter().chain(&ch.second).all(|&c| (c as usize) < pass.drift.len()));
        let dm = _mm256_set1_pd(pass.drift_max);
        let (assign, second, pair, due_ab, due_rest, cand) = (ch.assign.as_ptr(), ch.second.as_ptr(), ch.pair.as_ptr(), ch.due_ab.as_ptr(), ch.due_rest.as_ptr(), ch.cand.as_ptr());
        let drift_sums = |a: __m128i, b: __m128i| {
            let (da, db) = (drift4(pass, a), drift4(pass, b));
            (_mm256_add_pd(da, db), _mm256_add_pd(da, dm))
        };
        // `get(o, i4)`: (D_a + D_b, D_a + D_max, threshold ab, threshold rest) of candidates
        // o … o + 3, whose indices are i4.
        match (nc == len, pass.pairs) {
            (true, Some(t)) => collect_body_avx2(pass, ch, |o, _| {
                let (sab, srs) = pair_sums4(t, pair.add(o).cast::<[u8; 4]>().read_unaligned());
                (sab, srs, _mm256_loadu_pd(due_ab.add(o)), _mm256_loadu_pd(due_rest.add(o)))
            }),
            (true, None) => collect_body_avx2(pass, ch, |o, _| {
                let (sab, srs) = drift_sums(_mm_loadu_si128(assign.add(o).cast()), _mm_loadu_si128(second.add(o).cast()));
                (sab, srs, _mm256_loadu_pd(due_ab.add(o)), _mm256_loadu_pd(due_rest.add(o)))
            }),
            (false, Some(t)) => collect_body_avx2(pass, ch, |o, _| {
                let js = [*cand.add(o), *cand.add(o + 1), *cand.add(o + 2), *cand.add(o + 3)].map(|j| j as usize);
                let (sab, srs) = pair_sums4(t, js.map(|j| *pair.add(j)));
                let at = |v: *const f64| _mm256_setr_pd(*v.add(js[0]), *v.add(js[1]), *v.add(js[2]), *v.add(js[3]));
                (sab, srs, at(due_ab), at(due_rest))
            }),
            (false, None) => collect_body_avx2(pass, ch, |_, i4| {
                let (sab, srs) = drift_sums(_mm_i32gather_epi32::<4>(assign.cast(), i4), _mm_i32gather_epi32::<4>(second.cast(), i4));
                (sab, srs, _mm256_i32gather_pd::<8>(due_ab, i4), _mm256_i32gather_pd::<8>(due_rest, i4))
            }),
        }
    }

    /// [`collect_due_avx2`]'s loop over the candidate list.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn collect_body_avx2(
        pass: &Pass,
        ch: &mut Chunk,
        get: impl Fn(usize, std::arch::x86_64::__m128i) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d, std::arch::x86_64::__m256d, std::arch::x86_64::__m256d),
    ) -> usize {
        use std::arch::x86_64::*;
        let nc = ch.cand.len();
        let (cand, due) = (ch.cand.as_ptr(), ch.due.as_mut_ptr());
        let mut n = 0usize;
        let mut t = 0;
        while t + 8 <= nc {
            let idx = _mm256_loadu_si256(cand.add(t).cast());
            let mut m = 0u32;
            for half in 0..2 {
                let i4 = if half == 0 { _mm256_castsi256_si128(idx) } else { _mm256_extracti128_si256::<1>(idx) };
                let (sab, srs, dab, drs) = get(t + 4 * half, i4);
                let hit = _mm256_or_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(sab, dab), _mm256_cmp_pd::<_CMP_GE_OQ>(srs, drs));
                m |= (_mm256_movemask_pd(hit) as u32) << (4 * half);
            }
            // n ≤ t, so the eight lanes written stay within due (len ≥ nc ≥ t + 8).
            n += compress_store_avx2(due.add(n), m, idx);
            t += 8;
        }
        collect_tail(pass, ch, t, n)
    }

    /// [`super::seed_chunk`] for wasm simd128, two points a vector (rows transposed in
    /// registers as in [`search_wasm`]); the same sums and comparisons lane by lane.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn seed_chunk_wasm<const D: usize>(rows: &[f64], c: &[f64], w: &mut [f64]) -> Vec<f64> {
        use std::arch::wasm32::*;
        assert!(D == 4 || D == 5);
        let cv: [v128; D] = std::array::from_fn(|j| f64x2_splat(c[j]));
        let pairs = w.len() / 2;
        for i in 0..pairs {
            let (p, q) = (&rows[2 * i * D..2 * i * D + D], &rows[(2 * i + 1) * D..(2 * i + 1) * D + D]);
            // SAFETY: p and q hold D ≥ 4 values: each load reads two in bounds.
            let (p01, p23, q01, q23) = unsafe {
                (v128_load(p.as_ptr().cast()), v128_load(p[2..].as_ptr().cast()), v128_load(q.as_ptr().cast()), v128_load(q[2..].as_ptr().cast()))
            };
            let mut x = [
                i64x2_shuffle::<0, 2>(p01, q01),
                i64x2_shuffle::<1, 3>(p01, q01),
                i64x2_shuffle::<0, 2>(p23, q23),
                i64x2_shuffle::<1, 3>(p23, q23),
                f64x2_splat(0.0),
            ];
            if D == 5 {
                x[4] = f64x2(p[4], q[4]);
            }
            let mut s = f64x2_splat(0.0);
            for j in 0..D {
                let e = f64x2_sub(x[j], cv[j]);
                s = f64x2_add(s, f64x2_mul(e, e));
            }
            let old = f64x2(w[2 * i], w[2 * i + 1]);
            let m = v128_bitselect(s, old, f64x2_lt(s, old)); // min2(old, s)
            w[2 * i] = f64x2_extract_lane::<0>(m);
            w[2 * i + 1] = f64x2_extract_lane::<1>(m);
        }
        for i in 2 * pairs..w.len() {
            w[i] = super::min2(w[i], super::sqdist_n::<D>(&rows[i * D..(i + 1) * D], c));
        }
        w.chunks(super::SEED_BLOCK).map(super::block_sum).collect::<Vec<f64>>()
    }

    /// The drifts as a 64-entry table for the wasm scans, if k ≤ 64: a masked index needs no
    /// bounds check, and the mask changes nothing (every centre index is below k).
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn drift_table_wasm(pass: &Pass) -> Option<[f64; 64]> {
        (pass.drift.len() <= 64).then(|| {
            let mut t = [0.0f64; 64];
            t[..pass.drift.len()].copy_from_slice(pass.drift);
            t
        })
    }

    /// [`Pass::collect_due`] when every point is a candidate, for wasm simd128 and k ≤ 64: two
    /// points a step, read in order, the drifts looked up lane by lane; the same comparisons
    /// (`f64x2_ge` is `>=` lane by lane). None for k > 64.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn collect_dense_wasm(pass: &Pass, ch: &mut Chunk) -> Option<usize> {
        use std::arch::wasm32::*;
        if let Some(t) = pass.pairs {
            return Some(collect_dense_pairs_wasm(t, ch));
        }
        let t = drift_table_wasm(pass)?;
        let len = ch.assign.len();
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let due = &mut ch.due[..len];
        let look = |c: u32| t[(c & 63) as usize];
        let dm = f64x2_splat(pass.drift_max);
        let mut n = 0usize;
        for base in (0..len).step_by(64) {
            let end = (base + 64).min(len);
            let mut mask = 0u64;
            let mut j = base;
            while j + 2 <= end {
                let da = f64x2(look(assign[j]), look(assign[j + 1]));
                let db = f64x2(look(second[j]), look(second[j + 1]));
                let dab = f64x2(due_ab[j], due_ab[j + 1]);
                let drs = f64x2(due_rest[j], due_rest[j + 1]);
                let m = v128_or(f64x2_ge(f64x2_add(da, db), dab), f64x2_ge(f64x2_add(da, dm), drs));
                mask |= (i64x2_bitmask(m) as u64) << (j - base);
                j += 2;
            }
            if j < end {
                let (da, db) = (look(assign[j]), look(second[j]));
                mask |= u64::from((da + db >= due_ab[j]) | (da + pass.drift_max >= due_rest[j])) << (j - base);
            }
            n = push_set_bits(due, n, base, mask);
        }
        Some(n)
    }

    /// [`Pass::collect_due`] over a candidate list (not every point) for wasm simd128 and
    /// k ≤ 16: per candidate one 16-byte load of its pair-table entry [D_a + D_b, D_a + D_max]
    /// against its two thresholds in one vector; the same comparisons (`f64x2_ge`, either lane).
    /// The portable loop compiled to about twenty instructions a candidate, three of them
    /// bounds checks.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn collect_sparse_pairs_wasm(t: &PairDrifts, ch: &mut Chunk) -> usize {
        use std::arch::wasm32::*;
        let len = ch.assign.len();
        assert!(ch.pair.len() == len && ch.due_ab.len() == len && ch.due_rest.len() == len && ch.due.len() == len && ch.cand.len() <= len);
        debug_assert!(ch.cand.iter().all(|&j| (j as usize) < len));
        let (pair, due_ab, due_rest) = (ch.pair.as_ptr(), ch.due_ab.as_ptr(), ch.due_rest.as_ptr());
        let (cand, due) = (&ch.cand[..], &mut ch.due[..len]);
        let mut n = 0usize;
        // Masks of 64 candidates, then their set bits, as in `collect_dense_pairs_wasm`.
        for group in cand.chunks(64) {
            let mut mask = 0u64;
            for (k, &j) in group.iter().enumerate() {
                let j = j as usize;
                // SAFETY: the candidates are indices of the chunk's points (< len, checked in
                // debug builds above; the rebuilds write only such indices), every array holds
                // len values; a table entry is two f64s.
                let hit = unsafe {
                    let sums = v128_load(t.0[*pair.add(j) as usize].as_ptr().cast());
                    let limits = f64x2(*due_ab.add(j), *due_rest.add(j));
                    v128_any_true(f64x2_ge(sums, limits))
                };
                mask |= u64::from(hit) << k;
            }
            while mask != 0 {
                due[n] = group[mask.trailing_zeros() as usize];
                n += 1;
                mask &= mask - 1;
            }
        }
        n
    }

    /// Two points' entries of the pair table, as the vectors (D_a + D_b) and (D_a + D_max).
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn pair_sums_wasm(t: &PairDrifts, p: u8, q: u8) -> (std::arch::wasm32::v128, std::arch::wasm32::v128) {
        use std::arch::wasm32::*;
        let (tp, tq) = (&t.0[p as usize], &t.0[q as usize]);
        // SAFETY: each entry is two f64s; v128_load has no alignment requirement.
        let (vp, vq) = unsafe { (v128_load(tp.as_ptr().cast()), v128_load(tq.as_ptr().cast())) };
        (i64x2_shuffle::<0, 2>(vp, vq), i64x2_shuffle::<1, 3>(vp, vq))
    }

    /// [`collect_dense_wasm`] for k ≤ 16: each point's two sums from the pair table (one byte
    /// and one 16-byte load a point; no index masks, no adds); the same comparisons.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    fn collect_dense_pairs_wasm(t: &PairDrifts, ch: &mut Chunk) -> usize {
        use std::arch::wasm32::*;
        let len = ch.assign.len();
        let (pair, due_ab, due_rest) = (&ch.pair[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let due = &mut ch.due[..len];
        let mut n = 0usize;
        // 64 points' tests into a mask, then the mask's set bits into the list: a store of each
        // point's index at a position that hung on the tests before it had kept the loop
        // waiting on its stores.
        for base in (0..len).step_by(64) {
            let end = (base + 64).min(len);
            let mut mask = 0u64;
            let mut j = base;
            while j + 2 <= end {
                let (sab, srs) = pair_sums_wasm(t, pair[j], pair[j + 1]);
                let dab = f64x2(due_ab[j], due_ab[j + 1]);
                let drs = f64x2(due_rest[j], due_rest[j + 1]);
                mask |= (i64x2_bitmask(v128_or(f64x2_ge(sab, dab), f64x2_ge(srs, drs))) as u64) << (j - base);
                j += 2;
            }
            if j < end {
                let [sab, srs] = t.0[pair[j] as usize];
                mask |= u64::from((sab >= due_ab[j]) | (srs >= due_rest[j])) << (j - base);
            }
            n = push_set_bits(due, n, base, mask);
        }
        n
    }

    /// Appends base + b for every set bit b of `mask`, in order, to `list` from position n;
    /// returns the new length.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    #[inline(always)]
    fn push_set_bits(list: &mut [u32], mut n: usize, base: usize, mut mask: u64) -> usize {
        while mask != 0 {
            list[n] = (base + mask.trailing_zeros() as usize) as u32;
            n += 1;
            mask &= mask - 1;
        }
        n
    }

    /// [`rebuild_wasm`] for k ≤ 16, the sums from the pair table; the same operations. Its own
    /// loop, like [`collect_dense_pairs_wasm`]: one loop with the sums' loader as a closure (as
    /// the AVX2 scans have) ran the wasm k-means 25–30 % slower in V8.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    fn rebuild_pairs_wasm(pass: &Pass, t: &PairDrifts, ch: &mut Chunk, h: f64) -> (usize, usize) {
        use std::arch::wasm32::*;
        let len = ch.assign.len();
        let (pair, due_ab, due_rest) = (&ch.pair[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let cand = &mut ch.cand[..len];
        let due = &mut ch.due[..len];
        let (g, ws, hv) = (f64x2_splat(2.0 * pass.drift_max), f64x2_splat(WAKE_SLACK), f64x2_splat(h));
        let (mut n, mut nd) = (0usize, 0usize);
        let g1 = 2.0 * pass.drift_max;
        // As in `collect_dense_pairs_wasm`: masks of 64 points, then their set bits.
        for base in (0..len).step_by(64) {
            let end = (base + 64).min(len);
            let (mut mc, mut md) = (0u64, 0u64);
            let mut j = base;
            while j + 2 <= end {
                let (sab, srs) = pair_sums_wasm(t, pair[j], pair[j + 1]);
                let (dab, drs) = (f64x2(due_ab[j], due_ab[j + 1]), f64x2(due_rest[j], due_rest[j + 1]));
                let x = f64x2_sub(dab, sab);
                let y = f64x2_sub(drs, srs);
                let w = f64x2_sub(f64x2_add(g, f64x2_pmin(x, y)), ws);
                mc |= (i64x2_bitmask(f64x2_le(w, hv)) as u64) << (j - base);
                md |= (i64x2_bitmask(v128_or(f64x2_ge(sab, dab), f64x2_ge(srs, drs))) as u64) << (j - base);
                j += 2;
            }
            if j < end {
                let [sab, srs] = t.0[pair[j] as usize];
                let w = g1 + super::min2(due_ab[j] - sab, due_rest[j] - srs) - WAKE_SLACK;
                mc |= u64::from(w <= h) << (j - base);
                md |= u64::from((sab >= due_ab[j]) | (srs >= due_rest[j])) << (j - base);
            }
            n = push_set_bits(cand, n, base, mc);
            nd = push_set_bits(due, nd, base, md);
        }
        (n, nd)
    }

    /// [`Pass::rebuild_candidates`] for wasm simd128 and k ≤ 64: two points a step, the same
    /// operations (`f64x2_pmin(a, b)` is [`super::min2`], `f64x2_ge` is `>=` lane by lane);
    /// returns the numbers of candidates and of due points, or None for k > 64.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn rebuild_wasm(pass: &Pass, ch: &mut Chunk, h: f64) -> Option<(usize, usize)> {
        use std::arch::wasm32::*;
        if let Some(t) = pass.pairs {
            return Some(rebuild_pairs_wasm(pass, t, ch, h));
        }
        let t = drift_table_wasm(pass)?;
        let len = ch.assign.len();
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let cand = &mut ch.cand[..len];
        let due = &mut ch.due[..len];
        let look = |c: u32| t[(c & 63) as usize];
        let (dm, g, ws, hv) = (f64x2_splat(pass.drift_max), f64x2_splat(2.0 * pass.drift_max), f64x2_splat(WAKE_SLACK), f64x2_splat(h));
        let (mut n, mut nd) = (0usize, 0usize);
        let (drift_max, g1) = (pass.drift_max, 2.0 * pass.drift_max);
        for base in (0..len).step_by(64) {
            let end = (base + 64).min(len);
            let (mut mc, mut md) = (0u64, 0u64);
            let mut j = base;
            while j + 2 <= end {
                let da = f64x2(look(assign[j]), look(assign[j + 1]));
                let db = f64x2(look(second[j]), look(second[j + 1]));
                let (dab, drs) = (f64x2(due_ab[j], due_ab[j + 1]), f64x2(due_rest[j], due_rest[j + 1]));
                let (sab, srs) = (f64x2_add(da, db), f64x2_add(da, dm));
                let x = f64x2_sub(dab, sab);
                let y = f64x2_sub(drs, srs);
                let w = f64x2_sub(f64x2_add(g, f64x2_pmin(x, y)), ws);
                mc |= (i64x2_bitmask(f64x2_le(w, hv)) as u64) << (j - base);
                md |= (i64x2_bitmask(v128_or(f64x2_ge(sab, dab), f64x2_ge(srs, drs))) as u64) << (j - base);
                j += 2;
            }
            if j < end {
                let (da, db) = (look(assign[j]), look(second[j]));
                let slack = super::min2(due_ab[j] - (da + db), due_rest[j] - (da + drift_max));
                let w = g1 + slack - WAKE_SLACK;
                mc |= u64::from(w <= h) << (j - base);
                md |= u64::from((da + db >= due_ab[j]) | (da + drift_max >= due_rest[j])) << (j - base);
            }
            n = push_set_bits(cand, n, base, mc);
            nd = push_set_bits(due, nd, base, md);
        }
        Some((n, nd))
    }

    /// [`search_x86`] for wasm simd128: two lanes a vector, each pair of points' rows loaded
    /// and transposed in registers, the bounds computed in vectors (the centres' drifts looked
    /// up lane by lane: wasm has no gather).
    ///
    /// For k ≤ 256 each squared distance carries its centre's index in its low mantissa bits
    /// (the few bits k needs), so a min/max network keeps the three smallest and their indices
    /// together: no index selects, which cost V8 three instructions each. The packing moves a
    /// distance by a few ulps, so the bounds come from the truncated values (the distances to
    /// b and the third from below, the nearest's from above), and a point whose two smallest
    /// truncated distances are equal gets the exact search: the nearest centre, hence every
    /// assignment and move, is the naive search's (`check_near_ties` puts two centres an ulp
    /// apart, the later one nearer; the k-means tests cluster a lattice full of exact ties).
    /// The bounds are not bit for bit those of the other builds; they only decide which points
    /// are checked, never the result. 4 % off the wasm k-means in Node.
    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn search_wasm<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
        use std::arch::wasm32::*;
        const V: usize = LANES / 2;
        assert!(pass.d == D && (D == 4 || D == 5));
        let pending = std::mem::take(&mut ch.pending);
        let len = ch.assign.len();
        let data = &pass.data[base * D..(base + len) * D];
        let drift = pass.drift;
        let (one, abs) = (f64x2_splat(1.0 + SLACK), f64x2_splat(SLACK_ABS));
        let dm = f64x2_splat(pass.drift_max);
        // The index bits of the packed search, for k ≤ 256 centres (more: the index search).
        let k = pass.centers.len() / D;
        let packed = (k <= 256).then(|| super::index_bits(k));
        for group in pending.chunks(LANES) {
            let n = group.len();
            let idx: [usize; LANES] = std::array::from_fn(|l| group[l.min(n - 1)] as usize);
            let mut x = [[f64x2_splat(0.0); V]; D];
            for h in 0..V {
                let (p, q) = (&data[idx[2 * h] * D..idx[2 * h] * D + D], &data[idx[2 * h + 1] * D..idx[2 * h + 1] * D + D]);
                // SAFETY: p and q hold D ≥ 4 values: each load reads two in bounds.
                let (p01, p23, q01, q23) = unsafe {
                    (
                        v128_load(p.as_ptr().cast()),
                        v128_load(p[2..].as_ptr().cast()),
                        v128_load(q.as_ptr().cast()),
                        v128_load(q[2..].as_ptr().cast()),
                    )
                };
                x[0][h] = i64x2_shuffle::<0, 2>(p01, q01);
                x[1][h] = i64x2_shuffle::<1, 3>(p01, q01);
                x[2][h] = i64x2_shuffle::<0, 2>(p23, q23);
                x[3][h] = i64x2_shuffle::<1, 3>(p23, q23);
                if D == 5 {
                    x[D - 1][h] = f64x2(p[4], q[4]);
                }
            }
            let mut out = [[0.0f64; LANES]; 2];
            let (mut ia, mut ib) = ([0usize; LANES], [0usize; LANES]);
            let mut tie = 0u32;
            for h in 0..V {
                let xh: [v128; D] = std::array::from_fn(|j| x[j][h]);
                let o = 2 * h;
                let (u, l2, l3) = if let Some(bits) = packed {
                    // Truncated values bound the exact squared distances from below, and the
                    // nearest's from above one unit of the index bits higher; the index bits
                    // say which centres they are. Equal truncations leave the nearest in doubt.
                    let (b1, b2, b3) = nearest_pair_packed_wasm::<D>(&xh, pass.centers, D, bits);
                    let (hi, lo) = (i64x2_splat(-1i64 << bits), i64x2_splat(!(-1i64 << bits)));
                    let (t1, t2, t3) = (v128_and(b1, hi), v128_and(b2, hi), v128_and(b3, hi));
                    let (i1, i2) = (v128_and(b1, lo), v128_and(b2, lo));
                    (ia[o], ia[o + 1]) = (i64x2_extract_lane::<0>(i1) as usize, i64x2_extract_lane::<1>(i1) as usize);
                    (ib[o], ib[o + 1]) = (i64x2_extract_lane::<0>(i2) as usize, i64x2_extract_lane::<1>(i2) as usize);
                    tie |= (i64x2_bitmask(i64x2_eq(t1, t2)) as u32) << o;
                    let t1_up = i64x2_add(t1, i64x2_splat(1i64 << bits));
                    (f64x2_add(f64x2_mul(f64x2_sqrt(t1_up), one), abs), f64x2_sqrt(t2), f64x2_sqrt(t3))
                } else {
                    let (b1, b2, b3, i1, i2) = nearest_pair_wasm::<D>(&xh, pass.centers, D);
                    (ia[o], ia[o + 1]) = (f64x2_extract_lane::<0>(i1) as usize, f64x2_extract_lane::<1>(i1) as usize);
                    (ib[o], ib[o + 1]) = (f64x2_extract_lane::<0>(i2) as usize, f64x2_extract_lane::<1>(i2) as usize);
                    (f64x2_add(f64x2_mul(f64x2_sqrt(b1), one), abs), f64x2_sqrt(b2), f64x2_sqrt(b3))
                };
                let da = f64x2(drift[ia[o]], drift[ia[o + 1]]);
                let db = f64x2(drift[ib[o]], drift[ib[o + 1]]);
                let vals = [f64x2_add(f64x2_add(da, db), f64x2_sub(l2, u)), f64x2_add(f64x2_add(da, dm), f64x2_sub(l3, u))];
                for (row, v) in out.iter_mut().zip(vals) {
                    row[o] = f64x2_extract_lane::<0>(v);
                    row[o + 1] = f64x2_extract_lane::<1>(v);
                }
            }
            for l in 0..n {
                let j = idx[l];
                if tie & (1 << l) != 0 {
                    // The nearest in doubt: the exact search (in index order, as every move).
                    #[cfg(test)]
                    super::PACKED_TIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    pass.search::<D>(base, j, ch);
                    continue;
                }
                ch.due_ab[j] = out[0][l];
                ch.due_rest[j] = out[1][l];
                ch.second[j] = ib[l] as u32;
                let a = ia[l] as u32;
                ch.pair[j] = super::pack_pair(a, ib[l] as u32);
                let old = ch.assign[j];
                if old != a {
                    ch.moves.push((j as u32, old, a));
                    ch.assign[j] = a;
                }
            }
        }
        ch.pending = pending;
        ch.pending.clear();
    }

    #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
    pub(super) fn nearest_three_wasm<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize) -> Found {
        use std::arch::wasm32::*;
        const V: usize = LANES / 2;
        let d = if D == 0 { d } else { D };
        let x: [[v128; V]; 5] = std::array::from_fn(|j| std::array::from_fn(|h| f64x2(xs[j][2 * h], xs[j][2 * h + 1])));
        let inf = f64x2_splat(f64::INFINITY);
        let (mut b1, mut b2, mut b3) = ([inf; V], [inf; V], [inf; V]);
        let (mut i1, mut i2) = ([f64x2_splat(0.0); V], [f64x2_splat(0.0); V]);
        for h in 0..V {
            let xh: [v128; 5] = std::array::from_fn(|j| x[j][h]);
            (b1[h], b2[h], b3[h], i1[h], i2[h]) = nearest_pair_wasm::<5>(&xh, centers, d);
        }
        let mut f = Found { a: [0.0; LANES], b: [0.0; LANES], u: [0.0; LANES], l2: [0.0; LANES], l3: [0.0; LANES] };
        let (one, abs) = (f64x2_splat(1.0 + SLACK), f64x2_splat(SLACK_ABS));
        let put = |o: &mut [f64; LANES], h: usize, v: v128| {
            o[2 * h] = f64x2_extract_lane::<0>(v);
            o[2 * h + 1] = f64x2_extract_lane::<1>(v);
        };
        for h in 0..V {
            put(&mut f.a, h, i1[h]);
            put(&mut f.b, h, i2[h]);
            put(&mut f.u, h, f64x2_add(f64x2_mul(f64x2_sqrt(b1[h]), one), abs));
            put(&mut f.l2, h, f64x2_sqrt(b2[h]));
            put(&mut f.l3, h, f64x2_sqrt(b3[h]));
        }
        f
    }
}

/// The smaller of a and b (a when equal), for operands that are never NaN. `f64::min` is a
/// libm call in wasm (its NaN rules differ from `f64.min`'s); this is one select there and
/// one `minsd` natively.
#[inline(always)]
fn min2(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// Points per parallel task of the seeding's distance update.
const SEED_CHUNK: usize = 16384;
/// Points per partial sum of the seeding's D² weights (a multiple of 4, dividing SEED_CHUNK).
const SEED_BLOCK: usize = 1024;

/// Lowers each D² weight to the squared distance to the new centre `c` (element-wise minima:
/// exact, so the chunks may run in parallel) and returns the weights' sums per `SEED_BLOCK`
/// points, each with four partial sums by index mod 4 (a fixed order: the same bits on every
/// platform and thread count). Each distance sums the coordinates in order, as
/// [`nearest_three`] does; the rows are read in place (a transposed copy cost more in page
/// faults than it saved).
fn seed_update<const D: usize>(data: &[f64], d: usize, c: &[f64], d2: &mut [f64], isa: Isa) -> Vec<f64> {
    let parts = crate::par::map_mut(&mut d2.chunks_mut(SEED_CHUNK).collect::<Vec<_>>(), |ci, w| {
        let rows = &data[ci * SEED_CHUNK * d..(ci * SEED_CHUNK + w.len()) * d];
        match isa {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 | Isa::Avx512 => unsafe { seed_chunk_avx2::<D>(rows, d, c, w) },
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 if D == 4 || D == 5 => simd::seed_chunk_wasm::<D>(rows, c, w),
            _ => seed_chunk::<D>(rows, d, c, w),
        }
    });
    parts.concat()
}

/// [`seed_update`] on the weights `w` of the points `rows`.
#[inline(always)]
fn seed_chunk<const D: usize>(rows: &[f64], d: usize, c: &[f64], w: &mut [f64]) -> Vec<f64> {
    let d = if D == 0 { d } else { D };
    for (wi, x) in w.iter_mut().zip(rows.chunks_exact(d)) {
        *wi = min2(*wi, sqdist_n::<D>(x, c));
    }
    w.chunks(SEED_BLOCK).map(block_sum).collect::<Vec<f64>>()
}

/// [`seed_chunk`] for AVX2, four points at a time with the minimum taken by `vminpd` and
/// stored whole: compiled from the plain loop, the conditional `*wi = min2(*wi, s)` became a
/// masked store (`vmaskmovpd`, microcoded on AMD) that took over 40 % of the seeding. The same
/// arithmetic and sum order (the distance from 0.0 + e₀², as [`sqdist_n`]), and minpd(s, w)
/// is min2(w, s) exactly (s when s < w, else w).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn seed_chunk_avx2<const D: usize>(rows: &[f64], d: usize, c: &[f64], w: &mut [f64]) -> Vec<f64> {
    use std::arch::x86_64::*;
    if D == 0 {
        return seed_chunk::<D>(rows, d, c, w);
    }
    assert!(d == D && c.len() == D && rows.len() == w.len() * D);
    let quads = w.len() / 4;
    let cv: [__m256d; D] = std::array::from_fn(|j| _mm256_set1_pd(c[j]));
    let (r, wp) = (rows.as_ptr(), w.as_mut_ptr());
    for q in 0..quads {
        let p = r.add(4 * q * D);
        let mut s = _mm256_setzero_pd();
        for j in 0..D {
            let x = _mm256_set_pd(*p.add(3 * D + j), *p.add(2 * D + j), *p.add(D + j), *p.add(j));
            let e = _mm256_sub_pd(x, cv[j]);
            s = if j == 0 { _mm256_mul_pd(e, e) } else { _mm256_add_pd(s, _mm256_mul_pd(e, e)) };
        }
        let at = wp.add(4 * q);
        _mm256_storeu_pd(at, _mm256_min_pd(s, _mm256_loadu_pd(at)));
    }
    for i in 4 * quads..w.len() {
        w[i] = min2(w[i], sqdist_n::<D>(&rows[i * D..(i + 1) * D], c));
    }
    w.chunks(SEED_BLOCK).map(block_sum).collect::<Vec<f64>>()
}

/// The sum of a block of weights: four partial sums by index mod 4, then the tail.
#[inline(always)]
fn block_sum(w: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let quads = w.chunks_exact(4);
    let tail: f64 = quads.remainder().iter().sum();
    for q in quads {
        for l in 0..4 {
            acc[l] += q[l];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail
}

/// k-means++ seeding: first centre uniform, then each with probability ∝ D². The pick walks
/// the block sums to the block where the running total reaches the target, then that block's
/// weights one by one ([`walk`]).
///
/// Split over two workers (`split`, see [`kmeans_split`]), each side keeps the weights of its
/// rows `own` only (a multiple of the block size from the start, so the blocks are the
/// one-worker blocks): the sides swap their block sums, and the side that holds the target's
/// block walks it and tells the other the pick (if the walk runs off its rows, the next side
/// goes on from there). Every centre is the one-worker centre.
fn seed_pp<const D: usize>(
    data: &[f64],
    d: usize,
    k: usize,
    rng: &mut MatlabRng,
    isa: Isa,
    own: std::ops::Range<usize>,
    mut split: Option<(&mut Split, usize)>,
) -> Result<Vec<f64>, String> {
    let n = data.len() / d;
    let (lo, hi) = (own.start, own.end);
    let mut centers = Vec::with_capacity(k * d);
    let first = rng.index(n);
    centers.extend_from_slice(&data[first * d..(first + 1) * d]);
    let mut d2 = crate::memory::try_filled(n, f64::INFINITY, "the k-means++ seeding")?;
    let mut mine = seed_update::<D>(&data[lo * d..hi * d], d, &centers[..d], &mut d2[lo..hi], isa);
    for _ in 1..k {
        // Every block's sum, in block order.
        let sums = match split.as_mut() {
            None => std::mem::take(&mut mine),
            Some((s, at)) => {
                let theirs = s.partner.swap(&mine)?;
                let want = if s.side == 0 { (n - *at).div_ceil(SEED_BLOCK) } else { *at / SEED_BLOCK };
                if theirs.len() != want || theirs.iter().any(|v| !v.is_finite()) {
                    return Err(format!("k-means split: the other side sent {} block sums, not {want}", theirs.len()));
                }
                if s.side == 0 {
                    [std::mem::take(&mut mine), theirs].concat()
                } else {
                    [theirs, std::mem::take(&mut mine)].concat()
                }
            }
        };
        let total: f64 = sums.iter().sum();
        let pick = if total > 0.0 {
            let target = rng.rand() * total;
            let mut acc = 0.0;
            let mut b = 0;
            while b + 1 < sums.len() && acc + sums[b] < target {
                acc += sums[b];
                b += 1;
            }
            let start = b * SEED_BLOCK;
            match split.as_mut() {
                None => walk(&d2, start..n, acc, target).unwrap_or(n - 1),
                Some((s, at)) => pick_split(&d2, (lo, hi), *at, n, start, acc, target, s)?,
            }
        } else {
            rng.index(n) // all points coincide with a centre already
        };
        let c = data[pick * d..(pick + 1) * d].to_vec();
        centers.extend_from_slice(&c);
        // The weights serve the next pick only: none after the last centre.
        if centers.len() < k * d {
            mine = seed_update::<D>(&data[lo * d..hi * d], d, &c, &mut d2[lo..hi], isa);
        }
    }
    let _ = D;
    Ok(centers)
}

/// The first index i in `rows` at which the running total `acc` + D²[rows.start..=i] reaches
/// `target` on a positive weight; Err(the running total at the end) if there is none.
fn walk(d2: &[f64], rows: std::ops::Range<usize>, mut acc: f64, target: f64) -> Result<usize, f64> {
    for (i, &w) in d2[rows.clone()].iter().enumerate() {
        acc += w;
        if acc >= target && w > 0.0 {
            return Ok(rows.start + i);
        }
    }
    Err(acc)
}

/// [`seed_pp`]'s pick from row `start` on when the weights are split at row `at` (side 0 holds
/// rows 0..at, side 1 at..n; this side `lo..hi`): the side holding `start` walks, and both get
/// its answer; if side 0's walk runs off its rows, side 1 goes on from `at`.
#[allow(clippy::too_many_arguments)]
fn pick_split(d2: &[f64], (lo, hi): (usize, usize), at: usize, n: usize, start: usize, acc: f64, target: f64, s: &mut Split) -> Result<usize, String> {
    let mut exchange = |mine: [f64; 2], owner: usize| -> Result<[f64; 2], String> {
        let theirs = s.partner.swap(&mine)?;
        let &[a, b] = &theirs[..] else {
            return Err(format!("k-means split: the other side sent {} values for a k-means++ pick, not 2", theirs.len()));
        };
        let said = if s.side == owner { mine } else { [a, b] };
        // Found: an index on the owner's rows; not found: a finite running total.
        let (rows_lo, rows_hi) = if owner == 0 { (0, at) } else { (at, n) };
        let ok = (said[0] == 1.0 && said[1] >= rows_lo as f64 && said[1] < rows_hi as f64 && said[1].fract() == 0.0) || (said[0] == 0.0 && said[1].is_finite());
        if !ok {
            return Err("k-means split: the other side named an impossible k-means++ pick".into());
        }
        Ok(said)
    };
    let answer = |r: Result<usize, f64>| match r {
        Ok(i) => [1.0, i as f64],
        Err(acc) => [0.0, acc],
    };
    let owner = usize::from(start >= at);
    let mine = if s.side == owner { answer(walk(d2, start..hi, acc, target)) } else { [-1.0, 0.0] };
    let said = exchange(mine, owner)?;
    if said[0] == 1.0 {
        return Ok(said[1] as usize);
    }
    if owner == 1 {
        return Ok(n - 1); // the walk ran off the last row, as one worker's does
    }
    // Side 0's walk ran off its rows: side 1 goes on from `at` with side 0's running total.
    let mine = if s.side == 1 { answer(walk(d2, lo..hi, said[1], target).or(Ok::<usize, f64>(n - 1))) } else { [-1.0, 0.0] };
    Ok(exchange(mine, 1)?[1] as usize)
}

/// How often the packed wasm search left the nearest centre in doubt (tests only).
#[cfg(all(test, any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))))]
pub(crate) static PACKED_TIES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

const UNASSIGNED: u32 = u32::MAX;

/// Points per chunk. Cluster sums are kept per chunk (updated incrementally when a point
/// changes cluster, in index order) and combined in chunk order, so the result does not depend
/// on the number of threads or on which points the bounds let the iteration skip.
const CHUNK: usize = 2048;

/// One chunk of points: the cluster sums of its points and, per point (structure of arrays),
/// its centre a, the centre b that was second nearest at its last search, and the two clock
/// readings at which its bounds may stop proving the assignment (see [`kmeans`]).
#[derive(Clone)]
struct Chunk {
    sums: Vec<f64>,
    counts: Vec<usize>,
    assign: Vec<u32>,
    second: Vec<u32>,
    /// a·16 + b (each mod 16), kept with `assign` and `second`: for k ≤ 16 the wasm scans
    /// read one byte a point and a [`PairDrifts`] entry instead of two indices and two drifts.
    pair: Vec<u8>,
    /// Due when D_a + D_b reaches it (a against b).
    due_ab: Vec<f64>,
    /// Due when D_a + D_max reaches it (a against every other centre).
    due_rest: Vec<f64>,
    /// Lower bound on the third-nearest distance plus D_max at the time it was set (read by the
    /// scalar recheck only: the batched searches of d = 4, 5 do not keep it).
    l3_ref: Vec<f64>,
    /// The points whose wake time is within the current horizon: when 2·D_max may first reach
    /// the point's expiry (a coarse bound: any expiry clock advances by at most 2·(largest
    /// drift) per iteration). The wake times are computed at each rebuild and not kept.
    cand: Vec<u32>,
    /// Scratch: the points due this iteration, and the moves (index, from, to).
    due: Vec<u32>,
    /// Scratch: the points that need the exact search this pass, in index order.
    pending: Vec<u32>,
    moves: Vec<(u32, u32, u32)>,
}

impl Chunk {
    #[cfg(test)]
    fn new(len: usize, k: usize, d: usize) -> Chunk {
        Self::try_new(len, k, d).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A chunk of `len` points with every list at its largest size already (so that the memory
    /// is claimed, and checked, once: [`bytes`]); an error where it is not there.
    fn try_new(len: usize, k: usize, d: usize) -> Result<Chunk, String> {
        use crate::memory::{try_filled, try_vec};
        let what = "the k-means";
        Ok(Chunk {
            sums: try_filled(k * d, 0.0, what)?,
            counts: try_filled(k, 0, what)?,
            assign: try_filled(len, UNASSIGNED, what)?,
            second: try_filled(len, 0, what)?,
            pair: try_filled(len, 0, what)?,
            due_ab: try_filled(len, 0.0, what)?,
            due_rest: try_filled(len, 0.0, what)?,
            l3_ref: try_filled(len, 0.0, what)?,
            cand: try_vec(len, what)?,
            due: try_vec(len, what)?,
            pending: try_vec(len, what)?,
            moves: try_vec(len, what)?,
        })
    }

    fn add(&mut self, c: usize, x: &[f64], sign: f64) {
        self.add_n::<0>(c, x, sign);
    }

    /// [`add`](Self::add) with the dimension fixed at compile time (D > 0; 0: x's length), for
    /// the moves of every pass.
    #[inline(always)]
    fn add_n<const D: usize>(&mut self, c: usize, x: &[f64], sign: f64) {
        let d = if D == 0 { x.len() } else { D };
        let (s, x) = (&mut self.sums[c * d..(c + 1) * d], &x[..d]);
        for j in 0..d {
            s[j] += sign * x[j];
        }
        if sign > 0.0 {
            self.counts[c] += 1;
        } else {
            self.counts[c] -= 1;
        }
    }
}

/// Candidates above which a chunk's list becomes every point: the dense due scan reads the
/// arrays in order (no indirection), which costs less than skipping a quarter of them. The
/// points added are provably not due, so the due points are the same.
const DENSE_FRACTION: f64 = 0.75;

/// Replaces a chunk's candidate list by 0, 1, …, len − 1 when it holds most points.
fn densify(ch: &mut Chunk) {
    let len = ch.assign.len();
    if ch.cand.len() < len && ch.cand.len() as f64 > DENSE_FRACTION * len as f64 {
        ch.cand.clear();
        ch.cand.extend(0..len as u32);
    }
}

/// The low bits the packed searches give a centre's index in each distance, for k centres.
#[inline(always)]
fn index_bits(k: usize) -> u32 {
    (usize::BITS - k.saturating_sub(1).leading_zeros()).max(1)
}

/// The byte of [`Chunk::pair`] for centre a and second centre b.
#[inline(always)]
fn pack_pair(a: u32, b: u32) -> u8 {
    (((a & 15) << 4) | (b & 15)) as u8
}

/// Per pass, for k ≤ 16: entry a·16 + b holds [D_a + D_b, D_a + D_max], the two sums a due
/// test compares with a point's two thresholds, added as the scans add them (the same bits).
/// One table for all chunks; entries of centres ≥ k are never read.
struct PairDrifts([[f64; 2]; 256]);

impl PairDrifts {
    fn new(drift: &[f64], drift_max: f64) -> Option<Box<PairDrifts>> {
        (drift.len() <= 16).then(|| {
            let mut t = Box::new(PairDrifts([[0.0; 2]; 256]));
            for (a, &da) in drift.iter().enumerate() {
                for (b, &db) in drift.iter().enumerate() {
                    t.0[(a << 4) | b] = [da + db, da + drift_max];
                }
            }
            t
        })
    }
}

/// What every chunk reads during one assignment pass.
struct Pass<'a> {
    data: &'a [f64],
    d: usize,
    centers: &'a [f64],
    /// D_c: cumulative drift of centre c.
    drift: &'a [f64],
    /// D_max: cumulative largest drift of any centre.
    drift_max: f64,
    /// The drift sums by centre pair (k ≤ 16), for the wasm scans.
    pairs: Option<&'a PairDrifts>,
    /// Every point gets the exact search (first pass, after a re-seed, naive assignment).
    full: bool,
    /// Some(h): rebuild the candidate lists with the points whose `wake` is at most h.
    rebuild: Option<f64>,
    /// Exact searches `LANES` points at a time (the bounds path); the naive path keeps the
    /// scalar search, so the equivalence tests compare the two.
    batch: bool,
    /// Which build of the pass runs (see [`Isa`]).
    isa: Isa,
    /// The centres in f32 for the coarse search (wasm simd128 and AVX2, d = 4, 5).
    coarse: Option<&'a coarse::Coarse>,
}

/// Candidates below which a pass runs on one thread.
const LIGHT_PASS: usize = 12_000;

/// Absolute slack of the coarse wake times (the clocks' rounding is ~1e-13 at most).
const WAKE_SLACK: f64 = 1e-9;

/// The candidate horizon, in multiples of the last iteration's advance of 2·D_max.
const HORIZON: f64 = 8.0;

/// Relative and absolute slack so that rounding in the bounds never skips a point whose
/// nearest centre is in doubt; such points get the exact search of the naive path.
const SLACK: f64 = 1e-9;
const SLACK_ABS: f64 = 1e-12;

impl Pass<'_> {
    #[inline(always)]
    fn point(&self, i: usize) -> &[f64] {
        &self.data[i * self.d..(i + 1) * self.d]
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn schedule(&self, ch: &mut Chunk, j: usize, a: usize, b: usize, u: f64, l2: f64, l3: f64) {
        ch.due_ab[j] = (self.drift[a] + self.drift[b]) + (l2 - u);
        ch.due_rest[j] = (self.drift[a] + self.drift_max) + (l3 - u);
    }

    /// Exact search for point j of a chunk starting at `base`: fresh bounds; records a move.
    #[inline(always)]
    fn search<const D: usize>(&self, base: usize, j: usize, ch: &mut Chunk) {
        let (a, b, b1, b2, b3) = nearest_three::<D>(self.point(base + j), self.centers, self.d);
        self.settle(j, a, b, upper(b1), b2.sqrt(), b3.sqrt(), ch);
    }

    /// The exact searches of the points in `ch.pending`, `LANES` at a time (a short last group
    /// repeats its last point); bookkeeping in index order, as [`search`](Self::search).
    #[inline(always)]
    fn search_pending<const D: usize>(&self, base: usize, ch: &mut Chunk) {
        #[cfg(target_arch = "x86_64")]
        if D == 4 || D == 5 {
            match self.isa {
                // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
                Isa::Avx512 => return unsafe { simd::search_avx512::<D>(self, base, ch) },
                Isa::Avx2 => {
                    return match self.coarse {
                        Some(co) => unsafe { coarse::search_avx2::<D>(self, co, base, ch) },
                        None => unsafe { simd::search_avx2::<D>(self, base, ch) },
                    };
                }
                _ => {}
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if (D == 4 || D == 5) && self.isa == Isa::Simd128 {
            if let Some(co) = self.coarse {
                return coarse::search_wasm::<D>(self, co, base, ch);
            }
            return simd::search_wasm::<D>(self, base, ch);
        }
        if let (Some(co), true) = (self.coarse, D == 4 || D == 5) {
            return coarse::search_scalar::<D>(self, co, base, ch);
        }
        let pending = std::mem::take(&mut ch.pending);
        let d = self.d;
        for group in pending.chunks(LANES) {
            let mut xs = [[0.0f64; LANES]; 5];
            for l in 0..LANES {
                let x = self.point(base + group[l.min(group.len() - 1)] as usize);
                for j in 0..d.min(5) {
                    xs[j][l] = x[j];
                }
            }
            let f = nearest_three_x::<D>(&xs, self.centers, d, self.isa != Isa::Portable);
            for (l, &j) in group.iter().enumerate() {
                self.settle(j as usize, f.a[l] as usize, f.b[l] as usize, f.u[l], f.l2[l], f.l3[l], ch);
            }
        }
        ch.pending = pending;
        ch.pending.clear();
    }

    /// Fresh bounds for point j from its nearest centre a (inflated distance u), the second
    /// nearest b (distance l2) and the third-nearest distance l3; records a move.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn settle(&self, j: usize, a: usize, b: usize, u: f64, l2: f64, l3: f64, ch: &mut Chunk) {
        self.schedule(ch, j, a, b, u, l2, l3);
        ch.second[j] = b as u32;
        ch.pair[j] = pack_pair(a as u32, b as u32);
        ch.l3_ref[j] = l3 + self.drift_max;
        let old = ch.assign[j];
        if old != a as u32 {
            ch.moves.push((j as u32, old, a as u32));
            ch.assign[j] = a as u32;
        }
    }

    /// Fresh coarse wake times from the exact expiry slack of every point of the chunk, and the
    /// candidate list: the points that wake at or before the horizon h, in index order. In the
    /// same pass the due points into `ch.due[..n]` (what [`collect_due`](Self::collect_due)
    /// gives on the new list: every due point wakes before the clock, hence before h); returns
    /// n. One pass over the chunk instead of two.
    #[inline(always)]
    fn rebuild_candidates(&self, ch: &mut Chunk, h: f64) -> usize {
        let len = ch.assign.len();
        ch.cand.resize(len, 0);
        ch.due.resize(len, 0);
        let done = |ch: &mut Chunk, (n, nd): (usize, usize)| {
            ch.cand.truncate(n);
            densify(ch);
            nd
        };
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx512 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` only where the CPU has it.
            let counts = unsafe { simd::rebuild_avx512(self, ch, h) };
            return done(ch, counts);
        }
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx2` only where the CPU has it.
            let counts = unsafe { simd::rebuild_avx2(self, ch, h) };
            return done(ch, counts);
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 && len > 0 {
            if let Some(counts) = simd::rebuild_wasm(self, ch, h) {
                return done(ch, counts);
            }
        }
        let (drift, drift_max, g) = (self.drift, self.drift_max, 2.0 * self.drift_max);
        let (mut n, mut nd) = (0, 0);
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let (cand, due) = (&mut ch.cand[..len], &mut ch.due[..len]);
        if let Some(t) = self.pairs {
            // The same sums from the pair table: one byte a point instead of two indices.
            for (j, ((&p, &dab), &drs)) in ch.pair[..len].iter().zip(due_ab).zip(due_rest).enumerate() {
                let [sab, srs] = t.0[p as usize];
                let w = g + min2(dab - sab, drs - srs) - WAKE_SLACK;
                cand[n.min(len - 1)] = j as u32;
                n += usize::from(w <= h);
                due[nd.min(len - 1)] = j as u32;
                nd += usize::from((sab >= dab) | (srs >= drs));
            }
            return done(ch, (n, nd));
        }
        for j in 0..len {
            let (da, db) = (drift[assign[j] as usize], drift[second[j] as usize]);
            let slack = min2(due_ab[j] - (da + db), due_rest[j] - (da + drift_max));
            let w = g + slack - WAKE_SLACK;
            cand[n.min(len - 1)] = j as u32;
            n += usize::from(w <= h);
            due[nd.min(len - 1)] = j as u32;
            nd += usize::from((da + db >= due_ab[j]) | (da + drift_max >= due_rest[j]));
        }
        done(ch, (n, nd))
    }

    /// The candidates whose bounds may have expired, in index order, into `ch.due[..n]`;
    /// returns n. Collected without branches.
    #[inline(always)]
    fn collect_due(&self, ch: &mut Chunk) -> usize {
        let len = ch.assign.len();
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx512 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` only where the CPU has it.
            return unsafe { simd::collect_due_avx512(self, ch) };
        }
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx2` only where the CPU has it.
            return unsafe { simd::collect_due_avx2(self, ch) };
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 && ch.cand.len() == len && len > 0 {
            if let Some(n) = simd::collect_dense_wasm(self, ch) {
                return n;
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 {
            if let Some(t) = self.pairs {
                return simd::collect_sparse_pairs_wasm(t, ch);
            }
        }
        let mut n_due = 0;
        let (drift, drift_max) = (self.drift, self.drift_max);
        let due = &mut ch.due[..len];
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        if ch.cand.len() == len && len > 0 {
            // Every point a candidate (the candidates are 0, 1, …, len − 1): one sequential pass,
            // and for k ≤ 64 the drifts from a 64-entry table (a masked index needs no bounds
            // check; the mask changes nothing since every centre index is below k).
            let mut table = [0.0f64; 64];
            let small = drift.len() <= 64;
            if small {
                table[..drift.len()].copy_from_slice(drift);
            }
            for (j, (((&a, &b), &dab), &drs)) in assign.iter().zip(second).zip(due_ab).zip(due_rest).enumerate() {
                let (da, db) = if small { (table[(a & 63) as usize], table[(b & 63) as usize]) } else { (drift[a as usize], drift[b as usize]) };
                due[n_due.min(len - 1)] = j as u32;
                n_due += usize::from((da + db >= dab) | (da + drift_max >= drs));
            }
            return n_due;
        }
        if let Some(t) = self.pairs {
            let pair = &ch.pair[..len];
            for &j in &ch.cand {
                let j = j as usize;
                let [sab, srs] = t.0[pair[j] as usize];
                due[n_due.min(len - 1)] = j as u32;
                n_due += usize::from((sab >= due_ab[j]) | (srs >= due_rest[j]));
            }
            return n_due;
        }
        for &j in &ch.cand {
            let j = j as usize;
            let (da, db) = (drift[assign[j] as usize], drift[second[j] as usize]);
            due[n_due.min(len - 1)] = j as u32;
            n_due += usize::from((da + db >= due_ab[j]) | (da + drift_max >= due_rest[j]));
        }
        n_due
    }

    /// One assignment pass over a chunk; returns how many of its points changed cluster. Uses
    /// the build `isa` names; all builds give the same bits (nothing is
    /// fused or reassociated; tested).
    fn run<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        match self.isa {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.run_avx512::<D>(ci, ch) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.run_avx2::<D>(ci, ch) },
            _ => self.run_body::<D>(ci, ch),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn run_avx2<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        self.run_body::<D>(ci, ch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    unsafe fn run_avx512<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        self.run_body::<D>(ci, ch)
    }

    #[inline(always)]
    fn run_body<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        let base = ci * CHUNK;
        let len = ch.assign.len();
        let d = self.d;
        ch.moves.clear();
        ch.pending.clear();
        // The batched search needs the coordinates in 5 lanes' arrays: only for d ≤ 5 (the RBF
        // inputs); other dimensions take the scalar search.
        let batch = self.batch && d <= 5;
        if self.full && batch {
            ch.pending.extend(0..len as u32);
            self.search_pending::<D>(base, ch);
        } else if self.full {
            for j in 0..len {
                self.search::<D>(base, j, ch);
            }
        } else {
            // Candidates: the points that may be due before the horizon (all others provably
            // are not); then, among them, the points whose bounds may have expired. Both
            // collected without branches.
            ch.due.resize(len, 0);
            let n_due = match self.rebuild {
                Some(h) => self.rebuild_candidates(ch, h),
                None => self.collect_due(ch),
            };
            if batch {
                ch.pending.extend_from_slice(&ch.due[..n_due]);
            } else {
            for t in 0..n_due {
                let j = ch.due[t] as usize;
                let (a, b) = (ch.assign[j] as usize, ch.second[j] as usize);
                let x = self.point(base + j);
                let u = upper(sqdist_n::<D>(x, &self.centers[a * d..(a + 1) * d]));
                let l2 = sqdist_n::<D>(x, &self.centers[b * d..(b + 1) * d]).sqrt();
                let l3 = ch.l3_ref[j] - self.drift_max;
                if u < l2 && (l3 - u) > 0.5 * (l2 - u) {
                    self.schedule(ch, j, a, b, u, l2, l3);
                } else {
                    self.search::<D>(base, j, ch);
                }
            }
            }
            if batch {
                self.search_pending::<D>(base, ch);
            }
        }
        // Moves are in index order: the sums' rounding does not depend on what was skipped.
        let moves = std::mem::take(&mut ch.moves);
        for &(j, from, to) in &moves {
            let x = self.point(base + j as usize);
            if from != UNASSIGNED {
                ch.add_n::<D>(from as usize, x, -1.0);
            }
            ch.add_n::<D>(to as usize, x, 1.0);
        }
        ch.moves = moves;
        ch.moves.len()
    }
}

/// Clusters `data` (row-major, n × d) into `cfg.k` centres.
///
/// Bounds in the spirit of Hamerly and Elkan, kept lazily. At its last exact search a point
/// had distance u to its centre a, l₂ to the second-nearest centre b and l₃ to the third.
/// Since then each centre c has drifted by at most ΔD_c (D_c: the centre's cumulative drift)
/// and every centre by at most ΔD_max. So its distance to a is at most u + ΔD_a, to b at
/// least l₂ − ΔD_b, to any other centre at least l₃ − ΔD_max: a is still the nearest while
/// ΔD_a + ΔD_b < l₂ − u and ΔD_a + ΔD_max < l₃ − u. Each point stores the two clock readings
/// at which that may stop; a pass compares them (no arithmetic per skipped point). A due point
/// gets its distances to a and b recomputed exactly; only if that does not settle it are all
/// centres searched. A pass need not even look at most points: any clock advances by at most
/// 2·ΔD_max, so a point whose slack was s when 2·D_max read G cannot be due before 2·D_max
/// reaches G + s (its `wake`). Each chunk keeps the list of points that wake before a horizon
/// a few iterations ahead (rebuilt, with fresh wake times, when 2·D_max passes it) and checks
/// only those. The naive path searches every point every iteration; both give the same
/// assignments, hence the same centres bit for bit (`tests/kmeans_equivalence.rs`).
pub fn kmeans(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
    kmeans_with(data, d, cfg, rng, true)
}

/// As [`kmeans`]; `wide` allows the vector builds of the assignment pass where the CPU has
/// them ([`Isa::best`]), otherwise the portable one. All builds give the same bits (tested).
pub fn kmeans_with(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, wide: bool) -> Result<KMeansResult, String> {
    kmeans_isa(data, d, cfg, rng, if wide { Isa::best() } else { Isa::Portable })
}

/// As [`kmeans`] with a chosen build of the assignment pass; an error if this CPU lacks it.
pub fn kmeans_isa(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, isa: Isa) -> Result<KMeansResult, String> {
    if !Isa::available().contains(&isa) {
        return Err(format!("k-means: this CPU cannot run the {isa:?} build"));
    }
    // The RBF inputs are 4- or 5-dimensional: fix those at compile time.
    match d {
        4 => kmeans_n::<4>(data, d, cfg, rng, isa, None),
        5 => kmeans_n::<5>(data, d, cfg, rng, isa, None),
        _ => kmeans_n::<0>(data, d, cfg, rng, isa, None),
    }
}

fn kmeans_n<const D: usize>(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, isa: Isa, mut split: Option<&mut Split>) -> Result<KMeansResult, String> {
    if d == 0 || !data.len().is_multiple_of(d) {
        return Err("k-means: data must have a positive number of columns".into());
    }
    let n = data.len() / d;
    let k = cfg.k;
    if k == 0 {
        return Err("the number of observables M must be at least 1".into());
    }
    if k > n {
        return Err(format!("M = {k} observables need at least {k} samples to cluster; there are {n}"));
    }
    if data.iter().any(|v| !v.is_finite()) {
        return Err("k-means: the data contain NaN or infinite values".into());
    }
    let hamerly = cfg.assignment == Assignment::Hamerly;
    // The chunks this side passes over: all of them, or its half of a split.
    let n_chunks = n.div_ceil(CHUNK);
    if n_chunks < 2 {
        split = None; // both sides cluster everything, identically
    }
    // Side 0 takes the chunks that hold about half of the points (the last chunk is short).
    let half = ((n as f64 / CHUNK as f64 / 2.0).round() as usize).clamp(1, n_chunks.max(2) - 1);
    let own = match &split {
        None => 0..n_chunks,
        Some(s) if s.side == 0 => 0..half,
        Some(_) => half..n_chunks,
    };
    let own_rows = own.start * CHUNK..(own.end * CHUNK).min(n);
    let mut centers = seed_pp::<D>(data, d, k, rng, isa, own_rows.clone(), split.as_mut().map(|s| (&mut **s, half * CHUNK)))?;
    // After the seeding, whose weights are gone by then: the two never take memory together.
    let mut chunks = crate::memory::try_vec(n_chunks, "the k-means")?;
    for c in 0..n_chunks {
        chunks.push(Chunk::try_new(CHUNK.min(n - c * CHUNK), k, d)?);
    }
    // The coarse search: wasm simd128 and AVX2 (the AVX-512 build keeps the f64 search), for
    // the batched search of d = 4, 5 and data within its range.
    let coarse_search = hamerly && matches!(isa, Isa::Simd128 | Isa::Avx2) && (D == 4 || D == 5) && d == D && coarse::in_range(data);
    let (mut drift, mut drift_max) = (vec![0.0f64; k], 0.0f64);
    let (mut horizon, mut g_last) = (f64::NEG_INFINITY, 0.0f64);
    let mut full_search = true;
    let (mut iterations, mut reseeds, mut converged) = (0, 0, false);
    while iterations < cfg.max_iter {
        // A stale retrain stops between passes (the page moved on; `crate::cancel`). A split's
        // other side then finds this one gone at its next swap.
        crate::cancel::check().map_err(|c| c.to_string())?;
        iterations += 1;
        let full = !hamerly || full_search;
        let g = 2.0 * drift_max;
        // A new horizon when the clock passed it, or when the drift has slowed down so much
        // that the old one holds far more candidates than needed.
        let width = HORIZON * (g - g_last);
        let rebuild = if !full && (g > horizon || horizon - g > 2.0 * width) {
            horizon = g + width;
            Some(horizon)
        } else {
            None
        };
        if full {
            horizon = f64::NEG_INFINITY; // rebuild the candidates at the next lazy pass
        }
        g_last = g;
        // The pair sums where the scans read them: wasm, AVX2 and the portable build (which
        // the equivalence tests run natively).
        let pairs = if matches!(isa, Isa::Simd128 | Isa::Avx2 | Isa::Portable) && !full { PairDrifts::new(&drift, drift_max) } else { None };
        let co = if coarse_search { coarse::Coarse::new(&centers, d) } else { None };
        let pass = Pass { data, d, centers: &centers, drift: &drift, drift_max, pairs: pairs.as_deref(), full, rebuild, batch: hamerly, isa, coarse: co.as_ref() };
        // A light pass (few candidates left) runs on this thread: waking the pool costs more
        // than the pass. The chunks and their merge are the same either way.
        let mine = &mut chunks[own.clone()];
        let light = !full && rebuild.is_none() && mine.iter().map(|c| c.cand.len()).sum::<usize>() < LIGHT_PASS;
        let mut changed: usize = if light {
            mine.iter_mut().enumerate().map(|(ci, ch)| pass.run::<D>(own.start + ci, ch)).sum()
        } else {
            crate::par::map_mut(mine, |ci, ch| pass.run::<D>(own.start + ci, ch)).into_iter().sum()
        };
        // A split: this side's move count and its chunks' counts and sums for the other's.
        let theirs = match split.as_mut() {
            None => Vec::new(),
            Some(s) => {
                let mut msg = Vec::with_capacity(1 + own.len() * k * (d + 1));
                msg.push(changed as f64);
                for ch in &chunks[own.clone()] {
                    msg.extend(ch.counts.iter().map(|&c| c as f64));
                    msg.extend_from_slice(&ch.sums);
                }
                let theirs = s.partner.swap(&msg)?;
                let their_chunks = n_chunks - own.len();
                if theirs.len() != 1 + their_chunks * k * (d + 1) || theirs.iter().any(|v| !v.is_finite()) {
                    return Err(format!("k-means split: the other side sent {} values, not {}", theirs.len(), 1 + their_chunks * k * (d + 1)));
                }
                changed += theirs[0] as usize;
                theirs
            }
        };
        if changed == 0 {
            converged = true;
            break;
        }
        let old = centers.clone();
        let mut counts = vec![0usize; k];
        let mut sums = vec![0.0; k * d];
        // All chunks in chunk order, this side's from `chunks` and the other's from `theirs`.
        let mut rest = theirs.get(1..).unwrap_or(&[]).chunks_exact(k * (d + 1));
        for (ci, ch) in chunks.iter().enumerate() {
            let (ch_counts, ch_sums): (Vec<usize>, &[f64]) = if own.contains(&ci) {
                (ch.counts.clone(), &ch.sums)
            } else {
                let v = rest.next().expect("the length was checked");
                (v[..k].iter().map(|&c| c as usize).collect(), &v[k..])
            };
            for c in 0..k {
                counts[c] += ch_counts[c];
            }
            for (s, v) in sums.iter_mut().zip(ch_sums) {
                *s += v;
            }
        }
        for c in 0..k {
            if counts[c] > 0 {
                for j in 0..d {
                    centers[c * d + j] = sums[c * d + j] / counts[c] as f64;
                }
            }
        }
        full_search = false;
        for c in 0..k {
            if counts[c] == 0 {
                // MATLAB's 'singleton': the point farthest from its centroid starts the cluster.
                let mut far = None;
                let mut best = -1.0;
                let rows = own.start * CHUNK..(own.end * CHUNK).min(n);
                for (i, x) in data[rows.start * d..rows.end * d].chunks_exact(d).enumerate() {
                    let i = rows.start + i;
                    let a = chunks[i / CHUNK].assign[i % CHUNK] as usize;
                    if counts[a] < 2 {
                        continue;
                    }
                    let s = sqdist(x, &centers[a * d..(a + 1) * d]);
                    if s > best {
                        best = s;
                        far = Some(i);
                    }
                }
                // A split: the farthest point of either side, the earlier index on a tie (side
                // 0 holds the earlier points), with the centre it leaves.
                let mut from = far.map(|i| chunks[i / CHUNK].assign[i % CHUNK] as usize);
                if let Some(s) = split.as_mut() {
                    let mine = [far.map_or(-1.0, |i| i as f64), best, from.map_or(-1.0, |a| a as f64)];
                    let theirs = s.partner.swap(&mine)?;
                    let [ti, tbest, ta] = theirs[..] else {
                        return Err(format!("k-means split: the other side sent {} values for a re-seed, not 3", theirs.len()));
                    };
                    let valid = ti >= 0.0 && (ti as usize) < n && ta >= 0.0 && (ta as usize) < k && !own.contains(&(ti as usize / CHUNK));
                    if ti >= 0.0 && !valid {
                        return Err("k-means split: the other side named an impossible farthest point".into());
                    }
                    let theirs_wins = valid && (far.is_none() || if s.side == 0 { tbest > best } else { tbest >= best });
                    if theirs_wins {
                        (far, from) = (Some(ti as usize), Some(ta as usize));
                    }
                }
                let (Some(i), Some(a)) = (far, from) else { continue };
                let x = &data[i * d..(i + 1) * d];
                if own.contains(&(i / CHUNK)) {
                    let ch = &mut chunks[i / CHUNK];
                    ch.add(a, x, -1.0);
                    ch.add(c, x, 1.0);
                    ch.assign[i % CHUNK] = c as u32;
                }
                counts[a] -= 1;
                counts[c] = 1;
                centers[c * d..(c + 1) * d].copy_from_slice(x);
                reseeds += 1;
                full_search = true; // the bounds no longer hold
            }
        }
        let mut largest = 0.0f64;
        for (c, (o, nw)) in old.chunks_exact(d).zip(centers.chunks_exact(d)).enumerate() {
            let m = sqdist(o, nw).sqrt();
            drift[c] += m;
            largest = largest.max(m);
        }
        drift_max += largest;
    }
    Ok(KMeansResult { centers, d, iterations, converged, reseeds })
}

/// Bytes per clustered point that the k-means holds: per point its centre, second centre and
/// pair byte, its two thresholds and third-nearest bound, and room in the candidate, due,
/// pending and move lists ([`Chunk`]).
pub fn bytes_per_point() -> u64 {
    (2 * 4 + 1 + 3 * 8 + 3 * 4 + 12) as u64
}

/// The memory of [`kmeans`] on n points of d coordinates with k centres, at its peak: the
/// seeding's weights, or (after them) the chunks with their per-point state and cluster sums.
pub fn bytes(n: u64, k: u64, d: u64) -> u64 {
    let chunks = n.div_ceil(CHUNK as u64);
    let centres = 4 * k * d * 8 + 3 * k * 8;
    let blocks = n.div_ceil(SEED_BLOCK as u64) * 8 * 3 + n.div_ceil(SEED_CHUNK as u64) * 64;
    let seeding = n * 8 + blocks;
    let per_chunk = std::mem::size_of::<Chunk>() as u64 + k * d * 8 + k * 8;
    let lloyd = n.saturating_mul(bytes_per_point()) + chunks.saturating_mul(per_chunk) + std::mem::size_of::<PairDrifts>() as u64 + k * d * 4;
    seeding.max(lloyd).saturating_add(centres)
}

/// The other side of a k-means split over two workers ([`kmeans_split`]).
pub trait Partner {
    /// Hands this side's values for one step to the other side and returns the other side's
    /// values for the same step (waiting for them). An error (the other side is gone or too
    /// slow) ends the split clustering with that error.
    fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String>;
}

/// One side of a k-means split: `side` 0 runs the assignment pass on the first half of the
/// chunks, side 1 on the rest; `partner` connects it with the other side.
pub struct Split<'a> {
    pub side: usize,
    pub partner: &'a mut dyn Partner,
}

/// [`kmeans`] split over two workers that hold the same data and the same RNG state. Each
/// side keeps the k-means++ weights and runs the Lloyd passes for its half of the chunks. For
/// each k-means++ pick the sides swap their block sums, and the side holding the target walks
/// to the pick and tells the other ([`seed_pp`]): two swaps a centre. After every Lloyd pass
/// they swap their chunks' cluster counts and sums, and both merge all chunks in chunk order,
/// as [`kmeans`] does. So each side returns the one-worker result bit for bit
/// (`tests/kmeans_equivalence.rs`). An empty cluster's farthest point is found the same way
/// (each side scans its chunks; the earlier index wins a tie). In the page the swaps go
/// through a SharedArrayBuffer (web/js/worker.js). With fewer than two chunks (n ≤ 2048) both
/// sides cluster everything alone and never swap.
pub fn kmeans_split(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, split: &mut Split) -> Result<KMeansResult, String> {
    if split.side > 1 {
        return Err(format!("k-means split: side {} (allowed: 0, 1)", split.side));
    }
    if cfg.assignment != Assignment::Hamerly {
        return Err("k-means split: only the bounds-based assignment splits".into());
    }
    let isa = Isa::best();
    match d {
        4 => kmeans_n::<4>(data, d, cfg, rng, isa, Some(split)),
        5 => kmeans_n::<5>(data, d, cfg, rng, isa, Some(split)),
        _ => kmeans_n::<0>(data, d, cfg, rng, isa, Some(split)),
    }
}

/// The candidate rebuild and the due scan of build `isa` against their definitions, on chunks
/// of random bounds with k centres: dense (every point a candidate, as `densify` makes them)
/// and sparse candidate lists, chunk lengths that are not a multiple of the vector widths,
/// and ties with the thresholds (a bound exactly reached). Used natively and in wasm.
#[cfg(test)]
pub(crate) fn check_scans(isa: Isa) -> Result<(), String> {
    let mut rng = MatlabRng::new(11);
    for (k, len) in [(9, 2048), (9, 1001), (16, 777), (17, 640), (2, 3), (50, 1500), (64, 900), (65, 700)] {
        let drift: Vec<f64> = (0..k).map(|_| rng.uniform(0.0, 1.0)).collect();
        let drift_max = 0.7;
        let mut ch = Chunk::new(len, k, 4);
        for j in 0..len {
            let (a, b) = ((rng.rand() * k as f64) as usize % k, (rng.rand() * k as f64) as usize % k);
            ch.assign[j] = a as u32;
            ch.second[j] = b as u32;
            ch.pair[j] = pack_pair(a as u32, b as u32);
            ch.due_ab[j] = drift[a] + drift[b] + rng.uniform(-0.5, 0.5);
            ch.due_rest[j] = drift[a] + drift_max + rng.uniform(-0.5, 0.5);
            if j % 7 == 0 {
                ch.due_ab[j] = drift[a] + drift[b]; // reached exactly: due
            }
        }
        let pairs = PairDrifts::new(&drift, drift_max);
        let pass = Pass { data: &[], d: 4, centers: &[], drift: &drift, drift_max, pairs: pairs.as_deref(), full: false, rebuild: None, batch: true, isa, coarse: None };
        let g = 2.0 * drift_max;
        let wake: Vec<f64> = (0..len)
            .map(|j| {
                let da = drift[ch.assign[j] as usize];
                g + min2(ch.due_ab[j] - (da + drift[ch.second[j] as usize]), ch.due_rest[j] - (da + drift_max)) - WAKE_SLACK
            })
            .collect();
        // The horizon is one point's wake time, at or after the clock as in `kmeans`: a point
        // exactly at it is a candidate.
        let later: Vec<f64> = wake.iter().copied().filter(|&w| w >= g).collect();
        let h = if later.len() > 2 { later[later.len() / 3] } else { g + 0.1 };
        let is_due = |ch: &Chunk, j: usize| {
            let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
            da + db >= ch.due_ab[j] || da + drift_max >= ch.due_rest[j]
        };
        let n = pass.rebuild_candidates(&mut ch, h);
        let mut expect: Vec<u32> = (0..len as u32).filter(|&j| wake[j as usize] <= h).collect();
        if expect.len() as f64 > DENSE_FRACTION * len as f64 {
            expect = (0..len as u32).collect();
        }
        if ch.cand != expect {
            return Err(format!("{isa:?}, k = {k}, len = {len}: candidate rebuild differs"));
        }
        let expect_due: Vec<u32> = (0..len as u32).filter(|&j| is_due(&ch, j as usize)).collect();
        if ch.due[..n] != expect_due[..] {
            return Err(format!("{isa:?}, k = {k}, len = {len}: the rebuild's due points differ"));
        }
        if !expect_due.iter().all(|j| ch.cand.contains(j)) {
            return Err(format!("{isa:?}, k = {k}, len = {len}: a due point is not a candidate"));
        }
        for cand in [(0..len as u32).collect::<Vec<_>>(), (0..len as u32).filter(|j| j % 3 != 1).collect()] {
            ch.cand = cand;
            ch.due.resize(len, 0);
            let n = pass.collect_due(&mut ch);
            let expect: Vec<u32> = ch.cand.iter().copied().filter(|&j| is_due(&ch, j as usize)).collect();
            if ch.due[..n] != expect[..] {
                return Err(format!("{isa:?}, k = {k}, len = {len}, {} candidates: due scan differs", ch.cand.len()));
            }
        }
    }
    Ok(())
}

/// The exact search of build `isa` where two centres' squared distances differ by an ulp or
/// two (equal once the packed search drops its index bits) and the later centre is the
/// nearer: the naive rule's centre, and bounds that hold. Used natively and in wasm.
#[cfg(test)]
pub(crate) fn check_near_ties(isa: Isa) -> Result<(), String> {
    // 1.5² = 2.25 exactly; the next double above 1.5 squares to 2.25 plus an ulp or two.
    let above = f64::from_bits(1.5f64.to_bits() + 1);
    // Distances that overflow to inf beside a finite one (the nearest, centre 1), and every
    // distance inf (the naive search keeps centre 0).
    for (near, want) in [(1e200, 1u32), (-1e100, 0)] {
        let centers = [0.0, 0.0, 0.0, 0.0, near, 0.0, 0.0, 0.0, -1e200, 0.0, 0.0, 0.0];
        let data: Vec<f64> = (0..3).flat_map(|_| [1e200, 0.0, 0.0, 0.0]).collect();
        let drift = [0.0; 3];
        let pass = Pass { data: &data, d: 4, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, batch: true, isa, coarse: None };
        let mut ch = Chunk::new(3, 3, 4);
        ch.pending.extend([0u32, 1, 2]);
        pass.search_pending::<4>(0, &mut ch);
        if ch.assign != [want; 3] {
            return Err(format!("{isa:?}: overflowed distances gave centres {:?} (want {want})", ch.assign));
        }
    }
    if coarse::in_range(&[1e200, 0.0, 0.0, 0.0]) || coarse::Coarse::new(&[1e200, 0.0, 0.0, 0.0], 4).is_some() {
        return Err("the coarse search took a coordinate of 1e200".into());
    }
    // Exact and coarse (f32 values that cannot tell the two apart: the exact search decides).
    for (c0, c1, want, with_coarse) in [(above, 1.5, 1u32, false), (1.5, above, 0, false), (above, 1.5, 1, true), (1.5, above, 0, true)] {
        let centers = [c0, 0.0, 0.0, 0.0, c1, 0.0, 0.0, 0.0, 9.0, 9.0, 9.0, 9.0];
        let data = vec![0.0; 4 * 3];
        let drift = [0.0; 3];
        let co = coarse::Coarse::new(&centers, 4).expect("in range");
        let coarse = with_coarse.then_some(&co);
        let pass = Pass { data: &data, d: 4, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, batch: true, isa, coarse };
        let mut ch = Chunk::new(3, 3, 4);
        ch.pending.extend([0u32, 1, 2]);
        pass.search_pending::<4>(0, &mut ch);
        for j in 0..3 {
            let (a, b) = (ch.assign[j], ch.second[j]);
            let (da, db) = (sqdist(&data[..4], &centers[4 * a as usize..4 * a as usize + 4]), sqdist(&data[..4], &centers[4 * b as usize..4 * b as usize + 4]));
            // Bounds that hold: at clock 0 the slack of a against b is l2 − u ≤ d_b − d_a.
            if a != want || b != 1 - want || ch.due_ab[j] > db.sqrt() - da.sqrt() {
                return Err(format!("{isa:?}: nearest {a}, second {b}, a–b slack {} (want {want}, {}, at most {})", ch.due_ab[j], 1 - want, db.sqrt() - da.sqrt()));
            }
        }
    }
    Ok(())
}


/// The coarse search of build `isa` (portable, AVX2 or simd128) against the exact one, point by
/// point: the naive rule's nearest centre (ties included), bounds that hold on the f64
/// distances, and few points left to the exact search where the f32 values can tell. Data at
/// several scales and offsets, duplicate centres, points on and next to bisectors.
#[cfg(test)]
pub(crate) fn check_coarse(isa: Isa) -> Result<(), String> {
    let mut rng = MatlabRng::new(23);
    for (d, k, scale, offset, dup) in [(5, 9, 1.0, 0.0, false), (4, 9, 3.0, 0.5, false), (5, 1, 1.0, 0.0, false), (5, 2, 1.0, 0.0, false), (4, 3, 1.0, 0.0, true), (5, 17, 1e-3, 0.0, false), (5, 50, 10.0, 0.0, false), (4, 256, 1.0, 0.0, false), (5, 9, 1.0, 1e4, false), (5, 9, 1e-20, 0.0, false)] {
        let mut centers: Vec<f64> = (0..k * d).map(|_| offset + scale * rng.uniform(-1.0, 1.0)).collect();
        if dup {
            centers.copy_within(0..d, d); // centres 0 and 1 equal: every point of theirs a tie
        }
        let n = 3000;
        let mut data: Vec<f64> = (0..n * d).map(|_| offset + scale * rng.uniform(-1.0, 1.0)).collect();
        // Every tenth point on a bisector of two centres, every tenth plus one next to it.
        for i in (0..n).step_by(10).filter(|_| k >= 2) {
            let (p, q) = (i % k, (i / 10 + 1) % k);
            let (p, q) = if p == q { (p, (q + 1) % k) } else { (p, q) };
            for j in 0..d {
                let mid = 0.5 * (centers[p * d + j] + centers[q * d + j]);
                data[i * d + j] = mid;
                data[(i + 1) * d + j] = mid + scale * 1e-7 * rng.uniform(-1.0, 1.0);
            }
        }
        let drift = vec![0.0; k];
        if !coarse::in_range(&data) {
            return Err("the data are in range".into());
        }
        let co = coarse::Coarse::new(&centers, d).ok_or("the centres are in range")?;
        let pass = Pass { data: &data, d, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, batch: true, isa, coarse: Some(&co) };
        let mut ch = Chunk::new(n, k, d);
        ch.pending.extend(0..n as u32);
        let before = coarse::DOUBTS.with(|c| c.get());
        match d {
            4 => pass.search_pending::<4>(0, &mut ch),
            _ => pass.search_pending::<5>(0, &mut ch),
        }
        let doubts = coarse::DOUBTS.with(|c| c.get()) - before;
        let case = format!("{isa:?}, d = {d}, k = {k}, scale {scale:e}, offset {offset:e}");
        for j in 0..n {
            let x = &data[j * d..(j + 1) * d];
            let dist: Vec<f64> = centers.chunks_exact(d).map(|c| sqdist(x, c)).collect();
            let (want, ..) = nearest_three::<0>(x, &centers, d);
            let (a, b) = (ch.assign[j] as usize, ch.second[j] as usize);
            let rest = |skip: &[usize]| (0..k).filter(|c| !skip.contains(c)).map(|c| dist[c].sqrt()).fold(f64::INFINITY, f64::min);
            // Drifts are zero: the thresholds are the bounds' slacks l2 − u and l3 − u.
            let (ab, other) = (rest(&[a]) - dist[a].sqrt(), rest(&[a, b]) - dist[a].sqrt());
            if a != want || ch.pair[j] != pack_pair(a as u32, b as u32) || ch.due_ab[j] > ab || ch.due_rest[j] > other {
                return Err(format!("{case}: point {j}: centre {a} (want {want}), a–b slack {} (at most {ab}), a–rest {} (at most {other})", ch.due_ab[j], ch.due_rest[j]));
            }
        }
        // Left to the exact search: every point whose two nearest tie in f64 (the proof says
        // the f32 values cannot separate them), and only points whose gap is within the f32
        // error and the truncation of the index bits (4·err and 4 units of the truncation).
        let (mut ties, mut near) = (0, 0);
        let unit = 2f64.powi(index_bits(k) as i32 - 23);
        for j in 0..n {
            let x = &data[j * d..(j + 1) * d];
            let mut dist: Vec<f64> = centers.chunks_exact(d).map(|c| sqdist(x, c)).collect();
            dist.sort_by(f64::total_cmp);
            let norm: f64 = x.iter().map(|v| v * v).sum::<f64>() * (1.0 + 1e-6);
            let nc = centers.chunks_exact(d).map(|c| c.iter().map(|v| v * v).sum::<f64>()).fold(0.0, f64::max);
            let err = 20.0 / 16_777_216.0 * (norm + nc) * 1.01 + 1e-36;
            let gap = dist.get(1).map_or(f64::INFINITY, |b| b - dist[0]);
            ties += usize::from(gap == 0.0);
            near += usize::from(gap <= 4.0 * err + 4.0 * unit * dist.get(1).copied().unwrap_or(0.0));
        }
        if doubts < ties || doubts > near {
            return Err(format!("{case}: {doubts} of {n} points left to the exact search; {ties} ties, {near} within the f32 error"));
        }
        // Where the f32 values can tell, they do: the benign cases leave few points.
        if offset < 1e3 && scale > 1e-10 && !dup && doubts > n / 5 {
            return Err(format!("{case}: {doubts} of {n} points left to the exact search"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_coarse_search_gives_the_exact_searchs_centres_and_bounds_that_hold() {
        for isa in Isa::available().into_iter().filter(|&i| i != Isa::Avx512) {
            check_coarse(isa).unwrap();
        }
    }

    #[test]
    fn every_build_of_the_scans_follows_their_definitions() {
        for isa in super::Isa::available() {
            super::check_scans(isa).unwrap();
        }
    }

    #[test]
    fn every_build_of_the_search_finds_the_nearest_of_two_an_ulp_apart() {
        for isa in Isa::available() {
            check_near_ties(isa).unwrap();
        }
    }

    #[test]
    fn the_packed_search_decides_exact_ties_as_the_naive_one() {
        // A 4-D lattice, 3⁴ points 60 times over: many points exactly as far from two centres.
        // The packed AVX2 search leaves those in doubt and searches them exactly; every build
        // must give the naive clustering.
        let lattice: Vec<f64> = (0..60 * 81).flat_map(|i| (0..4).map(move |j| ((i % 81) / 3usize.pow(j)) as f64 % 3.0)).collect();
        let before = PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed);
        for k in [2, 5, 17] {
            let cfg = |assignment| KMeansConfig { k, max_iter: 100, assignment };
            let naive = kmeans(&lattice, 4, &cfg(Assignment::Naive), &mut MatlabRng::new(7)).unwrap();
            for isa in Isa::available() {
                let fast = kmeans_isa(&lattice, 4, &cfg(Assignment::Hamerly), &mut MatlabRng::new(7), isa).unwrap();
                assert_eq!(fast, naive, "k = {k}, {isa:?}");
            }
        }
        if Isa::available().contains(&Isa::Avx2) {
            assert!(PACKED_TIES.load(std::sync::atomic::Ordering::Relaxed) > before, "the lattice has ties");
        }
    }

    struct Ends(std::sync::mpsc::Sender<Vec<f64>>, std::sync::mpsc::Receiver<Vec<f64>>);

    impl Partner for Ends {
        fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String> {
            self.0.send(mine.to_vec()).map_err(|e| e.to_string())?;
            self.1.recv().map_err(|e| e.to_string())
        }
    }

    #[test]
    fn a_split_pick_is_the_one_worker_pick_where_the_walk_runs_off_a_side() {
        // k-means++ picks by walking the weights from the target's block on; split at row
        // `at`, each side holds its rows' weights only. Targets inside side 0, past its rows
        // (side 1 goes on), inside side 1, past the last row (n − 1, as one worker), and zero
        // weights where the running total reaches the target (skipped).
        let (n, at) = (6000, 4096);
        let d2: Vec<f64> = (0..n).map(|i| if (4090..4110).contains(&i) { 0.0 } else { 1.0 + (i % 7) as f64 }).collect();
        let total: f64 = d2.iter().sum();
        let before_at: f64 = d2[..at].iter().sum();
        for (start, target) in [(0, 100.5), (1024, before_at - 3.0), (2048, before_at + 0.5), (3072, before_at + 40.0), (4096, 57.0), (5120, total * 2.0), (0, before_at - 0.5)] {
            let acc = 3.25; // the running total of the blocks before `start` (any value will do)
            let one = walk(&d2, start..n, acc, target).unwrap_or(n - 1);
            let (tx0, rx1) = std::sync::mpsc::channel();
            let (tx1, rx0) = std::sync::mpsc::channel();
            let got: Vec<usize> = std::thread::scope(|sc| {
                let sides = [(0, 0..at, Ends(tx0, rx0)), (1, at..n, Ends(tx1, rx1))].map(|(side, rows, mut end)| {
                    let mut mine = vec![f64::NAN; n];
                    mine[rows.clone()].copy_from_slice(&d2[rows.clone()]);
                    sc.spawn(move || {
                        let mut s = Split { side, partner: &mut end };
                        pick_split(&mine, (rows.start, rows.end), at, n, start, acc, target, &mut s).unwrap()
                    })
                });
                sides.map(|h| h.join().unwrap()).to_vec()
            });
            assert_eq!(got, vec![one, one], "start {start}, target {target}");
        }
    }
}
