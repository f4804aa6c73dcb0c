//! What every build of the k-means shares: the per-chunk state of the Lloyd passes ([`Chunk`],
//! [`Pass`]), the scalar kernels (squared distances, the three nearest centres, the bounds of a
//! freshly searched point) and the seeding's weight update. The passes (`bounds.rs`,
//! `seeding.rs`) and the vector builds (`simd/`, `coarse.rs`) build on this file; it depends on
//! none of them.

use crate::isa::Isa;

#[inline]
pub(super) fn sqdist(a: &[f64], b: &[f64]) -> f64 {
    sqdist_n::<0>(a, b)
}

/// Squared distance with the dimension fixed at compile time (D > 0) so the loop unrolls;
/// D = 0 takes the slices' length.
#[inline(always)]
pub(super) fn sqdist_n<const D: usize>(a: &[f64], b: &[f64]) -> f64 {
    let n = if D == 0 { a.len() } else { D };
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = 0.0;
    for j in 0..n {
        let e = a[j] - b[j];
        s += e * e;
    }
    s
}

/// The three nearest centres of x: (nearest, second nearest, the three smallest squared
/// distances). The first minimum wins ties, as in a plain scan; with fewer centres the missing
/// distances are infinite. (Branches: after the first few centres they are well predicted,
/// which measured faster than selects.)
#[inline(always)]
pub(super) fn nearest_three<const D: usize>(x: &[f64], centers: &[f64], d: usize) -> (usize, usize, f64, f64, f64) {
    let (mut i1, mut i2) = (0usize, 0usize);
    let (mut b1, mut b2, mut b3) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
    let d = if D == 0 { d } else { D };
    for (j, c) in centers.chunks_exact(d).enumerate() {
        let s = sqdist_n::<D>(x, c);
        if s < b3 {
            if s < b2 {
                b3 = b2;
                if s < b1 {
                    (b2, i2, b1, i1) = (b1, i1, s, j);
                } else {
                    (b2, i2) = (s, j);
                }
            } else {
                b3 = s;
            }
        }
    }
    (i1, i2, b1, b2, b3)
}

/// Lanes of [`nearest_three_x`]: points searched together (two AVX2 vectors, four wasm ones:
/// independent chains, so the compare-and-blend latency overlaps).
pub(super) const LANES: usize = 8;

/// The exact search's result for a group of points, lane by lane: nearest centre a, second
/// nearest b (as f64), the inflated distance u to a, and the distances l2 to b and l3 to the
/// third nearest.
pub(super) struct Found {
    pub(super) a: [f64; LANES],
    pub(super) b: [f64; LANES],
    pub(super) u: [f64; LANES],
    pub(super) l2: [f64; LANES],
    pub(super) l3: [f64; LANES],
}

/// The inflated upper bound on a point's distance to its centre, from the squared distance.
#[inline(always)]
pub(super) fn upper(b1: f64) -> f64 {
    b1.sqrt() * (1.0 + SLACK) + SLACK_ABS
}

/// How often the packed wasm search left the nearest centre in doubt (tests only).
#[cfg(all(test, any(target_arch = "x86_64", all(target_arch = "wasm32", target_feature = "simd128"))))]
pub(crate) static PACKED_TIES: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

pub(super) const UNASSIGNED: u32 = u32::MAX;

/// Points per chunk. Cluster sums are kept per chunk (updated incrementally when a point
/// changes cluster, in index order) and combined in chunk order, so the result does not depend
/// on the number of threads or on which points the bounds let the iteration skip.
pub(super) const CHUNK: usize = 2048;

/// One chunk of points: the cluster sums of its points and, per point (structure of arrays),
/// its centre a, the centre b that was second nearest at its last search, and the two clock
/// readings at which its bounds may stop proving the assignment (see [`kmeans`]).
#[derive(Clone)]
pub(super) struct Chunk {
    pub(super) sums: Vec<f64>,
    pub(super) counts: Vec<usize>,
    pub(super) assign: Vec<u32>,
    pub(super) second: Vec<u32>,
    /// a·16 + b (each mod 16), kept with `assign` and `second`: for k ≤ 16 the wasm scans
    /// read one byte a point and a [`PairDrifts`] entry instead of two indices and two drifts.
    pub(super) pair: Vec<u8>,
    /// Due when D_a + D_b reaches it (a against b).
    pub(super) due_ab: Vec<f64>,
    /// Due when D_a + D_max reaches it (a against every other centre).
    pub(super) due_rest: Vec<f64>,
    /// Lower bound on the third-nearest distance plus D_max at the time it was set (read by the
    /// scalar recheck only: the batched searches of d = 4, 5 do not keep it).
    pub(super) l3_ref: Vec<f64>,
    /// The points whose wake time is within the current horizon: when 2·D_max may first reach
    /// the point's expiry (a coarse bound: any expiry clock advances by at most 2·(largest
    /// drift) per iteration). The wake times are computed at each rebuild and not kept.
    pub(super) cand: Vec<u32>,
    /// Scratch: the points due this iteration, and the moves (index, from, to).
    pub(super) due: Vec<u32>,
    /// Scratch: the points that need the exact search this pass, in index order.
    pub(super) pending: Vec<u32>,
    pub(super) moves: Vec<(u32, u32, u32)>,
}

impl Chunk {
    #[cfg(test)]
    pub(super) fn new(len: usize, k: usize, d: usize) -> Chunk {
        Self::try_new(len, k, d).unwrap_or_else(|e| panic!("{e}"))
    }

    /// A chunk of `len` points with every list at its largest size already (so that the memory
    /// is claimed, and checked, once: [`bytes`]); an error where it is not there.
    pub(super) fn try_new(len: usize, k: usize, d: usize) -> Result<Chunk, String> {
        use crate::memory::{try_filled, try_vec};
        let what = "the k-means";
        Ok(Chunk {
            sums: try_filled(k * d, 0.0, what)?,
            counts: try_filled(k, 0, what)?,
            assign: try_filled(len, UNASSIGNED, what)?,
            second: try_filled(len, 0, what)?,
            pair: try_filled(len, 0, what)?,
            due_ab: try_filled(len, 0.0, what)?,
            due_rest: try_filled(len, 0.0, what)?,
            l3_ref: try_filled(len, 0.0, what)?,
            cand: try_vec(len, what)?,
            due: try_vec(len, what)?,
            pending: try_vec(len, what)?,
            moves: try_vec(len, what)?,
        })
    }

    pub(super) fn add(&mut self, c: usize, x: &[f64], sign: f64) {
        self.add_n::<0>(c, x, sign);
    }

    /// [`add`](Self::add) with the dimension fixed at compile time (D > 0; 0: x's length), for
    /// the moves of every pass.
    #[inline(always)]
    pub(super) fn add_n<const D: usize>(&mut self, c: usize, x: &[f64], sign: f64) {
        let d = if D == 0 { x.len() } else { D };
        let (s, x) = (&mut self.sums[c * d..(c + 1) * d], &x[..d]);
        for j in 0..d {
            s[j] += sign * x[j];
        }
        if sign > 0.0 {
            self.counts[c] += 1;
        } else {
            self.counts[c] -= 1;
        }
    }
}

/// Candidates above which a chunk's list becomes every point: the dense due scan reads the
/// arrays in order (no indirection), which costs less than skipping a quarter of them. The
/// points added are provably not due, so the due points are the same.
pub(super) const DENSE_FRACTION: f64 = 0.75;

/// Replaces a chunk's candidate list by 0, 1, …, len − 1 when it holds most points.
pub(super) fn densify(ch: &mut Chunk) {
    let len = ch.assign.len();
    if ch.cand.len() < len && ch.cand.len() as f64 > DENSE_FRACTION * len as f64 {
        ch.cand.clear();
        ch.cand.extend(0..len as u32);
    }
}

/// The low bits the packed searches give a centre's index in each distance, for k centres.
#[inline(always)]
pub(super) fn index_bits(k: usize) -> u32 {
    (usize::BITS - k.saturating_sub(1).leading_zeros()).max(1)
}

/// The byte of [`Chunk::pair`] for centre a and second centre b.
#[inline(always)]
pub(super) fn pack_pair(a: u32, b: u32) -> u8 {
    (((a & 15) << 4) | (b & 15)) as u8
}

/// Per pass, for k ≤ 16: entry a·16 + b holds [D_a + D_b, D_a + D_max], the two sums a due
/// test compares with a point's two thresholds, added as the scans add them (the same bits).
/// One table for all chunks; entries of centres ≥ k are never read.
pub(super) struct PairDrifts(pub(super) [[f64; 2]; 256]);

impl PairDrifts {
    pub(super) fn new(drift: &[f64], drift_max: f64) -> Option<Box<PairDrifts>> {
        (drift.len() <= 16).then(|| {
            let mut t = Box::new(PairDrifts([[0.0; 2]; 256]));
            for (a, &da) in drift.iter().enumerate() {
                for (b, &db) in drift.iter().enumerate() {
                    t.0[(a << 4) | b] = [da + db, da + drift_max];
                }
            }
            t
        })
    }
}

/// What every chunk reads during one assignment pass.
pub(super) struct Pass<'a> {
    pub(super) data: &'a [f64],
    pub(super) d: usize,
    pub(super) centers: &'a [f64],
    /// D_c: cumulative drift of centre c.
    pub(super) drift: &'a [f64],
    /// D_max: cumulative largest drift of any centre.
    pub(super) drift_max: f64,
    /// The drift sums by centre pair (k ≤ 16), for the wasm scans.
    pub(super) pairs: Option<&'a PairDrifts>,
    /// Every point gets the exact search (the first pass, and the pass after a re-seed).
    pub(super) full: bool,
    /// Some(h): rebuild the candidate lists with the points whose `wake` is at most h.
    pub(super) rebuild: Option<f64>,
    /// Which build of the pass runs (see [`Isa`]).
    pub(super) isa: Isa,
    /// The centres in f32 for the coarse search (wasm simd128 and AVX2, d = 4, 5).
    pub(super) coarse: Option<&'a Coarse>,
}

/// Absolute slack of the coarse wake times (the clocks' rounding is ~1e-13 at most).
pub(super) const WAKE_SLACK: f64 = 1e-9;

/// Relative and absolute slack so that rounding in the bounds never skips a point whose
/// nearest centre is in doubt; such points get the exact search (`reference.rs` says what it finds).
pub(super) const SLACK: f64 = 1e-9;
pub(super) const SLACK_ABS: f64 = 1e-12;

impl Pass<'_> {
    #[inline(always)]
    pub(super) fn point(&self, i: usize) -> &[f64] {
        &self.data[i * self.d..(i + 1) * self.d]
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn schedule(&self, ch: &mut Chunk, j: usize, a: usize, b: usize, u: f64, l2: f64, l3: f64) {
        ch.due_ab[j] = (self.drift[a] + self.drift[b]) + (l2 - u);
        ch.due_rest[j] = (self.drift[a] + self.drift_max) + (l3 - u);
    }

    /// Exact search for point j of a chunk starting at `base`: fresh bounds; records a move.
    #[inline(always)]
    pub(super) fn search<const D: usize>(&self, base: usize, j: usize, ch: &mut Chunk) {
        let (a, b, b1, b2, b3) = nearest_three::<D>(self.point(base + j), self.centers, self.d);
        self.settle(j, a, b, upper(b1), b2.sqrt(), b3.sqrt(), ch);
    }

    /// Fresh bounds for point j from its nearest centre a (inflated distance u), the second
    /// nearest b (distance l2) and the third-nearest distance l3; records a move.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn settle(&self, j: usize, a: usize, b: usize, u: f64, l2: f64, l3: f64, ch: &mut Chunk) {
        self.schedule(ch, j, a, b, u, l2, l3);
        ch.second[j] = b as u32;
        ch.pair[j] = pack_pair(a as u32, b as u32);
        ch.l3_ref[j] = l3 + self.drift_max;
        let old = ch.assign[j];
        if old != a as u32 {
            ch.moves.push((j as u32, old, a as u32));
            ch.assign[j] = a as u32;
        }
    }
}

/// What one pass's coarse searches read (`coarse.rs`): the centres in f32 and the largest
/// squared norm of a centre (rounded up). The points are read from the f64 data and rounded as
/// they are loaded (an f32 copy would be one more cache miss a due point: its f64 row is read
/// again anyway when it moves).
pub(super) struct Coarse {
    pub(super) centers: Vec<f32>,
    pub(super) nc_max: f64,
    /// Index bits packed into each distance (k ≤ 256).
    pub(super) bits: u32,
}

/// The smaller of a and b (a when equal), for operands that are never NaN. `f64::min` is a
/// libm call in wasm (its NaN rules differ from `f64.min`'s); this is one select there and
/// one `minsd` natively.
#[inline(always)]
pub(super) fn min2(a: f64, b: f64) -> f64 {
    if b < a { b } else { a }
}

/// Points per parallel task of the seeding's distance update.
pub(super) const SEED_CHUNK: usize = 16384;
/// Points per partial sum of the seeding's D² weights (a multiple of 4, dividing SEED_CHUNK).
pub(super) const SEED_BLOCK: usize = 1024;

/// [`seed_update`] on the weights `w` of the points `rows`.
#[inline(always)]
pub(super) fn seed_chunk<const D: usize>(rows: &[f64], d: usize, c: &[f64], w: &mut [f64]) -> Vec<f64> {
    let d = if D == 0 { d } else { D };
    for (wi, x) in w.iter_mut().zip(rows.chunks_exact(d)) {
        *wi = min2(*wi, sqdist_n::<D>(x, c));
    }
    w.chunks(SEED_BLOCK).map(block_sum).collect::<Vec<f64>>()
}

/// The sum of a block of weights: four partial sums by index mod 4, then the tail.
#[inline(always)]
pub(super) fn block_sum(w: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let quads = w.chunks_exact(4);
    let tail: f64 = quads.remainder().iter().sum();
    for q in quads {
        for l in 0..4 {
            acc[l] += q[l];
        }
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + tail
}
