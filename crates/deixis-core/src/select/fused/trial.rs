//! `fused-ray`'s evidence over one trial (or hold, or time window) and its
//! trial-level decision: the hits of every frame, the boxes, the user's raw
//! skeletons and the map points, fused into one ray and one window.

use super::{median, select, weighted_median, Plane, Ray};
use crate::log::{MapPoint, WindowBox};
use crate::select::{
    box_containing, FrameInput, TrialDecision, TrialEnd, TrialFrame, TrialState, Workspace, MAX_TRIAL_SKELETONS,
};
use crate::skeleton::{Keypoint, Skeleton, JOINTS};

/// `fused-ray` takes a window whose box the fused point misses by at most
/// this many standard errors of the fused point (estimated from the scatter
/// of the trial's hits and their autocorrelation): about the 95% region of
/// where the user pointed. When it was introduced (before the trial-level
/// ray), measured on the simulated Tables 2 and 3 (4 repeats, seed 1) against
/// 0, 1 and 3, it gained 0.11 F1 on Table 3 and kept Table 2's MCC.
pub const SNAP_SIGMAS: f64 = 2.0;

/// The least standard error `fused-ray` assumes for its fused point, as a
/// share of the box's size: errors that do not show in the scatter of the
/// hits (the SLAM scale, the body's surface) still move the point. Measured
/// against 0, 0.2 and 0.3 (seed 1, 4 repeats; 800 off-centre trials): 0.1 gains
/// 0.014 F1 on Table 3 and 0.01–0.02 off-centre, and costs 0.011 on Table 2,
/// whose fixed angles land on the wall near windows; larger floors trade more.
pub const SIGMA_FLOOR_BOX: f64 = 0.1;

/// The farthest `fused-ray` snaps, as a share of the box's size per axis: a
/// trial whose hits scatter widely (a T-pose, a ray grazing the facade) has a
/// large standard error and must not reach a window through it. Costs 0.009 F1
/// on the simulated Table 3 (4 repeats) against no cap.
pub const MAX_SNAP_BOX: f64 = 1.0;

/// The most map points a trial keeps for its trial-level ray: a long trial
/// (a stream without trial names keeps its windows short) must not grow
/// without bound; 20 000 is over two seconds of a 150-point SLAM at 60 fps.
pub const MAX_TRIAL_POINTS: usize = 20_000;

/// A window box must appear in at least this share of a trial's frames with
/// boxes to take part in `fused-ray`'s decision: a false box of a frame or two
/// must not catch the fused point.
pub const MIN_BOX_PRESENCE: f64 = 0.3;

/// Standard error of the median of a time series of (value, weight) pairs,
/// px: robust spread (MAD) over the square root of the effective sample size,
/// which the lag-1 autocorrelation shrinks (N·(1−ρ)/(1+ρ)).
pub fn fused_sigma(series: &[(f64, f64)], scratch: &mut Vec<f64>) -> f64 {
    let n = series.len();
    if n < 2 {
        return f64::INFINITY;
    }
    scratch.clear();
    scratch.extend(series.iter().map(|p| p.0));
    let Some(m) = median(scratch) else { return f64::INFINITY };
    scratch.clear();
    scratch.extend(series.iter().map(|p| (p.0 - m).abs()));
    let mad = 1.4826 * median(scratch).unwrap_or(0.0);
    let (mut num, mut den) = (0.0, 0.0);
    for i in 0..n {
        let d = series[i].0 - m;
        den += d * d;
        if i + 1 < n {
            num += d * (series[i + 1].0 - m);
        }
    }
    let rho = if den > 0.0 { (num / den).clamp(0.0, 0.99) } else { 0.0 };
    let n_eff = (n as f64 * (1.0 - rho) / (1.0 + rho)).max(1.0);
    1.2533 * mad / n_eff.sqrt()
}

/// `fused-ray`'s state of one trial. Reused from trial to trial: once its
/// buffers have grown, a trial allocates nothing per frame.
#[derive(Debug, Default)]
pub struct FusedTrial {
    ws: Workspace,
    hits_u: Vec<(f64, f64)>,
    hits_v: Vec<(f64, f64)>,
    misses: usize,
    boxes: Vec<(u32, [f64; 4])>,
    frames_with_boxes: usize,
    /// The user's raw (unsmoothed) skeletons: the trial-level ray's input.
    users: Vec<Skeleton>,
    points: Vec<MapPoint>,
    scratch: Vec<f64>,
}

impl TrialState for FusedTrial {
    fn reset(&mut self) {
        self.hits_u.clear();
        self.hits_v.clear();
        self.misses = 0;
        self.boxes.clear();
        self.frames_with_boxes = 0;
        self.users.clear();
        self.points.clear();
    }

    fn frame(&mut self, f: &TrialFrame) -> (Option<u32>, Option<[f64; 2]>) {
        let frame = f.frame;
        if !frame.windows.is_empty() {
            self.frames_with_boxes += 1;
            for (b, &id) in frame.windows.iter().zip(f.ids) {
                self.boxes.push((id, [b.x1, b.y1, b.x2, b.y2]));
            }
        }
        if let Some(i) = f.picked.filter(|_| self.users.len() < MAX_TRIAL_SKELETONS) {
            self.users.push(frame.people[i]);
        }
        if self.points.len() + frame.map_points.len() <= MAX_TRIAL_POINTS {
            self.points.extend_from_slice(&frame.map_points);
        }
        let Some(user) = f.user else { return (None, None) };
        let input = FrameInput {
            camera: &f.header.camera,
            calibration: f.calibration,
            user: &user.shoulders_lowered(f.header.shoulder_drop()),
            windows: &frame.windows,
            map_points: &frame.map_points,
        };
        match select(&input, &mut self.ws) {
            Some(Ray::Hit {
                target_px,
                weight,
                window,
                ..
            }) => {
                self.hits_u.push((target_px[0], weight));
                self.hits_v.push((target_px[1], weight));
                (window.map(|i| f.ids[i]), Some(target_px))
            }
            Some(Ray::Miss) => {
                self.misses += 1;
                (None, None)
            }
            None => (None, None),
        }
    }

    /// The fused decision: the window, the fused point, and the window's
    /// centre on the facade in metres.
    fn decide(&mut self, end: &TrialEnd) -> TrialDecision {
        let none = TrialDecision::default();
        // Not pointing (waving, signalling, both arms out, …) or pointing
        // with the facade behind: no window.
        if !end.assessment.may_decide() {
            return none;
        }
        // No frame's ray met a window: the trial's ray may not find one
        // (nor snap to one) on its own.
        if end.votes.counts().all(|c| c.0.is_none()) {
            return none;
        }
        let hits = self.hits_u.len();
        if hits == 0 || self.misses > hits {
            return none;
        }
        let su = fused_sigma(&self.hits_u, &mut self.scratch);
        let sv = fused_sigma(&self.hits_v, &mut self.scratch);
        let (Some(u), Some(v)) = (weighted_median(&mut self.hits_u), weighted_median(&mut self.hits_v)) else {
            return none;
        };
        let consolidated = self.consolidated_boxes();
        let boxes: Vec<WindowBox> = consolidated.iter().map(|c| c.1.clone()).collect();
        // The trial's evidence fused before the geometry: the user's median
        // skeleton (the pose is held) and every map point of the trial give
        // one ray. Averaging keypoints first keeps the depth of a foreshortened
        // arm unbiased; the median of per-frame hits is the fallback.
        let (u, v, facade) = match self.trial_ray(end, &boxes) {
            Some((t, plane)) => (t[0], t[1], Some(plane)),
            None => (u, v, None),
        };
        let w = box_containing(&boxes, u, v)
            .map(|k| consolidated[k].0)
            .or_else(|| snap(&consolidated, u, v, su, sv));
        // Where the chosen window is: the ray through its box's centre meets
        // the facade.
        let window_camera_m = match (w, facade) {
            (Some(id), Some(plane)) => consolidated.iter().find(|c| c.0 == id).and_then(|c| {
                let [cx, cy] = c.1.centre();
                plane.intersect([0.0; 3], end.header.camera.ray(cx, cy))
            }),
            _ => None,
        };
        TrialDecision {
            window: w,
            target_px: Some([u, v]),
            window_camera_m,
        }
    }
}

/// The window whose box the point (u, v) misses by the fewest standard
/// errors (`su`, `sv`, floored at [`SIGMA_FLOOR_BOX`] of the box), if within
/// [`SNAP_SIGMAS`] and never farther than [`MAX_SNAP_BOX`] of the box.
fn snap(boxes: &[(u32, WindowBox)], u: f64, v: f64, su: f64, sv: f64) -> Option<u32> {
    let mut best: Option<(u32, f64)> = None;
    for (id, b) in boxes {
        let (gx, gy) = ((b.x1 - u).max(u - b.x2).max(0.0), (b.y1 - v).max(v - b.y2).max(0.0));
        // A scattered trial (a T-pose, a ray grazing the facade) must not
        // reach a window.
        if gx > MAX_SNAP_BOX * (b.x2 - b.x1) || gy > MAX_SNAP_BOX * (b.y2 - b.y1) {
            continue;
        }
        let (fx, fy) = (SIGMA_FLOOR_BOX * (b.x2 - b.x1), SIGMA_FLOOR_BOX * (b.y2 - b.y1));
        let d = (gx / su.max(fx)).hypot(gy / sv.max(fy));
        if d <= SNAP_SIGMAS && best.is_none_or(|bb| d < bb.1) {
            best = Some((*id, d));
        }
    }
    best.map(|b| b.0)
}

impl FusedTrial {
    /// Per-window median boxes over the trial, of the windows seen in at
    /// least [`MIN_BOX_PRESENCE`] of the frames with boxes.
    fn consolidated_boxes(&mut self) -> Vec<(u32, WindowBox)> {
        self.boxes.sort_unstable_by_key(|b| b.0);
        let need = (MIN_BOX_PRESENCE * self.frames_with_boxes as f64).ceil().max(1.0) as usize;
        let mut consolidated = Vec::new();
        let mut i = 0;
        while i < self.boxes.len() {
            let id = self.boxes[i].0;
            let mut j = i;
            while j < self.boxes.len() && self.boxes[j].0 == id {
                j += 1;
            }
            if j - i >= need {
                let mut m = [0.0; 4];
                for (k, slot) in m.iter_mut().enumerate() {
                    self.scratch.clear();
                    self.scratch.extend(self.boxes[i..j].iter().map(|b| b.1[k]));
                    *slot = median(&mut self.scratch).unwrap_or(0.0);
                }
                consolidated.push((
                    id,
                    WindowBox {
                        x1: m[0],
                        y1: m[1],
                        x2: m[2],
                        y2: m[3],
                        score: None,
                        id: None,
                    },
                ));
            }
            i = j;
        }
        consolidated
    }

    /// The hit of the trial's median skeleton against all its map points.
    fn trial_ray(&mut self, end: &TrialEnd, boxes: &[WindowBox]) -> Option<([f64; 2], Plane)> {
        let n = self.users.len();
        if n == 0 {
            return None;
        }
        let mut median_user = Skeleton::default();
        for j in 0..JOINTS {
            let mut k = [0.0f64; 3];
            let mut count = 0;
            for (c, slot) in k.iter_mut().enumerate() {
                self.scratch.clear();
                self.scratch.extend(
                    self.users
                        .iter()
                        .filter_map(|s| s.joints[j])
                        .map(|p| [p.x, p.y, p.c][c]),
                );
                count = self.scratch.len();
                *slot = median(&mut self.scratch).unwrap_or(0.0);
            }
            // A joint seen in under half the frames stays missing.
            if 2 * count >= n && k[2] > 0.0 {
                median_user.joints[j] = Some(Keypoint {
                    x: k[0],
                    y: k[1],
                    c: k[2],
                });
            }
        }
        // The ray from the arm's pivot (the log's keypoint definition).
        let median_user = median_user.shoulders_lowered(end.header.shoulder_drop());
        let input = FrameInput {
            camera: &end.header.camera,
            calibration: end.calibration,
            user: &median_user,
            windows: boxes,
            map_points: &self.points,
        };
        match select(&input, &mut self.ws)? {
            Ray::Hit {
                target_px, facade_m, ..
            } => Some((target_px, facade_m)),
            Ray::Miss => None,
        }
    }
}
