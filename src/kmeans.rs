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

/// Nearest and second-nearest centre (squared distances); the first minimum wins ties.
#[inline]
fn nearest_two<const D: usize>(x: &[f64], centers: &[f64], d: usize) -> (usize, f64, f64) {
    let (mut best, mut b1, mut b2) = (0usize, f64::INFINITY, f64::INFINITY);
    for (j, c) in centers.chunks_exact(d).enumerate() {
        let s = sqdist_n::<D>(x, c);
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

/// Per-point state of the Lloyd iterations: assigned centre, Hamerly's bounds (distances, not
/// squared) to the assigned and to the second-nearest centre, and the cumulative largest
/// centre drift when the lower bound was set (it is updated lazily, see `kmeans`).
#[derive(Clone, Copy)]
struct Point {
    a: u32,
    upper: f64,
    lower: f64,
    snap_max: f64,
}

const UNASSIGNED: u32 = u32::MAX;

/// Points per parallel chunk; sums are kept per chunk and combined in chunk order, so the
/// result does not depend on the number of threads.
const CHUNK: usize = 2048;

/// Per-chunk cluster sums (updated incrementally when a point changes cluster) and, per point,
/// the drift G at which its bounds may stop proving its assignment (a flat array: scanning it
/// is much cheaper than a priority queue).
#[derive(Clone)]
struct Chunk {
    sums: Vec<f64>,
    counts: Vec<usize>,
    expiry: Vec<f64>,
}

impl Chunk {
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

    /// Point `j` is looked at again once the global drift G exceeds `at` (at the latest next
    /// iteration when `at` is not above the current G).
    fn schedule(&mut self, j: usize, at: f64) {
        self.expiry[j] = at;
    }
}

/// Relative and absolute slack so that rounding in the bounds never skips a point whose
/// nearest centre is in doubt; such points get the exact search of the naive path.
const SLACK: f64 = 1e-9;
const SLACK_ABS: f64 = 1e-12;

/// Clusters `data` (row-major, n × d) into `cfg.k` centres.
///
/// Hamerly's bounds, updated lazily. A point is correctly assigned while its distance u to
/// its centre is below m = max(s_a, l), with s_a half the distance from its centre to the
/// nearest other one and l the lower bound on the second-nearest distance. Per iteration u
/// grows by at most the largest centre drift, and s_a and l shrink by at most as much, so the
/// gap m − u shrinks by at most 2·(largest drift). With G = Σ 2·(largest drift), a point whose gap at time t₀
/// was g is provably still correctly assigned while G − G(t₀) < g:  it is not touched
/// until then (a scan of one number per point). After the first iterations only a few percent
/// of the points are visited per iteration, which is what makes k-means on 50 000 samples
/// take milliseconds. The naive path visits every point; both give the same assignments.
pub fn kmeans(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
    // The RBF inputs are 4- or 5-dimensional: fix those at compile time.
    match d {
        4 => kmeans_n::<4>(data, d, cfg, rng),
        5 => kmeans_n::<5>(data, d, cfg, rng),
        _ => kmeans_n::<0>(data, d, cfg, rng),
    }
}

fn kmeans_n<const D: usize>(data: &[f64], d: usize, cfg: &KMeansConfig, rng: &mut MatlabRng) -> Result<KMeansResult, String> {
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
    let mut centers = seed_pp(data, d, k, rng);
    let mut pts = vec![Point { a: UNASSIGNED, upper: 0.0, lower: 0.0, snap_max: 0.0 }; n];
    let mut chunks = (0..n.div_ceil(CHUNK))
        .map(|c| Chunk { sums: vec![0.0; k * d], counts: vec![0; k], expiry: vec![0.0; CHUNK.min(n - c * CHUNK)] })
        .collect::<Vec<_>>();
    // Cumulative largest drift of any centre, and G = Σ 2·(largest drift).
    let (mut drift_max, mut g) = (0.0f64, 0.0f64);
    let mut half_sep = vec![0.0; k];
    let mut full_search = true;
    let (mut iterations, mut reseeds, mut converged) = (0, 0, false);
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
        let (centers_ref, half_ref) = (&centers, &half_sep);
        let changed: usize = crate::par::zip_chunks_mut(&mut pts, CHUNK, &mut chunks, |ci, chunk_pts, ch| {
            // Points that change cluster, applied to the sums in index order afterwards so that
            // the rounding of the sums does not depend on the visiting order.
            let mut moves: Vec<(u32, u32, u32)> = Vec::new();
            // Exact search for one point; refreshes its bounds and queue entry.
            let search = |j: usize, st: &mut Point, ch: &mut Chunk, moves: &mut Vec<(u32, u32, u32)>| {
                let i = ci * CHUNK + j;
                let x = &data[i * d..(i + 1) * d];
                let (a, b1, b2) = nearest_two::<D>(x, centers_ref, d);
                st.upper = b1.sqrt();
                st.lower = b2.sqrt();
                st.snap_max = drift_max;
                if st.a != a as u32 {
                    moves.push((j as u32, st.a, a as u32));
                    st.a = a as u32;
                }
                if hamerly {
                    let gap = half_ref[a].max(st.lower) - st.upper * (1.0 + SLACK) - SLACK_ABS;
                    ch.schedule(j, g + gap);
                }
            };
            let apply = |moves: &mut Vec<(u32, u32, u32)>, ch: &mut Chunk| {
                moves.sort_unstable();
                for &(j, from, to) in moves.iter() {
                    let i = ci * CHUNK + j as usize;
                    let x = &data[i * d..(i + 1) * d];
                    if from != UNASSIGNED {
                        ch.add(from as usize, x, -1.0);
                    }
                    ch.add(to as usize, x, 1.0);
                }
                moves.len()
            };
            if !hamerly || full_search {
                for (j, st) in chunk_pts.iter_mut().enumerate() {
                    search(j, st, ch, &mut moves);
                }
                return apply(&mut moves, ch);
            }
            for j in 0..chunk_pts.len() {
                // Strictly below: a point scheduled at the current G is due now.
                if g < ch.expiry[j] {
                    continue;
                }
                let st = &mut chunk_pts[j];
                let a = st.a as usize;
                // The lazy lower bound, brought up to date; the distance is recomputed exactly.
                let lower = st.lower - (drift_max - st.snap_max);
                let m = half_ref[a].max(lower);
                let i = ci * CHUNK + j;
                let x = &data[i * d..(i + 1) * d];
                let exact = sqdist_n::<D>(x, &centers_ref[a * d..(a + 1) * d]).sqrt();
                if exact * (1.0 + SLACK) + SLACK_ABS < m {
                    st.upper = exact;
                    st.lower = lower;
                    st.snap_max = drift_max;
                    ch.schedule(j, g + (m - exact * (1.0 + SLACK) - SLACK_ABS));
                    continue;
                }
                search(j, st, ch, &mut moves);
            }
            apply(&mut moves, ch)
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
        for ch in &chunks {
            for c in 0..k {
                counts[c] += ch.counts[c];
            }
            for (s, v) in sums.iter_mut().zip(&ch.sums) {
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
                chunks[i / CHUNK].add(a, x, -1.0);
                chunks[i / CHUNK].add(c, x, 1.0);
                counts[a] -= 1;
                counts[c] = 1;
                pts[i].a = c as u32;
                centers[c * d..(c + 1) * d].copy_from_slice(x);
                reseeds += 1;
                full_search = true; // the bounds no longer hold
            }
        }
        let mut m1 = 0.0f64;
        for (o, c) in old.chunks_exact(d).zip(centers.chunks_exact(d)) {
            m1 = m1.max(sqdist(o, c).sqrt());
        }
        drift_max += m1;
        g += 2.0 * m1;
    }
    Ok(KMeansResult { centers, d, iterations, converged, reseeds })
}
