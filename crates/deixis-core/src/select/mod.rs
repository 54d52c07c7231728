//! The selectors: per frame, which window box (if any) the user points at.
//!
//! - [`paper2d`]: the seed paper's 2D method (elbow→wrist line in the image).
//! - [`paper3d`]: the seed paper's 3D method (Eqs. 3, 11–15, 20, 21).
//! - [`fused`]: ours, `fused-ray`: metric back-projection, limb-length joint
//!   depths, a facade plane from the scaled map points, and evidence fused over
//!   the decision window.

use crate::calibration::Calibration;
use crate::camera::Camera;
use crate::decide::Votes;
use crate::gesture::Assessment;
use crate::log::{Frame, Header, MapPoint, WindowBox};
use crate::skeleton::Skeleton;
use crate::tracking::UserTracker;

pub mod fused;
pub mod paper2d;
pub mod paper3d;

/// A selection method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Method {
    /// The seed paper's 2D method.
    Paper2d,
    /// The seed paper's 3D method.
    Paper3d,
    /// Ours: metric rays fused over the decision window.
    FusedRay,
}

impl Method {
    /// Every method, baseline first.
    pub const ALL: [Method; 3] = [Method::Paper2d, Method::Paper3d, Method::FusedRay];
    /// The default: the best method we have.
    pub const DEFAULT: Method = Method::FusedRay;

    /// The name used on the command line and in decisions.
    pub fn name(self) -> &'static str {
        match self {
            Method::Paper2d => "paper-2d",
            Method::Paper3d => "paper-3d",
            Method::FusedRay => "fused-ray",
        }
    }

    /// Parses a method name.
    pub fn parse(s: &str) -> Option<Method> {
        Method::ALL.into_iter().find(|m| m.name() == s)
    }

    /// The method's state over one trial: what it keeps of each frame and
    /// how it decides. A new method is a new variant here and its module.
    pub fn trial_state(self) -> Box<dyn TrialState> {
        match self {
            Method::Paper2d => Box::new(paper2d::Paper2dTrial),
            Method::Paper3d => Box::<paper3d::Paper3dTrial>::default(),
            Method::FusedRay => Box::<fused::FusedTrial>::default(),
        }
    }

    /// The user tracker the method runs with: ours gates the track; the
    /// paper's methods keep the paper's rule.
    pub fn tracker(self) -> UserTracker {
        match self {
            Method::FusedRay => UserTracker::gated(),
            Method::Paper2d | Method::Paper3d => UserTracker::paper(),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a selector sees of one frame.
#[derive(Debug, Clone, Copy)]
pub struct FrameInput<'a> {
    /// Intrinsics.
    pub camera: &'a Camera,
    /// The user's calibration (or the general model).
    pub calibration: &'a Calibration,
    /// The tracked user's smoothed skeleton.
    pub user: &'a Skeleton,
    /// Window boxes of the frame.
    pub windows: &'a [WindowBox],
    /// Map points of the frame.
    pub map_points: &'a [MapPoint],
}

/// A selector's answer for one frame that had an estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameEstimate {
    /// Index into the frame's window boxes, or `None`.
    pub window: Option<usize>,
    /// The pointed image point, when the method has one.
    pub target_px: Option<[f64; 2]>,
    /// Evidence weight for fusion (joint confidences), in (0, 1].
    pub weight: f64,
}

/// The box containing (x, y); of several, the one whose centre is nearest.
pub fn box_containing(windows: &[WindowBox], x: f64, y: f64) -> Option<usize> {
    let mut best: Option<(usize, f64)> = None;
    for (i, b) in windows.iter().enumerate() {
        if !b.contains(x, y) {
            continue;
        }
        let c = b.centre();
        let d = (c[0] - x).hypot(c[1] - y);
        if best.is_none_or(|(_, bd)| d < bd) {
            best = Some((i, d));
        }
    }
    best.map(|b| b.0)
}

/// Reusable scratch space of the selectors, so that per-frame work does not
/// allocate once the buffers have grown to the input's size.
#[derive(Debug, Clone, Default)]
pub struct Workspace {
    pub(crate) depths: Vec<f64>,
    pub(crate) points: Vec<[f64; 3]>,
    pub(crate) resid: Vec<f64>,
}

/// The most skeletons of the user a trial keeps (the first ones), for the
/// trial-level ray and the gesture assessment: 4096 frames are over four
/// minutes at 16 fps, and a trial of a million frames must not hold a million.
pub const MAX_TRIAL_SKELETONS: usize = 4096;

/// One frame as a method's trial state sees it.
#[derive(Debug, Clone, Copy)]
pub struct TrialFrame<'a> {
    /// The log's header.
    pub header: &'a Header,
    /// The user's calibration (or the general model).
    pub calibration: &'a Calibration,
    /// The frame as logged.
    pub frame: &'a Frame,
    /// The trial's window id of each of the frame's boxes.
    pub ids: &'a [u32],
    /// The tracked user's index in `frame.people`, if any.
    pub picked: Option<usize>,
    /// The tracked user's smoothed skeleton, if any.
    pub user: Option<&'a Skeleton>,
}

impl<'a> TrialFrame<'a> {
    /// The selector's input for `user` in this frame.
    pub fn input(&self, user: &'a Skeleton) -> FrameInput<'a> {
        FrameInput {
            camera: &self.header.camera,
            calibration: self.calibration,
            user,
            windows: &self.frame.windows,
            map_points: &self.frame.map_points,
        }
    }
}

/// What a method is told when its trial ends.
#[derive(Debug, Clone, Copy)]
pub struct TrialEnd<'a> {
    /// The log's header.
    pub header: &'a Header,
    /// The user's calibration (or the general model).
    pub calibration: &'a Calibration,
    /// The frames' votes (as [`TrialState::frame`] cast them).
    pub votes: &'a Votes,
    /// What the user's skeletons showed over the trial.
    pub assessment: &'a Assessment,
}

/// A method's decision of one trial.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TrialDecision {
    /// The window's id, or none.
    pub window: Option<u32>,
    /// The trial's pointed image point, when the method has one.
    pub target_px: Option<[f64; 2]>,
    /// The chosen window's centre, camera frame, metres, when known.
    pub window_camera_m: Option<[f64; 3]>,
}

/// A method's state over one trial (or hold, or time window): the engine
/// groups frames, tracks and smooths the user and counts the votes; the
/// method turns each frame into a vote and the trial into a decision.
pub trait TrialState: std::fmt::Debug + Send {
    /// Forgets the last trial, keeping its buffers.
    fn reset(&mut self);
    /// One frame: its vote (a window id, or none) and pointed image point.
    fn frame(&mut self, f: &TrialFrame) -> (Option<u32>, Option<[f64; 2]>);
    /// The trial's decision.
    fn decide(&mut self, end: &TrialEnd) -> TrialDecision;
}
