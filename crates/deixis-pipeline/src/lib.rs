//! # deixis-pipeline
//!
//! The system as one data flow, driven the same way by the CLI, the
//! pixel-level simulator and the tests:
//!
//! ```text
//! FrameSource ──► Perception ──────────────► log::Frame ──► Engine ──► Decision
//!  folder, MP4,    pose (BlazePose → BODY_25)                (deixis-core)
//!  frames made     windows (detector)
//!  in memory       SLAM map points (own thread)
//!                  undistortion from the camera file
//! ```
//!
//! [`source`] yields frames with their capture time, [`Perception`] turns
//! one frame into one observation-log frame, and [`Pipeline`] feeds those to
//! the selection engine and hands back each decision as it is made.
#![deny(missing_docs)]

pub mod draw;
pub mod flight;
pub mod live;
pub mod perception;
pub mod pixels;
pub mod refiner_scenes;
pub mod source;
pub mod undistort;

pub use perception::{Perceived, Perception, PerceptionConfig, Stages};
pub use source::{FrameSource, SourceFrame};

use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{Decision, Header};

/// A failure anywhere in the pipeline, with what failed.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PipelineError(pub String);

impl PipelineError {
    /// An error with context in front.
    pub fn context(self, what: impl std::fmt::Display) -> PipelineError {
        PipelineError(format!("{what}: {}", self.0))
    }
}

/// What one step of the pipeline produced.
#[derive(Debug)]
pub struct Step {
    /// The frame's perception (the log frame and what it came from).
    pub perceived: Perceived,
    /// The decision this frame closed, if it closed one.
    pub decision: Option<Decision>,
}

/// Perception followed by selection: frames in, decisions out as they are
/// made.
pub struct Pipeline {
    perception: Perception,
    engine: Engine,
    header: Header,
    calibration: Calibration,
}

impl Pipeline {
    /// A pipeline over `perception`, deciding with `options` and the user's
    /// `calibration` (or the general model when none).
    pub fn new(perception: Perception, options: SelectOptions, calibration: Option<Calibration>) -> Pipeline {
        let header = perception.header(None);
        let calibration = calibration.unwrap_or_else(|| Calibration::general(&header.camera, None));
        Pipeline {
            perception,
            engine: Engine::new(options),
            header,
            calibration,
        }
    }

    /// The log header the pipeline's frames belong to.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Perceives one frame (labelled with `trial`, if any) and feeds it to
    /// the engine.
    pub fn step(&mut self, frame: &SourceFrame, trial: Option<&str>) -> Result<Step, PipelineError> {
        let perceived = self.perception.perceive(frame, trial)?;
        let decision = self
            .engine
            .push(&self.header, &self.calibration, &perceived.frame, &mut |_| {});
        Ok(Step { perceived, decision })
    }

    /// Ends the stream: the decision of the last, open trial or window.
    pub fn finish(&mut self) -> Option<Decision> {
        self.engine.flush(&self.header, &self.calibration)
    }

    /// The perception stage, e.g. for its counts.
    pub fn perception(&self) -> &Perception {
        &self.perception
    }
}
