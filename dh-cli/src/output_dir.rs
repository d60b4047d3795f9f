//! Whole output directories: a command writes its result into a sibling temporary
//! directory and swaps it in as a whole, so `--out DIR` holds either the previous result
//! or the new one, never files of both.
//!
//! - **Marker.** Every directory dh writes holds a file [`MARKER`] (`.dh-output`). dh
//!   replaces only a directory that holds it, or an empty one; a non-empty directory
//!   without it (`--out .`, a folder of the user's) is refused as bad input, never wiped.
//! - **Lock.** While a command runs it holds an advisory lock (`flock`) on `DIR.dh-lock`
//!   beside the directory (not in it, since the directory is replaced): a second run into
//!   the same directory is refused at once with a message naming the first one's process.
//!   The lock file is removed when the run ends. It is always created new (`O_EXCL`,
//!   `O_NOFOLLOW`): nothing already at its place is written; a stale one (a regular file of
//!   one link no process holds) is removed and made anew, anything else (a link, a
//!   directory) refused.
//! - **Swap.** The result is written to `.dh-NAME-PID-N.tmp` beside `DIR` (the marker
//!   first), then exchanged with `DIR` by `renameat2(RENAME_EXCHANGE)` on Linux, and the
//!   old directory, now under the temporary name, is removed. Where the exchange is not
//!   available (other systems; file systems without it, such as some network file
//!   systems) the old directory is renamed aside, the new one renamed in and the old one
//!   removed: a process killed outright (SIGKILL, power loss) between the two renames
//!   leaves no `DIR`, only `.dh-NAME-...-old.tmp` beside it. The temporaries a process
//!   killed outright left are removed by the next commit into the same `DIR`.
//! - **Signals.** [`install_signal_cleanup`] (called by [`crate::run`]) catches SIGINT,
//!   SIGTERM and SIGHUP: it waits for a swap in progress to finish, removes every
//!   temporary directory and lock file of the process and exits with 128 + the signal
//!   (130, 143, 129). Every step that creates or renames a temporary holds the same mutex
//!   as the handler, so the handler sees either the old directory or the new one in place.
//!
//! Nothing is written before the inputs are validated: a command checks its inputs, then
//! begins its [`OutputDir`] (which refuses a folder it may not replace and takes the lock,
//! still before any work), runs, writes and commits.

use std::fs::{self, File};
use std::io::{self, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

use anyhow::Context;

use crate::error::bad;
use crate::output::Outputs;

/// The file that marks a directory as dh's: only such a directory (or an empty one) is
/// replaced by a command's output.
pub const MARKER: &str = ".dh-output";

/// The suffix of the lock file beside an output directory (`out/simulate.dh-lock`).
pub const LOCK_SUFFIX: &str = ".dh-lock";

/// The longest last component of `--out`, in bytes: the names dh makes beside it,
/// `.dh-NAME-PID-N.tmp-old.tmp` (48 bytes more, with the largest process id and counter)
/// and `NAME.dh-lock`, must fit in a file name's 255 bytes.
pub const MAX_NAME_BYTES: usize = 200;

/// The temporaries of this process, removed by the signal handler.
struct Registry {
    /// Directories to remove whole (staging directories, an old directory set aside).
    dirs: Vec<PathBuf>,
    /// Lock files to remove.
    locks: Vec<PathBuf>,
    /// Parent directories this process created for an output, removed if still empty.
    created: Vec<PathBuf>,
}

static REGISTRY: Mutex<Registry> = Mutex::new(Registry {
    dirs: Vec::new(),
    locks: Vec::new(),
    created: Vec::new(),
});

fn registry() -> MutexGuard<'static, Registry> {
    REGISTRY.lock().unwrap_or_else(|p| p.into_inner())
}

fn forget(list: &mut Vec<PathBuf>, path: &Path) {
    list.retain(|p| p != path);
}

/// Removes a directory tree, retrying a few times if files appear while it is removed (a
/// run still writing into it on another thread), and treating "not there" as done.
fn remove_tree(path: &Path) -> io::Result<()> {
    let mut last = Ok(());
    for _ in 0..10 {
        match fs::remove_dir_all(path) {
            Ok(()) => return Ok(()),
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(e) => last = Err(e),
        }
    }
    last
}

/// Removes the parent directories in `created` that are empty, deepest first.
fn remove_created(created: &[PathBuf]) {
    for dir in created.iter().rev() {
        let _ = fs::remove_dir(dir);
    }
}

/// Removes every temporary of the registry: what the signal handler does before it exits.
fn clean_up(reg: &mut Registry) {
    for dir in reg.dirs.drain(..) {
        let _ = remove_tree(&dir);
    }
    for lock in reg.locks.drain(..) {
        let _ = fs::remove_file(&lock);
    }
    let created = std::mem::take(&mut reg.created);
    remove_created(&created);
}

/// Installs the handler of SIGINT, SIGTERM and SIGHUP (once; on Unix): a thread that, on
/// the first of them, waits for a swap in progress, removes this process's temporary
/// directories and lock files ([`OutputDir`]) and exits with 128 + the signal number. The
/// `dh` binary calls it through [`crate::run`]; [`crate::run_from`] does not, so that a
/// program that runs `dh` in-process keeps its own signal handling.
pub fn install_signal_cleanup() {
    #[cfg(unix)]
    {
        use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
        static ONCE: std::sync::Once = std::sync::Once::new();
        ONCE.call_once(|| {
            let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP])
            else {
                return;
            };
            let _ = std::thread::Builder::new()
                .name("dh-signals".into())
                .spawn(move || {
                    if let Some(signal) = signals.forever().next() {
                        let mut reg = registry();
                        let unfinished = !reg.dirs.is_empty();
                        clean_up(&mut reg);
                        // A batch log says why the run stopped.
                        crate::ui::eprint_line(&stopped_message(signal, unfinished));
                        std::process::exit(128 + signal);
                    }
                });
        });
    }
}

/// The line printed when a signal stops `dh`: which signal, and what became of an output
/// being written (`unfinished`: it was removed; a previous output there is unchanged).
fn stopped_message(signal: i32, unfinished: bool) -> String {
    let name = match signal {
        1 => "SIGHUP".to_owned(),
        2 => "SIGINT".to_owned(),
        15 => "SIGTERM".to_owned(),
        n => format!("signal {n}"),
    };
    let what = if unfinished {
        "the unfinished output was removed; a previous output at --out is unchanged"
    } else {
        "no output of this run was left half-written"
    };
    format!("dh: stopped by {name} (exit {}): {what}", 128 + signal)
}

/// What is at the place of an output directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Existing {
    /// Nothing.
    Absent,
    /// An empty directory.
    Empty,
    /// A directory dh made (it holds the marker).
    Marked,
}

/// Checks that `real` (the resolved `--out`, named `shown` in messages) is absent, empty or
/// dh's; anything else is bad input.
fn existing(real: &Path, shown: &Path) -> anyhow::Result<Existing> {
    let meta = match fs::symlink_metadata(real) {
        Ok(m) => m,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Existing::Absent),
        Err(e) => return Err(e).with_context(|| out_dir_context("cannot use", shown)),
    };
    if !meta.is_dir() {
        return Err(bad(format!(
            "invalid value for `--out`: `{}` exists and is not a directory",
            shown.display()
        )));
    }
    let mut empty = true;
    for entry in fs::read_dir(real).with_context(|| out_dir_context("cannot read", shown))? {
        let entry = entry?;
        if entry.file_name() == MARKER && entry.file_type()?.is_file() {
            return marked(real, shown);
        }
        empty = false;
    }
    if empty {
        Ok(Existing::Empty)
    } else {
        Err(bad(format!(
            "invalid value for `--out`: `{}` is not empty and was not made by dh (it has no \
             `{MARKER}` file); dh replaces its output directory as a whole, so it writes only \
             into a new or empty directory or one it made: choose another --out",
            shown.display()
        )))
    }
}

/// The output directory dh made at `real` (named `shown`), if it can be replaced and
/// replacing it loses nothing: it holds no other output directory of dh's (written into it
/// by a dh that did not refuse that, or moved there; bad input), and dh may remove every
/// file of it (otherwise the old output would stay beside the new one: exit 1).
fn marked(real: &Path, shown: &Path) -> anyhow::Result<Existing> {
    let inside = |p: &Path| match p.strip_prefix(real) {
        Ok(rel) if rel.as_os_str().is_empty() => shown.to_path_buf(),
        Ok(rel) => shown.join(rel),
        Err(_) => p.to_path_buf(),
    };
    match in_the_way(real).with_context(|| out_dir_context("cannot read", shown))? {
        Some(InTheWay::Output(inner)) => Err(bad(format!(
            "invalid value for `--out`: `{}` holds `{}`, another output directory of dh's \
             (it holds `{MARKER}`); dh replaces --out as a whole, which would delete it: \
             move it out, or choose another --out",
            shown.display(),
            inside(&inner).display()
        ))),
        Some(InTheWay::Fixed(dir, e)) => Err(anyhow::anyhow!(
            "{}: dh replaces it as a whole and so must remove its files, but `{}` is not \
             writable ({e}); make it writable (`chmod -R u+w`) or choose another --out",
            out_dir_context("cannot replace", shown),
            inside(&dir).display()
        )),
        None => Ok(Existing::Marked),
    }
}

/// `WHAT the output directory (--out) `DIR``, the context of an error about it
/// (`what`: "cannot use", "of", ...).
fn out_dir_context(what: &str, dir: &Path) -> String {
    format!("{what} the output directory (--out) `{}`", dir.display())
}

/// `dir` made absolute, symbolic links and `..` resolved as far as it exists
/// ([`resolve_path`]), so that the lock and the temporaries go beside the real directory.
fn resolve(dir: &Path) -> anyhow::Result<PathBuf> {
    resolve_path(dir).with_context(|| out_dir_context("cannot use", dir))
}

/// `path` made absolute, with symbolic links, `.` and `..` resolved as far as it exists;
/// the rest, which does not exist yet, is taken as written (a `..` there drops the name
/// before it). Two spellings of one place (`P/x/../shard-1`, a link to `P`) give the same
/// path, whether or not the place exists; `dh merge` compares its `--out` with its inputs
/// so.
pub fn resolve_path(path: &Path) -> io::Result<PathBuf> {
    let abs = std::path::absolute(path)?;
    let mut real = PathBuf::new();
    let mut exists = true;
    for c in abs.components() {
        match c {
            Component::Prefix(_) | Component::RootDir => real.push(c),
            Component::CurDir => {}
            // `real` holds no symbolic link: its parent is the directory above.
            Component::ParentDir => {
                real.pop();
            }
            Component::Normal(name) => {
                real.push(name);
                if exists {
                    match fs::canonicalize(&real) {
                        Ok(r) => real = r,
                        // Absent, or a dangling link (kept as it is, refused as not a
                        // directory).
                        Err(e) if e.kind() == io::ErrorKind::NotFound => exists = false,
                        Err(e) => return Err(e),
                    }
                }
            }
        }
    }
    Ok(real)
}

/// Refuses (as bad input) an output directory's name `name` of more than
/// [`MAX_NAME_BYTES`].
fn check_name_length(name: &std::ffi::OsStr) -> anyhow::Result<()> {
    if name.len() <= MAX_NAME_BYTES {
        return Ok(());
    }
    Err(bad(format!(
        "invalid value for `--out`: its last name `{}` has {} bytes, more than the \
         {MAX_NAME_BYTES} an output directory's may have (dh makes `.dh-NAME-PID-N.tmp` and \
         `NAME.dh-lock` beside it, and a file name has at most 255 bytes): choose a shorter \
         --out",
        name.to_string_lossy(),
        name.len()
    )))
}

/// Whether `dir` holds the [`MARKER`] (as a file; links are not followed): an output
/// directory of dh's.
fn is_marked(dir: &Path) -> bool {
    fs::symlink_metadata(dir.join(MARKER)).is_ok_and(|m| m.is_file())
}

/// What keeps a dh-made directory from being replaced ([`in_the_way`]).
enum InTheWay {
    /// A directory below it holding the [`MARKER`]: another output, which replacing it as a
    /// whole would delete.
    Output(PathBuf),
    /// A directory of it (itself included) whose entries this process may not remove (not
    /// writable: read-only, immutable, another user's), and why.
    Fixed(PathBuf, io::Error),
}

/// The first directory of the tree `root` (at any depth, links not followed) that keeps it
/// from being replaced, if any.
fn in_the_way(root: &Path) -> io::Result<Option<InTheWay>> {
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        if let Err(e) = may_remove_entries(&dir) {
            return Ok(Some(InTheWay::Fixed(dir, e)));
        }
        for entry in fs::read_dir(&dir)? {
            let entry = entry?;
            if entry.file_type()?.is_dir() {
                let path = entry.path();
                if is_marked(&path) {
                    return Ok(Some(InTheWay::Output(path)));
                }
                stack.push(path);
            }
        }
    }
    Ok(None)
}

/// Whether this process may remove the entries of the directory `dir` (write and search
/// permission, as `access(2)` answers for it, which knows of read-only file systems and
/// immutable directories too).
#[cfg(unix)]
fn may_remove_entries(dir: &Path) -> io::Result<()> {
    use rustix::fs::{access, Access};
    access(dir, Access::WRITE_OK | Access::EXEC_OK).map_err(io::Error::from)
}

#[cfg(not(unix))]
fn may_remove_entries(_dir: &Path) -> io::Result<()> {
    Ok(())
}

/// Refuses (as bad input) an output `real` (the resolved `--out`, named `shown`) inside an
/// output directory of dh's: the next command into that one replaces it as a whole and
/// would delete this output with it.
fn check_not_nested(real: &Path, shown: &Path) -> anyhow::Result<()> {
    match real.ancestors().skip(1).find(|a| is_marked(a)) {
        Some(outer) => Err(bad(format!(
            "invalid value for `--out`: `{}` is inside `{}`, an output directory of dh's (it \
             holds `{MARKER}`): the next command into that directory replaces it as a whole \
             and would delete this output with it; choose an --out outside it",
            shown.display(),
            outer.display()
        ))),
        None => Ok(()),
    }
}

/// Creates `dir` and its missing ancestors, returning those it created, outermost first.
fn create_parents(dir: &Path) -> io::Result<Vec<PathBuf>> {
    let mut missing = Vec::new();
    let mut cur = Some(dir);
    while let Some(d) = cur {
        if fs::symlink_metadata(d).is_ok() {
            break;
        }
        missing.push(d.to_path_buf());
        cur = d.parent();
    }
    missing.reverse();
    let mut created = Vec::new();
    for d in missing {
        match fs::create_dir(&d) {
            Ok(()) => created.push(d),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
            Err(e) => {
                remove_created(&created);
                return Err(e);
            }
        }
    }
    Ok(created)
}

/// The advisory lock beside an output directory.
#[derive(Debug)]
struct Lock {
    path: PathBuf,
    _file: File,
}

/// The flags that keep an open from following a symbolic link at the lock's place (and from
/// blocking on a FIFO put there); none where the system has none.
#[cfg(unix)]
fn lock_open_flags(options: &mut fs::OpenOptions) -> &mut fs::OpenOptions {
    use rustix::fs::OFlags;
    use std::os::unix::fs::OpenOptionsExt;
    // The system's own bits (rustix takes them from it), as the `i32` of `open`.
    let flags = (OFlags::NOFOLLOW | OFlags::NONBLOCK | OFlags::CLOEXEC).bits() as i32;
    options.custom_flags(flags).mode(0o644)
}

#[cfg(not(unix))]
fn lock_open_flags(options: &mut fs::OpenOptions) -> &mut fs::OpenOptions {
    options
}

/// Whether `meta` is a regular file with one name: what a lock file dh made is. A
/// symbolic link, a hard link to another file, a directory or a device is not.
#[cfg(unix)]
fn is_plain_file(meta: &fs::Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    meta.file_type().is_file() && meta.nlink() == 1
}

#[cfg(not(unix))]
fn is_plain_file(meta: &fs::Metadata) -> bool {
    meta.file_type().is_file()
}

impl Lock {
    /// Takes the lock `path` for the output directory `shown`, or refuses: another run
    /// holds it, or something other than a lock file of dh's is at its place. The lock file
    /// is always a new file (`O_CREAT | O_EXCL`, which never follows a symbolic link) and
    /// its content is the holder's process id; nothing already at `path` is ever written:
    /// a stale lock (a regular file of one link that no process holds) is removed and made
    /// anew, anything else (a symbolic link, dangling or not, a hard link, a directory) is
    /// refused as bad input and left as it is.
    fn acquire(path: PathBuf, shown: &Path) -> anyhow::Result<Self> {
        let cannot = |e: io::Error| {
            anyhow::Error::new(e).context(format!(
                "cannot create the lock file `{}` {}",
                path.display(),
                out_dir_context("of", shown)
            ))
        };
        let not_a_lock = || {
            bad(format!(
                "invalid value for `--out`: `{}` is in the way of its lock file: it is not a \
                 regular file of one link that dh made (a symbolic link, a hard link, a \
                 directory...), so dh neither writes nor removes it; remove it, or choose \
                 another --out",
                path.display()
            ))
        };
        // A stale lock taken: held (locked) until the new one is, so that a run that
        // opened it meanwhile finds it locked and is refused rather than removing ours.
        let mut _stale: Option<File> = None;
        loop {
            let mut options = fs::OpenOptions::new();
            options.read(true).write(true).create_new(true);
            match lock_open_flags(&mut options).open(&path) {
                Ok(mut file) => {
                    if !try_lock(&file).map_err(cannot)? {
                        // Another run opened it before we locked it: it is that run's.
                        return Err(held(&path, shown, &file));
                    }
                    // A run that took our new file for a stale one removed it: try again.
                    if same_file(&file, &path) {
                        let _ = writeln!(file, "{}", std::process::id());
                        return Ok(Self { path, _file: file });
                    }
                    continue;
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {}
                Err(e) => return Err(cannot(e)),
            }
            // Something is there: look at it without following it.
            match fs::symlink_metadata(&path) {
                Ok(meta) if is_plain_file(&meta) => {}
                Ok(_) => return Err(not_a_lock()),
                // Removed meanwhile: try again.
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(e) => return Err(cannot(e)),
            }
            let mut options = fs::OpenOptions::new();
            options.read(true);
            let file = match lock_open_flags(&mut options).open(&path) {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                // A symbolic link put there since (ELOOP), or no permission.
                Err(_) if !fs::symlink_metadata(&path).is_ok_and(|m| is_plain_file(&m)) => {
                    return Err(not_a_lock())
                }
                Err(e) => return Err(cannot(e)),
            };
            if !file.metadata().is_ok_and(|m| is_plain_file(&m)) {
                return Err(not_a_lock());
            }
            if !try_lock(&file).map_err(cannot)? {
                return Err(held(&path, shown, &file));
            }
            // No one holds it: a killed run's. Removed (if it is still the file we hold)
            // and made anew.
            if same_file(&file, &path) {
                fs::remove_file(&path).map_err(cannot)?;
            }
            _stale = Some(file);
        }
    }
}

/// The refusal of a second run: `file` at `path` is locked by another run, whose process id
/// it holds.
fn held(path: &Path, shown: &Path, file: &File) -> anyhow::Error {
    use std::io::Read;
    let mut holder = String::new();
    // At most a process id: a file put there is not read whole.
    let _ = file.take(32).read_to_string(&mut holder);
    let holder = match holder.trim() {
        "" => String::new(),
        pid if pid.bytes().all(|b| b.is_ascii_digit()) => format!(" (process {pid})"),
        _ => String::new(),
    };
    bad(format!(
        "the output directory `{}` is being written by another dh run{holder} (it holds \
         `{}`); wait for it to finish, or choose another --out",
        shown.display(),
        path.display()
    ))
}

#[cfg(unix)]
fn try_lock(file: &File) -> io::Result<bool> {
    use rustix::fs::{flock, FlockOperation};
    match flock(file, FlockOperation::NonBlockingLockExclusive) {
        Ok(()) => Ok(true),
        Err(e) if e == rustix::io::Errno::WOULDBLOCK => Ok(false),
        Err(e) => Err(e.into()),
    }
}

/// Without Unix advisory locks, the lock is not taken (documented in `docs/cli.md`).
#[cfg(not(unix))]
fn try_lock(_file: &File) -> io::Result<bool> {
    Ok(true)
}

/// Whether `path` (not followed, if a symbolic link) is the file `file` has open.
#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), fs::symlink_metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_file: &File, path: &Path) -> bool {
    path.exists()
}

/// Exchanges the directories `a` and `b` atomically; `Ok(false)` if the system or the file
/// system cannot.
#[cfg(any(target_os = "linux", target_os = "android"))]
fn exchange(a: &Path, b: &Path) -> io::Result<bool> {
    use rustix::fs::{renameat_with, RenameFlags, CWD};
    use rustix::io::Errno;
    match renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE) {
        Ok(()) => Ok(true),
        // EINVAL: the file system does not support the flag; ENOSYS: a kernel before 3.15.
        Err(e) if e == Errno::INVAL || e == Errno::NOSYS || e == Errno::OPNOTSUPP => Ok(false),
        Err(e) => Err(e.into()),
    }
}

#[cfg(not(any(target_os = "linux", target_os = "android")))]
fn exchange(_a: &Path, _b: &Path) -> io::Result<bool> {
    Ok(false)
}

/// Replaces the directory `target` by `new` without an exchange: `target` is renamed to
/// `aside` (which the caller then removes), `new` to `target`; if the second rename fails,
/// `aside` is renamed back.
fn replace_by_renames(new: &Path, target: &Path, aside: &Path) -> io::Result<()> {
    fs::rename(target, aside)?;
    if let Err(e) = fs::rename(new, target) {
        let _ = fs::rename(aside, target);
        return Err(e);
    }
    Ok(())
}

/// Removes the previous output `old`, set aside once the new one is in place at `shown`;
/// where it cannot be (a file that appeared in it, or one dh may not remove, though
/// [`OutputDir::begin`] checked its directories), a warning says where it stays. The next
/// commit into `shown` tries again ([`remove_stale`]).
fn remove_previous(old: &Path, shown: &Path) {
    if let Err(e) = remove_tree(old) {
        crate::ui::eprint_line(&format!(
            "warning: the new output is in place at `{}`, but the previous one could not be \
             removed ({e}): it stays at `{}`; remove it yourself (the next command into \
             this --out tries again)",
            shown.display(),
            old.display()
        ));
    }
}

/// Removes the temporary directories that runs into `target` killed outright (SIGKILL,
/// power loss) left beside it: `.dh-NAME-PID-N.tmp` and `.dh-NAME-PID-N.tmp-old.tmp`,
/// each holding the [`MARKER`] (or empty, killed before it was written). Called after a
/// commit, under the lock: a run creates such a directory only while it holds the lock,
/// so none of them is a live run's. Without advisory locks (not Unix) nothing is removed.
fn remove_stale(target: &Path) {
    if !cfg!(unix) {
        return;
    }
    let (Some(parent), Some(name)) = (target.parent(), target.file_name()) else {
        return;
    };
    let prefix = format!(".dh-{}-", name.to_string_lossy());
    let Ok(entries) = fs::read_dir(parent) else {
        return;
    };
    let number = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    for entry in entries.flatten() {
        let file = entry.file_name();
        let Some(rest) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else {
            continue;
        };
        let rest = rest
            .strip_suffix(".tmp-old.tmp")
            .or_else(|| rest.strip_suffix(".tmp"));
        let Some((pid, n)) = rest.and_then(|r| r.split_once('-')) else {
            continue;
        };
        let path = entry.path();
        let dir = fs::symlink_metadata(&path).is_ok_and(|m| m.is_dir());
        if !(number(pid) && number(n) && dir) {
            continue;
        }
        if path.join(MARKER).is_file() {
            let _ = remove_tree(&path);
        } else {
            // Only if empty: a directory of someone else's is kept.
            let _ = fs::remove_dir(&path);
        }
    }
}

static COUNTER: AtomicU64 = AtomicU64::new(0);

/// An output directory being written: the sibling temporary directory that will replace
/// `--out` as a whole ([`commit`](Self::commit)), and the lock beside it. Dropped without
/// a commit, it removes the temporary directory, the lock and the parent directories it
/// created: the previous output stays as it was.
#[derive(Debug)]
pub struct OutputDir {
    shown: PathBuf,
    target: PathBuf,
    staging: PathBuf,
    lock: Option<Lock>,
    created: Vec<PathBuf>,
}

impl OutputDir {
    /// Checks `dir` (absent, empty or dh's: anything else is bad input), creates its parent
    /// directories, takes the lock beside it (a second run into it is refused as bad input)
    /// and creates the temporary directory with the marker.
    pub fn begin(dir: &Path) -> anyhow::Result<Self> {
        // As given (a name too long for the system cannot be resolved), and as resolved.
        if let Some(Component::Normal(n)) = dir.components().next_back() {
            check_name_length(n)?;
        }
        let target = resolve(dir)?;
        let name = match target.components().next_back() {
            Some(Component::Normal(n)) => {
                check_name_length(n)?;
                n.to_string_lossy().into_owned()
            }
            _ => {
                return Err(bad(format!(
                    "invalid value for `--out`: `{}` cannot be replaced (choose a directory \
                     of its own)",
                    dir.display()
                )))
            }
        };
        let parent = target.parent().unwrap_or(Path::new("/")).to_path_buf();
        check_not_nested(&target, dir)?;
        existing(&target, dir)?;
        let mut reg = registry();
        let created =
            create_parents(&parent).with_context(|| out_dir_context("cannot create", dir))?;
        reg.created.extend(created.iter().cloned());
        let mut this = Self {
            shown: dir.to_path_buf(),
            target,
            staging: PathBuf::new(),
            lock: None,
            created,
        };
        let lock_path = parent.join(format!("{name}{LOCK_SUFFIX}"));
        // Registered before it exists: the signal handler removes it if it does.
        reg.locks.push(lock_path.clone());
        let lock = Lock::acquire(lock_path.clone(), dir);
        match lock {
            Ok(l) => this.lock = Some(l),
            Err(e) => {
                // Not ours to remove: another run holds it.
                forget(&mut reg.locks, &lock_path);
                drop(reg);
                return Err(e);
            }
        }
        drop(reg);
        // Checked again under the lock: another dh may have written it meanwhile.
        existing(&this.target, dir)?;
        let mut reg = registry();
        let staging = loop {
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let p = parent.join(format!(".dh-{name}-{}-{n}.tmp", std::process::id()));
            match fs::create_dir(&p) {
                Ok(()) => break p,
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => {
                    return Err(e).with_context(|| {
                        format!(
                            "cannot write in `{}` {}",
                            parent.display(),
                            out_dir_context("beside", dir)
                        )
                    })
                }
            }
        };
        reg.dirs.push(staging.clone());
        this.staging = staging;
        fs::write(
            this.staging.join(MARKER),
            format!(
                "Written by dh {}. dh replaces this directory as a whole when a command \
                 writes into it again; remove this file to keep it from doing so.\n",
                env!("CARGO_PKG_VERSION")
            ),
        )
        .with_context(|| {
            format!(
                "cannot write in `{}` {}",
                parent.display(),
                out_dir_context("beside", dir)
            )
        })?;
        Ok(this)
    }

    /// The output directory as given (`--out`).
    pub fn dir(&self) -> &Path {
        &self.shown
    }

    /// The temporary directory the result is written into until the commit.
    pub fn staging(&self) -> &Path {
        &self.staging
    }

    /// Creates the file `name` in the temporary directory, for a file written as the run
    /// goes (`trace.csv`).
    pub fn create_file(&self, name: &str) -> anyhow::Result<File> {
        let _reg = registry();
        File::create(self.staging.join(name))
            .with_context(|| format!("cannot write `{}`", self.shown.join(name).display()))
    }

    /// Writes every file of `outputs` into the temporary directory.
    pub fn write(&self, outputs: &Outputs) -> anyhow::Result<()> {
        // Under the registry's mutex: the signal handler never removes the directory while
        // a file is being created in it.
        let _reg = registry();
        for name in outputs.names() {
            let path = self.staging.join(name);
            if let Some(dir) = path.parent() {
                fs::create_dir_all(dir).with_context(|| {
                    format!("cannot write `{}`", self.shown.join(name).display())
                })?;
            }
            let bytes = outputs.get(name).unwrap_or_default();
            fs::write(&path, bytes)
                .with_context(|| format!("cannot write `{}`", self.shown.join(name).display()))?;
        }
        Ok(())
    }

    /// Swaps the temporary directory in as the output directory (see the module docs),
    /// removes the old one and releases the lock. On an error the previous output stays.
    pub fn commit(mut self) -> anyhow::Result<()> {
        let mut reg = registry();
        let result = self.swap(&mut reg);
        drop(reg);
        result
    }

    fn swap(&mut self, reg: &mut Registry) -> anyhow::Result<()> {
        let shown = self.shown.clone();
        let context = || format!("cannot replace the output directory `{}`", shown.display());
        match existing(&self.target, &self.shown)? {
            Existing::Absent => fs::rename(&self.staging, &self.target).with_context(context)?,
            Existing::Empty | Existing::Marked => {
                if exchange(&self.staging, &self.target).with_context(context)? {
                    // The old directory is now under the temporary name.
                    remove_previous(&self.staging, &self.shown);
                } else {
                    let mut aside = self.staging.clone().into_os_string();
                    aside.push("-old.tmp");
                    let aside = PathBuf::from(aside);
                    reg.dirs.push(aside.clone());
                    let replaced = replace_by_renames(&self.staging, &self.target, &aside);
                    if replaced.is_ok() {
                        remove_previous(&aside, &self.shown);
                    }
                    forget(&mut reg.dirs, &aside);
                    replaced.with_context(context)?;
                }
            }
        }
        forget(&mut reg.dirs, &self.staging);
        for d in &self.created {
            forget(&mut reg.created, d);
        }
        self.created.clear();
        self.staging = PathBuf::new();
        remove_stale(&self.target);
        self.release(reg);
        Ok(())
    }

    /// Writes `outputs`, commits, and prints `summary` and where the files went unless `ui`
    /// is quiet.
    pub fn finish(
        self,
        outputs: &Outputs,
        ui: &crate::ui::Ui,
        summary: impl AsRef<str>,
    ) -> anyhow::Result<()> {
        self.write(outputs)?;
        let dir = self.shown.clone();
        self.commit()?;
        ui.say(summary);
        let files = if outputs.len() == 1 { "file" } else { "files" };
        ui.say(format!(
            "wrote {} {files} to {}",
            outputs.len(),
            dir.display()
        ));
        Ok(())
    }

    fn release(&mut self, reg: &mut Registry) {
        if let Some(lock) = self.lock.take() {
            // Removed while still locked (if it is still ours), then unlocked by closing it.
            if same_file(&lock._file, &lock.path) {
                let _ = fs::remove_file(&lock.path);
            }
            forget(&mut reg.locks, &lock.path);
            drop(lock);
        }
    }
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        let mut reg = registry();
        if !self.staging.as_os_str().is_empty() {
            let _ = remove_tree(&self.staging);
            forget(&mut reg.dirs, &self.staging);
        }
        self.release(&mut reg);
        remove_created(&self.created);
        for d in &self.created {
            forget(&mut reg.created, d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn outputs(files: &[(&str, &str)]) -> Outputs {
        let mut o = Outputs::new();
        for (n, b) in files {
            o.add(*n, *b);
        }
        o
    }

    fn write(dir: &Path, files: &[(&str, &str)]) -> anyhow::Result<()> {
        let out = OutputDir::begin(dir)?;
        out.write(&outputs(files))?;
        out.commit()
    }

    #[test]
    fn a_directory_is_replaced_as_a_whole() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("a/b/out");
        write(&dir, &[("one.txt", "1"), ("sub/two.txt", "2")]).unwrap();
        assert_eq!(names(&dir), [MARKER, "one.txt", "sub"]);
        write(&dir, &[("three.txt", "3")]).unwrap();
        assert_eq!(names(&dir), [MARKER, "three.txt"]);
        // Nothing beside it but the directory itself.
        assert_eq!(names(&root.path().join("a/b")), ["out"]);
    }

    #[test]
    fn a_folder_not_made_by_dh_is_refused_and_kept() {
        let root = tempfile::tempdir().unwrap();
        fs::write(root.path().join("mine.txt"), "keep").unwrap();
        let e = write(root.path(), &[("x", "y")]).unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        assert!(e.to_string().contains(MARKER), "{e}");
        assert_eq!(names(root.path()), ["mine.txt"]);
        // A file in the way is refused too; an empty directory is fine.
        let e = write(&root.path().join("mine.txt"), &[("x", "y")]).unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        fs::create_dir(root.path().join("empty")).unwrap();
        write(&root.path().join("empty"), &[("x", "y")]).unwrap();
        assert_eq!(names(&root.path().join("empty")), [MARKER, "x"]);
    }

    #[test]
    fn a_second_writer_is_refused_while_the_first_holds_the_lock() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        let first = OutputDir::begin(&dir).unwrap();
        let e = OutputDir::begin(&dir).unwrap_err();
        assert_eq!(crate::error::exit_code(&e), 2);
        assert!(e.to_string().contains("another dh run"), "{e}");
        first.write(&outputs(&[("a", "1")])).unwrap();
        first.commit().unwrap();
        // Released and removed: the next run goes ahead.
        assert_eq!(names(root.path()), ["out"]);
        write(&dir, &[("b", "2")]).unwrap();
        assert_eq!(names(&dir), [MARKER, "b"]);
    }

    #[test]
    fn an_abandoned_run_leaves_the_old_directory_and_no_temporaries() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        write(&dir, &[("old", "1")]).unwrap();
        {
            let run = OutputDir::begin(&dir).unwrap();
            run.write(&outputs(&[("new", "2")])).unwrap();
            // Dropped: a failure after the run began.
        }
        assert_eq!(names(&dir), [MARKER, "old"]);
        assert_eq!(names(root.path()), ["out"]);
        // Parents it created are removed again.
        let deep = root.path().join("x/y/out");
        drop(OutputDir::begin(&deep).unwrap());
        assert_eq!(names(root.path()), ["out"]);
    }

    #[cfg(unix)]
    #[test]
    fn a_commit_removes_what_runs_killed_outright_left_beside_it() {
        // SIGKILL (an OOM kill, a batch system's time limit) skips the cleanup: the
        // temporary directory, with a partial trace, stayed beside the output forever.
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("out");
        write(&dir, &[("old", "1")]).unwrap();
        let marked = |name: &str| {
            let d = root.path().join(name);
            fs::create_dir(&d).unwrap();
            fs::write(d.join(MARKER), "").unwrap();
            fs::write(d.join("trace.csv"), "partial").unwrap();
        };
        // Left by killed runs into `out`: a staging directory, one set aside by the
        // fallback, one killed before its marker was written (empty).
        marked(".dh-out-4000001-0.tmp");
        marked(".dh-out-4000002-3.tmp-old.tmp");
        fs::create_dir(root.path().join(".dh-out-4000003-0.tmp")).unwrap();
        // Not `out`'s, or not dh's: kept.
        marked(".dh-out-1-4000004-0.tmp"); // a run into `out-1`
        marked(".dh-out-x-0.tmp");
        let user = root.path().join(".dh-out-5-5.tmp");
        fs::create_dir(&user).unwrap();
        fs::write(user.join("mine"), "keep").unwrap();
        fs::write(root.path().join(".dh-out-6-6.tmp"), "a file").unwrap();
        write(&dir, &[("new", "2")]).unwrap();
        assert_eq!(names(&dir), [MARKER, "new"]);
        assert_eq!(
            names(root.path()),
            [
                ".dh-out-1-4000004-0.tmp",
                ".dh-out-5-5.tmp",
                ".dh-out-6-6.tmp",
                ".dh-out-x-0.tmp",
                "out"
            ]
        );
    }

    #[test]
    fn the_fallback_replaces_by_two_renames() {
        let root = tempfile::tempdir().unwrap();
        let (new, target, aside) = (
            root.path().join("new"),
            root.path().join("target"),
            root.path().join("aside"),
        );
        fs::create_dir(&new).unwrap();
        fs::write(new.join("n"), "").unwrap();
        fs::create_dir(&target).unwrap();
        fs::write(target.join("o"), "").unwrap();
        replace_by_renames(&new, &target, &aside).unwrap();
        assert_eq!(names(root.path()), ["aside", "target"]);
        assert_eq!(names(&aside), ["o"]);
        fs::remove_dir_all(&aside).unwrap();
        assert_eq!(names(&target), ["n"]);
        // A failing second rename puts the old directory back.
        fs::create_dir(&new).unwrap();
        let missing = root.path().join("missing");
        assert!(replace_by_renames(&missing, &target, &aside).is_err());
        assert_eq!(names(&target), ["n"]);
    }
}
