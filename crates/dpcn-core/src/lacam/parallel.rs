//! Parallel refiners of one instance ([`Options::refiners`], `--lacam-refiners`), as
//! lacam3's refiner threads: K independent searches of the same instance, each with its
//! own stream and its own copy of the budget, sharing nothing mutable, then the best
//! plan kept. Refiner 0 is the one-refiner search itself (the caller's stream), so a
//! search with K refiners never returns a plan worse than with one (under a node
//! budget, where each refiner's result is a function of its stream). Under a time
//! budget every refiner gets the same seconds, and how far each got varies with the
//! machine's load.
//!
//! The teacher (`teacher.rs`) runs its whole re-plan (search, restarts under a step
//! limit) once per refiner on clones of itself: this module holds what is generic, the
//! streams, the threads and the merge.

use super::{Budget, Options};
use crate::rng::Rng;

/// Most refiners of one search: one per core of a large machine, while a typo cannot
/// start a million threads.
pub const MAX_REFINERS: u32 = 256;

/// Key of refiner `r`'s streams from the one-refiner search's `key`: refiner 0 keeps
/// `key`, so its search is exactly the one-refiner one.
pub fn refiner_key(key: u64, r: usize) -> u64 {
    if r == 0 {
        key
    } else {
        Rng::from_keys(&[key, 0x5EED_4EF1, r as u64]).next_u64()
    }
}

/// How many refiners a search with `options` and `budget` runs: `options.refiners`,
/// or with 0 `auto` (one per thread of a one-env world) where a time budget binds and
/// one under a node budget alone: a time-budgeted refinement varies with the machine's
/// load anyway, while a node-budgeted one stays the same plan at any thread count.
pub fn refiners(options: &Options, budget: Budget, auto: u32) -> usize {
    match (options.refine, options.refiners) {
        (false, _) => 1,
        (true, 0) if budget.max_seconds > 0.0 => auto.max(1) as usize,
        (true, 0) => 1,
        (true, k) => k as usize,
    }
}

/// Run `f(r, item)` for every item: item 0 on the calling thread, the others each on a
/// thread of their own (a refiner runs for up to its whole budget, so a thread's start,
/// some microseconds, does not count; scoped threads, not the world's pool, so a
/// refiner never waits for a pool worker busy with another env). Items share nothing,
/// so each result is what it would be alone. A panic in any is re-raised here.
pub fn run_all<T: Send>(items: &mut [T], f: impl Fn(usize, &mut T) + Sync) {
    let Some((first, rest)) = items.split_first_mut() else {
        return;
    };
    let f = &f;
    std::thread::scope(|s| {
        for (r, item) in rest.iter_mut().enumerate() {
            s.spawn(move || f(r + 1, item));
        }
        f(0, first);
    });
}

/// The index of the lowest key, the lowest index among equal ones: the merge of the
/// refiners' plans, ranked (past the step limit, sum of costs) by the caller, so it
/// does not depend on which refiner finished first.
pub fn best<K: Ord>(keys: impl IntoIterator<Item = K>) -> Option<usize> {
    keys.into_iter()
        .enumerate()
        .min_by(|a, b| a.1.cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refiner_zero_keeps_the_key_and_the_others_differ() {
        assert_eq!(refiner_key(42, 0), 42);
        let keys: Vec<u64> = (0..8).map(|r| refiner_key(42, r)).collect();
        let mut unique = keys.clone();
        unique.sort();
        unique.dedup();
        assert_eq!(unique.len(), 8);
    }

    #[test]
    fn best_takes_the_lowest_key_then_the_lowest_index() {
        assert_eq!(best([(0, 9), (0, 7), (1, 1), (0, 7)]), Some(1));
        assert_eq!(best(Vec::<u32>::new()), None);
    }

    #[test]
    fn run_all_runs_every_item_once_with_its_index() {
        let mut items = vec![0usize; 5];
        run_all(&mut items, |r, x| *x += r + 1);
        assert_eq!(items, vec![1, 2, 3, 4, 5]);
    }
}
