//! A counting global allocator, to prove that steady-state loops allocate nothing.
//!
//! Install it once per binary:
//! ```ignore
//! #[global_allocator]
//! static ALLOC: hil_core::alloc_count::CountingAllocator = hil_core::alloc_count::CountingAllocator;
//! ```
//! and bracket each steady-state cycle:
//! ```ignore
//! let before = hil_core::alloc_count::thread_allocations();
//! /* ... one cycle ... */
//! stats.add_cycle_allocations(hil_core::alloc_count::thread_allocations() - before);
//! ```
//! Prefer [`thread_allocations`] inside a loop: other threads of the process
//! (a logger, a progress bar) may legitimately allocate while the loop runs and
//! would pollute the process-wide [`allocations`] count.
//!
//! Only allocation calls (`alloc`, `alloc_zeroed`, `realloc`) are counted;
//! frees are not, since a free without an allocation cannot happen in a cycle
//! that allocates nothing.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// Process-wide number of allocation calls since start.
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // `const` initialisation and a type without `Drop`: accessing it never
    // allocates and never registers a destructor, so it is safe inside the allocator.
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static THREAD_EXCLUDED: Cell<u64> = const { Cell::new(0) };
}

/// [`System`] allocator that counts allocation calls (process-wide and per thread).
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

#[inline]
fn count_one() {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    // `try_with`: during thread teardown the slot may be unavailable; skip then.
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get().wrapping_add(1)));
}

// SAFETY: every method forwards to `System` unchanged; counting has no effect
// on the returned memory.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract; passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count_one();
        // SAFETY: the caller upholds `alloc_zeroed`'s contract; passed on unchanged.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count_one();
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with
        // `layout` (the caller's `realloc` contract); passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator, i.e. from `System`, with
        // `layout` (the caller's `dealloc` contract); passed on unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocation calls made by the whole process so far (0 forever if the
/// [`CountingAllocator`] is not installed). Real-time safe.
#[inline]
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Allocation calls made by the calling thread so far. Real-time safe.
#[inline]
pub fn thread_allocations() -> u64 {
    THREAD_ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// Runs `f` and moves the allocations it made on this thread from
/// [`thread_allocations`] to [`thread_excluded_allocations`].
///
/// For third-party calls whose allocation is known and bounded, so a loop can
/// report its own code's count and the third party's separately instead of
/// hiding either. The one known case: iceoryx2 0.10 allocates one small
/// `Arc` per loaned sample, i.e. once per `publisher.send_copy()`
/// (receive, notify and the listener waits allocate nothing).
/// Real-time safe itself (two thread-local reads and writes).
#[inline]
pub fn excluded<R>(f: impl FnOnce() -> R) -> R {
    let before = thread_allocations();
    let r = f();
    let n = thread_allocations().wrapping_sub(before);
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get().wrapping_sub(n)));
    let _ = THREAD_EXCLUDED.try_with(|c| c.set(c.get().wrapping_add(n)));
    r
}

/// Allocations of this thread made inside [`excluded`] calls.
#[inline]
pub fn thread_excluded_allocations() -> u64 {
    THREAD_EXCLUDED.try_with(Cell::get).unwrap_or(0)
}

/// Whether the [`CountingAllocator`] is this binary's global allocator.
///
/// Probes with one small allocation, so call it at start-up (to report
/// `cycle_allocations` as "not measured" when false), not inside a loop.
pub fn is_installed() -> bool {
    let before = thread_allocations();
    let probe = std::hint::black_box(Box::new(0u64));
    drop(probe);
    thread_allocations() != before
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn installed_in_the_test_binary() {
        assert!(is_installed());
    }

    #[test]
    #[allow(clippy::vec_init_then_push)] // the push is what the test counts
    fn vec_push_is_counted() {
        let before_thread = thread_allocations();
        let before_process = allocations();
        let mut v: Vec<u64> = Vec::new();
        v.push(1); // first push allocates
        std::hint::black_box(&v);
        assert!(thread_allocations() > before_thread);
        assert!(allocations() > before_process);
    }

    #[test]
    fn realloc_is_counted() {
        let mut v: Vec<u8> = Vec::with_capacity(1);
        v.push(0);
        let before = thread_allocations();
        v.extend_from_slice(&[0u8; 4096]); // grows → realloc
        std::hint::black_box(&v);
        assert!(thread_allocations() > before);
    }

    #[test]
    fn no_allocation_no_count() {
        let before = thread_allocations();
        let mut acc = 0u64;
        for i in 0..1000u64 {
            acc = acc.wrapping_mul(31).wrapping_add(i);
        }
        std::hint::black_box(acc);
        assert_eq!(thread_allocations(), before);
    }

    #[test]
    fn excluded_moves_the_count() {
        let (a0, e0, p0) = (
            thread_allocations(),
            thread_excluded_allocations(),
            allocations(),
        );
        let v = excluded(|| std::hint::black_box(vec![1u8; 10]));
        assert_eq!(v.len(), 10);
        assert_eq!(
            thread_allocations(),
            a0,
            "excluded allocation still counted"
        );
        assert_eq!(thread_excluded_allocations(), e0 + 1);
        assert!(allocations() > p0, "the process-wide count stays honest");
    }

    #[test]
    fn thread_counter_is_per_thread() {
        let before = thread_allocations();
        std::thread::scope(|s| {
            s.spawn(|| {
                let v = std::hint::black_box(vec![0u8; 64]);
                drop(v);
            });
        });
        // Spawning itself allocates on this thread (thread handle), so only
        // check that the other thread's allocations are not attributed here
        // in bulk: run the spawn again with many allocations on the child.
        let mid = thread_allocations();
        std::thread::scope(|s| {
            s.spawn(|| {
                for _ in 0..10_000 {
                    std::hint::black_box(Box::new(1u32));
                }
            });
        });
        let after = thread_allocations();
        assert!(mid >= before);
        assert!(
            after - mid < 1000,
            "child allocations leaked into parent count: {}",
            after - mid
        );
    }
}
