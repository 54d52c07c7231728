//! Replays an observation log through tracking, smoothing, a selector and the
//! temporal decision: what `deixis select` does.

use crate::calibration::Calibration;
use crate::decide::Votes;
use crate::log::{Decision, Frame, Header, MapPoint, WindowBox};
use crate::select::fused::{self, median, weighted_median, Ray};
use crate::select::{box_containing, paper2d, paper3d, FrameInput, Method, Workspace};
use crate::skeleton::Skeleton;
use crate::tracking::{Smoother, UserTracker};
use crate::windows::{Names, WindowAssociator};

/// Options of a replay.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SelectOptions {
    /// The selector.
    pub method: Method,
    /// Keypoint smoothing window N (1 = none). The paper uses 10.
    pub smooth: usize,
    /// Decision window, seconds, for frames without `trial`. The paper uses 4.
    pub window_s: f64,
}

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

/// The longest keypoint smoothing window, frames (about a minute at 16 fps;
/// the paper uses 10).
pub const MAX_SMOOTH: usize = 1000;

/// The range of the decision window for frames without a trial, seconds.
pub const WINDOW_S_RANGE: (f64, f64) = (0.05, 3600.0);

impl SelectOptions {
    /// Checks the options against their bounds: `smooth` 1 to
    /// [`MAX_SMOOTH`], `window_s` within [`WINDOW_S_RANGE`]. The message
    /// names the value and the bound as the CLI's flags do.
    pub fn check(&self) -> Result<(), String> {
        if !(1..=MAX_SMOOTH).contains(&self.smooth) {
            return Err(format!("--smooth {}: must be 1 to {MAX_SMOOTH} frames", self.smooth));
        }
        let (lo, hi) = WINDOW_S_RANGE;
        if !(self.window_s.is_finite() && (lo..=hi).contains(&self.window_s)) {
            return Err(format!("--window-s {}: must be {lo} to {hi} seconds", self.window_s));
        }
        Ok(())
    }
}

impl Default for SelectOptions {
    fn default() -> Self {
        SelectOptions {
            method: Method::DEFAULT,
            smooth: 10,
            window_s: 4.0,
        }
    }
}

/// The most skeletons of the user a trial keeps for its trial-level ray and
/// its gesture assessment (the first ones): 4096 frames are over four minutes
/// at 16 fps, and a trial of a million frames must not hold a million.
pub const MAX_TRIAL_SKELETONS: usize = 4096;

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

type FusedDecision = (Option<u32>, Option<[f64; 2]>, Option<[f64; 3]>);

/// One frame's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameOut<'a> {
    /// Trial or window name.
    pub trial: &'a str,
    /// Time, s.
    pub t: f64,
    /// The frame's window, or none.
    pub window: Option<&'a str>,
    /// The pointed image point, when the method has one.
    pub target_px: Option<[f64; 2]>,
}

/// The replay state. Reuse one engine for a whole log: per-frame work then
/// allocates nothing once its buffers have grown.
#[derive(Debug)]
pub struct Engine {
    opts: SelectOptions,
    names: Names,
    assoc: WindowAssociator,
    tracker: UserTracker,
    smoother: Smoother,
    ws: Workspace,
    ids: Vec<u32>,
    votes: Votes,
    // fused-ray evidence of the current trial
    hits_u: Vec<(f64, f64)>,
    hits_v: Vec<(f64, f64)>,
    misses: usize,
    boxes: Vec<(u32, [f64; 4])>,
    frames_with_boxes: usize,
    // fused-ray: the trial's raw user skeletons and map points
    users: Vec<Skeleton>,
    /// The user's smoothed skeletons of the group (gesture recognition).
    smoothed: Vec<Skeleton>,
    /// The group's gesture assessment (`fused-ray`).
    assessment: Option<crate::gesture::Assessment>,
    gesture_scratch: crate::gesture::Scratch,
    trial_points: Vec<MapPoint>,
    // paper-3d targets of the current trial
    targets_u: Vec<f64>,
    targets_v: Vec<f64>,
    scratch: Vec<f64>,
    group: Option<Group>,
    first_t: Option<f64>,
}

#[derive(Debug, Clone)]
struct Group {
    name: String,
    key: GroupKey,
    frames: usize,
}

#[derive(Debug, Clone, PartialEq)]
enum GroupKey {
    Trial(String),
    Window(usize),
}

impl Engine {
    /// A new engine.
    pub fn new(opts: SelectOptions) -> Engine {
        Engine {
            opts,
            names: Names::default(),
            assoc: WindowAssociator::default(),
            // Ours gates the track; the paper's methods keep the paper's rule.
            tracker: if opts.method == Method::FusedRay {
                UserTracker::gated()
            } else {
                UserTracker::paper()
            },
            // Bounded here too: a library caller may pass any size.
            smoother: Smoother::new(opts.smooth.clamp(1, MAX_SMOOTH)),
            ws: Workspace::default(),
            ids: Vec::new(),
            votes: Votes::default(),
            hits_u: Vec::new(),
            hits_v: Vec::new(),
            misses: 0,
            boxes: Vec::new(),
            frames_with_boxes: 0,
            users: Vec::new(),
            smoothed: Vec::new(),
            assessment: None,
            gesture_scratch: crate::gesture::Scratch::default(),
            trial_points: Vec::new(),
            targets_u: Vec::new(),
            targets_v: Vec::new(),
            scratch: Vec::new(),
            group: None,
            first_t: None,
        }
    }

    fn key_of(&self, f: &Frame, first_t: f64) -> GroupKey {
        match &f.trial {
            Some(t) => GroupKey::Trial(t.clone()),
            None => {
                let w = self.opts.window_s.max(1e-3);
                GroupKey::Window(((f.t - first_t) / w).floor().max(0.0) as usize)
            }
        }
    }

    /// Replays every frame; calls `on_frame` per frame and `on_decision` per
    /// trial (or per window of `window_s` seconds when frames have no trial).
    pub fn run(
        &mut self,
        header: &Header,
        calibration: &Calibration,
        frames: &[Frame],
        mut on_frame: impl FnMut(&FrameOut),
        mut on_decision: impl FnMut(Decision),
    ) {
        for f in frames {
            if let Some(d) = self.push(header, calibration, f, &mut on_frame) {
                on_decision(d);
            }
        }
        if let Some(d) = self.flush(header, calibration) {
            on_decision(d);
        }
    }

    /// Feeds one frame, as it arrives (a live stream). Returns the decision of
    /// the trial (or time window) that this frame closes, if it closes one.
    pub fn push(
        &mut self,
        header: &Header,
        calibration: &Calibration,
        f: &Frame,
        on_frame: &mut impl FnMut(&FrameOut),
    ) -> Option<Decision> {
        let first_t = *self.first_t.get_or_insert(f.t);
        let same = match (&self.group, &f.trial) {
            (Some(g), Some(t)) => matches!(&g.key, GroupKey::Trial(k) if k == t),
            (Some(g), None) => g.key == self.key_of(f, first_t),
            (None, _) => false,
        };
        let mut closed = None;
        if !same {
            closed = self.finish(header, calibration);
            let key = self.key_of(f, first_t);
            let name = match &key {
                GroupKey::Trial(t) => t.clone(),
                GroupKey::Window(k) => format!("window-{}", k + 1),
            };
            self.start(name, key);
        }
        let (window, target) = self.frame(header, calibration, f);
        if let Some(g) = &self.group {
            let w = window.map(|i| self.names.name(i));
            on_frame(&FrameOut {
                trial: &g.name,
                t: f.t,
                window: w,
                target_px: target,
            });
        }
        closed
    }

    /// Ends the stream: the decision of the last, open trial.
    pub fn flush(&mut self, header: &Header, calibration: &Calibration) -> Option<Decision> {
        let d = self.finish(header, calibration);
        self.first_t = None;
        d
    }

    fn start(&mut self, name: String, key: GroupKey) {
        self.tracker.reset();
        self.smoother.reset();
        self.votes.reset();
        self.hits_u.clear();
        self.hits_v.clear();
        self.misses = 0;
        self.boxes.clear();
        self.frames_with_boxes = 0;
        self.users.clear();
        self.smoothed.clear();
        self.assessment = None;
        self.trial_points.clear();
        self.targets_u.clear();
        self.targets_v.clear();
        self.group = Some(Group { name, key, frames: 0 });
    }

    /// One frame: its vote (a window id or none) and target.
    fn frame(&mut self, header: &Header, calibration: &Calibration, f: &Frame) -> (Option<u32>, Option<[f64; 2]>) {
        if let Some(g) = &mut self.group {
            g.frames += 1;
        }
        self.assoc.assign(&f.windows, &mut self.names, &mut self.ids);
        if !f.windows.is_empty() {
            self.frames_with_boxes += 1;
            for (b, &id) in f.windows.iter().zip(&self.ids) {
                self.boxes.push((id, [b.x1, b.y1, b.x2, b.y2]));
            }
        }
        let picked = self.tracker.pick(&f.people);
        if self.opts.method == Method::FusedRay {
            if let Some(i) = picked.filter(|_| self.users.len() < MAX_TRIAL_SKELETONS) {
                self.users.push(f.people[i]);
            }
            if self.trial_points.len() + f.map_points.len() <= MAX_TRIAL_POINTS {
                self.trial_points.extend_from_slice(&f.map_points);
            }
        }
        let user: Option<Skeleton> = picked.map(|i| self.smoother.push(&f.people[i]));
        // Every method's decision says what the skeletons showed (and its
        // confidence reads it); only fused-ray is ruled by it.
        if let Some(u) = user.filter(|_| self.smoothed.len() < MAX_TRIAL_SKELETONS) {
            self.smoothed.push(u);
        }
        let (vote, target) = match user {
            None => (None, None),
            Some(user) => {
                let input = FrameInput {
                    camera: &header.camera,
                    calibration,
                    user: &user,
                    windows: &f.windows,
                    map_points: &f.map_points,
                };
                match self.opts.method {
                    Method::Paper2d => match paper2d::select(&input) {
                        Some(e) => (e.window.map(|i| self.ids[i]), None),
                        None => (None, None),
                    },
                    Method::Paper3d => match paper3d::select(&input) {
                        Some(e) => {
                            if let Some(t) = e.target_px {
                                self.targets_u.push(t[0]);
                                self.targets_v.push(t[1]);
                            }
                            (e.window.map(|i| self.ids[i]), e.target_px)
                        }
                        None => (None, None),
                    },
                    Method::FusedRay => match fused::select(
                        &FrameInput {
                            user: &user.shoulders_lowered(header.shoulder_drop()),
                            ..input
                        },
                        &mut self.ws,
                    ) {
                        Some(Ray::Hit {
                            target_px,
                            weight,
                            window,
                            ..
                        }) => {
                            self.hits_u.push((target_px[0], weight));
                            self.hits_v.push((target_px[1], weight));
                            (window.map(|i| self.ids[i]), Some(target_px))
                        }
                        Some(Ray::Miss) => {
                            self.misses += 1;
                            (None, None)
                        }
                        None => (None, None),
                    },
                }
            }
        };
        self.votes.vote(vote);
        (vote, target)
    }

    /// The fused decision of `fused-ray`: (window, fused point).
    /// The fused decision of `fused-ray`: (window, fused point, the window's
    /// centre on the facade in metres).
    fn fused_decision(&mut self, header: &Header, calibration: &Calibration) -> FusedDecision {
        // Not pointing (waving, signalling, both arms out, …) or pointing
        // with the facade behind: no window.
        let Some(a) = self.assessment else {
            return (None, None, None);
        };
        if !a.may_decide() {
            return (None, None, None);
        }
        // No frame's ray met a window: the trial's ray may not find one
        // (nor snap to one) on its own.
        if self.votes.counts().all(|c| c.0.is_none()) {
            return (None, None, None);
        }
        let hits = self.hits_u.len();
        if hits == 0 || self.misses > hits {
            return (None, None, None);
        }
        let su = fused_sigma(&self.hits_u, &mut self.scratch);
        let sv = fused_sigma(&self.hits_v, &mut self.scratch);
        let (Some(u), Some(v)) = (weighted_median(&mut self.hits_u), weighted_median(&mut self.hits_v)) else {
            return (None, None, None);
        };
        // Per-window median boxes over the trial.
        self.boxes.sort_unstable_by_key(|b| b.0);
        let need = (MIN_BOX_PRESENCE * self.frames_with_boxes as f64).ceil().max(1.0) as usize;
        let mut consolidated: Vec<(u32, WindowBox)> = Vec::new();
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
        let boxes: Vec<WindowBox> = consolidated.iter().map(|c| c.1.clone()).collect();
        // The trial's evidence fused before the geometry: the user's median
        // skeleton (the pose is held) and every map point of the trial give
        // one ray. Averaging keypoints first keeps the depth of a foreshortened
        // arm unbiased; the median of per-frame hits is the fallback.
        let (u, v, facade) = match self.trial_ray(header, calibration, &boxes) {
            Some((t, plane)) => (t[0], t[1], Some(plane)),
            None => (u, v, None),
        };
        let mut w = box_containing(&boxes, u, v).map(|k| consolidated[k].0);
        let snap = SNAP_SIGMAS;
        if w.is_none() {
            let mut best: Option<(u32, f64)> = None;
            for (id, b) in &consolidated {
                let (gx, gy) = ((b.x1 - u).max(u - b.x2).max(0.0), (b.y1 - v).max(v - b.y2).max(0.0));
                // Never farther than half the box: a scattered trial (a
                // T-pose, a ray grazing the facade) must not reach a window.
                if gx > MAX_SNAP_BOX * (b.x2 - b.x1) || gy > MAX_SNAP_BOX * (b.y2 - b.y1) {
                    continue;
                }
                let (fx, fy) = (SIGMA_FLOOR_BOX * (b.x2 - b.x1), SIGMA_FLOOR_BOX * (b.y2 - b.y1));
                let d = (gx / su.max(fx)).hypot(gy / sv.max(fy));
                if d <= snap && best.is_none_or(|bb| d < bb.1) {
                    best = Some((*id, d));
                }
            }
            w = best.map(|b| b.0);
        }
        // Where the chosen window is: the ray through its box's centre meets
        // the facade.
        let centre_m = match (w, facade) {
            (Some(id), Some(plane)) => consolidated.iter().find(|c| c.0 == id).and_then(|c| {
                let [cx, cy] = c.1.centre();
                plane.intersect([0.0; 3], header.camera.ray(cx, cy))
            }),
            _ => None,
        };
        (w, Some([u, v]), centre_m)
    }

    /// The hit of the trial's median skeleton against all its map points.
    fn trial_ray(
        &mut self,
        header: &Header,
        calibration: &Calibration,
        boxes: &[WindowBox],
    ) -> Option<([f64; 2], fused::Plane)> {
        let n = self.users.len();
        if n == 0 {
            return None;
        }
        let mut median_user = Skeleton::default();
        for j in 0..crate::skeleton::JOINTS {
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
                median_user.joints[j] = Some(crate::skeleton::Keypoint {
                    x: k[0],
                    y: k[1],
                    c: k[2],
                });
            }
        }
        // The ray from the arm's pivot (the log's keypoint definition).
        let median_user = median_user.shoulders_lowered(header.shoulder_drop());
        let input = FrameInput {
            camera: &header.camera,
            calibration,
            user: &median_user,
            windows: boxes,
            map_points: &self.trial_points,
        };
        match fused::select(&input, &mut self.ws)? {
            Ray::Hit {
                target_px, facade_m, ..
            } => Some((target_px, facade_m)),
            Ray::Miss => None,
        }
    }

    fn finish(&mut self, header: &Header, calibration: &Calibration) -> Option<Decision> {
        let g = self.group.take()?;
        self.assessment = Some(crate::gesture::assess_with(
            &self.smoothed,
            calibration,
            &mut self.gesture_scratch,
        ));
        let (window, target_px, window_camera_m) = match self.opts.method {
            Method::Paper2d => (self.votes.winner(), None, None),
            Method::Paper3d => {
                let t = match (median(&mut self.targets_u), median(&mut self.targets_v)) {
                    (Some(u), Some(v)) => Some([u, v]),
                    _ => None,
                };
                (self.votes.winner(), t, None)
            }
            Method::FusedRay => self.fused_decision(header, calibration),
        };
        let mut votes: Vec<(String, usize)> = self
            .votes
            .counts()
            .map(|(c, n)| {
                (
                    c.map_or_else(|| "none".to_string(), |i| self.names.name(i).to_string()),
                    n,
                )
            })
            .collect();
        votes.sort();
        let mut d = Decision {
            trial: g.name,
            method: self.opts.method.name().to_string(),
            window: window.map(|i| self.names.name(i).to_string()),
            frames: g.frames,
            votes,
            target_px,
            window_camera_m,
            gesture: self.assessment.take(),
            confidence: None,
            span_s: None,
        };
        d.confidence = crate::confidence::assess(&d);
        Some(d)
    }
}
