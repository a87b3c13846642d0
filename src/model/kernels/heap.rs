//! The allocator's settings for the kernels' large blocks. At the paper preset a step's
//! activations and gradients are 20-40 MB apiece; glibc serves blocks that large with a fresh
//! `mmap` each time (its threshold stops at 32 MB), so every step faulted in and zeroed them
//! page by page and gave them back with `munmap`, whose TLB shootdown interrupts every other
//! core running the process. Kept in the heap, a freed block serves the next step's request.

/// Makes glibc serve large blocks from the heap and keep freed memory for reuse: the process
/// holds on to its peak (what the next step needs again). Once, before the work starts; a
/// no-op on other C libraries.
pub fn keep_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's tuning parameters; glibc takes it at
        // any time, from any thread, and it touches no memory of ours.
        #[allow(unsafe_code)]
        let ok = unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
        };
        if !ok {
            tracing::debug!("glibc refused the allocator settings; large blocks stay mmap'd");
        }
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Bytes glibc holds in mmap'd blocks (the process's whole allocator: other tests' blocks
    /// count too, so the check is on a block far larger than any of theirs).
    fn mapped() -> usize {
        // SAFETY: mallinfo2 only reads the allocator's counters.
        #[allow(unsafe_code)]
        unsafe {
            libc::mallinfo2().hblkhd
        }
    }

    /// A paper-scale activation (40 MB), freed and asked for again, as a training step does
    /// on the learner's thread: never mmap'd.
    #[test]
    fn a_large_block_comes_from_the_heap() {
        keep_large_blocks();
        std::thread::spawn(|| {
            for _ in 0..3 {
                let before = mapped();
                let block = vec![1u8; 40 << 20];
                assert!(mapped() < before + (20 << 20), "a 40 MB block was mmap'd");
                assert_eq!(block[block.len() - 1], 1);
            }
        })
        .join()
        .unwrap();
    }
}
