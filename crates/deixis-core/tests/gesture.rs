//! Gesture recognition on hand-made skeletons: the facing from the image
//! order of the shoulders, and the pointing rule (one arm straight, out and
//! still; the other at rest).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::gesture::{assess, Facing};
use deixis_core::skeleton::{joint, Arm, Keypoint, Skeleton};

fn k(x: f64, y: f64) -> Option<Keypoint> {
    Some(Keypoint { x, y, c: 0.9 })
}

/// A user seen from behind (right shoulder on the image's right), torso
/// 100 px, arms as given: (elbow, wrist) of the right and the left arm.
fn user(right: ([f64; 2], [f64; 2]), left: ([f64; 2], [f64; 2]), from_behind: bool) -> Skeleton {
    let mut s = Skeleton::default();
    let side = if from_behind { 1.0 } else { -1.0 };
    s.joints[joint::NECK] = k(400.0, 200.0);
    s.joints[joint::MID_HIP] = k(400.0, 300.0);
    s.joints[joint::R_SHOULDER] = k(400.0 + 30.0 * side, 200.0);
    s.joints[joint::L_SHOULDER] = k(400.0 - 30.0 * side, 200.0);
    s.joints[joint::R_HIP] = k(400.0 + 15.0 * side, 300.0);
    s.joints[joint::L_HIP] = k(400.0 - 15.0 * side, 300.0);
    let (sr, sl) = (
        s.joints[joint::R_SHOULDER].unwrap(),
        s.joints[joint::L_SHOULDER].unwrap(),
    );
    s.joints[joint::R_ELBOW] = k(sr.x + right.0[0], sr.y + right.0[1]);
    s.joints[joint::R_WRIST] = k(sr.x + right.1[0], sr.y + right.1[1]);
    s.joints[joint::L_ELBOW] = k(sl.x + left.0[0], sl.y + left.0[1]);
    s.joints[joint::L_WRIST] = k(sl.x + left.1[0], sl.y + left.1[1]);
    s
}

/// Arm length about 1.3 torsos (the general model's proportions).
const HANG_R: ([f64; 2], [f64; 2]) = ([5.0, 60.0], [8.0, 125.0]);
const HANG_L: ([f64; 2], [f64; 2]) = ([-5.0, 60.0], [-8.0, 125.0]);

fn cal() -> Calibration {
    Calibration::general(&Camera::BEBOP2, None)
}

#[test]
fn a_straight_still_arm_out_is_pointing_and_the_facing_is_away() {
    // Up and out to the right, foreshortened (pointing ahead and up).
    let arm = ([20.0, -20.0], [40.0, -40.0]);
    let frames: Vec<Skeleton> = (0..40).map(|_| user(arm, HANG_L, true)).collect();
    let a = assess(&frames, &cal());
    assert_eq!(a.pointing, Some(true), "{a:?}");
    assert_eq!(a.arm, Some(Arm::Right));
    assert_eq!(a.facing, Facing::Away);
    assert_eq!(a.facing_confidence, 1.0);
    assert!(a.may_decide());
}

#[test]
fn hanging_arms_waving_both_out_and_a_bent_arm_are_not_pointing() {
    let idle: Vec<Skeleton> = (0..40).map(|_| user(HANG_R, HANG_L, true)).collect();
    assert_eq!(assess(&idle, &cal()).pointing, Some(false));
    // The forearm swept side to side over the raised upper arm.
    let wave: Vec<Skeleton> = (0..40)
        .map(|i| {
            let th = 0.6 * (i as f64 * 0.6).sin();
            let e = [45.0, -45.0];
            let w = [e[0] + 60.0 * th.sin(), e[1] - 60.0 * th.cos()];
            user((e, w), HANG_L, true)
        })
        .collect();
    assert_eq!(assess(&wave, &cal()).pointing, Some(false));
    let out = ([60.0, 0.0], [125.0, 0.0]);
    let both: Vec<Skeleton> = (0..40)
        .map(|_| user(out, ([-60.0, 0.0], [-125.0, 0.0]), true))
        .collect();
    assert_eq!(assess(&both, &cal()).pointing, Some(false), "both arms out");
    // A phone call: the elbow far off the shoulder→wrist line.
    let phone: Vec<Skeleton> = (0..40)
        .map(|_| user(([20.0, 55.0], [-10.0, -20.0]), HANG_L, true))
        .collect();
    assert_eq!(assess(&phone, &cal()).pointing, Some(false), "bent arm");
}

#[test]
fn pointing_at_the_camera_decides_nothing() {
    let arm = ([-20.0, -20.0], [-40.0, -40.0]);
    let frames: Vec<Skeleton> = (0..40).map(|_| user(arm, HANG_L, false)).collect();
    let a = assess(&frames, &cal());
    assert_eq!(a.facing, Facing::Camera);
    assert_eq!(a.pointing, Some(true));
    assert!(!a.may_decide(), "the facade is behind a user who faces the camera");
    // Side on: the shoulders one behind the other.
    let mut side = user(HANG_R, HANG_L, true);
    side.joints[joint::R_SHOULDER] = k(405.0, 200.0);
    side.joints[joint::L_SHOULDER] = k(398.0, 200.0);
    assert_eq!(assess(&[side], &cal()).facing, Facing::Side);
    assert_eq!(assess(&[], &cal()).facing, Facing::Unknown);
}
