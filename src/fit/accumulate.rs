//! The fit's data pass: the pairs cut into fixed chunks of [`CHUNK`] samples, each lifted
//! straight into its own [`StreamQr`] (in parallel natively), the streams merged in chunk order
//! (TSQR) a window at a time, so that only a window's streams are held, whatever N.

use super::stream::{widths, StreamQr, BLOCK};
use crate::data::Pairs;
use crate::isa::Isa;
use crate::observables::Observables;

/// Chunk size of the streamed accumulation (fixed, so results do not depend on threads).
pub const CHUNK: usize = 4096;

/// Streams the regression over `pairs` (chunks in parallel natively, merged in order). With
/// `nox` the x row and column are dropped (docs/method.md §8.1); with `with_u` the command is appended to
/// the regressor (DMDc).
pub fn accumulate(obs: &Observables, pairs: &Pairs, with_u: bool) -> StreamQr {
    accumulate_isa(obs, pairs, with_u, Isa::best())
}

/// As [`accumulate`] with a chosen build (one this CPU lacks runs the portable one). The
/// chunks are lifted a window at a time and merged in chunk order as each window ends, so that
/// only a window's streams are held, whatever N.
pub fn accumulate_isa(obs: &Observables, pairs: &Pairs, with_u: bool, isa: Isa) -> StreamQr {
    let (p, q) = widths(obs, with_u);
    let mut total = StreamQr::new(p, q);
    let chunks = chunk_count(pairs);
    let window = window(crate::par::threads());
    let mut first = true;
    for lo in (0..chunks).step_by(window) {
        for st in accumulate_part_isa(obs, pairs, with_u, lo..(lo + window).min(chunks), isa) {
            // Merge with the parts' build, so a portable accumulation stays portable throughout.
            if std::mem::take(&mut first) {
                total.isa = st.isa;
            }
            total.merge(st);
        }
    }
    total
}

/// Chunks lifted between two merges: enough for every thread to have work several times.
fn window(threads: usize) -> usize {
    8 * threads.max(1)
}

/// The memory of a fit with regressor and target widths p and q, at its peak: the streams of
/// a window of chunks (each with its block while it is lifted), the merged stream, and the
/// solve's SVD and the fitted matrices.
pub fn bytes(p: u64, q: u64, threads: u64) -> u64 {
    let stream = (p * p + p * q) * 8;
    let block = BLOCK as u64 * (p + q) * 8;
    let window = window(threads as usize) as u64;
    let lifting = window * (stream + block) + stream + block;
    let solve = (10 * p * p + 6 * p * q + 4 * q * q) * 8;
    lifting.max(solve + stream)
}

/// The number of fixed chunks the accumulation is split into ([`accumulate_part`]).
pub fn chunk_count(pairs: &Pairs) -> usize {
    pairs.len().div_ceil(CHUNK)
}


/// The streams of chunks `chunks` (each flushed), for another worker to [`merge_parts`] with
/// the rest in chunk order: a page's second worker lifts half the samples. Merged in order,
/// the parts give [`accumulate`]'s bits wherever they were computed.
pub fn accumulate_part(obs: &Observables, pairs: &Pairs, with_u: bool, chunks: std::ops::Range<usize>) -> Vec<StreamQr> {
    accumulate_part_isa(obs, pairs, with_u, chunks, Isa::best())
}

fn accumulate_part_isa(obs: &Observables, pairs: &Pairs, with_u: bool, chunks: std::ops::Range<usize>, isa: Isa) -> Vec<StreamQr> {
    let isa = if Isa::available().contains(&isa) { isa } else { Isa::Portable };
    let (p, q) = widths(obs, with_u);
    let idx: Vec<usize> = chunks.filter(|&c| c * CHUNK < pairs.len()).collect();
    crate::par::map(&idx, |&ci| {
        let lo = ci * CHUNK;
        let hi = (lo + CHUNK).min(pairs.len());
        // A stale retrain (`crate::cancel`) skips its remaining chunks: the stream then holds
        // fewer samples than the data, and `pipeline::finish` reports the retrain cancelled.
        if crate::cancel::requested() {
            return StreamQr::new(p, q);
        }
        let mut st = match isa {
            // SAFETY: the CPU has the features (`Isa::available` above).
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => unsafe { chunk_avx512(obs, pairs, lo, hi, p, q) },
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => unsafe { chunk_avx2(obs, pairs, lo, hi, p, q) },
            _ => chunk(obs, pairs, lo, hi, p, q, isa),
        };
        st.flush();
        // A flushed stream's block is empty scratch: not kept until the merge.
        st.block = Vec::new();
        st
    })
}

/// The streams of consecutive chunks merged in order (TSQR): [`accumulate`]'s result.
pub fn merge_parts(obs: &Observables, with_u: bool, parts: Vec<StreamQr>) -> StreamQr {
    let (p, q) = widths(obs, with_u);
    let mut total = StreamQr::new(p, q);
    // Merge with the parts' build, so a portable accumulation stays portable throughout.
    if let Some(first) = parts.first() {
        total.isa = first.isa;
    }
    for st in parts {
        total.merge(st);
    }
    total
}

/// Lift and QR-update samples `lo..hi` (one chunk): each block of rows is lifted straight into
/// the QR block, a column (one lifted component over the block's samples) at a time.
#[inline(always)]
fn chunk(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize, isa: Isa) -> StreamQr {
    let off = usize::from(obs.nox);
    let with_u = p > q;
    let mut st = StreamQr::new(p, q);
    st.isa = isa;
    let mut scratch = [[0.0; BLOCK]; crate::observables::N_STATE];
    let mut s = lo;
    while s < hi {
        let nb = (hi - s).min(BLOCK);
        debug_assert_eq!(st.filled, 0);
        obs.lift_columns_in(&pairs.x_t[s..s + nb], off, &mut st.block, BLOCK, &mut scratch);
        if with_u {
            st.block[q * BLOCK..q * BLOCK + nb].copy_from_slice(&pairs.u[s..s + nb]);
        }
        obs.lift_columns_in(&pairs.x_tp1[s..s + nb], off, &mut st.block[p * BLOCK..], BLOCK, &mut scratch);
        st.filled = nb;
        st.samples += nb;
        if nb == BLOCK {
            st.flush();
        }
        s += nb;
    }
    st
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn chunk_avx2(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize) -> StreamQr {
    chunk(obs, pairs, lo, hi, p, q, Isa::Avx2)
}

/// Eight-lane vectors for the lift's exp, √ and division and the QR's dots and updates.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,avx512f,avx512vl")]
unsafe fn chunk_avx512(obs: &Observables, pairs: &Pairs, lo: usize, hi: usize, p: usize, q: usize) -> StreamQr {
    chunk(obs, pairs, lo, hi, p, q, Isa::Avx512)
}
