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
//!
//! Buffers start on a cache line ([`Buffer`]). A `Vec<f32>` of this size starts 16 bytes past
//! one (the allocator's header before a mapped block), so every one of AVX-512's 64-byte loads
//! of it read two lines: the estimate took ~9% longer on a Xeon (the same bits).

use std::cell::RefCell;
use std::ops::{Deref, DerefMut};

use bytemuck::{Pod, Zeroable};

/// Sixteen f32, a cache line and one AVX-512 register: what a [`Buffer`] is allocated in.
#[derive(Clone, Copy, Pod, Zeroable)]
#[repr(C, align(64))]
struct Line([f32; 16]);

/// f32 values that start on a cache line (and on a whole vector), read and written as a slice.
#[derive(Default)]
pub(crate) struct Buffer {
    lines: Vec<Line>,
    len: usize,
}

impl Buffer {
    /// `len` zeros.
    pub(crate) fn zeros(len: usize) -> Self {
        Buffer { lines: vec![Line([0.0; 16]); len.div_ceil(16)], len }
    }

    /// The values it can hold without a new allocation.
    fn capacity(&self) -> usize {
        self.lines.len() * 16
    }
}

impl Deref for Buffer {
    type Target = [f32];

    #[inline(always)]
    fn deref(&self) -> &[f32] {
        &bytemuck::cast_slice(&self.lines)[..self.len]
    }
}

impl<'a> IntoIterator for &'a Buffer {
    type Item = &'a f32;
    type IntoIter = std::slice::Iter<'a, f32>;

    fn into_iter(self) -> Self::IntoIter {
        self.iter()
    }
}

impl DerefMut for Buffer {
    #[inline(always)]
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut bytemuck::cast_slice_mut(&mut self.lines)[..self.len]
    }
}

/// The most buffers a thread keeps (a filtered tile holds 22: each of five window sums' ring,
/// sums and column row, three row rings (the moments, the pilot, the noise variances), the
/// filtered rows' three planes, the weights).
const KEPT: usize = 32;

thread_local! {
    static FREE: RefCell<Vec<Buffer>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of `len` values, stale: this thread's smallest kept buffer that holds them, else a
/// new one (its values zero).
pub(crate) fn stale(len: usize) -> Buffer {
    let kept = FREE.with(|free| {
        let mut free = free.borrow_mut();
        let fits = free.iter().enumerate().filter(|(_, buffer)| buffer.len() >= len);
        let best = fits.min_by_key(|(_, buffer)| buffer.len()).map(|(at, _)| at);
        best.map(|at| free.swap_remove(at))
    });
    match kept {
        Some(mut buffer) => {
            buffer.len = len;
            buffer
        }
        None => Buffer::zeros(len),
    }
}

/// `buffer` kept for a later [`stale`] on this thread (its values as they are), while the thread
/// keeps fewer than [`KEPT`].
pub(crate) fn keep(mut buffer: Buffer) {
    // Its whole capacity, so a later strip a row taller still fits.
    buffer.len = buffer.capacity();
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

    /// Every buffer starts on a cache line, new or kept, whatever its length.
    #[test]
    fn buffers_start_on_a_cache_line() {
        for len in [0, 1, 15, 16, 17, 1000, 1 << 20] {
            let buffer = stale(len);
            assert_eq!((buffer.as_ptr() as usize % 64, buffer.len()), (0, len), "length {len}");
            keep(buffer);
            let again = stale(len);
            assert_eq!(again.as_ptr() as usize % 64, 0, "length {len}, kept");
            keep(again);
        }
    }
}
