//! The `behave` command line; everything it does lives in the library.

fn main() -> std::process::ExitCode {
    behave::cli::main()
}
