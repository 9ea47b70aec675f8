//! The extension's allocator: the system allocator, plus a transparent-huge-page hint for large
//! buffers, as NumPy gives its own large arrays.
//!
//! Batch results of 10⁶ rows are tens of MB that are written once; with 4 KiB pages the first
//! write to each page faults, and those faults cost more than the rotation maths itself (see
//! benches/bench_rotation.py). `madvise(MADV_HUGEPAGE)` lets the kernel back such buffers
//! with 2 MiB pages, which cuts the faults by 512×. The hint is advisory: where huge pages are
//! off, nothing changes.
//!
//! A freed buffer of [`HUGE`] to [`KEEP`] bytes is kept for the next allocation of the same
//! layout (the same call again, the next recording of a batch): pages already mapped are
//! reused instead of fresh ones that the kernel zero-fills first (the C library maps each
//! buffer above 32 MB afresh). At most one buffer is held.
//!
//! Freed buffers of [`MID`] to [`HUGE`] bytes (a detector's or a kernel's arrays for 10⁵–10⁶
//! rows) are kept likewise, up to [`SLOTS`] of them: the C library serves these from its heap,
//! whose top it gives back to the kernel once more than a few MB are free, so every call
//! faulted its pages in afresh (about as costly as a detector's arithmetic). At most
//! `SLOTS × HUGE` bytes stay held.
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

/// One freed large buffer kept for the next allocation of the same layout: a result the size of
/// the last one (the same call again, the next chunk of a stream) then reuses pages that are
/// already mapped instead of faulting in fresh ones, which the kernel zero-fills first. At most
/// [`KEEP`] bytes stay held.
static SPARE: Mutex<Option<(usize, Layout)>> = Mutex::new(None);
const KEEP: usize = 256 << 20;

/// Mid-sized freed buffers kept for reuse (see the module docs), each with its layout.
static MID_SPARE: Mutex<[Option<(usize, Layout)>; SLOTS]> = Mutex::new([None; SLOTS]);
const MID: usize = 256 << 10;
const SLOTS: usize = 8;

fn take_mid(layout: Layout) -> Option<*mut u8> {
    let mut slots = MID_SPARE.try_lock().ok()?;
    let slot = slots.iter_mut().find(|s| matches!(s, Some((_, l)) if *l == layout))?;
    slot.take().map(|(p, _)| p as *mut u8)
}

/// Keeps a mid-sized buffer in a free slot; `false` when every slot is taken.
fn keep_mid(ptr: *mut u8, layout: Layout) -> bool {
    let Ok(mut slots) = MID_SPARE.try_lock() else { return false };
    match slots.iter_mut().find(|s| s.is_none()) {
        Some(slot) => {
            *slot = Some((ptr as usize, layout));
            true
        }
        None => false,
    }
}

fn take_spare(layout: Layout) -> Option<*mut u8> {
    let mut spare = SPARE.try_lock().ok()?;
    match *spare {
        Some((p, l)) if l == layout => {
            *spare = None;
            Some(p as *mut u8)
        }
        _ => None,
    }
}

// SAFETY: all methods forward to `System`, which upholds the GlobalAlloc contract; a kept
// buffer was allocated by `System` with exactly the layout it is handed out for.
unsafe impl GlobalAlloc for HugePageHint {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() >= HUGE
            && let Some(p) = take_spare(layout)
        {
            return p;
        }
        if (MID..HUGE).contains(&layout.size())
            && let Some(p) = take_mid(layout)
        {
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
        let size = layout.size();
        if (HUGE..=KEEP).contains(&size)
            && let Ok(mut spare) = SPARE.try_lock()
        {
            // Keep this one; the one kept before (if any) goes back to the system.
            let old = spare.replace((ptr as usize, layout));
            drop(spare);
            if let Some((p, l)) = old {
                unsafe { System.dealloc(p as *mut u8, l) }
            }
            return;
        }
        if (MID..HUGE).contains(&size) && keep_mid(ptr, layout) {
            return;
        }
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        advise(p, new_size);
        p
    }
}
