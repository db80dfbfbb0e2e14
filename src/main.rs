fn main() {
    std::process::exit(driveway::cli::run(std::env::args_os()));
}
