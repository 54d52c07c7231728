//! Undistortion of what perception finds in a distorted frame: keypoints
//! and boxes into the pinhole image the selectors assume.

use deixis_core::camera::CameraFile;
use deixis_core::skeleton::Skeleton;

/// Undistorts keypoints with the camera file's plumb_bob model (nothing to
/// do when it has none).
pub fn people(cam: &CameraFile, people: &mut [Skeleton]) {
    if cam.distortion.is_zero() {
        return;
    }
    for p in people {
        for k in p.joints.iter_mut().flatten() {
            let (u, v) = cam.distortion.undistort_pixel(&cam.camera, k.x, k.y);
            k.x = u;
            k.y = v;
        }
    }
}

/// The bounding box of a distorted box's undistorted corners and edge
/// midpoints.
pub fn window_box(c: &CameraFile, b: [f64; 4]) -> [f64; 4] {
    if c.distortion.is_zero() {
        return b;
    }
    let (mx, my) = (0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
    let pts = [
        (b[0], b[1]),
        (mx, b[1]),
        (b[2], b[1]),
        (b[2], my),
        (b[2], b[3]),
        (mx, b[3]),
        (b[0], b[3]),
        (b[0], my),
    ];
    let mut o = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for (x, y) in pts {
        let (u, v) = c.distortion.undistort_pixel(&c.camera, x, y);
        o = [o[0].min(u), o[1].min(v), o[2].max(u), o[3].max(v)];
    }
    o
}
