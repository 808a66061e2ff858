//! How the binary's allocator treats freed memory.
//!
//! A training step or a rollout allocates and frees thousands of tensor buffers of a few MB.
//! By default glibc's malloc gives large freed blocks back to the kernel (unmapping them or
//! trimming the heap top) and the next buffer is faulted in again, page by page, zeroed by the
//! kernel: on the training bench a tenth of the process time was system time. Keeping freed
//! memory for reuse removes that; the process holds on to its peak heap instead.

/// Largest block glibc still serves from its heap instead of a fresh mapping (its cap on
/// 64-bit is 32 MiB).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
const HEAP_BLOCKS_UP_TO: libc::c_int = 32 << 20;

/// Tells malloc to serve blocks up to 32 MiB from its heap and never to trim the heap, so
/// freed tensor buffers are reused without page faults. Does nothing outside glibc.
pub fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes malloc's tuning parameters; it is called before any
    // thread of ours allocates concurrently, and glibc takes its own lock anyway.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, HEAP_BLOCKS_UP_TO);
        libc::mallopt(libc::M_TRIM_THRESHOLD, libc::c_int::MAX);
    }
}

#[cfg(all(test, target_os = "linux", target_env = "gnu"))]
mod tests {
    use super::*;

    /// Minor page faults of this thread while it `rounds` times fills eight 4 MiB buffers and
    /// frees them all, as a step does with its tensors (after one warm-up round).
    fn faults_of_refilled_buffers(rounds: usize) -> i64 {
        let faults = || {
            let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
            // SAFETY: getrusage writes one rusage into the pointer it is given.
            unsafe {
                libc::getrusage(libc::RUSAGE_THREAD, u.as_mut_ptr());
                u.assume_init().ru_minflt
            }
        };
        let round = || {
            let v: Vec<Vec<u8>> = (0..8).map(|_| vec![1u8; 4 << 20]).collect();
            std::hint::black_box(&v);
        };
        round();
        let before = faults();
        (0..rounds).for_each(|_| round());
        faults() - before
    }

    /// With glibc's starting thresholds (128 KiB; pinned here, since glibc raises them as it
    /// sees large blocks freed, which other tests in this process do) every freed buffer goes
    /// back to the kernel and every round faults its 8,192 pages in afresh; once freed memory
    /// is kept, later rounds cost next to none.
    #[test]
    fn freed_buffers_are_reused_without_page_faults() {
        let pages_per_round = 8 * (4 << 20) / 4096;
        // SAFETY: as in `keep_freed_memory`.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 128 << 10);
            libc::mallopt(libc::M_TRIM_THRESHOLD, 128 << 10);
        }
        let default = faults_of_refilled_buffers(4);
        keep_freed_memory();
        let kept = faults_of_refilled_buffers(4);
        assert!(
            default >= 4 * pages_per_round * 9 / 10,
            "glibc's starting thresholds faulted {default} pages in 4 rounds of {pages_per_round}"
        );
        assert!(
            kept < pages_per_round / 10,
            "{kept} page faults in 4 rounds once freed memory is kept"
        );
    }
}
