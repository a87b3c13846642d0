//! The allocator's settings for the kernels' large blocks. At the paper preset a step's
//! activations and gradients are 20-40 MB apiece; glibc serves blocks that large with a fresh
//! `mmap` each time (its threshold stops at 32 MB), so every step faulted in and zeroed them
//! page by page and gave them back with `munmap`, whose TLB shootdown interrupts every other
//! core running the process. Kept in the heap, a freed block serves the next step's request.
//! The weights acting streams every frame are also moved onto 2 MB pages
//! ([`back_with_huge_pages`]).

// mallopt and madvise are C calls.
#![allow(unsafe_code)]

/// Makes glibc serve large blocks from the heap and keep freed memory for reuse: the process
/// holds on to its peak (what the next step needs again). Once, before the work starts and
/// before any other thread allocates; a no-op on other C libraries.
///
/// Every thread allocates from the one main heap. A thread of its own arena (the kernels'
/// pool, where an e2e step's second share runs) draws from 64 MB sub-heaps, and a sub-heap
/// left empty is unmapped whatever the trim threshold: each step's 20-40 MB activations and
/// gradients there were faulted in again, and that share's backward took longer than the
/// other's. Small blocks come from each thread's own cache, so the shared heap's lock is
/// rarely taken.
pub fn keep_large_blocks() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's tuning parameters; glibc takes it at
        // any time, from any thread, and it touches no memory of ours.
        #[allow(unsafe_code)]
        let ok = unsafe {
            libc::mallopt(libc::M_MMAP_MAX, 0) == 1
                && libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX) == 1
                && libc::mallopt(libc::M_ARENA_MAX, 1) == 1
        };
        if !ok {
            tracing::debug!("glibc refused the allocator settings; large blocks stay mmap'd");
        }
    }
}

/// Buffers below this stay as they are: a huge page is 2 MB, and only the layers that
/// stream from memory every frame (fc6 and fc7's 8-75 MB, the convolutions' weights)
/// gain.
const HUGE_MIN_BYTES: usize = 4 << 20;

/// Buffers asked about at most once before and those already backed, by (address, length).
static SEEN: std::sync::Mutex<Vec<((usize, usize), bool)>> = std::sync::Mutex::new(Vec::new());

/// Keys kept: a network's large buffers a few times over.
const SEEN_CAPACITY: usize = 64;

/// Asks the kernel to back `values` with 2 MB pages (Linux's `MADV_COLLAPSE`, from 6.1 on),
/// the second time the same buffer is asked about: acting streams its frozen fc weights and
/// laid-out convolutions from memory every frame, and on 4 KB pages a walk of the page table
/// every 64 cache lines slowed a 227-px frame measurably (glibc's `glibc.malloc.hugetlb=1`,
/// which backs the whole heap, ran it faster). The weights a training step has just
/// replaced are asked about once and left alone. A hint only: the values do not change, and
/// where the kernel refuses (an older one, no memory in 2 MB runs, THP switched off) the
/// buffer stays as it is. The memory stays in the heap once freed (`keep_large_blocks`), so a
/// later buffer at the same place keeps the pages.
pub fn back_with_huge_pages(values: &[f32]) {
    #[cfg(target_os = "linux")]
    {
        let _ = collapse_on_second_sight(values);
    }
    #[cfg(not(target_os = "linux"))]
    let _ = values;
}

/// Whether this sighting of the buffer `key` ((address, bytes)) is the one to back: the
/// second. The first is only noted; later ones find it done.
fn second_sight(key: (usize, usize)) -> bool {
    // A poisoned lock only means a panic elsewhere while it was held: the keys are whole.
    let mut seen = SEEN.lock().unwrap_or_else(|e| e.into_inner());
    match seen.iter_mut().find(|(k, _)| *k == key) {
        Some((_, true)) => false,
        Some((_, backed)) => {
            *backed = true;
            true
        }
        None => {
            if seen.len() >= SEEN_CAPACITY {
                seen.remove(0);
            }
            seen.push((key, false));
            false
        }
    }
}

/// The 2 MB-aligned range [start, end) the kernel was asked to back, if this call asked
/// and it agreed.
#[cfg(target_os = "linux")]
fn collapse_on_second_sight(values: &[f32]) -> Option<(usize, usize)> {
    use std::sync::atomic::{AtomicBool, Ordering};
    static REFUSED: AtomicBool = AtomicBool::new(false);
    const HUGE: usize = 2 << 20;
    // Linux's number for MADV_COLLAPSE (uapi asm-generic/mman-common.h); the libc crate does
    // not name it on every target.
    const MADV_COLLAPSE: libc::c_int = 25;
    let bytes = std::mem::size_of_val(values);
    let key = (values.as_ptr() as usize, bytes);
    if bytes < HUGE_MIN_BYTES || REFUSED.load(Ordering::Relaxed) || !second_sight(key) {
        return None;
    }
    let start = key.0.next_multiple_of(HUGE);
    let end = (key.0 + bytes) / HUGE * HUGE;
    if end <= start {
        return None;
    }
    // SAFETY: the range lies inside `values`, memory this process owns and keeps mapped;
    // MADV_COLLAPSE moves its contents into huge pages without changing them.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::madvise(start as *mut libc::c_void, end - start, MADV_COLLAPSE) };
    if rc == 0 {
        return Some((start, end));
    }
    let err = std::io::Error::last_os_error();
    // EINVAL: a kernel without MADV_COLLAPSE, or THP switched off; not worth asking again.
    if err.raw_os_error() == Some(libc::EINVAL) {
        REFUSED.store(true, Ordering::Relaxed);
    }
    tracing::debug!("no huge pages for a {bytes}-byte buffer: {err}");
    None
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

    /// The first sighting of a buffer is only noted, the second backs it with huge pages
    /// (where the kernel agrees: then its mapping shows them), later ones leave it; the
    /// values never change.
    #[test]
    fn a_buffer_met_twice_is_backed_with_huge_pages_and_keeps_its_values() {
        let values: Vec<f32> = (0..(12 << 20) / 4).map(|i| i as f32 * 0.5).collect();
        assert_eq!(
            collapse_on_second_sight(&values),
            None,
            "the first sighting"
        );
        let backed = collapse_on_second_sight(&values);
        assert_eq!(collapse_on_second_sight(&values), None, "done already");
        assert!(values.iter().enumerate().all(|(i, &v)| v == i as f32 * 0.5));
        let Some((start, end)) = backed else {
            // A kernel before 6.1, THP off, or no 2 MB runs free: the hint was refused.
            return;
        };
        assert!(end - start >= 8 << 20);
        let smaps = std::fs::read_to_string("/proc/self/smaps").unwrap();
        let mut huge_kb = None;
        let mut inside = false;
        for line in smaps.lines() {
            if let Some((range, _)) = line.split_once(' ').filter(|(r, _)| r.contains('-')) {
                let (a, b) = range.split_once('-').unwrap();
                let (a, b) = (usize::from_str_radix(a, 16), usize::from_str_radix(b, 16));
                inside = matches!((a, b), (Ok(a), Ok(b)) if a <= start && start < b);
            } else if let Some(kb) = line.strip_prefix("AnonHugePages:").filter(|_| inside) {
                huge_kb = kb
                    .trim()
                    .trim_end_matches(" kB")
                    .trim()
                    .parse::<usize>()
                    .ok();
            }
        }
        assert!(
            huge_kb.is_some_and(|kb| kb >= (end - start) >> 10),
            "the kernel agreed, yet the mapping shows {huge_kb:?} kB of huge pages"
        );
    }

    /// Minor page faults of the calling thread so far.
    fn thread_faults() -> i64 {
        // SAFETY: getrusage writes only the struct it is given.
        #[allow(unsafe_code)]
        unsafe {
            let mut usage: libc::rusage = std::mem::zeroed();
            assert_eq!(libc::getrusage(libc::RUSAGE_THREAD, &mut usage), 0);
            usage.ru_minflt
        }
    }

    /// Set in the fresh process of the test below, where the settings come first.
    const CHILD: &str = "NAVRL_HEAP_TEST_CHILD";

    /// Blocks of an e2e step's sizes (20-40 MB), freed and asked for again on a thread
    /// spawned after the settings, as the kernels' pool is: the memory is not faulted in
    /// again. In a process of its own, since which arena a thread gets depends on the
    /// threads that allocated before the settings (here, other tests').
    #[test]
    fn large_blocks_on_a_pool_thread_are_not_faulted_in_again() {
        if std::env::var_os(CHILD).is_none() {
            // The harness names a test by its path below the crate.
            let module = module_path!().split_once("::").map_or("", |m| m.1);
            let name = format!("{module}::large_blocks_on_a_pool_thread_are_not_faulted_in_again");
            let out = std::process::Command::new(std::env::current_exe().unwrap())
                .args([name.as_str(), "--exact", "--nocapture", "--test-threads=1"])
                .env(CHILD, "1")
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout).into_owned()
                + &String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success(), "the child process failed:\n{text}");
            assert!(text.contains("1 passed"), "the child ran no test:\n{text}");
            return;
        }
        keep_large_blocks();
        let faults = std::thread::spawn(|| {
            let mut per_round = vec![];
            for _ in 0..4 {
                let before = thread_faults();
                // Two at once, as a share's activation and its gradient.
                let a = vec![1u8; 40 << 20];
                let b = vec![2u8; 24 << 20];
                assert_eq!(a[a.len() - 1] + b[b.len() - 1], 3);
                per_round.push(thread_faults() - before);
            }
            per_round
        })
        .join()
        .unwrap();
        // 64 MB on 4 KB pages is 16,384 faults; a block served again from kept memory
        // faults none (calloc's zeroing writes pages already there).
        assert!(
            faults[1..].iter().all(|&f| f < 1_000),
            "minor faults per round: {faults:?}"
        );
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
