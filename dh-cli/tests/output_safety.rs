//! What an output directory's lock, temporaries and paths may never do, through the `dh`
//! binary: write through a link at the lock's place, delete a command's own inputs, lose a
//! whole run's work to a file name too long, report success when stdout could not be
//! written, or leave an old output beside the new one (docs/cli.md, "Output directories").

use std::path::Path;
use std::process::Output;

mod common;
use common::{dh, names, words};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A short quiet `dh simulate` without plots, to be followed by `--out DIR`.
const SIMULATE: &str = "-q simulate --set run.duration=0.02 --no-plots";

/// `dh LINE --out OUT` in `dir` (LINE split at white space).
fn into(dir: &Path, line: &str, out: &str) -> Output {
    let mut args = words(line);
    args.extend(["--out", out]);
    dh(dir, &args)
}

/// [`SIMULATE`] into `out`.
fn simulate(dir: &Path, out: &str) -> Output {
    into(dir, SIMULATE, out)
}

/// A symbolic link, a dangling one or a hard link at `DIR.dh-lock` is refused and left as it
/// is; its target is never written (dh wrote its process id into the file the link named,
/// and created a dangling link's target: as root, a link to /etc/passwd truncated it).
#[cfg(unix)]
#[test]
fn a_link_at_the_lock_is_never_written_through() {
    let d = tempfile::tempdir().unwrap();
    let decoy = d.path().join("decoy.txt");
    std::fs::write(&decoy, "precious\n").unwrap();
    let missing = d.path().join("missing.txt");
    std::os::unix::fs::symlink(&decoy, d.path().join("sym.dh-lock")).unwrap();
    std::os::unix::fs::symlink(&missing, d.path().join("dangling.dh-lock")).unwrap();
    std::fs::hard_link(&decoy, d.path().join("hard.dh-lock")).unwrap();
    std::fs::create_dir(d.path().join("dir.dh-lock")).unwrap();
    for out in ["sym", "dangling", "hard", "dir"] {
        let o = simulate(d.path(), out);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "--out {out}: {err}");
        assert!(err.contains("--out"), "{err}");
        assert!(err.contains(&format!("{out}.dh-lock")), "{err}");
        assert_eq!(std::fs::read_to_string(&decoy).unwrap(), "precious\n");
        assert!(
            !missing.exists(),
            "--out {out}: the dangling link's target made"
        );
        assert!(!d.path().join(out).exists(), "--out {out}: written");
    }
    // Every link is still there, nothing else was made.
    assert_eq!(
        names(d.path()),
        [
            "dangling.dh-lock",
            "decoy.txt",
            "dir.dh-lock",
            "hard.dh-lock",
            "sym.dh-lock"
        ]
    );
    let sym = std::fs::symlink_metadata(d.path().join("sym.dh-lock")).unwrap();
    assert!(sym.file_type().is_symlink());
}

/// A stale lock of a run killed outright (a regular file no process holds) is removed and
/// made anew, not written into; the run goes ahead and leaves no lock.
#[test]
fn a_stale_lock_is_taken_over() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("out.dh-lock"), "4000001\n").unwrap();
    let o = simulate(d.path(), "out");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(d.path()), ["out"]);
}

/// `dh -q sweep` of two runs, slice `K/2`, into `out`.
fn shard(dir: &Path, k: usize, out: &str) -> Output {
    let line = format!(
        "-q sweep paper-250kg --set run.duration=0.01 --vary plant.mass=200:300:2 --no-plots \
         --shard {k}/2"
    );
    into(dir, &line, out)
}

/// `dh merge` refuses an `--out` that is a shard, holds one or is inside one, however it is
/// spelt: the merged sweep replaces `--out` as a whole, and `dh merge P/shard-1 P/shard-2
/// --out P` into a dh-made `P` deleted its own inputs (exit 0, `P` holding only the merge).
#[cfg(unix)]
#[test]
fn a_merge_never_replaces_its_own_shards() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("P");
    assert!(simulate(d.path(), "P").status.success());
    for k in 1..=2 {
        let o = shard(d.path(), k, &format!("S/shard-{k}"));
        assert!(o.status.success(), "{}", stderr(&o));
        std::fs::rename(
            d.path().join(format!("S/shard-{k}")),
            p.join(format!("shard-{k}")),
        )
        .unwrap();
    }
    std::os::unix::fs::symlink(&p, d.path().join("link")).unwrap();
    let before = names(&p);
    let cases: [(&[&str], &str, &str); 7] = [
        (&["P/shard-1", "P/shard-2"], "P", "holds"),
        (&["P/shard-1", "P/shard-2"], "./P/shard-1/..", "holds"),
        (&["link/shard-1", "link/shard-2"], "P", "holds"),
        (&["P/shard-1", "P/shard-2"], "link", "holds"),
        (&["P/shard-1", "P/shard-2"], "P/shard-2", "is"),
        (&["P/shard-1", "P/./shard-2"], "P/x/../shard-2/", "is"),
        (&["P/shard-1", "P/shard-2"], "P/shard-1/merged", "is inside"),
    ];
    for (shards, out, how) in cases {
        let mut args = vec!["-q", "merge"];
        args.extend_from_slice(shards);
        args.extend_from_slice(&["--no-plots", "--out", out]);
        let o = dh(d.path(), &args);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains("--out"), "{err}");
        assert!(err.contains(&format!("{how} the shard")), "{args:?}: {err}");
        assert_eq!(names(&p), before, "{args:?}");
        for k in 1..=2 {
            assert!(
                p.join(format!("shard-{k}/sweep.json")).is_file(),
                "{args:?}"
            );
        }
        assert!(!p.join("x").exists() && !p.join("shard-1/merged").exists());
    }
    // Beside the shards it merges.
    let o = dh(
        d.path(),
        &["-q", "merge", "P/shard-1", "P/shard-2", "--out", "merged"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
}

/// An `--out` inside an output directory of dh's is refused (the next command into that
/// one replaces it as a whole, deleting this one), and a dh-made directory that holds
/// another output is not replaced.
#[test]
fn an_output_is_never_put_where_replacing_another_deletes_it() {
    let d = tempfile::tempdir().unwrap();
    assert!(simulate(d.path(), "P").status.success());
    let before = names(&d.path().join("P"));
    for out in ["P/shard-1", "P/a/b"] {
        let o = shard(d.path(), 1, out);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "--out {out}: {err}");
        assert!(err.contains("--out") && err.contains("is inside"), "{err}");
        assert_eq!(names(&d.path().join("P")), before, "--out {out}");
    }
    // An output moved into another is kept: the outer one is not replaced.
    assert!(simulate(d.path(), "inner").status.success());
    std::fs::create_dir(d.path().join("P/sub")).unwrap();
    std::fs::rename(d.path().join("inner"), d.path().join("P/sub/inner")).unwrap();
    let o = simulate(d.path(), "P");
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--out") && err.contains("P/sub/inner"),
        "{err}"
    );
    assert!(d.path().join("P/sub/inner/summary.json").is_file());
    assert_eq!(names(d.path()), ["P"]);
}

/// The heat maps of `dh faults` are named with a factor's shortest text (`slow=1e308` ran
/// every run and then failed with exit 1: `heatmap-slow-1000...(309 digits)-none.svg`: File
/// name too long); the name of each fits in 255 bytes.
#[test]
fn a_fault_map_of_any_factor_writes_its_heat_maps() {
    let d = tempfile::tempdir().unwrap();
    let o = into(
        d.path(),
        "-q faults binary-4x4-ncand --kind slow=1e308,degraded=2.2250738585072014e-308 \
         --handling none --set run.duration=0.02 --at 0.01",
        "m",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let files = names(&d.path().join("m"));
    for heat_map in [
        "heatmap-slow-1e308-none.svg",
        "heatmap-degraded-2.2250738585072014e-308-none.svg",
    ] {
        assert!(files.iter().any(|f| f == heat_map), "{files:?}");
    }
    let json = std::fs::read_to_string(d.path().join("m/faults.json")).unwrap();
    assert!(json.contains("\"slow=1e308\""), "{json}");
}

/// Output that cannot be written to stdout (`> /dev/full`: no space left) is an error, exit 1
/// and a message naming stdout; it exited with 0. A closed pipe stays quiet (exit 0).
#[cfg(target_os = "linux")]
#[test]
fn a_failure_to_write_stdout_is_exit_1() {
    use std::process::{Command, Stdio};
    let d = tempfile::tempdir().unwrap();
    let run = |args: &[&str], stdout: Stdio| {
        Command::new(env!("CARGO_BIN_EXE_dh"))
            .args(args)
            .current_dir(d.path())
            .stdout(stdout)
            .stderr(Stdio::piped())
            .output()
            .unwrap()
    };
    let full = || Stdio::from(std::fs::File::create("/dev/full").unwrap());
    for args in [
        &["scenario", "show", "paper-250kg", "--resolved"][..],
        &["scenario", "show", "paper-250kg"],
        &["scenario", "keys"],
        &["scenario", "list"],
        &["--help"],
        &[
            "simulate",
            "--set",
            "run.duration=0.02",
            "--no-plots",
            "--out",
            "o",
        ],
    ] {
        let o = run(args, full());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("cannot write to stdout"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    // Quiet, nothing is printed: nothing fails.
    let mut quiet = words(SIMULATE);
    quiet.extend(["--out", "o"]);
    let o = run(&quiet, full());
    assert!(o.status.success(), "{}", stderr(&o));
    // A pipe closed by its reader (`dh ... | head`) is not an error.
    let mut child = Command::new(env!("CARGO_BIN_EXE_dh"))
        .args(["scenario", "keys"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stderr.is_empty(), "{}", stderr(&o));
}

/// `dh ARGS` in `dir` as a user other than root (as root, read-only directories do not
/// stop it): as it is if not root, as `nobody` through `setpriv` if root; `None` if root
/// and `setpriv` or `nobody` is missing.
#[cfg(target_os = "linux")]
fn dh_unprivileged(dir: &Path, args: &[&str]) -> Option<Output> {
    use std::os::unix::fs::MetadataExt;
    use std::process::Command;
    let root = std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0);
    if !root {
        return Some(dh(dir, args));
    }
    let o = Command::new("setpriv")
        .args(["--reuid=nobody", "--regid=nogroup", "--clear-groups", "--"])
        .arg(env!("CARGO_BIN_EXE_dh"))
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    // setpriv's own failure (no such user), not dh's.
    let err = stderr(&o);
    (!err.starts_with("setpriv:")).then_some(o)
}

/// A read-only output directory is refused before the run (exit 1, naming --out and what
/// is not writable), and left as it was: it was replaced with exit 0 and a warning, the old
/// output staying beside it for good as `.dh-NAME-PID-N.tmp`.
#[cfg(target_os = "linux")]
#[test]
fn a_read_only_output_is_refused_and_nothing_is_left_beside_it() {
    use std::os::unix::fs::PermissionsExt;
    let d = tempfile::tempdir().unwrap();
    std::fs::set_permissions(d.path(), std::fs::Permissions::from_mode(0o777)).unwrap();
    let mut args = words(SIMULATE);
    args.extend(["--out", "o1"]);
    let Some(first) = dh_unprivileged(d.path(), &args) else {
        eprintln!("skipped: root, and no `setpriv` to run as nobody");
        return;
    };
    assert!(first.status.success(), "{}", stderr(&first));
    let o1 = d.path().join("o1");
    let files = names(&o1);
    // The directory itself, and a subdirectory of it.
    for read_only in [o1.clone(), o1.join("sub")] {
        if read_only != o1 {
            std::fs::set_permissions(&o1, std::fs::Permissions::from_mode(0o755)).unwrap();
            std::fs::create_dir(&read_only).unwrap();
            std::fs::write(read_only.join("f"), "").unwrap();
        }
        std::fs::set_permissions(&read_only, std::fs::Permissions::from_mode(0o555)).unwrap();
        let o = dh_unprivileged(d.path(), &args).unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{err}");
        let named = if read_only == o1 {
            "`o1` is"
        } else {
            "`o1/sub` is"
        };
        assert!(err.contains("(--out) `o1`") && err.contains(named), "{err}");
        assert!(err.contains("not writable"), "{err}");
        assert!(!err.contains("warning"), "{err}");
        assert_eq!(names(d.path()), ["o1"], "{err}");
        let mut expected = files.clone();
        if read_only != o1 {
            expected.push("sub".into());
            expected.sort();
        }
        assert_eq!(names(&o1), expected);
    }
    // Writable again (`sub` for all: the test, perhaps root, made it): replaced, nothing
    // beside it.
    for (dir, mode) in [(o1.join("sub"), 0o777), (o1.clone(), 0o755)] {
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let o = dh_unprivileged(d.path(), &args).unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(&o1), files);
    assert_eq!(names(d.path()), ["o1"]);
}

/// An `--out` whose last name is longer than 200 bytes is refused at once, with exit 2 and
/// a message naming `--out` and the limit (names of 236-255 bytes failed with exit 1 and a
/// message about the lock or the temporary directory); 200 bytes work, and leave nothing
/// beside the directory.
#[test]
fn a_long_out_name_is_refused_at_once_or_works() {
    let d = tempfile::tempdir().unwrap();
    for len in [201, 236, 247, 255, 256] {
        let name = "n".repeat(len);
        let o = simulate(d.path(), &name);
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(2), "{len} bytes: {err}");
        assert!(err.contains("--out") && err.contains("200"), "{err}");
        assert!(err.contains(&format!("has {len} bytes")), "{err}");
        assert_eq!(names(d.path()), Vec::<String>::new());
    }
    // Counted in bytes: 101 two-byte letters are 202.
    let o = simulate(d.path(), &"é".repeat(101));
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let name = "n".repeat(200);
    let o = simulate(d.path(), &name);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = simulate(d.path(), &name);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(names(d.path()), [name]);
}
