//! Data-parallel map: all cores natively (rayon), sequential in wasm. Results keep input order,
//! so the numbers do not depend on the number of threads.

#[cfg(not(target_arch = "wasm32"))]
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    use rayon::prelude::*;
    items.par_iter().map(f).collect()
}

#[cfg(target_arch = "wasm32")]
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync + Send) -> Vec<R> {
    items.iter().map(f).collect()
}

/// Runs `f(chunk_index, chunk_of_a, b[chunk_index])` over `a` split into `chunk`-sized pieces
/// (`b.len() == a.len().div_ceil(chunk)`), in parallel natively; results in chunk order.
#[cfg(not(target_arch = "wasm32"))]
pub fn zip_chunks_mut<A: Send, B: Send, R: Send>(
    a: &mut [A],
    chunk: usize,
    b: &mut [B],
    f: impl Fn(usize, &mut [A], &mut B) -> R + Sync + Send,
) -> Vec<R> {
    use rayon::prelude::*;
    a.par_chunks_mut(chunk).zip(b.par_iter_mut()).enumerate().map(|(i, (x, y))| f(i, x, y)).collect()
}

#[cfg(target_arch = "wasm32")]
pub fn zip_chunks_mut<A: Send, B: Send, R: Send>(
    a: &mut [A],
    chunk: usize,
    b: &mut [B],
    f: impl Fn(usize, &mut [A], &mut B) -> R + Sync + Send,
) -> Vec<R> {
    a.chunks_mut(chunk).zip(b.iter_mut()).enumerate().map(|(i, (x, y))| f(i, x, y)).collect()
}
