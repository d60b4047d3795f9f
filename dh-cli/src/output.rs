//! Output files: collected in memory while a command runs, written at the end, each to a
//! temporary file in the target directory and renamed into place.
//!
//! Nothing touches the disk until every result is computed and every file rendered, so a
//! command that fails on its input leaves no partial output; a reader never sees a
//! half-written file.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use dh_core::Trace;

/// The files a command will write, relative to its output directory.
#[derive(Debug, Default, Clone)]
pub struct Outputs {
    files: Vec<(String, Vec<u8>)>,
}

impl Outputs {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds (or replaces) the file `name` (may contain `/` for a subdirectory).
    pub fn add(&mut self, name: impl Into<String>, bytes: impl Into<Vec<u8>>) {
        let name = name.into();
        let bytes = bytes.into();
        match self.files.iter_mut().find(|(n, _)| *n == name) {
            Some(f) => f.1 = bytes,
            None => self.files.push((name, bytes)),
        }
    }

    /// Adds `value` as pretty-printed JSON.
    pub fn add_json<T: Serialize + ?Sized>(
        &mut self,
        name: impl Into<String>,
        value: &T,
    ) -> anyhow::Result<()> {
        let mut text = serde_json::to_string_pretty(value)?;
        text.push('\n');
        self.add(name, text);
        Ok(())
    }

    /// Adds every file of `other` under the subdirectory `dir`.
    pub fn extend_under(&mut self, dir: &str, other: Outputs) {
        for (n, b) in other.files {
            self.add(format!("{dir}/{n}"), b);
        }
    }

    /// The file names, in the order they were added.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.files.iter().map(|(n, _)| n.as_str())
    }

    /// The content of `name`, if it was added.
    pub fn get(&self, name: &str) -> Option<&[u8]> {
        self.files
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, b)| b.as_slice())
    }

    /// Number of files.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether there are no files.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Writes every file under `dir` (created if needed), each atomically; returns the
    /// paths written.
    pub fn write(&self, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
        let mut written = Vec::with_capacity(self.files.len());
        for (name, bytes) in &self.files {
            let path = dir.join(name);
            write_atomic(&path, bytes)?;
            written.push(path);
        }
        Ok(written)
    }

    /// Writes every file under `dir` (as [`write`](Self::write)), then prints `summary` and
    /// where the files went, unless `ui` is quiet.
    pub fn write_and_report(
        &self,
        dir: &Path,
        ui: &crate::ui::Ui,
        summary: impl AsRef<str>,
    ) -> anyhow::Result<()> {
        self.write(dir)?;
        ui.say(summary);
        ui.say(format!("wrote {} files to {}", self.len(), dir.display()));
        Ok(())
    }
}

/// Writes `bytes` to `path` through a temporary file in the same directory and a rename, so
/// that `path` is either the old file or the complete new one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create the output directory `{}`", dir.display()))?;
    let mut builder = tempfile::Builder::new();
    builder.prefix(".dh-").suffix(".tmp");
    // Output files are ordinary files (tempfile's default is owner-only); the umask applies.
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o644));
    }
    let mut tmp = builder
        .tempfile_in(dir)
        .with_context(|| format!("cannot write in `{}`", dir.display()))?;
    tmp.write_all(bytes)
        .and_then(|()| tmp.flush())
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    tmp.persist(path)
        .map_err(|e| e.error)
        .with_context(|| format!("cannot write `{}`", path.display()))?;
    Ok(())
}

/// Formats a number for CSV: the shortest text that reads back to the same `f64`.
pub fn csv_number(x: f64) -> String {
    if x.is_finite() {
        let plain = format!("{x}");
        let sci = format!("{x:e}");
        if sci.len() < plain.len() {
            sci
        } else {
            plain
        }
    } else {
        String::new()
    }
}

/// Quotes a CSV field when it needs it.
pub fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_owned()
    }
}

/// The trace as CSV: a header of [`Trace::columns`] (each name carries its unit), then one
/// line per recorded sample.
pub fn trace_csv(trace: &Trace) -> String {
    let columns = trace.columns();
    let mut out = String::with_capacity(trace.rows.len() * 26 * 12 + 512);
    out.push_str(&columns.join(","));
    out.push('\n');
    for i in 0..trace.rows.len() {
        let row = trace.csv_row(i);
        for (j, x) in row.iter().enumerate() {
            if j > 0 {
                out.push(',');
            }
            out.push_str(&csv_number(*x));
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_read_back() {
        for x in [0.0, 1.0, -2.5, 1e-5, 1.2e9, 0.1 + 0.2, 123456.789, 3.0e-12] {
            let s = csv_number(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(csv_number(16.0), "16");
        assert_eq!(csv_number(1.2e9), "1.2e9");
        assert_eq!(csv_number(f64::NAN), "");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
    }

    #[test]
    fn writes_atomically_and_replaces() {
        let dir = tempfile::tempdir().unwrap();
        let mut o = Outputs::new();
        o.add("a.txt", "one");
        o.add("sub/b.txt", "two");
        o.add("a.txt", "three");
        assert_eq!(o.len(), 2);
        o.write(dir.path()).unwrap();
        assert_eq!(
            std::fs::read_to_string(dir.path().join("a.txt")).unwrap(),
            "three"
        );
        assert_eq!(
            std::fs::read_to_string(dir.path().join("sub/b.txt")).unwrap(),
            "two"
        );
        let leftovers: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
            .collect();
        assert!(leftovers.is_empty());
    }
}
