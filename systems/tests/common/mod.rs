//! A global allocator that counts allocations, for the zero-allocation
//! tests. Each test binary installs it with
//! `#[global_allocator] static GLOBAL: common::Counting = common::Counting;`
//! and holds one test, so that no other test's allocations are counted.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

pub struct Counting;

static ALLOCS: AtomicU64 = AtomicU64::new(0);

/// Allocations (and reallocations) so far.
pub fn allocations() -> u64 {
    ALLOCS.load(Ordering::Relaxed)
}

#[allow(unsafe_code, reason = "a counting global allocator must implement GlobalAlloc")]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Five walkers at frame `f`, with a small deterministic wobble (two of
/// them close enough to share gates; those two wrap around every 8 s, so
/// tracks die and are born).
#[allow(dead_code, reason = "each test binary uses part of this module")]
pub fn walkers(f: u32, out: &mut Vec<glam::DVec2>) {
    use glam::DVec2;
    out.clear();
    let t = f as f64 / 15.0;
    let wobble = |k: f64| 0.03 * (t * 7.0 + k).sin();
    out.push(DVec2::new(6.0 - 0.5 * t % 4.0, 1.0 + wobble(0.0)));
    out.push(DVec2::new(6.3 - 0.5 * t % 4.0, 1.4 + wobble(1.0)));
    out.push(DVec2::new(4.0 + wobble(2.0), -2.0 + 0.3 * (t * 0.5).sin()));
    out.push(DVec2::new(8.0, 3.0 + wobble(3.0)));
    out.push(DVec2::new(3.0 + 0.2 * (t * 0.3).cos(), -4.0));
}
