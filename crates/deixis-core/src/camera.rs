//! Pinhole camera intrinsics, and the camera files of the field: ROS
//! `camera_info` YAML (both the calibration-file layout with `camera_matrix`
//! and the message layout with `K`, `width`, `height`) and ORB-SLAM2/3
//! settings YAML (`Camera.fx` …, `Camera1.fx` …).

use crate::error::FormatError;
use serde_yaml::Value as Yaml;

/// Pinhole intrinsics of the (undistorted) image the keypoints refer to.
/// Axis convention: u right, v down, origin top-left; camera x right, y down,
/// z forward.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along u, pixels.
    pub fx: f64,
    /// Focal length along v, pixels.
    pub fy: f64,
    /// Principal point u, pixels.
    pub cx: f64,
    /// Principal point v, pixels.
    pub cy: f64,
}

/// Radial-tangential (plumb_bob) distortion coefficients k1 k2 p1 p2 k3.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Coefficients k1, k2, p1, p2, k3.
    pub coeffs: [f64; 5],
}

/// A camera file: intrinsics and, when the file has them, distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraFile {
    /// Intrinsics.
    pub camera: Camera,
    /// Distortion (zero when the file has none).
    pub distortion: Distortion,
}

impl Distortion {
    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.coeffs.iter().all(|&c| c == 0.0)
    }

    /// Applies the plumb_bob model to normalised coordinates (x, y).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let [k1, k2, p1, p2, k3] = self.coeffs;
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
        (
            x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
            y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
        )
    }

    /// The undistorted pixel of a distorted pixel (u, v) of `camera`, by the
    /// fixed-point iteration OpenCV's `undistortPoints` uses.
    pub fn undistort_pixel(&self, camera: &Camera, u: f64, v: f64) -> (f64, f64) {
        if self.is_zero() {
            return (u, v);
        }
        let (xd, yd) = ((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let (dx, dy) = self.distort(x, y);
            let (ex, ey) = (dx - xd, dy - yd);
            x -= ex;
            y -= ey;
            if !(x.is_finite() && y.is_finite()) {
                return (u, v);
            }
            if ex.abs() < 1e-12 && ey.abs() < 1e-12 {
                break;
            }
        }
        (camera.cx + camera.fx * x, camera.cy + camera.fy * y)
    }
}

impl Camera {
    /// The Parrot Bebop 2 at 856×480 as published in the `bebop_autonomy`
    /// driver's calibration: the camera of the seed paper.
    pub const BEBOP2: Camera = Camera {
        width: 856,
        height: 480,
        fx: 537.292878,
        fy: 527.000348,
        cx: 427.331854,
        cy: 240.226888,
    };

    /// Checks that the numbers make a camera.
    pub fn validate(&self) -> Result<(), String> {
        if self.width == 0 || self.height == 0 {
            return Err(format!("image size {}x{} is empty", self.width, self.height));
        }
        for (name, v) in [("fx", self.fx), ("fy", self.fy), ("cx", self.cx), ("cy", self.cy)] {
            if !v.is_finite() {
                return Err(format!("{name} is not finite"));
            }
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive, found fx {} fy {}",
                self.fx, self.fy
            ));
        }
        Ok(())
    }

    /// The normalised ray (z = 1) through pixel (u, v).
    #[inline]
    pub fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        [(u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0]
    }

    /// Projects a camera-frame point; `None` behind or on the camera plane.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        if p[2] <= 1e-9 {
            return None;
        }
        Some([self.cx + self.fx * p[0] / p[2], self.cy + self.fy * p[1] / p[2]])
    }

    /// Horizontal field of view in radians, FOV_x = 2·atan(w / (2·F_x)) (Eq. 19).
    pub fn fov_x_rad(&self) -> f64 {
        2.0 * (f64::from(self.width) / (2.0 * self.fx)).atan()
    }

    /// Reads a camera file, guessing its layout from its keys.
    pub fn from_yaml_str(text: &str) -> Result<CameraFile, FormatError> {
        // OpenCV's FileStorage writes a `%YAML:1.0` directive that YAML 1.2
        // parsers refuse; ORB-SLAM settings start with it.
        let cleaned: String = text
            .lines()
            .filter(|l| !l.trim_start().starts_with("%YAML"))
            .map(|l| format!("{l}\n"))
            .collect();
        let doc: Yaml =
            serde_yaml::from_str(&cleaned).map_err(|e| FormatError::file("camera file", format!("not YAML: {e}")))?;
        let map = doc
            .as_mapping()
            .ok_or_else(|| FormatError::file("camera file", "expected a mapping at the top level"))?;
        let get = |k: &str| map.get(Yaml::String(k.to_string()));
        let file = if get("camera_matrix").is_some() {
            ros_calibration(&get)?
        } else if get("K").is_some() {
            ros_message(&get)?
        } else if get("Camera.fx").is_some() || get("Camera1.fx").is_some() {
            orbslam(&get)?
        } else {
            return Err(FormatError::file(
                "camera file",
                "no intrinsics found: expected `camera_matrix` (ROS camera_info file), `K` (ROS CameraInfo message) or `Camera.fx`/`Camera1.fx` (ORB-SLAM settings)",
            ));
        };
        file.camera
            .validate()
            .map_err(|m| FormatError::file("camera file", m))?;
        Ok(file)
    }
}

fn num(v: Option<&Yaml>, key: &str) -> Result<f64, FormatError> {
    let v = v.ok_or_else(|| FormatError::file("camera file", format!("missing `{key}`")))?;
    let x = match v {
        Yaml::Number(n) => n.as_f64(),
        _ => None,
    };
    match x {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(FormatError::file(
            "camera file",
            format!("`{key}` must be a finite number"),
        )),
    }
}

/// An image dimension: a whole number of pixels from 1 to 10⁶.
pub(crate) fn pixel_size(x: f64) -> Option<u32> {
    ((1.0..=1e6).contains(&x) && x.fract() == 0.0).then_some(x as u32)
}

fn size(v: Option<&Yaml>, key: &str) -> Result<u32, FormatError> {
    let x = num(v, key)?;
    let Some(n) = pixel_size(x) else {
        return Err(FormatError::file(
            "camera file",
            format!("`{key}` must be a positive whole number of pixels, found {x}"),
        ));
    };
    Ok(n)
}

fn numbers(v: Option<&Yaml>, key: &str) -> Result<Vec<f64>, FormatError> {
    let v = v.ok_or_else(|| FormatError::file("camera file", format!("missing `{key}`")))?;
    // OpenCV matrices are `!!opencv-matrix {rows, cols, data}`; ROS files use
    // `{rows, cols, data}` and messages a bare list.
    let v = match v {
        Yaml::Tagged(t) => &t.value,
        other => other,
    };
    let list = match v {
        Yaml::Sequence(s) => s,
        Yaml::Mapping(m) => match m.get(Yaml::String("data".into())) {
            Some(Yaml::Sequence(s)) => s,
            _ => {
                return Err(FormatError::file(
                    "camera file",
                    format!("`{key}.data` must be a list of numbers"),
                ))
            }
        },
        _ => {
            return Err(FormatError::file(
                "camera file",
                format!("`{key}` must be a list of numbers"),
            ))
        }
    };
    list.iter()
        .enumerate()
        .map(|(i, x)| num(Some(x), &format!("{key}[{i}]")))
        .collect()
}

fn from_k(k: &[f64], key: &str, width: u32, height: u32) -> Result<Camera, FormatError> {
    if k.len() != 9 {
        return Err(FormatError::file(
            "camera file",
            format!("`{key}` must have 9 numbers (3x3 row-major), found {}", k.len()),
        ));
    }
    Ok(Camera {
        width,
        height,
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
    })
}

fn distortion(d: &[f64]) -> Distortion {
    let mut coeffs = [0.0; 5];
    for (c, x) in coeffs.iter_mut().zip(d) {
        *c = *x;
    }
    Distortion { coeffs }
}

fn ros_calibration<'a>(get: &dyn Fn(&str) -> Option<&'a Yaml>) -> Result<CameraFile, FormatError> {
    let k = numbers(get("camera_matrix"), "camera_matrix")?;
    let camera = from_k(
        &k,
        "camera_matrix",
        size(get("image_width"), "image_width")?,
        size(get("image_height"), "image_height")?,
    )?;
    let d = match get("distortion_coefficients") {
        Some(v) => numbers(Some(v), "distortion_coefficients")?,
        None => vec![],
    };
    Ok(CameraFile {
        camera,
        distortion: distortion(&d),
    })
}

fn ros_message<'a>(get: &dyn Fn(&str) -> Option<&'a Yaml>) -> Result<CameraFile, FormatError> {
    let k = numbers(get("K"), "K")?;
    let camera = from_k(&k, "K", size(get("width"), "width")?, size(get("height"), "height")?)?;
    let d = match get("D") {
        Some(v) => numbers(Some(v), "D")?,
        None => vec![],
    };
    Ok(CameraFile {
        camera,
        distortion: distortion(&d),
    })
}

fn orbslam<'a>(get: &dyn Fn(&str) -> Option<&'a Yaml>) -> Result<CameraFile, FormatError> {
    // ORB-SLAM3 names the first camera `Camera1.*`; ORB-SLAM2 `Camera.*`.
    let p = if get("Camera1.fx").is_some() {
        "Camera1"
    } else {
        "Camera"
    };
    let k = |n: &str| format!("{p}.{n}");
    let width = size(get("Camera.width").or_else(|| get(&k("width"))), "Camera.width")?;
    let height = size(get("Camera.height").or_else(|| get(&k("height"))), "Camera.height")?;
    let camera = Camera {
        width,
        height,
        fx: num(get(&k("fx")), &k("fx"))?,
        fy: num(get(&k("fy")), &k("fy"))?,
        cx: num(get(&k("cx")), &k("cx"))?,
        cy: num(get(&k("cy")), &k("cy"))?,
    };
    let mut d = [0.0; 5];
    for (i, n) in ["k1", "k2", "p1", "p2", "k3"].iter().enumerate() {
        if let Some(v) = get(&k(n)) {
            d[i] = num(Some(v), &k(n))?;
        }
    }
    Ok(CameraFile {
        camera,
        distortion: Distortion { coeffs: d },
    })
}
