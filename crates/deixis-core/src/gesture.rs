//! Is the user pointing, and where do they face? From the skeletons of one
//! trial (or hold), image only, so that it serves OpenPose's and BlazePose's
//! keypoints alike.
//!
//! **Facing**, per frame, from the image order of the shoulders (and the hips
//! when the shoulders are missing): seen from behind, a person's right
//! shoulder is on the image's right; facing the camera, on its left. Where
//! the two shoulders lie closer than [`SIDE_RATIO`] of the torso's image
//! length the user stands sideways. Without a torso length the order alone
//! decides, and a face seen whole (nose and both eyes at confidence ≥
//! [`FACE_MIN_C`]) breaks a tie towards the camera; the face alone is no
//! evidence (detectors place a face on a head seen from behind). The trial's
//! facing is the majority of its frames; its confidence the share that
//! agrees.
//!
//! **Pointing**, the rule and why each threshold:
//! - An arm is *extended* in a frame when it is straight — the elbow lies
//!   within [`STRAIGHT_MAX`] of the arm's expected image length off the
//!   shoulder→wrist line (a straight arm stays straight in any projection; a
//!   bent one is off by about a third of its length) — and not hanging: a
//!   shoulder→wrist vector within [`HANG_DEG`] of the torso's downward axis
//!   and longer than [`HANG_LENGTH`] of the expected length is an arm at the
//!   side. The expected length is the calibration's arm over its torso, times
//!   the frame's torso, so it follows the user's distance.
//! - The pointing arm is extended in at least [`HOLD_SHARE`] of the frames
//!   where it can be judged (shoulder, wrist, neck and mid-hip seen) and
//!   *still*: the median distance of its wrist from its median place (relative
//!   to the shoulder) under [`STILL_MAX`] of the arm's length. A waving hand
//!   sweeps a third of it or more.
//! - The other arm is not doing the same: extended in under [`OTHER_MAX`] of
//!   the frames (both arms out, both up, a marshaller's signals), and it does
//!   not move more than a pointing arm may ([`STILL_MAX`] × 2: a second arm
//!   waving overhead is a signal, not a point).
//! - A user facing the camera has the facade behind them: they point at
//!   nothing on it.
//! - Where too little of the body is seen to tell (the torso or the arms
//!   missing in over half the frames, as when the hips are below the image),
//!   nothing is ruled out: the selector decides as it would without this.

use crate::calibration::Calibration;
use crate::skeleton::{joint, Arm, Keypoint, Skeleton};

/// Shoulders closer than this share of the torso's image length: sideways.
pub const SIDE_RATIO: f64 = 0.25;
/// A face keypoint at or above this confidence is seen.
pub const FACE_MIN_C: f64 = 0.3;
/// Elbow offset from the shoulder→wrist line, as a share of the expected
/// arm length, under which an arm is straight.
pub const STRAIGHT_MAX: f64 = 0.2;
/// Within this angle of the torso's axis, pointing down, an arm hangs (if
/// long enough).
pub const HANG_DEG: f64 = 30.0;
/// A hanging arm shows at least this share of its expected length.
pub const HANG_LENGTH: f64 = 0.6;
/// Share of the frames in which the pointing arm is extended.
pub const HOLD_SHARE: f64 = 0.6;
/// Wrist motion (median distance from its median place, relative to the
/// shoulder) under which an arm is still, as a share of the arm's length.
pub const STILL_MAX: f64 = 0.12;
/// The other arm may be extended in at most this share of the frames.
pub const OTHER_MAX: f64 = 0.5;
/// Facing the camera with at least this confidence means the facade is
/// behind the user.
pub const FACING_CAMERA_MIN: f64 = 0.6;

/// Where the user faces, as the camera sees them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Facing {
    /// Back to the camera (towards the building behind them, as in the
    /// paper's runs).
    Away,
    /// Face to the camera.
    Camera,
    /// Side on.
    Side,
    /// Not enough of the body seen.
    Unknown,
}

impl Facing {
    /// The name in decisions.
    pub fn name(self) -> &'static str {
        match self {
            Facing::Away => "away",
            Facing::Camera => "camera",
            Facing::Side => "side",
            Facing::Unknown => "unknown",
        }
    }
}

/// What the skeletons of a trial show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assessment {
    /// A pointing gesture by the rule above; `None` when too little of the
    /// body was seen to tell (the hips out of view, an arm missing in most
    /// frames): then nothing is ruled out.
    pub pointing: Option<bool>,
    /// The arm that points (or the most extended one when none does).
    pub arm: Option<Arm>,
    /// Where the user faces.
    pub facing: Facing,
    /// Share of the frames that agree with `facing`.
    pub facing_confidence: f64,
}

impl Assessment {
    /// Whether a window may be decided: pointing, and not at the camera.
    pub fn may_decide(&self) -> bool {
        self.pointing != Some(false) && !(self.facing == Facing::Camera && self.facing_confidence >= FACING_CAMERA_MIN)
    }
}

fn facing_of(s: &Skeleton) -> Facing {
    let torso = match (s.get(joint::NECK), s.get(joint::MID_HIP)) {
        (Some(n), Some(h)) => n.dist(&h),
        _ => 0.0,
    };
    let pair = |r: usize, l: usize| Some(s.get(r)?.x - s.get(l)?.x);
    let Some(dx) = pair(joint::R_SHOULDER, joint::L_SHOULDER).or_else(|| pair(joint::R_HIP, joint::L_HIP)) else {
        return Facing::Unknown;
    };
    if torso <= 0.0 {
        // Without the torso's length the shoulders' order is all there is,
        // and a face seen whole breaks a tie towards the camera.
        let face = [joint::NOSE, joint::R_EYE, joint::L_EYE]
            .iter()
            .all(|&j| s.get(j).is_some_and(|k| k.c >= FACE_MIN_C));
        return if dx < 0.0 || (dx == 0.0 && face) {
            Facing::Camera
        } else {
            Facing::Away
        };
    }
    if dx.abs() < SIDE_RATIO * torso {
        Facing::Side
    } else if dx < 0.0 {
        Facing::Camera
    } else {
        Facing::Away
    }
}

/// Per frame and arm: (extended, wrist − shoulder in units of the expected
/// arm length).
fn arm_state(s: &Skeleton, arm: Arm, ratio: f64) -> Option<(bool, [f64; 2])> {
    let [js, je, jw] = arm.joints();
    let (ks, kw) = (s.get(js)?, s.get(jw)?);
    let (n, h) = (s.get(joint::NECK)?, s.get(joint::MID_HIP)?);
    let torso = n.dist(&h);
    let len = ratio * torso;
    if len <= 0.0 || !len.is_finite() {
        return None;
    }
    let v = [kw.x - ks.x, kw.y - ks.y];
    let vl = v[0].hypot(v[1]);
    // Straight: the elbow near the shoulder→wrist line (a missing elbow
    // cannot show a bend).
    let straight = match s.get(je) {
        Some(ke) => off_line(&ks, &kw, &ke) <= STRAIGHT_MAX * len,
        None => true,
    };
    let down = [(h.x - n.x) / torso, (h.y - n.y) / torso];
    let cos = if vl > 0.0 {
        (v[0] * down[0] + v[1] * down[1]) / vl
    } else {
        0.0
    };
    let hanging = cos >= HANG_DEG.to_radians().cos() && vl >= HANG_LENGTH * len;
    Some((straight && !hanging, [v[0] / len, v[1] / len]))
}

/// Distance of `p` from the segment a–b (from a when the segment is a point).
fn off_line(a: &Keypoint, b: &Keypoint, p: &Keypoint) -> f64 {
    let (dx, dy) = (b.x - a.x, b.y - a.y);
    let l2 = dx * dx + dy * dy;
    let t = if l2 > 0.0 {
        (((p.x - a.x) * dx + (p.y - a.y) * dy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p.x - (a.x + t * dx)).hypot(p.y - (a.y + t * dy))
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mid = v.len() / 2;
    Some(*v.select_nth_unstable_by(mid, f64::total_cmp).1)
}

/// Buffers of [`assess_with`], kept between trials so that assessing
/// allocates nothing once they have grown.
#[derive(Debug, Clone, Default)]
pub struct Scratch {
    pts: Vec<[f64; 2]>,
    a: Vec<f64>,
}

/// Median distance of the points from their per-axis median.
fn spread(pts: &[[f64; 2]], buf: &mut Vec<f64>) -> Option<f64> {
    buf.clear();
    buf.extend(pts.iter().map(|p| p[0]));
    let mx = median(buf)?;
    buf.clear();
    buf.extend(pts.iter().map(|p| p[1]));
    let my = median(buf)?;
    buf.clear();
    buf.extend(pts.iter().map(|p| (p[0] - mx).hypot(p[1] - my)));
    median(buf)
}

/// The arm's image length over the torso's in the calibration.
fn arm_ratio(cal: &Calibration, arm: Arm) -> f64 {
    let [s, e, w] = arm.joints();
    let t = cal.d18_px();
    if t > 0.0 {
        (cal.d_px(s, e) + cal.d_px(e, w)) / t
    } else {
        0.0
    }
}

/// Whether `arm` is extended in one frame (straight and not hanging, by the
/// rule above, with the calibration's arm-to-torso ratio); `None` when the
/// frame does not show enough of the arm and torso to tell. A live stream
/// uses it to find where a hold ends.
pub fn arm_extended(s: &Skeleton, cal: &Calibration, arm: Arm) -> Option<bool> {
    arm_state(s, arm, arm_ratio(cal, arm)).map(|(e, _)| e)
}

/// An arm raised above the head, straight up (within [`HANG_DEG`] of the
/// torso's upward axis) and shown at least [`HANG_LENGTH`] of its expected
/// length: a hand held up, not a point (an arm pointing ahead, even at a
/// high window, is foreshortened in the image). `None` when the frame does
/// not show enough to tell. A live stream takes it as the confirm gesture.
pub fn arm_raised(s: &Skeleton, cal: &Calibration, arm: Arm) -> Option<bool> {
    let [js, _, jw] = arm.joints();
    let (ks, kw) = (s.get(js)?, s.get(jw)?);
    let (n, h) = (s.get(joint::NECK)?, s.get(joint::MID_HIP)?);
    let torso = n.dist(&h);
    let len = arm_ratio(cal, arm) * torso;
    if len <= 0.0 || !len.is_finite() {
        return None;
    }
    let v = [kw.x - ks.x, kw.y - ks.y];
    let vl = v[0].hypot(v[1]);
    if vl <= 0.0 {
        return Some(false);
    }
    let up = [(n.x - h.x) / torso, (n.y - h.y) / torso];
    let cos = (v[0] * up[0] + v[1] * up[1]) / vl;
    Some(cos >= HANG_DEG.to_radians().cos() && vl >= HANG_LENGTH * len)
}

/// Assesses the user's skeletons of one trial.
pub fn assess(frames: &[Skeleton], cal: &Calibration) -> Assessment {
    assess_with(frames, cal, &mut Scratch::default())
}

/// [`assess`] with the caller's buffers.
pub fn assess_with(frames: &[Skeleton], cal: &Calibration, scratch: &mut Scratch) -> Assessment {
    let mut votes = [0usize; 4];
    for s in frames {
        let i = match facing_of(s) {
            Facing::Away => 0,
            Facing::Camera => 1,
            Facing::Side => 2,
            Facing::Unknown => 3,
        };
        votes[i] += 1;
    }
    let known = votes[0] + votes[1] + votes[2];
    let (facing, facing_confidence) = if known == 0 {
        (Facing::Unknown, 0.0)
    } else {
        let best = (0..3).max_by_key(|&i| (votes[i], usize::from(i == 0))).unwrap_or(0);
        (
            [Facing::Away, Facing::Camera, Facing::Side][best],
            votes[best] as f64 / known as f64,
        )
    };
    // Per arm: share of frames extended, wrist places, motion.
    let mut stats = |arm: Arm| {
        let ratio = arm_ratio(cal, arm);
        let mut seen = 0usize;
        let mut ext = 0usize;
        scratch.pts.clear();
        for s in frames {
            if let Some((e, p)) = arm_state(s, arm, ratio) {
                seen += 1;
                ext += usize::from(e);
                scratch.pts.push(p);
            }
        }
        // Of the frames where the arm could be judged.
        let share = if seen == 0 { 0.0 } else { ext as f64 / seen as f64 };
        (
            share,
            spread(&scratch.pts, &mut scratch.a).unwrap_or(f64::INFINITY),
            seen,
        )
    };
    let r = stats(Arm::Right);
    let l = stats(Arm::Left);
    let (arm, this, other) = if r.0 >= l.0 {
        (Arm::Right, r, l)
    } else {
        (Arm::Left, l, r)
    };
    // Too little seen to tell: neither arm assessed in half the frames.
    let judged = 2 * this.2.max(other.2) >= frames.len() && this.2 > 0;
    let rule = this.0 >= HOLD_SHARE
        && this.1 <= STILL_MAX
        && other.0 < OTHER_MAX
        && (other.2 == 0 || other.1 <= 2.0 * STILL_MAX);
    let pointing = judged.then_some(rule);
    Assessment {
        pointing,
        arm: (this.2 > 0).then_some(arm),
        facing,
        facing_confidence,
    }
}
