//! The memory estimate of a retrain (`pipeline::memory_need`) against the heap it really takes: at
//! small sizes, over generated settings, the estimate is an upper bound of the measured peak and
//! within 10 % of it. A counting allocator measures the peak (this file is its own test binary,
//! so nothing else allocates meanwhile).

// A native test: `wasm-pack test` builds every test target for wasm32, where it is empty.
#![cfg(not(target_arch = "wasm32"))]

use cck_lab::fit::FitMethod;
use cck_lab::pipeline::{train, TrainConfig};
use cck_lab::plant::Scenario;
use proptest::prelude::*;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static NOW: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let now = NOW.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(now, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        NOW.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            if new_size >= layout.size() {
                let now = NOW.fetch_add(new_size - layout.size(), Ordering::Relaxed) + new_size - layout.size();
                PEAK.fetch_max(now, Ordering::Relaxed);
            } else {
                NOW.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
            }
        }
        p
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// The heap a retrain of `cfg` takes at its peak, above what was held before it.
fn measured_peak(cfg: &TrainConfig) -> usize {
    let before = NOW.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let trained = train(cfg, &|| 0.0, &mut |_| {});
    let peak = PEAK.load(Ordering::Relaxed) - before;
    drop(trained);
    peak
}

fn setting() -> impl Strategy<Value = TrainConfig> {
    (
        prop::sample::select(vec![Scenario::Canonical, Scenario::Walls, Scenario::WallsSpring]),
        20_000usize..120_000,
        1usize..=20,
        prop::sample::select(vec![FitMethod::Cck, FitMethod::Dmdc]),
        prop::sample::select(vec![0usize, 10_000]),
        any::<bool>(),
        1u32..50,
    )
        .prop_map(|(scenario, samples, m, method, kmeans_sample, scale, seed)| {
            let mut cfg = TrainConfig::paper(scenario, 2.0, m, 1.5, samples, seed);
            cfg.method = method;
            cfg.kmeans_sample = kmeans_sample;
            cfg.scale_states = scale;
            cfg
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 32, ..ProptestConfig::default() })]

    #[test]
    fn the_estimate_bounds_the_peak_closely(cfg in setting()) {
        cck_lab::par::join_pool();
        // Warm: the thread pool and lazy statics allocate on first use, not per retrain.
        let _ = measured_peak(&TrainConfig { samples: 3000, ..cfg.clone() });
        let peak = measured_peak(&cfg) as u64;
        let estimate = cck_lab::pipeline::memory_need(&cfg, cck_lab::par::threads()).bytes;
        prop_assert!(peak <= estimate, "peak {peak} above the estimate {estimate} for {cfg:?}");
        prop_assert!(estimate as f64 <= 1.10 * peak as f64, "estimate {estimate} more than 10 % above the peak {peak} for {cfg:?}");
    }
}
