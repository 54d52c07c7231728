//! Ours, `fused-ray`: a geometrically correct 3D selector.
//!
//! Per frame:
//! 1. Back-project the joints with the intrinsics (normalised rays).
//! 2. Neck depth from the torso: the depth at which the neck→mid-hip segment
//!    has the calibrated length t_real (both joints at one depth).
//! 3. Shoulder at its closest approach to the neck's ray-point (the engine
//!    first moves the shoulder keypoints to the arm's pivots when the log says
//!    where they lie, `keypoints.shoulder_drop`); wrist at the
//!    depth that gives shoulder→wrist the calibrated arm length (the farther
//!    root: the user points past themself, at the building).
//! 4. SLAM scale from the map points on the user's torso (median), facade
//!    plane from the scaled map points inside the window boxes and outside the
//!    user (robust least squares, fronto-parallel fallback).
//! 5. The shoulder→wrist ray meets the plane; the hit projects to T_P.
//!
//! Over the decision window ([`FusedTrial`]): the user's skeletons are averaged
//! (a trimmed mean per joint) and cast once against all the trial's map
//! points, boxes are fused by per-window medians, and the decision is the box
//! holding the fused point, or the nearest within two standard errors (the
//! hits' scatter and a held keypoint bias carried through the ray), or none
//! when the ray mostly misses the facade or the point is far from every box.

mod trial;
pub use trial::{
    fused_sigma, trimmed_mean, FusedTrial, HELD_BIAS_PX, MAX_SNAP_BOX, MAX_TRIAL_POINTS, MIN_BOX_PRESENCE,
    SIGMA_FLOOR_BOX, SNAP_SIGMAS, TRIAL_TRIM,
};

use super::{box_containing, FrameInput, Workspace};
use crate::camera::Camera;
use crate::skeleton::{arm_angles, joint, Arm, Keypoint, Skeleton};

/// Least points for a tilted plane fit; fewer give a fronto-parallel plane.
pub const MIN_PLANE_POINTS: usize = 8;
/// Residual gate of the plane fit, as a fraction of the facade depth: SLAM
/// depth noise is a few percent, points off the facade are far more.
pub const PLANE_GATE: f64 = 0.12;
/// Largest facade slope accepted from the fit (|dz/dx|, |dz/dy|): steeper
/// means the points do not span the facade well; use the median depth.
pub const MAX_SLOPE: f64 = 1.0;

/// One frame's result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Ray {
    /// The ray meets the facade plane at this image point.
    Hit {
        /// T_P, px.
        target_px: [f64; 2],
        /// Evidence weight (joint confidences).
        weight: f64,
        /// Index of the frame's window box containing the hit.
        window: Option<usize>,
        /// The hit, camera coordinates, metres.
        hit_m: [f64; 3],
        /// The facade plane, camera coordinates, metres.
        facade_m: Plane,
    },
    /// The ray points away from the facade (parallel or behind).
    Miss,
}

#[inline]
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
#[inline]
fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// The depth along ray `r` (z = 1 normalised) at which the point is `len` from
/// `from`; the farther root, or the closest approach when no root exists.
pub fn depth_at_length(r: [f64; 3], from: [f64; 3], len: f64) -> f64 {
    let rr = dot(r, r);
    let rs = dot(r, from);
    let c = dot(from, from) - len * len;
    let disc = rs * rs - rr * c;
    if disc <= 0.0 {
        rs / rr
    } else {
        (rs + disc.sqrt()) / rr
    }
}

/// Median of `v` (reordered in place); `None` when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    })
}

/// Weighted median of (value, weight) pairs (reordered in place).
pub fn weighted_median(v: &mut [(f64, f64)]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|p| p.1).sum();
    if total <= 0.0 {
        let n = v.len();
        return Some(v[n / 2].0);
    }
    let mut acc = 0.0;
    for (i, p) in v.iter().enumerate() {
        acc += p.1;
        if acc >= 0.5 * total {
            // Exactly half: average with the next value, as the plain median does.
            if (acc - 0.5 * total).abs() < 1e-12 * total && i + 1 < v.len() {
                return Some(0.5 * (p.0 + v[i + 1].0));
            }
            return Some(p.0);
        }
    }
    v.last().map(|p| p.0)
}

/// A plane `z = a·x + b·y + c` in the camera frame, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// dz/dx.
    pub a: f64,
    /// dz/dy.
    pub b: f64,
    /// z at x = y = 0.
    pub c: f64,
}

impl Plane {
    /// Where `o + λ·d` (λ > 0) meets the plane.
    pub fn intersect(&self, o: [f64; 3], d: [f64; 3]) -> Option<[f64; 3]> {
        // n·X = c with n = (−a, −b, 1).
        let n = [-self.a, -self.b, 1.0];
        let den = dot(n, d);
        if den.abs() < 1e-9 {
            return None;
        }
        let lambda = (self.c - dot(n, o)) / den;
        (lambda > 0.0).then(|| [o[0] + lambda * d[0], o[1] + lambda * d[1], o[2] + lambda * d[2]])
    }
}

/// Least-squares plane `z = a·x + b·y + c` over the points `keep` accepts,
/// with each slope kept only when it is significant (over 3 standard errors):
/// a noisy fit must not tilt the facade. Units are the points' own (SLAM units
/// or metres), so every test is relative to the depth.
fn lsq_plane(points: &[[f64; 3]], keep: impl Fn(usize) -> bool, resid: &mut Vec<f64>) -> Option<Plane> {
    // Normal equations, centred for conditioning.
    let (mut n, mut mx, mut my, mut mz) = (0.0, 0.0, 0.0, 0.0);
    for (i, p) in points.iter().enumerate() {
        if keep(i) {
            n += 1.0;
            mx += p[0];
            my += p[1];
            mz += p[2];
        }
    }
    if n < MIN_PLANE_POINTS as f64 {
        return None;
    }
    let (mx, my, mz) = (mx / n, my / n, mz / n);
    let (mut sxx, mut sxy, mut syy, mut sxz, mut syz) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (i, p) in points.iter().enumerate() {
        if keep(i) {
            let (x, y, z) = (p[0] - mx, p[1] - my, p[2] - mz);
            sxx += x * x;
            sxy += x * y;
            syy += y * y;
            sxz += x * z;
            syz += y * z;
        }
    }
    let det = sxx * syy - sxy * sxy;
    if det.is_nan() || det <= 1e-12 * mz.powi(4) {
        return None;
    }
    let mut a = (sxz * syy - syz * sxy) / det;
    let mut b = (syz * sxx - sxz * sxy) / det;
    // Robust residual scale (MAD) and the slopes' standard errors.
    resid.clear();
    for (i, p) in points.iter().enumerate() {
        if keep(i) {
            resid.push((p[2] - mz - a * (p[0] - mx) - b * (p[1] - my)).abs());
        }
    }
    let sigma = 1.4826 * median(resid).unwrap_or(0.0);
    if a.abs() <= 3.0 * sigma / sxx.sqrt() {
        a = 0.0;
    }
    if b.abs() <= 3.0 * sigma / syy.sqrt() {
        b = 0.0;
    }
    if a.abs() > MAX_SLOPE || b.abs() > MAX_SLOPE {
        return None;
    }
    // The offset: median of the remaining residuals.
    resid.clear();
    for (i, p) in points.iter().enumerate() {
        if keep(i) {
            resid.push(p[2] - a * p[0] - b * p[1]);
        }
    }
    let c = median(resid)?;
    Some(Plane { a, b, c })
}

/// Robust facade plane from facade points. Two starts, the fronto-parallel
/// plane at the median depth and the least-squares plane of every point; the
/// one with more points within the gate is refined twice on its inliers
/// (gate, then half the gate). Fronto-parallel at the median depth when the
/// points do not support a tilted fit.
pub fn facade_plane(points: &[[f64; 3]], resid: &mut Vec<f64>) -> Option<Plane> {
    resid.clear();
    resid.extend(points.iter().map(|p| p[2]));
    let z0 = median(resid)?;
    let flat = Plane { a: 0.0, b: 0.0, c: z0 };
    let gate = PLANE_GATE * z0;
    let res = |pl: &Plane, p: &[f64; 3]| p[2] - (pl.a * p[0] + pl.b * p[1] + pl.c);
    let inliers = |pl: &Plane, g: f64| points.iter().filter(|p| res(pl, p).abs() <= g).count();
    let mut start = flat;
    if let Some(all) = lsq_plane(points, |_| true, resid) {
        if inliers(&all, gate) > inliers(&flat, gate) {
            start = all;
        }
    }
    let Some(p1) = lsq_plane(points, |i| res(&start, &points[i]).abs() <= gate, resid) else {
        return Some(start);
    };
    Some(lsq_plane(points, |i| res(&p1, &points[i]).abs() <= gate * 0.5, resid).unwrap_or(p1))
}

/// Keypoint of the user as a normalised ray.
fn ray_of(cam: &Camera, k: crate::skeleton::Keypoint) -> [f64; 3] {
    cam.ray(k.x, k.y)
}

/// The metric pointing arm of one frame, camera coordinates, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmRay {
    /// Shoulder.
    pub shoulder: [f64; 3],
    /// Wrist.
    pub wrist: [f64; 3],
    /// Depth of the neck (and torso), metres.
    pub neck_depth_m: f64,
    /// Evidence weight: the smallest confidence of the joints used.
    pub weight: f64,
}

/// The metric 3D pointing arm of the frame. `up` is the world's up in camera
/// coordinates (unit), as far as it is known: the torso is taken to stand
/// along it.
pub fn arm_ray(input: &FrameInput, up: [f64; 3]) -> Option<ArmRay> {
    let u = input.user;
    let cal = input.calibration;
    let arm = our_arm(u)?;
    let [s, e, w] = arm.joints();
    let (ks, kw) = (u.get(s)?, u.get(w)?);
    let cam = input.camera;
    let (rs, rw) = (ray_of(cam, ks), ray_of(cam, kw));
    // The neck, or the shoulders' midpoint (BODY_25 puts the neck there).
    let neck = u.get(joint::NECK).or_else(|| {
        let (a, b) = (u.get(joint::R_SHOULDER)?, u.get(joint::L_SHOULDER)?);
        Some(Keypoint {
            x: 0.5 * (a.x + b.x),
            y: 0.5 * (a.y + b.y),
            c: a.c.min(b.c),
        })
    })?;
    let r1 = ray_of(cam, neck);
    let (z1, c_depth) = match u.get(joint::MID_HIP) {
        Some(hip) => (torso_depth(r1, ray_of(cam, hip), up, cal.torso_m)?, hip.c),
        None => {
            // Hips out of view (a user close below the drone): the shoulder
            // line, roughly fronto-parallel for a user facing the building.
            let (a, b) = (u.get(joint::R_SHOULDER)?, u.get(joint::L_SHOULDER)?);
            let d = sub(ray_of(cam, a), ray_of(cam, b));
            let n = dot(d, d).sqrt();
            if n <= 1e-9 {
                return None;
            }
            (
                cal.segment_m_rays(cam, joint::R_SHOULDER, joint::L_SHOULDER)? / n,
                a.c.min(b.c),
            )
        }
    };
    let p1 = scale(r1, z1);
    let ps = scale(rs, dot(rs, p1) / dot(rs, rs));
    let arm_m = cal.segment_m_rays(cam, s, e)? + cal.segment_m_rays(cam, e, w)?;
    let pw = scale(rw, depth_at_length(rw, ps, arm_m));
    let weight = neck.c.min(c_depth).min(ks.c).min(kw.c).clamp(1e-3, 1.0);
    Some(ArmRay {
        shoulder: ps,
        wrist: pw,
        neck_depth_m: z1,
        weight,
    })
}

/// Our choice of the pointing arm: as the paper's (the larger angle of
/// shoulder→wrist with the torso, ties to the right), but an arm needs only
/// its shoulder and wrist, and without neck or mid-hip the torso is taken to
/// run down the image.
pub fn our_arm(u: &Skeleton) -> Option<Arm> {
    match arm_angles(u) {
        [Some(r), Some(l)] => Some(if l > r { Arm::Left } else { Arm::Right }),
        [Some(_), None] => Some(Arm::Right),
        [None, Some(_)] => Some(Arm::Left),
        [None, None] => None,
    }
}

/// Depth of the neck, given the rays to neck (`r1`) and mid-hip (`r8`): the
/// depths z1, z8 for which `z1·r1 − z8·r8` best matches the torso `t·up`
/// (least squares). A camera above the user sees the torso foreshortened, and
/// assuming it fronto-parallel would put the user too far by several percent.
/// Falls back to the fronto-parallel torso when the system is degenerate.
pub fn torso_depth(r1: [f64; 3], r8: [f64; 3], up: [f64; 3], torso_m: f64) -> Option<f64> {
    let (a11, a12, a22) = (dot(r1, r1), -dot(r1, r8), dot(r8, r8));
    let (b1, b2) = (torso_m * dot(r1, up), -torso_m * dot(r8, up));
    let det = a11 * a22 - a12 * a12;
    if det > 1e-14 {
        let z1 = (b1 * a22 - a12 * b2) / det;
        let z8 = (a11 * b2 - a12 * b1) / det;
        if z1 > 0.0 && z8 > 0.0 && z1.is_finite() {
            return Some(z1);
        }
    }
    let d = sub(r1, r8);
    let n = dot(d, d).sqrt();
    (n > 1e-9).then(|| torso_m / n)
}

/// The world's up in camera coordinates from the facade's orientation: the
/// direction within the (vertical) facade plane nearest the image's up (−y).
/// `normal` is the facade plane's normal; the image's up when it is unknown.
pub fn up_from_facade(normal: Option<[f64; 3]>) -> [f64; 3] {
    let up0 = [0.0, -1.0, 0.0];
    let Some(n) = normal else { return up0 };
    let nn = dot(n, n);
    if nn <= 0.0 {
        return up0;
    }
    let v = sub(up0, scale(n, dot(up0, n) / nn));
    let l = dot(v, v).sqrt();
    if l < 0.5 {
        // The facade is nearly horizontal in the camera: not a facade.
        return up0;
    }
    scale(v, 1.0 / l)
}

/// The facade plane in SLAM units, from the map points inside a window box
/// and off the user's box.
fn facade_in_slam(input: &FrameInput, body: [f64; 4], ws: &mut Workspace) -> Option<Plane> {
    let cam = input.camera;
    ws.points.clear();
    for p in input.map_points {
        let on_user = p.u >= body[0] && p.u <= body[2] && p.v >= body[1] && p.v <= body[3];
        if on_user || !input.windows.iter().any(|b| b.contains(p.u, p.v)) {
            continue;
        }
        ws.points.push(scale(cam.ray(p.u, p.v), p.depth));
    }
    // The plane's orientation does not depend on the unknown SLAM scale.
    facade_plane(&ws.points, &mut ws.resid)
}

/// The image box of the torso's joints (shoulders, neck and hips).
fn torso_box(u: &Skeleton) -> [f64; 4] {
    let mut tb = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for j in [
        joint::NECK,
        joint::R_SHOULDER,
        joint::L_SHOULDER,
        joint::MID_HIP,
        joint::R_HIP,
        joint::L_HIP,
    ] {
        if let Some(k) = u.get(j) {
            tb = [tb[0].min(k.x), tb[1].min(k.y), tb[2].max(k.x), tb[3].max(k.y)];
        }
    }
    tb
}

/// The user's depth in SLAM units: the median depth of the map points on the
/// torso box (the body occludes what lies behind it); without any, of the
/// nearest third of the points in the body box.
fn user_depth_slam(input: &FrameInput, tb: [f64; 4], body: [f64; 4], ws: &mut Workspace) -> Option<f64> {
    ws.depths.clear();
    for p in input.map_points {
        if p.u >= tb[0] && p.u <= tb[2] && p.v >= tb[1] && p.v <= tb[3] {
            ws.depths.push(p.depth);
        }
    }
    if ws.depths.is_empty() {
        // The body hides what lies behind it, so its points are the nearest
        // there.
        for p in input.map_points {
            if p.u >= body[0] && p.u <= body[2] && p.v >= body[1] && p.v <= body[3] {
                ws.depths.push(p.depth);
            }
        }
        ws.depths.sort_unstable_by(f64::total_cmp);
        let third = ws.depths.len().div_ceil(3);
        ws.depths.truncate(third);
    }
    median(&mut ws.depths)
}

/// One frame of `fused-ray`. `None`: no estimate (no arm, no map points on the
/// user or the facade).
pub fn select(input: &FrameInput, ws: &mut Workspace) -> Option<Ray> {
    select_reusing(input, ws, &mut MapMemo::default())
}

/// What [`select_reusing`] keeps between casts against the same map points
/// and boxes: the facade plane found for a body box, and the user's SLAM depth
/// found for a torso box and body box. Valid for one set of map points and
/// boxes only (a trial's ray, cast again with a joint moved).
#[derive(Debug, Clone, Default)]
pub(crate) struct MapMemo {
    plane: Option<([f64; 4], Option<Plane>)>,
    user: Option<([f64; 4], [f64; 4], Option<f64>)>,
}

/// [`select`], reusing what `memo` holds when the user's boxes are the same:
/// the same result, without refitting the facade.
pub(crate) fn select_reusing(input: &FrameInput, ws: &mut Workspace, memo: &mut MapMemo) -> Option<Ray> {
    let u = input.user;
    let cam = input.camera;
    let body = u.bbox()?;
    let slam_plane = match memo.plane {
        Some((b, p)) if b == body => p,
        _ => {
            let p = facade_in_slam(input, body, ws);
            memo.plane = Some((body, p));
            p
        }
    }?;
    let up =
        up_from_facade((slam_plane.a != 0.0 || slam_plane.b != 0.0).then_some([-slam_plane.a, -slam_plane.b, 1.0]));
    let arm = arm_ray(input, up)?;
    let (ps, pw, weight) = (arm.shoulder, arm.wrist, arm.weight);
    let tb = torso_box(u);
    let user_slam = match memo.user {
        Some((t, b, d)) if t == tb && b == body => d,
        _ => {
            let d = user_depth_slam(input, tb, body, ws);
            memo.user = Some((tb, body, d));
            d
        }
    }?;
    // SLAM sees the body's surface, which lies in front of the joint centres
    // by about half the torso's depth: SLAM units to metres.
    let surface_m = (arm.neck_depth_m - crate::anthropometry::SURFACE_OFFSET * input.calibration.height_m).max(0.1);
    let k = surface_m / user_slam;
    let plane = Plane {
        a: slam_plane.a,
        b: slam_plane.b,
        c: slam_plane.c * k,
    };
    let dir = sub(pw, ps);
    let Some(hit) = plane.intersect(ps, dir) else {
        return Some(Ray::Miss);
    };
    let Some(target_px) = cam.project(hit) else {
        return Some(Ray::Miss);
    };
    if !(target_px[0].is_finite() && target_px[1].is_finite()) {
        return Some(Ray::Miss);
    }
    let window = box_containing(input.windows, target_px[0], target_px[1]);
    Some(Ray::Hit {
        target_px,
        weight,
        window,
        hit_m: hit,
        facade_m: plane,
    })
}
