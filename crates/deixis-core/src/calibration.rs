//! The user's one-time calibration (seed paper, "Calibration"): BODY_25
//! keypoints of the user in the T-pose at a known distance, with the real torso
//! length and height. Also the paper's "general model", built from average
//! body proportions when no calibration was made.

use crate::anthropometry::{self, DEFAULT_HEIGHT_M};
use crate::camera::Camera;
use crate::error::FormatError;
use crate::json::{as_object, keypoints_json, parse_keypoints, req, req_f64, At};
use crate::skeleton::{joint, pointing_arm, Keypoint, Skeleton, JOINTS};
use serde_json::{json, Value};

/// Distance of the calibration pose in the paper: the UAV 3 m from the user.
pub const PAPER_CALIBRATION_DISTANCE_M: f64 = 3.0;

/// The accepted range of each length of a calibration, metres: wherever it
/// enters (a `calibrate` flag, a calibration file, a log's header) the same.
pub const RANGES_M: [(&str, f64, f64); 3] = [
    ("distance_m", 0.3, 100.0),
    ("torso_m", 0.1, 1.5),
    ("height_m", 0.5, 2.8),
];

/// Checks the calibration length `name` (`distance_m`, `torso_m`,
/// `height_m`) against [`RANGES_M`].
pub fn check_range(name: &str, x: f64) -> Result<(), String> {
    match RANGES_M.iter().find(|r| r.0 == name) {
        Some(&(_, lo, hi)) if !(x.is_finite() && (lo..=hi).contains(&x)) => {
            Err(format!("expected {lo} to {hi} metres, found {x}"))
        }
        _ => Ok(()),
    }
}

/// A calibration: T-pose keypoints F_n at distance D_f, torso and height.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// D_f, metres.
    pub distance_m: f64,
    /// t_real: neck to mid-hip, metres.
    pub torso_m: f64,
    /// Stature, metres.
    pub height_m: f64,
    /// The averaged T-pose keypoints.
    pub keypoints: Skeleton,
}

impl Calibration {
    /// Parses the calibration object (header field or `--calibration` file).
    pub fn from_json(v: &Value, line: usize, prefix: &str) -> Result<Calibration, FormatError> {
        let o = as_object(v, At { line, field: prefix })?;
        let distance_m = req_f64(o, "distance_m", line, prefix)?;
        let torso_m = req_f64(o, "torso_m", line, prefix)?;
        let height_m = req_f64(o, "height_m", line, prefix)?;
        for (k, x) in [("distance_m", distance_m), ("torso_m", torso_m), ("height_m", height_m)] {
            check_range(k, x).map_err(|m| FormatError::line(line, format!("{prefix}.{k}"), m))?;
        }
        let kf = format!("{prefix}.pose_keypoints_2d");
        let keypoints = parse_keypoints(req(o, "pose_keypoints_2d", line, prefix)?, line, &kf)?;
        let cal = Calibration {
            distance_m,
            torso_m,
            height_m,
            keypoints,
        };
        cal.check().map_err(|m| FormatError::line(line, kf, m))?;
        Ok(cal)
    }

    /// Reads a calibration JSON file.
    pub fn from_json_str(text: &str) -> Result<Calibration, FormatError> {
        let v: Value = serde_json::from_str(text)
            .map_err(|e| FormatError::file("calibration file", format!("not valid JSON: {e}")))?;
        Calibration::from_json(&v, 1, "calibration")
    }

    /// As JSON.
    pub fn to_json(&self) -> Value {
        json!({
            "distance_m": self.distance_m,
            "torso_m": self.torso_m,
            "height_m": self.height_m,
            "pose_keypoints_2d": keypoints_json(&self.keypoints),
        })
    }

    /// The selectors need joints 1..8 and a torso of non-zero length.
    fn check(&self) -> Result<(), String> {
        for j in 1..=8 {
            if self.keypoints.get(j).is_none() {
                return Err(format!("calibration joint {j} is missing (joints 1-8 are needed)"));
            }
        }
        if self.d18_px() <= 1e-6 {
            return Err("calibration torso (joints 1-8) has zero length".into());
        }
        Ok(())
    }

    /// d_f18: the calibration torso in pixels (Eq. 2).
    pub fn d18_px(&self) -> f64 {
        match (self.keypoints.get(joint::NECK), self.keypoints.get(joint::MID_HIP)) {
            (Some(a), Some(b)) => a.dist(&b),
            _ => 0.0,
        }
    }

    /// d_f between two calibration joints, px (0 when one is missing, which
    /// [`Calibration::check`] rules out for joints 1..8).
    pub fn d_px(&self, a: usize, b: usize) -> f64 {
        match (self.keypoints.get(a), self.keypoints.get(b)) {
            (Some(a), Some(b)) => a.dist(&b),
            _ => 0.0,
        }
    }

    /// Length of the segment between joints a and b in metres, in the paper's
    /// way: L = d_f,ab · t_real / d_f18 (pixels, so fx ≠ fy skews it).
    pub fn segment_m(&self, a: usize, b: usize) -> f64 {
        self.d_px(a, b) * self.torso_m / self.d18_px()
    }

    /// Length of the segment between joints a and b in metres, measured on
    /// normalised image rays, so that unequal focal lengths do not skew
    /// horizontal against vertical segments: L = |r_a − r_b| / |r_1 − r_8| · t_real.
    /// The T-pose holds every joint at one depth, which makes this exact.
    pub fn segment_m_rays(&self, camera: &Camera, a: usize, b: usize) -> Option<f64> {
        let ray = |j: usize| self.keypoints.get(j).map(|k| camera.ray(k.x, k.y));
        let d = |p: [f64; 3], q: [f64; 3]| (p[0] - q[0]).hypot(p[1] - q[1]);
        let torso = d(ray(joint::NECK)?, ray(joint::MID_HIP)?);
        let seg = d(ray(a)?, ray(b)?);
        (torso > 0.0).then(|| seg / torso * self.torso_m)
    }

    /// The paper's general model: a T-pose of average proportions at 3 m,
    /// seen by `camera`, for a user of stature `height_m` (default 1.70 m).
    pub fn general(camera: &Camera, height_m: Option<f64>) -> Calibration {
        let h = height_m.unwrap_or(DEFAULT_HEIGHT_M);
        let d = PAPER_CALIBRATION_DISTANCE_M;
        let body = anthropometry::t_pose(h);
        let neck_z = body[joint::NECK][2];
        let mut keypoints = Skeleton::default();
        for (j, p) in body.iter().enumerate() {
            // Facing the camera: the person's right (+x) is the camera's left.
            let cam = [-p[0], neck_z - p[2], d - p[1]];
            if let Some([u, v]) = camera.project(cam) {
                keypoints.joints[j] = Some(Keypoint { x: u, y: v, c: 1.0 });
            }
        }
        Calibration {
            distance_m: d,
            torso_m: anthropometry::TORSO * h,
            height_m: h,
            keypoints,
        }
    }

    /// Averages the T-pose frames of the tracked user: frames whose both arms
    /// are usable and stand out from the torso by 60°–120°. Each joint is the
    /// mean of its present values. `None` when no frame is a T-pose.
    pub fn from_tpose(
        frames: &[Skeleton],
        distance_m: f64,
        torso_m: f64,
        height_m: f64,
    ) -> Option<(Calibration, usize)> {
        let mut sum = [[0.0f64; 3]; JOINTS];
        let mut n = [0usize; JOINTS];
        let mut used = 0;
        for s in frames.iter().filter(|s| is_tpose(s)) {
            used += 1;
            for (j, k) in s.joints.iter().enumerate() {
                if let Some(k) = k {
                    sum[j][0] += k.x;
                    sum[j][1] += k.y;
                    sum[j][2] += k.c;
                    n[j] += 1;
                }
            }
        }
        if used == 0 {
            return None;
        }
        let mut keypoints = Skeleton::default();
        for j in 0..JOINTS {
            if n[j] > 0 {
                let m = n[j] as f64;
                keypoints.joints[j] = Some(Keypoint {
                    x: sum[j][0] / m,
                    y: sum[j][1] / m,
                    c: sum[j][2] / m,
                });
            }
        }
        let cal = Calibration {
            distance_m,
            torso_m,
            height_m,
            keypoints,
        };
        cal.check().ok()?;
        Some((cal, used))
    }
}

/// Both arms out to the sides: shoulder→wrist 60°–120° from neck→mid-hip.
pub fn is_tpose(s: &Skeleton) -> bool {
    let (Some(neck), Some(hip)) = (s.get(joint::NECK), s.get(joint::MID_HIP)) else {
        return false;
    };
    let torso = [hip.x - neck.x, hip.y - neck.y];
    let ok = |sh: usize, wr: usize| -> bool {
        let (Some(a), Some(b)) = (s.get(sh), s.get(wr)) else {
            return false;
        };
        let v = [b.x - a.x, b.y - a.y];
        let ang = (v[0] * torso[1] - v[1] * torso[0])
            .abs()
            .atan2(v[0] * torso[0] + v[1] * torso[1]);
        (60f64.to_radians()..=120f64.to_radians()).contains(&ang)
    };
    pointing_arm(s).is_some() && ok(joint::R_SHOULDER, joint::R_WRIST) && ok(joint::L_SHOULDER, joint::L_WRIST)
}
