//! Output files written together: each is written to a temporary file
//! beside it, and all are renamed into place once every one was written.
//! A failure while writing (a `--png` into a missing folder, a full disk)
//! or a crash then leaves the previous outputs as they were, never a
//! half-written file that reads as whole. (The renames are one after the
//! other: only one that fails, or a crash between them, can leave some
//! outputs new and others old.)

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

/// Files being written: (temporary, destination).
#[derive(Debug, Default)]
pub struct Staged {
    files: Vec<(PathBuf, PathBuf)>,
}

impl Staged {
    /// The temporary path to write `dest`'s contents to (beside it, so the
    /// rename stays on one file system).
    ///
    /// # Errors
    /// If `dest` is already one of the files (two outputs named the same).
    pub fn path(&mut self, dest: &Path) -> Result<PathBuf> {
        if self.files.iter().any(|(_, d)| d == dest) {
            anyhow::bail!("{} is named for two outputs", dest.display());
        }
        let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        // (The name ends as the destination's does: a writer may pick the
        // format by the extension.)
        let tmp = dest.with_file_name(format!(".tmp.{}.{name}", std::process::id()));
        self.files.push((tmp.clone(), dest.to_path_buf()));
        Ok(tmp)
    }

    /// Renames every file into place; on a failure the ones not renamed
    /// yet are removed (by `Drop`).
    pub fn commit(mut self) -> Result<()> {
        while let Some((tmp, dest)) = self.files.first().cloned() {
            std::fs::rename(&tmp, &dest).with_context(|| format!("cannot write {}", dest.display()))?;
            self.files.remove(0);
        }
        Ok(())
    }
}

impl Drop for Staged {
    /// Removes what was not committed.
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_appear_together_at_commit_and_not_at_all_on_failure() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.npy"), dir.path().join("a.json"));
        std::fs::write(&b, "old").unwrap();
        {
            let mut s = Staged::default();
            std::fs::write(s.path(&a).unwrap(), "new a").unwrap();
            std::fs::write(s.path(&b).unwrap(), "new b").unwrap();
            assert!(!a.exists() && std::fs::read_to_string(&b).unwrap() == "old", "nothing in place before commit");
            // Dropped without a commit (an error on the way): the old files stay.
        }
        assert!(!a.exists());
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporaries left");
        // One output named twice: refused before anything is written.
        let mut twice = Staged::default();
        twice.path(&a).unwrap();
        assert!(twice.path(&a).unwrap_err().to_string().contains("two outputs"));
        drop(twice);
        // A rename that fails (its destination a folder): the temporaries
        // not renamed are removed.
        let folder = dir.path().join("taken");
        std::fs::create_dir(&folder).unwrap();
        let mut s = Staged::default();
        std::fs::write(s.path(&folder).unwrap(), "x").unwrap();
        std::fs::write(s.path(&dir.path().join("c.png")).unwrap(), "c").unwrap();
        assert!(s.commit().is_err());
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name()).collect();
        assert!(left.iter().all(|n| !n.to_string_lossy().starts_with(".tmp")), "{left:?}");
        std::fs::remove_dir(&folder).unwrap();
        let mut s = Staged::default();
        std::fs::write(s.path(&a).unwrap(), "new a").unwrap();
        std::fs::write(s.path(&b).unwrap(), "new b").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "new b");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }
}
