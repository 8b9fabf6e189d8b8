//! Progress and cancellation of long computations, shared between the core and a caller on
//! another thread (the GUI's worker): the caller keeps clones of the atomics, the core checks
//! and updates them.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

/// Progress and cancellation for long expansions (the GUI's worker passes one).
#[derive(Clone, Default)]
pub struct Control {
    pub cancel: Option<Arc<AtomicBool>>,
    /// Patches done so far / to do, updated as batches finish.
    pub done: Option<Arc<AtomicUsize>>,
    pub total: Option<Arc<AtomicUsize>>,
}

impl Control {
    pub fn cancelled(&self) -> bool {
        self.cancel
            .as_ref()
            .is_some_and(|c| c.load(Ordering::Relaxed))
    }
    pub fn advance(&self, n: usize) {
        if let Some(d) = &self.done {
            d.fetch_add(n, Ordering::Relaxed);
        }
    }
    pub fn set_total(&self, n: usize) {
        if let Some(t) = &self.total {
            t.store(n, Ordering::Relaxed);
        }
        if let Some(d) = &self.done {
            d.store(0, Ordering::Relaxed);
        }
    }
}

impl Control {
    /// A control with all three handles set (the caller keeps a clone to read and cancel).
    pub fn new() -> Control {
        Control {
            cancel: Some(Arc::default()),
            done: Some(Arc::default()),
            total: Some(Arc::default()),
        }
    }

    /// Asks the computation to stop at its next check.
    pub fn cancel(&self) {
        if let Some(c) = &self.cancel {
            c.store(true, Ordering::Relaxed);
        }
    }

    /// `Err(Cancelled)` once cancelled: the core calls it between stages.
    pub fn check(&self) -> crate::Result<()> {
        if self.cancelled() {
            Err(crate::Error::Cancelled)
        } else {
            Ok(())
        }
    }

    /// (done, total) of the current counted stage; `None` when nothing is counted.
    pub fn progress(&self) -> Option<(usize, usize)> {
        let total = self.total.as_ref()?.load(Ordering::Relaxed);
        let done = self.done.as_ref()?.load(Ordering::Relaxed);
        (total > 0).then_some((done.min(total), total))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_and_cancel_reach_the_caller_through_clones() {
        let caller = Control::new();
        let core = caller.clone();
        assert_eq!(caller.progress(), None);
        core.set_total(10);
        core.advance(4);
        assert_eq!(caller.progress(), Some((4, 10)));
        assert!(core.check().is_ok());
        caller.cancel();
        assert!(matches!(core.check(), Err(crate::Error::Cancelled)));
        assert!(Control::default().check().is_ok());
    }
}
