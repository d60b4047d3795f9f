//! The body of the cargo-fuzz target `fuzz/fuzz_targets/scenario.rs`, here so that the
//! inputs it found are regression tests of the normal suite (`dh-cli/tests/fuzz_regressions.rs`)
//! running exactly the same code. See docs/testing.md, "Fuzzing".

use dh_core::{Metrics, Simulation, Trace};

use crate::scenario::{Format, Resolved, Source};

/// The longest simulated time (s) a fuzzed document runs for: 20 sensor samples of 1 ms.
pub const MAX_FUZZ_DURATION: f64 = 0.02;

/// The most plant integration steps a fuzzed run may take (`Simulation::integration_steps`):
/// about half a second, well inside libFuzzer's `-timeout=10`. A document that asks for
/// more (a 20 ms run at `plant.integration_step = 2.5e-10` is 8e7 steps, legal and about a
/// minute) is built but not run: long legal work is the work limits' concern (docs/cli.md,
/// "Limits on the work of a run"), not a fault the fuzzer should report as a timeout.
pub const MAX_FUZZ_STEPS: u64 = 1_000_000;

/// How far a fuzzed document got.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Refused while parsing or applying overrides.
    Unparsed,
    /// Parsed, refused while building (validation).
    Refused,
    /// Built; not run, as it would take more than [`MAX_FUZZ_STEPS`] integration steps.
    TooLong,
    /// Built; the run stopped with an error (a state that left its bounds).
    Failed,
    /// Built and ran; every metric and trace number is finite.
    Ran,
}

/// Parses `text` (TOML if `selector` is even, JSON if odd) as a scenario, builds it and runs
/// it for at most [`MAX_FUZZ_DURATION`] (if that takes at most [`MAX_FUZZ_STEPS`]). Panics
/// (the fuzzer's finding) if anything panics, or if a run that succeeds has a non-finite
/// number in its trace or metrics.
pub fn scenario_document(selector: u8, text: &str) -> Outcome {
    let src = Source {
        label: "fuzz".to_owned(),
        default_name: "fuzz".to_owned(),
        text: text.to_owned(),
        format: if selector % 2 == 0 {
            Format::Toml
        } else {
            Format::Json
        },
        builtin: false,
    };
    let Ok(mut resolved) = Resolved::unchecked(&src, &[]) else {
        return Outcome::Unparsed;
    };
    let run = &mut resolved.scenario.run;
    let cap = match run.duration {
        Some(d) if d.is_finite() && d > 0.0 => d.min(MAX_FUZZ_DURATION),
        _ => MAX_FUZZ_DURATION,
    };
    run.duration = Some(cap);
    let Ok(sim) = resolved.scenario.build() else {
        return Outcome::Refused;
    };
    if sim.integration_steps() > MAX_FUZZ_STEPS {
        return Outcome::TooLong;
    }
    run_checked(sim)
}

/// Runs `sim` and checks that every number of a successful run is finite.
fn run_checked(mut sim: Simulation) -> Outcome {
    let Ok(trace) = sim.run() else {
        return Outcome::Failed;
    };
    if let Some(what) = non_finite(&trace, &sim.metrics()) {
        panic!("non-finite {what}");
    }
    Outcome::Ran
}

/// The first number of a run that is not finite, with its name and, for a trace row, its
/// time (`pressure A = NaN at t = 0.012`, `metric rms_position_error_m = inf`); `None` if
/// every one is finite. It reads each row's time, references, states, measurements, force
/// reference and prediction, then every metric. The check of the fuzz target and of the
/// mutation property test (docs/testing.md).
pub fn non_finite(trace: &Trace, metrics: &Metrics) -> Option<String> {
    for row in &trace.rows {
        let (s, p) = (&row.state, &row.prediction);
        for (name, v) in [
            ("time", row.time),
            ("reference", row.reference),
            ("reference rate", row.reference_rate),
            ("position", s.position),
            ("velocity", s.velocity),
            ("pressure A", s.pressure_a),
            ("pressure B", s.pressure_b),
            ("force", s.force),
            ("measured position", row.measured_position),
            ("estimated velocity", row.estimated_velocity),
            ("measured pressure A", row.measured_pressure_a),
            ("measured pressure B", row.measured_pressure_b),
            ("force reference", row.force_reference),
            ("predicted pressure A", p.pressure_a),
            ("predicted pressure B", p.pressure_b),
            ("predicted force", p.force),
            ("pressure reference A", p.pressure_a_ref),
            ("pressure reference B", p.pressure_b_ref),
        ] {
            if !v.is_finite() {
                return Some(format!("{name} = {v} at t = {}", row.time));
            }
        }
    }
    let m = metrics;
    [
        ("max_position_error_m", m.max_position_error_m),
        ("rms_position_error_m", m.rms_position_error_m),
        ("performance_index_s", m.performance_index_s),
        (
            "performance_index_simulated_peak_s",
            m.performance_index_simulated_peak_s,
        ),
        (
            "reference_peak_velocity_m_per_s",
            m.reference_peak_velocity_m_per_s,
        ),
        ("peak_velocity_m_per_s", Some(m.peak_velocity_m_per_s)),
        ("max_force_error_n", Some(m.max_force_error_n)),
    ]
    .into_iter()
    .find_map(|(name, v)| {
        v.filter(|v| !v.is_finite())
            .map(|v| format!("metric {name} = {v}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_finite_names_the_first_such_number() {
        let resolved = crate::scenario::load("paper-250kg", &["run.duration=0.005"]).unwrap();
        let mut sim = resolved.scenario.build().unwrap();
        let mut trace = sim.run().unwrap();
        let mut metrics = sim.metrics();
        assert_eq!(non_finite(&trace, &metrics), None);
        metrics.rms_position_error_m = Some(f64::INFINITY);
        assert_eq!(
            non_finite(&trace, &metrics).as_deref(),
            Some("metric rms_position_error_m = inf")
        );
        let row = &mut trace.rows[2];
        row.prediction.force = f64::NAN;
        let expected = format!("predicted force = NaN at t = {}", row.time);
        assert_eq!(non_finite(&trace, &metrics), Some(expected));
    }
}
