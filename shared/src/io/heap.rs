//! Heap allocations of a loop process, counted (docs/architecture.md §3, "No allocation
//! per tick").
//!
//! Every loop binary installs [`CountingAllocator`] as its global allocator: the system
//! allocator with a relaxed atomic increment per allocation, so a steady state that does
//! not allocate pays nothing for it. The transport tells its own apart: iceoryx2 0.10
//! allocates one `Rc` for every sample it loans (`SampleMutUninit::new`; upstream issue
//! eclipse-iceoryx/iceoryx2#101), which no caller can avoid, so [`Sender`] counts the
//! allocations inside its sends in [`transport_allocations`]. What remains is Lashless's
//! own, and the suite holds that to zero in every loop process.
//!
//! [`Sender`]: crate::io::ipc::Sender

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

/// The system allocator, counting allocations (and reallocations).
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static TRANSPORT: AtomicU64 = AtomicU64::new(0);
static SENDS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to `System`, which upholds the contract; the
// counter is a lock-free atomic that never allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the caller's layout contract is `System`'s.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: `ptr` was allocated by `System` with `layout` (every allocation here is).
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as for `realloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations so far in this process (0 where [`CountingAllocator`] is not installed).
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// The part of [`allocations`] made inside the transport's sends.
pub fn transport_allocations() -> u64 {
    TRANSPORT.load(Ordering::Relaxed)
}

/// The transport's sends so far.
pub fn transport_sends() -> u64 {
    SENDS.load(Ordering::Relaxed)
}

/// Runs `send` (one sample sent) and counts the allocations it made as the
/// transport's. Real-time path: two atomic loads and two adds.
pub(crate) fn in_transport<R>(send: impl FnOnce() -> R) -> R {
    let before = allocations();
    let r = send();
    TRANSPORT.fetch_add(allocations() - before, Ordering::Relaxed);
    SENDS.fetch_add(1, Ordering::Relaxed);
    r
}
