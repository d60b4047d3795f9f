//! Sweeps beyond one machine: `dh sweep --shard K/N` and `dh merge` give the whole sweep's
//! rows exactly; Monte Carlo samples do not depend on `--jobs` or sharding; a sample that
//! fails validation is a row; `dh merge` refuses what is not one shard of each slice of one
//! sweep.

use serde_json::Value;
use std::path::Path;

mod common;
use common::{dh, words};

/// Runs `dh ARGS` and expects exit code `code`.
fn expect(dir: &Path, code: i32, args: &[&str]) -> String {
    let out = dh(dir, args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(code), "dh {args:?}: {err}");
    assert!(!err.contains("panicked"), "dh {args:?}: {err}");
    err
}

/// Runs `dh ARGS --out out`, expects exit code 2, no `out`, and every needle in the message.
fn refused(dir: &Path, args: &[&str], needles: &[&str]) {
    let mut args = args.to_vec();
    args.extend_from_slice(&["--out", "out"]);
    let err = expect(dir, 2, &args);
    assert!(err.starts_with("error: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "dh {args:?}: `{n}` in {err}");
    }
    assert!(!dir.join("out").exists(), "dh {args:?} wrote output");
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    serde_json::from_str(&text).unwrap()
}

/// The runs of a `sweep.json`, each without its own wall time.
fn runs(dir: &Path) -> Vec<Value> {
    let mut j = json(&dir.join("sweep.json"));
    let mut runs = j["runs"].as_array_mut().unwrap().clone();
    for r in &mut runs {
        if let Some(run) = r["run"].as_object_mut() {
            assert!(run.remove("wall_s").is_some());
        }
    }
    runs
}

/// The top-level fields of a `sweep.json` but the runs and the machine's (jobs, wall time).
fn header(dir: &Path) -> Value {
    let mut j = json(&dir.join("sweep.json"));
    let o = j.as_object_mut().unwrap();
    for k in ["runs", "jobs", "wall_s"] {
        assert!(o.remove(k).is_some(), "{k}");
    }
    j
}

/// The rows of a `sweep.csv` without the `wall_s` column.
fn rows(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("sweep.csv")).unwrap();
    let wall = r
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "wall_s")
        .unwrap();
    let mut out = vec![r
        .headers()
        .unwrap()
        .iter()
        .map(str::to_owned)
        .collect::<Vec<_>>()];
    for rec in r.records() {
        out.push(
            rec.unwrap()
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != wall)
                .map(|(_, f)| f.to_owned())
                .collect(),
        );
    }
    out
}

fn with<'a>(base: &[&'a str], more: &[&'a str]) -> Vec<&'a str> {
    base.iter().chain(more).copied().collect()
}

#[test]
fn three_shards_merge_into_the_whole_sweep() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let sweep = words(
        "-q sweep paper-250kg --vary plant.mass=250,375,500 --vary controller.n_cand=2,6 \
         --set run.duration=0.8",
    );
    expect(d, 0, &with(&sweep, &["-j", "2", "--out", "whole"]));
    for k in 1..=3 {
        let shard = format!("{k}/3");
        let out = format!("s{k}");
        expect(
            d,
            0,
            &with(&sweep, &["-j", "1", "--shard", &shard, "--out", &out]),
        );
        let j = json(&d.join(&out).join("sweep.json"));
        let held: Vec<u64> = (k - 1..6).step_by(3).collect();
        assert_eq!(j["shard"]["index"], k);
        assert_eq!(j["shard"]["count"], 3);
        assert_eq!(j["shard"]["runs"], serde_json::json!(held));
        assert_eq!(j["total_runs"], 6);
        assert_eq!(j["runs"].as_array().unwrap().len(), 2);
        // A shard draws no figure (a whole-grid figure of its few rows): the merge does.
        assert!(!d.join(&out).join("sweep.svg").exists());
        assert!(!d.join(&out).join("sweep-switches.svg").exists());
    }
    // In any order.
    expect(d, 0, &words("-q merge s3 s1 s2 --out merged"));
    let (whole, merged) = (d.join("whole"), d.join("merged"));
    assert_eq!(runs(&merged), runs(&whole));
    assert_eq!(runs(&whole).len(), 6);
    assert_eq!(header(&merged), header(&whole));
    assert_eq!(header(&whole)["shard"], Value::Null);
    assert_eq!(rows(&merged), rows(&whole));
    assert_eq!(
        json(&merged.join("sweep.json"))["jobs"],
        3,
        "the shards' sum"
    );
    // Two grid keys: a heat map, the same one from the same rows.
    let svg = std::fs::read_to_string(whole.join("sweep.svg")).unwrap();
    assert!(svg.contains("<rect") && svg.contains("plant.mass") && svg.contains("375"));
    assert!(svg.contains("max position error (mm)"));
    assert_eq!(
        std::fs::read_to_string(merged.join("sweep.svg")).unwrap(),
        svg
    );
    // The trade-off figure too (the merge used to leave it out): the whole sweep's files.
    let names = |dir: &Path| {
        let mut n: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        n.sort();
        n
    };
    assert_eq!(names(&merged), names(&whole));
    let switches = std::fs::read_to_string(whole.join("sweep-switches.svg")).unwrap();
    assert!(
        switches.contains("lines: controller.n_cand"),
        "one line per n_cand, the key named in the note"
    );
    assert_eq!(
        std::fs::read_to_string(merged.join("sweep-switches.svg")).unwrap(),
        switches
    );
    // Another metric for the merged plot.
    expect(
        d,
        0,
        &words("-q merge s1 s2 s3 --metric valve_switches --out m2"),
    );
    let svg = std::fs::read_to_string(d.join("m2/sweep.svg")).unwrap();
    assert!(svg.contains("valve switches"), "the merge's --metric");
    // --no-plots: the tables alone, the same rows.
    expect(d, 0, &words("-q merge s1 s2 s3 --no-plots --out m3"));
    assert_eq!(
        names(&d.join("m3")),
        [".dh-output", "sweep.csv", "sweep.json"]
    );
    assert_eq!(rows(&d.join("m3")), rows(&whole));
}

#[test]
fn monte_carlo_is_the_same_for_any_jobs_and_shards_and_keeps_failed_samples() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    // A mass from -200 to 600 kg: some samples (2 of the 6 of seed 1) fail validation and
    // are rows with errors.
    let sweep = words(
        "-q sweep paper-250kg --vary controller.n_cand=2,6 --vary plant.mass=uniform:-200:600 \
         --samples 6 --seed 1 --set run.duration=0.8",
    );
    let err = expect(d, 1, &with(&sweep, &["-j", "1", "--out", "j1"]));
    assert!(
        err.contains("runs failed") && err.contains("plant.mass"),
        "{err}"
    );
    expect(d, 1, &with(&sweep, &["-j", "2", "--out", "j2"]));
    for k in 1..=2 {
        let out = dh(
            d,
            &with(
                &sweep,
                &["--shard", &format!("{k}/2"), "--out", &format!("s{k}")],
            ),
        );
        assert!(matches!(out.status.code(), Some(0 | 1)), "{out:?}");
    }
    expect(d, 1, &words("-q merge s2 s1 --out merged"));
    let (j1, j2, merged) = (d.join("j1"), d.join("j2"), d.join("merged"));
    assert_eq!(runs(&j1), runs(&j2));
    assert_eq!(runs(&merged), runs(&j1));
    assert_eq!(rows(&merged), rows(&j1));
    assert_eq!(header(&merged), header(&j1));

    let runs = runs(&j1);
    assert_eq!(runs.len(), 12);
    let failed: Vec<&Value> = runs.iter().filter(|r| !r["error"].is_null()).collect();
    assert!(
        !failed.is_empty() && failed.len() < runs.len(),
        "{}",
        failed.len()
    );
    for r in &runs {
        let mass = r["values"]["plant.mass"].as_f64().unwrap();
        assert!((-200.0..=600.0).contains(&mass));
        // A failed sample is a row with its values and its error, and no metrics.
        assert_eq!(r["error"].is_null(), mass > 0.0, "{r}");
        if mass <= 0.0 {
            assert!(r["metrics"].is_null());
            assert!(r["error"].as_str().unwrap().contains("plant.mass"), "{r}");
        }
    }
    // Grid x samples: run i is combination i / 6, sample i mod 6, and every combination
    // runs the same samples.
    for (i, r) in runs.iter().enumerate() {
        assert_eq!(r["sample"], i % 6);
        assert_eq!(r["values"]["controller.n_cand"], if i < 6 { 2 } else { 6 });
        assert_eq!(
            r["values"]["plant.mass"],
            runs[i % 6]["values"]["plant.mass"]
        );
    }
    let csv = rows(&j1);
    assert_eq!(
        &csv[0][..4],
        ["run", "sample", "controller.n_cand", "plant.mass"]
    );
    // Scatter and histogram.
    let svg = std::fs::read_to_string(j1.join("sweep.svg")).unwrap();
    assert!(
        svg.contains("over plant.mass") && svg.contains("distribution of"),
        "plots"
    );

    // Another seed, other values.
    expect(
        d,
        0,
        &with(
            &sweep[..10],
            &["2", "--set", "run.duration=0.8", "--out", "seed2"],
        ),
    );
    let other = self::runs(&d.join("seed2"));
    assert_ne!(other[0]["values"], runs[0]["values"]);
}

#[test]
fn merge_refuses_what_is_not_one_sweep_whole() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let sweep = words("-q sweep paper-250kg --vary plant.mass=250,300,350 --set run.duration=0.05");
    for k in 1..=3 {
        expect(
            d,
            0,
            &with(
                &sweep,
                &["--shard", &format!("{k}/3"), "--out", &format!("a{k}")],
            ),
        );
    }
    // Another sweep: one more override.
    expect(
        d,
        0,
        &with(
            &sweep,
            &words("--set plant.bulk_modulus=1e9 --shard 2/3 --out b2"),
        ),
    );
    expect(d, 0, &with(&sweep, &["--shard", "1/2", "--out", "half1"]));
    expect(d, 0, &with(&sweep, &["--out", "whole"]));
    let a1 = json(&d.join("a1/sweep.json"));
    let b2 = json(&d.join("b2/sweep.json"));
    assert_ne!(a1["sweep_id"], b2["sweep_id"]);
    assert_eq!(
        a1["sweep_id"],
        json(&d.join("whole/sweep.json"))["sweep_id"]
    );

    refused(d, &["merge", "a1", "a2"], &["missing shard 3/3"]);
    refused(d, &["merge", "a2"], &["missing shards 1/3, 3/3"]);
    refused(
        d,
        &["merge", "a1", "a2", "a3", "a2"],
        &["given twice", "a2"],
    );
    refused(
        d,
        &["merge", "a1", "b2", "a3"],
        &["different sweeps", "`a1`", "`b2`"],
    );
    refused(
        d,
        &["merge", "a1", "half1"],
        &["different numbers of shards"],
    );
    refused(d, &["merge", "a1", "a2", "a3", "whole"], &["not a shard"]);
    refused(
        d,
        &["merge", "a1", "a2", "nope"],
        &["nope", "not a sweep shard"],
    );
    std::fs::write(d.join("a3/sweep.json"), "{}").unwrap();
    refused(d, &["merge", "a1", "a2", "a3"], &["a3/sweep.json"]);
    let err = expect(d, 2, &words("merge a1 a2 a1 --out a1"));
    assert!(err.contains("--out"), "{err}");
    refused(
        d,
        &["merge", "a1", "--metric", "nope"],
        &["--metric", "max_position_error_m"],
    );
}

#[test]
fn bad_shards_and_monte_carlo_flags_are_refused_alike_in_every_shard() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let sweep = ["sweep", "paper-250kg", "--vary", "plant.mass=250,300"];
    for shard in ["0/3", "4/3", "a/3", "3", "1/0", "1/-2", "1/3/4"] {
        refused(d, &with(&sweep, &["--shard", shard]), &["--shard"]);
    }
    refused(
        d,
        &with(&sweep, &["--metric", "max_error"]),
        &["--metric", "performance_index_s"],
    );
    // Every value is checked in every shard: run 1 (mass -1) is in shard 2 only.
    for k in ["1/2", "2/2"] {
        refused(
            d,
            &[
                "sweep",
                "paper-250kg",
                "--vary",
                "plant.mass=250,-1",
                "--shard",
                k,
            ],
            &["plant.mass"],
        );
    }
    // The run limit is the whole sweep's, not a shard's.
    refused(
        d,
        &words(
            "sweep paper-250kg --vary plant.mass=1:2:60000 --vary controller.n_cand=1,2 \
             --shard 1/1000",
        ),
        &[
            "120,000 runs (60,000 values of plant.mass x 2 values of controller.n_cand)",
            "100,000 runs",
        ],
    );
    refused(
        d,
        &words("sweep paper-250kg --vary plant.mass=uniform:1:2 --samples 100001"),
        &["--samples", "100,001 samples", "100,000 runs"],
    );
    refused(
        d,
        &with(&sweep, &["--samples", "4"]),
        &["--samples", "distribution"],
    );
    refused(d, &with(&sweep, &["--seed", "4"]), &["--seed"]);
    let random = ["sweep", "paper-250kg", "--vary", "plant.mass=normal:250:10"];
    refused(d, &random, &["--samples"]);
    refused(d, &with(&random, &["--samples", "0"]), &["--samples"]);
    refused(d, &with(&random, &["--samples", "x"]), &["--samples"]);
    refused(
        d,
        &words("sweep paper-250kg --vary controller.n_cand=uniform:1:5 --samples 2"),
        &["controller.n_cand", "real number"],
    );
    refused(
        d,
        &words("sweep paper-250kg --vary plant.mass=normal:250:-1 --samples 2"),
        &["SD"],
    );
    refused(
        d,
        &words(
            "sweep paper-250kg --vary plant.mass=250,300 --vary plant.mass=uniform:1:2 \
             --samples 2",
        ),
        &["varied twice"],
    );
    // A wildcard and a path it covers set the same value: PA's count twice.
    refused(
        d,
        &words("sweep binary-4x4-ncand --vary valve.*.bits=3,4 --vary valve.pa.bits=2,3"),
        &["--vary valve.pa.bits", "--vary valve.*.bits sets too"],
    );
}

#[test]
fn values_that_fail_only_together_are_a_row_with_their_error_in_their_shard() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    // Each value alone is valid; 5000 s at a 2.5 us step is 2e9 plant steps, over the
    // limit of a run. Shard 4/4 holds that combination alone (the other long one is never
    // run here); the values are checked once each, not every combination built.
    let sweep = words(
        "-q sweep paper-250kg --vary run.duration=0.01,5000 \
         --vary plant.integration_step=2.5e-5,2.5e-6",
    );
    let err = expect(d, 1, &with(&sweep, &["--shard", "4/4", "--out", "s4"]));
    assert!(err.contains("1 of 1 run failed"), "{err}");
    let r = &runs(&d.join("s4"))[0];
    assert_eq!(r["index"], 3);
    assert!(r["metrics"].is_null());
    assert!(
        r["error"].as_str().unwrap().contains("integration steps"),
        "{r}"
    );
    assert_eq!(r["values"]["run.duration"], 5000);
    // A value that fails alone is refused in every shard, the value named.
    refused(
        d,
        &with(
            &sweep[..5],
            &[
                "--vary",
                "plant.integration_step=2.5e-5,-1",
                "--shard",
                "1/4",
            ],
        ),
        &["--vary plant.integration_step=-1"],
    );
}

#[test]
fn merge_prints_the_wall_time_it_writes_to_sweep_json() {
    // It printed the merge's own time beside sweep.json's `wall_s`, the shards' sum.
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    for k in 1..=2 {
        let line = format!(
            "-q sweep paper-250kg --vary plant.mass=250,300,350 --set run.duration=0.01 \
             --shard {k}/2 --out s{k}"
        );
        expect(d, 0, &words(&line));
    }
    let out = dh(d, &words("merge s1 s2 --out m"));
    assert!(out.status.success());
    let stdout = String::from_utf8(out.stdout).unwrap();
    let wall = json(&d.join("m/sweep.json"))["wall_s"].as_f64().unwrap();
    let sum: f64 = ["s1", "s2"]
        .iter()
        .map(|s| {
            json(&d.join(s).join("sweep.json"))["wall_s"]
                .as_f64()
                .unwrap()
        })
        .sum();
    assert_eq!(wall, sum);
    let shown = format!(
        "the shards ran {} s in all (wall_s)",
        dh_cli::ui::sig(wall, 3)
    );
    assert!(
        stdout.contains(&format!("3 runs, 0 failed; {shown}; the merge took ")),
        "{shown} in {stdout}"
    );
}

#[test]
fn huge_counts_are_refused_as_too_large_naming_the_limit_and_the_flag() {
    // They were "not a whole number" (or clap's "number too large to fit in target type").
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let random = [
        "sweep",
        "paper-250kg",
        "--vary",
        "plant.mass=uniform:200:300",
    ];
    for (n, shown) in [
        ("1e30", "1e30"),
        ("99999999999999999999999", "99,999,999,999,999,999,999,999"),
        ("100001", "100,001"),
    ] {
        refused(
            d,
            &with(&random, &["--samples", n]),
            &[
                "'--samples <N>'",
                &format!("{shown} samples are more than the 100,000 runs a sweep may have"),
            ],
        );
    }
    refused(
        d,
        &with(&random, &["--samples", "1e3"]),
        &["'--samples <N>'", "in digits: 1000"],
    );
    // A negative count is the flag's own error, not clap's "unexpected argument '-1'".
    refused(
        d,
        &with(&random, &["--samples", "-1"]),
        &["'--samples <N>'", "needs at least 1 sample (1 to 100,000)"],
    );
    refused(
        d,
        &with(&random, &["--samples", "2", "--seed", "-3"]),
        &["'--seed <S>'", "from 0 to 2^64 - 1"],
    );
    refused(
        d,
        &with(
            &random,
            &["--samples", "2", "--seed", "99999999999999999999999"],
        ),
        &["'--seed <S>'", "largest seed, 18446744073709551615"],
    );
    let grid = ["sweep", "paper-250kg", "--vary", "plant.mass=250,300"];
    for (shard, needle) in [
        (
            "1/99999999999999999999",
            "N = 99,999,999,999,999,999,999 is more than the 100,000 runs a sweep may have",
        ),
        (
            "1/1e30",
            "N = 1e30 is more than the 100,000 runs a sweep may have",
        ),
        (
            "1/100001",
            "N = 100,001 is more than the 100,000 runs a sweep may have",
        ),
        (
            "99999999999999999999/3",
            "K = 99,999,999,999,999,999,999 is more than N = 3",
        ),
    ] {
        refused(
            d,
            &with(&grid, &["--shard", shard]),
            &["'--shard <K/N>'", needle],
        );
    }
    refused(
        d,
        &[
            "sweep",
            "paper-250kg",
            "--vary",
            "plant.mass=1:2:99999999999999999999",
        ],
        &[
            "--vary plant.mass=1:2:99999999999999999999",
            "N = 99,999,999,999,999,999,999 is more than the 100,000 runs",
        ],
    );
    // The largest N is accepted (a shard without runs).
    let out = dh(
        d,
        &with(&grid, &["--shard", "100000/100000", "--out", "last"]),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Runs `--vary VARY` of paper-250kg as shard 1/1 into `out`, then replaces `edit.0` by
/// `edit.1` in its `sweep.json`, as a hand edit or a corruption would.
fn edited_shard(d: &Path, vary: &str, out: &str, edit: (&str, &str)) {
    let line = format!(
        "-q sweep paper-250kg --vary {vary} --set run.duration=0.01 --shard 1/1 --out {out}"
    );
    expect(d, 0, &words(&line));
    let path = d.join(out).join("sweep.json");
    let text = std::fs::read_to_string(&path).unwrap();
    let edited = text.replace(edit.0, edit.1);
    assert_ne!(text, edited);
    std::fs::write(&path, edited).unwrap();
}

#[test]
fn merge_refuses_a_shard_claiming_more_runs_than_a_sweep_may_have() {
    // A hand-edited or corrupt `total_runs`: the shard's slice of 1e14 runs used to be
    // built in memory before it was compared with the runs it holds (an abort allocating
    // 800 TB, exit 134).
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    edited_shard(
        d,
        "plant.mass=250,300",
        "s",
        ("\"total_runs\": 2,", "\"total_runs\": 100000000000000,"),
    );
    refused(
        d,
        &["merge", "s"],
        &["`s`", "total_runs 100,000,000,000,000", "100,000 runs"],
    );
    // Likewise N: a shard of a one-run sweep is its whole slice for any N, and the missing
    // shards 2/N ... N/N were listed one by one (an abort for N = 2^64 - 1).
    edited_shard(
        d,
        "plant.mass=250",
        "t",
        ("\"count\": 1,", "\"count\": 18446744073709551615,"),
    );
    refused(
        d,
        &["merge", "t"],
        &["`t`", "N = 18,446,744,073,709,551,615", "100,000 runs"],
    );
}

#[cfg(unix)]
#[test]
fn the_slurm_script_refuses_out_and_shard_among_the_sweep_arguments_before_submitting() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    // A stand-in sbatch that records each call and answers with a job id.
    let bin = d.join("bin");
    std::fs::create_dir(&bin).unwrap();
    let sbatch = bin.join("sbatch");
    std::fs::write(
        &sbatch,
        format!(
            "#!/bin/sh\necho \"$@\" >> '{}'\necho 42\n",
            d.join("submitted").display()
        ),
    )
    .unwrap();
    std::fs::set_permissions(&sbatch, std::fs::Permissions::from_mode(0o755)).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/slurm/sweep-array.sh");
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let submit = |outdir: &str, extra: &[&str]| {
        std::process::Command::new("bash")
            .arg(&script)
            .args(["2", outdir, "paper-250kg", "--vary", "plant.mass=250,300"])
            .args(extra)
            .current_dir(d)
            .env("PATH", &path)
            .env("DH", env!("CARGO_BIN_EXE_dh"))
            .output()
            .expect("bash runs")
    };
    for extra in [
        &["--out", "x"][..],
        &["--out=x"],
        &["-o", "x"],
        &["-ox"],
        &["-o=x"],
        // -o after short flags without a value, in one word, as dh takes it.
        &["-qo", "x"],
        &["-qox"],
        &["-qVo=x"],
        &["--shard", "1/2"],
        &["--shard=1/2"],
    ] {
        let out = submit("o", extra);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains(&format!("`{}` among the sweep arguments", extra[0]))
                && err.contains("this script sets --out (OUTDIR/shard-K) and --shard (K/SHARDS)")
                && err.contains("nothing submitted")
                && !err.contains("cannot be used multiple times"),
            "{extra:?}: {err}"
        );
        assert!(
            !d.join("submitted").exists(),
            "{extra:?}: sbatch was called"
        );
        assert!(!d.join("o").exists(), "{extra:?}: OUTDIR was made");
    }
    // The same arguments without them are submitted: the array and the merge.
    let out = submit("o", &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let calls = std::fs::read_to_string(d.join("submitted")).unwrap();
    assert_eq!(calls.lines().count(), 2, "{calls}");
    assert!(calls.contains("--array=1-2"), "{calls}");
    // A short flag that takes a value takes the rest of its word: `-qj1` is -q -j 1, and
    // `-sout=...` a --set, not an --out.
    let out = submit("p", &["-qj1"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = submit("q", &["-sout=1"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("dh refused the sweep arguments") && err.contains("`out`"),
        "{err}"
    );
}

/// The shell script of the `index`-th container of the Kubernetes Job file (0: the shard,
/// 1: the merge's wait for the shards), as the pod runs it (`/bin/sh -c`), with its
/// volume `/out` at `out`.
#[cfg(unix)]
fn kubernetes_script(index: usize, out: &Path) -> String {
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/kubernetes/sweep-job.yaml");
    let yaml = std::fs::read_to_string(file).unwrap();
    let block = yaml.split("            - |\n").nth(index + 1).unwrap();
    let script: String = block
        .lines()
        .take_while(|l| l.is_empty() || l.starts_with("              "))
        .map(|l| format!("{}\n", l.get(14..).unwrap_or("")))
        .collect();
    assert!(script.contains("SWEEP_ARGS"), "{script}");
    script.replace("/out/", &format!("{}/", out.display()))
}

#[cfg(unix)]
#[test]
fn the_kubernetes_job_refuses_out_and_shard_among_the_sweep_arguments() {
    let d = tempfile::tempdir().unwrap();
    let d = d.path();
    let run = |index: usize, args: &str| {
        std::process::Command::new("sh")
            .arg("-c")
            .arg(kubernetes_script(index, d))
            .env("RUN", "r")
            .env("SHARDS", "2")
            .env(
                "SWEEP_ARGS",
                format!("paper-250kg --vary plant.mass=250,300 {args}"),
            )
            .env("JOB_COMPLETION_INDEX", "0")
            .env("POD_NAME", "pod")
            .env("WAIT_SECONDS", "0")
            .env("BACKOFF_LIMIT", "0")
            .env("PATH", "/usr/bin:/bin")
            .output()
            .expect("sh runs")
    };
    for args in [
        "--out x",
        "--out=x",
        "-o x",
        "-ox",
        "-o=x",
        "-qo x",
        "-qox",
        "-qVo=x",
        "--shard 1/2",
        "--shard=1/2",
    ] {
        let word = args.split(' ').next().unwrap();
        for index in [0, 1] {
            let out = run(index, args);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args} ({index}): {err}");
            assert!(
                err.contains(&format!("`{word}` in SWEEP_ARGS: this Job sets --out")),
                "{args} ({index}): {err}"
            );
            assert!(!d.join("r").exists(), "{args} ({index}): the run was begun");
        }
    }
    // Without them (and with short flags that are no --out) the shard gets past the check
    // and records the submission (dh itself is not on this PATH).
    let out = run(0, "-qj1 -sout=1");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("in SWEEP_ARGS"), "{err}");
    assert!(d.join("r/submission").exists(), "{err}");
}
