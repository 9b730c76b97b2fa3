//! Content-addressed file storage under `<data dir>/blobs/`: a file's name is the SHA-256 of
//! its bytes (`blobs/ab/abcdef…`), so equal content is stored once and a name never changes
//! meaning. Writes go to a temporary file in the same directory, are flushed to disk and then
//! renamed into place, so a crash leaves either the whole file or none.

use std::io::Write;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// The blob directory of a data directory.
#[derive(Debug, Clone)]
pub struct Blobs {
    root: PathBuf,
}

impl Blobs {
    /// Blobs under `<data_dir>/blobs`, creating the directory if needed.
    pub fn open(data_dir: &Path) -> std::io::Result<Self> {
        let root = data_dir.join("blobs");
        std::fs::create_dir_all(&root)?;
        Ok(Self { root })
    }

    /// Where the blob with this hex hash lives.
    pub fn path(&self, sha256: &str) -> PathBuf {
        self.root.join(&sha256[..2]).join(sha256)
    }

    /// Stores `bytes` (if not stored already) and returns their hex SHA-256.
    pub fn put(&self, bytes: &[u8]) -> std::io::Result<String> {
        let sha = hex(&Sha256::digest(bytes));
        let path = self.path(&sha);
        if path.exists() {
            return Ok(sha);
        }
        let dir = path.parent().expect("blob paths have a parent");
        std::fs::create_dir_all(dir)?;
        let mut tmp = tempfile::NamedTempFile::new_in(dir)?;
        tmp.write_all(bytes)?;
        tmp.as_file().sync_all()?;
        tmp.persist(&path).map_err(|e| e.error)?;
        Ok(sha)
    }

    /// A new empty temporary file on the blobs' file system (`<data dir>/tmp/`), deleted when
    /// dropped: uploads stream into one, and [`Blobs::persist`] renames it into place.
    pub fn temp_file(&self) -> std::io::Result<tempfile::NamedTempFile> {
        let dir = self.spool();
        std::fs::create_dir_all(&dir)?;
        tempfile::NamedTempFile::new_in(dir)
    }

    /// The upload spool, `<data dir>/tmp/`, where [`Blobs::temp_file`] makes its files.
    fn spool(&self) -> PathBuf {
        self.root
            .parent()
            .map_or_else(|| self.root.join(".tmp"), |d| d.join("tmp"))
    }

    /// Where the bytes received so far of camera `camera_id`'s resumable recording upload are
    /// kept: `<data dir>/uploads/recording-<camera_id>.part`, outside `tmp/` so that they
    /// outlast a restart. Creates the directory.
    pub fn upload_part(&self, camera_id: i64) -> std::io::Result<PathBuf> {
        let dir = self.uploads();
        std::fs::create_dir_all(&dir)?;
        Ok(dir.join(format!("recording-{camera_id}.part")))
    }

    /// `<data dir>/uploads/`, where [`Blobs::upload_part`] stages its files.
    fn uploads(&self) -> PathBuf {
        self.root
            .parent()
            .map_or_else(|| self.root.join(".uploads"), |d| d.join("uploads"))
    }

    /// Moves a finished temporary file whose bytes hash to `sha256` into place (flushed to
    /// disk first). Returns whether the blob is new; if it was stored already, the temporary
    /// file is just deleted.
    pub fn persist(&self, tmp: tempfile::NamedTempFile, sha256: &str) -> std::io::Result<bool> {
        let path = self.path(sha256);
        if path.exists() {
            return Ok(false);
        }
        std::fs::create_dir_all(path.parent().expect("blob paths have a parent"))?;
        tmp.as_file().sync_all()?;
        tmp.persist(&path).map_err(|e| e.error)?;
        Ok(true)
    }

    /// Deletes a blob file (used to undo [`Blobs::put`] / [`Blobs::persist`] of a new blob
    /// when the database write that would refer to it fails). Missing files are fine.
    pub fn remove(&self, sha256: &str) -> std::io::Result<()> {
        match std::fs::remove_file(self.path(sha256)) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
            _ => Ok(()),
        }
    }

    /// Whether a blob is stored.
    pub fn contains(&self, sha256: &str) -> bool {
        self.path(sha256).exists()
    }

    /// The bytes of a stored blob.
    pub fn get(&self, sha256: &str) -> std::io::Result<Vec<u8>> {
        std::fs::read(self.path(sha256))
    }
}

/// A writer that passes everything through to `out` and hashes it on the way (SHA-256), so
/// a stream is stored and named in one pass.
pub struct HashingWriter<W> {
    out: W,
    hasher: Sha256,
}

impl<W> HashingWriter<W> {
    pub fn new(out: W) -> Self {
        Self {
            out,
            hasher: Sha256::new(),
        }
    }

    /// The inner writer and the hex SHA-256 of what was written.
    pub fn finish(self) -> (W, String) {
        (self.out, hex(&self.hasher.finalize()))
    }
}

impl<W: Write> Write for HashingWriter<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.out.write(buf)?;
        self.hasher.update(&buf[..n]);
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

/// Files and bytes removed by a sweep.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Swept {
    pub files: usize,
    pub bytes: u64,
}

impl Swept {
    fn add(&mut self, path: &Path, delete: bool) -> std::io::Result<()> {
        let len = std::fs::metadata(path)?.len();
        if delete {
            std::fs::remove_file(path)?;
        }
        self.files += 1;
        self.bytes += len;
        Ok(())
    }
}

impl Blobs {
    /// Deletes every file under the blob directory whose name is not in `keep`: the files of
    /// collected blob rows, blobs stored by writes that failed before their row was committed,
    /// and temporary files of interrupted writes. Only safe while no other process writes
    /// blobs ([`DataDirLock::exclusive`]). With `delete` false, only counts them.
    pub fn sweep(
        &self,
        keep: &std::collections::HashSet<String>,
        delete: bool,
    ) -> std::io::Result<Swept> {
        let mut out = Swept::default();
        self.each_blob_file(|f, name| {
            if keep.contains(name) {
                Ok(())
            } else {
                out.add(f, delete)
            }
        })?;
        self.each_spool_file(|f| out.add(f, delete))?;
        Ok(out)
    }

    /// Deletes the staged bytes of recording uploads ([`Blobs::upload_part`]) whose camera is
    /// not in `active` (no upload under way any more): what a camera deleted during an upload
    /// or a failed cleanup left. With `delete` false, only counts them.
    pub fn sweep_uploads(
        &self,
        active: &std::collections::HashSet<i64>,
        delete: bool,
    ) -> std::io::Result<Swept> {
        let mut out = Swept::default();
        let Ok(entries) = std::fs::read_dir(self.uploads()) else {
            return Ok(out);
        };
        for entry in entries {
            let path = entry?.path();
            let camera = path
                .file_name()
                .and_then(|n| n.to_str())
                .and_then(|n| n.strip_prefix("recording-")?.strip_suffix(".part"))
                .and_then(|id| id.parse::<i64>().ok());
            if path.is_file() && !camera.is_some_and(|c| active.contains(&c)) {
                out.add(&path, delete)?;
            }
        }
        Ok(out)
    }

    /// Deletes what interrupted writes left behind: every file in the upload spool
    /// (`<data dir>/tmp/`, where a killed upload leaves its partial body) and the temporary
    /// files (`.tmp…`) of [`Blobs::put`] in the blob directories. Blobs themselves are left to
    /// `nodus gc`, which knows which are referenced. Only safe while no other process writes
    /// blobs ([`DataDirLock::exclusive`]); `nodus serve` calls it at start.
    pub fn empty_spool(&self) -> std::io::Result<Swept> {
        let mut out = Swept::default();
        self.each_spool_file(|f| out.add(f, true))?;
        self.each_blob_file(|f, name| {
            if name.starts_with(".tmp") {
                out.add(f, true)
            } else {
                Ok(())
            }
        })?;
        Ok(out)
    }

    /// Calls `f(path, file name)` for every file in the blob directories (one level of
    /// sub-directories under the root).
    fn each_blob_file(
        &self,
        mut f: impl FnMut(&Path, &str) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        for dir in std::fs::read_dir(&self.root)? {
            let dir = dir?.path();
            if !dir.is_dir() {
                continue;
            }
            for file in std::fs::read_dir(&dir)? {
                let file = file?.path();
                let name = file
                    .file_name()
                    .and_then(|n| n.to_str())
                    .unwrap_or_default();
                if file.is_file() {
                    f(&file, name)?;
                }
            }
        }
        Ok(())
    }

    /// Calls `f(path)` for every file in the upload spool (none when it does not exist).
    fn each_spool_file(
        &self,
        mut f: impl FnMut(&Path) -> std::io::Result<()>,
    ) -> std::io::Result<()> {
        if let Ok(entries) = std::fs::read_dir(self.spool()) {
            for file in entries {
                let file = file?.path();
                if file.is_file() {
                    f(&file)?;
                }
            }
        }
        Ok(())
    }
}

/// An advisory lock on a data directory's blob store (`<data dir>/blobs.lock`), released when
/// dropped or when the process ends. Every process that writes blobs (`nodus serve`,
/// `nodus import-bundle`) holds it shared; `nodus gc` needs it exclusively, so it never deletes
/// a file that a running server has just stored but not yet recorded.
#[derive(Debug)]
pub struct DataDirLock(#[allow(dead_code)] std::fs::File);

impl DataDirLock {
    fn file(data_dir: &Path) -> std::io::Result<std::fs::File> {
        std::fs::create_dir_all(data_dir)?;
        std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(data_dir.join("blobs.lock"))
    }

    /// A shared lock, waiting while a collection holds it exclusively.
    pub fn shared(data_dir: &Path) -> std::io::Result<Self> {
        let f = Self::file(data_dir)?;
        f.lock_shared()?;
        Ok(Self(f))
    }

    /// The exclusive lock, or `None` at once if another process holds the lock.
    pub fn exclusive(data_dir: &Path) -> std::io::Result<Option<Self>> {
        let f = Self::file(data_dir)?;
        match f.try_lock() {
            Ok(()) => Ok(Some(Self(f))),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => Err(e),
        }
    }
}

/// Lower-case hex of a digest.
pub fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_bytes_are_stored_once_under_their_hash() {
        let dir = tempfile::tempdir().unwrap();
        let blobs = Blobs::open(dir.path()).unwrap();
        let a = blobs.put(b"wing").unwrap();
        let b = blobs.put(b"wing").unwrap();
        assert_eq!(a, b);
        // SHA-256("wing"), by `printf wing | sha256sum`.
        assert_eq!(
            a,
            "c047caef95b4d3e8d7f74cbe12793cc2a98d07369636a457f2313086e02f2753"
        );
        assert_eq!(blobs.get(&a).unwrap(), b"wing");
        let files: Vec<_> = walk(&dir.path().join("blobs"));
        assert_eq!(files.len(), 1, "{files:?}");
    }

    fn walk(p: &Path) -> Vec<PathBuf> {
        let mut out = Vec::new();
        for e in std::fs::read_dir(p).unwrap() {
            let e = e.unwrap().path();
            if e.is_dir() {
                out.extend(walk(&e));
            } else {
                out.push(e);
            }
        }
        out
    }
}
