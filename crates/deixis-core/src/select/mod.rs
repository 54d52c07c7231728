//! The selectors: per frame, which window box (if any) the user points at.
//!
//! - [`paper2d`]: the seed paper's 2D method (elbow→wrist line in the image).
//! - [`paper3d`]: the seed paper's 3D method (Eqs. 3, 11–15, 20, 21).
//! - [`fused`]: ours, `fused-ray`: metric back-projection, limb-length joint
//!   depths, a facade plane from the scaled map points, and evidence fused over
//!   the decision window.

use crate::calibration::Calibration;
use crate::camera::Camera;
use crate::log::{MapPoint, WindowBox};
use crate::skeleton::Skeleton;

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
