//! Stopping long work from outside: a cancellation token that the library's long calls take
//! (a batch of runs, a Monte Carlo campaign, a sweep, the scenarios, a calibration's or a
//! discrepancy's fits) and check between runs, between model evaluations and between solver
//! steps.
//!
//! The token is a shared flag and nothing else: the library never installs a signal handler
//! and keeps no global state. Whoever owns the work sets it: `pdd` from its SIGINT handler
//! (the first Ctrl-C), a binding from its own interrupt check, a test by hand. Work that sees
//! it set stops at the next check and says so with [`Cancelled`] (or, where finished runs are
//! worth keeping, returns them marked incomplete).
//!
//! ```
//! use pddsim::Cancel;
//!
//! let cancel = Cancel::new();
//! let for_the_worker = cancel.clone(); // the same flag
//! assert!(for_the_worker.check().is_ok());
//! cancel.cancel();
//! assert!(for_the_worker.check().is_err());
//! ```

use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A cancellation token: clones share one flag, which only ever goes from clear to set.
#[derive(Clone, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    /// A token that is not set (work given it runs to the end unless someone sets it).
    pub fn new() -> Self {
        Self::default()
    }

    /// A token on an existing flag, e.g. one a signal handler sets
    /// (`signal_hook::flag::register`).
    pub fn from_flag(flag: Arc<AtomicBool>) -> Self {
        Cancel(flag)
    }

    /// The shared flag, for a handler that sets it.
    pub fn flag(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.0)
    }

    /// Asks every holder of the token to stop at its next check.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }

    pub fn is_cancelled(&self) -> bool {
        // Relaxed suffices: the flag carries no data, and a check a step late is still a check.
        self.0.load(Ordering::Relaxed)
    }

    /// `Err(Cancelled)` once the token is set.
    pub fn check(&self) -> Result<(), Cancelled> {
        if self.is_cancelled() {
            Err(Cancelled)
        } else {
            Ok(())
        }
    }
}

impl fmt::Debug for Cancel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Cancel({})", if self.is_cancelled() { "set" } else { "clear" })
    }
}

/// Two tokens are equal when they are the same flag (so that options holding one compare as
/// options, not as states of the flag).
impl PartialEq for Cancel {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

/// Work stopped by its [`Cancel`] token before it finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cancelled;

impl fmt::Display for Cancelled {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("interrupted")
    }
}

impl std::error::Error for Cancelled {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clones_share_the_flag_and_a_flag_made_elsewhere_is_the_token() {
        let a = Cancel::new();
        let b = a.clone();
        assert_eq!(a, b);
        assert_ne!(a, Cancel::new());
        assert_eq!(b.check(), Ok(()));
        a.cancel();
        assert_eq!(b.check(), Err(Cancelled));
        let flag = Arc::new(AtomicBool::new(false));
        let c = Cancel::from_flag(Arc::clone(&flag));
        assert!(!c.is_cancelled());
        flag.store(true, Ordering::SeqCst);
        assert!(c.is_cancelled());
        assert_eq!(format!("{c:?}"), "Cancel(set)");
    }
}
