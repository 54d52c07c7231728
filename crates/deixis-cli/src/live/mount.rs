//! How the camera sits on the drone: `body_from_camera`, from a small YAML
//! file, and the target and stand-off point in the drone's body frame.
//!
//! ```yaml
//! # deixis mount: the drone's body frame (FRD: x forward, y right, z down)
//! # from the camera's (x right, y down, z forward)
//! rotation: [0, 0, 1,  1, 0, 0,  0, 1, 0]   # row-major, body_from_camera
//! translation_m: [0.10, 0.0, 0.05]          # the camera in the body frame
//! ```
//!
//! Without a file the camera looks straight ahead from the body's origin
//! (the rotation above, no translation).

use anyhow::{bail, Context, Result};
use std::path::Path;

/// `body_from_camera`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// Rotation, row-major.
    pub r: [[f64; 3]; 3],
    /// Translation, m.
    pub t: [f64; 3],
}

impl Default for Mount {
    fn default() -> Self {
        Mount {
            r: [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            t: [0.0; 3],
        }
    }
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MountFile {
    rotation: Vec<f64>,
    #[serde(default)]
    translation_m: Option<Vec<f64>>,
}

impl Mount {
    /// Reads a mount file.
    pub fn read(path: &Path) -> Result<Mount> {
        let text = crate::io::read(path)?;
        Mount::parse(&text).with_context(|| format!("{}", path.display()))
    }

    /// Parses a mount file's text.
    pub fn parse(text: &str) -> Result<Mount> {
        let f: MountFile = serde_yaml::from_str(text).map_err(|e| anyhow::anyhow!("{e}"))?;
        if f.rotation.len() != 9 {
            bail!("rotation: 9 numbers (row-major 3x3), not {}", f.rotation.len());
        }
        let t = f.translation_m.unwrap_or_else(|| vec![0.0; 3]);
        if t.len() != 3 {
            bail!("translation_m: 3 numbers, not {}", t.len());
        }
        if f.rotation.iter().chain(&t).any(|x| !x.is_finite()) {
            bail!("rotation and translation_m must be finite numbers");
        }
        if t.iter().any(|x| x.abs() > 10.0) {
            bail!("translation_m: the camera within 10 m of the body's origin");
        }
        let mut r = [[0.0; 3]; 3];
        for (i, row) in r.iter_mut().enumerate() {
            row.copy_from_slice(&f.rotation[3 * i..3 * i + 3]);
        }
        // A rotation: orthonormal rows, determinant +1.
        for i in 0..3 {
            for j in 0..3 {
                let d: f64 = (0..3).map(|k| r[i][k] * r[j][k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                if (d - want).abs() > 1e-3 {
                    bail!("rotation: not a rotation (rows {i} and {j} give {d:.4}, not {want})");
                }
            }
        }
        let det = r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1]) - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
            + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]);
        if det < 0.0 {
            bail!("rotation: a reflection (determinant {det:.3}), not a rotation");
        }
        Ok(Mount {
            r,
            t: [t[0], t[1], t[2]],
        })
    }

    /// A camera point (m) in the body frame (FRD, m).
    pub fn in_body(&self, c: [f64; 3]) -> [f64; 3] {
        let mut b = self.t;
        for (i, bi) in b.iter_mut().enumerate() {
            *bi += self.r[i][0] * c[0] + self.r[i][1] * c[1] + self.r[i][2] * c[2];
        }
        b
    }
}

/// The stand-off point: `standoff_m` short of `target` (body frame, FRD) on
/// the level line from the drone to it, at the target's height. A target
/// nearer than the stand-off distance gives the drone's own place at the
/// target's height.
pub fn standoff(target: [f64; 3], standoff_m: f64) -> [f64; 3] {
    let h = target[0].hypot(target[1]);
    if h <= standoff_m || h == 0.0 {
        return [0.0, 0.0, target[2]];
    }
    let k = (h - standoff_m) / h;
    [target[0] * k, target[1] * k, target[2]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_mount_looks_ahead() {
        let m = Mount::default();
        // 10 m ahead, 1 m right, 0.5 m below the camera.
        assert_eq!(m.in_body([1.0, 0.5, 10.0]), [10.0, 1.0, 0.5]);
        assert_eq!(Mount::parse("rotation: [0,0,1, 1,0,0, 0,1,0]\n").ok(), Some(m));
    }

    #[test]
    fn a_mount_file_is_checked() {
        for (text, says) in [
            ("rotation: [1,0,0]\n", "9 numbers"),
            ("rotation: [1,0,0, 0,1,0, 0,0,2]\n", "not a rotation"),
            ("rotation: [1,0,0, 0,1,0, 0,0,-1]\n", "reflection"),
            ("rotation: [1,0,0, 0,1,0, 0,0,1]\ntranslation_m: [0, 0]\n", "3 numbers"),
            (
                "rotation: [1,0,0, 0,1,0, 0,0,1]\ntranslation_m: [0, 0, 99]\n",
                "within 10 m",
            ),
            ("rotation: [1,0,0, 0,1,0, 0,0,1]\nextra: 1\n", "unknown field"),
            ("rotation: .nan\n", "invalid type"),
        ] {
            let e = Mount::parse(text).err().map(|e| e.to_string()).unwrap_or_default();
            assert!(e.contains(says), "{text:?}: {e}");
        }
    }

    #[test]
    fn the_standoff_stops_short_on_the_level() {
        let s = standoff([8.0, 6.0, -2.0], 5.0);
        assert!((s[0] - 4.0).abs() < 1e-12 && (s[1] - 3.0).abs() < 1e-12 && s[2] == -2.0);
        assert_eq!(standoff([1.0, 0.0, 0.5], 5.0), [0.0, 0.0, 0.5]);
    }
}
