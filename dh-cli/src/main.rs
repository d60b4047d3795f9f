//! `dh`: the command line of the dh digital hydraulics framework. Everything is in the
//! library [`dh_cli`]; this binary only runs it.

fn main() -> std::process::ExitCode {
    dh_cli::run()
}
