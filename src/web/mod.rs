//! wasm-bindgen glue for the browser lab. All the numerics are the core's; this layer only
//! owns state and converts to and from JS values:
//! - [`protocol`]: the worker protocol, the one description of what the page and its workers
//!   send each other;
//! - [`worker`]: the worker's side of it ([`handle_request`]);
//! - [`lab`]: the live simulation ([`Lab`]), under the control law of [`law`] (the LQR, clipped
//!   or not, or the constrained MPC);
//! - [`renderer`]: the canvas ([`Renderer`]);
//! - here: the panic hook, and the constants the page reads from the core instead of copying
//!   them ([`dt`], [`stride`], [`plan_stride`], [`health_trials`], [`presets`]).
//!
//! The feature `test-hooks` (the end-to-end tests' build, `cargo xtask e2e`) adds the exports
//! the page's test hooks use (web/js/test-hooks.js): [`debug_panic`] and
//! `Renderer::debug_destroy_device`. The page's own build has neither.

pub mod lab;
pub mod law;
pub mod protocol;
pub mod renderer;
pub mod worker;

pub use lab::{Lab, PLAN_STRIDE, STRIDE};
pub use protocol::{WebConfig, MAX_OBSERVABLES, MAX_SAMPLES, MAX_TRIALS};
pub use renderer::{create_renderer, render_offscreen_for_test, scene_palette, Renderer};
pub use worker::{give_fit_parts, handle_request, handle_request_split, handle_request_split_with, handle_request_with, runs_kmeans, set_cancel_check, take_fit_parts};

use wasm_bindgen::prelude::*;

#[cfg(test)]
mod tests;

thread_local! {
    /// The message of the last panic, for the page to show (the console gets it too).
    static LAST_PANIC: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Installs the panic hook: a panic shows in the console with its message and location
/// (console_error_panic_hook) and is kept for [`last_panic`], so that the page can say what
/// happened instead of stopping silently.
#[wasm_bindgen(start)]
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        console_error_panic_hook::hook(info);
        let msg = info.to_string();
        LAST_PANIC.with(|p| *p.borrow_mut() = msg);
    }));
}

/// The message of the last panic in this wasm instance ("" if none). After a panic the
/// instance's objects may be left borrowed: the page stops using them and says so.
#[wasm_bindgen]
pub fn last_panic() -> String {
    LAST_PANIC.with(|p| p.borrow().clone())
}

/// Test builds only: panics on purpose, so that the reliability test can check that a panic
/// reaches the user as a readable message and the page does not freeze.
#[cfg(feature = "test-hooks")]
#[wasm_bindgen]
pub fn debug_panic() {
    panic!("debug panic requested by the page (a test of the error path)");
}

/// The simulation's step Δt (s), for the page's real-time loop.
#[wasm_bindgen]
pub fn dt() -> f64 {
    crate::plant::DT
}

/// Values per sample of [`Lab::history`] (t, x, θ, ẋ, θ̇, F, u, J, wall force).
#[wasm_bindgen]
pub fn stride() -> usize {
    STRIDE
}

/// Starts of a closed-loop health check ([`protocol::HEALTH_TRIALS`]).
#[wasm_bindgen]
pub fn health_trials() -> usize {
    protocol::HEALTH_TRIALS
}

/// Values per step of [`Lab::plan`] (u, the model's x, θ, F, the plant's x, θ, F).
#[wasm_bindgen]
pub fn plan_stride() -> usize {
    PLAN_STRIDE
}

/// The paper's controllers ([`crate::presets::PRESETS`]) as `[{key, label, scenario, file}, …]`
/// JSON, for the page's menu and its `preset` setting.
#[wasm_bindgen]
pub fn presets() -> String {
    serde_json::to_string(&crate::presets::PRESETS).expect("the presets serialise")
}
