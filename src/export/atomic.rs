//! Atomic writes in two phases: every output is first written to a temporary file beside its
//! target; only when all of them succeeded are they renamed into place.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A set of outputs staged as temporary files.
#[derive(Default)]
pub struct Staged {
    files: Vec<(PathBuf, PathBuf)>,
}

fn temp_path(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let tmp = format!(".{name}.tmp-{}", std::process::id());
    match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.join(tmp),
        _ => PathBuf::from(tmp),
    }
}

impl Staged {
    /// Writes `bytes` to a temporary file for `target`.
    pub fn stage(&mut self, target: &Path, bytes: &[u8]) -> std::io::Result<()> {
        let tmp = temp_path(target);
        let res = (|| {
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(bytes)?;
            f.sync_all()
        })();
        if let Err(e) = res {
            let _ = std::fs::remove_file(&tmp);
            return Err(e);
        }
        self.files.push((tmp, target.to_path_buf()));
        Ok(())
    }

    /// Renames every staged file into place.
    pub fn commit(mut self) -> std::io::Result<()> {
        let files = std::mem::take(&mut self.files);
        for (i, (tmp, target)) in files.iter().enumerate() {
            if let Err(e) = std::fs::rename(tmp, target) {
                for (t, _) in &files[i..] {
                    let _ = std::fs::remove_file(t);
                }
                return Err(e);
            }
        }
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        for (tmp, _) in &self.files {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Writes one file atomically.
pub fn write(target: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut s = Staged::default();
    s.stage(target, bytes)?;
    s.commit()
}
