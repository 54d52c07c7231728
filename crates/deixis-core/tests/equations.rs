//! Every equation of the seed paper that the selectors implement, checked on
//! numbers worked out by hand in the comments.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::log::{MapPoint, WindowBox};
use deixis_core::select::{paper2d, paper3d, FrameInput};
use deixis_core::skeleton::{pointing_arm, Arm, Keypoint, Skeleton};

/// Tolerance of hand-worked figures (rounded to 1e-9 in the comments).
const EPS: f64 = 1e-9;

fn skel(points: &[(usize, f64, f64)]) -> Skeleton {
    let mut s = Skeleton::default();
    for &(j, x, y) in points {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    s
}

fn wbox(x1: f64, y1: f64, x2: f64, y2: f64, id: &str) -> WindowBox {
    WindowBox {
        x1,
        y1,
        x2,
        y2,
        score: None,
        id: Some(id.into()),
    }
}

const CAM: Camera = Camera {
    width: 800,
    height: 600,
    fx: 500.0,
    fy: 500.0,
    cx: 400.0,
    cy: 300.0,
};

/// Calibration: neck (100,100), mid-hip (100,200) → d_f18 = 100 px at
/// D_f = 3 m; right shoulder at (60,100): d_f12 = 40; elbow (0,100):
/// d_f23 = 60; wrist (-50,100): d_f34 = 50. t_real = 0.5 m.
fn calibration() -> Calibration {
    Calibration {
        distance_m: 3.0,
        torso_m: 0.5,
        height_m: 1.75,
        keypoints: skel(&[
            (1, 100.0, 100.0),
            (8, 100.0, 200.0),
            (2, 60.0, 100.0),
            (3, 0.0, 100.0),
            (4, -50.0, 100.0),
            (5, 140.0, 100.0),
            (6, 200.0, 100.0),
            (7, 250.0, 100.0),
        ]),
    }
}

#[test]
fn eq19_fov() {
    // FOV_x = 2·atan(800 / (2·500)) = 2·0.674740942 = 1.349481884 rad.
    assert!((CAM.fov_x_rad() - 1.349_481_884_4).abs() < 1e-9);
}

#[test]
fn pointing_arm_rule() {
    // Torso neck (0,0) → hip (0,100) points down. Right arm hangs: shoulder
    // (-20,0) → wrist (-20,60) is parallel to the torso, angle 0. Left arm:
    // shoulder (20,0) → wrist (80,0), angle 90°. The left arm points.
    let s = skel(&[
        (1, 0.0, 0.0),
        (8, 0.0, 100.0),
        (2, -20.0, 0.0),
        (3, -20.0, 30.0),
        (4, -20.0, 60.0),
        (5, 20.0, 0.0),
        (6, 50.0, 0.0),
        (7, 80.0, 0.0),
    ]);
    assert_eq!(pointing_arm(&s), Some(Arm::Left));
    // Mirror both arms to equal angles: the tie goes to the right arm.
    let t = skel(&[
        (1, 0.0, 0.0),
        (8, 0.0, 100.0),
        (2, -20.0, 0.0),
        (3, -50.0, 0.0),
        (4, -80.0, 0.0),
        (5, 20.0, 0.0),
        (6, 50.0, 0.0),
        (7, 80.0, 0.0),
    ]);
    assert_eq!(pointing_arm(&t), Some(Arm::Right));
    // Without a mid-hip no arm is usable.
    let u = skel(&[(1, 0.0, 0.0), (2, -20.0, 0.0), (3, -50.0, 0.0), (4, -80.0, 0.0)]);
    assert_eq!(pointing_arm(&u), None);
}

#[test]
fn eq1_paper2d_line_crossing() {
    // Elbow (100,100), wrist (110,90): Eq. 1 slope (100−90)/(100−110) = −1,
    // the line y = −(x − 100) + 100 = 200 − x, running up and right.
    // Box A [150,30]-[190,70] contains (170,30): crossed; centre (170,50) is
    // |(−1)·170 − 50 + 200|/√2 = 20/√2 = 14.142 px from the line.
    // Box B [200,−20]-[260,20] is crossed at (200,0) … (220,−20)… clipped to
    // the image at y ≥ 0 it still holds (200,0); centre (230,0) is
    // |−230 − 0 + 200|/√2 = 21.213 px away. Box C [0,150]-[50,190] lies
    // behind the elbow (t < 0): not crossed. A wins.
    let user = skel(&[
        (1, 300.0, 100.0),
        (8, 300.0, 200.0),
        (2, 150.0, 100.0),
        (3, 100.0, 100.0),
        (4, 110.0, 90.0),
        (5, 320.0, 100.0),
        (6, 320.0, 130.0),
        (7, 320.0, 160.0),
    ]);
    let cal = calibration();
    let windows = [
        wbox(200.0, -20.0, 260.0, 20.0, "B"),
        wbox(150.0, 30.0, 190.0, 70.0, "A"),
        wbox(0.0, 150.0, 50.0, 190.0, "C"),
    ];
    let input = FrameInput {
        camera: &CAM,
        calibration: &cal,
        user: &user,
        windows: &windows,
        map_points: &[],
    };
    let e = paper2d::select(&input).unwrap();
    assert_eq!(e.window, Some(1));
    assert_eq!(e.target_px, None);
    // Only C: nothing crossed, none.
    let only_c = [wbox(0.0, 150.0, 50.0, 190.0, "C")];
    let input = FrameInput {
        windows: &only_c,
        ..input
    };
    assert_eq!(paper2d::select(&input).unwrap().window, None);
}

/// The current frame: neck (400,300), mid-hip (400,350): d_c18 = 50, so
/// D_c = 3·100/50 = 6 m (Eq. 3), ratio = 0.5. Right shoulder (380,300):
/// d_c12 = 20; elbow (360,300): d_c23 = 20; wrist (350,300): d_c34 = 10.
fn frame_user() -> Skeleton {
    skel(&[
        (1, 400.0, 300.0),
        (8, 400.0, 350.0),
        (2, 380.0, 300.0),
        (3, 360.0, 300.0),
        (4, 350.0, 300.0),
        (5, 420.0, 300.0),
        (6, 420.0, 320.0),
        (7, 420.0, 340.0),
    ])
}

#[test]
fn eq3_eq11_eq12_14_depth_chain() {
    let cal = calibration();
    let u = frame_user();
    // Eq. 11: P1z = D_c·d_f18/t_real = 6·100/0.5 = 1200.
    // Eq. 12: expected d_c12 = d_f12·ratio = 40·0.5 = 20 = observed → +0: P2z = 1200.
    // Eq. 13: expected 60·0.5 = 30, observed 20 → +√(900−400) = √500 = 22.360679775.
    // Eq. 14: expected 50·0.5 = 25, observed 10 → +√(625−100) = √525 = 22.912878475.
    let z = paper3d::depth_chain(&u, &cal.keypoints, Arm::Right, 6.0, 100.0, 0.5, 0.5).unwrap();
    assert!((z[0] - 1200.0).abs() < EPS);
    assert!((z[1] - 1200.0).abs() < EPS);
    assert!((z[2] - (1200.0 + 500f64.sqrt())).abs() < EPS);
    assert!((z[3] - (1200.0 + 500f64.sqrt() + 525f64.sqrt())).abs() < EPS);
}

#[test]
fn eq12_negative_radicand_counts_as_zero() {
    // Shoulder observed 30 px from the neck but expected 20: 400 − 900 < 0 → +0.
    let cal = calibration();
    let mut u = frame_user();
    u.joints[2] = Some(Keypoint {
        x: 370.0,
        y: 300.0,
        c: 0.9,
    });
    let z = paper3d::depth_chain(&u, &cal.keypoints, Arm::Right, 6.0, 100.0, 0.5, 0.5).unwrap();
    assert_eq!(z[1], z[0]);
}

#[test]
fn eq15_eq20_eq21_target() {
    let cal = calibration();
    let u = frame_user();
    // Map points: two on the user (inside the keypoint box [350,300]-[420,350]),
    // depths 2 and 4 → mean 3, s = D_c/3 = 2. Two in the window box, depths 9
    // and 11 → mean 10, B_c = 2·10 = 20 m.
    // b_c = 20·100/0.5 = 4000 px; α = 6/20 = 0.3 (Eq. 20).
    // P3z = 1222.360679775, P4z = 1245.273558250, so
    // k = 0.3·(4000 − 1222.360679775)/(1245.273558250 − 1222.360679775) (Eq. 15)
    //   = 833.291796068 / 22.912878475 = 36.367835538.
    // T_P = (360 + k·(350 − 360), 300 + k·0) = (−3.678355378, 300) (Eq. 21).
    let windows = [
        wbox(-10.0, 250.0, 30.0, 350.0, "w1"),
        wbox(500.0, 500.0, 600.0, 590.0, "w2"),
    ];
    let map = [
        MapPoint {
            u: 380.0,
            v: 320.0,
            depth: 2.0,
        },
        MapPoint {
            u: 410.0,
            v: 330.0,
            depth: 4.0,
        },
        MapPoint {
            u: 0.0,
            v: 300.0,
            depth: 9.0,
        },
        MapPoint {
            u: 550.0,
            v: 550.0,
            depth: 11.0,
        },
        MapPoint {
            u: 700.0,
            v: 100.0,
            depth: 100.0,
        }, // in neither region
    ];
    let input = FrameInput {
        camera: &CAM,
        calibration: &cal,
        user: &u,
        windows: &windows,
        map_points: &map,
    };
    let t = paper3d::trace(&input).unwrap();
    assert!((t.d_c - 6.0).abs() < EPS);
    assert!((t.scale - 2.0).abs() < EPS);
    assert!((t.b_c_m - 20.0).abs() < EPS);
    assert!((t.b_c_px - 4000.0).abs() < EPS);
    assert!((t.alpha - 0.3).abs() < EPS);
    let k = 0.3 * (4000.0 - 1200.0 - 500f64.sqrt()) / 525f64.sqrt();
    assert!((k - 36.367_835_538).abs() < 1e-9);
    assert!((t.target_px[0] - (360.0 - 10.0 * k)).abs() < EPS);
    assert!((t.target_px[1] - 300.0).abs() < EPS);
    // T_P = (−3.678, 300) lies in w1 = [−10, 30] × [250, 350].
    let e = paper3d::select(&input).unwrap();
    assert_eq!(e.window, Some(0));
}

#[test]
fn paper3d_needs_map_points_in_both_regions() {
    let cal = calibration();
    let u = frame_user();
    let windows = [wbox(0.0, 0.0, 50.0, 50.0, "w1")];
    let map = [MapPoint {
        u: 380.0,
        v: 320.0,
        depth: 2.0,
    }];
    let input = FrameInput {
        camera: &CAM,
        calibration: &cal,
        user: &u,
        windows: &windows,
        map_points: &map,
    };
    assert!(paper3d::select(&input).is_none());
}

#[test]
fn paper3d_equal_depths_give_no_estimate() {
    // Every arm segment at its expected length: all depths equal, P4z = P3z.
    let cal = calibration();
    let u = skel(&[
        (1, 400.0, 300.0),
        (8, 400.0, 350.0),
        (2, 380.0, 300.0),
        (3, 350.0, 300.0),
        (4, 325.0, 300.0),
        (5, 420.0, 300.0),
        (6, 420.0, 320.0),
        (7, 420.0, 340.0),
    ]);
    let windows = [wbox(0.0, 0.0, 50.0, 50.0, "w1")];
    let map = [
        MapPoint {
            u: 380.0,
            v: 320.0,
            depth: 2.0,
        },
        MapPoint {
            u: 10.0,
            v: 10.0,
            depth: 9.0,
        },
    ];
    let input = FrameInput {
        camera: &CAM,
        calibration: &cal,
        user: &u,
        windows: &windows,
        map_points: &map,
    };
    assert!(paper3d::select(&input).is_none());
}
