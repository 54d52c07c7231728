//! Pointing holds on an untrimmed stream: where a pointing gesture starts
//! and ends, so that each is decided once.
//!
//! Frames without a `trial` carry no labels. [`HoldEngine`] follows the
//! tracked user and:
//!
//! - **starts a hold** when the last [`HoldParams::min_s`] of the user pass
//!   the gesture rule ([`crate::gesture`]) as a pointing gesture that may
//!   decide (one arm extended and still, not at the camera, not a hand held
//!   straight up, which is the confirm gesture). The hold begins at the
//!   first frame of that stretch with the arm extended;
//! - **ends it** when the pointing arm has not been seen extended for
//!   [`HoldParams::end_s`], or once it has been held
//!   [`HoldParams::max_s`] (the paper's 4-s decision window), whichever is
//!   first; and at the end of the stream. A hold decided at its full length
//!   is one gesture still: no new hold starts until that arm is lowered;
//! - **decides it** with the [`Engine`] on the hold's frames, named
//!   `hold-1`, `hold-2`, … and carrying the hold's `t_start` and `t_end`
//!   (the log's clock). What the user does after a decided hold makes the
//!   next one.
//!
//! Frames with a `trial` are decided per trial, as by the [`Engine`].
//! `deixis live`'s controller finds its holds by the same rule.

use crate::calibration::Calibration;
use crate::engine::{Engine, FrameOut, SelectOptions};
use crate::gesture::{self, Assessment};
use crate::log::{Decision, Frame, Header};
use crate::skeleton::{Arm, Skeleton};
use crate::tracking::UserTracker;
use std::collections::VecDeque;

/// When a hold starts and ends.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HoldParams {
    /// A hold is recognised over this much of the stream, s: long enough
    /// for the gesture rule to tell a held arm from a wave (a wave's sweep
    /// takes about a second).
    pub min_s: f64,
    /// A hold is decided at this length at most, s (the paper's 4 s).
    pub max_s: f64,
    /// The hold has ended when the pointing arm has not been extended for
    /// this long, s: a few frames, so that one frame's missed keypoint does
    /// not split a hold in two.
    pub end_s: f64,
}

impl Default for HoldParams {
    fn default() -> Self {
        HoldParams {
            min_s: 1.0,
            max_s: 4.0,
            end_s: 0.4,
        }
    }
}

/// The most frames a hold keeps (its 4 s and lead-in at 120 frames/s): a
/// stream whose clock hardly moves must not grow without end.
pub const MAX_HOLD_FRAMES: usize = 720;

#[derive(Debug, Clone, Copy)]
struct Hold {
    arm: Arm,
    /// Where the wrist is held: from the neck, in torso lengths (the
    /// median over the stretch that started the hold).
    wrist: [f64; 2],
    start: f64,
    last_extended: f64,
}

/// How far the wrist may move from where the hold holds it and still be the
/// same point, in torso lengths: about 0.4 of the arm (a held arm's wrist
/// wanders 0.12 of the arm, [`gesture::STILL_MAX`]; a wave sweeps a third
/// or more, another gesture puts the hand elsewhere).
pub const MOVE_MAX: f64 = 0.3;

/// The wrist of `arm` from the neck, in torso lengths.
fn wrist_at(s: &Skeleton, arm: Arm) -> Option<[f64; 2]> {
    let n = s.get(crate::skeleton::joint::NECK)?;
    let h = s.get(crate::skeleton::joint::MID_HIP)?;
    let w = s.get(arm.joints()[2])?;
    let torso = n.dist(&h);
    (torso > 0.0).then(|| [(w.x - n.x) / torso, (w.y - n.y) / torso])
}

fn other(a: Arm) -> Arm {
    match a {
        Arm::Right => Arm::Left,
        Arm::Left => Arm::Right,
    }
}

/// Whether `s` keeps pointing as the hold does: the arm extended and its
/// wrist where the hold holds it, the other arm not extended. `None` when
/// the frame does not show enough to tell.
fn keeps(s: &Skeleton, cal: &Calibration, h: &Hold) -> Option<bool> {
    let extended = gesture::arm_extended(s, cal, h.arm)?;
    if !extended || gesture::arm_extended(s, cal, other(h.arm)) == Some(true) {
        return Some(false);
    }
    let w = wrist_at(s, h.arm)?;
    Some((w[0] - h.wrist[0]).hypot(w[1] - h.wrist[1]) <= MOVE_MAX)
}

/// A hold found: its arm and span (first and last frame that kept the
/// point, s), and whether it ended by reaching [`HoldParams::max_s`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// The pointing arm.
    pub arm: Arm,
    /// First frame, s.
    pub start: f64,
    /// Last frame that kept the point, s.
    pub end: f64,
    /// Decided at its full length (the arm may still be out).
    pub full: bool,
}

/// What a frame did to the hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HoldStep {
    /// No hold under way.
    Idle,
    /// A hold started with this frame, at `start`.
    Started {
        /// The pointing arm.
        arm: Arm,
        /// Its first frame, s.
        start: f64,
    },
    /// The hold goes on.
    Holding,
    /// The hold ended: decide it.
    Ended(Span),
}

/// Where pointing holds start and end, from the tracked user alone (see
/// the module): [`HoldEngine`] and `deixis live`'s controller both follow
/// their users with it.
pub struct HoldFinder {
    params: HoldParams,
    /// The tracked user of the last `min_s + max_s + 1` s.
    recent: VecDeque<(f64, Skeleton)>,
    hold: Option<Hold>,
    /// A hold decided at its full length whose arm is still out: the same
    /// gesture, not a new one, until the arm is lowered or moved.
    held_on: Option<Hold>,
    window: Vec<Skeleton>,
    scratch: gesture::Scratch,
}

impl HoldFinder {
    /// A finder with no hold under way.
    pub fn new(params: HoldParams) -> HoldFinder {
        HoldFinder {
            params,
            recent: VecDeque::new(),
            hold: None,
            held_on: None,
            window: Vec::new(),
            scratch: gesture::Scratch::default(),
        }
    }

    /// Its settings.
    pub fn params(&self) -> &HoldParams {
        &self.params
    }

    /// Whether a hold is under way.
    pub fn holding(&self) -> bool {
        self.hold.is_some()
    }

    /// Forgets everything: what the user does from now on makes the next
    /// hold.
    pub fn reset(&mut self) {
        self.recent.clear();
        self.hold = None;
        self.held_on = None;
    }

    /// The user's skeletons of the hold that last ended (valid until the
    /// next [`HoldFinder::push`]).
    pub fn hold_skeletons(&self) -> &[Skeleton] {
        &self.window
    }

    /// Follows the tracked user (`None`: not seen) at time `t`.
    pub fn push(&mut self, t: f64, user: Option<Skeleton>, cal: &Calibration) -> HoldStep {
        let keep = self.params.max_s + self.params.min_s + 1.0;
        while self.recent.front().is_some_and(|(t0, _)| t - t0 > keep || *t0 > t)
            || self.recent.len() >= MAX_HOLD_FRAMES
        {
            // Bounded in frames too: a clock that hardly moves keeps them all.
            self.recent.pop_front();
        }
        if let Some(u) = user {
            self.recent.push_back((t, u));
        }
        if let Some(mut h) = self.held_on {
            if user.and_then(|u| keeps(&u, cal, &h)) == Some(true) {
                h.last_extended = t;
            }
            if t - h.last_extended >= self.params.end_s || t < h.last_extended {
                self.held_on = None;
                // The next hold is made of what follows.
                self.recent.retain(|(ti, _)| *ti > h.last_extended);
            } else {
                self.held_on = Some(h);
            }
            return HoldStep::Idle;
        }
        let Some(mut h) = self.hold else {
            self.hold = self.started(t, cal);
            return match self.hold {
                Some(h) => HoldStep::Started {
                    arm: h.arm,
                    start: h.start,
                },
                None => HoldStep::Idle,
            };
        };
        if user.and_then(|u| keeps(&u, cal, &h)) == Some(true) {
            h.last_extended = t;
        }
        self.hold = Some(h);
        let ended = t - h.last_extended >= self.params.end_s || t < h.start;
        let full = t - h.start >= self.params.max_s;
        if ended || full {
            HoldStep::Ended(self.end(h, !ended))
        } else {
            HoldStep::Holding
        }
    }

    /// Ends the hold under way now (a stream's end, a full buffer): its span,
    /// if it was held [`HoldParams::min_s`] (`force`: at any length).
    pub fn end_now(&mut self, force: bool) -> Option<Span> {
        let h = self.hold?;
        if !force && h.last_extended - h.start < self.params.min_s {
            self.hold = None;
            return None;
        }
        Some(self.end(h, false))
    }

    fn end(&mut self, h: Hold, full: bool) -> Span {
        self.hold = None;
        // The hold's skeletons, for its check as a whole.
        self.window.clear();
        self.window.extend(
            self.recent
                .iter()
                .filter(|(ti, _)| *ti >= h.start - 1e-9 && *ti <= h.last_extended + 1e-9)
                .map(|r| r.1),
        );
        if full {
            self.held_on = Some(h);
        } else {
            // What the user does after this hold makes the next one.
            self.recent.clear();
        }
        Span {
            arm: h.arm,
            start: h.start,
            end: h.last_extended,
            full,
        }
    }

    /// The user's skeletons of the last `span` s up to `t`, into `window`;
    /// the stretch they cover, s.
    fn last(&mut self, t: f64, span: f64) -> f64 {
        self.window.clear();
        let mut first = t;
        for (ti, s) in self.recent.iter().rev() {
            if *ti > t + 1e-9 {
                continue;
            }
            if t - ti > span {
                break;
            }
            first = *ti;
            self.window.push(*s);
        }
        self.window.reverse();
        t - first
    }

    fn assess_last(&mut self, t: f64, span: f64, cal: &Calibration) -> Option<(Assessment, f64)> {
        let covered = self.last(t, span);
        // Too few frames or too short a stretch is no hold.
        if self.window.len() < 5 || covered < 0.8 * span {
            return None;
        }
        Some((gesture::assess_with(&self.window, cal, &mut self.scratch), t - covered))
    }

    /// A hold starting by `t`, if the last `min_s` show one.
    fn started(&mut self, t: f64, cal: &Calibration) -> Option<Hold> {
        let (a, start) = self.assess_last(t, self.params.min_s, cal)?;
        if a.pointing != Some(true) || !a.may_decide() {
            return None;
        }
        let arm = a.arm?;
        // A hand held straight up is the confirm gesture, not a point.
        let raised = self
            .window
            .iter()
            .filter(|s| gesture::arm_raised(s, cal, arm) == Some(true))
            .count();
        if 2 * raised > self.window.len() {
            return None;
        }
        let wrists: Vec<[f64; 2]> = self.window.iter().filter_map(|s| wrist_at(s, arm)).collect();
        let mut xs: Vec<f64> = wrists.iter().map(|w| w[0]).collect();
        let mut ys: Vec<f64> = wrists.iter().map(|w| w[1]).collect();
        let (Some(x), Some(y)) = (
            crate::select::fused::median(&mut xs),
            crate::select::fused::median(&mut ys),
        ) else {
            return None;
        };
        let mut h = Hold {
            arm,
            wrist: [x, y],
            start,
            last_extended: t,
        };
        // The hold starts at the first frame of the stretch that keeps it.
        h.start = self
            .recent
            .iter()
            .filter(|(ti, _)| *ti >= start - 1e-9)
            .find(|(_, s)| keeps(s, cal, &h) == Some(true))
            .map_or(start, |(ti, _)| *ti);
        Some(h)
    }
}

/// Decisions per pointing hold on frames without `trial` (see the module).
pub struct HoldEngine {
    opts: SelectOptions,
    engine: Engine,
    tracker: UserTracker,
    finder: HoldFinder,
    /// Frames of the hold under way, or the lead-in before one.
    frames: VecDeque<Frame>,
    holds: usize,
}

impl HoldEngine {
    /// A hold engine deciding with `opts`.
    pub fn new(opts: SelectOptions, params: HoldParams) -> HoldEngine {
        HoldEngine {
            opts,
            engine: Engine::new(opts),
            tracker: UserTracker::gated(),
            finder: HoldFinder::new(params),
            frames: VecDeque::new(),
            holds: 0,
        }
    }

    /// Replays every frame; calls `on_decision` per hold (and per trial).
    pub fn run(
        &mut self,
        header: &Header,
        calibration: &Calibration,
        frames: &[Frame],
        mut on_decision: impl FnMut(Decision),
    ) {
        for f in frames {
            if let Some(d) = self.push(header, calibration, f) {
                on_decision(d);
            }
        }
        for d in self.flush(header, calibration) {
            on_decision(d);
        }
    }

    /// Feeds one frame as it arrives. Returns the decision this frame
    /// closes, if any.
    pub fn push(&mut self, header: &Header, calibration: &Calibration, f: &Frame) -> Option<Decision> {
        if f.trial.is_some() {
            return self.engine.push(header, calibration, f, &mut |_: &FrameOut| {});
        }
        let t = f.t;
        let user = self.tracker.pick(&f.people).map(|i| f.people[i]);
        if !self.finder.holding() {
            let lead = self.finder.params().min_s + 0.5;
            while self.frames.front().is_some_and(|g| t - g.t > lead || g.t > t) {
                self.frames.pop_front();
            }
        }
        if self.frames.len() >= MAX_HOLD_FRAMES {
            self.frames.pop_front();
        }
        self.frames.push_back(f.clone());
        let span = match self.finder.push(t, user, calibration) {
            HoldStep::Ended(s) => Some(s),
            // Bounded in frames too: a stream whose clock hardly moves
            // must not grow a hold without end.
            HoldStep::Holding if self.frames.len() >= MAX_HOLD_FRAMES => self.finder.end_now(true),
            _ => None,
        };
        span.and_then(|s| self.decide(header, calibration, s))
    }

    /// Ends the stream: the decision of a hold under way (if it was held
    /// [`HoldParams::min_s`]) and of the last trial.
    pub fn flush(&mut self, header: &Header, calibration: &Calibration) -> Vec<Decision> {
        let mut out = Vec::new();
        if let Some(s) = self.finder.end_now(false) {
            out.extend(self.decide(header, calibration, s));
        }
        self.finder.reset();
        self.frames.clear();
        out.extend(self.engine.flush(header, calibration));
        out
    }

    fn decide(&mut self, header: &Header, cal: &Calibration, s: Span) -> Option<Decision> {
        self.holds += 1;
        let name = format!("hold-{}", self.holds);
        let mut engine = Engine::new(self.opts);
        let mut decision = None;
        for f in self
            .frames
            .iter()
            .filter(|f| f.t >= s.start - 1e-9 && f.t <= s.end + 1e-9)
        {
            let mut g = f.clone();
            g.trial = Some(name.clone());
            if let Some(d) = engine.push(header, cal, &g, &mut |_: &FrameOut| {}) {
                decision = Some(d);
            }
        }
        if let Some(d) = engine.flush(header, cal) {
            decision = Some(d);
        }
        self.frames.clear();
        decision.map(|mut d| {
            d.span_s = Some([s.start, s.end]);
            d
        })
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;
    use crate::camera::Camera;

    #[test]
    fn a_clock_that_does_not_move_keeps_the_buffers_bounded() {
        let cal = Calibration::general(&Camera::BEBOP2, None);
        let mut f = HoldFinder::new(HoldParams::default());
        let s = Skeleton::default();
        for _ in 0..5 * MAX_HOLD_FRAMES {
            f.push(1.0, Some(s), &cal);
        }
        assert!(f.recent.len() <= MAX_HOLD_FRAMES);
    }
}
