//! Which instruction-set build of a hot loop runs; chosen at run time, tested equal.

/// The builds of the hot loops (k-means assignment, the fit's lift and QR). They run the same
/// arithmetic in the same order (nothing fused or reassociated), so they give the same bits
/// (`tests/kmeans_equivalence.rs` and `tests/pipeline.rs` run every build the CPU has).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// Plain Rust, whatever the compiler makes of it.
    Portable,
    /// x86-64 AVX2 (k-means: eight points a search in two vectors).
    Avx2,
    /// x86-64 AVX-512 F and VL: eight-lane vectors and 32 vector registers.
    Avx512,
    /// wasm simd128 (a build with `-C target-feature=+simd128`, as the page's).
    Simd128,
}

impl Isa {
    /// The builds this CPU (or wasm build) can run, portable first.
    pub fn available() -> Vec<Isa> {
        #[allow(unused_mut)]
        let mut v = vec![Isa::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Isa::Avx2);
                if std::arch::is_x86_feature_detected!("avx512f") && std::arch::is_x86_feature_detected!("avx512vl") {
                    v.push(Isa::Avx512);
                }
            }
        }
        #[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
        v.push(Isa::Simd128);
        v
    }

    /// The fastest build available.
    pub fn best() -> Isa {
        *Isa::available().last().unwrap()
    }
}
