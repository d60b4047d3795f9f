//! Error kinds and exit codes.
//!
//! The binary uses `anyhow` for context; what the user got wrong is an [`InputError`]
//! somewhere in the chain (or a validation [`DhError`]) and exits with
//! [`EXIT_BAD_INPUT`]; anything else (a simulation that diverged, an output directory that
//! cannot be written) exits with [`EXIT_FAILURE`].

use std::fmt;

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

/// Runs `f`, turning a panic in it (a bug of a plug-in, or of dh) into an error naming the
/// panic's message, for the runs of a sweep or a fault map: one panicking run becomes that
/// run's error (exit 1, the other runs written) instead of losing every run. The panic hook
/// still prints the panic's message and place to stderr when it happens.
pub fn catch_panic<T>(f: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|payload| {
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
}
