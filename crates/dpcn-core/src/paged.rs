//! Growable arrays in fixed-size pages, and a min-heap on them: the storage of the
//! lazy distance fields. Thousands of fields grow side by side; as `Vec`s each growth
//! is a reallocation of a different size, and the allocator's heap ends up a quarter
//! larger than what is live (10,000 agents on iron_harvest: 5.0 GB against 4.1 GB
//! with glibc's mmap threshold fixed). Pages never move, and every page of one kind
//! has one size, so a freed page is exactly what the next field's growth asks for.

/// A growable array of `Copy` items in pages of `N` (`N` a power of two).
#[derive(Debug, Clone)]
pub struct Paged<T: Copy, const N: usize> {
    pages: Vec<Box<[T; N]>>,
    len: usize,
    /// The value a new page starts with.
    fill: T,
}

impl<T: Copy, const N: usize> Paged<T, N> {
    const SHIFT: u32 = N.trailing_zeros();

    pub fn new(fill: T) -> Self {
        assert!(N.is_power_of_two());
        Paged {
            pages: Vec::new(),
            len: 0,
            fill,
        }
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.len
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    #[inline]
    pub fn get(&self, i: usize) -> T {
        debug_assert!(i < self.len);
        self.pages[i >> Self::SHIFT][i & (N - 1)]
    }

    #[inline]
    pub fn set(&mut self, i: usize, v: T) {
        debug_assert!(i < self.len);
        self.pages[i >> Self::SHIFT][i & (N - 1)] = v;
    }

    /// The `R` items from `i` (a multiple of `R`, `R` dividing `N`: one page holds
    /// them); items past `len` read as the fill.
    #[inline]
    pub fn run<const R: usize>(&self, i: usize) -> &[T; R] {
        debug_assert!(i.is_multiple_of(R) && N.is_multiple_of(R));
        let o = i & (N - 1);
        self.pages[i >> Self::SHIFT][o..o + R].try_into().unwrap()
    }

    /// Grow by `k` items of the fill value (items past `len` in a page hold it).
    pub fn extend_fill(&mut self, k: usize) {
        self.len += k;
        while self.pages.len() << Self::SHIFT < self.len {
            self.pages.push(Box::new([self.fill; N]));
        }
    }

    #[inline]
    pub fn push(&mut self, v: T) {
        if self.len == self.pages.len() << Self::SHIFT {
            self.pages.push(Box::new([self.fill; N]));
        }
        self.len += 1;
        self.set(self.len - 1, v);
    }

    pub fn pop(&mut self) -> Option<T> {
        if self.len == 0 {
            return None;
        }
        let v = self.get(self.len - 1);
        self.set(self.len - 1, self.fill);
        self.len -= 1;
        Some(v)
    }

    /// Keep the items from `from` on that `keep` accepts (those before `from` all), in
    /// order, and give back the pages left empty.
    pub fn retain_from(&mut self, from: usize, mut keep: impl FnMut(T) -> bool) {
        let from = from.min(self.len);
        let mut n = from;
        for i in from..self.len {
            let v = self.get(i);
            if keep(v) {
                self.set(n, v);
                n += 1;
            }
        }
        for i in n..self.len {
            self.set(i, self.fill);
        }
        self.len = n;
        self.pages.truncate(n.div_ceil(N));
        self.pages.shrink_to_fit();
    }

    /// Replace every item from `from` on by `f` of it.
    pub fn map_from(&mut self, from: usize, mut f: impl FnMut(T) -> T) {
        for i in from..self.len {
            let v = self.get(i);
            self.set(i, f(v));
        }
    }

    pub fn clear(&mut self) {
        self.pages = Vec::new();
        self.len = 0;
    }

    /// Bytes held: the pages and their index.
    pub fn bytes(&self) -> usize {
        self.pages.len() * std::mem::size_of::<[T; N]>()
            + self.pages.capacity() * std::mem::size_of::<usize>()
    }
}

/// Children of a node of `PagedHeap`.
const D: usize = 4;
/// Slots before the root, so that each node's D children fill one aligned run of D
/// slots (never split by a page).
const PAD: usize = D - 1;

/// A D-ary min-heap of u64 keys in pages (the open list of a lazy field). Its pops
/// wait on memory (thousands of open lists, read far apart): a node's children lie
/// side by side, and a 4-ary heap has half the levels of a binary one.
#[derive(Debug, Clone)]
pub struct PagedHeap<const N: usize> {
    items: Paged<u64, N>,
}

impl<const N: usize> PagedHeap<N> {
    pub fn new() -> Self {
        PagedHeap {
            items: Paged::new(0),
        }
    }

    #[inline]
    pub fn len(&self) -> usize {
        self.items.len().saturating_sub(PAD)
    }

    #[inline]
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    #[inline]
    fn at(&self, i: usize) -> u64 {
        self.items.get(i + PAD)
    }

    #[inline]
    fn put(&mut self, i: usize, key: u64) {
        self.items.set(i + PAD, key)
    }

    #[inline]
    pub fn peek(&self) -> Option<u64> {
        (!self.is_empty()).then(|| self.at(0))
    }

    pub fn push(&mut self, key: u64) {
        if self.items.is_empty() {
            self.items.extend_fill(PAD);
        }
        self.items.push(key);
        self.sift_up(self.len() - 1, key);
    }

    /// The least of node `i`'s children below `n`: (index, key); None for a leaf.
    #[inline]
    fn least_child(&self, i: usize, n: usize) -> Option<(usize, u64)> {
        let first = D * i + 1;
        if first >= n {
            return None;
        }
        let run = self.items.run::<D>(first + PAD);
        let mut best = (first, run[0]);
        for (k, &key) in run.iter().enumerate().take(n - first).skip(1) {
            if key < best.1 {
                best = (first + k, key);
            }
        }
        Some(best)
    }

    pub fn pop(&mut self) -> Option<u64> {
        if self.is_empty() {
            return None;
        }
        let last = self.items.pop()?;
        let n = self.len();
        if n == 0 {
            self.items.clear();
            return Some(last);
        }
        let top = self.at(0);
        // The hole goes down the least children to the bottom, then the last key
        // climbs back from there: it seldom climbs far, and sifting it down would
        // compare it at every level besides (as the standard library's heap pops).
        let mut i = 0;
        while let Some((c, key)) = self.least_child(i, n) {
            self.put(i, key);
            i = c;
        }
        self.sift_up(i, last);
        Some(top)
    }

    /// Put `key` at hole `i` and move it up to its place.
    fn sift_up(&mut self, mut i: usize, key: u64) {
        while i > 0 {
            let parent = (i - 1) / D;
            let p = self.at(parent);
            if p <= key {
                break;
            }
            self.put(i, p);
            i = parent;
        }
        self.put(i, key);
    }

    /// Put `key` at hole `i` and move it down to its place.
    fn sift_down(&mut self, mut i: usize, key: u64) {
        let n = self.len();
        while let Some((c, least)) = self.least_child(i, n) {
            if key <= least {
                break;
            }
            self.put(i, least);
            i = c;
        }
        self.put(i, key);
    }

    /// Restore the heap order after the keys were changed in place.
    fn heapify(&mut self) {
        let n = self.len();
        for i in (0..n.saturating_sub(1).div_ceil(D)).rev() {
            let key = self.at(i);
            self.sift_down(i, key);
        }
    }

    /// Keep the keys `keep` accepts, then re-key each by `rekey`.
    pub fn retain_map(
        &mut self,
        mut keep: impl FnMut(u64) -> bool,
        mut rekey: impl FnMut(u64) -> u64,
    ) {
        self.items.retain_from(PAD, &mut keep);
        if self.is_empty() {
            self.items.clear();
            return;
        }
        self.items.map_from(PAD, &mut rekey);
        self.heapify();
    }

    pub fn bytes(&self) -> usize {
        self.items.bytes()
    }
}

impl<const N: usize> Default for PagedHeap<N> {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// The paged heap pops what a sorted list does, across page boundaries, with
    /// pushes and pops interleaved, after `retain_map` too; the paged array keeps
    /// its items and gives back its pages.
    #[test]
    fn paged_heap_pops_in_order() {
        let mut rng = Rng::from_keys(&[7]);
        let mut heap = PagedHeap::<8>::new();
        let mut model: Vec<u64> = Vec::new();
        for round in 0..2000 {
            if rng.below(3) != 0 || model.is_empty() {
                let k = rng.below(1000);
                heap.push(k);
                model.push(k);
            } else {
                model.sort_unstable_by(|a, b| b.cmp(a));
                assert_eq!(heap.pop(), model.pop(), "round {round}");
            }
            if round % 500 == 499 {
                heap.retain_map(|k| k % 3 != 0, |k| k ^ 5);
                model.retain(|k| k % 3 != 0);
                model.iter_mut().for_each(|k| *k ^= 5);
            }
            assert_eq!(heap.len(), model.len());
        }
        model.sort_unstable();
        let popped: Vec<u64> = std::iter::from_fn(|| heap.pop()).collect();
        assert_eq!(popped, model);
        // emptied by retain_map, then used again
        (0..20).for_each(|k| heap.push(k * 7 % 20));
        heap.retain_map(|_| false, |k| k);
        assert!(heap.is_empty() && heap.peek().is_none() && heap.bytes() == 0);
        (0..20).rev().for_each(|k| heap.push(k));
        assert_eq!(
            std::iter::from_fn(|| heap.pop()).collect::<Vec<_>>(),
            (0..20).collect::<Vec<_>>()
        );

        let mut a = Paged::<u16, 4>::new(9);
        a.extend_fill(6);
        assert_eq!((0..6).map(|i| a.get(i)).collect::<Vec<_>>(), vec![9; 6]);
        (0..6).for_each(|i| a.set(i, i as u16));
        a.retain_from(0, |v| v % 2 == 1);
        assert_eq!(
            (0..a.len()).map(|i| a.get(i)).collect::<Vec<_>>(),
            [1, 3, 5]
        );
        assert_eq!(a.bytes(), 8 + a.pages.capacity() * 8);
        a.extend_fill(2); // the freed tail of the page reads as the fill again
        assert_eq!(a.get(3), 9);
        assert_eq!(a.get(4), 9);
    }
}
