//! The plain k-means: the algorithm of [`super`] as it reads in docs/method.md §6.3, without
//! bounds, vectors, threads or splits. It is the oracle the tests hold every fast build to, bit
//! for bit (`tests/kmeans_equivalence.rs`), so it fixes the order of every floating-point sum
//! that the fast builds also keep:
//! - the k-means++ weights D² are summed per block of [`SEED_BLOCK`] points (four partial
//!   sums by index mod 4, then the tail), the blocks' sums in block order;
//! - the cluster sums are kept per chunk of [`CHUNK`] points, updated as points move (in index
//!   order), and the chunks' sums are added in chunk order for the means.

use super::{points, KMeansConfig, KMeansResult};
use crate::rng::MatlabRng;

/// Points per partial sum of the k-means++ weights (as the fast seeding's blocks).
pub const SEED_BLOCK: usize = super::kernels::SEED_BLOCK;
/// Points per chunk of the cluster sums (as the fast passes' chunks).
pub const CHUNK: usize = super::kernels::CHUNK;

/// k-means++ seeding, then Lloyd's iterations until no point moves (at most `cfg.max_iter`),
/// an empty cluster re-seeded with the point farthest from its centre.
pub fn kmeans(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
    let k = cfg.k;
    let n = points(data, d, k)?;
    let x = |i: usize| &data[i * d..(i + 1) * d];
    let mut centers = seed(data, d, n, k, rng);

    let n_chunks = n.div_ceil(CHUNK);
    let mut sums = vec![vec![0.0; k * d]; n_chunks];
    let mut counts = vec![vec![0usize; k]; n_chunks];
    let mut assign: Vec<Option<usize>> = vec![None; n];
    let (mut iterations, mut reseeds, mut converged) = (0, 0, false);
    while iterations < cfg.max_iter {
        iterations += 1;
        // Assignment: each point to its nearest centre; a move updates its chunk's sums.
        let mut changed = 0;
        for i in 0..n {
            let a = nearest(x(i), &centers, d);
            if assign[i] != Some(a) {
                let ch = i / CHUNK;
                if let Some(old) = assign[i] {
                    take(&mut sums[ch], &mut counts[ch], old, x(i));
                }
                put(&mut sums[ch], &mut counts[ch], a, x(i));
                assign[i] = Some(a);
                changed += 1;
            }
        }
        if changed == 0 {
            converged = true;
            break;
        }
        // Update: each centre the mean of its points (an empty cluster keeps its centre).
        let mut total = vec![0usize; k];
        let mut sum = vec![0.0; k * d];
        for ch in 0..n_chunks {
            for c in 0..k {
                total[c] += counts[ch][c];
            }
            for (s, v) in sum.iter_mut().zip(&sums[ch]) {
                *s += v;
            }
        }
        for c in 0..k {
            if total[c] > 0 {
                for j in 0..d {
                    centers[c * d + j] = sum[c * d + j] / total[c] as f64;
                }
            }
        }
        // Empty clusters: the farthest point of a cluster of two or more starts it.
        for c in 0..k {
            if total[c] > 0 {
                continue;
            }
            let mut far = None;
            let mut best = -1.0;
            for i in 0..n {
                let a = assign[i].expect("every point is assigned");
                if total[a] >= 2 {
                    let s = sqdist(x(i), &centers[a * d..(a + 1) * d]);
                    if s > best {
                        (far, best) = (Some(i), s);
                    }
                }
            }
            let Some(i) = far else { continue };
            let (a, ch) = (assign[i].expect("assigned"), i / CHUNK);
            take(&mut sums[ch], &mut counts[ch], a, x(i));
            put(&mut sums[ch], &mut counts[ch], c, x(i));
            assign[i] = Some(c);
            total[a] -= 1;
            total[c] = 1;
            centers[c * d..(c + 1) * d].copy_from_slice(x(i));
            reseeds += 1;
        }
    }
    Ok(KMeansResult { centers, d, iterations, converged, reseeds })
}

/// k-means++: the first centre a uniform pick, each next one drawn with probability ∝ D²
/// (the squared distance to the nearest centre so far) by walking the weights' running total
/// to `rand()·total` (the first point that reaches it with a positive weight).
fn seed(data: &[f64], d: usize, n: usize, k: usize, rng: &mut MatlabRng) -> Vec<f64> {
    let x = |i: usize| &data[i * d..(i + 1) * d];
    let mut centers = x(rng.index(n)).to_vec();
    let mut d2 = vec![f64::INFINITY; n];
    for c in 1..k {
        let last = &centers[(c - 1) * d..c * d];
        for (i, w) in d2.iter_mut().enumerate() {
            let s = sqdist(x(i), last);
            if s < *w {
                *w = s;
            }
        }
        let blocks: Vec<f64> = d2.chunks(SEED_BLOCK).map(block_sum).collect();
        let total: f64 = blocks.iter().sum();
        let pick = if total > 0.0 {
            let target = rng.rand() * total;
            // The block where the running total reaches the target, then its points.
            let (mut acc, mut b) = (0.0, 0);
            while b + 1 < blocks.len() && acc + blocks[b] < target {
                acc += blocks[b];
                b += 1;
            }
            let mut pick = n - 1;
            for (i, &w) in d2.iter().enumerate().skip(b * SEED_BLOCK) {
                acc += w;
                if acc >= target && w > 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            rng.index(n) // every point coincides with a centre already
        };
        centers.extend_from_slice(x(pick));
    }
    centers
}

/// The sum of a block of weights: four partial sums by index mod 4, then the tail.
fn block_sum(w: &[f64]) -> f64 {
    let quads = w.len() / 4 * 4;
    let mut acc = [0.0f64; 4];
    for (i, &v) in w[..quads].iter().enumerate() {
        acc[i % 4] += v;
    }
    let tail: f64 = w[quads..].iter().sum();
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail
}

/// The nearest centre of x (the first of equals).
fn nearest(x: &[f64], centers: &[f64], d: usize) -> usize {
    let (mut best, mut at) = (f64::INFINITY, 0);
    for (c, centre) in centers.chunks_exact(d).enumerate() {
        let s = sqdist(x, centre);
        if s < best {
            (best, at) = (s, c);
        }
    }
    at
}

/// Squared Euclidean distance, the coordinates summed in order.
fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (p, q) in a.iter().zip(b) {
        let e = p - q;
        s += e * e;
    }
    s
}

fn put(sums: &mut [f64], counts: &mut [usize], c: usize, x: &[f64]) {
    let d = x.len();
    for (s, v) in sums[c * d..(c + 1) * d].iter_mut().zip(x) {
        *s += v;
    }
    counts[c] += 1;
}

fn take(sums: &mut [f64], counts: &mut [usize], c: usize, x: &[f64]) {
    let d = x.len();
    for (s, v) in sums[c * d..(c + 1) * d].iter_mut().zip(x) {
        *s -= v;
    }
    counts[c] -= 1;
}
