//! Cooperative cancellation of a retrain. The page's worker runs one retrain at a time inside a
//! single synchronous call; when the user has moved on (a newer setting arrived), the page flags
//! the running job as stale and the core stops at its next check: before each stage, before
//! each Lloyd pass of the k-means and before each chunk of the fit. The worker is then free at
//! once, and keeps its data and centres (a terminated worker loses both, and a fresh one costs
//! a start-up).
//!
//! The check is a hook installed on the calling thread ([`set_hook`]: the worker installs one
//! that reads the page's flag); with none (the CLI, the benches, rayon's pool threads) nothing
//! is ever cancelled. A cancelled stage leaves no partial state behind:
//! [`crate::pipeline::Reuse`] keeps only completed stages.
//!
//! A stage that has an error type of its own answers [`Cancelled`] ([`check`]); one whose errors
//! are messages (the k-means) carries [`Cancelled`]'s text, and the pipeline, seeing that stage
//! fail after a check found the request cancelled ([`stopped`]), reports
//! [`crate::pipeline::TrainError::Cancelled`].

use std::cell::{Cell, RefCell};
use std::rc::Rc;

/// The error of a stage stopped by a cancellation (mapped to
/// [`crate::pipeline::TrainError::Cancelled`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cancelled;

impl std::fmt::Display for Cancelled {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("cancelled: a newer request replaced this retrain")
    }
}

impl std::error::Error for Cancelled {}

thread_local! {
    static HOOK: RefCell<Option<Rc<dyn Fn() -> bool>>> = const { RefCell::new(None) };
    /// Whether a check found the running request cancelled (cleared by [`set_hook`]).
    static STOPPED: Cell<bool> = const { Cell::new(false) };
}

/// Installs `stale` as this thread's cancellation check (None removes it); returns the previous
/// one, and clears [`stopped`].
pub fn set_hook(stale: Option<Rc<dyn Fn() -> bool>>) -> Option<Rc<dyn Fn() -> bool>> {
    STOPPED.with(|s| s.set(false));
    HOOK.with(|h| std::mem::replace(&mut *h.borrow_mut(), stale))
}

/// Whether the running request has been cancelled (false without a hook).
#[inline]
pub fn requested() -> bool {
    // Cloned out of the cell first, so that the hook may itself run code that checks.
    let hook = HOOK.with(|h| h.borrow().clone());
    let stale = hook.is_some_and(|f| f());
    if stale {
        STOPPED.with(|s| s.set(true));
    }
    stale
}

/// Whether a check since the hook was installed found the request cancelled: a stage error
/// seen afterwards is that cancellation. Does not ask the hook again.
#[inline]
pub fn stopped() -> bool {
    STOPPED.with(Cell::get)
}

/// `Err(Cancelled)` when the running request has been cancelled.
#[inline]
pub fn check() -> Result<(), Cancelled> {
    if requested() { Err(Cancelled) } else { Ok(()) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hook_decides_until_it_is_removed() {
        assert!(!requested());
        let stale = Rc::new(Cell::new(false));
        let s = stale.clone();
        assert!(set_hook(Some(Rc::new(move || s.get()))).is_none());
        assert!(!requested() && check().is_ok() && !stopped());
        stale.set(true);
        assert!(!stopped(), "not asked yet");
        assert!(requested() && stopped());
        assert_eq!(check(), Err(Cancelled));
        assert!(Cancelled.to_string().starts_with("cancelled"));
        assert!(set_hook(None).is_some());
        assert!(!requested() && !stopped());
    }
}
