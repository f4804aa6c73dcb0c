//! RBF centres by seeded k-means++ (SPEC §6.3): MATLAB `kmeans(data, M)` defaults — k-means++
//! seeding, squared Euclidean distance, batch (Lloyd) iterations, at most 100, one replicate,
//! an empty cluster re-seeded with the point farthest from its centroid.
//!
//! Two assignment steps give the same clustering: the straightforward one (every point against
//! every centre) and Hamerly's bounds (skip a point whose assigned centre is provably the
//! nearest). Hamerly is the default; `tests/kmeans_equivalence.rs` checks they agree.
//! Written here because the crates (linfa-clustering and others) bring ndarray and their own
//! RNG, and the pipeline needs the seeded MATLAB stream and bit-identical native/wasm results.

use crate::rng::MatlabRng;

/// Assignment strategy of the Lloyd iterations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Assignment {
    /// Every point against every centre.
    Naive,
    /// Hamerly (2010): one upper and one lower bound per point.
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
    let mut s = 0.0;
    for j in 0..a.len() {
        let e = a[j] - b[j];
        s += e * e;
    }
    s
}

/// Nearest and second-nearest centre (squared distances); the first minimum wins ties.
#[inline]
fn nearest_two(x: &[f64], centers: &[f64], d: usize) -> (usize, f64, f64) {
    let (mut best, mut b1, mut b2) = (0usize, f64::INFINITY, f64::INFINITY);
    for (j, c) in centers.chunks_exact(d).enumerate() {
        let s = sqdist(x, c);
        if s < b1 {
            b2 = b1;
            b1 = s;
            best = j;
        } else if s < b2 {
            b2 = s;
        }
    }
    (best, b1, b2)
}

/// k-means++ seeding: first centre uniform, then each with probability ∝ D².
fn seed_pp(data: &[f64], d: usize, k: usize, rng: &mut MatlabRng) -> Vec<f64> {
    let n = data.len() / d;
    let mut centers = Vec::with_capacity(k * d);
    let first = rng.index(n);
    centers.extend_from_slice(&data[first * d..(first + 1) * d]);
    let mut d2: Vec<f64> = data
        .chunks_exact(d)
        .map(|x| sqdist(x, &centers[..d]))
        .collect();
    for _ in 1..k {
        let total: f64 = d2.iter().sum();
        let pick = if total > 0.0 {
            let target = rng.rand() * total;
            let mut acc = 0.0;
            let mut pick = n - 1;
            for (i, &w) in d2.iter().enumerate() {
                acc += w;
                if acc >= target && w > 0.0 {
                    pick = i;
                    break;
                }
            }
            pick
        } else {
            rng.index(n) // all points coincide with a centre already
        };
        let c = data[pick * d..(pick + 1) * d].to_vec();
        for (x, w) in data.chunks_exact(d).zip(d2.iter_mut()) {
            *w = w.min(sqdist(x, &c));
        }
        centers.extend_from_slice(&c);
    }
    centers
}

/// Recomputes the centroids from the assignment; re-seeds empty clusters with the point
/// farthest from its centroid (MATLAB's 'singleton'). Returns how many were re-seeded.
fn update_centers(data: &[f64], d: usize, assign: &mut [usize], centers: &mut [f64]) -> usize {
    let k = centers.len() / d;
    let mut sums = vec![0.0; k * d];
    let mut counts = vec![0usize; k];
    for (x, &a) in data.chunks_exact(d).zip(assign.iter()) {
        counts[a] += 1;
        for j in 0..d {
            sums[a * d + j] += x[j];
        }
    }
    let mut reseeds = 0;
    for c in 0..k {
        if counts[c] > 0 {
            for j in 0..d {
                centers[c * d + j] = sums[c * d + j] / counts[c] as f64;
            }
        }
    }
    for c in 0..k {
        if counts[c] == 0 {
            // Farthest point from its own centroid, among clusters that can spare one.
            let mut far = None;
            let mut best = -1.0;
            for (i, x) in data.chunks_exact(d).enumerate() {
                let a = assign[i];
                if counts[a] < 2 {
                    continue;
                }
                let s = sqdist(x, &centers[a * d..(a + 1) * d]);
                if s > best {
                    best = s;
                    far = Some(i);
                }
            }
            let Some(i) = far else { continue };
            counts[assign[i]] -= 1;
            assign[i] = c;
            counts[c] = 1;
            centers[c * d..(c + 1) * d].copy_from_slice(&data[i * d..(i + 1) * d]);
            reseeds += 1;
        }
    }
    reseeds
}

/// Clusters `data` (row-major, n × d) into `cfg.k` centres.
pub fn kmeans(
    data: &[f64],
    d: usize,
    cfg: &KMeansConfig,
    rng: &mut MatlabRng,
) -> Result<KMeansResult, String> {
    if d == 0 || data.len() % d != 0 {
        return Err("k-means: data must have a positive number of columns".into());
    }
    let n = data.len() / d;
    if cfg.k == 0 {
        return Err("the number of observables M must be at least 1".into());
    }
    if cfg.k > n {
        return Err(format!(
            "M = {} observables need at least {} samples to cluster; there are {n}",
            cfg.k, cfg.k
        ));
    }
    let mut centers = seed_pp(data, d, cfg.k, rng);
    let mut assign = vec![usize::MAX; n];
    let mut reseeds = 0;
    let mut iterations = 0;
    let mut converged = false;
    match cfg.assignment {
        Assignment::Naive => {
            while iterations < cfg.max_iter {
                iterations += 1;
                let mut changed = false;
                for (i, x) in data.chunks_exact(d).enumerate() {
                    let (a, _, _) = nearest_two(x, &centers, d);
                    if assign[i] != a {
                        assign[i] = a;
                        changed = true;
                    }
                }
                if !changed {
                    converged = true;
                    break;
                }
                reseeds += update_centers(data, d, &mut assign, &mut centers);
            }
        }
        Assignment::Hamerly => {
            let k = cfg.k;
            let mut upper = vec![0.0; n];
            let mut lower = vec![0.0; n];
            let mut half_sep = vec![0.0; k];
            // Relative slack so that rounding in the bounds never skips a point whose nearest
            // centre is in doubt; such points get the exact search of the naive path.
            const SLACK: f64 = 1e-9;
            let mut first = true;
            while iterations < cfg.max_iter {
                iterations += 1;
                let mut changed = false;
                for (a, c) in centers.chunks_exact(d).enumerate() {
                    let mut m = f64::INFINITY;
                    for (b, c2) in centers.chunks_exact(d).enumerate() {
                        if a != b {
                            m = m.min(sqdist(c, c2));
                        }
                    }
                    half_sep[a] = 0.5 * m.sqrt();
                }
                for (i, x) in data.chunks_exact(d).enumerate() {
                    if !first {
                        let a = assign[i];
                        let m = half_sep[a].max(lower[i]);
                        if upper[i] * (1.0 + SLACK) < m {
                            continue;
                        }
                        upper[i] = sqdist(x, &centers[a * d..(a + 1) * d]).sqrt();
                        if upper[i] * (1.0 + SLACK) < m {
                            continue;
                        }
                    }
                    let (a, b1, b2) = nearest_two(x, &centers, d);
                    if assign[i] != a {
                        assign[i] = a;
                        changed = true;
                    }
                    upper[i] = b1.sqrt();
                    lower[i] = b2.sqrt();
                }
                first = false;
                if !changed {
                    converged = true;
                    break;
                }
                let old = centers.clone();
                let r = update_centers(data, d, &mut assign, &mut centers);
                reseeds += r;
                if r > 0 {
                    // A re-seeded cluster invalidates the bounds; search every point next time.
                    first = true;
                    continue;
                }
                let moved: Vec<f64> = old
                    .chunks_exact(d)
                    .zip(centers.chunks_exact(d))
                    .map(|(o, c)| sqdist(o, c).sqrt())
                    .collect();
                let (mut m1, mut m1_at, mut m2) = (0.0, usize::MAX, 0.0);
                for (j, &p) in moved.iter().enumerate() {
                    if p > m1 {
                        m2 = m1;
                        m1 = p;
                        m1_at = j;
                    } else if p > m2 {
                        m2 = p;
                    }
                }
                for i in 0..n {
                    let a = assign[i];
                    upper[i] += moved[a];
                    lower[i] -= if a == m1_at { m2 } else { m1 };
                }
            }
        }
    }
    Ok(KMeansResult {
        centers,
        d,
        iterations,
        converged,
        reseeds,
    })
}
