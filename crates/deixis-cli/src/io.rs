//! File helpers: reading with the path in the error, and writing atomically
//! (a temporary file renamed into place), so that a failed run leaves no
//! half-written output.

use anyhow::{Context, Result};
use std::path::Path;

/// Reads a UTF-8 text file.
pub fn read(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

/// Reads a camera file (ROS camera_info or ORB-SLAM settings YAML; the
/// parser checks the intrinsics), naming the file in errors.
pub fn camera_file(path: &Path) -> Result<deixis_core::camera::CameraFile> {
    deixis_core::camera::Camera::from_yaml_str(&read(path)?).with_context(|| format!("{}", path.display()))
}

/// Comma-separated class indices (`0,4`) of an option named `what`.
pub fn classes<T: std::str::FromStr>(s: &str, what: &str) -> Result<Vec<T>>
where
    T::Err: std::error::Error + Send + Sync + 'static,
{
    s.split(',')
        .map(|c| {
            c.trim()
                .parse()
                .with_context(|| format!("{what}: `{c}` is not a class index"))
        })
        .collect()
}

/// Writes `text` to `path` atomically.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    std::fs::write(&tmp, text).with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))
}

/// Writes to standard output; an error (a closed pipe) is returned, not a
/// panic as `print!` would make it.
pub fn out(text: &str) -> Result<()> {
    use std::io::Write;
    let mut o = std::io::stdout().lock();
    o.write_all(text.as_bytes())
        .context("cannot write to standard output")?;
    o.flush().context("cannot write to standard output")
}
