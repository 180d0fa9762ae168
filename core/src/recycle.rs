//! Working buffers recycled between the strips (and their tiles) a thread runs.
//!
//! The noise-aware estimate runs strip by strip, a tile of columns at a time
//! ([`crate::window`]), and each tile makes two dozen buffers of its rows or of a few rows of
//! windows: about 12 MB for a whole 4K strip. Made fresh, each of the large ones is mapped,
//! faulted in page by page and zeroed by the kernel, then unmapped when its strip ends, for
//! every strip: the first 4K estimate of a process took 52 thousand page faults for them (its
//! outputs took 83 thousand). Kept per thread and handed to the next tile, they are faulted in
//! once.
//!
//! A buffer taken here holds stale values (what the tile before left, zero when new), for a
//! caller that writes every value before it reads it; the tests that cut an image into strips
//! and tiles of other sizes and estimate into stale planes would see a value read before it is
//! written.

use std::cell::RefCell;

/// The most buffers a thread keeps (a filtered tile holds 24: each of five window sums' ring,
/// sums and column row, two row rings, the filtered rows' three planes, the weights and `S`'s
/// variance).
const KEPT: usize = 32;

thread_local! {
    static FREE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of `len` values, stale: this thread's smallest kept buffer that holds them, else a
/// new one (its values zero).
pub(crate) fn stale(len: usize) -> Vec<f32> {
    let kept = FREE.with(|free| {
        let mut free = free.borrow_mut();
        let fits = free.iter().enumerate().filter(|(_, buffer)| buffer.len() >= len);
        let best = fits.min_by_key(|(_, buffer)| buffer.len()).map(|(at, _)| at);
        best.map(|at| free.swap_remove(at))
    });
    match kept {
        Some(mut buffer) => {
            buffer.truncate(len);
            buffer
        }
        None => vec![0.0; len],
    }
}

/// `buffer` kept for a later [`stale`] on this thread (its values as they are), while the thread
/// keeps fewer than [`KEPT`].
pub(crate) fn keep(mut buffer: Vec<f32>) {
    // Its whole capacity, so a later strip a row taller still fits (the tail zeroed once).
    buffer.resize(buffer.capacity(), 0.0);
    if buffer.is_empty() {
        return;
    }
    FREE.with(|free| {
        let mut free = free.borrow_mut();
        if free.len() < KEPT {
            free.push(buffer);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A kept buffer comes back, stale, for a request it holds (the smallest that does), and a
    /// larger request gets a new, zeroed one.
    #[test]
    fn a_kept_buffer_is_reused_for_what_it_holds() {
        let (mut small, mut large) = (stale(100), stale(1000));
        small.fill(1.0);
        large.fill(2.0);
        let (small_at, large_at) = (small.as_ptr(), large.as_ptr());
        keep(large);
        keep(small);
        let again = stale(90);
        assert_eq!((again.as_ptr(), again.len()), (small_at, 90));
        assert!(again.iter().all(|v| *v == 1.0), "the values are the last strip's");
        let bigger = stale(5000);
        assert!(bigger.iter().all(|v| *v == 0.0) && bigger.len() == 5000);
        let large_again = stale(1000);
        assert_eq!(large_again.as_ptr(), large_at);
    }
}
