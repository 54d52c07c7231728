//! Rigid poses, projection and triangulation: the small geometry every part
//! of the SLAM shares.

use nalgebra::{DMatrix, Matrix3, Matrix4, Rotation3, UnitQuaternion, Vector3};

/// A rigid transform `camera_from_world`: a world point X is at `r·X + t` in
/// the camera's frame (x right, y down, z forward).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    /// Rotation.
    pub r: Matrix3<f64>,
    /// Translation.
    pub t: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Se3::IDENTITY
    }
}

impl Se3 {
    /// The identity.
    pub const IDENTITY: Se3 = Se3 {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        t: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Maps a point.
    #[inline]
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.r * p + self.t
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Se3 {
        let rt = self.r.transpose();
        Se3 {
            r: rt,
            t: -(rt * self.t),
        }
    }

    /// `self ∘ other` (apply `other` first).
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            r: self.r * other.r,
            t: self.r * other.t + self.t,
        }
    }

    /// The camera centre in the world, for a `camera_from_world` pose.
    pub fn centre(&self) -> Vector3<f64> {
        -(self.r.transpose() * self.t)
    }

    /// A left increment: `exp(δ) ∘ self`, with δ = (rotation vector, translation).
    pub fn perturb(&self, d: &[f64; 6]) -> Se3 {
        let dr = Rotation3::from_scaled_axis(Vector3::new(d[0], d[1], d[2])).into_inner();
        Se3 {
            r: dr * self.r,
            t: dr * self.t + Vector3::new(d[3], d[4], d[5]),
        }
    }

    /// Re-orthonormalises the rotation (after many compositions).
    pub fn orthonormalised(&self) -> Se3 {
        let q = UnitQuaternion::from_matrix(&self.r);
        Se3 {
            r: q.to_rotation_matrix().into_inner(),
            t: self.t,
        }
    }

    /// Rotation as a unit quaternion (x, y, z, w).
    pub fn quaternion_xyzw(&self) -> [f64; 4] {
        let q = UnitQuaternion::from_matrix(&self.r);
        [q.i, q.j, q.k, q.w]
    }

    /// The 4 × 4 matrix.
    pub fn matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.t);
        m
    }
}

/// Pinhole intrinsics of undistorted images.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intrinsics {
    /// Focal length x, px.
    pub fx: f64,
    /// Focal length y, px.
    pub fy: f64,
    /// Principal point x, px.
    pub cx: f64,
    /// Principal point y, px.
    pub cy: f64,
}

impl Intrinsics {
    /// From the project's camera.
    pub fn from_camera(c: &deixis_core::camera::Camera) -> Intrinsics {
        Intrinsics {
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
        }
    }

    /// Projects a camera-frame point to pixels; `None` at or behind the camera.
    #[inline]
    pub fn project(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        (p.z > 1e-9).then(|| [self.cx + self.fx * p.x / p.z, self.cy + self.fy * p.y / p.z])
    }

    /// Normalised coordinates (z = 1) of a pixel.
    #[inline]
    pub fn normalise(&self, u: f64, v: f64) -> [f64; 2] {
        [(u - self.cx) / self.fx, (v - self.cy) / self.fy]
    }
}

/// Hartley's isotropic normalisation of the points `x[idx]`: the similarity
/// that moves their centroid to the origin and their mean distance from it
/// to √2 (the conditioning of every DLT fit here).
pub(crate) fn normalising_transform(x: &[[f64; 2]], idx: &[usize]) -> Matrix3<f64> {
    let n = idx.len().max(1) as f64;
    let mx = idx.iter().map(|&i| x[i][0]).sum::<f64>() / n;
    let my = idx.iter().map(|&i| x[i][1]).sum::<f64>() / n;
    let d = idx.iter().map(|&i| (x[i][0] - mx).hypot(x[i][1] - my)).sum::<f64>() / n;
    let s = if d > 1e-12 { std::f64::consts::SQRT_2 / d } else { 1.0 };
    Matrix3::new(s, 0.0, -s * mx, 0.0, s, -s * my, 0.0, 0.0, 1.0)
}

/// The 3 × 3 matrix (row-major) in the least-squares null space of the
/// 9-column design matrix `a`: its right singular vector of the smallest
/// singular value.
pub(crate) fn null_matrix3(a: DMatrix<f64>) -> Option<Matrix3<f64>> {
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let (i, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let e = vt.row(i);
    Some(Matrix3::new(e[0], e[1], e[2], e[3], e[4], e[5], e[6], e[7], e[8]))
}

/// Linear (DLT) triangulation of one point seen in two cameras at
/// normalised coordinates `x1`, `x2`; the world point, or `None` when the
/// system is degenerate.
pub fn triangulate(p1: &Se3, p2: &Se3, x1: [f64; 2], x2: [f64; 2]) -> Option<Vector3<f64>> {
    let (m1, m2) = (p1.matrix(), p2.matrix());
    let mut a = Matrix4::<f64>::zeros();
    for (row, (m, x)) in [(m1, x1), (m2, x2)].iter().enumerate() {
        for k in 0..4 {
            a[(2 * row, k)] = x[0] * m[(2, k)] - m[(0, k)];
            a[(2 * row + 1, k)] = x[1] * m[(2, k)] - m[(1, k)];
        }
    }
    let svd = a.svd(false, true);
    let vt = svd.v_t?;
    let (i, _) = svd
        .singular_values
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let h = vt.row(i);
    if h[3].abs() < 1e-12 {
        return None;
    }
    let p = Vector3::new(h[0] / h[3], h[1] / h[3], h[2] / h[3]);
    p.iter().all(|v| v.is_finite()).then_some(p)
}

/// The rigid transform (no scale) that best maps `src` onto `dst` in least
/// squares (Kabsch/Horn), as `camera_from_world` when `src` are world points
/// and `dst` the same points in the camera's frame.
pub fn rigid_align(src: &[Vector3<f64>], dst: &[Vector3<f64>]) -> Option<Se3> {
    let n = src.len();
    if n < 3 || dst.len() != n {
        return None;
    }
    let ms = src.iter().sum::<Vector3<f64>>() / n as f64;
    let md = dst.iter().sum::<Vector3<f64>>() / n as f64;
    let mut h = Matrix3::<f64>::zeros();
    for (s, d) in src.iter().zip(dst) {
        h += (d - md) * (s - ms).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut d = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let t = md - r * ms;
    (r.iter().all(|v| v.is_finite()) && t.iter().all(|v| v.is_finite())).then_some(Se3 { r, t })
}

/// The parallax angle (rad) at `p` between two camera centres.
pub fn parallax(p: &Vector3<f64>, c1: &Vector3<f64>, c2: &Vector3<f64>) -> f64 {
    let (a, b) = (p - c1, p - c2);
    let d = a.norm() * b.norm();
    if d <= 0.0 {
        return 0.0;
    }
    (a.dot(&b) / d).clamp(-1.0, 1.0).acos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangulation_and_alignment_are_exact_on_exact_data() {
        let p1 = Se3::IDENTITY;
        let p2 = Se3::IDENTITY.perturb(&[0.02, -0.1, 0.01, -0.5, 0.05, 0.1]);
        let x = Vector3::new(0.3, -0.2, 4.0);
        let (a, b) = (p1.apply(&x), p2.apply(&x));
        let t = triangulate(&p1, &p2, [a.x / a.z, a.y / a.z], [b.x / b.z, b.y / b.z]);
        assert!(t.is_some_and(|t| (t - x).norm() < 1e-9));
        let src: Vec<Vector3<f64>> = (0..5)
            .map(|i| Vector3::new(i as f64, (i * i) as f64 * 0.3, (i as f64).sin()))
            .collect();
        let dst: Vec<Vector3<f64>> = src.iter().map(|s| p2.apply(s)).collect();
        let r = rigid_align(&src, &dst);
        assert!(r.is_some_and(|r| (r.r - p2.r).norm() < 1e-9 && (r.t - p2.t).norm() < 1e-9));
        let c = p2.inverse().compose(&p2);
        assert!((c.r - Matrix3::identity()).norm() < 1e-12 && c.t.norm() < 1e-12);
    }
}
