//! Files written whole or not at all: the one place outputs touch the disk, shared by every
//! module that writes (maps, pictures, tables, models).

use std::path::{Path, PathBuf};

use crate::{Error, Result};

/// FNV-1a, 64 bit: a hash of bytes that never changes with a crate's or the compiler's version
/// (std's `DefaultHasher` may), for ids that outlive the binary (settings hashes, model ids).
/// Written here because it is five lines.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Writes a file whole or not at all: into a temporary sibling, then renamed over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let name = path
        .file_name()
        .ok_or_else(|| Error::write(path, "not a file path"))?;
    // Unique per call (process and counter), so two writes of one path never share a file.
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let tmp = path.with_file_name(format!(
        ".{}.tmp-{}-{n}",
        name.to_string_lossy(),
        std::process::id()
    ));
    std::fs::write(&tmp, bytes).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::write(path, e)
    })?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        Error::write(path, e)
    })
}

/// An output folder filled all at once: files are written into a hidden sibling folder and
/// moved into place by [`Staging::commit`]; dropped uncommitted, the sibling is removed, so a
/// failure part-way leaves no partial output.
pub struct Staging {
    dir: PathBuf,
    tmp: PathBuf,
    committed: bool,
}

impl Staging {
    pub fn new(dir: &Path) -> Result<Staging> {
        let name = dir
            .file_name()
            .ok_or_else(|| Error::write(dir, "not a folder name"))?
            .to_string_lossy()
            .into_owned();
        let parent = dir
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        std::fs::create_dir_all(parent).map_err(|e| Error::write(parent, e))?;
        let tmp = parent.join(format!(".{name}.partial-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&tmp);
        std::fs::create_dir(&tmp).map_err(|e| Error::write(&tmp, e))?;
        Ok(Staging {
            dir: dir.to_path_buf(),
            tmp,
            committed: false,
        })
    }

    /// Where to write `name` now.
    pub fn path(&self, name: &str) -> PathBuf {
        self.tmp.join(name)
    }

    /// The folder being staged (for writers that take a folder).
    pub fn folder(&self) -> &Path {
        &self.tmp
    }

    /// Moves every staged file into the output folder (created if missing).
    pub fn commit(mut self) -> Result<()> {
        std::fs::create_dir_all(&self.dir).map_err(|e| Error::write(&self.dir, e))?;
        let entries = std::fs::read_dir(&self.tmp).map_err(|e| Error::write(&self.tmp, e))?;
        for e in entries {
            let e = e.map_err(|e| Error::write(&self.tmp, e))?;
            let to = self.dir.join(e.file_name());
            std::fs::rename(e.path(), &to).map_err(|err| Error::write(&to, err))?;
        }
        self.committed = true;
        let _ = std::fs::remove_dir_all(&self.tmp);
        Ok(())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        if !self.committed {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    /// The bytes are written (into the temporary sibling), then the rename fails: the error
    /// names the target, what was there stays, and no temporary file is left.
    #[test]
    fn a_write_that_fails_after_its_bytes_leaves_nothing_behind() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("out.png");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("kept"), b"old").unwrap();
        let e = write_atomic(&target, b"new bytes").unwrap_err();
        assert!(matches!(e, Error::Write { .. }), "{e}");
        assert!(e.to_string().contains("out.png"), "{e}");
        assert_eq!(names(d.path()), ["out.png"]);
        assert_eq!(std::fs::read(target.join("kept")).unwrap(), b"old");
        // A file over an old one replaces it whole.
        let f = d.path().join("t.csv");
        std::fs::write(&f, b"old").unwrap();
        write_atomic(&f, b"new").unwrap();
        assert_eq!(std::fs::read(&f).unwrap(), b"new");
        assert_eq!(names(d.path()), ["out.png", "t.csv"]);
    }

    /// A staged folder dropped before its commit (a later file failed) leaves no trace; a
    /// committed one replaces the folder.
    #[test]
    fn an_uncommitted_staging_folder_is_removed() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("run");
        {
            let stage = Staging::new(&out).unwrap();
            write_atomic(&stage.path("a.txt"), b"a").unwrap();
        }
        assert!(names(d.path()).is_empty(), "{:?}", names(d.path()));
        let stage = Staging::new(&out).unwrap();
        write_atomic(&stage.path("a.txt"), b"a").unwrap();
        stage.commit().unwrap();
        assert_eq!(names(&out), ["a.txt"]);
        assert_eq!(names(d.path()), ["run"]);
    }
}
