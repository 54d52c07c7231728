//! Sim(3) alignment and ATE: exact recovery of a known similarity, and the
//! real ORB-SLAM monocular run of TUM fr1/xyz against its ground truth.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_slam::trajectory::{align_and_ate, associate, parse_tum, path_length, umeyama, write_tum, Pose};
use nalgebra::{Rotation3, Vector3};
use proptest::prelude::*;
use std::path::PathBuf;

fn data(rel: &str) -> PathBuf {
    deixis_core::testdata::path(rel)
}

proptest! {
    #[test]
    fn umeyama_recovers_a_similarity(roll in -3.0..3.0f64, pitch in -1.5..1.5f64, yaw in -3.0..3.0f64, s in 0.05..20.0f64, tx in -10.0..10.0f64, n in 4usize..40) {
        let r = Rotation3::from_euler_angles(roll, pitch, yaw);
        let t = Vector3::new(tx, -2.0 * tx, 0.5);
        let src: Vec<[f64; 3]> = (0..n).map(|i| { let a = i as f64; [a.sin() * 2.0, (0.7 * a).cos(), 0.1 * a] }).collect();
        let dst: Vec<[f64; 3]> = src.iter().map(|p| { let q = r * Vector3::new(p[0], p[1], p[2]) * s + t; [q.x, q.y, q.z] }).collect();
        let a = umeyama(&src, &dst).unwrap();
        prop_assert!((a.scale - s).abs() < 1e-6 * s);
        prop_assert!((a.rotation - r.matrix()).norm() < 1e-6);
        for (p, q) in src.iter().zip(&dst) {
            let m = a.apply(*p);
            prop_assert!((m[0] - q[0]).abs() < 1e-6 * (1.0 + s) && (m[2] - q[2]).abs() < 1e-6 * (1.0 + s));
        }
    }

    #[test]
    fn tum_parser_never_panics(text in "[0-9 .e#\\-\\n]{0,200}") {
        let _ = parse_tum(&text, "x");
    }
}

#[test]
fn degenerate_inputs() {
    assert!(umeyama(&[[0.0; 3]; 2], &[[0.0; 3]; 2]).is_none());
    let line: Vec<[f64; 3]> = (0..5).map(|i| [i as f64, 0.0, 0.0]).collect();
    assert!(umeyama(&line, &line).is_none(), "collinear points fix no rotation");
    assert!(parse_tum("1 2 3\n", "f")
        .unwrap_err()
        .to_string()
        .contains("found 3 fields"));
    assert!(parse_tum("0 0 0 0 0 0 0 2\n", "f")
        .unwrap_err()
        .to_string()
        .contains("unit length"));
    assert!(parse_tum("1 0 0 0 0 0 0 1\n0 0 0 0 0 0 0 1\n", "f")
        .unwrap_err()
        .to_string()
        .contains("decrease"));
}

#[test]
fn round_trip() {
    let p = vec![Pose {
        t: 1.5,
        position: [1.0, -2.0, 0.25],
        rotation: [0.0, 0.0, 0.0, 1.0],
    }];
    assert_eq!(parse_tum(&write_tum(&p), "x").unwrap(), p);
}

/// ORB-SLAM's keyframes on fr1/xyz after Sim(3) alignment: the TUM
/// benchmark's published monocular ORB-SLAM ATE on fr1/xyz is about 1 cm
/// (Mur-Artal et al. 2015, Table 3: 0.90 cm); the tolerance allows our
/// association (20 ms) to pair slightly different poses.
const FR1_XYZ_ATE_MAX_M: f64 = 0.02;

#[test]
fn orbslam_fr1_xyz_against_ground_truth() {
    let est = parse_tum(
        &std::fs::read_to_string(data("slam/trajectories/freiburg1_xyz-ORB_kf_mono.txt")).unwrap(),
        "est",
    )
    .unwrap();
    let gt = parse_tum(
        &std::fs::read_to_string(data("slam/trajectories/freiburg1_xyz-groundtruth.txt")).unwrap(),
        "gt",
    )
    .unwrap();
    assert_eq!(est.len(), 32);
    assert_eq!(gt.len(), 3000);
    let pairs = associate(&est, &gt, 0.02);
    assert_eq!(
        pairs.len(),
        est.len(),
        "every keyframe has a ground-truth pose within 20 ms"
    );
    let r = align_and_ate(&est, &gt, 0.02).unwrap();
    eprintln!(
        "fr1/xyz: ATE RMSE {:.4} m, mean {:.4}, max {:.4}, scale {:.4}, {} pairs, gt path {:.2} m",
        r.rmse_m,
        r.mean_m,
        r.max_m,
        r.scale,
        r.pairs,
        path_length(&gt)
    );
    assert!(r.rmse_m < FR1_XYZ_ATE_MAX_M, "ATE {}", r.rmse_m);
    // Without alignment the error is metres: the monocular map has no scale.
    assert!(r.scale > 0.1 && r.scale < 10.0);
}
