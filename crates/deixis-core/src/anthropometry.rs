//! Average adult body proportions, used by the paper's "general model" (a
//! calibration built without the calibration step) and by the simulator's
//! human.
//!
//! Segment lengths and joint heights are fractions of stature H from Drillis &
//! Contini (1966), "Body segment parameters", Report 1166-03, New York
//! University, as tabulated in D. A. Winter, *Biomechanics and Motor Control of
//! Human Movement*, 4th ed., Wiley 2009, Fig. 4.1. Face points (nose, ears) are
//! not in that figure and are placed between the eye (0.936 H) and chin
//! (0.870 H) heights it gives.

use crate::skeleton::{joint, JOINTS};

/// Stature used when the user's height is unknown: 1.70 m, a round figure
/// between the mean adult male (≈ 1.76 m) and female (≈ 1.63 m) statures of
/// high-income countries (NCD Risk Factor Collaboration, "A century of trends
/// in adult human height", eLife 5:e13410, 2016).
pub const DEFAULT_HEIGHT_M: f64 = 1.70;

/// Shoulder (acromion) height / H.
pub const SHOULDER_HEIGHT: f64 = 0.818;
/// Biacromial (shoulder) width / H.
pub const SHOULDER_WIDTH: f64 = 0.259;
/// Upper arm (shoulder–elbow) / H.
pub const UPPER_ARM: f64 = 0.186;
/// Forearm (elbow–wrist) / H.
pub const FOREARM: f64 = 0.146;
/// Hip joint (greater trochanter) height / H.
pub const HIP_HEIGHT: f64 = 0.530;
/// Hip width / H.
pub const HIP_WIDTH: f64 = 0.191;
/// Knee height / H.
pub const KNEE_HEIGHT: f64 = 0.285;
/// Ankle height / H.
pub const ANKLE_HEIGHT: f64 = 0.039;
/// Foot length / H.
pub const FOOT_LENGTH: f64 = 0.152;
/// Eye height / H.
pub const EYE_HEIGHT: f64 = 0.936;
/// Chin height / H.
pub const CHIN_HEIGHT: f64 = 0.870;

/// Depth of the body's surface in front of (or behind) the joint centres, /H:
/// half the adult chest depth (about 0.12 H, 0.20–0.24 m). What a camera's
/// features lie on is the surface, not the joints.
pub const SURFACE_OFFSET: f64 = 0.06;

/// Torso length (BODY_25 neck, the shoulder midpoint, to mid-hip) / H.
pub const TORSO: f64 = SHOULDER_HEIGHT - HIP_HEIGHT;

/// How one person departs from the average proportions: a factor on each
/// segment (1 = average). Adults' segment lengths vary by about 4–5% (one
/// standard deviation) around the stature-scaled mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Proportions {
    /// Torso (shoulder to hip height).
    pub torso: f64,
    /// Shoulder width.
    pub shoulders: f64,
    /// Upper arm.
    pub upper_arm: f64,
    /// Forearm.
    pub forearm: f64,
}

impl Proportions {
    /// The average person.
    pub const AVERAGE: Proportions = Proportions {
        torso: 1.0,
        shoulders: 1.0,
        upper_arm: 1.0,
        forearm: 1.0,
    };
}

/// Joint positions of a standing person of stature `height_m`, in the body
/// frame: origin on the ground between the feet, x to the person's right, y
/// forward (where the person faces), z up; metres. The arms are left out
/// (wrists, elbows at the shoulder) and are placed by the caller.
pub fn standing_body(height_m: f64) -> [[f64; 3]; JOINTS] {
    standing_body_with(height_m, &Proportions::AVERAGE)
}

/// [`standing_body`] for a person of the given proportions.
pub fn standing_body_with(height_m: f64, p: &Proportions) -> [[f64; 3]; JOINTS] {
    let h = height_m;
    let mut j = [[0.0; 3]; JOINTS];
    let sh = SHOULDER_HEIGHT * h;
    let sw = SHOULDER_WIDTH * h / 2.0 * p.shoulders;
    let hip = sh - TORSO * h * p.torso;
    let hw = HIP_WIDTH * h / 2.0;
    let knee = KNEE_HEIGHT * h;
    let ankle = ANKLE_HEIGHT * h;
    let foot = FOOT_LENGTH * h;
    let eye = EYE_HEIGHT * h;
    j[joint::NOSE] = [0.0, 0.045 * h, 0.5 * (eye + CHIN_HEIGHT * h)];
    j[joint::NECK] = [0.0, 0.0, sh];
    j[joint::R_SHOULDER] = [sw, 0.0, sh];
    j[joint::L_SHOULDER] = [-sw, 0.0, sh];
    j[joint::MID_HIP] = [0.0, 0.0, hip];
    j[9] = [hw, 0.0, hip];
    j[10] = [hw, 0.0, knee];
    j[11] = [hw, 0.0, ankle];
    j[12] = [-hw, 0.0, hip];
    j[13] = [-hw, 0.0, knee];
    j[14] = [-hw, 0.0, ankle];
    j[joint::R_EYE] = [0.032 * h, 0.035 * h, eye];
    j[joint::L_EYE] = [-0.032 * h, 0.035 * h, eye];
    j[17] = [0.045 * h, 0.0, 0.5 * (eye + CHIN_HEIGHT * h)];
    j[18] = [-0.045 * h, 0.0, 0.5 * (eye + CHIN_HEIGHT * h)];
    // Feet: big toe, small toe, heel (left 19–21, right 22–24).
    j[19] = [-hw + 0.01 * h, 0.75 * foot, 0.0];
    j[20] = [-hw - 0.03 * h, 0.65 * foot, 0.0];
    j[21] = [-hw, -0.25 * foot, 0.0];
    j[22] = [hw - 0.01 * h, 0.75 * foot, 0.0];
    j[23] = [hw + 0.03 * h, 0.65 * foot, 0.0];
    j[24] = [hw, -0.25 * foot, 0.0];
    // Arms start at the shoulders; callers pose them.
    j[joint::R_ELBOW] = j[joint::R_SHOULDER];
    j[joint::R_WRIST] = j[joint::R_SHOULDER];
    j[joint::L_ELBOW] = j[joint::L_SHOULDER];
    j[joint::L_WRIST] = j[joint::L_SHOULDER];
    j
}

/// Places an arm straight from its shoulder along unit direction `dir` (body
/// or world frame, whichever the joints are in).
pub fn pose_arm(joints: &mut [[f64; 3]; JOINTS], right: bool, dir: [f64; 3], height_m: f64) {
    pose_arm_with(joints, right, dir, height_m, &Proportions::AVERAGE);
}

/// [`pose_arm`] for a person of the given proportions.
pub fn pose_arm_with(joints: &mut [[f64; 3]; JOINTS], right: bool, dir: [f64; 3], height_m: f64, p: &Proportions) {
    let (s, e, w) = if right {
        (joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST)
    } else {
        (joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST)
    };
    let sh = joints[s];
    let up = UPPER_ARM * height_m * p.upper_arm;
    let fo = FOREARM * height_m * p.forearm;
    joints[e] = [sh[0] + up * dir[0], sh[1] + up * dir[1], sh[2] + up * dir[2]];
    joints[w] = [
        sh[0] + (up + fo) * dir[0],
        sh[1] + (up + fo) * dir[1],
        sh[2] + (up + fo) * dir[2],
    ];
}

/// The T-pose: both arms straight out to the sides, in the frontal plane.
pub fn t_pose(height_m: f64) -> [[f64; 3]; JOINTS] {
    let mut j = standing_body(height_m);
    pose_arm(&mut j, true, [1.0, 0.0, 0.0], height_m);
    pose_arm(&mut j, false, [-1.0, 0.0, 0.0], height_m);
    j
}
