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

use std::cell::RefCell;
use std::rc::Rc;

/// The error text a cancelled stage returns (mapped to [`crate::pipeline::TrainError::Cancelled`]).
pub const CANCELLED: &str = "cancelled: a newer request replaced this retrain";

thread_local! {
    static HOOK: RefCell<Option<Rc<dyn Fn() -> bool>>> = const { RefCell::new(None) };
}

/// Installs `stale` as this thread's cancellation check (None removes it); returns the previous
/// one.
pub fn set_hook(stale: Option<Rc<dyn Fn() -> bool>>) -> Option<Rc<dyn Fn() -> bool>> {
    HOOK.with(|h| std::mem::replace(&mut *h.borrow_mut(), stale))
}

/// Whether the running request has been cancelled (false without a hook).
#[inline]
pub fn requested() -> bool {
    // Cloned out of the cell first, so that the hook may itself run code that checks.
    let hook = HOOK.with(|h| h.borrow().clone());
    hook.is_some_and(|f| f())
}

/// `Err(CANCELLED)` when the running request has been cancelled.
#[inline]
pub fn check() -> Result<(), String> {
    if requested() { Err(CANCELLED.into()) } else { Ok(()) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    #[test]
    fn the_hook_decides_until_it_is_removed() {
        assert!(!requested());
        let stale = Rc::new(Cell::new(false));
        let s = stale.clone();
        assert!(set_hook(Some(Rc::new(move || s.get()))).is_none());
        assert!(!requested() && check().is_ok());
        stale.set(true);
        assert!(requested());
        assert_eq!(check(), Err(CANCELLED.to_string()));
        assert!(set_hook(None).is_some());
        assert!(!requested());
    }
}
