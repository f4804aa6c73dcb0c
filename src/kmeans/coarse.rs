//! The coarse search: a due point's squared distances to every centre in f32 (four points a
//! wasm simd128 vector where f64 holds two, eight an AVX2 register where f64 holds four), with
//! a proven bound `err` on their error. As in the exact packed search, each value carries its
//! centre's index in its low mantissa bits, so min and max alone keep the three smallest; the
//! truncated values t₁ ≤ t₂ ≤ t₃ bound the f32 values from below, and the nearest's from above
//! one index unit up (t₁↑). Where t₂ − t₁↑ > 2·err the f32 values prove which centre is the
//! nearest, and the point takes its bounds from them, loosened by err (u from t₁↑ + err, the
//! lower bounds from t₂ − err and t₃ − err); every other point gets the exact f64 search. So
//! each pass still assigns every point to its f64 nearest centre (the first on a tie) and every
//! bound still holds: the moves, the cluster sums and the centres are the exact search's bit
//! for bit.
//!
//! The error bound. With u = 2⁻²⁴ (f32 rounding), x̃ = fl(x) and c̃ = fl(c) are within u·|x|
//! and u·|c|, and the rounded difference ẽᵢ = fl(x̃ᵢ − c̃ᵢ) is within (2u + u²)·aᵢ of
//! δᵢ = xᵢ − cᵢ, aᵢ = |xᵢ| + |cᵢ|. Summing the D ≤ 5 rounded squares adds at most
//! γ₅ ≈ 5u of Σẽᵢ², and |Σẽᵢ² − Σδᵢ²| ≤ Σ|ẽᵢ − δᵢ|·|ẽᵢ + δᵢ| ≤ (4u + O(u²))·Σaᵢ². So the f32
//! squared distance s̃ is within 9u·Σaᵢ² ≤ 18u·(‖x‖² + ‖c‖²) of the real one, and the f64
//! search's own value (its error is 2⁻²⁹ times smaller) within as much. ‖x‖² is taken as the
//! f32 sum of the x̃ᵢ², which is at least (1 − 7u)·‖x‖², and ‖c‖² from the f64 centres,
//! rounded up. [`COARSE_K`] takes 20u: the rest covers those and the rounding of the f64
//! tests. Gradual underflow adds at most 2⁻¹⁴⁹ an operation ([`COARSE_ABS`]); coordinates are
//! at most [`COARSE_MAX`] in magnitude, so nothing overflows (a centre is a mean of points, so
//! within their range too, and each pass checks the centres again).

use super::kernels::{index_bits, pack_pair, Chunk, Coarse, Pass, SLACK, SLACK_ABS};

/// |s̃ − s| ≤ COARSE_K·(‖x‖² + ‖c‖²) + COARSE_ABS (see the module's note).
const COARSE_K: f64 = 20.0 / 16_777_216.0;
const COARSE_ABS: f64 = 1e-36;

/// Largest coordinate magnitude the coarse search takes: 2⁴⁰, so every f32 squared distance
/// is below 2⁸⁵ (f32 reaches 2¹²⁸).
const COARSE_MAX: f64 = 1_099_511_627_776.0;

/// Whether the data are in the coarse search's range (checked once a clustering; the centres,
/// means of the points, are checked again each pass).
pub(super) fn in_range(data: &[f64]) -> bool {
    data.iter().all(|v| v.abs() <= COARSE_MAX)
}

impl Coarse {
    /// None where a centre is out of range or there are more than 256 centres.
    pub(super) fn new(centers: &[f64], d: usize) -> Option<Coarse> {
        let k = centers.len() / d;
        if k > 256 || !in_range(centers) {
            return None;
        }
        let nc_max = centers.chunks_exact(d).map(|c| c.iter().map(|v| v * v).sum::<f64>()).fold(0.0, f64::max);
        Some(Coarse {
            centers: centers.iter().map(|&v| v as f32).collect(),
            // Rounded up: a factor 1 + 2⁻²⁰ beats the f64 sum's rounding.
            nc_max: nc_max * (1.0 + 1.0 / 1_048_576.0),
            bits: index_bits(k),
        })
    }
}

#[cfg(test)]
thread_local! {
    /// Points this thread's coarse searches left to the exact search (`check_coarse`).
    pub(super) static DOUBTS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

/// The coarse results of a group of up to eight points, lane by lane: nearest a, second b
/// (of the f32 values), the two due thresholds, and which lanes need the exact search.
struct Group {
    a: [usize; 8],
    b: [usize; 8],
    out: [[f64; 8]; 2],
    doubt: u32,
}

/// The bookkeeping of [`Pass::settle`] for a group's lanes in index order; a lane in doubt
/// gets the exact search instead (in the same order, as every move).
#[inline(always)]
fn settle_group<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk, idx: &[usize], g: &Group) {
    for (l, &j) in idx.iter().enumerate() {
        if g.doubt & (1 << l) != 0 {
            #[cfg(all(test, any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))))]
            super::kernels::PACKED_TIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            #[cfg(test)]
            DOUBTS.with(|c| c.set(c.get() + 1));
            pass.search::<D>(base, j, ch);
            continue;
        }
        ch.due_ab[j] = g.out[0][l];
        ch.due_rest[j] = g.out[1][l];
        ch.second[j] = g.b[l] as u32;
        let a = g.a[l] as u32;
        ch.pair[j] = pack_pair(a, g.b[l] as u32);
        let old = ch.assign[j];
        if old != a {
            ch.moves.push((j as u32, old, a));
            ch.assign[j] = a;
        }
    }
}

/// The coarse search of the points in `ch.pending`, one at a time in plain Rust: the same
/// f32 arithmetic and f64 tests as [`search_wasm`], lane by lane. Natively it runs in tests
/// only (`check_coarse`), where it checks the bound against the exact search.
pub(super) fn search_scalar<const D: usize>(pass: &Pass, co: &Coarse, base: usize, ch: &mut Chunk) {
    let pending = std::mem::take(&mut ch.pending);
    let (hi, lo) = (u32::MAX << co.bits, !(u32::MAX << co.bits));
    for group in pending.chunks(8) {
        let idx: Vec<usize> = group.iter().map(|&j| j as usize).collect();
        let mut g = Group { a: [0; 8], b: [0; 8], out: [[0.0; 8]; 2], doubt: 0 };
        for (l, &j) in idx.iter().enumerate() {
            let mut r = [0.0f32; 5];
            for (q, &v) in pass.point(base + j).iter().enumerate() {
                r[q] = v as f32;
            }
            let mut norm = r[0] * r[0];
            for q in 1..D {
                norm += r[q] * r[q];
            }
            let inf = f32::INFINITY.to_bits();
            let (mut b1, mut b2, mut b3) = (inf, inf, inf);
            for (c, cen) in co.centers.chunks_exact(D).enumerate() {
                let e = r[0] - cen[0];
                let mut s = e * e;
                for q in 1..D {
                    let e = r[q] - cen[q];
                    s += e * e;
                }
                // Non-negative f32s order as their bits do.
                let p = (s.to_bits() & hi) | c as u32;
                b3 = b3.min(p.max(b2));
                b2 = b2.min(p.max(b1));
                b1 = b1.min(p);
            }
            let f = |bits: u32| f64::from(f32::from_bits(bits));
            let (t1u, t2, t3) = (f((b1 & hi) + (1 << co.bits)), f(b2 & hi), f(b3 & hi));
            let err = COARSE_K * (f64::from(norm) + co.nc_max) + COARSE_ABS;
            g.doubt |= u32::from(t2 - t1u <= err + err) << l;
            let u = (t1u + err).sqrt() * (1.0 + SLACK) + SLACK_ABS;
            let l2 = (t2 - err).max(0.0).sqrt();
            let l3 = (t3 - err).max(0.0).sqrt();
            let (a, b) = ((b1 & lo) as usize, (b2 & lo) as usize);
            (g.a[l], g.b[l]) = (a, b);
            g.out[0][l] = (pass.drift[a] + pass.drift[b]) + (l2 - u);
            g.out[1][l] = (pass.drift[a] + pass.drift_max) + (l3 - u);
        }
        settle_group::<D>(pass, base, ch, &idx, &g);
    }
    ch.pending = pending;
    ch.pending.clear();
}

/// The coarse search of the points in `ch.pending`, eight at a time in two f32x4 groups of
/// four (a short last group repeats its last point). Each group of four: the rows rounded to
/// f32 as they are loaded, a 4×4 transpose, then per centre D subtractions, multiplications and additions, the index
/// packed into the low bits, and the min/max network of the packed exact search (no selects).
/// The tests and bounds in f64, two lanes at a time, as [`search_scalar`].
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(super) fn search_wasm<const D: usize>(pass: &Pass, co: &Coarse, base: usize, ch: &mut Chunk) {
    use std::arch::wasm32::*;
    assert!(D == 4 || D == 5);
    let pending = std::mem::take(&mut ch.pending);
    let len = ch.assign.len();
    let data = &pass.data[base * D..(base + len) * D];
    let drift = pass.drift;
    let (hi, lo) = (i32x4_splat((u32::MAX << co.bits) as i32), i32x4_splat(!(u32::MAX << co.bits) as i32));
    let unit = i32x4_splat(1 << co.bits);
    let (one, abs) = (f64x2_splat(1.0 + SLACK), f64x2_splat(SLACK_ABS));
    let (kc, ncm, ea, zero) = (f64x2_splat(COARSE_K), f64x2_splat(co.nc_max), f64x2_splat(COARSE_ABS), f64x2_splat(0.0));
    let dm = f64x2_splat(pass.drift_max);
    let inf = f32x4_splat(f32::INFINITY);
    // Two f64x2 rounded to f32 into one f32x4. Joined by a shuffle, LLVM narrows the two
    // demotions to the lanes it keeps and converts lane by lane (20 scalar conversions a group
    // of four); or-ed with the other's halves swapped, every lane of each demotion is used and
    // each stays one `f32x4.demote_f64x2_zero`.
    let join = |a: v128, b: v128| {
        let b = f32x4_demote_f64x2_zero(b);
        v128_or(f32x4_demote_f64x2_zero(a), i64x2_shuffle::<1, 0>(b, b))
    };
    // The lanes 2 and 3 of an f32x4 moved down for `f64x2_promote_low_f32x4`.
    let upper_half = |v: v128| i64x2_shuffle::<1, 1>(v, v);
    for group in pending.chunks(8) {
        let n = group.len();
        let idx: [usize; 8] = std::array::from_fn(|l| group[l.min(n - 1)] as usize);
        let mut g = Group { a: [0; 8], b: [0; 8], out: [[0.0; 8]; 2], doubt: 0 };
        for q in 0..2 {
            let r: [&[f64]; 4] = std::array::from_fn(|m| &data[idx[4 * q + m] * D..idx[4 * q + m] * D + D]);
            // Each row rounded to f32 as (x₀, x₁, x₂, x₃), then a 4×4 transpose.
            // SAFETY: each row holds D ≥ 4 values; each load reads two of them.
            let w: [v128; 4] = std::array::from_fn(|m| unsafe {
                let (lo, mid) = (v128_load(r[m].as_ptr().cast()), v128_load(r[m][2..].as_ptr().cast()));
                join(lo, mid)
            });
            let t0 = i32x4_shuffle::<0, 4, 1, 5>(w[0], w[1]);
            let t1 = i32x4_shuffle::<0, 4, 1, 5>(w[2], w[3]);
            let t2 = i32x4_shuffle::<2, 6, 3, 7>(w[0], w[1]);
            let t3 = i32x4_shuffle::<2, 6, 3, 7>(w[2], w[3]);
            let x4 = if D == 5 {
                join(f64x2(r[0][D - 1], r[1][D - 1]), f64x2(r[2][D - 1], r[3][D - 1]))
            } else {
                f32x4_splat(0.0)
            };
            let x = [i64x2_shuffle::<0, 2>(t0, t1), i64x2_shuffle::<1, 3>(t0, t1), i64x2_shuffle::<0, 2>(t2, t3), i64x2_shuffle::<1, 3>(t2, t3), x4];
            // ‖x̃‖² in f32, summed as `search_scalar` sums it.
            let mut norm = f32x4_mul(x[0], x[0]);
            for xj in &x[1..D] {
                norm = f32x4_add(norm, f32x4_mul(*xj, *xj));
            }
            let (mut b1, mut b2, mut b3) = (inf, inf, inf);
            for (c, cen) in co.centers.chunks_exact(D).enumerate() {
                let e = f32x4_sub(x[0], f32x4_splat(cen[0]));
                let mut s = f32x4_mul(e, e);
                for j in 1..D {
                    let e = f32x4_sub(x[j], f32x4_splat(cen[j]));
                    s = f32x4_add(s, f32x4_mul(e, e));
                }
                let p = v128_or(v128_and(s, hi), i32x4_splat(c as i32));
                b3 = f32x4_pmin(f32x4_pmax(p, b2), b3);
                b2 = f32x4_pmin(f32x4_pmax(p, b1), b2);
                b1 = f32x4_pmin(b1, p);
            }
            let (t1u, t2, t3) = (i32x4_add(v128_and(b1, hi), unit), v128_and(b2, hi), v128_and(b3, hi));
            let (i1, i2) = (v128_and(b1, lo), v128_and(b2, lo));
            let o = 4 * q;
            g.a[o..o + 4].copy_from_slice(&[i32x4_extract_lane::<0>(i1), i32x4_extract_lane::<1>(i1), i32x4_extract_lane::<2>(i1), i32x4_extract_lane::<3>(i1)].map(|v| v as usize));
            g.b[o..o + 4].copy_from_slice(&[i32x4_extract_lane::<0>(i2), i32x4_extract_lane::<1>(i2), i32x4_extract_lane::<2>(i2), i32x4_extract_lane::<3>(i2)].map(|v| v as usize));
            for half in 0..2 {
                let f = |v: v128| f64x2_promote_low_f32x4(if half == 0 { v } else { upper_half(v) });
                let (t1u, t2, t3, nx) = (f(t1u), f(t2), f(t3), f(norm));
                let err = f64x2_add(f64x2_mul(kc, f64x2_add(nx, ncm)), ea);
                let o = o + 2 * half;
                g.doubt |= (i64x2_bitmask(f64x2_le(f64x2_sub(t2, t1u), f64x2_add(err, err))) as u32) << o;
                let u = f64x2_add(f64x2_mul(f64x2_sqrt(f64x2_add(t1u, err)), one), abs);
                let l2 = f64x2_sqrt(f64x2_pmax(f64x2_sub(t2, err), zero));
                let l3 = f64x2_sqrt(f64x2_pmax(f64x2_sub(t3, err), zero));
                let da = f64x2(drift[g.a[o]], drift[g.a[o + 1]]);
                let db = f64x2(drift[g.b[o]], drift[g.b[o + 1]]);
                let vals = [f64x2_add(f64x2_add(da, db), f64x2_sub(l2, u)), f64x2_add(f64x2_add(da, dm), f64x2_sub(l3, u))];
                for (row, v) in g.out.iter_mut().zip(vals) {
                    row[o] = f64x2_extract_lane::<0>(v);
                    row[o + 1] = f64x2_extract_lane::<1>(v);
                }
            }
        }
        settle_group::<D>(pass, base, ch, &idx[..n], &g);
    }
    ch.pending = pending;
    ch.pending.clear();
}

/// [`search_wasm`] for AVX2: the eight points in one f32x8 register per coordinate (an f64
/// build needs two), the rows rounded to f32 as they are loaded and transposed in registers,
/// the next group's rows prefetched; the tests and bounds in f64, four lanes at a time, as
/// [`search_scalar`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
pub(super) unsafe fn search_avx2<const D: usize>(pass: &Pass, co: &Coarse, base: usize, ch: &mut Chunk) {
    use std::arch::x86_64::*;
    assert!(pass.d == D && (D == 4 || D == 5));
    let pending = std::mem::take(&mut ch.pending);
    let len = ch.assign.len();
    assert!(pass.data.len() >= (base + len) * D && pass.drift.len() * D == pass.centers.len());
    let data = pass.data.as_ptr().add(base * D);
    let (hi, lo) = (_mm256_set1_epi32((u32::MAX << co.bits) as i32), _mm256_set1_epi32(!(u32::MAX << co.bits) as i32));
    let (hi_ps, unit) = (_mm256_castsi256_ps(hi), _mm256_set1_epi32(1 << co.bits));
    let (one, abs) = (_mm256_set1_pd(1.0 + SLACK), _mm256_set1_pd(SLACK_ABS));
    let (kc, ncm, ea, zero) = (_mm256_set1_pd(COARSE_K), _mm256_set1_pd(co.nc_max), _mm256_set1_pd(COARSE_ABS), _mm256_setzero_pd());
    let dm = _mm256_set1_pd(pass.drift_max);
    let inf = _mm256_set1_ps(f32::INFINITY);
    for (gi, group) in pending.chunks(8).enumerate() {
        let n = group.len();
        // A short last group repeats its last point.
        let idx: [usize; 8] = std::array::from_fn(|l| group[l.min(n - 1)] as usize);
        debug_assert!(idx.iter().all(|&j| j < len));
        super::simd::avx2::prefetch_next(&pending, gi, data, D, ch);
        let p: [*const f64; 8] = std::array::from_fn(|l| data.add(idx[l] * D));
        // Row l rounded to f32 (x₀..x₃), rows l and l + 4 in one register, then a 4×4
        // transpose in each 128-bit half: x[j] holds coordinate j of the eight lanes in order.
        let r: [__m128; 8] = std::array::from_fn(|l| _mm256_cvtpd_ps(_mm256_loadu_pd(p[l])));
        let w: [__m256; 4] = std::array::from_fn(|l| _mm256_set_m128(r[l + 4], r[l]));
        let t0 = _mm256_unpacklo_ps(w[0], w[1]);
        let t1 = _mm256_unpacklo_ps(w[2], w[3]);
        let t2 = _mm256_unpackhi_ps(w[0], w[1]);
        let t3 = _mm256_unpackhi_ps(w[2], w[3]);
        let lo64 = |a: __m256, b: __m256| _mm256_castpd_ps(_mm256_unpacklo_pd(_mm256_castps_pd(a), _mm256_castps_pd(b)));
        let hi64 = |a: __m256, b: __m256| _mm256_castpd_ps(_mm256_unpackhi_pd(_mm256_castps_pd(a), _mm256_castps_pd(b)));
        let x4 = if D == 5 {
            let half = |o: usize| _mm256_cvtpd_ps(_mm256_set_pd(*p[o + 3].add(4), *p[o + 2].add(4), *p[o + 1].add(4), *p[o].add(4)));
            _mm256_set_m128(half(4), half(0))
        } else {
            _mm256_setzero_ps()
        };
        let x = [lo64(t0, t1), hi64(t0, t1), lo64(t2, t3), hi64(t2, t3), x4];
        // ‖x̃‖² in f32, summed as `search_scalar` sums it.
        let mut norm = _mm256_mul_ps(x[0], x[0]);
        for xj in &x[1..D] {
            norm = _mm256_add_ps(norm, _mm256_mul_ps(*xj, *xj));
        }
        let (mut b1, mut b2, mut b3) = (inf, inf, inf);
        for (c, cen) in co.centers.chunks_exact(D).enumerate() {
            let e = _mm256_sub_ps(x[0], _mm256_set1_ps(cen[0]));
            let mut s = _mm256_mul_ps(e, e);
            for j in 1..D {
                let e = _mm256_sub_ps(x[j], _mm256_set1_ps(cen[j]));
                s = _mm256_add_ps(s, _mm256_mul_ps(e, e));
            }
            // min/max of non-negative floats without NaNs: the same as the wasm pmin/pmax.
            let pk = _mm256_or_ps(_mm256_and_ps(s, hi_ps), _mm256_castsi256_ps(_mm256_set1_epi32(c as i32)));
            b3 = _mm256_min_ps(_mm256_max_ps(pk, b2), b3);
            b2 = _mm256_min_ps(_mm256_max_ps(pk, b1), b2);
            b1 = _mm256_min_ps(b1, pk);
        }
        let t1u = _mm256_castsi256_ps(_mm256_add_epi32(_mm256_and_si256(_mm256_castps_si256(b1), hi), unit));
        let (t2, t3) = (_mm256_and_ps(b2, hi_ps), _mm256_and_ps(b3, hi_ps));
        let (i1, i2) = (_mm256_and_si256(_mm256_castps_si256(b1), lo), _mm256_and_si256(_mm256_castps_si256(b2), lo));
        let mut g = Group { a: [0; 8], b: [0; 8], out: [[0.0; 8]; 2], doubt: 0 };
        let (mut ia, mut ib) = ([0i32; 8], [0i32; 8]);
        _mm256_storeu_si256(ia.as_mut_ptr().cast(), i1);
        _mm256_storeu_si256(ib.as_mut_ptr().cast(), i2);
        g.a = ia.map(|v| v as usize);
        g.b = ib.map(|v| v as usize);
        for h in 0..2 {
            let f = |v: __m256| _mm256_cvtps_pd(if h == 0 { _mm256_castps256_ps128(v) } else { _mm256_extractf128_ps::<1>(v) });
            let half = |v: __m256i| if h == 0 { _mm256_castsi256_si128(v) } else { _mm256_extracti128_si256::<1>(v) };
            let (t1u, t2, t3, nx) = (f(t1u), f(t2), f(t3), f(norm));
            let err = _mm256_add_pd(_mm256_mul_pd(kc, _mm256_add_pd(nx, ncm)), ea);
            let o = 4 * h;
            g.doubt |= (_mm256_movemask_pd(_mm256_cmp_pd::<_CMP_LE_OQ>(_mm256_sub_pd(t2, t1u), _mm256_add_pd(err, err))) as u32) << o;
            let u = _mm256_add_pd(_mm256_mul_pd(_mm256_sqrt_pd(_mm256_add_pd(t1u, err)), one), abs);
            let l2 = _mm256_sqrt_pd(_mm256_max_pd(_mm256_sub_pd(t2, err), zero));
            let l3 = _mm256_sqrt_pd(_mm256_max_pd(_mm256_sub_pd(t3, err), zero));
            let da = _mm256_i32gather_pd::<8>(pass.drift.as_ptr(), half(i1));
            let db = _mm256_i32gather_pd::<8>(pass.drift.as_ptr(), half(i2));
            _mm256_storeu_pd(g.out[0][o..].as_mut_ptr(), _mm256_add_pd(_mm256_add_pd(da, db), _mm256_sub_pd(l2, u)));
            _mm256_storeu_pd(g.out[1][o..].as_mut_ptr(), _mm256_add_pd(_mm256_add_pd(da, dm), _mm256_sub_pd(l3, u)));
        }
        if g.doubt == 0 {
            // SAFETY: every idx[l] is a point of the chunk: `pending` holds chunk indices
            // (checked in debug builds above).
            super::simd::avx2::store_group(ch, &idx, n, &g.out[0], &g.out[1], &ia, &ib);
        } else {
            settle_group::<D>(pass, base, ch, &idx[..n], &g);
        }
    }
    ch.pending = pending;
    ch.pending.clear();
}
