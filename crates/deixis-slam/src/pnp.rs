//! Camera pose from 2D–3D matches: Grunert's three-point solution (as
//! reviewed by Haralick et al. 1994, "Review and analysis of solutions of the
//! three point perspective pose estimation problem", IJCV 13(3)) inside
//! RANSAC, then the robust motion-only optimisation ORB-SLAM runs after every
//! pose estimate (Gauss–Newton on the reprojection error in pixels, Huber
//! loss, outliers re-classified between rounds by χ² at 95 %).

use crate::geometry::{rigid_align, Intrinsics, Se3};
use nalgebra::{Matrix2x3, Matrix4, Matrix6, Vector3, Vector6};

/// χ² at 95 % for 2 degrees of freedom: the outlier test on squared
/// reprojection errors (in units of the keypoint's σ², px²).
pub const CHI2_2D: f64 = 5.991;

/// One 2D–3D correspondence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// The world point.
    pub point: Vector3<f64>,
    /// Its measured pixel (undistorted).
    pub pixel: [f64; 2],
    /// 1 / σ² of the measurement (σ = pyramid scale ^ level, px).
    pub inv_sigma2: f64,
}

/// A deterministic xorshift generator for sampling.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15 | 1)
    }

    /// A number in `0..n` (n > 0).
    pub fn below(&mut self, n: usize) -> usize {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 % n.max(1) as u64) as usize
    }
}

/// Real roots of a x⁴ + b x³ + c x² + d x + e, from the eigenvalues of the
/// companion matrix, each polished by Newton steps.
fn quartic_roots(a: f64, b: f64, c: f64, d: f64, e: f64) -> Vec<f64> {
    let size = b.abs() + c.abs() + d.abs() + e.abs();
    if a.is_nan() || a.abs() <= 1e-12 * size {
        return Vec::new();
    }
    let (b, c, d, e) = (b / a, c / a, d / a, e / a);
    let m = Matrix4::new(
        0.0, 0.0, 0.0, -e, 1.0, 0.0, 0.0, -d, 0.0, 1.0, 0.0, -c, 0.0, 0.0, 1.0, -b,
    );
    let eig = m.complex_eigenvalues();
    let scale = 1.0 + b.abs().max(c.abs()).max(d.abs()).max(e.abs());
    let mut out = Vec::with_capacity(4);
    for z in eig.iter() {
        if z.im.is_nan() || z.im.abs() > 1e-6 * scale {
            continue;
        }
        let mut x = z.re;
        for _ in 0..5 {
            let f = (((x + b) * x + c) * x + d) * x + e;
            let df = ((4.0 * x + 3.0 * b) * x + 2.0 * c) * x + d;
            if df.abs() < 1e-15 {
                break;
            }
            x -= f / df;
        }
        if x.is_finite() {
            out.push(x);
        }
    }
    out
}

/// The camera poses (`camera_from_world`, up to four) that see the world
/// points `p` along the unit bearing vectors `f`.
pub fn p3p(p: &[Vector3<f64>; 3], f: &[Vector3<f64>; 3]) -> Vec<Se3> {
    let a2 = (p[1] - p[2]).norm_squared();
    let b2 = (p[0] - p[2]).norm_squared();
    let c2 = (p[0] - p[1]).norm_squared();
    if a2 < 1e-18 || b2 < 1e-18 || c2 < 1e-18 {
        return Vec::new();
    }
    let ca = f[1].dot(&f[2]);
    let cb = f[0].dot(&f[2]);
    let cg = f[0].dot(&f[1]);
    let amc = (a2 - c2) / b2;
    let apc = (a2 + c2) / b2;
    let bmc = (b2 - c2) / b2;
    let bma = (b2 - a2) / b2;
    let (ca2, cb2, cg2) = (ca * ca, cb * cb, cg * cg);
    let a4 = (amc - 1.0).powi(2) - 4.0 * c2 / b2 * ca2;
    let a3 = 4.0 * (amc * (1.0 - amc) * cb - (1.0 - apc) * ca * cg + 2.0 * c2 / b2 * ca2 * cb);
    let a2c =
        2.0 * (amc * amc - 1.0 + 2.0 * amc * amc * cb2 + 2.0 * bmc * ca2 - 4.0 * apc * ca * cb * cg + 2.0 * bma * cg2);
    let a1 = 4.0 * (-amc * (1.0 + amc) * cb + 2.0 * a2 / b2 * cg2 * cb - (1.0 - apc) * ca * cg);
    let a0 = (1.0 + amc).powi(2) - 4.0 * a2 / b2 * cg2;
    let mut out = Vec::with_capacity(4);
    for v in quartic_roots(a4, a3, a2c, a1, a0) {
        if v <= 0.0 {
            continue;
        }
        let den = 2.0 * (cg - v * ca);
        if den.abs() < 1e-12 {
            continue;
        }
        let u = ((-1.0 + amc) * v * v - 2.0 * amc * cb * v + 1.0 + amc) / den;
        if u <= 0.0 {
            continue;
        }
        let s1sq = c2 / (1.0 + u * u - 2.0 * u * cg);
        if s1sq.is_nan() || s1sq <= 0.0 {
            continue;
        }
        let s1 = s1sq.sqrt();
        let cam = [f[0] * s1, f[1] * (u * s1), f[2] * (v * s1)];
        if let Some(pose) = rigid_align(p, &cam) {
            out.push(pose);
        }
    }
    out
}

/// The squared reprojection error (px²) of an observation, or `None` when
/// the point is behind the camera.
#[inline]
pub fn reprojection_error2(k: &Intrinsics, pose: &Se3, o: &Observation) -> Option<f64> {
    let q = k.project(&pose.apply(&o.point))?;
    Some((q[0] - o.pixel[0]).powi(2) + (q[1] - o.pixel[1]).powi(2))
}

/// The Jacobian of the pixel projection of the camera-frame point `c`.
#[inline]
pub fn projection_jacobian(k: &Intrinsics, c: &Vector3<f64>) -> Matrix2x3<f64> {
    let iz = 1.0 / c.z;
    let iz2 = iz * iz;
    Matrix2x3::new(k.fx * iz, 0.0, -k.fx * c.x * iz2, 0.0, k.fy * iz, -k.fy * c.y * iz2)
}

/// RANSAC settings for [`pnp_ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PnpParams {
    /// Most iterations.
    pub iterations: usize,
    /// Inlier threshold on the reprojection error, px (at level 0).
    pub threshold_px: f64,
    /// Fewest inliers for a pose.
    pub min_inliers: usize,
    /// Seed.
    pub seed: u64,
}

impl Default for PnpParams {
    fn default() -> Self {
        PnpParams {
            iterations: 300,
            threshold_px: 5.991f64.sqrt() * 1.2,
            min_inliers: 15,
            seed: 11,
        }
    }
}

/// The pose of a camera from 2D–3D matches: P3P in RANSAC (each sample's
/// up-to-four poses scored by their inliers), then [`refine_pose`] on the
/// inliers. Returns the pose and the inlier flags, or `None`.
pub fn pnp_ransac(k: &Intrinsics, obs: &[Observation], p: &PnpParams) -> Option<(Se3, Vec<bool>)> {
    let n = obs.len();
    if n < 4 || n < p.min_inliers {
        return None;
    }
    let bearings: Vec<Vector3<f64>> = obs
        .iter()
        .map(|o| {
            let x = k.normalise(o.pixel[0], o.pixel[1]);
            Vector3::new(x[0], x[1], 1.0).normalize()
        })
        .collect();
    let mut rng = Rng::new(p.seed);
    let mut best: Option<(usize, Se3)> = None;
    let mut iterations = p.iterations;
    let mut it = 0;
    while it < iterations {
        it += 1;
        let i = rng.below(n);
        let mut j = rng.below(n);
        let mut l = rng.below(n);
        if j == i {
            j = (j + 1) % n;
        }
        while l == i || l == j {
            l = (l + 1) % n;
        }
        let pts = [obs[i].point, obs[j].point, obs[l].point];
        let fs = [bearings[i], bearings[j], bearings[l]];
        for pose in p3p(&pts, &fs) {
            let count = obs
                .iter()
                .filter(|o| reprojection_error2(k, &pose, o).is_some_and(|e| e * o.inv_sigma2 < p.threshold_px.powi(2)))
                .count();
            if best.as_ref().is_none_or(|b| count > b.0) {
                best = Some((count, pose));
                // Adaptive stop at 99 % confidence of one clean sample.
                let w = count as f64 / n as f64;
                let denom = (1.0 - w.powi(3)).max(1e-12).ln();
                if denom < 0.0 {
                    let need = ((1.0f64 - 0.99).ln() / denom).ceil();
                    if need.is_finite() && need >= 0.0 {
                        iterations = iterations.min((need as usize).max(it));
                    }
                }
            }
        }
    }
    let (count, pose) = best?;
    if count < p.min_inliers {
        return None;
    }
    let mut inliers: Vec<bool> = obs
        .iter()
        .map(|o| reprojection_error2(k, &pose, o).is_some_and(|e| e * o.inv_sigma2 < p.threshold_px.powi(2)))
        .collect();
    let pose = refine_pose(k, &pose, obs, &mut inliers);
    let good = inliers.iter().filter(|&&b| b).count();
    (good >= p.min_inliers).then_some((pose, inliers))
}

/// ORB-SLAM's motion-only bundle adjustment: four rounds of ten Gauss–Newton
/// steps (Huber loss at √5.991 σ) on the inliers, every observation
/// re-classified by χ² after each round. `inliers` is updated.
pub fn refine_pose(k: &Intrinsics, pose0: &Se3, obs: &[Observation], inliers: &mut [bool]) -> Se3 {
    let mut pose = *pose0;
    let huber = CHI2_2D.sqrt();
    for _round in 0..4 {
        for _ in 0..10 {
            let mut h = Matrix6::<f64>::zeros();
            let mut g = Vector6::<f64>::zeros();
            let mut used = 0;
            for (o, &inl) in obs.iter().zip(inliers.iter()) {
                if !inl {
                    continue;
                }
                let c = pose.apply(&o.point);
                if c.z <= 1e-9 {
                    continue;
                }
                let Some(q) = k.project(&c) else { continue };
                let r = nalgebra::Vector2::new(q[0] - o.pixel[0], q[1] - o.pixel[1]);
                let e = (r.norm_squared() * o.inv_sigma2).sqrt();
                let w = o.inv_sigma2 * if e <= huber { 1.0 } else { huber / e };
                let jp = projection_jacobian(k, &c);
                // d c / d (ω, δt) = [−[c]×, I].
                let mut j = nalgebra::Matrix2x6::<f64>::zeros();
                let sk = nalgebra::Matrix3::new(0.0, c.z, -c.y, -c.z, 0.0, c.x, c.y, -c.x, 0.0);
                j.fixed_view_mut::<2, 3>(0, 0).copy_from(&(jp * sk));
                j.fixed_view_mut::<2, 3>(0, 3).copy_from(&jp);
                h += j.transpose() * j * w;
                g += j.transpose() * r * w;
                used += 1;
            }
            if used < 3 {
                return pose;
            }
            for d in 0..6 {
                h[(d, d)] += 1e-9;
            }
            let Some(step) = h.lu().solve(&(-g)) else { break };
            let d = [step[0], step[1], step[2], step[3], step[4], step[5]];
            if d.iter().any(|v| !v.is_finite()) {
                break;
            }
            pose = pose.perturb(&d);
            if step.norm() < 1e-10 {
                break;
            }
        }
        for (o, inl) in obs.iter().zip(inliers.iter_mut()) {
            *inl = reprojection_error2(k, &pose, o).is_some_and(|e| e * o.inv_sigma2 < CHI2_2D);
        }
    }
    pose.orthonormalised()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> (Intrinsics, Se3, Vec<Observation>) {
        let k = Intrinsics {
            fx: 500.0,
            fy: 510.0,
            cx: 320.0,
            cy: 240.0,
        };
        let pose = Se3::IDENTITY.perturb(&[0.1, -0.3, 0.05, 0.4, -0.2, 1.0]);
        let wc = pose.inverse();
        let mut obs = Vec::new();
        for i in 0..120 {
            let a = i as f64;
            let c = Vector3::new((a * 0.37).sin() * 2.0, (a * 0.71).cos() * 1.5, 5.0 + (a * 0.13).sin());
            let w = wc.apply(&c);
            let q = k.project(&c).unwrap_or([0.0, 0.0]);
            obs.push(Observation {
                point: w,
                pixel: q,
                inv_sigma2: 1.0,
            });
        }
        (k, pose, obs)
    }

    #[test]
    fn p3p_recovers_the_pose_among_its_solutions() {
        let (k, pose, obs) = scene();
        let f = |o: &Observation| {
            let x = k.normalise(o.pixel[0], o.pixel[1]);
            Vector3::new(x[0], x[1], 1.0).normalize()
        };
        let sols = p3p(
            &[obs[0].point, obs[5].point, obs[9].point],
            &[f(&obs[0]), f(&obs[5]), f(&obs[9])],
        );
        assert!(!sols.is_empty());
        let best = sols
            .iter()
            .map(|s| (s.r - pose.r).norm() + (s.t - pose.t).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6, "{best}");
    }

    #[test]
    fn ransac_and_refinement_recover_the_pose_with_outliers() {
        let (k, pose, mut obs) = scene();
        for i in (0..obs.len()).step_by(4) {
            obs[i].pixel[0] += 40.0 + i as f64;
        }
        let (est, inl) = pnp_ransac(&k, &obs, &PnpParams::default()).unwrap_or((Se3::IDENTITY, vec![]));
        assert!((est.r - pose.r).norm() < 1e-6 && (est.t - pose.t).norm() < 1e-6);
        assert_eq!(inl.iter().filter(|&&b| b).count(), 90);
    }
}
