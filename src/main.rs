//! The `ripley` binary: parses the command line, runs one command, maps errors to an
//! exit code. `anyhow` lives here and in `cli/`, nowhere in the library.

mod cli;

use clap::Parser;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU8, Ordering};

/// The process's allocator: mimalloc, or glibc's malloc when `RIPLEY_ALLOCATOR=system`.
///
/// glibc gives each thread that allocates under contention an arena of its own and
/// seldom returns their memory: under waves of concurrent API requests RSS climbed and
/// stayed (docs/RELIABILITY.md, "Memory"). mimalloc returns freed pages to the system.
/// The switch is read once, at the first allocation, with `getenv` (which does not
/// allocate), so every block is freed by the allocator that made it.
struct SelectedAllocator;

const UNDECIDED: u8 = 0;
const MIMALLOC: u8 = 1;
const SYSTEM: u8 = 2;

static CHOICE: AtomicU8 = AtomicU8::new(UNDECIDED);

impl SelectedAllocator {
    fn choice() -> u8 {
        match CHOICE.load(Ordering::Relaxed) {
            UNDECIDED => {
                // SAFETY: the name is a NUL-terminated literal; the value is only read
                // here, before any thread of ours could change the environment.
                let value = unsafe { libc::getenv(c"RIPLEY_ALLOCATOR".as_ptr()) };
                // SAFETY: getenv returned a NUL-terminated string or null.
                let system =
                    !value.is_null() && unsafe { std::ffi::CStr::from_ptr(value) } == c"system";
                let choice = if system { SYSTEM } else { MIMALLOC };
                CHOICE.store(choice, Ordering::Relaxed);
                choice
            }
            decided => decided,
        }
    }
}

// SAFETY: every call is forwarded to one of two allocators that uphold GlobalAlloc's
// contract, and always the same one (the choice never changes once made).
unsafe impl GlobalAlloc for SelectedAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded with the caller's layout.
        unsafe {
            match Self::choice() {
                SYSTEM => System.alloc(layout),
                _ => mimalloc::MiMalloc.alloc(layout),
            }
        }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        // SAFETY: forwarded with the caller's layout.
        unsafe {
            match Self::choice() {
                SYSTEM => System.alloc_zeroed(layout),
                _ => mimalloc::MiMalloc.alloc_zeroed(layout),
            }
        }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from the same allocator, chosen once for the process.
        unsafe {
            match Self::choice() {
                SYSTEM => System.dealloc(ptr, layout),
                _ => mimalloc::MiMalloc.dealloc(ptr, layout),
            }
        }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        // SAFETY: `ptr` came from the same allocator, chosen once for the process.
        unsafe {
            match Self::choice() {
                SYSTEM => System.realloc(ptr, layout, new_size),
                _ => mimalloc::MiMalloc.realloc(ptr, layout, new_size),
            }
        }
    }
}

#[global_allocator]
static ALLOCATOR: SelectedAllocator = SelectedAllocator;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
