//! k-means++ seeding (docs/method.md §6.3): the first centre uniform, each next one drawn with
//! probability proportional to D², the squared distance to the nearest centre so far, from
//! MATLAB's random stream. The weights are kept per point and summed per block in a fixed
//! order, so that the picks do not depend on threads, builds or a split over two workers.

use super::kernels::{seed_chunk, SEED_BLOCK, SEED_CHUNK};
use super::simd;
use super::split::Split;
use crate::isa::Isa;
use crate::rng::MatlabRng;

/// Lowers each D² weight to the squared distance to the new centre `c` (element-wise minima:
/// exact, so the chunks may run in parallel) and returns the weights' sums per `SEED_BLOCK`
/// points, each with four partial sums by index mod 4 (a fixed order: the same bits on every
/// platform and thread count). Each distance sums the coordinates in order, as
/// [`nearest_three`] does; the rows are read in place (a transposed copy cost more in page
/// faults than it saved).
pub(super) fn seed_update<const D: usize>(data: &[f64], d: usize, c: &[f64], d2: &mut [f64], isa: Isa) -> Vec<f64> {
    let parts = crate::par::map_mut(&mut d2.chunks_mut(SEED_CHUNK).collect::<Vec<_>>(), |ci, w| {
        let rows = &data[ci * SEED_CHUNK * d..(ci * SEED_CHUNK + w.len()) * d];
        match isa {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 | Isa::Avx512 => unsafe { simd::avx2::seed_chunk_avx2::<D>(rows, d, c, w) },
            #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
            Isa::Simd128 if D == 4 || D == 5 => simd::wasm::seed_chunk_wasm::<D>(rows, c, w),
            _ => seed_chunk::<D>(rows, d, c, w),
        }
    });
    parts.concat()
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
pub(super) fn seed_pp<const D: usize>(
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
pub(super) fn walk(d2: &[f64], rows: std::ops::Range<usize>, mut acc: f64, target: f64) -> Result<usize, f64> {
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
pub(super) fn pick_split(d2: &[f64], (lo, hi): (usize, usize), at: usize, n: usize, start: usize, acc: f64, target: f64, s: &mut Split) -> Result<usize, String> {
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
