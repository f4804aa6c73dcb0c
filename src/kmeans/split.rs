//! The k-means split over two workers that hold the same data and the same RNG state (the
//! page's worker and its helper, joined by a SharedArrayBuffer: web/js/worker.js).
//!
//! Each side keeps the k-means++ weights and runs the Lloyd passes for its half of the chunks.
//! For each k-means++ pick the sides swap their block sums, and the side holding the target
//! walks to the pick and tells the other ([`super::seeding`]): two swaps a centre. After every
//! Lloyd pass they swap their chunks' cluster counts and sums, and both merge all chunks in
//! chunk order, as one worker does. An empty cluster's farthest point is found the same way
//! (each side scans its chunks; the earlier index wins a tie). So each side returns the
//! one-worker result bit for bit (`tests/kmeans_equivalence.rs`). With fewer than two chunks
//! both sides cluster everything alone and never swap.

use super::kernels::{Chunk, CHUNK};
use std::ops::Range;

/// The other side of a k-means split over two workers ([`super::kmeans_split`]).
pub trait Partner {
    /// Hands this side's values for one step to the other side and returns the other side's
    /// values for the same step (waiting for them). An error (the other side is gone or too
    /// slow) ends the split clustering with that error.
    fn swap(&mut self, mine: &[f64]) -> Result<Vec<f64>, String>;
}

/// One side of a k-means split: `side` 0 runs the assignment pass on the first half of the
/// chunks, side 1 on the rest; `partner` connects it with the other side.
pub struct Split<'a> {
    pub side: usize,
    pub partner: &'a mut dyn Partner,
}

/// The chunks this side passes over — all of them, or its half of a split — and the chunk at
/// which side 1's half starts. Side 0 takes the chunks that hold about half of the points (the
/// last chunk is short).
pub(super) fn own_chunks(n: usize, n_chunks: usize, split: Option<&Split>) -> (Range<usize>, usize) {
    let half = ((n as f64 / CHUNK as f64 / 2.0).round() as usize).clamp(1, n_chunks.max(2) - 1);
    let own = match split {
        None => 0..n_chunks,
        Some(s) if s.side == 0 => 0..half,
        Some(_) => half..n_chunks,
    };
    (own, half)
}

/// After a pass: this side's move count and its chunks' counts and sums to the other side;
/// returns the other side's (its move count first, added to `changed`).
pub(super) fn swap_chunks(s: &mut Split, chunks: &[Chunk], own: Range<usize>, k: usize, d: usize, changed: &mut usize) -> Result<Vec<f64>, String> {
    let mut msg = Vec::with_capacity(1 + own.len() * k * (d + 1));
    msg.push(*changed as f64);
    for ch in &chunks[own.clone()] {
        msg.extend(ch.counts.iter().map(|&c| c as f64));
        msg.extend_from_slice(&ch.sums);
    }
    let theirs = s.partner.swap(&msg)?;
    let their_chunks = chunks.len() - own.len();
    if theirs.len() != 1 + their_chunks * k * (d + 1) || theirs.iter().any(|v| !v.is_finite()) {
        return Err(format!("k-means split: the other side sent {} values, not {}", theirs.len(), 1 + their_chunks * k * (d + 1)));
    }
    *changed += theirs[0] as usize;
    Ok(theirs)
}

/// A re-seed's farthest point of either side, the earlier index on a tie (side 0 holds the
/// earlier points), with the centre it leaves: from this side's `(point, squared distance,
/// centre)` and the other side's.
pub(super) fn farthest_of_both(s: &mut Split, (far, best, from): (Option<usize>, f64, Option<usize>), n: usize, k: usize, own: Range<usize>) -> Result<(Option<usize>, Option<usize>), String> {
    let mine = [far.map_or(-1.0, |i| i as f64), best, from.map_or(-1.0, |a| a as f64)];
    let theirs = s.partner.swap(&mine)?;
    let [ti, tbest, ta] = theirs[..] else {
        return Err(format!("k-means split: the other side sent {} values for a re-seed, not 3", theirs.len()));
    };
    let valid = ti >= 0.0 && (ti as usize) < n && ta >= 0.0 && (ta as usize) < k && !own.contains(&(ti as usize / CHUNK));
    if ti >= 0.0 && !valid {
        return Err("k-means split: the other side named an impossible farthest point".into());
    }
    let theirs_wins = valid && (far.is_none() || if s.side == 0 { tbest > best } else { tbest >= best });
    Ok(if theirs_wins { (Some(ti as usize), Some(ta as usize)) } else { (far, from) })
}
