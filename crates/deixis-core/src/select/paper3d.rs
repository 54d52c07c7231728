//! The seed paper's 3D selector, exactly as `spec/paper-methods.md` pins it
//! (sections "Depth estimation using calibration" and "3D target estimation").
//! It keeps the paper's faults on purpose: Eq. 15 moves T_P from the elbow's
//! image position without the perspective shift, and the depth chain mixes
//! pixel scales taken at D_f and D_c.

use super::{box_containing, FrameEstimate, FrameInput, TrialDecision, TrialEnd, TrialFrame, TrialState};
use crate::select::fused::median;
use crate::skeleton::{joint, pointing_arm, Arm, Skeleton};

/// Intermediate quantities of one frame, for tests and reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paper3dTrace {
    /// D_c, metres (Eq. 3).
    pub d_c: f64,
    /// Depths P1z, shoulder, elbow, wrist, in the paper's pixel units (Eqs. 11–14).
    pub z: [f64; 4],
    /// SLAM scale s.
    pub scale: f64,
    /// B_c, metres.
    pub b_c_m: f64,
    /// b_c in pixel units.
    pub b_c_px: f64,
    /// α (Eq. 20).
    pub alpha: f64,
    /// T_P (Eq. 21).
    pub target_px: [f64; 2],
}

/// Joint depths by Eqs. 11–14: `P1z = D_c·d_f18/t_real`, then each joint of
/// the chain adds `sqrt(max(0, (d_f·ratio)² − d_c²))`.
pub fn depth_chain(
    user: &Skeleton,
    f: &Skeleton,
    arm: Arm,
    d_c: f64,
    d_f18: f64,
    ratio: f64,
    t_real: f64,
) -> Option<[f64; 4]> {
    let [s, e, w] = arm.joints();
    let chain = [joint::NECK, s, e, w];
    let mut z = [0.0; 4];
    z[0] = d_c * d_f18 / t_real; // Eq. 11
    for i in 1..4 {
        let (a, b) = (chain[i - 1], chain[i]);
        let df = f.get(a)?.dist(&f.get(b)?);
        let dc = user.get(a)?.dist(&user.get(b)?);
        let expected = df * ratio; // Eqs. 5–7
        z[i] = z[i - 1] + (expected * expected - dc * dc).max(0.0).sqrt(); // Eqs. 12–14
    }
    Some(z)
}

/// One frame of `paper-3d` with its trace. `None`: no estimate.
pub fn trace(input: &FrameInput) -> Option<Paper3dTrace> {
    let u = input.user;
    let f = &input.calibration.keypoints;
    let arm = pointing_arm(u)?;
    let d_f18 = f.get(joint::NECK)?.dist(&f.get(joint::MID_HIP)?);
    let d_c18 = u.get(joint::NECK)?.dist(&u.get(joint::MID_HIP)?);
    if d_c18 <= 0.0 || d_f18 <= 0.0 {
        return None;
    }
    let d_c = input.calibration.distance_m * d_f18 / d_c18; // Eq. 3
    let ratio = d_c18 / d_f18;
    let t_real = input.calibration.torso_m;
    let z = depth_chain(u, f, arm, d_c, d_f18, ratio, t_real)?;

    // User region: bounding box of the present keypoints, no margin.
    let bb = u.bbox()?;
    let (mut su, mut nu) = (0.0, 0usize);
    let (mut sb, mut nb) = (0.0, 0usize);
    for p in input.map_points {
        if p.u >= bb[0] && p.u <= bb[2] && p.v >= bb[1] && p.v <= bb[3] {
            su += p.depth;
            nu += 1;
        }
        if input.windows.iter().any(|b| b.contains(p.u, p.v)) {
            sb += p.depth;
            nb += 1;
        }
    }
    if nu == 0 || nb == 0 {
        return None;
    }
    let scale = d_c / (su / nu as f64);
    let b_c_m = scale * (sb / nb as f64);
    let b_c_px = b_c_m * d_f18 / t_real;
    let alpha = d_c / b_c_m; // Eq. 20
    let [_, e, w] = arm.joints();
    let (p3, p4) = (u.get(e)?, u.get(w)?);
    let (z3, z4) = (z[2], z[3]);
    if z4 == z3 {
        return None;
    }
    let k = alpha * (b_c_px - z3) / (z4 - z3); // Eq. 15
    let target_px = [p3.x + k * (p4.x - p3.x), p3.y + k * (p4.y - p3.y)]; // Eq. 21
    if !(target_px[0].is_finite() && target_px[1].is_finite()) {
        return None;
    }
    Some(Paper3dTrace {
        d_c,
        z,
        scale,
        b_c_m,
        b_c_px,
        alpha,
        target_px,
    })
}

/// One frame of `paper-3d`.
pub fn select(input: &FrameInput) -> Option<FrameEstimate> {
    let t = trace(input)?;
    let window = box_containing(input.windows, t.target_px[0], t.target_px[1]);
    Some(FrameEstimate {
        window,
        target_px: Some(t.target_px),
        weight: 1.0,
    })
}

/// `paper-3d` over a trial: the mode of the votes decides; the target
/// reported is the median of the frames' T_P.
#[derive(Debug, Default)]
pub struct Paper3dTrial {
    targets_u: Vec<f64>,
    targets_v: Vec<f64>,
}

impl TrialState for Paper3dTrial {
    fn reset(&mut self) {
        self.targets_u.clear();
        self.targets_v.clear();
    }

    fn frame(&mut self, f: &TrialFrame) -> (Option<u32>, Option<[f64; 2]>) {
        let Some(user) = f.user else { return (None, None) };
        match select(&f.input(user)) {
            Some(e) => {
                if let Some(t) = e.target_px {
                    self.targets_u.push(t[0]);
                    self.targets_v.push(t[1]);
                }
                (e.window.map(|i| f.ids[i]), e.target_px)
            }
            None => (None, None),
        }
    }

    fn decide(&mut self, end: &TrialEnd) -> TrialDecision {
        let target_px = match (median(&mut self.targets_u), median(&mut self.targets_v)) {
            (Some(u), Some(v)) => Some([u, v]),
            _ => None,
        };
        TrialDecision {
            window: end.votes.winner(),
            target_px,
            window_camera_m: None,
        }
    }
}
