//! The settings of the process allocator, mimalloc, which the `latentfusion` binary and the benches
//! install as their global allocator.
#![allow(unsafe_code)]

use libmimalloc_sys::{mi_option_set, mi_option_t};

/// `mi_option_purge_delay` of mimalloc.h (v3, the one libmimalloc-sys 0.1 builds): the enum's 16th
/// entry, which libmimalloc-sys does not name (the test below checks the defaults around it).
const PURGE_DELAY: mi_option_t = 15;

/// Tells mimalloc never to hand freed pages back to the kernel. A paper-128 training step allocates
/// 2.6 GB of tensor buffers; with the default delay their pages go back between uses and are faulted
/// in again (70,700 page faults in 3 steps against 1,400, 1.2x the step time: docs/performance.md).
/// The process keeps its peak memory. Call first in main, before other threads start.
pub fn keep_freed_pages() {
    // SAFETY: mi_option_set stores an option value (not thread safe: called before any thread starts).
    unsafe { mi_option_set(PURGE_DELAY, -1) }
}

#[cfg(test)]
mod tests {
    use libmimalloc_sys::mi_option_get;

    use super::*;

    #[test]
    fn purge_delay_is_the_option_between_its_neighbours() {
        // mimalloc v3's defaults (options.c): eager_commit_delay 1, purge_delay 1000 ms, use_numa_nodes 0.
        if std::env::var_os("MIMALLOC_PURGE_DELAY").is_some() {
            eprintln!("MIMALLOC_PURGE_DELAY is set: the default cannot be checked");
            return;
        }
        // SAFETY: mi_option_get reads an option value.
        let around = unsafe { [PURGE_DELAY - 1, PURGE_DELAY, PURGE_DELAY + 1].map(|o| mi_option_get(o)) };
        assert_eq!(around, [1, 1000, 0]);
    }
}
