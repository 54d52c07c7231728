//! The seed paper's 2D selector ("2D pointing gesture interface approach",
//! Eq. 1): the line from the elbow through the wrist to the image border; of
//! the boxes it crosses, the one whose centre is nearest the line.

use super::{FrameEstimate, FrameInput, TrialDecision, TrialEnd, TrialFrame, TrialState};
use crate::skeleton::pointing_arm;

/// Whether the ray `o + t·d`, t ≥ 0, meets the box `[x1, y1, x2, y2]` (slab test).
pub fn ray_meets_box(o: [f64; 2], d: [f64; 2], b: [f64; 4]) -> bool {
    let mut tmin = 0.0f64;
    let mut tmax = f64::INFINITY;
    for axis in 0..2 {
        let (lo, hi) = (b[axis], b[axis + 2]);
        if d[axis] == 0.0 {
            if o[axis] < lo || o[axis] > hi {
                return false;
            }
        } else {
            let t1 = (lo - o[axis]) / d[axis];
            let t2 = (hi - o[axis]) / d[axis];
            tmin = tmin.max(t1.min(t2));
            tmax = tmax.min(t1.max(t2));
        }
    }
    tmin <= tmax
}

/// One frame of `paper-2d`. `None`: no estimate (no usable arm, or elbow and
/// wrist coincide).
pub fn select(input: &FrameInput) -> Option<FrameEstimate> {
    let arm = pointing_arm(input.user)?;
    let [_, e, w] = arm.joints();
    let (e, w) = (input.user.get(e)?, input.user.get(w)?);
    let d = [w.x - e.x, w.y - e.y];
    let len = d[0].hypot(d[1]);
    if len == 0.0 {
        return None;
    }
    let (iw, ih) = (f64::from(input.camera.width), f64::from(input.camera.height));
    let mut best: Option<(usize, f64)> = None;
    for (i, b) in input.windows.iter().enumerate() {
        // The segment ends at the image border (Eq. 1): only the part of a box
        // inside the image can be crossed.
        let clipped = [b.x1.max(0.0), b.y1.max(0.0), b.x2.min(iw), b.y2.min(ih)];
        if clipped[0] > clipped[2] || clipped[1] > clipped[3] {
            continue;
        }
        if !ray_meets_box([e.x, e.y], d, clipped) {
            continue;
        }
        let c = b.centre();
        let dist = (d[0] * (c[1] - e.y) - d[1] * (c[0] - e.x)).abs() / len;
        if best.is_none_or(|(_, bd)| dist < bd) {
            best = Some((i, dist));
        }
    }
    Some(FrameEstimate {
        window: best.map(|b| b.0),
        target_px: None,
        weight: e.c.min(w.c),
    })
}

/// `paper-2d` keeps nothing of a trial but the votes: the mode decides.
#[derive(Debug, Default)]
pub struct Paper2dTrial;

impl TrialState for Paper2dTrial {
    fn reset(&mut self) {}

    fn frame(&mut self, f: &TrialFrame) -> (Option<u32>, Option<[f64; 2]>) {
        let Some(user) = f.user else { return (None, None) };
        match select(&f.input(user)) {
            Some(e) => (e.window.map(|i| f.ids[i]), None),
            None => (None, None),
        }
    }

    fn decide(&mut self, end: &TrialEnd) -> TrialDecision {
        TrialDecision {
            window: end.votes.winner(),
            ..TrialDecision::default()
        }
    }
}
