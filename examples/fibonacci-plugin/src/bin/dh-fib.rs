//! `dh-fib`: the complete `dh` command line, knowing this crate's plug-in tags too.

fn main() -> std::process::ExitCode {
    // Keeps the plug-in crate linked, so typetag registers its tags.
    dh_example_fibonacci::link();
    dh_cli::run()
}
