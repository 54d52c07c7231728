//! `fused-ray`'s evidence over one trial (or hold, or time window) and its
//! trial-level decision: the hits of every frame, the boxes, the user's raw
//! skeletons and the map points, fused into one ray and one window.

use super::{median, select, select_reusing, weighted_median, MapMemo, Plane, Ray};
use crate::log::{MapPoint, WindowBox};
use crate::select::{
    box_containing, FrameInput, TrialDecision, TrialEnd, TrialFrame, TrialState, Workspace, MAX_TRIAL_SKELETONS,
};
use crate::skeleton::{joint, Keypoint, Skeleton, JOINTS};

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

/// A keypoint bias that stays over a trial (the pose stage's error for this
/// body and pose, which the hits' scatter does not show), px per axis on each
/// joint the trial's ray reads (shoulder, wrist, neck, mid-hip). Its effect
/// on the trial's point, found by moving each joint and axis, joins the
/// scatter's standard error before the snap. Measured on the simulated
/// Tables 2 and 3 (3 repeats, seeds 1 and 2) with 0.25, 0.5, 1 and 1.5 px:
/// 0.5 px raised Table 3's F1 from 0.917 to 0.948 on seed 1 (0.876 to 0.947
/// on seed 2) and cost Table 2's Exp1–3 0.006 (seed 1; none on seed 2);
/// 1 px and more trade Table 2's wall trials for Table 3.
pub const HELD_BIAS_PX: f64 = 0.5;

/// The share of a trial's skeletons dropped (half from each end, per joint
/// and axis) before the rest are averaged into the trial's skeleton: nearly
/// the mean's precision on a held pose, and a few wrong frames (a swapped
/// arm, another person) cannot move it. Measured against the median (1.0),
/// 0.5 and the mean (0): 0.2 gave Table 3 0.917 F1 against the median's
/// 0.903 (seed 1, 3 repeats), Table 2 unchanged.
pub const TRIAL_TRIM: f64 = 0.2;

/// The mean of the middle of `v` (reordered in place): `trim` of the values
/// dropped, half from each end; the median when nothing is left.
pub fn trimmed_mean(v: &mut [f64], trim: f64) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable_by(f64::total_cmp);
    let n = v.len();
    let cut = ((0.5 * trim.clamp(0.0, 1.0)) * n as f64).floor() as usize;
    if 2 * cut >= n {
        return median(v);
    }
    let mid = &v[cut..n - cut];
    Some(mid.iter().sum::<f64>() / mid.len() as f64)
}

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
        let cal = f.header.arm_calibration(f.calibration);
        let input = FrameInput {
            camera: &f.header.camera,
            calibration: &cal,
            user: &f.header.arm_pivots(user, Some(f.calibration)),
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
        // The trial's evidence fused before the geometry: the user's skeleton
        // averaged over the trial (the pose is held) and every map point of
        // the trial give one ray. Averaging keypoints first keeps the depth of
        // a foreshortened arm unbiased; the median of per-frame hits is the
        // fallback. The snap's standard error adds what a held keypoint bias
        // does to that ray to the scatter of the hits.
        let (u, v, facade, (su, sv)) = match self.trial_ray(end, &boxes) {
            Some((t, plane, held)) => (t[0], t[1], Some(plane), (su.hypot(held[0]), sv.hypot(held[1]))),
            None => (u, v, None, (su, sv)),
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

    /// The hit of the trial's skeleton (each joint's trimmed mean over the
    /// trial, [`TRIAL_TRIM`]) against all its map points,
    /// with the standard error (px, per image axis) that a keypoint bias of
    /// [`HELD_BIAS_PX`] on each of the joints the ray reads gives it.
    fn trial_ray(&mut self, end: &TrialEnd, boxes: &[WindowBox]) -> Option<([f64; 2], Plane, [f64; 2])> {
        let n = self.users.len();
        if n == 0 {
            return None;
        }
        let mut trial_user = Skeleton::default();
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
                *slot = trimmed_mean(&mut self.scratch, TRIAL_TRIM).unwrap_or(0.0);
            }
            // A joint seen in under half the frames stays missing.
            if 2 * count >= n && k[2] > 0.0 {
                trial_user.joints[j] = Some(Keypoint {
                    x: k[0],
                    y: k[1],
                    c: k[2],
                });
            }
        }
        // One facade fit serves every cast below while the user's boxes stay.
        let mut memo = MapMemo::default();
        let (target_px, facade) = self.hit(end, boxes, &trial_user, &mut memo)?;
        // The bias's effect, by central differences over each joint and axis
        // (independent biases: their squared effects add).
        let mut var = [0.0f64; 2];
        let [s, _, w] = super::our_arm(&trial_user)?.joints();
        for j in [s, w, joint::NECK, joint::MID_HIP] {
            let Some(k) = trial_user.joints[j] else { continue };
            for axis in 0..2 {
                let mut ends = [[0.0; 2]; 2];
                for (e, sign) in ends.iter_mut().zip([1.0, -1.0]) {
                    let mut moved = trial_user;
                    let mut m = k;
                    if axis == 0 {
                        m.x += sign * HELD_BIAS_PX;
                    } else {
                        m.y += sign * HELD_BIAS_PX;
                    }
                    moved.joints[j] = Some(m);
                    // A push that loses the hit says nothing of the spread.
                    *e = self.hit(end, boxes, &moved, &mut memo).map_or(target_px, |h| h.0);
                }
                for (c, slot) in var.iter_mut().enumerate() {
                    *slot += (0.5 * (ends[0][c] - ends[1][c])).powi(2);
                }
            }
        }
        Some((target_px, facade, var.map(f64::sqrt)))
    }

    /// The hit of one skeleton's ray against all the trial's map points.
    fn hit(
        &mut self,
        end: &TrialEnd,
        boxes: &[WindowBox],
        user: &Skeleton,
        memo: &mut MapMemo,
    ) -> Option<([f64; 2], Plane)> {
        // The ray from the arm's pivot (the log's keypoint definition).
        let user = end.header.arm_pivots(user, Some(end.calibration));
        let cal = end.header.arm_calibration(end.calibration);
        let input = FrameInput {
            camera: &end.header.camera,
            calibration: &cal,
            user: &user,
            windows: boxes,
            map_points: &self.points,
        };
        match select_reusing(&input, &mut self.ws, memo)? {
            Ray::Hit {
                target_px, facade_m, ..
            } => Some((target_px, facade_m)),
            Ray::Miss => None,
        }
    }
}
