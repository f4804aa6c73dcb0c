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

/// Runs `f(index, item)` on every item, in parallel natively; results in item order.
#[cfg(not(target_arch = "wasm32"))]
pub fn map_mut<T: Send, R: Send>(items: &mut [T], f: impl Fn(usize, &mut T) -> R + Sync + Send) -> Vec<R> {
    use rayon::prelude::*;
    items.par_iter_mut().enumerate().map(|(i, x)| f(i, x)).collect()
}

#[cfg(target_arch = "wasm32")]
pub fn map_mut<T: Send, R: Send>(items: &mut [T], f: impl Fn(usize, &mut T) -> R + Sync + Send) -> Vec<R> {
    items.iter_mut().enumerate().map(|(i, x)| f(i, x)).collect()
}

/// Runs `produce(0)`, `produce(1)`, … `produce(n − 1)` in order on one thread and hands each
/// result to `consume(index, item)`, which natively runs on the other cores while the next
/// items are produced (rayon tasks); sequential in wasm. For a sequential source (one RNG
/// stream) feeding independent work: the results cannot depend on the threads as long as
/// `consume` only writes what its item owns.
#[cfg(not(target_arch = "wasm32"))]
pub fn pipeline<T: Send>(n: usize, mut produce: impl FnMut(usize) -> T + Send, consume: impl Fn(usize, T) + Sync) {
    let consume = &consume;
    rayon::scope(|s| {
        for i in 0..n {
            let item = produce(i);
            s.spawn(move |_| consume(i, item));
        }
    });
}

#[cfg(target_arch = "wasm32")]
pub fn pipeline<T: Send>(n: usize, mut produce: impl FnMut(usize) -> T + Send, consume: impl Fn(usize, T) + Sync) {
    for i in 0..n {
        let item = produce(i);
        consume(i, item);
    }
}

/// The number of threads [`map`] runs on (1 in wasm).
#[cfg(not(target_arch = "wasm32"))]
pub fn threads() -> usize {
    rayon::current_num_threads()
}

#[cfg(target_arch = "wasm32")]
pub fn threads() -> usize {
    1
}

/// Makes the calling thread one of the threads of rayon's global pool, for a native process's
/// main thread, first thing (the `cck` CLI, the benchmarks). Otherwise every parallel loop that
/// main calls hands its work to the pool and main sleeps until the pool is done: a wake-up each
/// way per loop, and the k-means runs one loop a Lloyd pass (up to 100 a retrain;
/// docs/performance.md, "Why the code is shaped so"). As a pool thread, main takes its share of
/// each loop at once. The pool keeps its
/// size (a thread a core, or `RAYON_NUM_THREADS`), main included. Does nothing where the pool
/// already exists, or in wasm.
pub fn join_pool() {
    #[cfg(not(target_arch = "wasm32"))]
    {
        // Err only if the global pool was built already: it then stays as it is.
        let _ = rayon::ThreadPoolBuilder::new().use_current_thread().build_global();
    }
}

/// Makes glibc keep the memory a retrain frees for the next one, for native processes that
/// retrain repeatedly (the `cck` CLI's searches, the benchmarks). By default glibc returns a
/// freed heap top larger than its (dynamically adjusted) trim threshold to the kernel, and
/// whether a retrain's 4 MB of training data crosses it depends on the heap's layout: when it
/// does, the next retrain faults every page in again (about 1 000 page faults). A 256 MB trim threshold and a fixed 32 MB mmap threshold (glibc's
/// largest) take the layout out of it. Does nothing elsewhere (wasm, other C libraries).
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only sets allocator parameters; called before any other thread starts.
    unsafe {
        libc::mallopt(libc::M_TRIM_THRESHOLD, 256 << 20);
        libc::mallopt(libc::M_MMAP_THRESHOLD, 32 << 20);
    }
}
