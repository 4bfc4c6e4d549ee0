//! The threads of etmpc's parallel work: a rayon pool of this process's own.
//!
//! A child made by `fork` (Python's multiprocessing, a Dask worker started that way) has none of
//! its parent's threads, and rayon's global pool that it inherits would wait for them forever
//! (a sweep's forked workers hung on it). So every parallel step runs on
//! [`process_pool`], which a child builds anew (the parent's is left alone).

use std::sync::Mutex;

/// The pool of the current process, built on first use (None if threads cannot be started).
pub(crate) fn process_pool() -> Option<&'static rayon::ThreadPool> {
    static POOL: Mutex<Option<(u32, &'static rayon::ThreadPool)>> = Mutex::new(None);
    let mut slot = POOL.lock().unwrap_or_else(|e| e.into_inner());
    let pid = std::process::id();
    match *slot {
        Some((owner, pool)) if owner == pid => Some(pool),
        _ => {
            // Leaked on purpose: in a forked child the parent's pool has no threads to join.
            let pool: &'static rayon::ThreadPool = Box::leak(Box::new(rayon::ThreadPoolBuilder::new().build().ok()?));
            *slot = Some((pid, pool));
            Some(pool)
        }
    }
}
