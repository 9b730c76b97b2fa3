//! The `nodus` binary: see `nodus --help`. All logic lives in the library (`nodus::cli`).

fn main() -> std::process::ExitCode {
    nodus::cli::main()
}
