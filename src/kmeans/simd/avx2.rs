//! The AVX2 build of the k-means steps (natively, on x86-64 CPUs that have it), and the x86
//! helpers the AVX-512 build shares: each function is a step of the portable pass
//! (`bounds.rs`, `seeding.rs`) with the same arithmetic in the same order, so the same bits.

use crate::kmeans::kernels::*;

/// One centre's squared distances `s` (its index as `cf`) into the three smallest so far,
/// lane by lane: the compare-and-blend form of [`crate::kmeans::kernels::nearest_three`]'s branches, the
/// same values and indices (blendv(a, b, m) = m ? b : a). Inlined into AVX2 callers only.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(in crate::kmeans) unsafe fn keep_three_x86(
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

#[target_feature(enable = "avx2")]
pub(in crate::kmeans) unsafe fn nearest_three_avx2<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize) -> Found {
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
/// (as in [`search_wasm`], whose comment says why the assignments stay the plain search's; the
/// compare-and-blend form of [`nearest_three_avx2`] for k > 256), and the new bounds
/// ([`Pass::settle`]'s formulas) computed in vectors; only the stores into the chunk and
/// the moves stay scalar. The AVX-512 build keeps the compare-and-blend search.
#[target_feature(enable = "avx2")]
pub(in crate::kmeans) unsafe fn search_avx2<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
    search_x86::<D>(pass, base, ch)
}

/// A group's new bounds and centres into the chunk (its first n lanes), recording moves.
/// SAFETY (caller): every `idx[l]`, l < n, is a point of the chunk.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(in crate::kmeans) unsafe fn store_group(ch: &mut Chunk, idx: &[usize; LANES], n: usize, due_ab: &[f64; LANES], due_rest: &[f64; LANES], ia: &[i32; LANES], ib: &[i32; LANES]) {
    for l in 0..n {
        let j = idx[l];
        *ch.due_ab.get_unchecked_mut(j) = due_ab[l];
        *ch.due_rest.get_unchecked_mut(j) = due_rest[l];
        *ch.second.get_unchecked_mut(j) = ib[l] as u32;
        let a = ia[l] as u32;
        *ch.pair.get_unchecked_mut(j) = crate::kmeans::kernels::pack_pair(a, ib[l] as u32);
        let old = ch.assign.get_unchecked_mut(j);
        if *old != a {
            ch.moves.push((j as u32, *old, a));
            *old = a;
        }
    }
}

/// Prefetches the rows and first bounds of the points of group gi + 1: the due points are
/// scattered, so their loads miss the cache; this overlaps them with group gi's search.
#[inline(always)]
pub(in crate::kmeans) unsafe fn prefetch_next(pending: &[u32], gi: usize, data: *const f64, d: usize, ch: &Chunk) {
    use std::arch::x86_64::*;
    for &j in pending.get((gi + 1) * LANES..(gi + 2) * LANES).unwrap_or(&[]) {
        let j = j as usize;
        _mm_prefetch::<_MM_HINT_T0>(data.add(j * d).cast());
        _mm_prefetch::<_MM_HINT_T0>(ch.due_ab.as_ptr().add(j).cast());
    }
}

/// Lanes 4h..4h + 4's squared distances to the centre `cv` (broadcast coordinates), the
/// coordinates summed in order from 0.0 as [`crate::kmeans::kernels::sqdist_n`] does.
#[inline(always)]
pub(in crate::kmeans) unsafe fn sqdist_x86<const D: usize, const V: usize>(x: &[[std::arch::x86_64::__m256d; V]; D], h: usize, cv: &[std::arch::x86_64::__m256d; D]) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    let mut s = _mm256_setzero_pd();
    for j in 0..D {
        let e = _mm256_sub_pd(x[j][h], cv[j]);
        s = _mm256_add_pd(s, _mm256_mul_pd(e, e));
    }
    s
}

#[inline(always)]
pub(in crate::kmeans) unsafe fn search_x86<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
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
    let packed = (k <= 256).then(|| crate::kmeans::kernels::index_bits(k));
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
                    crate::kmeans::kernels::PACKED_TIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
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

/// The points from j on of a vector [`Pass::rebuild_candidates`] (fewer than a vector's
/// worth), scalar; n candidates and nd due points so far. Returns both counts.
#[inline(always)]
pub(in crate::kmeans) fn rebuild_tail(pass: &Pass, ch: &mut Chunk, h: f64, j: usize, mut n: usize, mut nd: usize) -> (usize, usize) {
    let (drift, drift_max, g) = (pass.drift, pass.drift_max, 2.0 * pass.drift_max);
    for j in j..ch.assign.len() {
        let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
        let slack = crate::kmeans::kernels::min2(ch.due_ab[j] - (da + db), ch.due_rest[j] - (da + drift_max));
        let w = g + slack - WAKE_SLACK;
        ch.cand[n] = j as u32;
        n += usize::from(w <= h);
        ch.due[nd] = j as u32;
        nd += usize::from((da + db >= ch.due_ab[j]) | (da + drift_max >= ch.due_rest[j]));
    }
    (n, nd)
}

/// The candidates from t on of a vector [`Pass::collect_due`], scalar; n due so far.
#[inline(always)]
pub(in crate::kmeans) fn collect_tail(pass: &Pass, ch: &mut Chunk, t: usize, mut n: usize) -> usize {
    let (drift, drift_max) = (pass.drift, pass.drift_max);
    for t in t..ch.cand.len() {
        let j = ch.cand[t] as usize;
        let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
        ch.due[n] = j as u32;
        n += usize::from((da + db >= ch.due_ab[j]) | (da + drift_max >= ch.due_rest[j]));
    }
    n
}

/// For each 8-bit mask, the lane indices of its set bits first (the rest 0): a compress
/// store for AVX2, which has no compress instruction, by one permute.
pub(in crate::kmeans) const COMPRESS8: [[u32; 8]; 256] = {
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
#[inline(always)]
pub(in crate::kmeans) unsafe fn compress_store_avx2(out: *mut u32, m: u32, v: std::arch::x86_64::__m256i) -> usize {
    use std::arch::x86_64::*;
    let perm = _mm256_loadu_si256(COMPRESS8[m as usize].as_ptr().cast());
    _mm256_storeu_si256(out.cast(), _mm256_permutevar8x32_epi32(v, perm));
    m.count_ones() as usize
}

/// Four points' entries of the pair table (their bytes `p`), as the vectors D_a + D_b and
/// D_a + D_max: four 16-byte loads and two unpacks instead of two gathers of the drifts
/// and two adds (gathers are slow on AMD's cores).
#[inline(always)]
pub(in crate::kmeans) unsafe fn pair_sums4(t: &PairDrifts, p: [u8; 4]) -> (std::arch::x86_64::__m256d, std::arch::x86_64::__m256d) {
    use std::arch::x86_64::*;
    let e = |i: usize| t.0[p[i] as usize].as_ptr();
    let v02 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(e(0))), _mm_loadu_pd(e(2)));
    let v13 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(_mm_loadu_pd(e(1))), _mm_loadu_pd(e(3)));
    (_mm256_unpacklo_pd(v02, v13), _mm256_unpackhi_pd(v02, v13))
}

/// The drifts of the centres in the four 32-bit indices `c` (a gather: AVX2 has no
/// two-table permute of f64).
#[inline(always)]
pub(in crate::kmeans) unsafe fn drift4(pass: &Pass, c: std::arch::x86_64::__m128i) -> std::arch::x86_64::__m256d {
    std::arch::x86_64::_mm256_i32gather_pd::<8>(pass.drift.as_ptr(), c)
}

/// [`Pass::rebuild_candidates`] for AVX2, eight points a step in two halves: the same
/// operations lane by lane (`min2(x, y)` is `_mm256_min_pd(y, x)`), the candidates and
/// the due points compress-stored by a permute. The sums D_a + D_b and D_a + D_max come
/// from the pair table for k ≤ 16 (four 16-byte loads: gathers are slow on AMD's cores),
/// otherwise from two gathers of the drifts.
#[target_feature(enable = "avx2")]
pub(in crate::kmeans) unsafe fn rebuild_avx2(pass: &Pass, ch: &mut Chunk, h: f64) -> (usize, usize) {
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
#[inline(always)]
pub(in crate::kmeans) unsafe fn rebuild_body_avx2(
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
#[target_feature(enable = "avx2")]
pub(in crate::kmeans) unsafe fn collect_due_avx2(pass: &Pass, ch: &mut Chunk) -> usize {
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
#[inline(always)]
pub(in crate::kmeans) unsafe fn collect_body_avx2(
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

/// [`seed_chunk`] for AVX2, four points at a time with the minimum taken by `vminpd` and
/// stored whole: compiled from the plain loop, the conditional `*wi = min2(*wi, s)` became a
/// masked store (`vmaskmovpd`, microcoded on AMD) that dominated the seeding. The same
/// arithmetic and sum order (the distance from 0.0 + e₀², as [`sqdist_n`]), and minpd(s, w)
/// is min2(w, s) exactly (s when s < w, else w).
#[target_feature(enable = "avx2")]
pub(in crate::kmeans) unsafe fn seed_chunk_avx2<const D: usize>(rows: &[f64], d: usize, c: &[f64], w: &mut [f64]) -> Vec<f64> {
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
