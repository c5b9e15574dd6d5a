//! The `behave` command line; everything it does lives in the library.

fn main() -> std::process::ExitCode {
    keep_freed_memory();
    behave::cli::main()
}

/// Training allocates and frees the same multi-megabyte buffers (tapes, packed weights,
/// gradients) every iteration. glibc's defaults serve each of them with a fresh `mmap` or give
/// the heap's top back to the kernel, so every iteration faults the pages in and zeroes them
/// again; served from a heap that keeps what was freed, they are reused, for a little more peak
/// memory (docs/PERFORMANCE.md, "What was around the kernel"). A process-wide choice, so the
/// binary makes it, not the library.
fn keep_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's parameters; called before any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_MAX, 0);
        libc::mallopt(libc::M_TRIM_THRESHOLD, i32::MAX);
        libc::mallopt(libc::M_TOP_PAD, 64 << 20);
    }
}
