//! The eight-point essential matrix and the relative pose on exact synthetic
//! correspondences: recovered to rounding error.
#![allow(clippy::unwrap_used)]

use deixis_slam::two_view::{essential_8pt, relative_pose, sampson, RansacParams};
use nalgebra::{Rotation3, Vector3};

#[test]
fn exact_on_synthetic_points() {
    let r = Rotation3::from_euler_angles(0.05, 0.2, -0.03).into_inner();
    let t = Vector3::new(1.0, 0.1, 0.2).normalize();
    let (mut x1, mut x2) = (Vec::new(), Vec::new());
    for i in 0..200 {
        let a = i as f64;
        let p = Vector3::new(
            (a * 0.37).sin() * 2.0,
            (a * 0.71).cos() * 1.5,
            6.0 + (a * 0.13).sin() * 2.0,
        );
        let q = r * p + t;
        x1.push([p.x / p.z, p.y / p.z]);
        x2.push([q.x / q.z, q.y / q.z]);
    }
    for n in [8usize, 16, 200] {
        let idx: Vec<usize> = (0..n).collect();
        let e = essential_8pt(&x1, &x2, &idx).unwrap();
        let worst = (0..200).map(|i| sampson(&e, x1[i], x2[i])).fold(0.0, f64::max);
        assert!(worst < 1e-9, "n {n}: {worst}");
    }
    // With a fifth of the matches shuffled, RANSAC and the refinement still
    // recover the motion.
    let mut y2 = x2.clone();
    for i in (0..200).step_by(5) {
        y2[i] = x2[(i * 7 + 3) % 200];
    }
    let rp = relative_pose(&x1, &y2, &RansacParams::default()).unwrap();
    assert!((rp.rotation - r).norm() < 1e-6);
    assert!((rp.translation - t).norm() < 1e-6);
    assert!(rp.inliers.iter().filter(|&&b| b).count() >= 160);
}
