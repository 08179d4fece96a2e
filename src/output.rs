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

use std::ffi::OsString;
use std::fmt::Display;
use std::io::Write as _;
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The marker file of a finished output folder: its first line is [`MARKER_HEADER`], the
/// others name the files springbead wrote.
pub const MARKER: &str = ".springbead-output";
const MARKER_HEADER: &str = "springbead output: the files below were written by springbead";

/// Why an output could not be made.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{flag} {path}: {reason}")]
    Refused {
        flag: String,
        path: String,
        reason: String,
    },
    #[error("{path}: {what}: {source}")]
    Io {
        path: String,
        what: &'static str,
        source: std::io::Error,
    },
}

fn io<'a>(path: &'a Path, what: &'static str) -> impl FnOnce(std::io::Error) -> OutputError + 'a {
    move |source| OutputError::Io {
        path: path.display().to_string(),
        what,
        source,
    }
}

/// A name beside `target` that nothing else uses: `.NAME.springbead-KIND-PID-N`.
fn sibling(target: &Path, kind: &str) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let name = target
        .file_name()
        .map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    target.with_file_name(format!(
        ".{name}.springbead-{kind}-{}-{n}-{nanos:08x}",
        std::process::id()
    ))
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

/// What is in an existing folder that springbead did not write (by its marker); empty when
/// every entry is listed.
fn foreign_entries(dir: &Path) -> std::io::Result<Vec<OsString>> {
    let (valid, listed): (bool, Vec<OsString>) = match std::fs::read_to_string(dir.join(MARKER)) {
        Ok(text) if text.lines().next() == Some(MARKER_HEADER) => {
            (true, text.lines().skip(1).map(OsString::from).collect())
        }
        _ => (false, Vec::new()),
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
    let listed: Vec<String> = std::fs::read_to_string(dir.join(MARKER))
        .map(|t| t.lines().skip(1).map(str::to_string).collect())
        .unwrap_or_default();
    for name in listed.iter().map(String::as_str).chain([MARKER]) {
        let p = dir.join(name);
        if p.is_file() {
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
                        source: e,
                    });
                }
            }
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
        let mut names: Vec<String> = std::fs::read_dir(&self.work)
            .map_err(io(&self.work, "cannot list"))?
            .filter_map(Result::ok)
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| n != MARKER)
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
                Err(_) => {
                    if std::fs::rename(&self.work, &self.target).is_ok() {
                        self.done = true;
                        return Ok(self.target.clone());
                    }
                }
                Ok(_) => {
                    let aside = sibling(&self.target, "old");
                    if std::fs::rename(&self.target, &aside).is_err() {
                        continue;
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
