//! Writing outputs so that a failure never leaves a half-written file or directory behind.

use std::path::{Path, PathBuf};
use thiserror::Error;

/// Output and rendering errors; each names the file.
#[derive(Debug, Error)]
pub enum ReportError {
    /// File-system failure.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        #[source]
        /// The underlying error.
        source: std::io::Error,
    },
    /// The plotting backend failed.
    #[error("figure '{figure}': {message}")]
    Render {
        /// The figure.
        figure: String,
        /// The backend's message.
        message: String,
    },
    /// The report page could not be rendered (a figure missing, the template).
    #[error("report: {0}")]
    Page(String),
    /// The output path holds something tsftc did not write: it is never deleted or replaced.
    #[error("{path}: {why}; tsftc only replaces directories it wrote itself (they hold {MARKER}){hint}", hint = if *.force_allowed { "; pass --force to replace this directory anyway" } else { "" })]
    NotOurs {
        /// The file.
        path: PathBuf,
        /// Why.
        why: String,
        /// `--force` would override (a directory); never for a regular file.
        force_allowed: bool,
    },
}

/// The file that marks a directory as written by tsftc (it holds the tool version); only
/// directories holding it are ever replaced or written into.
pub const MARKER: &str = ".tsftc-output";

/// Whether the output may replace or write into an existing directory the marker does not
/// claim.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Overwrite {
    /// Only directories holding [`MARKER`], or empty ones.
    #[default]
    OwnOnly,
    /// Also a user's directory (`--force`); never a regular file.
    Force,
}

fn marker_text() -> String {
    format!("tsftc {}\n", env!("CARGO_PKG_VERSION"))
}

/// Why `path` may not be replaced or written into, if it may not: a regular file (or anything
/// else that is not a directory) never; a directory only if it is empty, holds [`MARKER`], or
/// `overwrite` is [`Overwrite::Force`].
pub fn check_ownership(path: &Path, overwrite: Overwrite) -> Result<(), ReportError> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(path)(e)),
    };
    if !meta.is_dir() {
        return Err(ReportError::NotOurs {
            path: path.to_path_buf(),
            why: if meta.file_type().is_symlink() {
                "is a symbolic link".into()
            } else {
                "is a file, not a directory".into()
            },
            force_allowed: false,
        });
    }
    if path.join(MARKER).is_file() || overwrite == Overwrite::Force {
        return Ok(());
    }
    let empty = std::fs::read_dir(path).map_err(io(path))?.next().is_none();
    if empty {
        return Ok(());
    }
    Err(ReportError::NotOurs {
        path: path.to_path_buf(),
        why: "is a directory that tsftc did not write".into(),
        force_allowed: true,
    })
}

/// Creates `dir` (and its parents) for outputs written file by file, after
/// [`check_ownership`], and marks it as tsftc's.
pub fn prepare_dir(dir: &Path, overwrite: Overwrite) -> Result<(), ReportError> {
    check_ownership(dir, overwrite)?;
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let marker = dir.join(MARKER);
    if !marker.is_file() {
        std::fs::write(&marker, marker_text()).map_err(io(&marker))?;
    }
    Ok(())
}

/// The process id of a staging or backup directory `.NAME.<kind>-PID`, if `entry` is one for
/// `name`.
fn leftover_pid(entry: &str, name: &str) -> Option<u32> {
    let rest = entry.strip_prefix('.')?.strip_prefix(name)?;
    let pid = rest
        .strip_prefix(".staging-")
        .or_else(|| rest.strip_prefix(".previous-"))?;
    pid.parse().ok()
}

/// Whether the process `pid` is still running (Linux: `/proc`; elsewhere assumed running, so
/// nothing is removed on a guess).
fn process_alive(pid: u32) -> bool {
    if cfg!(target_os = "linux") {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}

/// Removes staging and backup directories for `name` in `parent` that a killed run left
/// behind: only those holding [`MARKER`] whose process is gone.
fn remove_stale_staging(parent: &Path, name: &str) {
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for entry in entries.flatten() {
        let file_name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = leftover_pid(&file_name, name) else {
            continue;
        };
        let path = entry.path();
        if pid != std::process::id() && !process_alive(pid) && path.join(MARKER).is_file() {
            let _ = std::fs::remove_dir_all(&path);
        }
    }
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
/// success `target` holds exactly what `fill` wrote (and [`MARKER`]); on failure `target` is
/// left as it was and the staging directory is removed. `target` must pass
/// [`check_ownership`] first: a user's file or directory is refused, never replaced. Staging
/// directories of killed runs are removed on the way.
///
/// # Errors
/// [`ReportError::NotOurs`] for a target tsftc did not write; [`ReportError::Io`]; or what
/// `fill` returns.
pub fn replace_dir_atomically<E: From<ReportError>>(
    target: &Path,
    overwrite: Overwrite,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    check_ownership(target, overwrite).map_err(E::from)?;
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent).map_err(|e| E::from(io(&parent)(e)))?;
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    remove_stale_staging(&parent, &name);
    let staging = parent.join(format!(".{name}.staging-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| E::from(io(&staging)(e)))?;
    let marker = staging.join(MARKER);
    if let Err(e) = std::fs::write(&marker, marker_text()) {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(E::from(io(&marker)(e)));
    }
    if let Err(e) = fill(&staging) {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(e);
    }
    let backup = parent.join(format!(".{name}.previous-{}", std::process::id()));
    let had_old = std::fs::symlink_metadata(target).is_ok();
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
        std::fs::write(target.join(MARKER), "tsftc").unwrap();
        let r: Result<(), ReportError> =
            replace_dir_atomically(&target, Overwrite::OwnOnly, |dir| {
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
        replace_dir_atomically::<ReportError>(&target, Overwrite::OwnOnly, |dir| {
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

    fn fill_with(text: &'static str) -> impl FnOnce(&Path) -> Result<(), ReportError> {
        move |dir| {
            std::fs::write(dir.join("report.html"), text).map_err(|e| ReportError::Io {
                path: dir.into(),
                source: e,
            })
        }
    }

    #[test]
    fn a_users_directory_is_refused_and_left_untouched() {
        let root = tempfile::tempdir().unwrap();
        let user = root.path().join("thesis");
        std::fs::create_dir_all(user.join("sub")).unwrap();
        std::fs::write(user.join("thesis.tex"), "mine").unwrap();
        std::fs::write(user.join("sub/data.csv"), "1,2").unwrap();
        let err = replace_dir_atomically(&user, Overwrite::OwnOnly, fill_with("x")).unwrap_err();
        assert!(
            matches!(
                &err,
                ReportError::NotOurs {
                    force_allowed: true,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("thesis"), "{err}");
        assert!(err.to_string().contains("--force"), "{err}");
        assert_eq!(
            std::fs::read_to_string(user.join("thesis.tex")).unwrap(),
            "mine"
        );
        assert_eq!(
            std::fs::read_to_string(user.join("sub/data.csv")).unwrap(),
            "1,2"
        );
        assert!(prepare_dir(&user, Overwrite::OwnOnly).is_err());
        assert!(!user.join(MARKER).exists());
        // nothing else appeared beside it
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
        // --force replaces a directory
        replace_dir_atomically(&user, Overwrite::Force, fill_with("new")).unwrap();
        assert_eq!(
            std::fs::read_to_string(user.join("report.html")).unwrap(),
            "new"
        );
        assert!(user.join(MARKER).is_file());
    }

    #[test]
    fn a_regular_file_is_refused_even_with_force() {
        let root = tempfile::tempdir().unwrap();
        let file = root.path().join("notes.txt");
        std::fs::write(&file, "mine").unwrap();
        for overwrite in [Overwrite::OwnOnly, Overwrite::Force] {
            let err = replace_dir_atomically(&file, overwrite, fill_with("x")).unwrap_err();
            assert!(
                matches!(
                    &err,
                    ReportError::NotOurs {
                        force_allowed: false,
                        ..
                    }
                ),
                "{err}"
            );
            assert!(err.to_string().contains("is a file"), "{err}");
            assert!(prepare_dir(&file, overwrite).is_err());
        }
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
        assert_eq!(std::fs::read_dir(root.path()).unwrap().count(), 1);
    }

    #[test]
    fn a_previous_output_and_an_empty_directory_are_replaced() {
        let root = tempfile::tempdir().unwrap();
        let target = root.path().join("out");
        std::fs::create_dir(&target).unwrap();
        replace_dir_atomically(&target, Overwrite::OwnOnly, fill_with("one")).unwrap();
        assert!(target.join(MARKER).is_file());
        replace_dir_atomically(&target, Overwrite::OwnOnly, fill_with("two")).unwrap();
        assert_eq!(
            std::fs::read_to_string(target.join("report.html")).unwrap(),
            "two"
        );
        prepare_dir(&target, Overwrite::OwnOnly).unwrap();
    }

    #[test]
    fn staging_left_by_a_killed_run_is_removed() {
        let root = tempfile::tempdir().unwrap();
        // a pid beyond Linux's pid_max: never a running process
        let dead = root.path().join(".out.staging-4999999");
        std::fs::create_dir(&dead).unwrap();
        std::fs::write(dead.join(MARKER), "tsftc").unwrap();
        std::fs::write(dead.join("report.html"), "half").unwrap();
        // a look-alike the user made (no marker) stays
        let lookalike = root.path().join(".out.staging-4999998");
        std::fs::create_dir(&lookalike).unwrap();
        let target = root.path().join("out");
        replace_dir_atomically(&target, Overwrite::OwnOnly, fill_with("ok")).unwrap();
        assert_eq!(!dead.exists(), cfg!(target_os = "linux"));
        assert!(lookalike.exists());
        assert_eq!(leftover_pid(".out.previous-12", "out"), Some(12));
        assert_eq!(leftover_pid(".outer.staging-12", "out"), None);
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
