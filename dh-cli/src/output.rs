//! Output files: collected in memory while a command runs ([`Outputs`]), written at the end
//! into the temporary directory of an [`OutputDir`](crate::output_dir::OutputDir) that then
//! replaces the output directory as a whole; a trace written as the run goes
//! ([`TraceFile`]) goes into the same temporary directory.
//!
//! Nothing touches the disk until the inputs are validated, so a command that fails on its
//! input leaves no output; a reader never sees a half-written file or a directory mixed
//! from two runs.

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

    /// Writes every file as the whole content of the directory `dir`, through
    /// [`OutputDir`](crate::output_dir::OutputDir): into a temporary directory beside it,
    /// then swapped in as a whole, so `dir` holds either its previous content or exactly
    /// these files (and the marker `.dh-output`). `dir` must be absent, empty or made by
    /// dh (bad input otherwise); returns the paths written.
    pub fn write(&self, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
        let out = crate::output_dir::OutputDir::begin(dir)?;
        out.write(self)?;
        out.commit()?;
        Ok(self.names().map(|n| dir.join(n)).collect())
    }

    /// Writes every file under `dir` (as [`write`](Self::write)), then prints `summary` and
    /// where the files went, unless `ui` is quiet.
    pub fn write_and_report(
        &self,
        dir: &Path,
        ui: &crate::ui::Ui,
        summary: impl AsRef<str>,
    ) -> anyhow::Result<()> {
        crate::output_dir::OutputDir::begin(dir)?.finish(self, ui, summary)
    }
}

/// The largest input file dh reads (a scenario or a robust configuration): 16 MiB.
pub const MAX_INPUT_BYTES: u64 = 16 << 20;

/// Reads the text of an input file, `what` in messages (e.g. ``scenario file `x.toml` ``), refusing (as bad input)
/// anything that is not a regular file (a FIFO, a device such as `/dev/zero`, a
/// directory) and files over [`MAX_INPUT_BYTES`], before reading, so a read never blocks
/// or runs without end.
pub fn read_input(path: &Path, what: &str) -> anyhow::Result<String> {
    use std::io::Read;
    let meta = std::fs::metadata(path)
        .map_err(|e| crate::error::bad(format!("cannot read {what}: {e}")))?;
    if !meta.is_file() {
        return Err(crate::error::bad(format!(
            "cannot read {what}: not a regular file"
        )));
    }
    if meta.len() > MAX_INPUT_BYTES {
        return Err(crate::error::bad(format!(
            "cannot read {what}: {} bytes, more than the limit of {MAX_INPUT_BYTES}",
            meta.len()
        )));
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_INPUT_BYTES + 1).read_to_string(&mut text))
        .map_err(|e| crate::error::bad(format!("cannot read {what}: {e}")))?;
    if text.len() as u64 > MAX_INPUT_BYTES {
        return Err(crate::error::bad(format!(
            "cannot read {what}: more than the limit of {MAX_INPUT_BYTES} bytes"
        )));
    }
    Ok(text)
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

/// Renders `records` as CSV with the `csv` crate: a header of the field names of `R`, then
/// one line per record. The numbers of a record serialise through
/// [`dh_core::trace::number`] (`#[serde(serialize_with = "number::serialize")]`), so that
/// every file writes them the same way (`16`, `1.2e9`; a non-finite number as an empty
/// cell); a field that needs it is quoted. No record, no header: an empty file.
pub fn csv_table<R: Serialize>(records: impl IntoIterator<Item = R>) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in records {
        w.serialize(r)?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// The header that [`csv_table`] writes for records of type `R`: the field names the
/// serialiser of `sample` gives, read back from the `csv` crate's own output. For a table
/// whose first columns are not known until run time (`sweep.csv`).
pub fn csv_header<R: Serialize>(sample: &R) -> anyhow::Result<csv::StringRecord> {
    let bytes = csv_table([sample])?;
    let mut r = csv::ReaderBuilder::new()
        .has_headers(false)
        .from_reader(bytes.as_slice());
    Ok(r.records().next().transpose()?.unwrap_or_default())
}

/// The trace as CSV: a header of the [`TraceRecord`](dh_core::TraceRecord) fields (each name carries its unit,
/// the reference columns are named by the reference's kind), then one line per recorded
/// sample.
pub fn trace_csv(trace: &Trace) -> anyhow::Result<Vec<u8>> {
    csv_table(trace.records())
}

/// The most trace rows `dh simulate` keeps in memory for its plots (23 MB): a longer trace
/// keeps every k-th recorded row (and the last), evenly spaced, while every row goes to
/// `trace.csv`. The plots draw at most 2,400 points per series in any case.
pub const PLOT_ROWS: usize = 100_000;

/// A trace written to a file as the run makes it ([`TraceSink`](dh_core::TraceSink)): the
/// same CSV as [`trace_csv`] of the whole trace, row by row through a buffer, so a long
/// run's memory does not grow with its trace; it keeps at most [`PLOT_ROWS`] rows for the
/// plots. A write that fails (a full disk) stops the run.
#[derive(Debug)]
pub struct TraceFile {
    writer: csv::Writer<std::io::BufWriter<std::fs::File>>,
    shown: PathBuf,
    motion: bool,
    rows: usize,
    seen: usize,
    keep_every: usize,
    kept: Trace,
    writing: std::time::Duration,
}

impl TraceFile {
    /// Creates `name` in the temporary directory of `out`.
    pub fn create(out: &crate::output_dir::OutputDir, name: &str) -> anyhow::Result<Self> {
        let file = out.create_file(name)?;
        Ok(Self {
            writer: csv::Writer::from_writer(std::io::BufWriter::with_capacity(1 << 16, file)),
            shown: out.dir().join(name),
            motion: false,
            rows: 0,
            seen: 0,
            keep_every: 1,
            kept: Trace::default(),
            writing: std::time::Duration::ZERO,
        })
    }

    /// The wall-clock time spent writing rows so far (s): `dh simulate` leaves it out of
    /// the run's `wall_s`, which times the simulation.
    pub fn writing_s(&self) -> f64 {
        self.writing.as_secs_f64()
    }

    /// Flushes the file and returns the rows kept for the plots.
    pub fn finish(self) -> anyhow::Result<Trace> {
        let shown = self.shown;
        self.writer
            .into_inner()
            .map_err(|e| anyhow::Error::new(e.into_error()))
            .and_then(|w| w.into_inner().map_err(|e| e.into_error().into()))
            .with_context(|| format!("cannot write `{}`", shown.display()))?;
        Ok(self.kept)
    }
}

impl dh_core::TraceSink for TraceFile {
    fn begin(&mut self, motion_reference: bool, rows: usize) -> dh_core::Result<()> {
        self.motion = motion_reference;
        self.rows = rows;
        self.keep_every = rows.div_ceil(PLOT_ROWS).max(1);
        self.kept.begin(motion_reference, rows.min(PLOT_ROWS + 1))
    }

    fn record(&mut self, row: &dh_core::TraceRow) -> dh_core::Result<()> {
        let t0 = std::time::Instant::now();
        let written = self
            .writer
            .serialize(dh_core::TraceRecord::new(row, self.motion));
        self.writing += t0.elapsed();
        if let Err(e) = written {
            return Err(dh_core::DhError::Stopped {
                time: row.time,
                reason: format!("cannot write `{}`: {e}", self.shown.display()),
            });
        }
        if self.seen % self.keep_every == 0 || self.seen + 1 == self.rows {
            self.kept.record(row)?;
        }
        self.seen += 1;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Serialize)]
    struct Row<'a> {
        #[serde(serialize_with = "dh_core::trace::number::serialize")]
        x_m: f64,
        #[serde(serialize_with = "dh_core::trace::number::serialize_option")]
        y_s: Option<f64>,
        n: Option<u64>,
        note: &'a str,
    }

    #[test]
    fn tables_format_numbers_and_quote_fields() {
        let rows = [
            Row {
                x_m: 16.0,
                y_s: Some(1.2e9),
                n: Some(3),
                note: "a,b",
            },
            Row {
                x_m: f64::NAN,
                y_s: None,
                n: None,
                note: "say \"hi\"\nthen go",
            },
        ];
        let text = String::from_utf8(csv_table(&rows).unwrap()).unwrap();
        assert_eq!(
            text,
            "x_m,y_s,n,note\n16,1.2e9,3,\"a,b\"\n,,,\"say \"\"hi\"\"\nthen go\"\n"
        );
        assert_eq!(
            csv_header(&rows[0]).unwrap(),
            vec!["x_m", "y_s", "n", "note"]
        );
    }

    #[test]
    fn trace_columns_are_named_by_the_reference() {
        let trace = |motion_reference| Trace {
            motion_reference,
            rows: vec![dh_core::TraceRow::default()],
        };
        let header = |t: &Trace| {
            let text = String::from_utf8(trace_csv(t).unwrap()).unwrap();
            text.lines().next().unwrap().to_owned()
        };
        let motion = header(&trace(true));
        assert!(
            motion.starts_with("time_s,position_ref_m,velocity_ref_m_per_s,position_m,"),
            "{motion}"
        );
        let force = header(&trace(false));
        assert!(
            force.starts_with("time_s,force_ref_signal_n,force_ref_rate_n_per_s,position_m,"),
            "{force}"
        );
        // The measured pressures came after the errors: new columns go at the end.
        assert!(
            force.ends_with(
                ",position_error_m,force_error_n,measured_pressure_a_pa,measured_pressure_b_pa,\
                 supply_pressure_pa,tank_pressure_pa"
            ),
            "{force}"
        );
        assert_eq!(force.split(',').count(), 30);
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
