//! The conformance kit (feature `testkit`): proptest strategies for controller inputs and
//! valve layouts, the checks every implementation of a plug-in trait must pass, and a
//! counting allocator for the no-allocation checks.
//!
//! Each check is a function of the plug-in's description (or the plug-in itself, for the
//! stateless ones), what it is built against and a slice of inputs, returning
//! `Result<(), ConformanceError>`; the error names the check
//! ([`ConformanceError::check`], e.g. `force_controller::deterministic`) and says what
//! differed. The inputs come from the strategies of [`strategy`] inside a `proptest!`
//! test, whose body `?`s the checks (proptest turns the error into a failing, shrunk case):
//!
//! | module | checks |
//! |---|---|
//! | [`force_controller`] | `commands_valid`, `deterministic`, `clones_independent`, `healthy_conditions_neutral`, `faults_respected`, `extreme_inputs`, `no_allocation`, `errors_name_field` |
//! | [`estimator`] | `predict_writes_every_candidate`, `near_true_solution`, `subset_matches_predict`, `bounds_bracket`, `no_allocation` |
//! | [`outer_loop`] | `deterministic`, `clones_independent`, `no_allocation`, `finite_output`, `linear_model_valid` |
//! | [`velocity_filter`] | `deterministic`, `clones_independent`, `no_allocation`, `finite_output`, `starts_at_rest` |
//! | [`valve`] | `table_builds`, `flows_monotone` |
//! | [`plant`] | `deterministic`, `finite_state` |
//! | [`models`] (trajectories, friction, loads) | `trajectory_finite`, `friction_opposes_motion`, `load_finite` |
//!
//! Each module's `conforms` (all but [`models`], whose checks take the plug-in itself) runs its checks that need nothing more than the inputs (every
//! check but `no_allocation`, which needs the counting allocator, and `errors_name_field`,
//! which needs a bad description).
//!
//! The no-allocation checks count the allocations of the current thread with
//! [`CountingAllocator`], which a test binary installs as its global allocator with
//! [`counting_allocator!`] at top level. A binary has one global allocator, so put these
//! tests in a test binary of their own (a file of `tests/`, or a `[[test]]` target) unless
//! the binary can share it: the allocator counts nothing while no check is measuring. The
//! checks fail with a message saying so when the allocator is not installed.
//!
//! `docs/testing.md` shows a complete test file.

mod alloc;
pub mod estimator;
pub mod force_controller;
pub mod models;
pub mod outer_loop;
pub mod plant;
mod stepped;
pub mod strategy;
pub mod valve;
pub mod velocity_filter;

use std::fmt;

pub use self::alloc::{allocations_during, counting_allocator_installed, CountingAllocator};
#[doc(inline)]
pub use crate::counting_allocator;
/// The proptest crate the strategies are written for, at the version dh uses.
pub use proptest;

/// A failed conformance check: which check, and what the plug-in did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConformanceError {
    check: &'static str,
    message: String,
}

impl ConformanceError {
    /// A failure of `check` (the check's path inside the kit, e.g.
    /// `force_controller::deterministic`), described by `message`.
    pub fn new(check: &'static str, message: impl Into<String>) -> Self {
        Self {
            check,
            message: message.into(),
        }
    }

    /// The check that failed, e.g. `force_controller::deterministic`.
    pub fn check(&self) -> &'static str {
        self.check
    }

    /// What the plug-in did.
    pub fn message(&self) -> &str {
        &self.message
    }
}

impl fmt::Display for ConformanceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "conformance check `{}` failed: {}",
            self.check, self.message
        )
    }
}

impl std::error::Error for ConformanceError {}

/// The result of a conformance check.
pub type Conformance = Result<(), ConformanceError>;

/// Checks that a build `result` of a bad description is an error naming its field: an
/// `Err` whose [`DhError::field`](crate::core::DhError::field) is a non-empty `Some`, so
/// that the scenario can prefix the place (`controller.n_cand`). For any plug-in trait:
/// `error_names_field(bad.build(&ctx))`.
pub fn error_names_field<T>(result: crate::core::Result<T>) -> Conformance {
    names_field("error_names_field", result)
}

fn names_field<T>(check: &'static str, result: crate::core::Result<T>) -> Conformance {
    match result {
        Ok(_) => Err(ConformanceError::new(
            check,
            "the bad description was accepted: build returned Ok",
        )),
        Err(e) => match e.field() {
            Some(f) if !f.is_empty() => Ok(()),
            _ => Err(ConformanceError::new(
                check,
                format!(
                    "the error `{e}` names no field (its `field()` is {:?})",
                    e.field()
                ),
            )),
        },
    }
}

/// The plug-in a description's `build` gave, or the failure of `check`: the description
/// does not build.
fn built<T>(check: &'static str, result: crate::core::Result<T>) -> Result<T, ConformanceError> {
    result.map_err(|e| ConformanceError::new(check, format!("the description does not build: {e}")))
}

/// Fails `check` unless there is at least one input.
fn need_inputs(check: &'static str, n: usize) -> Conformance {
    if n == 0 {
        Err(ConformanceError::new(check, "no inputs to check with"))
    } else {
        Ok(())
    }
}

/// One call of a check: its name (`plant::deterministic`), the description under test
/// (`C` is the plug-in trait's `dyn` description), what it is built against (`X`) and the
/// inputs, of which there is at least one. Each module implements its checks as methods of
/// its `Run`, and [`checks!`] writes the public function of each.
struct Run<'a, C: ?Sized, X, I> {
    check: &'static str,
    config: &'a C,
    ctx: &'a X,
    inputs: &'a [I],
}

impl<'a, C: ?Sized, X, I> Run<'a, C, X, I> {
    /// The call of `check`, or its failure if there are no inputs.
    fn new(
        check: &'static str,
        config: &'a C,
        ctx: &'a X,
        inputs: &'a [I],
    ) -> Result<Self, ConformanceError> {
        need_inputs(check, inputs.len())?;
        Ok(Self {
            check,
            config,
            ctx,
            inputs,
        })
    }

    /// The check's failure, described by `message`.
    fn fail(&self, message: impl Into<String>) -> ConformanceError {
        ConformanceError::new(self.check, message)
    }

    /// The plug-in a build gave, or the check's failure: the description does not build.
    fn built<T>(&self, result: crate::core::Result<T>) -> Result<T, ConformanceError> {
        built(self.check, result)
    }
}

/// Writes the public checks of a module:
///
/// ```text
/// "MODULE": CONFIG, CONTEXT, INPUT;
/// /// doc
/// fn conforms = [A, B, ...];
/// stepped: "OUTPUTS" for "INPUTS", method "METHOD";   (optional)
/// /// doc
/// fn NAME;                                          (any number)
/// ```
///
/// Each check is a `pub fn NAME(config: &dyn CONFIG, ctx: &CONTEXT, inputs: &[INPUT]) ->
/// Conformance` that calls the method `NAME` of its [`Run`] (the check `MODULE::NAME`).
/// `conforms` runs the checks listed, in turn. `stepped:` adds the checks shared by
/// stepped runtimes ([`stepped`]): `deterministic`, `clones_independent` and
/// `no_allocation`, their docs naming the module's outputs, inputs and per-input method.
macro_rules! checks {
    (
        $module:literal: $config:ident, $ctx:ty, $input:ty;
        $(#[$conforms_doc:meta])* fn conforms = [$($check:ident),+ $(,)?];
        $(stepped: $outputs:literal for $inputs:literal, method $method:literal;)?
        $($(#[$doc:meta])* fn $name:ident;)*
    ) => {
        $crate::testkit::checks!(@each $module, $config, $ctx, $input;
            $(
                #[doc = concat!(
                    "Two builds of the description give the same ", $outputs, " for the \
                     same ", $inputs, ", bit for bit."
                )]
                fn deterministic;
                #[doc = concat!(
                    "Stepping a clone does not change the original: made after the first \
                     half of the ", $inputs, ", the clone steps through all of them, and the \
                     original then gives on the second half the ", $outputs, " a second \
                     build with the same history gives (so this check assumes \
                     [`deterministic`])."
                )]
                fn clones_independent;
                #[doc = concat!(
                    "No call of `", $method, "` allocates: the allocations of the current \
                     thread during each call, counted by the \
                     [`CountingAllocator`](crate::testkit::CountingAllocator), are zero. \
                     Needs the counting allocator \
                     ([`counting_allocator!`](crate::testkit::counting_allocator))."
                )]
                fn no_allocation;
            )?
            $($(#[$doc])* fn $name;)*
        );

        $(#[$conforms_doc])*
        pub fn conforms(
            config: &dyn $config,
            ctx: &$ctx,
            inputs: &[$input],
        ) -> $crate::testkit::Conformance {
            $($check(config, ctx, inputs)?;)+
            Ok(())
        }
    };
    (@each $module:literal, $config:ident, $ctx:ty, $input:ty;
        $($(#[$doc:meta])* fn $name:ident;)*) => {
        $(
            $(#[$doc])*
            pub fn $name(
                config: &dyn $config,
                ctx: &$ctx,
                inputs: &[$input],
            ) -> $crate::testkit::Conformance {
                const CHECK: &str = concat!($module, "::", stringify!($name));
                $crate::testkit::Run::new(CHECK, config, ctx, inputs)?.$name()
            }
        )*
    };
}

use checks;

/// `n` allocations in a check's message: "1 allocation", "3 allocations".
fn allocations(n: usize) -> String {
    format!("{n} allocation{}", if n == 1 { "" } else { "s" })
}

/// Fails `check` unless the counting allocator is installed.
fn need_allocator(check: &'static str) -> Conformance {
    if counting_allocator_installed() {
        Ok(())
    } else {
        Err(ConformanceError::new(
            check,
            "the counting allocator is not installed: invoke `dh::testkit::counting_allocator!();` \
             at the top level of the test binary",
        ))
    }
}

/// The bits of each field of `m`, for bitwise comparisons.
fn measurement_bits(m: &crate::core::Measurements) -> [u64; 7] {
    [
        m.time,
        m.position,
        m.velocity,
        m.pressure_a,
        m.pressure_b,
        m.supply_pressure,
        m.tank_pressure,
    ]
    .map(f64::to_bits)
}
