//! The counting allocator of the no-allocation checks.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::hint::black_box;

thread_local! {
    /// Whether this thread's allocations are counted (const-initialised, no destructor:
    /// reading it never allocates).
    static ENABLED: Cell<bool> = const { Cell::new(false) };
    /// This thread's counted allocations.
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

#[inline]
fn count() {
    if ENABLED.try_with(Cell::get).unwrap_or(false) {
        let _ = COUNT.try_with(|c| c.set(c.get() + 1));
    }
}

/// The system allocator, counting the allocations and reallocations of a thread while one
/// of the kit's measurements ([`allocations_during`]) runs on it. Installed by
/// [`counting_allocator!`](crate::testkit::counting_allocator); counts nothing otherwise,
/// so it costs a thread-local read per allocation.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

// SAFETY: every method forwards to `System` with the caller's arguments unchanged, so the
// `GlobalAlloc` contract holds exactly as it does for `System`; the counting touches only
// const-initialised thread-locals, which never allocate.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Installs [`CountingAllocator`](crate::testkit::CountingAllocator) as the global
/// allocator of the binary: invoke it once, at the top level of a test file (a binary has
/// one global allocator, so give these tests a binary of their own unless its other tests
/// can share it). Then [`allocations_during`](crate::testkit::allocations_during) and the
/// kit's `no_allocation` checks work.
///
/// ```
/// dh::testkit::counting_allocator!();
///
/// fn main() {
///     assert_eq!(dh::testkit::allocations_during(|| 1 + 1), 0);
///     assert_eq!(dh::testkit::allocations_during(|| vec![1.0; 8]), 1);
/// }
/// ```
#[doc(hidden)]
#[macro_export]
macro_rules! counting_allocator {
    () => {
        #[global_allocator]
        static DH_TESTKIT_COUNTING_ALLOCATOR: $crate::testkit::CountingAllocator =
            $crate::testkit::CountingAllocator;
    };
}

/// Runs `f` and returns the number of allocations (and reallocations) it made on the
/// current thread; what it returns is dropped afterwards, uncounted. Other threads'
/// allocations are not counted, so the test harness's own threads do not disturb it.
///
/// # Panics
///
/// If the binary has not installed the counting allocator
/// ([`counting_allocator!`](crate::testkit::counting_allocator)): the count would be zero
/// whatever `f` does.
pub fn allocations_during<R>(f: impl FnOnce() -> R) -> usize {
    assert!(
        counting_allocator_installed(),
        "allocations_during needs the counting allocator: invoke \
         `dh::testkit::counting_allocator!();` at the top level of the test binary"
    );
    measure(f)
}

/// Whether the binary's global allocator is the kit's [`CountingAllocator`] (found by
/// counting a probe allocation).
///
/// ```
/// // A binary without `dh::testkit::counting_allocator!();`
/// assert!(!dh::testkit::counting_allocator_installed());
/// ```
pub fn counting_allocator_installed() -> bool {
    measure(|| black_box(Box::new(black_box(0u8)))) > 0
}

/// Restores the previous counting state of the thread, also when the measured code panics.
struct Restore(bool);

impl Drop for Restore {
    fn drop(&mut self) {
        let previous = self.0;
        ENABLED.with(|e| e.set(previous));
    }
}

fn measure<R>(f: impl FnOnce() -> R) -> usize {
    let before = COUNT.with(Cell::get);
    let restore = Restore(ENABLED.with(|e| e.replace(true)));
    let result = f();
    let after = COUNT.with(Cell::get);
    drop(restore);
    drop(black_box(result));
    after - before
}
