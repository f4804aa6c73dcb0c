//! # cck-lab core
//!
//! Actuator pre-filtering for Control-Coherent Koopman (CCK) LQR (Terrones et al., ICRA 2026),
//! as the authors implemented it (docs/method.md; its section numbers are cited as §).
//! Platform-free: pure Rust, f64, nalgebra, serde. The same code runs natively and in wasm.
//!
//! One stage a module, in the order data flows:
//! [`plant`] (dynamics, contact, pre-filter) → [`data`] (one-step pairs) → [`observables`] and
//! [`kmeans`] (RBF lift and centres) → [`fit`] (CCK, DMDc) → [`lqr`] (DARE) →
//! [`closed_loop`] and [`metrics`]. [`pipeline`] chains them; [`model`] reads and writes
//! model files; [`rng`] reproduces MATLAB's `rng(seed)` initial conditions; [`cancel`] lets the
//! page stop a retrain a newer setting has made stale.

pub mod cancel;
pub mod closed_loop;
pub mod data;
pub mod evaluate;
pub mod fit;
pub mod isa;
pub mod kmeans;
pub mod lqr;
pub mod math;
pub mod memory;
pub mod metrics;
pub mod model;
pub mod mpc;
pub mod observables;
pub mod par;
pub mod pipeline;
pub mod plant;
pub mod presets;
pub mod rng;
pub mod search;

/// The renderer of the browser lab (wgpu; wasm only).
#[cfg(target_arch = "wasm32")]
pub mod render;
/// wasm-bindgen glue of the browser lab (wasm only).
#[cfg(target_arch = "wasm32")]
pub mod web;
