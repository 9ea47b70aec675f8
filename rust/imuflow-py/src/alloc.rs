//! The extension's allocator: the system allocator, plus a transparent-huge-page hint for large
//! buffers, as NumPy gives its own large arrays.
//!
//! Batch results of 10⁶ rows are tens of MB that are written once; with 4 KiB pages the first
//! write to each page faults, and those faults cost more than the rotation maths itself (see
//! benches/bench_rotation.py). `madvise(MADV_HUGEPAGE)` lets the kernel back such buffers
//! with 2 MiB pages, which cuts the faults by 512×. The hint is advisory: where huge pages are
//! off, nothing changes.
//!
//! Freed buffers are kept for the next allocation of the same layout ([`Kept`]): one of 4–256
//! MB ([`LARGE`]: the same call again, the next recording of a batch), and up to eight of
//! 256 KB–4 MB ([`MID`]: a detector's or a kernel's arrays). Pages already mapped are reused
//! instead of fresh ones that the kernel zero-fills first: the C library maps each buffer above
//! 32 MB afresh, and serves the mid-sized ones from its heap, whose top it gives back to the
//! kernel once more than a few MB are free, so every call faulted its pages in afresh (about as
//! costly as a detector's arithmetic). At most 256 + 8 × 4 MB stay held.
//!
//! The caches are only tried (`try_lock`): an allocation never waits for another thread, and a
//! process forked while a thread held a lock just goes to the system allocator.
#![allow(unsafe_code)] // GlobalAlloc is an unsafe trait; every call forwards to `System`.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::Mutex;

/// Buffers at least this large get the hint (NumPy uses the same threshold).
const HUGE: usize = 4 << 20;
const PAGE: usize = 4096;

pub struct HugePageHint;

fn advise(p: *mut u8, size: usize) {
    if size < HUGE || p.is_null() {
        return;
    }
    let start = (p as usize).next_multiple_of(PAGE);
    let end = (p as usize + size) & !(PAGE - 1);
    if end > start {
        // SAFETY: the range lies inside an allocation we own; madvise only changes paging policy.
        unsafe { libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE) };
    }
}

/// Freed buffers of `lo..=hi` bytes kept in `N` slots for the next allocation of the same
/// layout (see the module docs); when every slot is taken, the one kept longest goes back to the
/// system. The lock is only tried: on contention a buffer simply bypasses the cache.
struct Kept<const N: usize> {
    lo: usize,
    hi: usize,
    /// The slots (address and layout) and the one kept longest.
    slots: Mutex<([Slot; N], usize)>,
}

type Slot = Option<(usize, Layout)>;

impl<const N: usize> Kept<N> {
    const fn new(lo: usize, hi: usize) -> Self {
        Kept { lo, hi, slots: Mutex::new(([None; N], 0)) }
    }

    fn covers(&self, layout: Layout) -> bool {
        (self.lo..=self.hi).contains(&layout.size())
    }

    /// A kept buffer of exactly `layout`, if there is one.
    fn take(&self, layout: Layout) -> Option<*mut u8> {
        if !self.covers(layout) {
            return None;
        }
        let mut guard = self.slots.try_lock().ok()?;
        let slot = guard.0.iter_mut().find(|s| matches!(s, Some((_, l)) if *l == layout))?;
        slot.take().map(|(p, _)| p as *mut u8)
    }

    /// Keeps `ptr`; returns what goes back to the system instead: `ptr` itself when this cache
    /// does not take it, else the buffer it displaced (if any).
    fn keep(&self, ptr: *mut u8, layout: Layout) -> Option<(*mut u8, Layout)> {
        let refused = Some((ptr, layout));
        if !self.covers(layout) {
            return refused;
        }
        let Ok(mut guard) = self.slots.try_lock() else { return refused };
        let (slots, oldest) = &mut *guard;
        let new = Some((ptr as usize, layout));
        if let Some(free) = slots.iter_mut().find(|s| s.is_none()) {
            *free = new;
            return None;
        }
        let old = std::mem::replace(&mut slots[*oldest], new);
        *oldest = (*oldest + 1) % N;
        old.map(|(p, l)| (p as *mut u8, l))
    }
}

/// One large buffer (a result of 10⁶ rows: the same call again, the next chunk of a stream).
static LARGE: Kept<1> = Kept::new(HUGE, 256 << 20);
/// Mid-sized buffers (a detector's or a kernel's arrays of 10⁵–10⁶ rows, several at once).
static MID: Kept<8> = Kept::new(256 << 10, HUGE - 1);

// SAFETY: all methods forward to `System`, which upholds the GlobalAlloc contract; a kept
// buffer was allocated by `System` with exactly the layout it is handed out for.
unsafe impl GlobalAlloc for HugePageHint {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if let Some(p) = LARGE.take(layout).or_else(|| MID.take(layout)) {
            return p;
        }
        let p = unsafe { System.alloc(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc_zeroed(layout) };
        advise(p, layout.size());
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        let back = if LARGE.covers(layout) { LARGE.keep(ptr, layout) } else { MID.keep(ptr, layout) };
        if let Some((p, l)) = back {
            unsafe { System.dealloc(p, l) }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}

#[cfg(test)]
mod tests {
    use super::Kept;
    use std::alloc::Layout;

    #[test]
    fn kept_buffers_come_back_by_layout_and_the_oldest_is_displaced() {
        // Addresses only: the cache never touches the memory.
        let kept: Kept<2> = Kept::new(16, 64);
        let l32 = Layout::from_size_align(32, 8).unwrap();
        let l48 = Layout::from_size_align(48, 8).unwrap();
        let l8 = Layout::from_size_align(8, 8).unwrap();
        let (a, b, c) = (0x1000 as *mut u8, 0x2000 as *mut u8, 0x3000 as *mut u8);
        assert_eq!(kept.keep(a, l8), Some((a, l8)), "outside its sizes: refused");
        assert_eq!(kept.take(l8), None);
        assert_eq!(kept.keep(a, l32), None);
        assert_eq!(kept.keep(b, l48), None);
        assert_eq!(kept.keep(c, l32), Some((a, l32)), "full: the oldest goes back");
        assert_eq!(kept.take(l48), Some(b));
        assert_eq!(kept.take(l48), None);
        assert_eq!(kept.take(l32), Some(c));
        assert_eq!(kept.take(l32), None);
    }
}
