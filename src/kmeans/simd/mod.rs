//! The vector builds of the k-means steps, one file an instruction set, chosen at run time by
//! [`super::Isa`]. Each is a step of the portable pass (`bounds.rs`, `seeding.rs`) with the same
//! operations in the same order: nothing fused or reassociated, so every build gives the
//! portable bits (`tests/kmeans_equivalence.rs`, and the wasm tests for simd128).

#[cfg(target_arch = "x86_64")]
pub(super) mod avx2;
#[cfg(target_arch = "x86_64")]
pub(super) mod avx512;
#[cfg(all(target_arch = "wasm32", target_feature = "simd128"))]
pub(super) mod wasm;
