//! Small 3-vector helpers and the UAV camera pose.

use deixis_core::camera::Camera;

/// 3-vector.
pub type V3 = [f64; 3];

/// a + b.
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
/// a − b.
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
/// s·a.
pub fn mul(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
/// a·b.
pub fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
/// a × b.
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
/// Euclidean length.
pub fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}

/// a / |a| (a itself when zero).
pub fn unit(a: V3) -> V3 {
    let n = dot(a, a).sqrt();
    if n > 0.0 {
        mul(a, 1.0 / n)
    } else {
        a
    }
}

/// The UAV's camera in the world frame (x right along the facade, y forward
/// towards the building, z up; metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavCamera {
    /// Intrinsics.
    pub intrinsics: Camera,
    /// Position of the optical centre, m.
    pub position_m: V3,
    /// Yaw, rad; 0 looks along +y, positive turns towards +x.
    pub yaw_rad: f64,
    /// Pitch, rad; positive looks down.
    pub pitch_rad: f64,
}

impl UavCamera {
    /// (right, down, forward) axes of the camera in world coordinates: the
    /// rows of `camera_from_world`.
    pub fn axes(&self) -> [V3; 3] {
        let (sy, cy) = self.yaw_rad.sin_cos();
        let (sp, cp) = self.pitch_rad.sin_cos();
        let f = [sy * cp, cy * cp, -sp];
        let r = [cy, -sy, 0.0];
        let d = cross(f, r);
        [r, d, f]
    }

    /// A world point in camera coordinates.
    pub fn to_camera(&self, p: V3) -> V3 {
        let q = sub(p, self.position_m);
        let [r, d, f] = self.axes();
        [dot(q, r), dot(q, d), dot(q, f)]
    }

    /// Pixel and depth of a world point; `None` behind the camera.
    pub fn project(&self, p: V3) -> Option<([f64; 2], f64)> {
        let c = self.to_camera(p);
        self.intrinsics.project(c).map(|uv| (uv, c[2]))
    }

    /// Whether a pixel lies in the image.
    pub fn in_image(&self, uv: [f64; 2]) -> bool {
        uv[0] >= 0.0
            && uv[1] >= 0.0
            && uv[0] < f64::from(self.intrinsics.width)
            && uv[1] < f64::from(self.intrinsics.height)
    }
}
