//! Output files and stdout.
//!
//! A file is checked before any work (its directory exists, it is not a directory, it can be
//! created there) and written at the end to a temporary file in the same directory, renamed
//! over the target on success: a failure, or a signal, never truncates a file the user had.
//! A symlink is followed, so its target is replaced and the link stays. A device or FIFO
//! (`/dev/null`, `/dev/stdout`, a process substitution) is written in place: there is
//! nothing to replace. A FIFO nobody reads is an error, not a wait.
//!
//! After a solver failure the partial trajectory goes to `NAME.partial.EXT` beside the
//! requested file, which is left as it was.
//!
//! On stdout a broken pipe (`evsim … | head -1`) ends the printing quietly, exit code 0 as
//! for a complete run; any other write error (`> /dev/full`) is a one-line error, exit 1.

use std::ffi::OsString;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::os::unix::fs::{FileTypeExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};

use super::Failure;

/// Symlinks followed before giving up (the kernel's own limit).
const MAX_LINKS: usize = 40;

/// An output file, checked and ready to be written.
#[derive(Debug, Clone)]
pub struct Output {
    /// As the user gave it, for messages.
    shown: PathBuf,
    /// Where the bytes go: the final target of a symlink.
    target: PathBuf,
    /// A device or FIFO: written in place.
    in_place: bool,
}

/// What identifies a file: its inode where it exists, else its canonical directory and name.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

fn cannot(path: &Path, why: impl std::fmt::Display) -> Failure {
    Failure::input(format!("cannot write {}: {why}", path.display()))
}

/// The path a symlink chain ends at (the path itself if it is not a link).
fn resolve(path: &Path) -> Result<PathBuf, Failure> {
    let mut p = path.to_path_buf();
    for _ in 0..MAX_LINKS {
        match fs::symlink_metadata(&p) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = fs::read_link(&p).map_err(|e| cannot(path, e))?;
                p = match p.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(p),
        }
    }
    Err(cannot(path, "too many levels of symbolic links"))
}

/// The directory a path's file lives in (`.` for a bare name).
fn directory(path: &Path) -> &Path {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    }
}

impl Output {
    /// Check `path` as an output: its directory exists and takes a new file, and it is not a
    /// directory itself. Nothing is created or truncated.
    pub fn prepare(path: &Path) -> Result<Output, Failure> {
        if path.as_os_str().is_empty() {
            return Err(Failure::input("an output path is empty"));
        }
        if path.as_os_str().as_encoded_bytes().ends_with(b"/") {
            return Err(cannot(path, "it names a directory, not a file"));
        }
        // The kernel follows the links (including /dev/fd's and /proc's, which name no file).
        let (target, in_place) = match fs::metadata(path) {
            Ok(m) if m.is_dir() => return Err(cannot(path, "it is a directory")),
            Ok(m) if m.is_file() => (fs::canonicalize(path).map_err(|e| cannot(path, e))?, false),
            Ok(_) => (path.to_path_buf(), true),
            // A new file, or a dangling symlink to one.
            Err(e) if e.kind() == io::ErrorKind::NotFound => (resolve(path)?, false),
            Err(e) => return Err(cannot(path, e)),
        };
        if target.file_name().is_none() {
            return Err(cannot(path, "it names a directory, not a file"));
        }
        let dir = directory(&target);
        match fs::metadata(dir) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => {
                return Err(cannot(
                    path,
                    format!("{} is not a directory", dir.display()),
                ));
            }
            Err(e) if e.kind() == io::ErrorKind::NotFound => {
                return Err(cannot(
                    path,
                    format!("directory {} does not exist", dir.display()),
                ));
            }
            Err(e) => return Err(cannot(path, e)),
        }
        if !in_place {
            // Can a file be created there? (Removed again at once.)
            temp_in(dir, &target).map_err(|e| cannot(path, e))?;
        }
        Ok(Output {
            shown: path.to_path_buf(),
            target,
            in_place,
        })
    }

    /// The file as the user named it.
    pub fn shown(&self) -> &Path {
        &self.shown
    }

    /// Where a partial result goes instead: `NAME.partial.EXT` beside the target.
    pub fn partial_path(&self) -> PathBuf {
        partial_name(&self.shown)
    }

    /// The output for a partial result (checked like any output).
    pub fn partial(&self) -> Result<Output, Failure> {
        Output::prepare(&self.partial_path())
    }

    fn identity(&self) -> Option<Identity> {
        identity(&self.target)
    }

    /// Write the file: to a temporary file beside it, renamed over it once complete.
    pub fn write(&self, f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> Result<(), Failure> {
        let failed = |e: io::Error| Failure {
            code: 1,
            message: format!("writing {}: {e}", self.shown.display()),
        };
        if self.in_place {
            let fifo = fs::metadata(&self.target).is_ok_and(|m| m.file_type().is_fifo());
            let mut options = fs::OpenOptions::new();
            options.write(true);
            if fifo {
                // Blocking, open() would wait for a reader forever.
                options.custom_flags(libc::O_NONBLOCK);
            }
            let file = options.open(&self.target).map_err(|e| {
                if fifo && e.raw_os_error() == Some(libc::ENXIO) {
                    failed(io::Error::other("a FIFO that nobody reads"))
                } else {
                    failed(e)
                }
            })?;
            let mut w = BufWriter::new(Patient(file));
            f(&mut w).and_then(|()| w.flush()).map_err(failed)?;
            return Ok(());
        }
        let dir = directory(&self.target);
        let temp = temp_in(dir, &self.target).map_err(failed)?;
        // Keep the mode and owner of the file being replaced (a new file gets the umask's).
        if let Ok(old) = fs::metadata(&self.target) {
            let _ = fs::set_permissions(temp.path(), fs::Permissions::from_mode(old.mode()));
            let _ = std::os::unix::fs::fchown(temp.as_file(), Some(old.uid()), Some(old.gid()));
        }
        {
            let mut w = BufWriter::new(temp.as_file());
            f(&mut w).and_then(|()| w.flush()).map_err(failed)?;
        }
        temp.as_file().sync_all().map_err(failed)?;
        temp.persist(&self.target).map_err(|e| failed(e.error))?;
        Ok(())
    }

    /// Write `text` (see [`Output::write`]).
    pub fn write_str(&self, text: &str) -> Result<(), Failure> {
        self.write(|w| w.write_all(text.as_bytes()))
    }
}

/// A file written in place that may be non-blocking (a FIFO): a full pipe is waited out.
struct Patient(fs::File);

impl Write for Patient {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        loop {
            match self.0.write(buf) {
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                other => return other,
            }
        }
    }

    fn flush(&mut self) -> io::Result<()> {
        self.0.flush()
    }
}

/// A temporary file beside `target`, hidden, named after it, created with the mode a new file
/// gets (0666 less the umask).
fn temp_in(dir: &Path, target: &Path) -> io::Result<tempfile::NamedTempFile> {
    let mut prefix = OsString::from(".");
    prefix.push(target.file_name().unwrap_or_default());
    prefix.push(".");
    tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".evsim-tmp")
        .permissions(fs::Permissions::from_mode(0o666))
        .tempfile_in(dir)
}

/// `dir/NAME.partial.EXT` for `dir/NAME.EXT` (`NAME.partial` without an extension).
fn partial_name(path: &Path) -> PathBuf {
    let stem = path.file_stem().unwrap_or_default();
    let mut name = OsString::from(stem);
    name.push(".partial");
    if let Some(ext) = path.extension() {
        name.push(".");
        name.push(ext);
    }
    path.with_file_name(name)
}

fn identity(path: &Path) -> Option<Identity> {
    if let Ok(m) = fs::metadata(path) {
        return Some(Identity::Inode(m.dev(), m.ino()));
    }
    let target = resolve(path).ok()?;
    let dir = fs::canonicalize(directory(&target)).ok()?;
    Some(Identity::Path(dir.join(target.file_name()?)))
}

/// Refuse outputs that would overwrite an input or each other (partial names included):
/// `inputs` are scenario files.
pub fn check_distinct(outputs: &[(&str, &Output)], inputs: &[PathBuf]) -> Result<(), Failure> {
    let mut seen: Vec<(String, Identity)> = Vec::new();
    for path in inputs {
        if let Some(id) = identity(path) {
            seen.push((format!("the scenario file {}", path.display()), id));
        }
    }
    for (flag, out) in outputs {
        let partial = partial_name(&out.shown);
        for (what, id) in [
            (format!("{flag} {}", out.shown.display()), out.identity()),
            (
                format!("{flag}'s partial file {}", partial.display()),
                identity(&partial),
            ),
        ] {
            let Some(id) = id else { continue };
            if let Some((other, _)) = seen.iter().find(|(_, s)| *s == id) {
                return Err(Failure::input(format!(
                    "{what} is the same file as {other}; give each output its own file"
                )));
            }
            seen.push((what, id));
        }
    }
    Ok(())
}

/// Print `text` on stdout. A closed pipe is not an error (the reader has what it wanted);
/// anything else is, exit code 1.
pub fn emit(text: &str) -> Result<(), Failure> {
    let stdout = io::stdout();
    let mut out = stdout.lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure {
            code: 1,
            message: format!("cannot write to stdout: {e}"),
        }),
    }
}

/// Write to stdout through `f` (`--csv -`), as [`emit`] treats errors.
pub fn emit_with(f: impl FnOnce(&mut dyn Write) -> io::Result<()>) -> Result<(), Failure> {
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    match f(&mut out).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure {
            code: 1,
            message: format!("cannot write to stdout: {e}"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn partial_names_keep_the_extension() {
        assert_eq!(
            partial_name(Path::new("out/run.csv")),
            Path::new("out/run.partial.csv")
        );
        assert_eq!(partial_name(Path::new("run")), Path::new("run.partial"));
    }

    #[test]
    fn a_failed_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("r.csv");
        fs::write(&path, "old").unwrap();
        let out = Output::prepare(&path).unwrap();
        let err = out
            .write(|w| {
                w.write_all(b"new, half")?;
                Err(io::Error::other("disk on fire"))
            })
            .unwrap_err();
        assert!(err.message.contains("disk on fire"), "{}", err.message);
        assert_eq!(fs::read_to_string(&path).unwrap(), "old");
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
        out.write_str("new").unwrap();
        assert_eq!(fs::read_to_string(&path).unwrap(), "new");
    }

    #[test]
    fn a_symlink_is_followed_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let (file, link) = (dir.path().join("data.csv"), dir.path().join("link.csv"));
        fs::write(&file, "old").unwrap();
        std::os::unix::fs::symlink("data.csv", &link).unwrap();
        Output::prepare(&link).unwrap().write_str("new").unwrap();
        assert!(
            fs::symlink_metadata(&link)
                .unwrap()
                .file_type()
                .is_symlink()
        );
        assert_eq!(fs::read_to_string(&file).unwrap(), "new");
    }

    #[test]
    fn outputs_must_differ_from_inputs_and_each_other() {
        let dir = tempfile::tempdir().unwrap();
        let scenario = dir.path().join("s.toml");
        fs::write(&scenario, "").unwrap();
        let a = Output::prepare(&dir.path().join("a.csv")).unwrap();
        let same_a = Output::prepare(&dir.path().join(".").join("a.csv")).unwrap();
        let s = Output::prepare(&scenario).unwrap();
        assert!(check_distinct(&[("--csv", &a)], std::slice::from_ref(&scenario)).is_ok());
        let err = check_distinct(&[("--csv", &s)], std::slice::from_ref(&scenario)).unwrap_err();
        assert!(err.message.contains("scenario file"), "{}", err.message);
        assert!(check_distinct(&[("--csv", &a), ("--plot", &same_a)], &[]).is_err());
        // The partial file of one output is another output.
        let ap = Output::prepare(&dir.path().join("a.partial.csv")).unwrap();
        assert!(check_distinct(&[("--csv", &a), ("--plot", &ap)], &[]).is_err());
    }
}
