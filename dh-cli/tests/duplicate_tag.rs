//! A binary that links a plug-in whose tag is one of dh's own: `dh_cli::run_from` refuses
//! to start (exit 2), whatever the command, and the message names the tag and dh's crate.

use std::process::ExitCode;

use serde::{Deserialize, Serialize};

/// A constant load registered under dh-plants' tag `constant`.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Clash {
    force: f64,
}

#[typetag::serde(name = "constant")]
impl dh_core::LoadModel for Clash {
    fn validate(&self) -> dh_core::Result<()> {
        Ok(())
    }
    fn force(&self, _t: f64, _x: f64, _v: f64) -> f64 {
        self.force
    }
}

#[test]
fn a_tag_registered_twice_stops_every_command() {
    let e = dh_core::registry::check().unwrap_err().to_string();
    assert!(e.contains("`constant`") && e.contains("dh-plants"), "{e}");
    for args in [
        &["dh", "scenario", "list"][..],
        &["dh", "--version"],
        &["dh", "simulate", "--help"],
    ] {
        assert_eq!(dh_cli::run_from(args), ExitCode::from(2), "{args:?}");
    }
}
