//! What the native binaries ask of their process: that the C allocator keep the memory they
//! free for their next frame instead of handing it back to the kernel; and how they write their
//! notes to a reader who may have gone ([`note!`](crate::note)).
//!
//! A simulated frame allocates and frees some 100 MB of buffers (ray profiles and speckle
//! fields at a sensor's native bins). glibc maps blocks that large afresh and trims its heap on
//! free, so every frame faulted its pages in again: a quarter of a native frame went to page
//! faults and TLB flushes (`perf record` of `radar-ism simulate`, 2026-12-17). wasm's allocator
//! never returns memory, so this is native only.

/// glibc's largest mmap threshold (`DEFAULT_MMAP_THRESHOLD_MAX` on 64-bit): blocks up to it come
/// from the heap and are reused.
const MMAP_THRESHOLD_BYTES: i32 = 32 << 20;

/// Asks the C allocator to serve blocks up to 32 MB from its heap and never to trim the heap
/// back to the kernel, for the rest of the process (its peak footprint is kept, not grown).
/// The CLI calls it first; a program using the library may too. Returns whether the allocator
/// took both settings (false where it is not glibc's: nothing changes there).
pub fn retain_freed_memory() -> bool {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: `mallopt` only sets two of the allocator's tuning parameters; both are
        // documented as safe to change at any time, with memory already allocated.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
        }
    }
    #[cfg(not(all(target_os = "linux", target_env = "gnu")))]
    {
        false
    }
}

/// Writes a line of progress or a note to standard error and ignores a failure to: the notes
/// are for a reader who may have gone (`radar-ism infer ... 2>&1 | head -1`), and the run and
/// its files go on without one, where `eprintln!` panicked and lost the batch.
#[macro_export]
macro_rules! note {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

#[cfg(test)]
mod tests {
    /// Minor page faults of this thread so far.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn minor_faults() -> i64 {
        let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
        // SAFETY: `getrusage` fills the struct it is given; a zeroed `rusage` is a valid one.
        let usage = unsafe {
            assert_eq!(libc::getrusage(libc::RUSAGE_THREAD, usage.as_mut_ptr()), 0);
            usage.assume_init()
        };
        usage.ru_minflt
    }

    #[test]
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    fn a_block_freed_and_asked_for_again_is_not_faulted_in_again() {
        assert!(super::retain_freed_memory());
        let block = || std::hint::black_box(vec![7u8; 24 << 20]);
        drop(block());
        let before = minor_faults();
        let again = block();
        let faults = minor_faults() - before;
        assert!(again.iter().all(|&b| b == 7));
        // 24 MB are 6,144 pages: handed back to the kernel, each would fault once more.
        assert!(faults < 600, "{faults} page faults for a block this thread freed");
    }
}
