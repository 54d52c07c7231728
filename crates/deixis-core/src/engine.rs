//! Replays an observation log: groups frames into trials (or holds, or time
//! windows), tracks and smooths the user, counts the votes and dispatches each
//! frame and each trial's end to the method's own state
//! ([`crate::select::TrialState`]): what `deixis select` does.

use crate::calibration::Calibration;
use crate::decide::Votes;
use crate::log::{Decision, Frame, Header};
use crate::select::{Method, TrialEnd, TrialFrame, TrialState, MAX_TRIAL_SKELETONS};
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
    ids: Vec<u32>,
    votes: Votes,
    /// The method's own evidence of the current trial.
    trial: Box<dyn TrialState>,
    /// The user's smoothed skeletons of the group (gesture recognition).
    smoothed: Vec<Skeleton>,
    gesture_scratch: crate::gesture::Scratch,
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
            tracker: opts.method.tracker(),
            // Bounded here too: a library caller may pass any size.
            smoother: Smoother::new(opts.smooth.clamp(1, MAX_SMOOTH)),
            ids: Vec::new(),
            votes: Votes::default(),
            trial: opts.method.trial_state(),
            smoothed: Vec::new(),
            gesture_scratch: crate::gesture::Scratch::default(),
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
        self.trial.reset();
        self.smoothed.clear();
        self.group = Some(Group { name, key, frames: 0 });
    }

    /// One frame: its vote (a window id or none) and target.
    fn frame(&mut self, header: &Header, calibration: &Calibration, f: &Frame) -> (Option<u32>, Option<[f64; 2]>) {
        if let Some(g) = &mut self.group {
            g.frames += 1;
        }
        self.assoc.assign(&f.windows, &mut self.names, &mut self.ids);
        let picked = self.tracker.pick(&f.people);
        let user: Option<Skeleton> = picked.map(|i| self.smoother.push(&f.people[i]));
        // Every method's decision says what the skeletons showed (and its
        // confidence reads it); only fused-ray is ruled by it.
        if let Some(u) = user.filter(|_| self.smoothed.len() < MAX_TRIAL_SKELETONS) {
            self.smoothed.push(u);
        }
        let (vote, target) = self.trial.frame(&TrialFrame {
            header,
            calibration,
            frame: f,
            ids: &self.ids,
            picked,
            user: user.as_ref(),
        });
        self.votes.vote(vote);
        (vote, target)
    }

    fn finish(&mut self, header: &Header, calibration: &Calibration) -> Option<Decision> {
        let g = self.group.take()?;
        let assessment = crate::gesture::assess_with(&self.smoothed, calibration, &mut self.gesture_scratch);
        let decided = self.trial.decide(&TrialEnd {
            header,
            calibration,
            votes: &self.votes,
            assessment: &assessment,
        });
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
            window: decided.window.map(|i| self.names.name(i).to_string()),
            frames: g.frames,
            votes,
            target_px: decided.target_px,
            window_camera_m: decided.window_camera_m,
            gesture: Some(assessment),
            confidence: None,
            span_s: None,
        };
        let estimated = header.keypoints.as_ref().is_some_and(|k| k.estimator.is_some());
        d.confidence = crate::confidence::assess(&d, estimated);
        Some(d)
    }
}
