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

/// Per-point state of the Lloyd iterations: assigned centre and Hamerly's bounds (distances,
/// not squared) to the assigned and to the second-nearest centre.
#[derive(Clone, Copy)]
struct Point {
    a: u32,
    upper: f64,
    lower: f64,
}

const UNASSIGNED: u32 = u32::MAX;

/// Points per parallel chunk; sums are kept per chunk and combined in chunk order, so the
/// result does not depend on the number of threads.
const CHUNK: usize = 2048;

/// Per-chunk cluster sums, updated incrementally when a point changes cluster.
#[derive(Clone)]
struct ChunkSums {
    sums: Vec<f64>,
    counts: Vec<usize>,
}

impl ChunkSums {
    fn add(&mut self, c: usize, x: &[f64], sign: f64) {
        let d = x.len();
        for j in 0..d {
            self.sums[c * d + j] += sign * x[j];
        }
        if sign > 0.0 {
            self.counts[c] += 1;
        } else {
            self.counts[c] -= 1;
        }
    }
}

/// Clusters `data` (row-major, n × d) into `cfg.k` centres.
pub fn kmeans(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
    if d == 0 || data.len() % d != 0 {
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
    let mut centers = seed_pp(data, d, k, rng);
    let mut pts = vec![Point { a: UNASSIGNED, upper: 0.0, lower: 0.0 }; n];
    let mut acc = vec![ChunkSums { sums: vec![0.0; k * d], counts: vec![0; k] }; n.div_ceil(CHUNK)];
    let mut moved = vec![0.0; k];
    let (mut m1, mut m1_at, mut m2) = (0.0, usize::MAX, 0.0);
    let mut half_sep = vec![0.0; k];
    let mut full_search = true;
    let (mut iterations, mut reseeds, mut converged) = (0, 0, false);
    // Relative slack so that rounding in the bounds never skips a point whose nearest centre
    // is in doubt; such points get the exact search of the naive path.
    const SLACK: f64 = 1e-9;
    while iterations < cfg.max_iter {
        iterations += 1;
        if hamerly {
            for (a, c) in centers.chunks_exact(d).enumerate() {
                let mut m = f64::INFINITY;
                for (b, c2) in centers.chunks_exact(d).enumerate() {
                    if a != b {
                        m = m.min(sqdist(c, c2));
                    }
                }
                half_sep[a] = 0.5 * m.sqrt();
            }
        }
        let (centers_ref, moved_ref, half_ref) = (&centers, &moved, &half_sep);
        let changed: usize = crate::par::zip_chunks_mut(&mut pts, CHUNK, &mut acc, |ci, chunk, sums| {
            let mut changed = 0;
            for (j, st) in chunk.iter_mut().enumerate() {
                let i = ci * CHUNK + j;
                let x = &data[i * d..(i + 1) * d];
                if hamerly && !full_search {
                    let a = st.a as usize;
                    st.upper += moved_ref[a];
                    st.lower -= if a == m1_at { m2 } else { m1 };
                    let m = half_ref[a].max(st.lower);
                    if st.upper * (1.0 + SLACK) < m {
                        continue;
                    }
                    st.upper = sqdist(x, &centers_ref[a * d..(a + 1) * d]).sqrt();
                    if st.upper * (1.0 + SLACK) < m {
                        continue;
                    }
                }
                let (a, b1, b2) = nearest_two(x, centers_ref, d);
                st.upper = b1.sqrt();
                st.lower = b2.sqrt();
                if st.a != a as u32 {
                    if st.a != UNASSIGNED {
                        sums.add(st.a as usize, x, -1.0);
                    }
                    sums.add(a, x, 1.0);
                    st.a = a as u32;
                    changed += 1;
                }
            }
            changed
        })
        .into_iter()
        .sum();
        if changed == 0 {
            converged = true;
            break;
        }
        let old = centers.clone();
        let mut counts = vec![0usize; k];
        let mut sums = vec![0.0; k * d];
        for a in &acc {
            for c in 0..k {
                counts[c] += a.counts[c];
            }
            for (s, v) in sums.iter_mut().zip(&a.sums) {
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
                for (i, x) in data.chunks_exact(d).enumerate() {
                    let a = pts[i].a as usize;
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
                let x = &data[i * d..(i + 1) * d];
                let a = pts[i].a as usize;
                acc[i / CHUNK].add(a, x, -1.0);
                acc[i / CHUNK].add(c, x, 1.0);
                counts[a] -= 1;
                counts[c] = 1;
                pts[i].a = c as u32;
                centers[c * d..(c + 1) * d].copy_from_slice(x);
                reseeds += 1;
                full_search = true; // the bounds no longer hold
            }
        }
        for (j, (o, c)) in old.chunks_exact(d).zip(centers.chunks_exact(d)).enumerate() {
            moved[j] = sqdist(o, c).sqrt();
        }
        (m1, m1_at, m2) = (0.0, usize::MAX, 0.0);
        for (j, &p) in moved.iter().enumerate() {
            if p > m1 {
                m2 = m1;
                m1 = p;
                m1_at = j;
            } else if p > m2 {
                m2 = p;
            }
        }
    }
    Ok(KMeansResult { centers, d, iterations, converged, reseeds })
}
