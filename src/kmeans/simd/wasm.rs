//! The wasm simd128 build of the k-means steps (the page's worker): the exact search two points
//! a vector, the scans through 64-point masks, the seeding's weights; the same arithmetic as the
//! portable pass (`bounds.rs`, `seeding.rs`).

use crate::kmeans::kernels::*;

/// [`keep_three_x86`] for wasm simd128: the distances by a min/max network (b1 ≤ b2 ≤ b3
/// throughout; pmin and pmax are one instruction each, a bitselect three), the same values
/// as the compare-and-select chain, ties included; the indices by bitselect
/// (bitselect(a, b, m) = m ? a : b).
#[inline(always)]
pub(in crate::kmeans) fn keep_three_wasm(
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
/// centre `cen`, the coordinates summed in order from 0.0 as [`crate::kmeans::kernels::sqdist_n`] does.
#[inline(always)]
pub(in crate::kmeans) fn sqdist_pair_wasm<const X: usize>(x: &[std::arch::wasm32::v128; X], cen: &[f64], d: usize) -> std::arch::wasm32::v128 {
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
#[inline(always)]
pub(in crate::kmeans) fn nearest_pair_wasm<const X: usize>(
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
#[inline(always)]
pub(in crate::kmeans) fn nearest_pair_packed_wasm<const X: usize>(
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

/// [`crate::kmeans::kernels::seed_chunk`] for wasm simd128, two points a vector (rows transposed in
/// registers as in [`search_wasm`]); the same sums and comparisons lane by lane.
pub(in crate::kmeans) fn seed_chunk_wasm<const D: usize>(rows: &[f64], c: &[f64], w: &mut [f64]) -> Vec<f64> {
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
        w[i] = crate::kmeans::kernels::min2(w[i], crate::kmeans::kernels::sqdist_n::<D>(&rows[i * D..(i + 1) * D], c));
    }
    w.chunks(crate::kmeans::kernels::SEED_BLOCK).map(crate::kmeans::kernels::block_sum).collect::<Vec<f64>>()
}

/// The drifts as a 64-entry table for the wasm scans, if k ≤ 64: a masked index needs no
/// bounds check, and the mask changes nothing (every centre index is below k).
#[inline(always)]
pub(in crate::kmeans) fn drift_table_wasm(pass: &Pass) -> Option<[f64; 64]> {
    (pass.drift.len() <= 64).then(|| {
        let mut t = [0.0f64; 64];
        t[..pass.drift.len()].copy_from_slice(pass.drift);
        t
    })
}

/// [`Pass::collect_due`] when every point is a candidate, for wasm simd128 and k ≤ 64: two
/// points a step, read in order, the drifts looked up lane by lane; the same comparisons
/// (`f64x2_ge` is `>=` lane by lane). None for k > 64.
pub(in crate::kmeans) fn collect_dense_wasm(pass: &Pass, ch: &mut Chunk) -> Option<usize> {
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
pub(in crate::kmeans) fn collect_sparse_pairs_wasm(t: &PairDrifts, ch: &mut Chunk) -> usize {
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
#[inline(always)]
pub(in crate::kmeans) fn pair_sums_wasm(t: &PairDrifts, p: u8, q: u8) -> (std::arch::wasm32::v128, std::arch::wasm32::v128) {
    use std::arch::wasm32::*;
    let (tp, tq) = (&t.0[p as usize], &t.0[q as usize]);
    // SAFETY: each entry is two f64s; v128_load has no alignment requirement.
    let (vp, vq) = unsafe { (v128_load(tp.as_ptr().cast()), v128_load(tq.as_ptr().cast())) };
    (i64x2_shuffle::<0, 2>(vp, vq), i64x2_shuffle::<1, 3>(vp, vq))
}

/// [`collect_dense_wasm`] for k ≤ 16: each point's two sums from the pair table (one byte
/// and one 16-byte load a point; no index masks, no adds); the same comparisons.
pub(in crate::kmeans) fn collect_dense_pairs_wasm(t: &PairDrifts, ch: &mut Chunk) -> usize {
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
#[inline(always)]
pub(in crate::kmeans) fn push_set_bits(list: &mut [u32], mut n: usize, base: usize, mut mask: u64) -> usize {
    while mask != 0 {
        list[n] = (base + mask.trailing_zeros() as usize) as u32;
        n += 1;
        mask &= mask - 1;
    }
    n
}

/// [`rebuild_wasm`] for k ≤ 16, the sums from the pair table; the same operations. Its own
/// loop, like [`collect_dense_pairs_wasm`]: one loop with the sums' loader as a closure (as
/// the AVX2 scans have) ran the wasm k-means slower in V8 (docs/performance.md).
pub(in crate::kmeans) fn rebuild_pairs_wasm(pass: &Pass, t: &PairDrifts, ch: &mut Chunk, h: f64) -> (usize, usize) {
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
            let w = g1 + crate::kmeans::kernels::min2(due_ab[j] - sab, due_rest[j] - srs) - WAKE_SLACK;
            mc |= u64::from(w <= h) << (j - base);
            md |= u64::from((sab >= due_ab[j]) | (srs >= due_rest[j])) << (j - base);
        }
        n = push_set_bits(cand, n, base, mc);
        nd = push_set_bits(due, nd, base, md);
    }
    (n, nd)
}

/// [`Pass::rebuild_candidates`] for wasm simd128 and k ≤ 64: two points a step, the same
/// operations (`f64x2_pmin(a, b)` is [`crate::kmeans::kernels::min2`], `f64x2_ge` is `>=` lane by lane);
/// returns the numbers of candidates and of due points, or None for k > 64.
pub(in crate::kmeans) fn rebuild_wasm(pass: &Pass, ch: &mut Chunk, h: f64) -> Option<(usize, usize)> {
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
            let slack = crate::kmeans::kernels::min2(due_ab[j] - (da + db), due_rest[j] - (da + drift_max));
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
/// assignment and move, is the plain search's (`check_near_ties` puts two centres an ulp
/// apart, the later one nearer; the k-means tests cluster a lattice full of exact ties).
/// The bounds are not bit for bit those of the other builds; they only decide which points
/// are checked, never the result.
pub(in crate::kmeans) fn search_wasm<const D: usize>(pass: &Pass, base: usize, ch: &mut Chunk) {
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
    let packed = (k <= 256).then(|| crate::kmeans::kernels::index_bits(k));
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
                crate::kmeans::kernels::PACKED_TIES.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                pass.search::<D>(base, j, ch);
                continue;
            }
            ch.due_ab[j] = out[0][l];
            ch.due_rest[j] = out[1][l];
            ch.second[j] = ib[l] as u32;
            let a = ia[l] as u32;
            ch.pair[j] = crate::kmeans::kernels::pack_pair(a, ib[l] as u32);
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

pub(in crate::kmeans) fn nearest_three_wasm<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize) -> Found {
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
