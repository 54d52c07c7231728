//! The paper's procedure on a live stream, as states: the SLAM initialises
//! (the user is told to slide the drone sideways), the user calibrates (a
//! T-pose held for [`LiveOptions::tpose_s`], found by itself, or the general
//! model), the system is ready, a pointing hold is recognised, a window is
//! decided, the user confirms or cancels, the command goes out.
//!
//! ```text
//! WaitingForSlam ─► Calibrating ─► Ready ─► Pointing ─► Decided ─► Confirmed ─► CommandSent ─► Ready
//!                                    ▲          │           │
//!                                    └──────────┴───────────┴─► Cancelled (button, timeout, no window)
//! ```
//!
//! Holds are found by the library's rule ([`deixis_core::hold::HoldFinder`],
//! as `deixis select` finds them on an untrimmed log): a hold starts when
//! the last [`HoldParams::min_s`] of the tracked user's skeletons pass the
//! gesture rule ([`gesture::assess`]: one arm extended and still, the other
//! not, not facing the camera); it ends when no frame has kept the point for
//! [`HoldParams::end_s`] (0.1 s here: a live user waits for the answer), or
//! after [`HoldParams::max_s`] (the paper's 4-s decision window). Its
//! frames, up to the last one that kept the point, are decided by the
//! selection engine as one trial. The user confirms with the other hand
//! raised above the head for [`LiveOptions::confirm_s`], or with the live
//! view's button ([`Controller::confirm`]).
//!
//! The controller does no I/O: frames in, [`Event`]s out. The CLI's
//! `deixis live` gives it frames and sends what it decides.

use crate::Perceived;
use deixis_core::calibration::{is_tpose, Calibration};
use deixis_core::camera::Camera;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::gesture;
use deixis_core::hold::{HoldFinder, HoldParams, HoldStep, Span};
use deixis_core::log::{Decision, Frame as LogFrame, Header};
use deixis_core::skeleton::{Arm, Skeleton};
use deixis_core::tracking::UserTracker;
use deixis_slam::geometry::Se3;
use std::collections::VecDeque;

/// Where the procedure is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// The SLAM has no map yet: slide the drone sideways.
    WaitingForSlam,
    /// Waiting for the user's T-pose.
    Calibrating,
    /// Waiting for a pointing hold.
    Ready,
    /// A hold is under way.
    Pointing,
    /// A window is decided; waiting for the user to confirm or cancel.
    Decided,
    /// The user confirmed; the command is to be sent.
    Confirmed,
    /// The decision was cancelled (or nothing was decided).
    Cancelled,
    /// The command was sent.
    CommandSent,
}

impl State {
    /// The state's name in logs and the live view.
    pub fn name(self) -> &'static str {
        match self {
            State::WaitingForSlam => "waiting-for-slam",
            State::Calibrating => "calibrating",
            State::Ready => "ready",
            State::Pointing => "pointing",
            State::Decided => "decided",
            State::Confirmed => "confirmed",
            State::Cancelled => "cancelled",
            State::CommandSent => "command-sent",
        }
    }

    /// What the person on the ground should do now.
    pub fn advice(self) -> &'static str {
        match self {
            State::WaitingForSlam => "slide the drone sideways about a metre so that the map can start",
            State::Calibrating => "face the drone and hold both arms straight out to the sides (T-pose)",
            State::Ready => "turn to the building and point at a window with a straight arm",
            State::Pointing => "keep pointing",
            State::Decided => {
                "raise the other hand above your head (or press Confirm) to send the drone; Cancel to point again"
            }
            State::Confirmed => "sending the command",
            State::Cancelled => "cancelled: point again",
            State::CommandSent => "command sent",
        }
    }
}

/// How the user's calibration is had.
#[derive(Debug, Clone)]
pub enum CalibrationSource {
    /// A calibration file.
    Given(Box<Calibration>),
    /// The paper's general model for a user of this stature (1.70 m when none).
    General(Option<f64>),
    /// The user's T-pose, seen at `distance_m`, of a user of `height_m` with
    /// a torso of `torso_m`.
    TPose {
        /// Distance of the user from the camera during the T-pose, m.
        distance_m: f64,
        /// The user's torso (neck to mid-hip), m.
        torso_m: f64,
        /// The user's stature, m.
        height_m: f64,
    },
}

/// The procedure's settings.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    /// The selector.
    pub select: SelectOptions,
    /// The user's calibration.
    pub calibration: CalibrationSource,
    /// Wait for the SLAM's first pose before calibrating (off when the SLAM
    /// does not run).
    pub wait_for_slam: bool,
    /// The T-pose is held this long, s.
    pub tpose_s: f64,
    /// When a hold starts and ends.
    pub hold: HoldParams,
    /// The confirm gesture is held this long, s.
    pub confirm_s: f64,
    /// A decision not confirmed within this long is cancelled, s.
    pub decided_timeout_s: f64,
}

impl LiveOptions {
    /// The defaults, deciding with `select` and calibrating from `calibration`.
    pub fn new(select: SelectOptions, calibration: CalibrationSource) -> LiveOptions {
        LiveOptions {
            select,
            calibration,
            wait_for_slam: true,
            tpose_s: 2.0,
            hold: HoldParams {
                end_s: 0.1,
                ..HoldParams::default()
            },
            confirm_s: 1.0,
            decided_timeout_s: 30.0,
        }
    }
}

/// A decided window and where it is.
#[derive(Debug, Clone)]
pub struct Target {
    /// The hold's name (`hold-1`, `hold-2`, …).
    pub hold: String,
    /// The window's name (the log's id, or the engine's track `t1`, `t2`, …).
    pub window: String,
    /// Share of the hold's frames whose own pointed point fell on the window
    /// (the per-frame votes). Not a calibrated probability: `fused-ray`
    /// decides from the hold's fused point, which lands on the window when
    /// single frames scatter around it, so a right decision can have a low
    /// agreement.
    pub agreement: f64,
    /// The window's centre in the camera frame at the hold's last frame, m
    /// (x right, y down, z forward), when the method knows it.
    pub camera_m: Option<[f64; 3]>,
    /// The same point in the SLAM's world frame, metres (the SLAM's scale set
    /// from the user's body through `camera_m`), when the SLAM had a pose.
    pub world_m: Option<[f64; 3]>,
    /// The pointed image point (undistorted pixels).
    pub target_px: Option<[f64; 2]>,
    /// The hold's first and last frame times, s.
    pub t_start: f64,
    /// See `t_start`.
    pub t_end: f64,
    /// The engine's decision.
    pub decision: Decision,
}

/// What happened at a frame (or on a button).
#[derive(Debug, Clone)]
pub enum Event {
    /// The state changed.
    State {
        /// Stream time, s.
        t: f64,
        /// The new state.
        to: State,
        /// Why.
        why: String,
    },
    /// The user's calibration came from `frames` T-pose frames.
    Calibrated {
        /// Stream time, s.
        t: f64,
        /// T-pose frames averaged.
        frames: usize,
    },
    /// A hold started.
    HoldStarted {
        /// Stream time, s.
        t: f64,
        /// The pointing arm.
        arm: Arm,
    },
    /// A hold was decided.
    Decided(Box<Target>),
    /// A hold ended without a window (the engine said none, or the hold was
    /// not a point after all).
    NoWindow {
        /// Stream time, s.
        t: f64,
        /// The hold.
        hold: String,
        /// Why.
        why: String,
    },
}

pub use deixis_core::hold::MAX_HOLD_FRAMES;

/// The procedure's state machine.
pub struct Controller {
    opts: LiveOptions,
    state: State,
    calibration: Option<Calibration>,
    /// The general model, until a T-pose calibrates.
    fallback: Calibration,
    tracker: UserTracker,
    /// Where the user's holds start and end.
    finder: HoldFinder,
    /// Log frames of the current hold (and the `min_s` before it).
    frames: VecDeque<(LogFrame, Option<Se3>)>,
    tpose_since: Option<f64>,
    tpose: Vec<Skeleton>,
    holds: usize,
    target: Option<Target>,
    decided_at: f64,
    confirm_since: Option<f64>,
    scratch: gesture::Scratch,
    last_t: f64,
}

impl Controller {
    /// A controller in its first state, for frames of `camera`.
    pub fn new(opts: LiveOptions, camera: &Camera) -> Controller {
        let calibration = match &opts.calibration {
            CalibrationSource::Given(c) => Some((**c).clone()),
            CalibrationSource::General(h) => Some(Calibration::general(camera, *h)),
            CalibrationSource::TPose { .. } => None,
        };
        let height = match &opts.calibration {
            CalibrationSource::TPose { height_m, .. } => Some(*height_m),
            _ => None,
        };
        let fallback = Calibration::general(camera, height);
        let state = if opts.wait_for_slam {
            State::WaitingForSlam
        } else {
            Controller::after_slam(&opts)
        };
        let hold = opts.hold;
        Controller {
            opts,
            state,
            calibration,
            fallback,
            tracker: UserTracker::gated(),
            finder: HoldFinder::new(hold),
            frames: VecDeque::new(),
            tpose_since: None,
            tpose: Vec::new(),
            holds: 0,
            target: None,
            decided_at: 0.0,
            confirm_since: None,
            scratch: gesture::Scratch::default(),
            last_t: 0.0,
        }
    }

    fn after_slam(opts: &LiveOptions) -> State {
        match opts.calibration {
            CalibrationSource::TPose { .. } => State::Calibrating,
            _ => State::Ready,
        }
    }

    /// The current state.
    pub fn state(&self) -> State {
        self.state
    }

    /// The decision waiting for confirmation, or the last one confirmed.
    pub fn target(&self) -> Option<&Target> {
        self.target.as_ref()
    }

    /// The user's calibration, once there is one.
    pub fn calibration(&self) -> Option<&Calibration> {
        self.calibration.as_ref()
    }

    fn go(&mut self, t: f64, to: State, why: impl Into<String>, out: &mut Vec<Event>) {
        if self.state != to {
            self.state = to;
            out.push(Event::State { t, to, why: why.into() });
        }
    }

    /// The button: confirms the decision waiting, if one is.
    pub fn confirm(&mut self, by: &str, out: &mut Vec<Event>) -> bool {
        if self.state != State::Decided {
            return false;
        }
        let t = self.last_t;
        self.go(t, State::Confirmed, format!("confirmed by {by}"), out);
        true
    }

    /// The button: cancels the decision waiting (or the hold under way).
    pub fn cancel(&mut self, by: &str, out: &mut Vec<Event>) -> bool {
        if !matches!(self.state, State::Decided | State::Pointing) {
            return false;
        }
        let t = self.last_t;
        self.finder.reset();
        self.target = None;
        self.go(t, State::Cancelled, format!("cancelled by {by}"), out);
        true
    }

    /// The command for the confirmed decision went out.
    pub fn command_sent(&mut self, out: &mut Vec<Event>) {
        if self.state == State::Confirmed {
            let t = self.last_t;
            self.go(t, State::CommandSent, "the command went out", out);
        }
    }

    /// One perceived frame: the events it brings, appended to `out`.
    pub fn push(&mut self, header: &Header, p: &Perceived, out: &mut Vec<Event>) {
        let f = &p.frame;
        let t = f.t;
        self.last_t = t;
        // A button's or a command's state lasts one frame.
        if matches!(self.state, State::Cancelled | State::CommandSent) {
            // A new hold is made of what the user does from now on.
            self.finder.reset();
            self.go(t, State::Ready, "ready for the next point", out);
        }
        let user = self.tracker.pick(&f.people).map(|i| f.people[i]);
        if self.state != State::Pointing {
            let lead = self.opts.hold.min_s + 0.5;
            while self.frames.front().is_some_and(|g| t - g.0.t > lead) {
                self.frames.pop_front();
            }
        }
        let pose = p.slam.as_ref().and_then(|r| r.world_from_camera());
        self.frames.push_back((f.clone(), pose));
        match self.state {
            State::WaitingForSlam => {
                if p.slam.as_ref().is_some_and(|r| r.state.has_pose()) {
                    let next = Controller::after_slam(&self.opts);
                    self.go(t, next, "the SLAM has a map and a pose", out);
                }
            }
            State::Calibrating => self.calibrating(t, user, out),
            State::Ready => self.ready(t, user, out),
            State::Pointing => self.pointing(header, t, user, out),
            State::Decided => self.decided(t, user, out),
            State::Confirmed | State::Cancelled | State::CommandSent => {}
        }
    }

    fn calibrating(&mut self, t: f64, user: Option<Skeleton>, out: &mut Vec<Event>) {
        let CalibrationSource::TPose {
            distance_m,
            torso_m,
            height_m,
        } = self.opts.calibration
        else {
            return;
        };
        match user.filter(is_tpose) {
            Some(u) => {
                let since = *self.tpose_since.get_or_insert(t);
                self.tpose.push(u);
                if t - since >= self.opts.tpose_s {
                    if let Some((cal, used)) = Calibration::from_tpose(&self.tpose, distance_m, torso_m, height_m) {
                        self.calibration = Some(cal);
                        out.push(Event::Calibrated { t, frames: used });
                        self.go(t, State::Ready, format!("calibrated from {used} T-pose frames"), out);
                    }
                    self.tpose.clear();
                    self.tpose_since = None;
                }
            }
            None => {
                self.tpose.clear();
                self.tpose_since = None;
            }
        }
    }

    fn cal(&self) -> Calibration {
        self.calibration.clone().unwrap_or_else(|| self.fallback.clone())
    }

    fn ready(&mut self, t: f64, user: Option<Skeleton>, out: &mut Vec<Event>) {
        let cal = self.cal();
        if let HoldStep::Started { arm, .. } = self.finder.push(t, user, &cal) {
            out.push(Event::HoldStarted { t, arm });
            self.go(t, State::Pointing, "a pointing hold", out);
        }
    }

    fn pointing(&mut self, header: &Header, t: f64, user: Option<Skeleton>, out: &mut Vec<Event>) {
        let cal = self.cal();
        let span = match self.finder.push(t, user, &cal) {
            HoldStep::Ended(s) => Some(s),
            // Also bounded in frames: a stream whose clock hardly moves must
            // not grow the hold without end.
            HoldStep::Holding if self.frames.len() >= MAX_HOLD_FRAMES => self.finder.end_now(true),
            HoldStep::Holding => None,
            HoldStep::Idle | HoldStep::Started { .. } => {
                self.go(t, State::Ready, "no hold", out);
                None
            }
        };
        if let Some(s) = span {
            self.decide_hold(header, &cal, s, t, out);
        }
    }

    fn decide_hold(&mut self, header: &Header, cal: &Calibration, hold: Span, t: f64, out: &mut Vec<Event>) {
        self.holds += 1;
        let name = format!("hold-{}", self.holds);
        let (t0, t1) = (hold.start, hold.end);
        // The hold's skeletons must still pass the rule as a whole.
        let skeletons = self.finder.hold_skeletons();
        let a = (skeletons.len() >= 5 && t1 > t0).then(|| gesture::assess_with(skeletons, cal, &mut self.scratch));
        if !a.is_some_and(|a| a.pointing == Some(true) && a.may_decide()) {
            out.push(Event::NoWindow {
                t,
                hold: name,
                why: "the hold as a whole is not a pointing gesture (the arm moved)".into(),
            });
            self.go(t, State::Ready, "not a point", out);
            return;
        }
        let mut engine = Engine::new(self.opts.select);
        let mut decision = None;
        let mut last: Option<&(LogFrame, Option<Se3>)> = None;
        for fp in self.frames.iter().filter(|(f, _)| f.t >= t0 - 1e-9 && f.t <= t1 + 1e-9) {
            let f = &fp.0;
            let mut g = f.clone();
            g.trial = Some(name.clone());
            if let Some(d) = engine.push(header, cal, &g, &mut |_| {}) {
                decision = Some(d);
            }
            last = Some(fp);
        }
        let last_frame = last.cloned();
        if let Some(d) = engine.flush(header, cal) {
            decision = Some(d);
        }
        self.frames.clear();
        let Some(d) = decision else {
            self.go(t, State::Ready, "no frames in the hold", out);
            return;
        };
        let Some(w) = d.window.clone() else {
            out.push(Event::NoWindow {
                t,
                hold: name,
                why: "the selector chose no window".into(),
            });
            self.go(t, State::Cancelled, "no window", out);
            return;
        };
        let votes = d.votes.iter().find(|(k, _)| *k == w).map_or(0, |v| v.1);
        let agreement = if d.frames > 0 {
            votes as f64 / d.frames as f64
        } else {
            0.0
        };
        let world_m = match (&last_frame, d.window_camera_m) {
            (Some((f, Some(pose))), Some(c)) => Controller::world_of(header, f, pose, c),
            _ => None,
        };
        let target = Target {
            hold: name,
            window: w.clone(),
            agreement,
            camera_m: d.window_camera_m,
            world_m,
            target_px: d.target_px,
            t_start: t0,
            t_end: t1,
            decision: d,
        };
        self.target = Some(target.clone());
        self.decided_at = t;
        self.confirm_since = None;
        out.push(Event::Decided(Box::new(target)));
        self.go(t, State::Decided, format!("window {w}"), out);
    }

    /// The SLAM world point (metres) of the camera point `c` (metres): the
    /// SLAM's scale (metres per map unit) is the depth of `c` over the median
    /// depth of the map points in the image box of the chosen window (or, if
    /// no box holds `c`'s projection, within a tenth of the image's width of
    /// it).
    fn world_of(header: &Header, f: &LogFrame, wfc: &Se3, c: [f64; 3]) -> Option<[f64; 3]> {
        let [u, v] = header.camera.project(c)?;
        let boxed = f
            .windows
            .iter()
            .find(|b| u >= b.x1 && u <= b.x2 && v >= b.y1 && v <= b.y2);
        let reach = 0.1 * f64::from(header.camera.width);
        let mut depths: Vec<f64> = f
            .map_points
            .iter()
            .filter(|m| m.depth > 0.0 && m.depth.is_finite())
            .filter(|m| match boxed {
                Some(b) => m.u >= b.x1 && m.u <= b.x2 && m.v >= b.y1 && m.v <= b.y2,
                None => (m.u - u).hypot(m.v - v) <= reach,
            })
            .map(|m| m.depth)
            .collect();
        if depths.is_empty() || c[2] <= 0.0 {
            return None;
        }
        let mid = depths.len() / 2;
        let med = *depths.select_nth_unstable_by(mid, f64::total_cmp).1;
        let s = c[2] / med;
        let (r, t) = (&wfc.r, &wfc.t);
        let mut w = [0.0; 3];
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = r[(i, 0)] * c[0] + r[(i, 1)] * c[1] + r[(i, 2)] * c[2] + s * t[i];
        }
        w.iter().all(|x| x.is_finite()).then_some(w)
    }

    fn decided(&mut self, t: f64, user: Option<Skeleton>, out: &mut Vec<Event>) {
        if t - self.decided_at >= self.opts.decided_timeout_s {
            self.target = None;
            self.go(t, State::Cancelled, "not confirmed in time", out);
            return;
        }
        let arm = self
            .target
            .as_ref()
            .and_then(|g| g.decision.gesture)
            .and_then(|g| g.arm);
        let cal = self.cal();
        let raised = user.is_some_and(|u| match arm {
            Some(a) => gesture::arm_raised(&u, &cal, other(a)) == Some(true),
            None => [Arm::Right, Arm::Left]
                .iter()
                .any(|&a| gesture::arm_raised(&u, &cal, a) == Some(true)),
        });
        if raised {
            let since = *self.confirm_since.get_or_insert(t);
            if t - since >= self.opts.confirm_s {
                self.go(t, State::Confirmed, "confirmed by the raised hand", out);
            }
        } else {
            self.confirm_since = None;
        }
    }
}

fn other(a: Arm) -> Arm {
    match a {
        Arm::Right => Arm::Left,
        Arm::Left => Arm::Right,
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use deixis_core::log::WindowBox;
    use deixis_core::select::Method;
    use deixis_core::skeleton::{joint, Keypoint};
    use deixis_slam::system::{FrameResult, State as SlamState};

    const FPS: f64 = 15.0;

    fn kp(x: f64, y: f64) -> Option<Keypoint> {
        Some(Keypoint { x, y, c: 0.9 })
    }

    /// A user seen from behind (or, `facing`, from the front), torso 100 px.
    fn body(facing: bool) -> Skeleton {
        let mut s = Skeleton::default();
        let side = if facing { -1.0 } else { 1.0 };
        s.joints[joint::NOSE] = kp(400.0, 170.0);
        s.joints[joint::NECK] = kp(400.0, 200.0);
        s.joints[joint::MID_HIP] = kp(400.0, 300.0);
        s.joints[joint::R_HIP] = kp(400.0 + 15.0 * side, 300.0);
        s.joints[joint::L_HIP] = kp(400.0 - 15.0 * side, 300.0);
        s.joints[joint::R_SHOULDER] = kp(400.0 + 30.0 * side, 205.0);
        s.joints[joint::L_SHOULDER] = kp(400.0 - 30.0 * side, 205.0);
        // Arms hanging.
        for (sh, el, wr) in [
            (joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST),
            (joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST),
        ] {
            let x = s.joints[sh].unwrap().x;
            s.joints[el] = kp(x, 255.0);
            s.joints[wr] = kp(x, 300.0);
        }
        s
    }

    fn tpose() -> Skeleton {
        let mut s = body(true);
        // Facing the camera: the right arm on the image's left.
        s.joints[joint::R_ELBOW] = kp(320.0, 205.0);
        s.joints[joint::R_WRIST] = kp(270.0, 205.0);
        s.joints[joint::L_ELBOW] = kp(480.0, 205.0);
        s.joints[joint::L_WRIST] = kp(530.0, 205.0);
        s
    }

    /// The right arm straight, up and to the right, at the window box.
    fn pointing(wobble: f64) -> Skeleton {
        let mut s = body(false);
        s.joints[joint::R_ELBOW] = kp(450.0 + wobble, 190.0);
        s.joints[joint::R_WRIST] = kp(470.0 + wobble, 175.0);
        s
    }

    fn raised(mut s: Skeleton) -> Skeleton {
        s.joints[joint::L_ELBOW] = kp(370.0, 150.0);
        s.joints[joint::L_WRIST] = kp(370.0, 95.0);
        s
    }

    const BOX: [f64; 4] = [520.0, 80.0, 600.0, 150.0];

    fn perceived(t: f64, s: Option<Skeleton>, slam: Option<SlamState>) -> Perceived {
        Perceived {
            frame: LogFrame {
                world_from_camera: None,
                trial: None,
                t,
                people: s.into_iter().collect(),
                windows: vec![WindowBox {
                    x1: BOX[0],
                    y1: BOX[1],
                    x2: BOX[2],
                    y2: BOX[3],
                    score: Some(0.9),
                    id: Some("w9".into()),
                }],
                map_points: Vec::new(),
            },
            people: Vec::new(),
            boxes: Vec::new(),
            slam: slam.map(|state| FrameResult {
                index: 0,
                state,
                pose: None,
                map_points: Vec::new(),
                keyframe: false,
                features: 0,
                resets: 0,
                initialised_from: None,
                keyframes_in_map: 0,
                points_in_map: 0,
            }),
        }
    }

    fn header() -> Header {
        Header {
            camera: Camera::BEBOP2,
            calibration: None,
            keypoints: None,
            meta: None,
        }
    }

    fn options(cal: CalibrationSource) -> LiveOptions {
        LiveOptions::new(
            SelectOptions {
                method: Method::Paper2d,
                ..SelectOptions::default()
            },
            cal,
        )
    }

    /// Feeds `secs` of `s` from `*t`; returns the events.
    fn feed(c: &mut Controller, t: &mut f64, secs: f64, mut s: impl FnMut(usize) -> Option<Skeleton>) -> Vec<Event> {
        let h = header();
        let mut out = Vec::new();
        let n = (secs * FPS).round() as usize;
        for k in 0..n {
            c.push(&h, &perceived(*t, s(k), Some(SlamState::Tracking)), &mut out);
            *t += 1.0 / FPS;
        }
        out
    }

    fn states(ev: &[Event]) -> Vec<State> {
        ev.iter()
            .filter_map(|e| match e {
                Event::State { to, .. } => Some(*to),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn the_procedure_runs_through_its_states() {
        let tp = CalibrationSource::TPose {
            distance_m: 3.0,
            torso_m: 0.45,
            height_m: 1.75,
        };
        let mut c = Controller::new(options(tp), &Camera::BEBOP2);
        let h = header();
        let mut out = Vec::new();
        // No map yet: the SLAM says not initialised.
        c.push(
            &h,
            &perceived(0.0, Some(body(false)), Some(SlamState::NotInitialised)),
            &mut out,
        );
        assert_eq!(c.state(), State::WaitingForSlam);
        let mut t = 1.0 / FPS;
        let mut ev = feed(&mut c, &mut t, 0.5, |_| Some(body(false)));
        assert_eq!(c.state(), State::Calibrating);
        // The T-pose, held 2.2 s, calibrates.
        ev.extend(feed(&mut c, &mut t, 2.2, |_| Some(tpose())));
        assert_eq!(c.state(), State::Ready);
        assert!(ev
            .iter()
            .any(|e| matches!(e, Event::Calibrated { frames, .. } if *frames >= 30)));
        assert!(c.calibration().is_some());
        ev.extend(feed(&mut c, &mut t, 1.0, |_| Some(body(false))));
        assert_eq!(c.state(), State::Ready);
        let point_from = t;
        ev.extend(feed(&mut c, &mut t, 2.0, |_| Some(pointing(0.0))));
        assert_eq!(c.state(), State::Pointing);
        let point_to = t - 1.0 / FPS;
        // Arm down: the hold ends within end_s and is decided.
        ev.extend(feed(&mut c, &mut t, 0.2, |_| Some(body(false))));
        assert_eq!(c.state(), State::Decided);
        let g = c.target().expect("a target").clone();
        assert_eq!(g.window, "w9");
        assert!(
            (g.t_start - point_from).abs() < 1e-9 && (g.t_end - point_to).abs() < 1e-9,
            "{g:?}"
        );
        assert!(g.agreement > 0.95, "{}", g.agreement);
        // The other hand raised for 1 s confirms.
        ev.extend(feed(&mut c, &mut t, 1.2, |_| Some(raised(body(false)))));
        assert_eq!(c.state(), State::Confirmed);
        c.command_sent(&mut out);
        assert_eq!(c.state(), State::CommandSent);
        ev.append(&mut out);
        // The hand still up is not a new point.
        ev.extend(feed(&mut c, &mut t, 2.0, |_| Some(raised(body(false)))));
        assert_eq!(c.state(), State::Ready);
        assert_eq!(
            states(&ev),
            [
                State::Calibrating,
                State::Ready,
                State::Pointing,
                State::Decided,
                State::Confirmed,
                State::CommandSent,
                State::Ready
            ]
        );
    }

    #[test]
    fn a_waving_arm_or_a_raised_hand_is_no_hold() {
        let mut o = options(CalibrationSource::General(Some(1.75)));
        o.wait_for_slam = false;
        let mut c = Controller::new(o, &Camera::BEBOP2);
        assert_eq!(c.state(), State::Ready);
        let mut t = 0.0;
        // The wrist sweeps ±40 px at 1.5 Hz.
        let ev = feed(&mut c, &mut t, 4.0, |k| {
            Some(pointing(40.0 * (k as f64 / FPS * 1.5 * std::f64::consts::TAU).sin()))
        });
        assert!(states(&ev).is_empty(), "{:?}", states(&ev));
        let ev = feed(&mut c, &mut t, 3.0, |_| Some(raised(body(false))));
        assert!(states(&ev).is_empty(), "{:?}", states(&ev));
        // Nobody seen: nothing either.
        let ev = feed(&mut c, &mut t, 2.0, |_| None);
        assert!(states(&ev).is_empty());
    }

    #[test]
    fn a_long_hold_is_decided_at_the_papers_window() {
        let mut o = options(CalibrationSource::General(Some(1.75)));
        o.wait_for_slam = false;
        let mut c = Controller::new(o, &Camera::BEBOP2);
        let mut t = 0.0;
        let ev = feed(&mut c, &mut t, 6.0, |_| Some(pointing(0.0)));
        assert_eq!(c.state(), State::Decided);
        let g = c.target().unwrap();
        let len = g.t_end - g.t_start;
        assert!((len - 4.0).abs() <= 1.0 / FPS + 1e-9, "{len}");
        assert!(ev.iter().any(|e| matches!(e, Event::Decided(_))));
    }

    #[test]
    fn buttons_and_the_timeout() {
        let mut o = options(CalibrationSource::General(Some(1.75)));
        o.wait_for_slam = false;
        o.decided_timeout_s = 5.0;
        let mut c = Controller::new(o, &Camera::BEBOP2);
        let mut out = Vec::new();
        // Nothing to confirm or cancel yet.
        assert!(!c.confirm("test", &mut out) && !c.cancel("test", &mut out));
        let mut t = 0.0;
        feed(&mut c, &mut t, 2.0, |_| Some(pointing(0.0)));
        feed(&mut c, &mut t, 0.3, |_| Some(body(false)));
        assert_eq!(c.state(), State::Decided);
        assert!(c.cancel("test", &mut out));
        assert_eq!(c.state(), State::Cancelled);
        assert!(c.target().is_none());
        feed(&mut c, &mut t, 0.1, |_| Some(body(false)));
        assert_eq!(c.state(), State::Ready);
        // Decided again, then left alone past the timeout.
        feed(&mut c, &mut t, 2.0, |_| Some(pointing(0.0)));
        feed(&mut c, &mut t, 0.3, |_| Some(body(false)));
        assert_eq!(c.state(), State::Decided);
        let ev = feed(&mut c, &mut t, 5.5, |_| Some(body(false)));
        assert!(ev
            .iter()
            .any(|e| matches!(e, Event::State { to: State::Cancelled, why, .. } if why.contains("in time"))));
        // Confirmed by the button.
        feed(&mut c, &mut t, 2.0, |_| Some(pointing(0.0)));
        feed(&mut c, &mut t, 0.3, |_| Some(body(false)));
        assert!(c.confirm("test", &mut out));
        assert_eq!(c.state(), State::Confirmed);
        assert!(!c.confirm("test", &mut out), "once");
    }
}
