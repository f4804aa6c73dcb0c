//! The bounded assignment pass of the Lloyd iterations: which points can have changed cluster,
//! and the exact search of those that may have.
//!
//! Bounds in the spirit of Hamerly and Elkan, kept lazily. At its last exact search a point
//! had distance u to its centre a, l₂ to the second-nearest centre b and l₃ to the third.
//! Since then each centre c has drifted by at most ΔD_c (D_c: the centre's cumulative drift)
//! and every centre by at most ΔD_max. So its distance to a is at most u + ΔD_a, to b at
//! least l₂ − ΔD_b, to any other centre at least l₃ − ΔD_max: a is still the nearest while
//! ΔD_a + ΔD_b < l₂ − u and ΔD_a + ΔD_max < l₃ − u. Each point stores the two clock readings
//! at which that may stop; a pass compares them (no arithmetic per skipped point). A due point
//! gets its distances to a and b recomputed exactly; only if that does not settle it are all
//! centres searched. A pass need not even look at most points: any clock advances by at most
//! 2·ΔD_max, so a point whose slack was s when 2·D_max read G cannot be due before 2·D_max
//! reaches G + s (its `wake`). Each chunk keeps the list of points that wake before a horizon
//! a few iterations ahead (rebuilt, with fresh wake times, when 2·D_max passes it) and checks
//! only those. Every point the bounds let through is searched exactly, so the assignments, the
//! moves and hence the cluster sums are those of the plain search ([`super::reference`]).
//!
//! This file is the portable build; [`super::simd`] holds the vector builds of its steps (the
//! exact search, the candidate rebuild, the due scan), chosen by [`Isa`], and [`super::coarse`]
//! the f32 screening of the exact search.

use super::coarse;
use super::kernels::*;
use super::simd;
use crate::isa::Isa;
#[cfg(test)]
use crate::rng::MatlabRng;

/// [`nearest_three`] for `LANES` points at once (`xs[j][l]`: coordinate j of lane l's point),
/// then the bounds of [`Pass::settle`]: each centre's distance to all lanes in one vector, and
/// branch-free updates of the three smallest (selects instead of the scalar version's
/// branches, which mispredict on a fresh point). Per lane the same arithmetic in the same
/// order and the same comparisons as the scalar search, so the same result bit for bit. AVX2
/// or wasm simd128 where available (LLVM does not vectorise the select chains by itself),
/// otherwise lane by lane.
#[inline(always)]
pub(super) fn nearest_three_x<const D: usize>(xs: &[[f64; LANES]; 5], centers: &[f64], d: usize, isa: Isa) -> Found {
    match isa {
        // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them
        // (AVX-512 implies AVX2).
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Avx512 => return unsafe { simd::avx2::nearest_three_avx2::<D>(xs, centers, d) },
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        Isa::Simd128 => return simd::wasm::nearest_three_wasm::<D>(xs, centers, d),
        _ => {}
    }
    let mut f = Found { a: [0.0; LANES], b: [0.0; LANES], u: [0.0; LANES], l2: [0.0; LANES], l3: [0.0; LANES] };
    for l in 0..LANES {
        let (a, b, b1, b2, b3) = nearest_three::<D>(&[xs[0][l], xs[1][l], xs[2][l], xs[3][l], xs[4][l]][..d], centers, d);
        (f.a[l], f.b[l], f.u[l], f.l2[l], f.l3[l]) = (a as f64, b as f64, upper(b1), b2.sqrt(), b3.sqrt());
    }
    f
}

/// Candidates below which a pass runs on one thread.
pub(super) const LIGHT_PASS: usize = 12_000;

/// The candidate horizon, in multiples of the last iteration's advance of 2·D_max.
pub(super) const HORIZON: f64 = 8.0;

impl Pass<'_> {
    /// The exact searches of the points in `ch.pending`, `LANES` at a time (a short last group
    /// repeats its last point); bookkeeping in index order, as [`search`](Self::search).
    #[inline(always)]
    pub(super) fn search_pending<const D: usize>(&self, base: usize, ch: &mut Chunk) {
        #[cfg(target_arch = "x86_64")]
        if D == 4 || D == 5 {
            match self.isa {
                // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
                Isa::Avx512 => return unsafe { simd::avx512::search_avx512::<D>(self, base, ch) },
                Isa::Avx2 => {
                    return match self.coarse {
                        Some(co) => unsafe { coarse::search_avx2::<D>(self, co, base, ch) },
                        None => unsafe { simd::avx2::search_avx2::<D>(self, base, ch) },
                    };
                }
                _ => {}
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if (D == 4 || D == 5) && self.isa == Isa::Simd128 {
            if let Some(co) = self.coarse {
                return coarse::search_wasm::<D>(self, co, base, ch);
            }
            return simd::wasm::search_wasm::<D>(self, base, ch);
        }
        if let (Some(co), true) = (self.coarse, D == 4 || D == 5) {
            return coarse::search_scalar::<D>(self, co, base, ch);
        }
        let pending = std::mem::take(&mut ch.pending);
        let d = self.d;
        for group in pending.chunks(LANES) {
            let mut xs = [[0.0f64; LANES]; 5];
            for l in 0..LANES {
                let x = self.point(base + group[l.min(group.len() - 1)] as usize);
                for j in 0..d.min(5) {
                    xs[j][l] = x[j];
                }
            }
            let f = nearest_three_x::<D>(&xs, self.centers, d, self.isa);
            for (l, &j) in group.iter().enumerate() {
                self.settle(j as usize, f.a[l] as usize, f.b[l] as usize, f.u[l], f.l2[l], f.l3[l], ch);
            }
        }
        ch.pending = pending;
        ch.pending.clear();
    }

    /// Fresh coarse wake times from the exact expiry slack of every point of the chunk, and the
    /// candidate list: the points that wake at or before the horizon h, in index order. In the
    /// same pass the due points into `ch.due[..n]` (what [`collect_due`](Self::collect_due)
    /// gives on the new list: every due point wakes before the clock, hence before h); returns
    /// n. One pass over the chunk instead of two.
    #[inline(always)]
    pub(super) fn rebuild_candidates(&self, ch: &mut Chunk, h: f64) -> usize {
        let len = ch.assign.len();
        ch.cand.resize(len, 0);
        ch.due.resize(len, 0);
        let done = |ch: &mut Chunk, (n, nd): (usize, usize)| {
            ch.cand.truncate(n);
            densify(ch);
            nd
        };
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx512 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` only where the CPU has it.
            let counts = unsafe { simd::avx512::rebuild_avx512(self, ch, h) };
            return done(ch, counts);
        }
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx2` only where the CPU has it.
            let counts = unsafe { simd::avx2::rebuild_avx2(self, ch, h) };
            return done(ch, counts);
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 && len > 0 {
            if let Some(counts) = simd::wasm::rebuild_wasm(self, ch, h) {
                return done(ch, counts);
            }
        }
        let (drift, drift_max, g) = (self.drift, self.drift_max, 2.0 * self.drift_max);
        let (mut n, mut nd) = (0, 0);
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        let (cand, due) = (&mut ch.cand[..len], &mut ch.due[..len]);
        if let Some(t) = self.pairs {
            // The same sums from the pair table: one byte a point instead of two indices.
            for (j, ((&p, &dab), &drs)) in ch.pair[..len].iter().zip(due_ab).zip(due_rest).enumerate() {
                let [sab, srs] = t.0[p as usize];
                let w = g + min2(dab - sab, drs - srs) - WAKE_SLACK;
                cand[n.min(len - 1)] = j as u32;
                n += usize::from(w <= h);
                due[nd.min(len - 1)] = j as u32;
                nd += usize::from((sab >= dab) | (srs >= drs));
            }
            return done(ch, (n, nd));
        }
        for j in 0..len {
            let (da, db) = (drift[assign[j] as usize], drift[second[j] as usize]);
            let slack = min2(due_ab[j] - (da + db), due_rest[j] - (da + drift_max));
            let w = g + slack - WAKE_SLACK;
            cand[n.min(len - 1)] = j as u32;
            n += usize::from(w <= h);
            due[nd.min(len - 1)] = j as u32;
            nd += usize::from((da + db >= due_ab[j]) | (da + drift_max >= due_rest[j]));
        }
        done(ch, (n, nd))
    }

    /// The candidates whose bounds may have expired, in index order, into `ch.due[..n]`;
    /// returns n. Collected without branches.
    #[inline(always)]
    pub(super) fn collect_due(&self, ch: &mut Chunk) -> usize {
        let len = ch.assign.len();
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx512 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` only where the CPU has it.
            return unsafe { simd::avx512::collect_due_avx512(self, ch) };
        }
        #[cfg(target_arch = "x86_64")]
        if self.isa == Isa::Avx2 {
            // SAFETY: `kmeans_isa` admits `Isa::Avx2` only where the CPU has it.
            return unsafe { simd::avx2::collect_due_avx2(self, ch) };
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 && ch.cand.len() == len && len > 0 {
            if let Some(n) = simd::wasm::collect_dense_wasm(self, ch) {
                return n;
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        if self.isa == Isa::Simd128 {
            if let Some(t) = self.pairs {
                return simd::wasm::collect_sparse_pairs_wasm(t, ch);
            }
        }
        let mut n_due = 0;
        let (drift, drift_max) = (self.drift, self.drift_max);
        let due = &mut ch.due[..len];
        let (assign, second, due_ab, due_rest) = (&ch.assign[..len], &ch.second[..len], &ch.due_ab[..len], &ch.due_rest[..len]);
        if ch.cand.len() == len && len > 0 {
            // Every point a candidate (the candidates are 0, 1, …, len − 1): one sequential pass,
            // and for k ≤ 64 the drifts from a 64-entry table (a masked index needs no bounds
            // check; the mask changes nothing since every centre index is below k).
            let mut table = [0.0f64; 64];
            let small = drift.len() <= 64;
            if small {
                table[..drift.len()].copy_from_slice(drift);
            }
            for (j, (((&a, &b), &dab), &drs)) in assign.iter().zip(second).zip(due_ab).zip(due_rest).enumerate() {
                let (da, db) = if small { (table[(a & 63) as usize], table[(b & 63) as usize]) } else { (drift[a as usize], drift[b as usize]) };
                due[n_due.min(len - 1)] = j as u32;
                n_due += usize::from((da + db >= dab) | (da + drift_max >= drs));
            }
            return n_due;
        }
        if let Some(t) = self.pairs {
            let pair = &ch.pair[..len];
            for &j in &ch.cand {
                let j = j as usize;
                let [sab, srs] = t.0[pair[j] as usize];
                due[n_due.min(len - 1)] = j as u32;
                n_due += usize::from((sab >= due_ab[j]) | (srs >= due_rest[j]));
            }
            return n_due;
        }
        for &j in &ch.cand {
            let j = j as usize;
            let (da, db) = (drift[assign[j] as usize], drift[second[j] as usize]);
            due[n_due.min(len - 1)] = j as u32;
            n_due += usize::from((da + db >= due_ab[j]) | (da + drift_max >= due_rest[j]));
        }
        n_due
    }

    /// One assignment pass over a chunk; returns how many of its points changed cluster. Uses
    /// the build `isa` names; all builds give the same bits (nothing is
    /// fused or reassociated; tested).
    pub(super) fn run<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        match self.isa {
            // SAFETY: `kmeans_isa` admits `Isa::Avx512` / `Isa::Avx2` only where the CPU has them.
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { self.run_avx512::<D>(ci, ch) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { self.run_avx2::<D>(ci, ch) },
            _ => self.run_body::<D>(ci, ch),
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn run_avx2<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        self.run_body::<D>(ci, ch)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,avx512f,avx512vl")]
    pub(super) unsafe fn run_avx512<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        self.run_body::<D>(ci, ch)
    }

    #[inline(always)]
    pub(super) fn run_body<const D: usize>(&self, ci: usize, ch: &mut Chunk) -> usize {
        let base = ci * CHUNK;
        let len = ch.assign.len();
        let d = self.d;
        ch.moves.clear();
        ch.pending.clear();
        // The batched search needs the coordinates in 5 lanes' arrays: only for d ≤ 5 (the RBF
        // inputs); other dimensions take the scalar search.
        let batch = d <= 5;
        if self.full && batch {
            ch.pending.extend(0..len as u32);
            self.search_pending::<D>(base, ch);
        } else if self.full {
            for j in 0..len {
                self.search::<D>(base, j, ch);
            }
        } else {
            // Candidates: the points that may be due before the horizon (all others provably
            // are not); then, among them, the points whose bounds may have expired. Both
            // collected without branches.
            ch.due.resize(len, 0);
            let n_due = match self.rebuild {
                Some(h) => self.rebuild_candidates(ch, h),
                None => self.collect_due(ch),
            };
            if batch {
                ch.pending.extend_from_slice(&ch.due[..n_due]);
            } else {
            for t in 0..n_due {
                let j = ch.due[t] as usize;
                let (a, b) = (ch.assign[j] as usize, ch.second[j] as usize);
                let x = self.point(base + j);
                let u = upper(sqdist_n::<D>(x, &self.centers[a * d..(a + 1) * d]));
                let l2 = sqdist_n::<D>(x, &self.centers[b * d..(b + 1) * d]).sqrt();
                let l3 = ch.l3_ref[j] - self.drift_max;
                if u < l2 && (l3 - u) > 0.5 * (l2 - u) {
                    self.schedule(ch, j, a, b, u, l2, l3);
                } else {
                    self.search::<D>(base, j, ch);
                }
            }
            }
            if batch {
                self.search_pending::<D>(base, ch);
            }
        }
        // Moves are in index order: the sums' rounding does not depend on what was skipped.
        let moves = std::mem::take(&mut ch.moves);
        for &(j, from, to) in &moves {
            let x = self.point(base + j as usize);
            if from != UNASSIGNED {
                ch.add_n::<D>(from as usize, x, -1.0);
            }
            ch.add_n::<D>(to as usize, x, 1.0);
        }
        ch.moves = moves;
        ch.moves.len()
    }
}

/// The candidate rebuild and the due scan of build `isa` against their definitions, on chunks
/// of random bounds with k centres: dense (every point a candidate, as `densify` makes them)
/// and sparse candidate lists, chunk lengths that are not a multiple of the vector widths,
/// and ties with the thresholds (a bound exactly reached). Used natively and in wasm.
#[cfg(test)]
pub(crate) fn check_scans(isa: Isa) -> Result<(), String> {
    let mut rng = MatlabRng::new(11);
    for (k, len) in [(9, 2048), (9, 1001), (16, 777), (17, 640), (2, 3), (50, 1500), (64, 900), (65, 700)] {
        let drift: Vec<f64> = (0..k).map(|_| rng.uniform(0.0, 1.0)).collect();
        let drift_max = 0.7;
        let mut ch = Chunk::new(len, k, 4);
        for j in 0..len {
            let (a, b) = ((rng.rand() * k as f64) as usize % k, (rng.rand() * k as f64) as usize % k);
            ch.assign[j] = a as u32;
            ch.second[j] = b as u32;
            ch.pair[j] = pack_pair(a as u32, b as u32);
            ch.due_ab[j] = drift[a] + drift[b] + rng.uniform(-0.5, 0.5);
            ch.due_rest[j] = drift[a] + drift_max + rng.uniform(-0.5, 0.5);
            if j % 7 == 0 {
                ch.due_ab[j] = drift[a] + drift[b]; // reached exactly: due
            }
        }
        let pairs = PairDrifts::new(&drift, drift_max);
        let pass = Pass { data: &[], d: 4, centers: &[], drift: &drift, drift_max, pairs: pairs.as_deref(), full: false, rebuild: None, isa, coarse: None };
        let g = 2.0 * drift_max;
        let wake: Vec<f64> = (0..len)
            .map(|j| {
                let da = drift[ch.assign[j] as usize];
                g + min2(ch.due_ab[j] - (da + drift[ch.second[j] as usize]), ch.due_rest[j] - (da + drift_max)) - WAKE_SLACK
            })
            .collect();
        // The horizon is one point's wake time, at or after the clock as in `kmeans`: a point
        // exactly at it is a candidate.
        let later: Vec<f64> = wake.iter().copied().filter(|&w| w >= g).collect();
        let h = if later.len() > 2 { later[later.len() / 3] } else { g + 0.1 };
        let is_due = |ch: &Chunk, j: usize| {
            let (da, db) = (drift[ch.assign[j] as usize], drift[ch.second[j] as usize]);
            da + db >= ch.due_ab[j] || da + drift_max >= ch.due_rest[j]
        };
        let n = pass.rebuild_candidates(&mut ch, h);
        let mut expect: Vec<u32> = (0..len as u32).filter(|&j| wake[j as usize] <= h).collect();
        if expect.len() as f64 > DENSE_FRACTION * len as f64 {
            expect = (0..len as u32).collect();
        }
        if ch.cand != expect {
            return Err(format!("{isa:?}, k = {k}, len = {len}: candidate rebuild differs"));
        }
        let expect_due: Vec<u32> = (0..len as u32).filter(|&j| is_due(&ch, j as usize)).collect();
        if ch.due[..n] != expect_due[..] {
            return Err(format!("{isa:?}, k = {k}, len = {len}: the rebuild's due points differ"));
        }
        if !expect_due.iter().all(|j| ch.cand.contains(j)) {
            return Err(format!("{isa:?}, k = {k}, len = {len}: a due point is not a candidate"));
        }
        for cand in [(0..len as u32).collect::<Vec<_>>(), (0..len as u32).filter(|j| j % 3 != 1).collect()] {
            ch.cand = cand;
            ch.due.resize(len, 0);
            let n = pass.collect_due(&mut ch);
            let expect: Vec<u32> = ch.cand.iter().copied().filter(|&j| is_due(&ch, j as usize)).collect();
            if ch.due[..n] != expect[..] {
                return Err(format!("{isa:?}, k = {k}, len = {len}, {} candidates: due scan differs", ch.cand.len()));
            }
        }
    }
    Ok(())
}

/// The exact search of build `isa` where two centres' squared distances differ by an ulp or
/// two (equal once the packed search drops its index bits) and the later centre is the
/// nearer: the plain search's centre (`reference.rs`), and bounds that hold. Used natively and in wasm.
#[cfg(test)]
pub(crate) fn check_near_ties(isa: Isa) -> Result<(), String> {
    // 1.5² = 2.25 exactly; the next double above 1.5 squares to 2.25 plus an ulp or two.
    let above = f64::from_bits(1.5f64.to_bits() + 1);
    // Distances that overflow to inf beside a finite one (the nearest, centre 1), and every
    // distance inf (the plain search keeps centre 0).
    for (near, want) in [(1e200, 1u32), (-1e100, 0)] {
        let centers = [0.0, 0.0, 0.0, 0.0, near, 0.0, 0.0, 0.0, -1e200, 0.0, 0.0, 0.0];
        let data: Vec<f64> = (0..3).flat_map(|_| [1e200, 0.0, 0.0, 0.0]).collect();
        let drift = [0.0; 3];
        let pass = Pass { data: &data, d: 4, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, isa, coarse: None };
        let mut ch = Chunk::new(3, 3, 4);
        ch.pending.extend([0u32, 1, 2]);
        pass.search_pending::<4>(0, &mut ch);
        if ch.assign != [want; 3] {
            return Err(format!("{isa:?}: overflowed distances gave centres {:?} (want {want})", ch.assign));
        }
    }
    if coarse::in_range(&[1e200, 0.0, 0.0, 0.0]) || super::kernels::Coarse::new(&[1e200, 0.0, 0.0, 0.0], 4).is_some() {
        return Err("the coarse search took a coordinate of 1e200".into());
    }
    // Exact and coarse (f32 values that cannot tell the two apart: the exact search decides).
    for (c0, c1, want, with_coarse) in [(above, 1.5, 1u32, false), (1.5, above, 0, false), (above, 1.5, 1, true), (1.5, above, 0, true)] {
        let centers = [c0, 0.0, 0.0, 0.0, c1, 0.0, 0.0, 0.0, 9.0, 9.0, 9.0, 9.0];
        let data = vec![0.0; 4 * 3];
        let drift = [0.0; 3];
        let co = super::kernels::Coarse::new(&centers, 4).expect("in range");
        let coarse = with_coarse.then_some(&co);
        let pass = Pass { data: &data, d: 4, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, isa, coarse };
        let mut ch = Chunk::new(3, 3, 4);
        ch.pending.extend([0u32, 1, 2]);
        pass.search_pending::<4>(0, &mut ch);
        for j in 0..3 {
            let (a, b) = (ch.assign[j], ch.second[j]);
            let (da, db) = (sqdist(&data[..4], &centers[4 * a as usize..4 * a as usize + 4]), sqdist(&data[..4], &centers[4 * b as usize..4 * b as usize + 4]));
            // Bounds that hold: at clock 0 the slack of a against b is l2 − u ≤ d_b − d_a.
            if a != want || b != 1 - want || ch.due_ab[j] > db.sqrt() - da.sqrt() {
                return Err(format!("{isa:?}: nearest {a}, second {b}, a–b slack {} (want {want}, {}, at most {})", ch.due_ab[j], 1 - want, db.sqrt() - da.sqrt()));
            }
        }
    }
    Ok(())
}


/// The coarse search of build `isa` (portable, AVX2 or simd128) against the exact one, point by
/// point: the plain search's nearest centre (ties included), bounds that hold on the f64
/// distances, and few points left to the exact search where the f32 values can tell. Data at
/// several scales and offsets, duplicate centres, points on and next to bisectors.
#[cfg(test)]
pub(crate) fn check_coarse(isa: Isa) -> Result<(), String> {
    let mut rng = MatlabRng::new(23);
    for (d, k, scale, offset, dup) in [(5, 9, 1.0, 0.0, false), (4, 9, 3.0, 0.5, false), (5, 1, 1.0, 0.0, false), (5, 2, 1.0, 0.0, false), (4, 3, 1.0, 0.0, true), (5, 17, 1e-3, 0.0, false), (5, 50, 10.0, 0.0, false), (4, 256, 1.0, 0.0, false), (5, 9, 1.0, 1e4, false), (5, 9, 1e-20, 0.0, false)] {
        let mut centers: Vec<f64> = (0..k * d).map(|_| offset + scale * rng.uniform(-1.0, 1.0)).collect();
        if dup {
            centers.copy_within(0..d, d); // centres 0 and 1 equal: every point of theirs a tie
        }
        let n = 3000;
        let mut data: Vec<f64> = (0..n * d).map(|_| offset + scale * rng.uniform(-1.0, 1.0)).collect();
        // Every tenth point on a bisector of two centres, every tenth plus one next to it.
        for i in (0..n).step_by(10).filter(|_| k >= 2) {
            let (p, q) = (i % k, (i / 10 + 1) % k);
            let (p, q) = if p == q { (p, (q + 1) % k) } else { (p, q) };
            for j in 0..d {
                let mid = 0.5 * (centers[p * d + j] + centers[q * d + j]);
                data[i * d + j] = mid;
                data[(i + 1) * d + j] = mid + scale * 1e-7 * rng.uniform(-1.0, 1.0);
            }
        }
        let drift = vec![0.0; k];
        if !coarse::in_range(&data) {
            return Err("the data are in range".into());
        }
        let co = super::kernels::Coarse::new(&centers, d).ok_or("the centres are in range")?;
        let pass = Pass { data: &data, d, centers: &centers, drift: &drift, drift_max: 0.0, pairs: None, full: true, rebuild: None, isa, coarse: Some(&co) };
        let mut ch = Chunk::new(n, k, d);
        ch.pending.extend(0..n as u32);
        let before = coarse::DOUBTS.with(|c| c.get());
        match d {
            4 => pass.search_pending::<4>(0, &mut ch),
            _ => pass.search_pending::<5>(0, &mut ch),
        }
        let doubts = coarse::DOUBTS.with(|c| c.get()) - before;
        let case = format!("{isa:?}, d = {d}, k = {k}, scale {scale:e}, offset {offset:e}");
        for j in 0..n {
            let x = &data[j * d..(j + 1) * d];
            let dist: Vec<f64> = centers.chunks_exact(d).map(|c| sqdist(x, c)).collect();
            let (want, ..) = nearest_three::<0>(x, &centers, d);
            let (a, b) = (ch.assign[j] as usize, ch.second[j] as usize);
            let rest = |skip: &[usize]| (0..k).filter(|c| !skip.contains(c)).map(|c| dist[c].sqrt()).fold(f64::INFINITY, f64::min);
            // Drifts are zero: the thresholds are the bounds' slacks l2 − u and l3 − u.
            let (ab, other) = (rest(&[a]) - dist[a].sqrt(), rest(&[a, b]) - dist[a].sqrt());
            if a != want || ch.pair[j] != pack_pair(a as u32, b as u32) || ch.due_ab[j] > ab || ch.due_rest[j] > other {
                return Err(format!("{case}: point {j}: centre {a} (want {want}), a–b slack {} (at most {ab}), a–rest {} (at most {other})", ch.due_ab[j], ch.due_rest[j]));
            }
        }
        // Left to the exact search: every point whose two nearest tie in f64 (the proof says
        // the f32 values cannot separate them), and only points whose gap is within the f32
        // error and the truncation of the index bits (4·err and 4 units of the truncation).
        let (mut ties, mut near) = (0, 0);
        let unit = 2f64.powi(index_bits(k) as i32 - 23);
        for j in 0..n {
            let x = &data[j * d..(j + 1) * d];
            let mut dist: Vec<f64> = centers.chunks_exact(d).map(|c| sqdist(x, c)).collect();
            dist.sort_by(f64::total_cmp);
            let norm: f64 = x.iter().map(|v| v * v).sum::<f64>() * (1.0 + 1e-6);
            let nc = centers.chunks_exact(d).map(|c| c.iter().map(|v| v * v).sum::<f64>()).fold(0.0, f64::max);
            let err = 20.0 / 16_777_216.0 * (norm + nc) * 1.01 + 1e-36;
            let gap = dist.get(1).map_or(f64::INFINITY, |b| b - dist[0]);
            ties += usize::from(gap == 0.0);
            near += usize::from(gap <= 4.0 * err + 4.0 * unit * dist.get(1).copied().unwrap_or(0.0));
        }
        if doubts < ties || doubts > near {
            return Err(format!("{case}: {doubts} of {n} points left to the exact search; {ties} ties, {near} within the f32 error"));
        }
        // Where the f32 values can tell, they do: the benign cases leave few points.
        if offset < 1e3 && scale > 1e-10 && !dup && doubts > n / 5 {
            return Err(format!("{case}: {doubts} of {n} points left to the exact search"));
        }
    }
    Ok(())
}
