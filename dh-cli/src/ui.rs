//! Terminal output: quiet mode, progress bars and the worker pool.

use std::io::IsTerminal;
use std::time::Duration;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// How a command talks to the terminal and how many workers it uses.
#[derive(Debug, Clone, Copy)]
pub struct Ui {
    /// Print nothing but errors.
    pub quiet: bool,
    /// Draw progress bars (not quiet, not disabled, stderr is a terminal).
    pub progress: bool,
    /// Worker threads.
    pub jobs: usize,
}

impl Ui {
    /// The settings for the command-line flags; progress bars only on a terminal.
    pub fn new(quiet: bool, no_progress: bool, jobs: Option<usize>) -> Self {
        let jobs = jobs.unwrap_or_else(|| {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        });
        Self {
            quiet,
            progress: !quiet && !no_progress && std::io::stderr().is_terminal(),
            jobs,
        }
    }

    /// A progress bar of `len` steps with `message`, hidden unless progress is on.
    pub fn bar(&self, len: u64, message: &str) -> ProgressBar {
        if !self.progress {
            return ProgressBar::hidden();
        }
        let bar = ProgressBar::with_draw_target(Some(len), ProgressDrawTarget::stderr());
        let style = ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:32} {pos}/{len} {msg} (eta {eta})",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        bar.set_message(message.to_owned());
        bar.enable_steady_tick(Duration::from_millis(200));
        bar
    }

    /// Prints a line to stdout unless quiet.
    pub fn say(&self, line: impl AsRef<str>) {
        if !self.quiet {
            print_line(line.as_ref());
        }
    }

    /// A worker pool of `jobs` threads.
    pub fn pool(&self) -> anyhow::Result<rayon::ThreadPool> {
        Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(self.jobs)
            .build()?)
    }
}

/// Prints `text` and a newline to stdout. A closed pipe (`dh ... | head`) is not an error:
/// the rest of the output is dropped silently. Any other failure (`> /dev/full`: no space
/// left) is kept for [`take_stdout_error`], and the rest of the output dropped.
pub fn print_line(text: &str) {
    print_text(&format!("{text}\n"));
}

/// The first failure to write stdout other than a closed pipe, since the last
/// [`take_stdout_error`].
static STDOUT_ERROR: std::sync::Mutex<Option<std::io::Error>> = std::sync::Mutex::new(None);

/// Prints `text` to stdout as it is; a closed pipe is not an error, any other failure is
/// kept ([`print_line`]).
pub fn print_text(text: &str) {
    use std::io::Write;
    let mut failed = STDOUT_ERROR.lock().unwrap_or_else(|p| p.into_inner());
    if failed.is_some() {
        return;
    }
    let mut out = std::io::stdout().lock();
    if let Err(e) = out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        if e.kind() != std::io::ErrorKind::BrokenPipe {
            *failed = Some(e);
        }
    }
}

/// The failure to write stdout (other than a closed pipe) since the last call, if any, as
/// an error naming stdout: [`crate::run_from`] reports it and exits with 1, where the
/// command itself succeeded (`dh scenario show NAME > /dev/full` exited with 0).
pub fn take_stdout_error() -> Option<anyhow::Error> {
    let e = STDOUT_ERROR
        .lock()
        .unwrap_or_else(|p| p.into_inner())
        .take()?;
    Some(stdout_error(e))
}

/// `cannot write to stdout: WHY`.
fn stdout_error(e: std::io::Error) -> anyhow::Error {
    anyhow::Error::new(e).context("cannot write to stdout")
}

/// Prints clap's help, version or usage error `e` (help and version on stdout); a failure
/// to write stdout other than a closed pipe is returned, as by [`take_stdout_error`].
pub fn print_clap(e: &clap::Error) -> Option<anyhow::Error> {
    match e.print() {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Some(stdout_error(e)),
        _ => None,
    }
}

/// Prints `text` and a newline to stderr. A closed pipe (`dh ... 2>&1 | head`) is not an
/// error: `eprintln!` panicked there, turning any exit status into 101.
pub fn eprint_line(text: &str) {
    use std::io::Write;
    let mut err = std::io::stderr().lock();
    let _ = err
        .write_all(format!("{text}\n").as_bytes())
        .and_then(|()| err.flush());
}

/// A two-column table: label and value, aligned.
pub fn table(rows: &[(String, String)]) -> String {
    let w = rows
        .iter()
        .map(|(a, _)| a.chars().count())
        .max()
        .unwrap_or(0);
    rows.iter()
        .map(|(a, b)| format!("  {a:<w$}  {b}"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// A number with `sig` significant digits, in plain notation when reasonable.
pub fn sig(x: f64, digits: usize) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    if x == 0.0 {
        return "0".to_owned();
    }
    // The magnitude of the value as rounded: 0.9996 to 3 digits is 1.00, not 1.000.
    let rounded = dh_core::error::round_significant(x, digits.max(1));
    let mag = rounded.abs().log10().floor() as i32;
    if !(-4..=6).contains(&mag) {
        return format!("{:.*e}", digits.saturating_sub(1), x);
    }
    let decimals = (digits as i32 - 1 - mag).max(0) as usize;
    format!("{x:.decimals$}")
}

/// A count as the messages of dh write it: its thousands separated by commas (`999`,
/// `1,000`, `100,000`). Run indices, shard numbers (`--shard K/N`), seeds and values as
/// written are identifiers, not counts, and are written as given.
pub fn grouped(n: u128) -> String {
    group_digits(&n.to_string())
}

/// The digits `digits` (of any length) with their thousands separated by commas, as
/// [`grouped`] writes a count.
pub fn group_digits(digits: &str) -> String {
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// [`grouped`] of a `usize`.
pub fn count(n: usize) -> String {
    grouped(n as u128)
}

/// `n` things in words, the count [`grouped`]: `1 run`, `2 runs`, `100,000 runs`.
pub fn counted(n: usize, one: &str, many: &str) -> String {
    format!("{} {}", count(n), if n == 1 { one } else { many })
}

/// `n` worker threads in words: "1 thread", "2 threads".
pub fn threads(n: usize) -> String {
    counted(n, "thread", "threads")
}

/// Worker threads allowed per core: `--jobs` above this many times the cores is refused.
pub const JOBS_PER_CORE: usize = 4;

/// The largest `--jobs`: [`JOBS_PER_CORE`] times the machine's available parallelism.
pub fn max_jobs() -> usize {
    JOBS_PER_CORE
        * std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formatting() {
        assert_eq!(threads(1), "1 thread");
        assert_eq!(threads(2), "2 threads");
        assert_eq!(sig(0.000512, 3), "0.000512");
        assert_eq!(sig(228.345, 4), "228.3");
        assert_eq!(sig(19006.1, 3), "19006");
        assert_eq!(sig(1.2e9, 3), "1.20e9");
        assert_eq!(sig(0.0, 3), "0");
        // Rounding up to the next power of ten keeps the digits asked for.
        assert_eq!(sig(0.9996, 3), "1.00");
        assert_eq!(sig(9.9996, 3), "10.0");
        assert_eq!(sig(-0.09996, 2), "-0.10");
        let t = table(&[("a".into(), "1".into()), ("long".into(), "2".into())]);
        assert_eq!(t, "  a     1\n  long  2");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(1000), "1,000");
        assert_eq!(grouped(u128::from(u64::MAX)), "18,446,744,073,709,551,615");
        assert_eq!(counted(1, "run", "runs"), "1 run");
        assert_eq!(counted(100_000, "run", "runs"), "100,000 runs");
    }
}
