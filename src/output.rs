//! Output folders and files that never lose a user's data.
//!
//! springbead never deletes a file it did not write. A command's `--out DIR` is written in a
//! fresh, uniquely named working folder beside DIR ([`OutputDir::create`], before any long
//! work, so an unusable target is refused at once) and renamed to DIR when complete
//! ([`OutputDir::finish`]). The finished folder holds a marker file listing what springbead
//! wrote into it. An existing DIR is replaced only when it is empty or holds nothing but such
//! a listed output; otherwise the command refuses with one line, unless `--force` is given,
//! in which case the old folder is kept under a new name beside it, never deleted. A target
//! that resolves to a folder holding the current directory (`.`, `..`, `x/..`) is refused.
//! Single files ([`write_file`]) go through a uniquely named temporary file and a rename.
//!
//! A marker is read as an input is (a regular file of capped size) and must list plain file
//! names only: a line with a separator, `.` or `..` makes the folder foreign, so a forged
//! marker can never name a file outside its folder. A working folder holds a marker of its
//! own ([`PARTIAL_MARKER`], with the process id); one left by a process that is gone (killed
//! with SIGKILL, a power cut) is swept by the next run into the same target. SIGINT and
//! SIGTERM are caught ([`interrupted`]): the frame loop stops, working folders are removed.

use std::ffi::OsString;
use std::fmt::Display;
use std::io::Write as _;
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicI32, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use crate::input_file;

/// The marker file of a finished output folder: its first line is `MARKER_HEADER`, the
/// others name the files springbead wrote.
pub const MARKER: &str = ".springbead-output";
const MARKER_HEADER: &str = "springbead output: the files below were written by springbead";

/// The marker of a working folder: its first line is `PARTIAL_HEADER`, its second the id of
/// the process writing it.
pub const PARTIAL_MARKER: &str = ".springbead-partial";
const PARTIAL_HEADER: &str = "springbead working folder: removed when its run ends";

/// The largest marker read, bytes (a listing of some ten thousand files).
const MAX_MARKER_BYTES: u64 = 1 << 20;

/// The longest file name most file systems take, bytes.
const MAX_NAME_BYTES: usize = 255;

/// Why an output could not be made.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{flag} {path}: {reason}")]
    Refused {
        flag: String,
        path: String,
        reason: String,
    },
    // The OS error is part of the one line, not a `source`: a chain would print it twice.
    #[error("{path}: {what}: {err}")]
    Io {
        path: String,
        what: &'static str,
        err: std::io::Error,
    },
}

fn io<'a>(path: &'a Path, what: &'static str) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |err| OutputError::Io {
        path: path.display().to_string(),
        what,
        err,
    }
}

/// The signal (SIGINT 2, SIGTERM 15) that asked this process to stop, once one has.
static INTERRUPTED: AtomicI32 = AtomicI32::new(0);

/// The working folders of this process not yet finished or dropped.
static WORKING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

/// A run stopped by a signal: its working folders are removed, and the process exits with
/// 128 + the signal's number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("stopped by {} (signal {signal}); the unfinished output was removed", signal_name(*.signal))]
pub struct Interrupted {
    pub signal: i32,
}

impl Interrupted {
    /// The exit code: 130 for SIGINT, 143 for SIGTERM.
    pub fn exit_code(self) -> u8 {
        (128 + self.signal).clamp(0, 255) as u8
    }
}

fn signal_name(signal: i32) -> &'static str {
    match signal {
        2 => "SIGINT",
        15 => "SIGTERM",
        _ => "a signal",
    }
}

/// Records that `signal` asked the process to stop (the signal handler's thread).
pub fn interrupt(signal: i32) {
    INTERRUPTED.store(signal, Ordering::SeqCst);
}

/// Err once a signal asked the process to stop: long loops (the frame loop, `sim`) call this
/// between frames and return the error, which unwinds their output folders.
pub fn interrupted() -> Result<(), Interrupted> {
    match INTERRUPTED.load(Ordering::SeqCst) {
        0 => Ok(()),
        signal => Err(Interrupted { signal }),
    }
}

/// Removes every working folder of this process (the signal handler's last resort, when the
/// run did not stop by itself in time).
pub fn remove_working_folders() {
    let folders = std::mem::take(&mut *WORKING.lock().unwrap_or_else(|e| e.into_inner()));
    for dir in folders {
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Has `dir`, a folder of this process's own, removed with the working folders when a
/// signal ends the process ([`remove_working_folders`]).
pub fn remove_at_signal(dir: &Path) {
    register_working(dir);
}

fn register_working(dir: &Path) {
    WORKING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .push(dir.to_path_buf());
}

fn unregister_working(dir: &Path) {
    WORKING
        .lock()
        .unwrap_or_else(|e| e.into_inner())
        .retain(|d| d != dir);
}

/// The start of the hidden names beside `target` of `kind`: `.NAME.springbead-KIND-`, with
/// NAME cut (at a character) so that a whole sibling's name fits in 255 bytes.
fn sibling_prefix(target: &Path, kind: &str) -> String {
    let name = target
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    // Room for the pid, the counter and the nanoseconds: at most 10 + 20 + 8 and two dashes.
    let tail = format!(".springbead-{kind}-");
    let room = MAX_NAME_BYTES - 1 - tail.len() - 40;
    let mut cut = name.len().min(room);
    while !name.is_char_boundary(cut) {
        cut -= 1;
    }
    format!(".{}{tail}", &name[..cut])
}

/// A name beside `target` that nothing else uses: `.NAME.springbead-KIND-PID-N-NANOS`.
fn sibling(target: &Path, kind: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    target.with_file_name(format!(
        "{}{}-{n}-{nanos:08x}",
        sibling_prefix(target, kind),
        std::process::id()
    ))
}

/// Whether process `pid` is alive; `None` where this system cannot tell.
fn process_alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    proc.join("self")
        .exists()
        .then(|| proc.join(pid.to_string()).exists())
}

/// Removes the working folders beside `target` that a process now gone left behind (see the
/// module docs): only a folder whose own marker says it is one, and only its plain files.
fn sweep_abandoned(target: &Path) {
    let prefix = sibling_prefix(target, "partial");
    let Some(parent) = target.parent() else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid == std::process::id() || process_alive(pid) != Some(false) {
            continue;
        }
        let dir = entry.path();
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        let marked = input_file::read_capped_text(&dir.join(PARTIAL_MARKER), 256, "marker")
            .is_ok_and(|t| {
                let mut lines = t.lines();
                lines.next() == Some(PARTIAL_HEADER) && lines.next() == Some(&pid.to_string())
            });
        if !(is_dir && marked) {
            continue;
        }
        let Ok(files) = std::fs::read_dir(&dir) else {
            continue;
        };
        for f in files.flatten() {
            if f.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(f.path());
            }
        }
        match std::fs::remove_dir(&dir) {
            Ok(()) => log::info!(
                "{}: removed an unfinished output of a run that is gone (process {pid})",
                dir.display()
            ),
            Err(_) => log::warn!(
                "{}: an unfinished output of a run that is gone; kept (it holds folders)",
                dir.display()
            ),
        }
    }
}

/// The absolute form of `path` with its parent resolved (links and `..` followed) where the
/// parent exists.
fn resolved(path: &Path) -> std::io::Result<PathBuf> {
    let abs = std::path::absolute(path)?;
    match (abs.parent(), abs.file_name()) {
        (Some(parent), Some(name)) if parent.exists() => Ok(parent.canonicalize()?.join(name)),
        _ => Ok(abs),
    }
}

/// Whether `name` is a plain file name: no separator, not `.` or `..`, not empty, and not
/// the marker itself.
fn plain_name(name: &str) -> bool {
    let mut parts = Path::new(name).components();
    matches!(
        (parts.next(), parts.next()),
        (Some(Component::Normal(n)), None) if n == name
    ) && !name.contains(['/', '\\', '\0'])
        && name != MARKER
}

/// The files a folder's marker lists, when the marker is a regular file of capped size
/// with the header and nothing but plain file names; `None` otherwise (the folder is not
/// springbead's, whatever the marker says).
fn listed_files(dir: &Path) -> Option<Vec<OsString>> {
    let path = dir.join(MARKER);
    // The marker itself, not a link to one.
    if !std::fs::symlink_metadata(&path).is_ok_and(|m| m.is_file()) {
        return None;
    }
    let text = input_file::read_capped_text(&path, MAX_MARKER_BYTES, "marker").ok()?;
    let mut lines = text.lines();
    if lines.next() != Some(MARKER_HEADER) {
        return None;
    }
    lines
        .map(|l| plain_name(l).then(|| OsString::from(l)))
        .collect()
}

/// What is in an existing folder that springbead did not write (by its marker); empty when
/// every entry is listed.
fn foreign_entries(dir: &Path) -> std::io::Result<Vec<OsString>> {
    let (valid, listed) = match listed_files(dir) {
        Some(listed) => (true, listed),
        None => (false, Vec::new()),
    };
    let mut foreign = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name();
        let ours =
            (name == MARKER && valid) || (listed.contains(&name) && entry.file_type()?.is_file());
        if !ours {
            foreign.push(name);
        }
    }
    foreign.sort();
    Ok(foreign)
}

/// Removes a finished output folder that holds only the files its marker lists: those
/// files, the marker, then the folder (left in place, with a warning, if anything else
/// appeared in it meanwhile).
fn remove_output(dir: &Path) {
    let Some(listed) = listed_files(dir) else {
        log::warn!("{}: kept (its marker is not springbead's)", dir.display());
        return;
    };
    for name in listed
        .iter()
        .map(OsString::as_os_str)
        .chain([MARKER.as_ref()])
    {
        let p = dir.join(name);
        // Plain names only (checked above), and only regular files: never a link's target.
        if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_file()) {
            let _ = std::fs::remove_file(&p);
        }
    }
    if std::fs::remove_dir(dir).is_err() {
        log::warn!(
            "{}: kept (it holds files springbead did not write)",
            dir.display()
        );
    }
}

/// Err when `target` exists and may not be replaced (see the module docs).
fn check_replaceable(flag: &str, target: &Path, force: bool) -> Result<(), OutputError> {
    let meta = match std::fs::symlink_metadata(target) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(target, "cannot read")(e)),
    };
    let refuse = |reason: String| OutputError::Refused {
        flag: flag.to_string(),
        path: target.display().to_string(),
        reason,
    };
    if meta.is_symlink() {
        return Err(refuse(
            "is a symbolic link; give the folder itself or a new folder's name".into(),
        ));
    }
    if !meta.is_dir() {
        return Err(refuse(
            "exists and is not a folder; give a new folder's name".into(),
        ));
    }
    if force {
        return Ok(());
    }
    let foreign = foreign_entries(target).map_err(io(target, "cannot list"))?;
    if !foreign.is_empty() {
        let names: Vec<String> = foreign
            .iter()
            .take(3)
            .map(|n| n.to_string_lossy().into_owned())
            .collect();
        let more = if foreign.len() > 3 { ", ..." } else { "" };
        return Err(refuse(format!(
            "exists and holds files springbead did not write ({}{more}); give a new folder, or --force to keep the old one beside it under another name",
            names.join(", ")
        )));
    }
    Ok(())
}

/// An output folder being written: files go into [`OutputDir::path`], and
/// [`OutputDir::finish`] puts them at the target. Dropped unfinished, the working folder
/// (springbead's own) is removed and the target is left as it was.
#[derive(Debug)]
pub struct OutputDir {
    flag: String,
    target: PathBuf,
    work: PathBuf,
    force: bool,
    done: bool,
}

impl OutputDir {
    /// Checks that `target` may be written (see the module docs) and makes the working
    /// folder beside it. `flag` names the option in errors (`--out`).
    pub fn create(flag: &str, target: &Path, force: bool) -> Result<Self, OutputError> {
        let refuse = |reason: String| OutputError::Refused {
            flag: flag.to_string(),
            path: target.display().to_string(),
            reason,
        };
        if target.as_os_str().is_empty() {
            return Err(refuse("empty path".into()));
        }
        let named = matches!(target.components().next_back(), Some(Component::Normal(_)));
        if !named {
            return Err(refuse(
                "names a folder by `.`, `..` or a root; give a new folder's name".into(),
            ));
        }
        let abs = resolved(target).map_err(io(target, "cannot resolve the path"))?;
        let cwd = std::env::current_dir()
            .and_then(|d| d.canonicalize())
            .map_err(io(target, "cannot read the current directory"))?;
        let real = abs.canonicalize().unwrap_or_else(|_| abs.clone());
        if cwd.starts_with(&real) {
            return Err(refuse(
                "is the current directory or holds it; give a new folder's name".into(),
            ));
        }
        check_replaceable(flag, &abs, force)?;
        let parent = abs
            .parent()
            .ok_or_else(|| refuse("has no parent folder".into()))?;
        std::fs::create_dir_all(parent).map_err(io(parent, "cannot create the folder"))?;
        sweep_abandoned(&abs);
        let mut work = sibling(&abs, "partial");
        let mut tries = 0;
        loop {
            match std::fs::create_dir(&work) {
                Ok(()) => break,
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && tries < 16 => {
                    tries += 1;
                    work = sibling(&abs, "partial");
                }
                Err(e) => {
                    return Err(OutputError::Io {
                        path: parent.display().to_string(),
                        what: "cannot write in this folder",
                        err: e,
                    });
                }
            }
        }
        register_working(&work);
        let marked = write_lines(
            &work,
            PARTIAL_MARKER,
            &[PARTIAL_HEADER.to_string(), std::process::id().to_string()],
        );
        if let Err(e) = marked {
            let _ = std::fs::remove_dir_all(&work);
            unregister_working(&work);
            return Err(e);
        }
        Ok(Self {
            flag: flag.to_string(),
            target: abs,
            work,
            force,
            done: false,
        })
    }

    /// The folder to write into.
    pub fn path(&self) -> &Path {
        &self.work
    }

    /// The folder the output ends up in (absolute).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Writes the marker and puts the folder at the target: an existing output folder there
    /// is replaced (or, with `--force` and files springbead did not write, renamed aside).
    pub fn finish(mut self) -> Result<PathBuf, OutputError> {
        let _ = std::fs::remove_file(self.work.join(PARTIAL_MARKER));
        let mut names: Vec<String> = std::fs::read_dir(&self.work)
            .map_err(io(&self.work, "cannot list"))?
            .filter_map(Result::ok)
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != MARKER && n != PARTIAL_MARKER)
            .collect();
        names.sort();
        let marker: Vec<String> = std::iter::once(MARKER_HEADER.to_string())
            .chain(names)
            .collect();
        write_lines(&self.work, MARKER, &marker)?;
        // Another run may finish into the same target meanwhile: try a few times.
        for _ in 0..8 {
            check_replaceable(&self.flag, &self.target, self.force)?;
            match std::fs::symlink_metadata(&self.target) {
                Err(_) => match std::fs::rename(&self.work, &self.target) {
                    Ok(()) => {
                        self.done = true;
                        unregister_working(&self.work);
                        return Ok(self.target.clone());
                    }
                    // Another run put a folder there meanwhile: try again.
                    Err(e) if raced(&e) => {}
                    Err(e) => return Err(io(&self.target, "cannot put the output here")(e)),
                },
                Ok(_) => {
                    let aside = sibling(&self.target, "old");
                    match std::fs::rename(&self.target, &aside) {
                        Ok(()) => {}
                        // Another run moved it meanwhile: try again.
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                        Err(e) => {
                            return Err(OutputError::Refused {
                                flag: self.flag.clone(),
                                path: self.target.display().to_string(),
                                reason: format!(
                                    "the folder there cannot be moved aside ({e}); a mount point or a folder in use cannot be replaced: give a new folder's name, such as one inside it"
                                ),
                            });
                        }
                    }
                    let renamed = std::fs::rename(&self.work, &self.target);
                    let ours = foreign_entries(&aside).is_ok_and(|f| f.is_empty());
                    if ours {
                        remove_output(&aside);
                    } else {
                        let kept = keep_aside(&self.target, &aside);
                        log::warn!(
                            "{} {}: the folder that was there is now {}",
                            self.flag,
                            self.target.display(),
                            kept.display()
                        );
                    }
                    if renamed.is_ok() {
                        self.done = true;
                        unregister_working(&self.work);
                        return Ok(self.target.clone());
                    }
                }
            }
        }
        Err(OutputError::Refused {
            flag: self.flag.clone(),
            path: self.target.display().to_string(),
            reason: "another run keeps writing this folder; the output was not written".into(),
        })
    }
}

/// Whether a rename onto a target failed because something appeared there meanwhile.
fn raced(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::AlreadyExists | std::io::ErrorKind::DirectoryNotEmpty
    )
}

/// Gives a folder moved aside by `--force` a visible name beside `target`: `NAME.old-N`,
/// the first N free. Returns where it is.
fn keep_aside(target: &Path, aside: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    for n in 1..1000 {
        let kept = target.with_file_name(format!("{name}.old-{n}"));
        if std::fs::symlink_metadata(&kept).is_err() && std::fs::rename(aside, &kept).is_ok() {
            return kept;
        }
    }
    aside.to_path_buf()
}

impl Drop for OutputDir {
    fn drop(&mut self) {
        if !self.done {
            // The working folder is springbead's own, named for this process alone.
            let _ = std::fs::remove_dir_all(&self.work);
            unregister_working(&self.work);
        }
    }
}

/// Writes `bytes` to `path` through a uniquely named temporary file beside it, renamed when
/// complete, so a reader never sees half a file.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    write_with(path, |f| f.write_all(bytes))
}

/// Writes `lines` (a header first), one a line, to `dir/name` atomically.
pub fn write_lines(dir: &Path, name: &str, lines: &[String]) -> Result<PathBuf, OutputError> {
    let path = dir.join(name);
    write_with(&path, |f| {
        for l in lines {
            writeln!(f, "{l}")?;
        }
        Ok(())
    })?;
    Ok(path)
}

/// Writes `path` through `fill` on a uniquely named temporary file beside it, then renames
/// it; on an error the temporary file is removed and `path` is untouched.
pub fn write_with(
    path: &Path,
    fill: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), OutputError> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).map_err(io(parent, "cannot create the folder"))?;
    }
    let tmp = sibling(path, "tmp");
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&tmp)
        .map_err(io(path, "cannot write"))?;
    let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
    let written = fill(&mut w)
        .and_then(|()| w.flush())
        .and_then(|()| w.get_ref().sync_all());
    drop(w);
    if let Err(e) = written.and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(path, "cannot write")(e));
    }
    Ok(())
}

/// Progress of a long command on stderr: a bar when stderr is a terminal, otherwise a log
/// line every few seconds.
pub struct Progress {
    bar: Option<indicatif::ProgressBar>,
    what: String,
    total: u64,
    done: u64,
    started: Instant,
    last_line: Instant,
    every: Duration,
}

impl Progress {
    /// Progress of `total` units of `what` ("steps", "frames").
    pub fn new(what: impl Display, total: u64) -> Self {
        use std::io::IsTerminal as _;
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = indicatif::ProgressBar::new(total);
            if let Ok(style) = indicatif::ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} ({elapsed}, about {eta} left)",
            ) {
                bar.set_style(style.progress_chars("=> "));
            }
            bar.set_message(what.to_string());
            bar
        });
        let now = Instant::now();
        Self {
            bar,
            what: what.to_string(),
            total,
            done: 0,
            started: now,
            last_line: now,
            every: Duration::from_secs(5),
        }
    }

    /// `n` more units done.
    pub fn inc(&mut self, n: u64) {
        self.done += n;
        match &self.bar {
            Some(bar) => bar.inc(n),
            None => {
                if self.last_line.elapsed() >= self.every && self.done < self.total {
                    self.last_line = Instant::now();
                    let s = self.started.elapsed().as_secs_f64();
                    let left = if self.done == 0 {
                        String::new()
                    } else {
                        let left = s / self.done as f64 * (self.total - self.done) as f64;
                        format!(", about {left:.0} s left")
                    };
                    log::info!(
                        "{}: {} of {} ({:.0} %), {s:.0} s so far{left}",
                        self.what,
                        self.done,
                        self.total,
                        100.0 * self.done as f64 / self.total.max(1) as f64
                    );
                }
            }
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder under the system's temporary folder, unique to this test.
    fn sandbox(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("springbead-output-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("sandbox");
        dir.canonicalize().expect("sandbox path")
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn write_output(target: &Path, force: bool, file: &str) -> Result<PathBuf, OutputError> {
        let out = OutputDir::create("--out", target, force)?;
        write_file(&out.path().join(file), b"data").expect("write");
        out.finish()
    }

    #[test]
    fn a_new_folder_gets_the_files_and_a_marker_and_nothing_is_left_beside_it() {
        let dir = sandbox("new");
        let target = dir.join("run");
        write_output(&target, false, "a.csv").expect("written");
        assert_eq!(names(&target), vec![MARKER.to_string(), "a.csv".into()]);
        assert_eq!(names(&dir), vec!["run".to_string()]);
        // A second run replaces the first: only its own files remain.
        write_output(&target, false, "b.csv").expect("replaced");
        assert_eq!(names(&target), vec![MARKER.to_string(), "b.csv".into()]);
        assert_eq!(names(&dir), vec!["run".to_string()]);
    }

    #[test]
    fn a_folder_with_a_file_springbead_did_not_write_is_refused_and_kept() {
        let dir = sandbox("foreign");
        let target = dir.join("keep");
        std::fs::create_dir(&target).expect("mkdir");
        std::fs::write(target.join("thesis.txt"), "mine").expect("plant");
        let e = write_output(&target, false, "a.csv").expect_err("refused");
        assert!(e.to_string().contains("thesis.txt"), "{e}");
        assert_eq!(names(&target), vec!["thesis.txt".to_string()]);
        assert_eq!(
            names(&dir),
            vec!["keep".to_string()],
            "no working folder left"
        );
        // A planted file in an old output counts as foreign too.
        let out = dir.join("out");
        write_output(&out, false, "a.csv").expect("written");
        std::fs::write(out.join("notes.txt"), "mine").expect("plant");
        assert!(write_output(&out, false, "a.csv").is_err());
        assert!(out.join("notes.txt").exists());
        // --force keeps the old folder under another name.
        write_output(&target, true, "a.csv").expect("forced");
        assert_eq!(names(&target), vec![MARKER.to_string(), "a.csv".into()]);
        let kept = dir.join("keep.old-1");
        assert_eq!(
            std::fs::read_to_string(kept.join("thesis.txt")).expect("kept"),
            "mine"
        );
    }

    #[test]
    fn dot_and_dotdot_targets_and_files_are_refused() {
        let dir = sandbox("dots");
        std::fs::create_dir(dir.join("child")).expect("mkdir");
        std::fs::write(dir.join("file"), "x").expect("file");
        for t in [".", "..", "child/..", "child/../..", "/"] {
            let e = OutputDir::create("--out", Path::new(t), false).expect_err(t);
            assert!(e.to_string().starts_with(&format!("--out {t}:")), "{e}");
        }
        // The current directory's own path, or a folder above it.
        let cwd = std::env::current_dir().expect("cwd");
        assert!(OutputDir::create("--out", &cwd, true).is_err());
        if let Some(parent) = cwd.parent() {
            assert!(OutputDir::create("--out", parent, true).is_err());
        }
        assert!(OutputDir::create("--out", &dir.join("file"), true).is_err());
        assert!(
            OutputDir::create("--out", &dir.join("file").join("sub"), false).is_err(),
            "a folder under a file cannot be written: refused before any work"
        );
        assert_eq!(names(&dir), vec!["child".to_string(), "file".into()]);
    }

    #[test]
    fn an_unfinished_output_leaves_the_target_as_it_was() {
        let dir = sandbox("unfinished");
        let target = dir.join("run");
        write_output(&target, false, "old.csv").expect("first");
        {
            let out = OutputDir::create("--out", &target, false).expect("second");
            write_file(&out.path().join("new.csv"), b"half").expect("write");
            // Dropped without finish: an error stopped the command.
        }
        assert_eq!(names(&target), vec![MARKER.to_string(), "old.csv".into()]);
        assert_eq!(names(&dir), vec!["run".to_string()]);
    }

    #[test]
    fn two_outputs_at_once_do_not_mix() {
        let dir = sandbox("race");
        let (a, b) = (dir.join("run.a"), dir.join("run.b"));
        let oa = OutputDir::create("--out", &a, false).expect("a");
        let ob = OutputDir::create("--out", &b, false).expect("b");
        assert_ne!(oa.path(), ob.path());
        write_file(&oa.path().join("a.csv"), b"a").expect("a");
        write_file(&ob.path().join("b.csv"), b"b").expect("b");
        oa.finish().expect("a");
        ob.finish().expect("b");
        assert_eq!(names(&a), vec![MARKER.to_string(), "a.csv".into()]);
        assert_eq!(names(&b), vec![MARKER.to_string(), "b.csv".into()]);
        // The same target twice at once: the last to finish wins, whole.
        let same = dir.join("same");
        let o1 = OutputDir::create("--out", &same, false).expect("1");
        let o2 = OutputDir::create("--out", &same, false).expect("2");
        write_file(&o1.path().join("one.csv"), b"1").expect("1");
        write_file(&o2.path().join("two.csv"), b"2").expect("2");
        o1.finish().expect("1");
        o2.finish().expect("2");
        assert_eq!(names(&same), vec![MARKER.to_string(), "two.csv".into()]);
        assert_eq!(
            names(&dir),
            vec!["run.a".to_string(), "run.b".into(), "same".into()]
        );
    }

    #[test]
    fn a_failed_write_leaves_no_file() {
        let dir = sandbox("failed");
        let path = dir.join("f.bin");
        std::fs::write(&path, "old").expect("old");
        let e = write_with(&path, |_| Err(std::io::Error::other("disk full")));
        assert!(e.is_err());
        assert_eq!(std::fs::read_to_string(&path).expect("kept"), "old");
        assert_eq!(names(&dir), vec!["f.bin".to_string()]);
    }
}
