//! Temporaries renamed into place, and the registry of those in flight that
//! an interrupt removes.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use crate::OutputError;

/// Temporaries not yet renamed into place. A temporary is created and
/// renamed while this lock is held, and the interrupt handler removes them
/// under it, so no temporary outlives an interrupt and no whole file is
/// removed by one.
static IN_FLIGHT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());
/// Set by the interrupt handler: no new temporary is started.
pub(crate) static INTERRUPTED: AtomicBool = AtomicBool::new(false);
static COUNTER: AtomicU64 = AtomicU64::new(0);
/// How every temporary's name starts: hidden, and never a name a run writes.
pub const TEMP_PREFIX: &str = ".pedrisk-tmp-";

fn in_flight() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    // A panic elsewhere while holding the lock leaves the list usable.
    IN_FLIGHT.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Removes every temporary in flight; what is left for an interrupt to do
/// before the process exits. Returns with the lock held so that nothing new
/// starts before the exit.
#[cfg(feature = "signals")]
pub(crate) fn remove_in_flight() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    INTERRUPTED.store(true, Ordering::SeqCst);
    let mut live = in_flight();
    for tmp in live.drain(..) {
        let _ = std::fs::remove_file(&tmp);
    }
    live
}

/// Errors unless `path` is a regular file or does not exist: a symlink, a
/// device, a FIFO, a socket or a directory named as an output is never
/// replaced by a file.
pub fn refuse_non_regular(path: &Path) -> Result<(), OutputError> {
    match std::fs::symlink_metadata(path) {
        Ok(meta) if !meta.is_file() => Err(OutputError::NotRegular { path: path.to_path_buf() }),
        _ => Ok(()),
    }
}

/// A temporary beside `path`, registered and created empty (`create_new`,
/// so two writers never share one).
fn reserve(path: &Path) -> Result<(PathBuf, File), OutputError> {
    refuse_non_regular(path)?;
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().map_or_else(|| "out".into(), |n| n.to_string_lossy().into_owned());
    let mut live = in_flight();
    if INTERRUPTED.load(Ordering::SeqCst) {
        return Err(OutputError::Interrupted);
    }
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    // The output's name stays at the end, so writers that choose a format
    // by extension (a plot backend) still see it.
    let tmp = dir.join(format!("{TEMP_PREFIX}{}-{n}-{name}", std::process::id()));
    let file = File::options().write(true).create_new(true).open(&tmp).map_err(|e| OutputError::io(path, e))?;
    live.push(tmp.clone());
    Ok((tmp, file))
}

/// Renames `tmp` onto `path` (checked again: something may have appeared
/// there meanwhile) and forgets it.
fn publish(tmp: &Path, path: &Path) -> Result<(), OutputError> {
    let mut live = in_flight();
    let result =
        refuse_non_regular(path).and_then(|()| std::fs::rename(tmp, path).map_err(|e| OutputError::io(path, e)));
    live.retain(|p| p != tmp);
    if result.is_err() {
        let _ = std::fs::remove_file(tmp);
    }
    result
}

/// Forgets and removes a temporary that will not be published.
fn discard(tmp: &Path) {
    let mut live = in_flight();
    live.retain(|p| p != tmp);
    let _ = std::fs::remove_file(tmp);
}

/// A file being written: buffered writes into a temporary beside the
/// output; [`AtomicFile::commit`] renames it into place. Dropped without a
/// commit (an error, a panic), it removes the temporary.
pub struct AtomicFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
}

impl AtomicFile {
    /// Starts writing `path` (its directory must exist).
    pub fn create(path: &Path) -> Result<AtomicFile, OutputError> {
        let (tmp, file) = reserve(path)?;
        Ok(AtomicFile { path: path.to_path_buf(), tmp, file: Some(BufWriter::with_capacity(1 << 16, file)) })
    }

    /// The output's final path (for messages).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes the temporary and renames it into place.
    pub fn commit(mut self) -> Result<(), OutputError> {
        let Some(w) = self.file.take() else { return Err(OutputError::Interrupted) };
        let flushed = w.into_inner().map_err(|e| OutputError::io(&self.path, e.into_error()));
        match flushed {
            Ok(file) => {
                drop(file);
                publish(&self.tmp, &self.path)
            }
            Err(e) => {
                discard(&self.tmp);
                Err(e)
            }
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match &mut self.file {
            Some(w) => w.write(buf),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    fn write_all(&mut self, buf: &[u8]) -> std::io::Result<()> {
        match &mut self.file {
            Some(w) => w.write_all(buf),
            None => Err(std::io::Error::other("already committed")),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        match &mut self.file {
            Some(w) => w.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            discard(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` whole or not at all.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let mut f = AtomicFile::create(path)?;
    f.write_all(bytes).map_err(|e| OutputError::io(path, e))?;
    f.commit()
}

/// A path reserved for a writer that opens files itself (a WAV encoder, a
/// plot backend, an MCAP writer): it writes to [`PendingFile::tmp`], and
/// [`PendingFile::publish`] renames that onto the output. Dropped without
/// publishing, it removes the temporary.
pub struct PendingFile {
    path: PathBuf,
    tmp: PathBuf,
    published: bool,
}

impl PendingFile {
    /// Reserves a temporary beside `path` (created empty, so it is this
    /// writer's alone; writers that insist on creating it themselves remove
    /// it first).
    pub fn reserve(path: &Path) -> Result<PendingFile, OutputError> {
        let (tmp, file) = reserve(path)?;
        drop(file);
        Ok(PendingFile { path: path.to_path_buf(), tmp, published: false })
    }

    /// [`PendingFile::reserve`] for an output that must be new: anything at
    /// `path` (a file, a directory, a link) is refused, naming it as `what`.
    pub fn reserve_new(path: &Path, what: &'static str) -> Result<PendingFile, OutputError> {
        if std::fs::symlink_metadata(path).is_ok() {
            return Err(OutputError::Exists { path: path.to_path_buf(), what });
        }
        Self::reserve(path)
    }

    /// Publishes what was written unless the writer met an error: then the
    /// temporary is removed and the error returned.
    pub fn publish_unless(pending: Option<PendingFile>, error: Option<String>) -> Result<(), String> {
        if let Some(e) = error {
            return Err(e);
        }
        pending.map_or(Ok(()), PendingFile::publish).map_err(|e| e.to_string())
    }

    /// Where to write.
    pub fn tmp(&self) -> &Path {
        &self.tmp
    }

    /// Renames what was written into place.
    pub fn publish(mut self) -> Result<(), OutputError> {
        self.published = true;
        publish(&self.tmp, &self.path)
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.published {
            discard(&self.tmp);
        }
    }
}

/// [`PendingFile`] around one closure: `write` gets the temporary path, and
/// what it wrote is renamed into place if it returns `Ok`. Its error is
/// returned as it is; the temporary is removed either way.
pub fn write_via<T, E: From<OutputError>>(path: &Path, write: impl FnOnce(&Path) -> Result<T, E>) -> Result<T, E> {
    let pending = PendingFile::reserve(path)?;
    let value = write(pending.tmp())?;
    pending.publish()?;
    Ok(value)
}

#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("pedrisk_output_{name}_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> =
            std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        v.sort();
        v
    }

    #[test]
    fn a_file_appears_whole_or_not_at_all() {
        let d = scratch("whole");
        let p = d.join("a.csv");
        std::fs::write(&p, "old\n").unwrap();
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"new\n").unwrap();
        // Until the commit the old file is what a reader sees.
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old\n");
        f.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new\n");
        // Dropped without a commit: the old file stays, no temporary left.
        let mut f = AtomicFile::create(&p).unwrap();
        f.write_all(b"half").unwrap();
        drop(f);
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new\n");
        assert_eq!(names(&d), vec!["a.csv"]);
    }

    #[test]
    fn only_regular_files_are_replaced() {
        let d = scratch("regular");
        let target = d.join("target");
        std::fs::write(&target, "keep").unwrap();
        #[cfg(unix)]
        {
            let link = d.join("link.csv");
            std::os::unix::fs::symlink(&target, &link).unwrap();
            assert!(matches!(write_atomic(&link, b"x"), Err(OutputError::NotRegular { .. })));
            assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
        }
        let sub = d.join("sub");
        std::fs::create_dir(&sub).unwrap();
        assert!(matches!(write_atomic(&sub, b"x"), Err(OutputError::NotRegular { .. })));
        assert!(matches!(write_atomic(Path::new("/dev/null"), b"x"), Err(OutputError::NotRegular { .. })));
        assert!(names(&d).iter().all(|n| !n.starts_with(TEMP_PREFIX)));
    }

    #[test]
    fn write_via_removes_the_temporary_on_error() {
        let d = scratch("via");
        let p = d.join("plot.png");
        let r: Result<(), OutputError> = write_via(&p, |tmp| {
            std::fs::write(tmp, "partial").unwrap();
            Err(OutputError::Interrupted)
        });
        assert!(r.is_err());
        assert!(names(&d).is_empty());
        write_via::<_, OutputError>(&p, |tmp| std::fs::write(tmp, "png").map_err(|e| OutputError::io(tmp, e))).unwrap();
        assert_eq!(names(&d), vec!["plot.png"]);
    }
}
