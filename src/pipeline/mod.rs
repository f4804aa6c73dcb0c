//! The method from settings to gain, one stage after another (docs/method.md §5–§9):
//!
//! 1. [`training_data`]: passive one-step pairs of the true plant (DMDc: actuated ones) (§5);
//! 2. [`centers`]: k-means++ centres of the RBF inputs (§6.3), then the observables (§6);
//! 3. [`identify`] (or, streamed, `fit::accumulate` then [`finish`]): the lifted model (§8);
//! 4. [`finish`]: the DARE and the LQR gain (§9), and the model file with its diagnostics.
//!
//! [`train`] runs them in order with stage timings. The rest of the module serves the page and
//! the searches without changing a bit: [`Reuse`] takes over the stages whose settings did not
//! change (`reuse.rs`), [`prepare_split`] cuts a retrain around its fit for a second worker,
//! and `checks.rs` holds the checks that turn a bad setting into a message (observables that
//! vanish on the data, a setting beyond the memory).

use crate::fit::FitMethod;

mod checks;
mod config;
mod outcome;
mod reuse;
mod stages;

pub use checks::{check_memory, memory_need, short_num, vanishing_observables};
pub use config::{CentersFrom, TrainConfig};
pub use outcome::{Reused, Stage, StageTimes, TrainError, Trained};
pub use reuse::{prepare_reusing, prepare_split, Reuse};
#[cfg(not(target_arch = "wasm32"))]
pub use stages::native_clock;
pub use stages::{centers, centers_with, finish, identify, observables_for, state_scale, training_data, training_data_in, Prepared};

/// Runs the whole pipeline. `clock` returns milliseconds (any origin) for the stage timings;
/// `progress` is told when each stage starts.
pub fn train(
    cfg: &TrainConfig,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Trained, TrainError> {
    train_reusing(cfg, &mut Reuse::default(), clock, progress)
}

/// [`train`], taking over the data and centres from `reuse` where the settings allow, and
/// leaving this run's there for the next.
pub fn train_reusing(
    cfg: &TrainConfig,
    reuse: &mut Reuse,
    clock: &dyn Fn() -> f64,
    progress: &mut dyn FnMut(Stage),
) -> Result<Trained, TrainError> {
    let prep = prepare_reusing(cfg, reuse, clock, progress)?;
    let pairs = reuse.pairs().expect("prepare_reusing keeps the data");
    let qr = crate::fit::accumulate(&prep.obs, pairs, cfg.method == FitMethod::Dmdc);
    finish(cfg, prep, pairs, qr, clock, progress)
}
