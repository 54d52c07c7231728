//! The homography model of two-view initialisation (ORB-SLAM, Mur-Artal et
//! al. 2015, section IV): the normalised DLT in RANSAC, the score ORB-SLAM
//! compares with the epipolar model's, and the motion held by a calibrated
//! homography (Faugeras & Lustman 1988: eight hypotheses from its SVD).

use crate::geometry::{normalising_transform, null_matrix3};
use crate::pnp::Rng;
use nalgebra::{DMatrix, Matrix3, Vector3};

/// The homography `x2 ~ H x1` of ≥ 4 correspondences (normalised DLT).
pub fn homography_dlt(x1: &[[f64; 2]], x2: &[[f64; 2]], idx: &[usize]) -> Option<Matrix3<f64>> {
    if idx.len() < 4 {
        return None;
    }
    let (t1, t2) = (normalising_transform(x1, idx), normalising_transform(x2, idx));
    let mut a = DMatrix::<f64>::zeros((2 * idx.len()).max(9), 9);
    for (r, &i) in idx.iter().enumerate() {
        let p = t1 * Vector3::new(x1[i][0], x1[i][1], 1.0);
        let q = t2 * Vector3::new(x2[i][0], x2[i][1], 1.0);
        let (u, v) = (q.x / q.z, q.y / q.z);
        let row1 = [0.0, 0.0, 0.0, -p.x, -p.y, -1.0, v * p.x, v * p.y, v];
        let row2 = [p.x, p.y, 1.0, 0.0, 0.0, 0.0, -u * p.x, -u * p.y, -u];
        for k in 0..9 {
            a[(2 * r, k)] = row1[k];
            a[(2 * r + 1, k)] = row2[k];
        }
    }
    let hn = null_matrix3(a)?;
    let full = t2.try_inverse()? * hn * t1;
    let s = full[(2, 2)];
    let full = if s.abs() > 1e-12 { full / s } else { full };
    full.iter().all(|v| v.is_finite()).then_some(full)
}

fn transfer2(h: &Matrix3<f64>, p: [f64; 2], q: [f64; 2]) -> f64 {
    let x = h * Vector3::new(p[0], p[1], 1.0);
    if x.z.abs() < 1e-12 {
        return f64::INFINITY;
    }
    (x.x / x.z - q[0]).powi(2) + (x.y / x.z - q[1]).powi(2)
}

/// ORB-SLAM's score of a homography: for each match and direction whose
/// squared transfer error (in px², `focal` converts normalised units) is
/// under χ²(2) = 5.991, 5.991 minus that error.
pub fn homography_score(h: &Matrix3<f64>, x1: &[[f64; 2]], x2: &[[f64; 2]], focal: f64) -> (f64, Vec<bool>) {
    let Some(hi) = h.try_inverse() else {
        return (0.0, vec![false; x1.len()]);
    };
    let f2 = focal * focal;
    let mut score = 0.0;
    let mut inl = Vec::with_capacity(x1.len());
    for (p, q) in x1.iter().zip(x2) {
        let e1 = transfer2(h, *p, *q) * f2;
        let e2 = transfer2(&hi, *q, *p) * f2;
        let ok = e1 < 5.991 && e2 < 5.991;
        if e1 < 5.991 {
            score += 5.991 - e1;
        }
        if e2 < 5.991 {
            score += 5.991 - e2;
        }
        inl.push(ok);
    }
    (score, inl)
}

/// ORB-SLAM's score of an essential matrix: squared distances to the
/// epipolar lines in both images (px²) under χ²(1) = 3.841 each add 5.991
/// minus the distance (the same constant as the homography's, so that the
/// two scores compare).
pub fn essential_score(e: &Matrix3<f64>, x1: &[[f64; 2]], x2: &[[f64; 2]], focal: f64) -> f64 {
    let f2 = focal * focal;
    let mut score = 0.0;
    for (p, q) in x1.iter().zip(x2) {
        let a = Vector3::new(p[0], p[1], 1.0);
        let b = Vector3::new(q[0], q[1], 1.0);
        let l2 = e * a;
        let l1 = e.transpose() * b;
        let num = b.dot(&l2).powi(2);
        for l in [l2, l1] {
            let d = l.x * l.x + l.y * l.y;
            if d > 0.0 {
                let e2 = num / d * f2;
                if e2 < 3.841 {
                    score += 5.991 - e2;
                }
            }
        }
    }
    score
}

/// RANSAC over four-point homographies (normalised coordinates); the best by
/// [`homography_score`], refitted on its inliers.
pub fn find_homography(
    x1: &[[f64; 2]],
    x2: &[[f64; 2]],
    focal: f64,
    iterations: usize,
    seed: u64,
) -> Option<(Matrix3<f64>, f64, Vec<bool>)> {
    let n = x1.len();
    if n < 8 || x2.len() != n {
        return None;
    }
    let mut rng = Rng::new(seed);
    let mut best: Option<(Matrix3<f64>, f64, Vec<bool>)> = None;
    let mut sample = [0usize; 4];
    for _ in 0..iterations {
        for k in 0..4 {
            loop {
                let c = rng.below(n);
                if !sample[..k].contains(&c) {
                    sample[k] = c;
                    break;
                }
            }
        }
        let Some(h) = homography_dlt(x1, x2, &sample) else {
            continue;
        };
        let (s, inl) = homography_score(&h, x1, x2, focal);
        if best.as_ref().is_none_or(|b| s > b.1) {
            best = Some((h, s, inl));
        }
    }
    let (h, s, inl) = best?;
    let idx: Vec<usize> = (0..n).filter(|&i| inl[i]).collect();
    if let Some(r) = homography_dlt(x1, x2, &idx) {
        let (rs, rinl) = homography_score(&r, x1, x2, focal);
        if rs > s {
            return Some((r, rs, rinl));
        }
    }
    Some((h, s, inl))
}

/// The eight motions `(R, t)` with `x2 ~ (R + t nᵀ / d) x1` held by a
/// calibrated homography (Faugeras's SVD decomposition, as ORB-SLAM's
/// `ReconstructH`); `t` unit length. Empty when two singular values are
/// equal (no unique plane).
pub fn decompose_homography(h: &Matrix3<f64>) -> Vec<(Matrix3<f64>, Vector3<f64>)> {
    let svd = h.svd(true, true);
    let (Some(u), Some(vt)) = (svd.u, svd.v_t) else {
        return Vec::new();
    };
    let mut order: Vec<usize> = vec![0, 1, 2];
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let perm = |m: &Matrix3<f64>, cols: bool| -> Matrix3<f64> {
        let mut o = Matrix3::zeros();
        for (k, &i) in order.iter().enumerate() {
            if cols {
                o.set_column(k, &m.column(i));
            } else {
                o.set_row(k, &m.row(i));
            }
        }
        o
    };
    let (u, vt) = (perm(&u, true), perm(&vt, false));
    let d1 = svd.singular_values[order[0]];
    let d2 = svd.singular_values[order[1]];
    let d3 = svd.singular_values[order[2]];
    if d1 / d2 < 1.00001 || d2 / d3 < 1.00001 || d3.is_nan() || d3 <= 0.0 {
        return Vec::new();
    }
    let s = u.determinant() * vt.determinant();
    let (d1s, d2s, d3s) = (d1 * d1, d2 * d2, d3 * d3);
    let aux1 = ((d1s - d2s) / (d1s - d3s)).sqrt();
    let aux3 = ((d2s - d3s) / (d1s - d3s)).sqrt();
    let x1 = [aux1, aux1, -aux1, -aux1];
    let x3 = [aux3, -aux3, aux3, -aux3];
    let mut out = Vec::with_capacity(8);
    // d' = d2.
    let aux_st = ((d1s - d2s) * (d2s - d3s)).sqrt() / ((d1 + d3) * d2);
    let ct = (d2s + d1 * d3) / ((d1 + d3) * d2);
    let st = [aux_st, -aux_st, -aux_st, aux_st];
    for i in 0..4 {
        let rp = Matrix3::new(ct, 0.0, -st[i], 0.0, 1.0, 0.0, st[i], 0.0, ct);
        let r = u * rp * vt * s;
        let tp = Vector3::new(x1[i], 0.0, -x3[i]) * (d1 - d3);
        let t = u * tp;
        if t.norm() > 0.0 {
            out.push((r, t.normalize()));
        }
    }
    // d' = −d2.
    let aux_sp = ((d1s - d2s) * (d2s - d3s)).sqrt() / ((d1 - d3) * d2);
    let cp = (d1 * d3 - d2s) / ((d1 - d3) * d2);
    let sp = [aux_sp, -aux_sp, -aux_sp, aux_sp];
    for i in 0..4 {
        let rp = Matrix3::new(cp, 0.0, sp[i], 0.0, -1.0, 0.0, sp[i], 0.0, -cp);
        let r = u * rp * vt * s;
        let tp = Vector3::new(x1[i], 0.0, x3[i]) * (d1 + d3);
        let t = u * tp;
        if t.norm() > 0.0 {
            out.push((r, t.normalize()));
        }
    }
    out.retain(|(r, t)| r.iter().chain(t.iter()).all(|v| v.is_finite()) && r.determinant() > 0.0);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn a_plane_seen_twice_gives_back_its_motion() {
        let r = Rotation3::from_euler_angles(0.02, -0.08, 0.01).into_inner();
        let t = Vector3::new(-0.5, 0.05, 0.1);
        let (mut x1, mut x2) = (Vec::new(), Vec::new());
        for i in 0..100 {
            let a = i as f64;
            // The plane z = 5 + 0.2 x.
            let (x, y) = ((a * 0.37).sin() * 2.0, (a * 0.71).cos() * 1.5);
            let p = Vector3::new(x, y, 5.0 + 0.2 * x);
            let q = r * p + t;
            x1.push([p.x / p.z, p.y / p.z]);
            x2.push([q.x / q.z, q.y / q.z]);
        }
        let (h, _, inl) = find_homography(&x1, &x2, 500.0, 200, 3).unwrap_or((Matrix3::zeros(), 0.0, vec![]));
        assert!(inl.iter().all(|&b| b));
        let tn = t.normalize();
        let sols = decompose_homography(&h);
        assert_eq!(sols.len(), 8);
        let best = sols
            .iter()
            .map(|(rr, tt)| (rr - r).norm() + (tt - tn).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(best < 1e-6, "{best}");
    }
}
