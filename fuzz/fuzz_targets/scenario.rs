//! Fuzzes scenario parsing and building: the first byte picks the syntax (even: TOML,
//! odd: JSON), the rest is the document. A document that parses and builds is run for at
//! most 20 ms of simulated time. Nothing may panic, and a run that succeeds must have
//! finite metrics. Instructions: docs/testing.md, "Fuzzing".
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&selector, rest)) = data.split_first() else {
        return;
    };
    let Ok(text) = std::str::from_utf8(rest) else {
        return;
    };
    dh_cli::fuzzing::scenario_document(selector, text);
});
