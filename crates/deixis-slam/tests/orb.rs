//! ORB on real photos: the Herz-Jesu facade (Strecha et al. 2008). Matches
//! between neighbouring views must obey the epipolar geometry of the
//! benchmark's ground-truth cameras.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_slam::orb::{extract, match_descriptors, Gray, OrbParams};
use nalgebra::{Matrix3, Vector3};
use std::path::PathBuf;

fn data(rel: &str) -> PathBuf {
    deixis_core::testdata::path(rel)
}

/// A Strecha `.camera` file: K, distortion, R, C, size. K is for the
/// 3072 × 2048 originals; the images here are halved.
fn camera(i: usize) -> (Matrix3<f64>, Matrix3<f64>, Vector3<f64>) {
    let text = std::fs::read_to_string(data(&format!("slam/herz-jesu-p8/cameras-full-res/{i:04}.jpg.camera"))).unwrap();
    let v: Vec<f64> = text.split_whitespace().map(|x| x.parse().unwrap()).collect();
    let m = |o: usize| {
        Matrix3::new(
            v[o],
            v[o + 1],
            v[o + 2],
            v[o + 3],
            v[o + 4],
            v[o + 5],
            v[o + 6],
            v[o + 7],
            v[o + 8],
        )
    };
    let mut k = m(0);
    for (r, c) in [(0, 0), (1, 1), (0, 2), (1, 2)] {
        k[(r, c)] /= 2.0;
    }
    (k, m(12), Vector3::new(v[21], v[22], v[23]))
}

fn image(i: usize) -> Gray {
    let p = data(&format!("slam/herz-jesu-p8/images/{i:04}.jpg"));
    Gray::from_image(&image::open(&p).unwrap())
}

/// The fundamental matrix x2ᵀ F x1 = 0 of two benchmark cameras. The files'
/// R maps camera to world (its columns are the camera's axes), C is the
/// centre: a world point X is at R_iᵀ (X − C_i) in camera i.
fn fundamental(a: usize, b: usize) -> Matrix3<f64> {
    let (k1, r1, c1) = camera(a);
    let (k2, r2, c2) = camera(b);
    let r = r2.transpose() * r1;
    let t = r2.transpose() * (c1 - c2);
    let tx = Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0);
    k2.try_inverse().unwrap().transpose() * tx * r * k1.try_inverse().unwrap()
}

fn sampson(f: &Matrix3<f64>, p: (f64, f64), q: (f64, f64)) -> f64 {
    let x1 = Vector3::new(p.0, p.1, 1.0);
    let x2 = Vector3::new(q.0, q.1, 1.0);
    let fx1 = f * x1;
    let ftx2 = f.transpose() * x2;
    let e = x2.dot(&fx1);
    (e * e / (fx1.x * fx1.x + fx1.y * fx1.y + ftx2.x * ftx2.x + ftx2.y * ftx2.y)).sqrt()
}

/// A match is consistent when within this distance of its epipolar line: the
/// benchmark's cameras are accurate to well under a pixel; ORB keypoints sit
/// on a pyramid level up to 1.2⁷ coarser.
const EPIPOLAR_PX: f64 = 3.0;

#[test]
fn orb_matches_follow_the_true_epipolar_geometry() {
    let p = OrbParams::default();
    let (img0, img1) = (image(0), image(1));
    let (f0, d0) = extract(&img0, &p);
    let (f1, d1) = extract(&img1, &p);
    eprintln!("features: {} and {}", f0.len(), f1.len());
    assert!(f0.len() >= 1000 && f0.len() <= 2000, "{}", f0.len());
    let m = match_descriptors(&d0, &d1, 0.8, 64);
    let f = fundamental(0, 1);
    let mut errs: Vec<f64> = m
        .iter()
        .map(|&(i, j)| sampson(&f, (f0[i].x, f0[i].y), (f1[j].x, f1[j].y)))
        .collect();
    errs.sort_by(f64::total_cmp);
    let inliers = errs.iter().filter(|&&e| e < EPIPOLAR_PX).count();
    eprintln!(
        "{} matches, median epipolar distance {:.2} px, {} within {EPIPOLAR_PX} px",
        m.len(),
        errs[errs.len() / 2],
        inliers
    );
    assert!(m.len() >= 200);
    assert!(errs[errs.len() / 2] < 1.5);
    assert!(inliers as f64 >= 0.75 * m.len() as f64);
}

#[test]
fn orb_on_degenerate_images() {
    let p = OrbParams::default();
    let blank = Gray {
        width: 856,
        height: 480,
        data: vec![128; 856 * 480],
    };
    assert!(extract(&blank, &p).0.is_empty(), "nothing on a blank frame");
    let tiny = Gray {
        width: 1,
        height: 1,
        data: vec![0],
    };
    assert!(extract(&tiny, &p).0.is_empty());
    let empty = Gray {
        width: 0,
        height: 0,
        data: vec![],
    };
    assert!(extract(&empty, &p).0.is_empty());
    assert!(match_descriptors(&[], &[], 0.8, 64).is_empty());
}

/// The bar for consecutive Herz-Jesu pairs.
const MAX_ROTATION_DEG: f64 = 1.0;
const MAX_TRANSLATION_DEG: f64 = 2.0;

#[test]
fn relative_poses_of_consecutive_views() {
    use deixis_slam::two_view::{relative_pose, RansacParams};
    let p = OrbParams {
        features: 2000,
        ..OrbParams::default()
    };
    let feats: Vec<_> = (0..8).map(|i| extract(&image(i), &p)).collect();
    for a in 0..7 {
        let b = a + 1;
        let (k1, r1, c1) = camera(a);
        let (k2, r2, c2) = camera(b);
        let m = match_descriptors(&feats[a].1, &feats[b].1, 0.8, 64);
        let norm = |k: &Matrix3<f64>, x: f64, y: f64| {
            let v = k.try_inverse().unwrap() * Vector3::new(x, y, 1.0);
            [v.x / v.z, v.y / v.z]
        };
        let x1: Vec<[f64; 2]> = m
            .iter()
            .map(|&(i, _)| norm(&k1, feats[a].0[i].x, feats[a].0[i].y))
            .collect();
        let x2: Vec<[f64; 2]> = m
            .iter()
            .map(|&(_, j)| norm(&k2, feats[b].0[j].x, feats[b].0[j].y))
            .collect();
        let rp = relative_pose(
            &x1,
            &x2,
            &RansacParams {
                threshold: 2.0 / k1[(0, 0)],
                ..RansacParams::default()
            },
        )
        .unwrap_or_else(|| panic!("views {a}-{b}: no pose from {} matches", m.len()));
        // Truth: X2 = R2ᵀ R1 X1 + R2ᵀ (C1 − C2).
        let r_true = r2.transpose() * r1;
        let t_true = (r2.transpose() * (c1 - c2)).normalize();
        let dr = ((((r_true.transpose() * rp.rotation).trace() - 1.0) / 2.0).clamp(-1.0, 1.0))
            .acos()
            .to_degrees();
        let dt = rp.translation.dot(&t_true).clamp(-1.0, 1.0).acos().to_degrees();
        let inl = rp.inliers.iter().filter(|&&b| b).count();
        let fgt = fundamental(a, b);
        let gt_inl = m
            .iter()
            .filter(|&&(i, j)| {
                sampson(
                    &fgt,
                    (feats[a].0[i].x, feats[a].0[i].y),
                    (feats[b].0[j].x, feats[b].0[j].y),
                ) < 2.0
            })
            .count();
        eprintln!("views {a}-{b}: {} matches ({gt_inl} fit the true geometry within 2 px), {inl} inliers, rotation error {dr:.3}°, translation direction error {dt:.3}°", m.len());
        assert!(dr < MAX_ROTATION_DEG, "views {a}-{b}: rotation off by {dr}°");
        assert!(dt < MAX_TRANSLATION_DEG, "views {a}-{b}: translation off by {dt}°");
    }
}
