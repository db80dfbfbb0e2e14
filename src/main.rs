fn main() {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    // A headless command piped into `head` ends quietly when the reader goes, as other
    // command-line tools do, instead of panicking on the next line it prints. The editor
    // keeps Rust's default (errors on write, no signal).
    #[cfg(unix)]
    if args.get(1).is_some_and(|a| a != "edit") {
        // SAFETY: resetting a signal's disposition to the default before any thread starts.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
        // glibc raises its mmap threshold each time a large block is freed, after which the
        // stages' big tables come from per-thread arenas that are never given back: a fixed
        // 4 MB threshold gives the per-span tables back when freed (-15 % peak on a
        // 200k-triangle hall). 256 kB saved 10 % more but doubled the page faults of a
        // drag's replanning (+15 % CPU).
        #[cfg(target_env = "gnu")]
        // SAFETY: a malloc setting, changed before any thread starts or allocates in earnest.
        unsafe {
            libc::mallopt(libc::M_MMAP_THRESHOLD, 4 << 20);
        }
    }
    std::process::exit(driveway::cli::run(args));
}
