//! Memory counting for the fuzz test binaries: [`peak_alloc!`](crate::peak_alloc) installs a
//! global allocator that forwards to the system allocator and reports each allocation here, so
//! that a campaign can fail a case that allocates without bound (a hostile count reserved up
//! front) even where the machine has the memory. The counts are per thread: bytes freed by another
//! thread than the one that allocated them count on the freeing thread, and work a parser hands to
//! other threads is not counted. (The allocator is a macro so that the libraries stay free of
//! `unsafe`: it expands in the test binary.)

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, Ordering};

static INSTALLED: AtomicBool = AtomicBool::new(false);

thread_local! {
    /// Bytes this thread allocated minus the bytes it freed.
    static LIVE: Cell<isize> = const { Cell::new(0) };
    /// The highest `LIVE` since [`start`].
    static PEAK: Cell<isize> = const { Cell::new(0) };
}

/// Called by the [`peak_alloc!`](crate::peak_alloc) allocator for every change of `delta` bytes.
/// Touches only const-initialised thread-locals without destructors, which never allocate.
pub fn count(delta: isize) {
    INSTALLED.store(true, Ordering::Relaxed);
    // `try_with`: the counters may be gone while the thread exits.
    let _ = LIVE.try_with(|live| {
        let now = live.get().wrapping_add(delta);
        live.set(now);
        let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
    });
}

/// Whether the counting allocator is this binary's (it has counted).
pub(super) fn installed() -> bool {
    INSTALLED.load(Ordering::Relaxed)
}

/// Starts a measurement on this thread; pass the result to [`peak_since`].
pub(super) fn start() -> isize {
    let live = LIVE.with(Cell::get);
    PEAK.with(|peak| peak.set(live));
    live
}

/// The most bytes this thread held above those it held at `start`.
pub(super) fn peak_since(start: isize) -> usize {
    PEAK.with(Cell::get).saturating_sub(start).max(0) as usize
}

/// Installs the counting global allocator of the fuzz campaigns: write `latentfusion_core::peak_alloc!();`
/// once at the top level of a fuzz test binary.
#[doc(hidden)]
#[macro_export]
macro_rules! peak_alloc {
    () => {
        /// The system allocator, reporting every allocation to `latentfusion_core::fuzz`.
        struct PeakAlloc;

        // SAFETY: every call is forwarded to `System` with the same arguments; `count` does not
        // allocate.
        unsafe impl ::std::alloc::GlobalAlloc for PeakAlloc {
            unsafe fn alloc(&self, layout: ::std::alloc::Layout) -> *mut u8 {
                let p = unsafe { ::std::alloc::GlobalAlloc::alloc(&::std::alloc::System, layout) };
                if !p.is_null() {
                    $crate::fuzz::count(layout.size() as isize);
                }
                p
            }

            unsafe fn alloc_zeroed(&self, layout: ::std::alloc::Layout) -> *mut u8 {
                let p = unsafe { ::std::alloc::GlobalAlloc::alloc_zeroed(&::std::alloc::System, layout) };
                if !p.is_null() {
                    $crate::fuzz::count(layout.size() as isize);
                }
                p
            }

            unsafe fn dealloc(&self, ptr: *mut u8, layout: ::std::alloc::Layout) {
                unsafe { ::std::alloc::GlobalAlloc::dealloc(&::std::alloc::System, ptr, layout) };
                $crate::fuzz::count(-(layout.size() as isize));
            }

            unsafe fn realloc(&self, ptr: *mut u8, layout: ::std::alloc::Layout, new_size: usize) -> *mut u8 {
                let p = unsafe { ::std::alloc::GlobalAlloc::realloc(&::std::alloc::System, ptr, layout, new_size) };
                if !p.is_null() {
                    $crate::fuzz::count(new_size as isize - layout.size() as isize);
                }
                p
            }
        }

        #[global_allocator]
        static PEAK_ALLOC: PeakAlloc = PeakAlloc;
    };
}
