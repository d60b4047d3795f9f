//! The fuzz target's inputs as regression tests (docs/testing.md, "Fuzzing"): every seed of
//! `fuzz/seeds/scenario/` and every input the fuzzer found that once failed
//! (`fuzz/regressions/`, each a file of the target's bytes: the syntax byte, then the
//! document), run through the target's own body, `dh_cli::fuzzing::scenario_document`.

use std::path::Path;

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
