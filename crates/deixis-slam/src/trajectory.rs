//! TUM trajectories, time association, Sim(3) alignment (Umeyama) and ATE.

use deixis_core::FormatError;
use nalgebra::{Matrix3, Vector3};

/// One pose of a trajectory: time and `world_from_camera` (translation and
/// unit quaternion x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Timestamp, s.
    pub t: f64,
    /// Camera centre in the world, in the trajectory's units.
    pub position: [f64; 3],
    /// Orientation quaternion (x, y, z, w), unit length.
    pub rotation: [f64; 4],
}

/// The largest |coordinate| (m) and |timestamp| (s) of a TUM line: Earth's
/// diameter is 1.3e7 m, Unix time 1.8e9 s; the alignment squares
/// coordinates, which must stay far from overflow.
pub const MAX_COORD_M: f64 = 1e10;

/// Parses a TUM trajectory (`#` comments and blank lines allowed). `what`
/// names the file in errors.
pub fn parse_tum(text: &str, what: &str) -> Result<Vec<Pose>, FormatError> {
    let mut out: Vec<Pose> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let l = line.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let err = |field: &str, m: String| FormatError::Line {
            line: n,
            field: format!("{what}: {field}"),
            message: m,
        };
        let v: Vec<&str> = l.split_whitespace().collect();
        if v.len() != 8 {
            return Err(err(
                "-",
                format!("expected `timestamp tx ty tz qx qy qz qw`, found {} fields", v.len()),
            ));
        }
        let names = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
        let mut x = [0.0f64; 8];
        for k in 0..8 {
            x[k] = v[k]
                .parse()
                .map_err(|_| err(names[k], format!("expected a number, found `{}`", v[k])))?;
            if !x[k].is_finite() {
                return Err(err(names[k], "expected a finite number".into()));
            }
        }
        // Squares of the coordinates must stay finite in the alignment.
        for k in 1..4 {
            if x[k].abs() > MAX_COORD_M {
                return Err(err(
                    names[k],
                    format!("expected a position within ±{MAX_COORD_M:e} m, found {}", x[k]),
                ));
            }
        }
        if x[0].abs() > MAX_COORD_M {
            return Err(err(
                "timestamp",
                format!("expected seconds within ±{MAX_COORD_M:e}, found {}", x[0]),
            ));
        }
        let qn = (x[4] * x[4] + x[5] * x[5] + x[6] * x[6] + x[7] * x[7]).sqrt();
        if (qn - 1.0).abs() > 1e-3 {
            return Err(err("qw", format!("the quaternion must have unit length, found {qn}")));
        }
        if let Some(p) = out.last() {
            if x[0] < p.t {
                return Err(err(
                    "timestamp",
                    format!("timestamps must not decrease ({} after {})", x[0], p.t),
                ));
            }
        }
        out.push(Pose {
            t: x[0],
            position: [x[1], x[2], x[3]],
            rotation: [x[4] / qn, x[5] / qn, x[6] / qn, x[7] / qn],
        });
    }
    Ok(out)
}

/// Writes a TUM trajectory.
pub fn write_tum(poses: &[Pose]) -> String {
    let mut s = String::new();
    for p in poses {
        s.push_str(&format!(
            "{:.6} {:.7} {:.7} {:.7} {:.7} {:.7} {:.7} {:.7}\n",
            p.t,
            p.position[0],
            p.position[1],
            p.position[2],
            p.rotation[0],
            p.rotation[1],
            p.rotation[2],
            p.rotation[3]
        ));
    }
    s
}

/// Pairs each pose of `est` with the pose of `gt` nearest in time, within
/// `max_dt_s` (each ground-truth pose used once): indices (est, gt).
pub fn associate(est: &[Pose], gt: &[Pose], max_dt_s: f64) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut used = vec![false; gt.len()];
    let mut j = 0;
    for (i, e) in est.iter().enumerate() {
        // gt is sorted: advance to the first pose not before e.t − max_dt.
        while j < gt.len() && gt[j].t < e.t - max_dt_s {
            j += 1;
        }
        let mut best: Option<(usize, f64)> = None;
        let mut k = j;
        while k < gt.len() && gt[k].t <= e.t + max_dt_s {
            let d = (gt[k].t - e.t).abs();
            if !used[k] && best.is_none_or(|b| d < b.1) {
                best = Some((k, d));
            }
            k += 1;
        }
        if let Some((k, _)) = best {
            used[k] = true;
            out.push((i, k));
        }
    }
    out
}

/// A similarity transform `gt ≈ s·R·est + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sim3 {
    /// Scale.
    pub scale: f64,
    /// Rotation.
    pub rotation: Matrix3<f64>,
    /// Translation.
    pub translation: Vector3<f64>,
}

impl Sim3 {
    /// Applies the transform to a point.
    pub fn apply(&self, p: [f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::new(p[0], p[1], p[2]) * self.scale + self.translation;
        [q.x, q.y, q.z]
    }
}

/// Umeyama (1991), "Least-squares estimation of transformation parameters
/// between two point patterns", IEEE TPAMI 13(4): the similarity that best
/// maps `src` onto `dst` (least squares). `None` with fewer than 3 pairs or a
/// degenerate (collinear) source.
pub fn umeyama(src: &[[f64; 3]], dst: &[[f64; 3]]) -> Option<Sim3> {
    let n = src.len();
    if n < 3 || dst.len() != n {
        return None;
    }
    let v = |p: &[f64; 3]| Vector3::new(p[0], p[1], p[2]);
    let mu_s: Vector3<f64> = src.iter().map(v).sum::<Vector3<f64>>() / n as f64;
    let mu_d: Vector3<f64> = dst.iter().map(v).sum::<Vector3<f64>>() / n as f64;
    let mut cov = Matrix3::zeros();
    let mut var_s = 0.0;
    for (a, b) in src.iter().zip(dst) {
        let (da, db) = (v(a) - mu_s, v(b) - mu_d);
        cov += db * da.transpose();
        var_s += da.norm_squared();
    }
    cov /= n as f64;
    var_s /= n as f64;
    if var_s <= 1e-18 {
        return None;
    }
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut s = Matrix3::identity();
    if (u * vt).determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    let rotation = u * s * vt;
    let d = svd.singular_values;
    // Collinear points leave two singular values at zero: rotation undefined.
    if d[1] <= 1e-12 * d[0].max(1e-300) {
        return None;
    }
    let trace = d[0] * s[(0, 0)] + d[1] * s[(1, 1)] + d[2] * s[(2, 2)];
    let scale = trace / var_s;
    let translation = mu_d - rotation * mu_s * scale;
    Some(Sim3 {
        scale,
        rotation,
        translation,
    })
}

/// The result of [`align_and_ate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ate {
    /// Root mean square of the aligned position errors, in the ground truth's units.
    pub rmse_m: f64,
    /// Mean error.
    pub mean_m: f64,
    /// Largest error.
    pub max_m: f64,
    /// Poses paired.
    pub pairs: usize,
    /// The Sim(3) scale that maps the estimate to the ground truth.
    pub scale: f64,
    /// The alignment.
    pub alignment: Sim3,
}

/// Associates `est` with `gt` by time (within `max_dt_s`), aligns them by
/// Sim(3) and measures the absolute trajectory error. `None` when fewer than
/// 3 poses pair or the estimate is degenerate.
pub fn align_and_ate(est: &[Pose], gt: &[Pose], max_dt_s: f64) -> Option<Ate> {
    let pairs = associate(est, gt, max_dt_s);
    let src: Vec<[f64; 3]> = pairs.iter().map(|&(i, _)| est[i].position).collect();
    let dst: Vec<[f64; 3]> = pairs.iter().map(|&(_, j)| gt[j].position).collect();
    let a = umeyama(&src, &dst)?;
    let errs: Vec<f64> = src
        .iter()
        .zip(&dst)
        .map(|(s, d)| {
            let p = a.apply(*s);
            ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2)).sqrt()
        })
        .collect();
    let n = errs.len() as f64;
    Some(Ate {
        rmse_m: (errs.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        mean_m: errs.iter().sum::<f64>() / n,
        max_m: errs.iter().copied().fold(0.0, f64::max),
        pairs: errs.len(),
        scale: a.scale,
        alignment: a,
    })
}

/// Length of the path through the poses' positions.
pub fn path_length(poses: &[Pose]) -> f64 {
    poses
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0].position, w[1].position);
            ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
        })
        .sum()
}
