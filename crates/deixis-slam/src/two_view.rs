//! Two-view geometry: the essential matrix from calibrated matches (the
//! normalised eight-point algorithm inside RANSAC, refitted on the inliers),
//! and the relative pose it holds (the one of four decompositions that puts
//! the points in front of both cameras).

use crate::geometry::{normalising_transform, null_matrix3};
use nalgebra::{DMatrix, Matrix3, Vector3};

/// The relative pose of camera 2: a point X₁ in camera 1's frame is at
/// `rotation · X₁ + translation` in camera 2's; `translation` is a unit
/// vector (two views fix no scale).
#[derive(Debug, Clone, PartialEq)]
pub struct RelativePose {
    /// Rotation camera 1 → camera 2.
    pub rotation: Matrix3<f64>,
    /// Unit translation.
    pub translation: Vector3<f64>,
    /// Which matches are inliers.
    pub inliers: Vec<bool>,
}

/// Matches per RANSAC sample.
pub const SAMPLE: usize = 16;

/// RANSAC settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// Iterations.
    pub iterations: usize,
    /// Inlier threshold on the Sampson distance, in normalised image units
    /// (pixels / focal length).
    pub threshold: f64,
    /// Seed of the sampling.
    pub seed: u64,
}

impl Default for RansacParams {
    fn default() -> Self {
        // 2 px at a 1000 px focal length.
        RansacParams {
            iterations: 5000,
            threshold: 2e-3,
            seed: 7,
        }
    }
}

fn to_unit(d: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    // Project onto the essential manifold: singular values (1, 1, 0).
    let svd = d.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    Some(u * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.0)) * vt)
}

/// The essential matrix of ≥ 8 calibrated correspondences (least squares).
pub fn essential_8pt(x1: &[[f64; 2]], x2: &[[f64; 2]], idx: &[usize]) -> Option<Matrix3<f64>> {
    if idx.len() < 8 {
        return None;
    }
    // Isotropic normalisation of each view for conditioning.
    let (t1, t2) = (normalising_transform(x1, idx), normalising_transform(x2, idx));
    let mut a = DMatrix::<f64>::zeros(idx.len().max(9), 9);
    for (r, &i) in idx.iter().enumerate() {
        let p = t1 * Vector3::new(x1[i][0], x1[i][1], 1.0);
        let q = t2 * Vector3::new(x2[i][0], x2[i][1], 1.0);
        for (k, v) in [q.x * p.x, q.x * p.y, q.x, q.y * p.x, q.y * p.y, q.y, p.x, p.y, 1.0]
            .iter()
            .enumerate()
        {
            a[(r, k)] = *v;
        }
    }
    let en = null_matrix3(a)?;
    // Rank 2 in the normalised frame (the equal singular values of an
    // essential matrix hold only in calibrated coordinates), then denormalise
    // and project onto the essential matrices.
    let svd = en.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let d = svd.singular_values;
    let rank2 = u * Matrix3::from_diagonal(&Vector3::new(d[0], d[1], 0.0)) * vt;
    to_unit(&(t2.transpose() * rank2 * t1))
}

/// Sampson distance of a correspondence to the epipolar geometry of `e`.
pub fn sampson(e: &Matrix3<f64>, p: [f64; 2], q: [f64; 2]) -> f64 {
    let x1 = Vector3::new(p[0], p[1], 1.0);
    let x2 = Vector3::new(q[0], q[1], 1.0);
    let ex1 = e * x1;
    let etx2 = e.transpose() * x2;
    let r = x2.dot(&ex1);
    let d = ex1.x * ex1.x + ex1.y * ex1.y + etx2.x * etx2.x + etx2.y * etx2.y;
    if d > 0.0 {
        (r * r / d).sqrt()
    } else {
        f64::INFINITY
    }
}

/// Depths of the midpoint triangulation of one correspondence, in both
/// cameras; `None` for parallel rays.
fn depths(r: &Matrix3<f64>, t: &Vector3<f64>, p: [f64; 2], q: [f64; 2]) -> Option<(f64, f64)> {
    // X2 = R X1 + t with X1 = a·f1, X2 = b·f2: solve a R f1 − b f2 = −t.
    let f1 = r * Vector3::new(p[0], p[1], 1.0);
    let f2 = Vector3::new(q[0], q[1], 1.0);
    let (a11, a12, a22) = (f1.dot(&f1), -f1.dot(&f2), f2.dot(&f2));
    let (b1, b2) = (-f1.dot(t), f2.dot(t));
    let det = a11 * a22 - a12 * a12;
    if det.abs() < 1e-12 {
        return None;
    }
    Some(((b1 * a22 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det))
}

/// Relative pose from calibrated correspondences (`x = K⁻¹ · pixel`), by
/// RANSAC on the eight-point essential matrix and a refit on its inliers.
/// `None` with fewer than 8 matches or no consistent model.
pub fn relative_pose(x1: &[[f64; 2]], x2: &[[f64; 2]], p: &RansacParams) -> Option<RelativePose> {
    let n = x1.len();
    if n < 8 || x2.len() != n {
        return None;
    }
    let mut s = p.seed ^ 0x9E37_79B9_7F4A_7C15;
    let mut next = |m: usize| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s % m as u64) as usize
    };
    // MSAC: each match costs its squared distance, capped at the threshold;
    // the model of least cost wins (a count of inliers cannot tell a good
    // model from one that merely fits the dominant plane).
    let th2 = p.threshold * p.threshold;
    let msac = |e: &Matrix3<f64>| -> f64 { (0..n).map(|i| sampson(e, x1[i], x2[i]).powi(2).min(th2)).sum() };
    let mut best: (f64, Option<Matrix3<f64>>) = (f64::INFINITY, None);
    // Non-minimal samples: eight points near one plane (a facade) leave the
    // eight-point fit ill-conditioned; sixteen span the scene's depth better.
    let k_sample = SAMPLE.min(n);
    let mut sample = [0usize; SAMPLE];
    for _ in 0..p.iterations {
        for k in 0..k_sample {
            loop {
                let c = next(n);
                if !sample[..k].contains(&c) {
                    sample[k] = c;
                    break;
                }
            }
        }
        let Some(e) = essential_8pt(x1, x2, &sample[..k_sample]) else {
            continue;
        };
        let cost = msac(&e);
        if cost < best.0 {
            best = (cost, Some(e));
            // Local optimisation (LO-RANSAC): refit a new best on all its
            // inliers while that lowers the cost.
            for _ in 0..4 {
                let Some(cur) = best.1 else { break };
                let inl: Vec<usize> = (0..n).filter(|&i| sampson(&cur, x1[i], x2[i]) < p.threshold).collect();
                match essential_8pt(x1, x2, &inl) {
                    Some(r) if msac(&r) < best.0 => best = (msac(&r), Some(r)),
                    _ => break,
                }
            }
        }
    }
    let mut e = best.1?;
    // Refit on the inliers, twice, keeping a refit only if it keeps as many.
    let count = |e: &Matrix3<f64>| (0..n).filter(|&i| sampson(e, x1[i], x2[i]) < p.threshold).count();
    for _ in 0..2 {
        let inl: Vec<usize> = (0..n).filter(|&i| sampson(&e, x1[i], x2[i]) < p.threshold).collect();
        match essential_8pt(x1, x2, &inl) {
            Some(r) if count(&r) >= count(&e) => e = r,
            _ => break,
        }
    }
    let inliers: Vec<bool> = (0..n).map(|i| sampson(&e, x1[i], x2[i]) < p.threshold).collect();
    // The four decompositions; the one with the most points in front wins.
    let svd = e.svd(true, true);
    let (mut u, mut vt) = (svd.u?, svd.v_t?);
    if u.determinant() < 0.0 {
        u = -u;
    }
    if vt.determinant() < 0.0 {
        vt = -vt;
    }
    let w = Matrix3::new(0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    let u3 = u.column(2).into_owned();
    let mut choice: Option<(usize, Matrix3<f64>, Vector3<f64>)> = None;
    for r in [u * w * vt, u * w.transpose() * vt] {
        for t in [u3, -u3] {
            let front = (0..n)
                .filter(|&i| inliers[i])
                .filter(|&i| depths(&r, &t, x1[i], x2[i]).is_some_and(|(a, b)| a > 0.0 && b > 0.0))
                .count();
            if choice.as_ref().is_none_or(|c| front > c.0) {
                choice = Some((front, r, t));
            }
        }
    }
    let (_, rotation, translation) = choice?;
    // Robust refinement over every match (escapes near-degenerate fits), then
    // least squares over its inliers (a Cauchy scale far above their
    // residuals weighs them all alike), which is exact on exact data.
    let (rotation, translation) = refine(rotation, translation.normalize(), x1, x2, p.threshold);
    let e = skew(&translation) * rotation;
    let inliers: Vec<bool> = (0..n).map(|i| sampson(&e, x1[i], x2[i]) < p.threshold).collect();
    let (y1, y2): (Vec<[f64; 2]>, Vec<[f64; 2]>) = (0..n).filter(|&i| inliers[i]).map(|i| (x1[i], x2[i])).unzip();
    let (rotation, translation) = refine(rotation, translation, &y1, &y2, 1e3 * p.threshold);
    Some(RelativePose {
        rotation,
        translation,
        inliers,
    })
}

fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

/// Signed Sampson residual of one correspondence.
fn residual(e: &Matrix3<f64>, p: [f64; 2], q: [f64; 2]) -> f64 {
    let x1 = Vector3::new(p[0], p[1], 1.0);
    let x2 = Vector3::new(q[0], q[1], 1.0);
    let ex1 = e * x1;
    let etx2 = e.transpose() * x2;
    let d = (ex1.x * ex1.x + ex1.y * ex1.y + etx2.x * etx2.x + etx2.y * etx2.y).sqrt();
    if d > 0.0 {
        x2.dot(&ex1) / d
    } else {
        0.0
    }
}

/// Levenberg–Marquardt on the five degrees of freedom of (R, t) — a rotation
/// increment and a step on the sphere of directions — minimising a Cauchy
/// loss (scale `sigma`) of the Sampson residuals of every match, by
/// iteratively reweighted least squares. The eight-point fit minimises an
/// algebraic error on a hard inlier set; this one is geometric and robust.
fn refine(
    r0: Matrix3<f64>,
    t0: Vector3<f64>,
    x1: &[[f64; 2]],
    x2: &[[f64; 2]],
    sigma: f64,
) -> (Matrix3<f64>, Vector3<f64>) {
    let n = x1.len();
    if n < 8 || sigma.is_nan() || sigma <= 0.0 {
        return (r0, t0);
    }
    let apply = |r: &Matrix3<f64>, t: &Vector3<f64>, d: &[f64; 5]| -> (Matrix3<f64>, Vector3<f64>) {
        let w = Vector3::new(d[0], d[1], d[2]);
        let dr = nalgebra::Rotation3::from_scaled_axis(w).into_inner();
        // A basis of the plane perpendicular to t.
        let a = if t.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
        let b1 = t.cross(&a).normalize();
        let b2 = t.cross(&b1);
        (dr * r, (t + b1 * d[3] + b2 * d[4]).normalize())
    };
    let s2 = sigma * sigma;
    let loss = |r: &Matrix3<f64>, t: &Vector3<f64>| -> f64 {
        let e = skew(t) * r;
        (0..n)
            .map(|i| (1.0 + residual(&e, x1[i], x2[i]).powi(2) / s2).ln())
            .sum()
    };
    let (mut r, mut t) = (r0, t0);
    let mut c = loss(&r, &t);
    let mut lambda = 1e-3;
    for _ in 0..50 {
        let e0 = skew(&t) * r;
        let res: Vec<f64> = (0..n).map(|i| residual(&e0, x1[i], x2[i])).collect();
        // IRLS weights of the Cauchy loss.
        let w: Vec<f64> = res.iter().map(|r| 1.0 / (1.0 + r * r / s2)).collect();
        let h = 1e-7;
        let mut cols: Vec<Vec<f64>> = Vec::with_capacity(5);
        for k in 0..5 {
            let mut d = [0.0; 5];
            d[k] = h;
            let (rk, tk) = apply(&r, &t, &d);
            let ek = skew(&tk) * rk;
            cols.push((0..n).map(|i| (residual(&ek, x1[i], x2[i]) - res[i]) / h).collect());
        }
        let mut jt_j = nalgebra::Matrix5::<f64>::zeros();
        let mut jt_r = nalgebra::Vector5::<f64>::zeros();
        for a in 0..5 {
            jt_r[a] = (0..n).map(|i| w[i] * cols[a][i] * res[i]).sum();
            for b in 0..5 {
                jt_j[(a, b)] = (0..n).map(|i| w[i] * cols[a][i] * cols[b][i]).sum();
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut m = jt_j;
            for k in 0..5 {
                m[(k, k)] *= 1.0 + lambda;
            }
            let Some(step) = m.lu().solve(&(-jt_r)) else { break };
            let d = [step[0], step[1], step[2], step[3], step[4]];
            let (rn, tn) = apply(&r, &t, &d);
            let cn = loss(&rn, &tn);
            if cn < c {
                (r, t, c) = (rn, tn, cn);
                lambda = (lambda * 0.3).max(1e-9);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (r, t)
}
