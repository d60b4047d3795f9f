//! Error kinds and exit codes.
//!
//! The binary uses `anyhow` for context; what the user got wrong is an [`InputError`]
//! somewhere in the chain (or a validation [`DhError`]) and exits with
//! [`EXIT_BAD_INPUT`]; anything else (a simulation that diverged, an output directory that
//! cannot be written) exits with [`EXIT_FAILURE`].

use std::cell::RefCell;
use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Once};

use dh_core::DhError;

/// Exit code of a run that failed for a reason other than its input (a simulation that
/// diverged, an I/O error while writing the outputs).
pub const EXIT_FAILURE: u8 = 1;

/// Exit code of bad input: command line, scenario file, `--set` value or a parameter that
/// fails validation. Nothing is written in that case.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Bad input, with a message that names the problem (file and line, or field and value).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError(pub String);

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for InputError {}

/// An [`anyhow::Error`] that exits with [`EXIT_BAD_INPUT`].
pub fn bad(message: impl Into<String>) -> anyhow::Error {
    anyhow::Error::new(InputError(message.into()))
}

/// Wraps a validation error of a scenario or configuration named `what` as bad input, and
/// any other [`DhError`] as a run failure, both with `what` as context.
pub fn dh_error(what: &str, e: DhError) -> anyhow::Error {
    if e.is_input() {
        bad(format!("{what}: {e}"))
    } else {
        anyhow::Error::new(e).context(format!("{what}: the simulation failed"))
    }
}

/// The panics of one command's runs (a sweep's, a fault map's), caught by [`catch_panic`]:
/// the first prints through the panic hook in place (Rust's own: the message and place,
/// and the backtrace with `RUST_BACKTRACE=1`), every later one is silent and only counted,
/// so that a plug-in that panics in every run prints its message once, not once a run. A
/// panic outside [`catch_panic`] (one that ends the command with exit 101) always prints.
#[derive(Debug)]
pub struct RunPanics {
    /// Whether one panic of these runs has been printed.
    printed: Arc<AtomicBool>,
    /// The panics caught.
    count: AtomicUsize,
}

impl Default for RunPanics {
    fn default() -> Self {
        Self::new()
    }
}

impl RunPanics {
    /// No panic yet. Installs (once a process) the hook that keeps the later panics quiet.
    pub fn new() -> Self {
        install_quiet_hook();
        Self {
            printed: Arc::new(AtomicBool::new(false)),
            count: AtomicUsize::new(0),
        }
    }

    /// How many runs panicked.
    pub fn count(&self) -> usize {
        self.count.load(Ordering::Relaxed)
    }
}

/// The line for the end of a command `count` of whose runs panicked, when more than one
/// did (so the later ones were not printed, [`RunPanics`]): how many, and `place`, where
/// each run's message is ("the error column of sweep.csv"). `None` for none or one.
pub fn panic_note(count: usize, place: &str) -> Option<String> {
    (count > 1).then(|| {
        format!(
            "note: {count} runs panicked; the panic printed above is the first, the others \
             were not printed: each run's message is in {place}"
        )
    })
}

thread_local! {
    /// The `printed` flag of the [`RunPanics`] whose run this thread is in (inside
    /// [`catch_panic`]), `None` outside every run.
    static IN_RUN: RefCell<Option<Arc<AtomicBool>>> = const { RefCell::new(None) };
}

/// Wraps the panic hook in place (once a process): a panic inside a run of a
/// [`RunPanics`] whose first panic has been printed prints nothing; any other panic goes to
/// the hook as before.
fn install_quiet_hook() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            let quiet = IN_RUN
                .try_with(|r| {
                    r.borrow()
                        .as_ref()
                        .is_some_and(|printed| printed.swap(true, Ordering::Relaxed))
                })
                .unwrap_or(false);
            if !quiet {
                previous(info);
            }
        }));
    });
}

/// Runs `f`, turning a panic in it (a bug of a plug-in, or of dh) into an error naming the
/// panic's message, for the runs of a sweep or a fault map: one panicking run becomes that
/// run's error (exit 1, the other runs written) instead of losing every run. The first
/// panic of `panics` prints its message and place to stderr (the panic hook) when it
/// happens; the later ones are counted only ([`RunPanics`]).
pub fn catch_panic<T>(
    panics: &RunPanics,
    f: impl FnOnce() -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    // A run that waits on other work may run another run on this thread: restored after.
    let outer = IN_RUN.with(|r| r.replace(Some(panics.printed.clone())));
    let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    IN_RUN.with(|r| *r.borrow_mut() = outer);
    caught.unwrap_or_else(|payload| {
        panics.count.fetch_add(1, Ordering::Relaxed);
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| (*s).to_owned())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "no message".to_owned());
        Err(anyhow::anyhow!(
            "the run panicked (a bug of a plug-in or of dh): {message}"
        ))
    })
}

/// The exit code for `err`: [`EXIT_BAD_INPUT`] if its chain holds an [`InputError`] or a
/// validation [`DhError`], else [`EXIT_FAILURE`].
pub fn exit_code(err: &anyhow::Error) -> u8 {
    for cause in err.chain() {
        if cause.is::<InputError>() {
            return EXIT_BAD_INPUT;
        }
        if let Some(e) = cause.downcast_ref::<DhError>() {
            return if e.is_input() {
                EXIT_BAD_INPUT
            } else {
                EXIT_FAILURE
            };
        }
    }
    EXIT_FAILURE
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes() {
        assert_eq!(exit_code(&bad("x")), EXIT_BAD_INPUT);
        assert_eq!(
            exit_code(&bad("x").context("while loading")),
            EXIT_BAD_INPUT
        );
        let run = DhError::NonFiniteState {
            time: 1.0,
            state: "position",
        };
        assert_eq!(exit_code(&dh_error("s", run)), EXIT_FAILURE);
        let invalid = dh_core::error::check_positive("plant.mass", -1.0).unwrap_err();
        let e = dh_error("scenario `x`", invalid);
        assert_eq!(exit_code(&e), EXIT_BAD_INPUT);
        assert!(e.to_string().contains("plant.mass"), "{e}");
        assert_eq!(exit_code(&anyhow::anyhow!("io")), EXIT_FAILURE);
    }

    #[test]
    fn the_panics_of_runs_are_errors_and_counted() {
        let panics = RunPanics::new();
        for i in 0..3 {
            let e =
                catch_panic(&panics, || -> anyhow::Result<()> { panic!("boom {i}") }).unwrap_err();
            assert_eq!(
                e.to_string(),
                format!("the run panicked (a bug of a plug-in or of dh): boom {i}")
            );
        }
        assert_eq!(catch_panic(&panics, || Ok(7)).unwrap(), 7);
        assert_eq!(panics.count(), 3);
        assert_eq!(RunPanics::new().count(), 0, "each command counts its own");
        assert_eq!(panic_note(0, "x"), None);
        assert_eq!(panic_note(1, "x"), None, "the one panic was printed");
        assert_eq!(
            panic_note(3, "the error field of faults.json").unwrap(),
            "note: 3 runs panicked; the panic printed above is the first, the others were not \
             printed: each run's message is in the error field of faults.json"
        );
    }
}
