//! A process-wide request that every running search stop now (Ctrl-C or SIGTERM in the
//! CLI). A search running with the GIL released cannot see Python's signal handlers, so
//! the binding sets this flag from a thread that watches for signals, and the searches
//! (LaCAM, its refinement, the scatter) read it where they read their clock: between
//! two PIBT runs, between two agents, between two groups. A stopped search ends as if
//! its time budget were spent.

use std::sync::atomic::{AtomicBool, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);

/// Ask every running search to stop.
pub fn request() {
    REQUESTED.store(true, Ordering::Relaxed);
}

/// Whether a stop was asked for and not cleared since.
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// Forget a request (once the caller has acted on it); true when there was one.
pub fn clear() -> bool {
    REQUESTED.swap(false, Ordering::Relaxed)
}
