//! Where rgmp's data-parallel work runs: on rayon's global pool, entered once per unit of
//! work rather than once per operation.
//!
//! Every rayon operation started from a thread outside the pool (`main`, the app's worker
//! thread) is sent to the pool as a job while the caller sleeps on a lock until it is done.
//! ARGN's forward pass is a few hundred such operations, and GSS a few dozen: started from
//! `main`, each pays a cross-thread hand-off and a futex wake-up, and the calling core does
//! none of the work. Started from a worker, the same operations split onto the worker's own
//! queue. [`on_worker`] moves a whole step into the pool once.

/// Runs `f` on a rayon worker and returns its result: at once when the current thread is a
/// worker already (of any pool: the one the caller chose then does the work), else on a
/// worker of the global pool, the calling thread waiting.
///
/// ```
/// let inside = rgmp::parallel::on_worker(|| rayon::current_thread_index().is_some());
/// assert!(inside);
/// ```
pub fn on_worker<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        f()
    } else {
        // `scope` runs its closure on a worker, and blocks this thread until it returns.
        rayon::scope(|_| f())
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn runs_on_a_worker_and_inline_when_already_on_one() {
        // The test harness's threads are not rayon's.
        assert!(rayon::current_thread_index().is_none());
        let (outer, inner) = super::on_worker(|| {
            let outer = rayon::current_thread_index();
            (outer, super::on_worker(rayon::current_thread_index))
        });
        assert!(outer.is_some());
        assert_eq!(outer, inner, "a nested call runs on the same worker");
    }
}
