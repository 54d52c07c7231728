//! # deixis-sim
//!
//! The simulator the selectors are measured on: a facade with a grid of
//! windows, a person of average proportions pointing with a straight arm, the
//! UAV's pinhole camera, and the errors of pose estimation, window detection
//! and monocular SLAM. It rebuilds the seed paper's experiments (Tables 2 and
//! 3) and writes observation logs with ground truth.
//!
//! ```
//! let p = deixis_sim::protocol::table2(1);
//! assert_eq!(p.trials.len(), 24 + 24 + 24 + 32);
//! ```
#![deny(missing_docs)]

pub mod body;
pub mod experiment;
pub mod facades;
pub mod geom;
pub mod human;
pub mod observe;
pub mod pixels;
pub mod protocol;
pub mod render;
pub mod scenario;
pub mod scene;

/// Refuses a path that exists and is not a regular file (a FIFO, a device,
/// a folder): what the fitting examples never replace. Checked before a
/// long run as well as at its end.
pub fn check_replaceable(path: &std::path::Path) -> Result<(), String> {
    match std::fs::metadata(path) {
        Ok(m) if !m.is_file() => Err(format!("{}: not a regular file; not replaced", path.display())),
        _ => Ok(()),
    }
}

/// Writes `text` to `path` whole or not at all: into `PATH.tmp` beside it,
/// then renamed over it; never over anything but a regular file.
pub fn write_replacing(path: &std::path::Path, text: &str) -> Result<(), String> {
    check_replaceable(path)?;
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = std::path::PathBuf::from(tmp);
    if let Err(e) = std::fs::write(&tmp, text) {
        let _ = std::fs::remove_file(&tmp);
        return Err(format!("{}: {e}", tmp.display()));
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        format!("{}: {e}", path.display())
    })
}
