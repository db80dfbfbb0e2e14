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
    }
    std::process::exit(driveway::cli::run(args));
}
