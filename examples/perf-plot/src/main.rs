//! `cargo run -p dh-perf-plot [-- --criterion DIR --out DIR --note TEXT]`: writes
//! `exhaustive_scaling.svg` and `exhaustive_scaling.md` from criterion's results (the
//! library's docs).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

const HELP: &str = "\
Draws the exhaustive search's scaling from criterion's results of
`cargo bench -p dh --bench exhaustive_scaling`.

Usage: cargo run -p dh-perf-plot [-- OPTIONS]

Options:
  --criterion DIR  criterion's results [default: $CARGO_TARGET_DIR/criterion, else the
                   workspace's target/criterion]
  --out DIR        where exhaustive_scaling.svg and exhaustive_scaling.md go
                   [default: the workspace's docs/perf]
  --note TEXT      a line under the table, e.g. the machine's load during the bench
  -h, --help       print this help";

fn main() {
    if let Err(e) = run(std::env::args().skip(1).collect()) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Vec<String>) -> Result<()> {
    // examples/perf-plot's grandparent.
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let workspace = manifest.ancestors().nth(2).unwrap_or(manifest);
    let mut criterion = match std::env::var_os("CARGO_TARGET_DIR") {
        Some(t) => PathBuf::from(t).join("criterion"),
        None => workspace.join("target/criterion"),
    };
    let mut out = workspace.join("docs/perf");
    let mut note = String::new();
    let mut args = args.into_iter();
    while let Some(a) = args.next() {
        let mut value = || {
            args.next()
                .with_context(|| format!("`{a}` needs a value (--help)"))
        };
        match a.as_str() {
            "--criterion" => criterion = PathBuf::from(value()?),
            "--out" => out = PathBuf::from(value()?),
            "--note" => note = value()?,
            "-h" | "--help" => {
                println!("{HELP}");
                return Ok(());
            }
            _ => bail!("unknown argument `{a}` (--help)"),
        }
    }
    let rows = dh_perf_plot::collect(&criterion)?;
    let svg = dh_perf_plot::svg(&rows)?;
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create `{}`", out.display()))?;
    for (name, text) in [
        ("exhaustive_scaling.svg", svg),
        ("exhaustive_scaling.md", dh_perf_plot::table(&rows, &note)),
    ] {
        let path = out.join(name);
        std::fs::write(&path, text)
            .with_context(|| format!("cannot write `{}`", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
