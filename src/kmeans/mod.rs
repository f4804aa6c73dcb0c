//! RBF centres by seeded k-means++ (docs/method.md §6.3): MATLAB `kmeans(data, M)` defaults —
//! k-means++ seeding, squared Euclidean distance, batch (Lloyd) iterations, at most 100, one
//! replicate, an empty cluster re-seeded with the point farthest from its centroid.
//!
//! The algorithm, as [`reference::kmeans`] states it plainly:
//! 1. **Seeding** ([`seeding`]): the first centre a uniform pick; each next one drawn with
//!    probability ∝ D², the squared distance to the nearest centre so far.
//! 2. **Assignment**: every point to its nearest centre (the first of equals).
//! 3. **Update**: each centre the mean of its points; stop when no point moved.
//! 4. **Empty clusters**: the point farthest from its own centre (among clusters of two or
//!    more) starts the empty one.
//!
//! What makes it fast, behind one seam ([`Isa`]: the portable build, AVX2, AVX-512, wasm
//! simd128): the assignment step skips the points whose centre provably has not changed
//! ([`bounds`], Hamerly's bounds with Elkan-style per-centre drift, kept lazily), the exact
//! search of the rest runs in vectors ([`simd`]) screened in f32 ([`coarse`]), and the points
//! are cut into chunks that run in parallel and may be split over two workers ([`split`]).
//! None of it changes a bit: sums are kept per chunk of [`bounds::CHUNK`] points, updated in
//! index order as points move, and merged in chunk order, so the result depends neither on
//! threads nor on which points were skipped; `tests/kmeans_equivalence.rs` holds every build,
//! and the split, equal to [`reference::kmeans`].
//!
//! Written here because the crates (linfa-clustering and others) bring ndarray and their own
//! RNG, and the pipeline needs the seeded MATLAB stream and bit-identical native/wasm results.

pub use crate::isa::Isa;
use crate::rng::MatlabRng;

mod bounds;
mod coarse;
mod kernels;
pub mod reference;
mod seeding;
mod simd;
mod split;
#[cfg(test)]
mod tests;

use bounds::{HORIZON, LIGHT_PASS};
use kernels::{sqdist, Chunk, PairDrifts, Pass, CHUNK};
#[cfg(test)]
pub(crate) use bounds::{check_coarse, check_near_ties, check_scans};
#[cfg(all(test, target_arch = "wasm32", target_feature = "simd128"))]
pub(crate) use kernels::PACKED_TIES;
pub use split::{Partner, Split};

#[derive(Clone, Copy, Debug)]
pub struct KMeansConfig {
    /// The number of centres (the observables M).
    pub k: usize,
    /// Lloyd iterations at most (MATLAB's default: 100).
    pub max_iter: usize,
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

/// Clusters `data` (row-major, n × d) into `cfg.k` centres with the fastest build this CPU
/// has ([`Isa::best`]).
pub fn kmeans(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
    kmeans_isa(data, d, cfg, rng, Isa::best())
}

/// As [`kmeans`] with a chosen build; an error if this CPU lacks it. Every build gives the
/// same bits.
pub fn kmeans_isa(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, isa: Isa) -> Result<KMeansResult, String> {
    if !Isa::available().contains(&isa) {
        return Err(format!("k-means: this CPU cannot run the {isa:?} build"));
    }
    lloyd_d(data, d, cfg, rng, isa, None)
}

/// [`kmeans`] split over two workers (`split.rs` says how): each side returns the
/// one-worker result bit for bit.
pub fn kmeans_split(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, split: &mut Split) -> Result<KMeansResult, String> {
    if split.side > 1 {
        return Err(format!("k-means split: side {} (allowed: 0, 1)", split.side));
    }
    lloyd_d(data, d, cfg, rng, Isa::best(), Some(split))
}

/// [`lloyd`] with the RBF inputs' dimensions (4 or 5) fixed at compile time.
fn lloyd_d(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, isa: Isa, split: Option<&mut Split>) -> Result<KMeansResult, String> {
    match d {
        4 => lloyd::<4>(data, d, cfg, rng, isa, split),
        5 => lloyd::<5>(data, d, cfg, rng, isa, split),
        _ => lloyd::<0>(data, d, cfg, rng, isa, split),
    }
}

/// The number of points, or why `data` cannot be clustered into k centres.
fn points(data: &[f64], d: usize, k: usize) -> Result<usize, String> {
    if d == 0 || !data.len().is_multiple_of(d) {
        return Err("k-means: data must have a positive number of columns".into());
    }
    let n = data.len() / d;
    if k == 0 {
        return Err("the number of observables M must be at least 1".into());
    }
    if k > n {
        return Err(format!("M = {k} observables need at least {k} samples to cluster; there are {n}"));
    }
    if data.iter().any(|v| !v.is_finite()) {
        return Err("k-means: the data contain NaN or infinite values".into());
    }
    Ok(n)
}

/// The drift clock of the bounds ([`bounds`]): each centre's cumulative drift D_c, their
/// largest D_max, and the horizon up to which the chunks' candidate lists hold.
struct Clock {
    drift: Vec<f64>,
    drift_max: f64,
    horizon: f64,
    g_last: f64,
}

impl Clock {
    fn new(k: usize) -> Clock {
        Clock { drift: vec![0.0; k], drift_max: 0.0, horizon: f64::NEG_INFINITY, g_last: 0.0 }
    }

    /// The horizon of this pass: a new one when the clock 2·D_max passed it, or when the drift
    /// has slowed down so much that the old one holds far more candidates than needed.
    fn rebuild(&mut self, full: bool) -> Option<f64> {
        let g = 2.0 * self.drift_max;
        let width = HORIZON * (g - self.g_last);
        let rebuild = if !full && (g > self.horizon || self.horizon - g > 2.0 * width) {
            self.horizon = g + width;
            Some(self.horizon)
        } else {
            None
        };
        if full {
            self.horizon = f64::NEG_INFINITY; // rebuild the candidates at the next lazy pass
        }
        self.g_last = g;
        rebuild
    }

    /// Each centre's move from `old` to `new` added to its drift.
    fn advance(&mut self, old: &[f64], new: &[f64], d: usize) {
        let mut largest = 0.0f64;
        for (c, (o, nw)) in old.chunks_exact(d).zip(new.chunks_exact(d)).enumerate() {
            let m = sqdist(o, nw).sqrt();
            self.drift[c] += m;
            largest = largest.max(m);
        }
        self.drift_max += largest;
    }
}

/// Lloyd's iterations after the k-means++ seeding, on this side's chunks (all of them, or its
/// half of a [`Split`]).
fn lloyd<const D: usize>(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng, isa: Isa, mut split: Option<&mut Split>) -> Result<KMeansResult, String> {
    let k = cfg.k;
    let n = points(data, d, k)?;
    let n_chunks = n.div_ceil(CHUNK);
    if n_chunks < 2 {
        split = None; // both sides cluster everything, identically
    }
    let (own, half) = split::own_chunks(n, n_chunks, split.as_deref());
    let own_rows = own.start * CHUNK..(own.end * CHUNK).min(n);

    // 1. Seeding.
    let mut centers = seeding::seed_pp::<D>(data, d, k, rng, isa, own_rows.clone(), split.as_mut().map(|s| (&mut **s, half * CHUNK)))?;
    // After the seeding, whose weights are gone by then: the two never take memory together.
    let mut chunks = crate::memory::try_vec(n_chunks, "the k-means")?;
    for c in 0..n_chunks {
        chunks.push(Chunk::try_new(CHUNK.min(n - c * CHUNK), k, d)?);
    }
    // The coarse search: wasm simd128 and AVX2 (the AVX-512 build keeps the f64 search), for
    // the batched search of d = 4, 5 and data within its range.
    let coarse_search = matches!(isa, Isa::Simd128 | Isa::Avx2) && (D == 4 || D == 5) && d == D && coarse::in_range(data);
    let mut clock = Clock::new(k);
    let mut full_search = true;
    let (mut iterations, mut reseeds, mut converged) = (0, 0, false);
    while iterations < cfg.max_iter {
        // A stale retrain stops between passes (the page moved on; `crate::cancel`). A split's
        // other side then finds this one gone at its next swap.
        crate::cancel::check().map_err(|c| c.to_string())?;
        iterations += 1;

        // 2. Assignment: the points whose bounds expired (all of them after a re-seed).
        let full = full_search;
        let rebuild = clock.rebuild(full);
        // The pair sums where the scans read them: wasm, AVX2 and the portable build (which
        // the equivalence tests run natively).
        let pairs = if matches!(isa, Isa::Simd128 | Isa::Avx2 | Isa::Portable) && !full { PairDrifts::new(&clock.drift, clock.drift_max) } else { None };
        let co = if coarse_search { kernels::Coarse::new(&centers, d) } else { None };
        let pass = Pass { data, d, centers: &centers, drift: &clock.drift, drift_max: clock.drift_max, pairs: pairs.as_deref(), full, rebuild, isa, coarse: co.as_ref() };
        // A light pass (few candidates left) runs on this thread: waking the pool costs more
        // than the pass. The chunks and their merge are the same either way.
        let mine = &mut chunks[own.clone()];
        let light = !full && rebuild.is_none() && mine.iter().map(|c| c.cand.len()).sum::<usize>() < LIGHT_PASS;
        let mut changed: usize = if light {
            mine.iter_mut().enumerate().map(|(ci, ch)| pass.run::<D>(own.start + ci, ch)).sum()
        } else {
            crate::par::map_mut(mine, |ci, ch| pass.run::<D>(own.start + ci, ch)).into_iter().sum()
        };
        let theirs = match split.as_mut() {
            None => Vec::new(),
            Some(s) => split::swap_chunks(s, &chunks, own.clone(), k, d, &mut changed)?,
        };
        if changed == 0 {
            converged = true;
            break;
        }

        // 3. Update: the means, from the chunks' sums in chunk order.
        let old = centers.clone();
        let mut counts = merge_means(&chunks, own.clone(), &theirs, k, d, &mut centers);
        full_search = false;

        // 4. Empty clusters.
        for c in 0..k {
            if counts[c] == 0 {
                let (mut far, best) = farthest(data, d, &chunks, own_rows.clone(), &counts, &centers);
                let mut from = far.map(|i| chunks[i / CHUNK].assign[i % CHUNK] as usize);
                if let Some(s) = split.as_mut() {
                    (far, from) = split::farthest_of_both(s, (far, best, from), n, k, own.clone())?;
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
        clock.advance(&old, &centers, d);
    }
    Ok(KMeansResult { centers, d, iterations, converged, reseeds })
}

/// Every cluster's count, and its mean into `centers` (an empty cluster keeps its centre):
/// the chunks' counts and sums added in chunk order, this side's from `chunks` and the other
/// side's of a split from `theirs` (per chunk k counts, then k·d sums).
fn merge_means(chunks: &[Chunk], own: std::ops::Range<usize>, theirs: &[f64], k: usize, d: usize, centers: &mut [f64]) -> Vec<usize> {
    let mut counts = vec![0usize; k];
    let mut sums = vec![0.0; k * d];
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
    counts
}

/// MATLAB's 'singleton' re-seed: among the points `rows` whose cluster holds two or more, the
/// one farthest from its centre (the first of equals), with its squared distance (−1: none).
fn farthest(data: &[f64], d: usize, chunks: &[Chunk], rows: std::ops::Range<usize>, counts: &[usize], centers: &[f64]) -> (Option<usize>, f64) {
    let mut far = None;
    let mut best = -1.0;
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
    (far, best)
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
    let blocks = n.div_ceil(kernels::SEED_BLOCK as u64) * 8 * 3 + n.div_ceil(kernels::SEED_CHUNK as u64) * 64;
    let seeding = n * 8 + blocks;
    let per_chunk = std::mem::size_of::<Chunk>() as u64 + k * d * 8 + k * 8;
    let lloyd = n.saturating_mul(bytes_per_point()) + chunks.saturating_mul(per_chunk) + std::mem::size_of::<PairDrifts>() as u64 + k * d * 4;
    seeding.max(lloyd).saturating_add(centres)
}
