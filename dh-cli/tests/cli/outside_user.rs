//! What an outside user (docs only, a crate of their own) reported: each case failed before
//! its fix.

use crate::Dir;

/// The identifier's band is open at both ends, and both refusals say so.
#[test]
fn the_band_refusal_states_the_open_range() {
    let d = Dir::new();
    for band in ["0.8", "0", "-0.1"] {
        d.refuses_set(
            &format!("fault_handling.identifier={{type=\"flow_balance\", band={band}}}"),
            &["band", "must lie in (0, 0.75)"],
        );
    }
}
