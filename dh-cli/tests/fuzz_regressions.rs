//! The fuzz target's inputs as regression tests (docs/testing.md, "Fuzzing"): every seed of
//! `fuzz/seeds/scenario/` and every input the fuzzer found that once failed
//! (`fuzz/regressions/`, each a file of the target's bytes: the syntax byte, then the
//! document), run through the target's own body, `dh_cli::fuzzing::scenario_document`.

use std::path::Path;
use std::time::Instant;

use dh_cli::fuzzing::{scenario_document, Outcome};

/// Every file of `dir` (relative to the workspace), with its bytes.
fn inputs(dir: &str) -> Vec<(String, Vec<u8>)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(dir);
    let mut out: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| {
            let p = e.unwrap().path();
            (p.display().to_string(), std::fs::read(&p).unwrap())
        })
        .collect();
    out.sort();
    out
}

/// The target on `bytes`, as libFuzzer calls it.
fn run(bytes: &[u8]) -> Option<Outcome> {
    let (&selector, rest) = bytes.split_first()?;
    let text = std::str::from_utf8(rest).ok()?;
    Some(scenario_document(selector, text))
}

#[test]
fn every_seed_runs() {
    let seeds = inputs("fuzz/seeds/scenario");
    assert!(seeds.len() >= 14, "{}", seeds.len());
    for (name, bytes) in seeds {
        assert_eq!(run(&bytes), Some(Outcome::Ran), "{name}");
    }
}

#[test]
fn every_input_the_fuzzer_found_is_handled() {
    for (name, bytes) in inputs("fuzz/regressions") {
        if name.ends_with(".md") {
            continue;
        }
        // No panic is the test; what it ends in is reported.
        let outcome = run(&bytes);
        println!("{name}: {outcome:?}");
    }
}

/// The only finding of a 27-minute fuzz run (a libFuzzer timeout, not a panic):
/// `binary-4x4-ncand` at `plant.integration_step = 2.5e-10`, whose 20 ms are 8e7 RK4 steps,
/// within the work limits and about a minute long. Minimised by hand: the seed of
/// `paper-250kg` with only the step changed does the same. The target now builds such a
/// document and does not run it (`MAX_FUZZ_STEPS`).
#[test]
fn a_legal_but_long_run_is_built_and_not_run() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let found = std::fs::read(
        dir.join("fuzz/regressions/timeout-7feca0db717f610803b5beb4da536c33f97aa7e4"),
    )
    .unwrap();
    let seed =
        std::fs::read_to_string(dir.join("fuzz/seeds/scenario/paper-250kg.toml.seed")).unwrap();
    let minimal = seed.replace("integration_step = 2.5e-5", "integration_step = 2.5e-10");
    assert_ne!(minimal, seed);
    let t0 = Instant::now();
    assert_eq!(run(&found), Some(Outcome::TooLong));
    assert_eq!(run(minimal.as_bytes()), Some(Outcome::TooLong));
    let wall = t0.elapsed().as_secs_f64();
    assert!(wall < 5.0, "{wall} s");
}
