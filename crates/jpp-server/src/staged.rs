//! Output files written together, or not at all: each is written to a
//! temporary file beside it, and all are renamed into place once every one
//! was written. A failure (a `--png` into a missing folder, a full disk)
//! or a crash leaves the previous outputs as they were, never a half-written
//! file that reads as whole, nor an array beside another run's sidecar.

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
    pub fn path(&mut self, dest: &Path) -> PathBuf {
        let name = dest.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        // (The name ends as the destination's does: a writer may pick the
        // format by the extension.)
        let tmp = dest.with_file_name(format!(".tmp.{}.{name}", std::process::id()));
        self.files.push((tmp.clone(), dest.to_path_buf()));
        tmp
    }

    /// Renames every file into place.
    pub fn commit(mut self) -> Result<()> {
        for (tmp, dest) in std::mem::take(&mut self.files) {
            std::fs::rename(&tmp, &dest).with_context(|| format!("cannot write {}", dest.display()))?;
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
            std::fs::write(s.path(&a), "new a").unwrap();
            std::fs::write(s.path(&b), "new b").unwrap();
            assert!(!a.exists() && std::fs::read_to_string(&b).unwrap() == "old", "nothing in place before commit");
            // Dropped without a commit (an error on the way): the old files stay.
        }
        assert!(!a.exists());
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "old");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1, "no temporaries left");
        let mut s = Staged::default();
        std::fs::write(s.path(&a), "new a").unwrap();
        std::fs::write(s.path(&b), "new b").unwrap();
        s.commit().unwrap();
        assert_eq!(std::fs::read_to_string(&a).unwrap(), "new a");
        assert_eq!(std::fs::read_to_string(&b).unwrap(), "new b");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    }
}
