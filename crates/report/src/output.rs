//! Writing outputs so that a failure never leaves a half-written file or directory behind.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Output and rendering errors; each names the file.
#[derive(Debug, Error)]
pub enum ReportError {
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The plotting backend failed.
    #[error("figure '{figure}': {message}")]
    Render { figure: String, message: String },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> ReportError + '_ {
    move |source| ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Writes `bytes` to a temporary file beside `path`, then renames it into place.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReportError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        ReportError::Io {
            path: path.to_path_buf(),
            source: e,
        }
    })
}

/// Fills a fresh staging directory beside `target` with `fill`, then swaps it into place: on
/// success `target` holds exactly what `fill` wrote; on failure `target` is left as it was
/// and the staging directory is removed.
pub fn replace_dir_atomically<E: From<ReportError>>(
    target: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| E::from(io(&parent)(e)))?;
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    let staging = parent.join(format!(".{name}.staging-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| E::from(io(&staging)(e)))?;
    if let Err(e) = fill(&staging) {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    let backup = parent.join(format!(".{name}.previous-{}", std::process::id()));
    let had_old = target.exists();
    if had_old {
        std::fs::rename(target, &backup).map_err(|e| {
            let _ = std::fs::remove_dir_all(&staging);
            E::from(io(target)(e))
        })?;
    }
    if let Err(e) = std::fs::rename(&staging, target) {
        if had_old {
            let _ = std::fs::rename(&backup, target);
        }
        let _ = std::fs::remove_dir_all(&staging);
        return Err(E::from(io(target)(e)));
    }
    if had_old {
        let _ = std::fs::remove_dir_all(&backup);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_fill_leaves_the_old_directory_intact() {
        let root = tempfile::tempdir().unwrap();
        let target = root.path().join("out");
        std::fs::create_dir_all(&target).unwrap();
        std::fs::write(target.join("report.html"), "good").unwrap();
        let r: Result<(), ReportError> = replace_dir_atomically(&target, |dir| {
            std::fs::write(dir.join("report.html"), "half").unwrap();
            Err(ReportError::Render {
                figure: "x".into(),
                message: "boom".into(),
            })
        });
        assert!(r.is_err());
        assert_eq!(
            std::fs::read_to_string(target.join("report.html")).unwrap(),
            "good"
        );
        assert_eq!(
            std::fs::read_dir(root.path()).unwrap().count(),
            1,
            "staging left behind"
        );
        // success replaces it
        replace_dir_atomically::<ReportError>(&target, |dir| {
            std::fs::write(dir.join("report.html"), "new").map_err(|e| ReportError::Io {
                path: dir.into(),
                source: e,
            })
        })
        .unwrap();
        assert_eq!(
            std::fs::read_to_string(target.join("report.html")).unwrap(),
            "new"
        );
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }

    #[test]
    fn write_atomic_replaces_the_file() {
        let root = tempfile::tempdir().unwrap();
        let p = root.path().join("a.json");
        write_atomic(&p, b"1").unwrap();
        write_atomic(&p, b"2").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"2");
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }
}
