//! The AVX-512 build of the k-means steps (natively, where the CPU has AVX-512F and VL): the
//! exact search with one zmm register per coordinate and the scans with compress-stores; the
//! same arithmetic as the portable pass (`bounds.rs`).

use crate::kmeans::kernels::*;
use super::avx2::{collect_tail, prefetch_next, rebuild_tail, store_group};

/// [`search_avx2`] with the eight lanes in one AVX-512 register per coordinate (half the
/// instructions of two AVX2 halves) and mask blends: per lane the same operations in the
/// same order, so the same bits (tested against the portable build).
#[target_feature(enable = "avx2,avx512f,avx512vl")]
pub(in crate::kmeans) unsafe fn search_avx512<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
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

/// The centres' drifts for eight centre indices: one two-table permute while k ≤ 16, a
/// gather otherwise.
#[inline(always)]
pub(in crate::kmeans) unsafe fn drift_of(pass: &Pass, table: Option<(std::arch::x86_64::__m512d, std::arch::x86_64::__m512d)>, c: std::arch::x86_64::__m256i) -> std::arch::x86_64::__m512d {
    use std::arch::x86_64::*;
    match table {
        Some((lo, hi)) => _mm512_permutex2var_pd(lo, _mm512_cvtepu32_epi64(c), hi),
        None => _mm512_i32gather_pd::<8>(c, pass.drift.as_ptr()),
    }
}

/// The drift table for [`drift_of`] (padded with zeros), if k ≤ 16.
#[inline(always)]
pub(in crate::kmeans) unsafe fn drift_table(pass: &Pass) -> Option<(std::arch::x86_64::__m512d, std::arch::x86_64::__m512d)> {
    use std::arch::x86_64::*;
    (pass.drift.len() <= 16).then(|| {
        let mut t = [0.0f64; 16];
        t[..pass.drift.len()].copy_from_slice(pass.drift);
        (_mm512_loadu_pd(t.as_ptr()), _mm512_loadu_pd(t[8..].as_ptr()))
    })
}

/// [`Pass::rebuild_candidates`], eight points a step: the same operations lane by lane
/// (`min2(x, y)` is `_mm512_min_pd(y, x)`), the candidates and the due points
/// compress-stored.
#[target_feature(enable = "avx2,avx512f,avx512vl")]
pub(in crate::kmeans) unsafe fn rebuild_avx512(pass: &Pass, ch: &mut Chunk, h: f64) -> (usize, usize) {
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
#[target_feature(enable = "avx2,avx512f,avx512vl")]
pub(in crate::kmeans) unsafe fn collect_due_avx512(pass: &Pass, ch: &mut Chunk) -> usize {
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
