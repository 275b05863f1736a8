//! The parallel scheduler of the batch API: runs one closure on every env, on the
//! calling thread alone for small calls, otherwise on the caller and pool workers that
//! claim chunks of envs from a shared counter. The unsafe code of the world lives here
//! alone; each `unsafe` block says why it is sound.

use std::any::Any;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use crate::error::{Error, Result};

/// Below this much estimated work a call runs on the calling thread alone: waking pool
/// workers (a futex wake, then the worker must get scheduled) costs microseconds.
pub const PAR_MIN_WORK_NS: usize = 6_000;

/// Hands disjoint ranges of one buffer to parallel tasks (per-env ranges of the
/// caller-owned agent buffers, and the chunks of envs in `for_each`).
pub struct SharedMut<T> {
    ptr: *mut T,
    len: usize,
}
// Manual impls: the derives would require `T: Copy`.
impl<T> Clone for SharedMut<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SharedMut<T> {}
// SAFETY: a `SharedMut` is only a base pointer and a length; every access goes through
// `range`, whose callers hand each task a range no other task touches, so sending or
// sharing it across threads is as sound as sending the `&mut [T]` it came from.
unsafe impl<T: Send> Send for SharedMut<T> {}
unsafe impl<T: Send> Sync for SharedMut<T> {}

impl<T> SharedMut<T> {
    pub fn new(buf: &mut [T]) -> Self {
        SharedMut {
            ptr: buf.as_mut_ptr(),
            len: buf.len(),
        }
    }

    /// The sub-slice `start..start + len` (bounds checked).
    ///
    /// # Safety
    /// No two live slices from one `SharedMut` may overlap, and the buffer it was made
    /// from must outlive them and not be used otherwise meanwhile. The batch API keeps
    /// this by giving env e only the ranges of its own agents (`offsets[e]..offsets[e+1]`)
    /// and of its own slot in per-env buffers, and by using the slices only inside the
    /// call that created the `SharedMut`.
    pub unsafe fn range<'a>(self, start: usize, len: usize) -> &'a mut [T] {
        assert!(start + len <= self.len);
        std::slice::from_raw_parts_mut(self.ptr.add(start), len)
    }
}

/// One parallel call: chunks of items claimed from a counter by the caller and helpers.
struct Claim {
    next: AtomicUsize,
    done: AtomicUsize,
    chunks: usize,
    /// The call's per-chunk body; its lifetime is erased, see `for_each`.
    body: *const (dyn Fn(usize) + Sync + 'static),
}

// SAFETY: `body` is only called for claimed chunks (index < chunks), all of which finish
// before `for_each` returns (it waits for `done == chunks`); the closure it points to
// is `Sync`. A helper that starts late claims an index >= chunks and touches only the
// counters, which the `Arc` keeps alive.
unsafe impl Send for Claim {}
unsafe impl Sync for Claim {}

impl Claim {
    fn work(&self) {
        loop {
            let k = self.next.fetch_add(1, Ordering::Relaxed);
            if k >= self.chunks {
                return;
            }
            // SAFETY: see the impl Send above; the body catches panics, so `done` is
            // always counted.
            unsafe { (*self.body)(k) };
            self.done.fetch_add(1, Ordering::Release);
        }
    }
}

/// Run `f` on every item (env). Small calls (estimated `work_ns` below
/// `PAR_MIN_WORK_NS`, one thread, one item) run on the calling thread alone. Otherwise
/// the calling thread works through the items itself while up to `threads - 1` pool
/// workers join in, each claiming the next chunk of items from a shared counter; the
/// caller never waits for a worker that has not started yet (it would find nothing left
/// and leave), only for chunks already claimed. Each item's work reads and writes that
/// item (and its own buffer ranges) alone, so results do not depend on who ran which
/// item. Errors: the one of the lowest item index; a panic in any item is re-raised on
/// the caller once every claimed chunk is done.
pub fn for_each<T, F>(
    pool: &rayon::ThreadPool,
    threads: usize,
    items: &mut [T],
    work_ns: usize,
    f: F,
) -> Result<()>
where
    T: Send,
    F: Fn(&mut T) -> Result<()> + Sync,
{
    let n = items.len();
    if threads <= 1 || n < 2 || work_ns < PAR_MIN_WORK_NS {
        return items.iter_mut().try_for_each(f);
    }
    let chunk = (n / (threads * 8)).max(1);
    let chunks = n.div_ceil(chunk);
    let base = SharedMut::new(items);
    let error: Mutex<Option<(usize, Error)>> = Mutex::new(None);
    let panic: Mutex<Option<Box<dyn Any + Send>>> = Mutex::new(None);
    let body = |k: usize| {
        let start = k * chunk;
        let len = chunk.min(n - start);
        // SAFETY: chunk k is claimed by exactly one thread, and chunks do not overlap.
        let part = unsafe { base.range(start, len) };
        for (j, item) in part.iter_mut().enumerate() {
            match catch_unwind(AssertUnwindSafe(|| f(item))) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    let mut slot = error.lock().unwrap_or_else(|p| p.into_inner());
                    if slot.as_ref().is_none_or(|(i, _)| start + j < *i) {
                        *slot = Some((start + j, e));
                    }
                }
                Err(p) => {
                    let mut slot = panic.lock().unwrap_or_else(|p| p.into_inner());
                    slot.get_or_insert(p);
                }
            }
        }
    };
    let body_ref: &(dyn Fn(usize) + Sync) = &body;
    // SAFETY: lifetime erasure only; `Claim::work` calls it for claimed chunks alone, and
    // this function returns only after all of them are done (the wait below).
    let body_ptr: *const (dyn Fn(usize) + Sync + 'static) =
        unsafe { std::mem::transmute::<&(dyn Fn(usize) + Sync), _>(body_ref) };
    let claim = Arc::new(Claim {
        next: AtomicUsize::new(0),
        done: AtomicUsize::new(0),
        chunks,
        body: body_ptr,
    });
    for _ in 1..threads.min(chunks) {
        let c = Arc::clone(&claim);
        pool.spawn(move || c.work());
    }
    claim.work();
    let mut spins = 0u32;
    while claim.done.load(Ordering::Acquire) < chunks {
        if spins < 1 << 12 {
            std::hint::spin_loop();
            spins += 1;
        } else {
            std::thread::yield_now();
        }
    }
    if let Some(p) = panic.into_inner().unwrap_or_else(|p| p.into_inner()) {
        resume_unwind(p);
    }
    match error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        Some((_, e)) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pool() -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap()
    }

    #[test]
    fn every_item_once_lowest_error_and_panics_reraised() {
        let pool = pool();
        let big = PAR_MIN_WORK_NS;
        let mut items: Vec<usize> = (0..16).collect();
        for _ in 0..20 {
            let r = for_each(&pool, 2, &mut items, big, |&mut i| {
                if i % 5 == 3 {
                    Err(Error::value("env", i, "failing on purpose"))
                } else {
                    Ok(())
                }
            });
            assert!(r.unwrap_err().to_string().contains("[3]"));
            let seen = AtomicUsize::new(0);
            for_each(&pool, 2, &mut items, big, |_| {
                seen.fetch_add(1, Ordering::Relaxed);
                Ok(())
            })
            .unwrap();
            assert_eq!(seen.into_inner(), 16);
            let p = catch_unwind(AssertUnwindSafe(|| {
                for_each(&pool, 2, &mut items, big, |&mut i| {
                    assert!(i != 9, "boom");
                    Ok(())
                })
            }));
            assert!(p.is_err());
        }
    }

    #[test]
    fn writes_land_in_disjoint_ranges_on_both_paths() {
        let pool = pool();
        // 37 items with ranges of 3: the parallel path (big work) and the caller-only
        // path (small work) must write the same buffer.
        for work in [PAR_MIN_WORK_NS, 0] {
            let mut items: Vec<usize> = (0..37).collect();
            let mut buf = vec![0usize; 37 * 3];
            let out = SharedMut::new(&mut buf);
            for_each(&pool, 2, &mut items, work, |i| {
                // SAFETY: item i writes only its range i*3..i*3+3.
                let r = unsafe { out.range(*i * 3, 3) };
                r.fill(*i + 1);
                *i += 100;
                Ok(())
            })
            .unwrap();
            assert!(buf.iter().enumerate().all(|(k, &v)| v == k / 3 + 1));
            assert!(items.iter().enumerate().all(|(k, &v)| v == k + 100));
        }
    }

    #[test]
    #[should_panic]
    fn range_checks_bounds() {
        let mut buf = [0u8; 4];
        let s = SharedMut::new(&mut buf);
        // SAFETY: the only slice taken; the bound check must fire before any access.
        let _ = unsafe { s.range(3, 2) };
    }
}
