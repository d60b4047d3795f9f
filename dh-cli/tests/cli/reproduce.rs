//! `dh reproduce --quick`: the report.

use crate::{has_keys, Dir};

#[test]
fn reproduce_quick_writes_the_report() {
    let d = Dir::new();
    let stdout = d.ok(&["reproduce", "--quick", "--out", "out/p"]);
    assert!(stdout.contains("QUICK"));
    let html = d.text("out/p/report.html");
    assert!(html.contains("QUICK MODE"));
    assert!(html.matches("<svg").count() >= 10, "figures inline");
    assert!(
        !html.contains("<img") && !html.contains("<?xml"),
        "self-contained"
    );
    let md = d.text("out/p/report.md");
    assert!(md.contains("| experiment | quantity | paper | measured | deviation | agreement |"));
    let r = d.json("out/p/results.json");
    assert_eq!(r["mode"], "quick");
    let rows = r["rows"].as_array().unwrap();
    assert!(rows.len() >= 12);
    for row in rows {
        has_keys(
            row,
            &[
                "experiment",
                "quantity",
                "paper",
                "measured",
                "deviation_percent",
            ],
        );
        assert!(row["measured"].is_number(), "{row}");
        // The unit is the one the measured text shows (the position steps' overshoot, in
        // per cent, had an empty unit).
        let unit = row["unit"].as_str().unwrap();
        let text = row["measured_text"].as_str().unwrap();
        let shown = text.split_once(' ').map_or("", |(_, u)| u);
        assert_eq!(unit, shown, "{row}");
    }
    for needle in [
        "180 rad/s",
        "228 rad/s",
        "0.52 mm",
        "0.73 mm",
        "0.0023 s",
        "0.0032 s",
        "35 %",
    ] {
        assert!(md.contains(needle), "{needle} in the report");
    }
    for f in [
        "tracking-250kg/summary.json",
        "tracking-500kg/trace.csv",
        "bode-700mpa/bode.json",
        "bode-1200mpa/bode.svg",
        "robust/robust.json",
        "bode.svg",
    ] {
        assert!(d.join(&format!("out/p/{f}")).exists(), "{f}");
    }
}
