//! `dh sweep`: the whole grid, exact ranges, a range too large, fault outcomes, figures of
//! many lines.

use crate::common::words;
use crate::{has_keys, Dir, METRIC_KEYS};

#[test]
fn sweep_runs_the_whole_grid() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "sweep paper-250kg --vary plant.mass=250,500 --vary controller.n_cand=2:6:2 \
         --set run.duration=0.2 -j 2 --out out/w",
    ));
    assert!(stdout.contains("4 runs"));
    let csv = d.text("out/w/sweep.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 5);
    let header: Vec<&str> = lines[0].split(',').collect();
    for c in [
        "plant.mass",
        "controller.n_cand",
        "max_position_error_m",
        "reference_peak_velocity_m_per_s",
        "performance_index_s",
        "performance_index_simulated_peak_s",
        "max_valve_switching_frequency_hz",
        "supply_j",
        "throttling_loss_j",
        "efficiency",
    ] {
        assert!(header.contains(&c), "{c}");
    }
    let svg = d.text("out/w/sweep-switches.svg");
    assert!(svg.contains("valve switches") && svg.contains("</svg>"));
    assert!(lines[1].starts_with("0,250,2,"), "{}", lines[1]);
    assert!(lines[4].starts_with("3,500,6,"), "{}", lines[4]);
    let j = d.json("out/w/sweep.json");
    let runs = j["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 4);
    for r in runs {
        has_keys(&r["metrics"], &METRIC_KEYS);
        has_keys(&r["values"], &["plant.mass", "controller.n_cand"]);
        assert!(r["error"].is_null());
        // No faults, no fault handling: no `faults` (the file as it was).
        assert!(r.get("faults").is_none(), "{r}");
    }
    assert_eq!(runs[3]["values"]["plant.mass"], 500);
}

#[test]
fn the_grid_table_shows_the_chosen_metric() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "sweep paper-force-700mpa --vary plant.mass=400,500 --metric max_force_error_n \
         --set run.duration=0.02 -j 1 --out out/f",
    ));
    assert!(stdout.contains("2 runs on 1 thread in"), "{stdout}");
    let rows: Vec<&str> = stdout.lines().collect();
    let head = rows.iter().position(|l| l.contains("plant.mass")).unwrap();
    assert!(
        rows[head].trim_end().ends_with("max_force_error_n"),
        "{stdout}"
    );
    // A force scenario's first sample holds the reference's initial step: 2000 N.
    for row in &rows[head + 1..head + 3] {
        assert!(row.trim_end().ends_with(" 2000"), "{row}");
    }
}

#[test]
fn a_monte_carlo_summary_prints_counts_whole() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "sweep paper-250kg --vary plant.mass=normal:250:10 --samples 2 --metric valve_switches \
         --set run.duration=1.05 -j 1 --out out/m",
    ));
    let line = stdout
        .lines()
        .find(|l| l.contains("valve_switches over 2 runs"))
        .unwrap();
    assert!(!line.contains(".0"), "{line}");
    assert!(line.contains("min ") && line.contains(", max "), "{line}");
}

#[test]
fn a_monte_carlo_summary_prints_the_median_of_an_even_count() {
    let d = Dir::new();
    let stdout = d.ok(&words(
        "sweep paper-250kg --vary plant.mass=uniform:200:500 --samples 4 --seed 3 \
         --metric valve_switches --set run.duration=0.6 -j 1 --out out/m",
    ));
    let j = d.json("out/m/sweep.json");
    let mut v: Vec<u64> = j["runs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            let s = r["metrics"]["valve_switches"].as_object().unwrap();
            s.values().map(|x| x.as_u64().unwrap()).sum()
        })
        .collect();
    v.sort_unstable();
    // The mean of the middle two (the upper one was printed), the fraction kept.
    let median = (v[1] + v[2]) as f64 / 2.0;
    let text = if median.fract() == 0.0 {
        format!("{median:.0}")
    } else {
        dh_cli::ui::sig(median, 4)
    };
    let line = stdout.lines().find(|l| l.contains("over 4 runs")).unwrap();
    assert!(
        line.contains(&format!(", median {text},")),
        "{text} in {line}"
    );
    assert!(line.contains(&format!("min {},", v[0])), "{line}");
    assert!(line.ends_with(&format!("max {}", v[3])), "{line}");
}

#[test]
fn sweep_ranges_are_exact() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_dh"))
        .args([
            "-q",
            "sweep",
            "paper-force-700mpa",
            "--set",
            "run.duration=0.02",
        ])
        .args(["--vary", "plant.encoder_resolution=1e-10:4e-10:4", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    let values: Vec<f64> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    // Four distinct values, not four zeros rounded to 9 decimals.
    assert_eq!(values, [1e-10, 2e-10, 3e-10, 4e-10]);
}

#[test]
fn a_huge_range_is_refused_before_it_is_built() {
    let dir = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_dh"))
        .args([
            "sweep",
            "paper-250kg",
            "--vary",
            "plant.mass=250:500:100000000",
            "--out",
        ])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("N = 100,000,000") && err.contains("100,000 runs"),
        "{err}"
    );
    // No gigabytes of values first: the refusal is immediate.
    assert!(t0.elapsed().as_secs_f64() < 5.0);
}

#[test]
fn a_fault_sweep_keeps_each_runs_fault_outcome() {
    let d = Dir::new();
    d.ok(&words(
        "-q sweep paper-250kg --fault pa:3:stuck_closed@0.55 \
         --vary fault_handling.mode=none,identify --set run.duration=0.7 --no-plots --out f",
    ));
    // --no-plots: the tables alone.
    assert!(!d.join("f/sweep-switches.svg").exists());
    let j = d.json("f/sweep.json");
    let runs = j["runs"].as_array().unwrap();
    for (r, mode) in runs.iter().zip(["none", "identify"]) {
        assert_eq!(r["faults"]["mode"], mode, "{r}");
        let f = &r["faults"]["faults"][0];
        assert_eq!(
            (f["path"].as_str(), f["valve"].as_u64()),
            (Some("pa"), Some(3))
        );
        has_keys(
            f,
            &[
                "fault_effective_at_s",
                "identified_at_s",
                "identification_delay_s",
                "suspected_at_s",
            ],
        );
        assert!(f["fault_effective_at_s"].as_f64().is_some(), "{f}");
    }
    assert!(runs[0]["faults"]["faults"][0]["identified_at_s"].is_null());
}

/// The point counts of the polylines of colour `stroke` (the first line's, `#1F77B4`).
fn polyline_lengths(svg: &str, stroke: &str) -> Vec<usize> {
    svg.split("<polyline")
        .skip(1)
        .filter(|p| p.contains(&format!("stroke=\"{stroke}\"")))
        .map(|p| {
            let pts = p
                .split("points=\"")
                .nth(1)
                .unwrap()
                .split('"')
                .next()
                .unwrap();
            pts.split_whitespace().count()
        })
        .collect()
}

#[test]
fn grid_and_samples_draw_each_run_as_a_point_and_join_the_medians() {
    let d = Dir::new();
    // 3 values along the first key x 4 samples: the line joined 12 points in run order,
    // a zig-zag through the samples of each value.
    d.ok(&words(
        "-q sweep paper-250kg --vary controller.switch_weight=0,10,20 \
         --vary plant.mass=uniform:200:300 --samples 4 --seed 1 --set run.duration=0.6 \
         --out mc",
    ));
    let svg = d.text("mc/sweep-switches.svg");
    assert!(
        svg.contains("points: each run. Lines join, in the order")
            && svg.contains("of controller.switch_weight, the medians (switches and error)"),
        "the note"
    );
    // The legend's sample is 2 points; the line has one point per value, not per run.
    assert_eq!(polyline_lengths(&svg, "#1F77B4").iter().max(), Some(&3));
    assert_eq!(svg.matches("<circle").count(), 12);
    // A grid alone has no such note: its lines join the runs.
    d.ok(&words(
        "-q sweep paper-250kg --vary controller.switch_weight=0,10,20 --set run.duration=0.6 \
         --out g",
    ));
    let svg = d.text("g/sweep-switches.svg");
    assert!(!svg.contains("points: each run"));
    assert_eq!(polyline_lengths(&svg, "#1F77B4").iter().max(), Some(&3));
}

#[test]
fn a_line_every_run_of_which_failed_is_named_in_the_note() {
    let d = Dir::new();
    // A rod as thick as the piston fails validation in both of its runs (switch weight 0
    // and 20): that line has no point, and the figures left it out silently.
    let sweep = "sweep paper-250kg --vary controller.switch_weight=0,20 \
                 --vary cylinder.piston_diameter=0.04,0.025 --vary cylinder.rod_diameter=0.02,0.03 \
                 --set run.duration=0.6";
    let run = |extra: &str, code: i32| {
        let out = d.dh(&words(&format!("-q {sweep} {extra}")));
        assert_eq!(
            out.status.code(),
            Some(code),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    run("--out w", 1);
    // Runs 3 and 7 fail: both in shard 2.
    run("--shard 1/2 --out s1", 0);
    run("--shard 2/2 --out s2", 1);
    let out = d.dh(&words("-q merge s1 s2 --out m"));
    assert_eq!(out.status.code(), Some(1));
    for dir in ["w", "m"] {
        for f in ["sweep.svg", "sweep-switches.svg"] {
            let svg = d.text(&format!("{dir}/{f}"));
            assert!(
                svg.contains("no line for 0.025, 0.03: every run failed"),
                "{dir}/{f}"
            );
            assert!(!svg.contains("no line for 0.04"), "{dir}/{f}");
        }
    }
    // Monte Carlo: the combination's legend entry says so.
    let out = d.dh(&words(
        "-q sweep paper-250kg --vary cylinder.piston_diameter=0.04,0.025 \
         --vary cylinder.rod_diameter=0.02,0.03 --vary plant.mass=uniform:200:300 \
         --samples 2 --set run.duration=0.6 --out mc",
    ));
    assert_eq!(out.status.code(), Some(1));
    let svg = d.text("mc/sweep.svg");
    assert!(svg
        .contains("cylinder.piston_diameter=0.025, cylinder.rod_diameter=0.03 (every run failed)"));
    assert!(!svg.contains("0.02 (every run failed)"));
    // Its line of the histogram is not drawn (it was, flat along zero runs): the only lines
    // of its colour (the fourth, #D62728) are the legend's samples of 2 points; the other
    // combinations' lines are drawn.
    let failed = polyline_lengths(&svg, "#D62728");
    assert!(
        !failed.is_empty() && failed.iter().all(|&n| n <= 2),
        "{failed:?}"
    );
    assert!(polyline_lengths(&svg, "#1F77B4").iter().any(|&n| n > 2));
}

#[test]
fn more_lines_than_colours_keep_the_extremes_and_say_what_is_left_out() {
    let d = Dir::new();
    // 3 x 4 = 12 lines over controller.n_cand (2 points each).
    d.ok(&words(
        "-q sweep paper-250kg --vary controller.n_cand=2,6 --vary plant.mass=250,300,350 \
         --vary plant.bulk_modulus=7e8:1.4e9:4 --set run.duration=0.6 --out l",
    ));
    let j = d.json("l/sweep.json");
    // The line (mass, bulk modulus) with the highest error and the one with the lowest.
    let mut peaks: Vec<(f64, String)> = Vec::new();
    for r in j["runs"].as_array().unwrap() {
        let v = &r["values"];
        let label = format!("{}, {}", v["plant.mass"], v["plant.bulk_modulus"]);
        let e = r["metrics"]["max_position_error_m"].as_f64().unwrap();
        match peaks.iter_mut().find(|p| p.1 == label) {
            Some(p) => p.0 = p.0.max(e),
            None => peaks.push((e, label)),
        }
    }
    peaks.sort_by(|a, b| a.0.total_cmp(&b.0));
    assert_eq!(peaks.len(), 12);
    for f in ["sweep.svg", "sweep-switches.svg"] {
        let svg = d.text(&format!("l/{f}"));
        assert!(svg.contains("8 of 12 lines shown"), "{f}");
        assert!(svg.contains("Not shown (4; all in sweep.csv)"), "{f}");
        assert!(svg.contains("lines: plant.mass, plant.bulk_modulus"), "{f}");
        // The legend in significant digits: 9.333e8, not 933333333.3333334.
        assert!(svg.contains("9.333e8") && !svg.contains("933333333"), "{f}");
    }
    let svg = d.text("l/sweep.svg");
    let shown = |label: &str| {
        let l = label
            .replace("933333333.3333334", "9.333e8")
            .replace("1166666666.6666667", "1.167e9")
            .replace("1400000000", "1.4e9")
            .replace("700000000", "7e8");
        // A legend entry (the list of lines not shown indents its entries).
        svg.contains(&format!(">\n{l}\n</text>"))
    };
    assert!(shown(&peaks[11].1), "the worst line {}", peaks[11].1);
    assert!(shown(&peaks[0].1), "the best line {}", peaks[0].1);
}
