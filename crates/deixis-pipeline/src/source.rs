//! Frame sources: frames with their capture time, from a folder of images,
//! an MP4/H.264 video, or frames made in memory (the pixel-level simulator).
//! A live stream is one more implementation of [`FrameSource`].

use crate::PipelineError;
use deixis_vision::media::Frames;
use std::path::Path;

/// One frame with its capture time (the vision crate's decoded frame).
pub type SourceFrame = deixis_vision::media::Frame;

/// Anything that yields frames in capture order.
pub trait FrameSource {
    /// The next frame, an error (after which the source may have more, or
    /// not), or `None` at the end.
    fn next_frame(&mut self) -> Option<Result<SourceFrame, PipelineError>>;
}

/// A folder of images (name order; `fps` sets their times) or a video (its
/// own frame rate).
pub fn open(path: &Path, fps: Option<f64>) -> Result<Frames, PipelineError> {
    Frames::open(path, fps).map_err(|e| PipelineError(e.to_string()))
}

impl FrameSource for Frames {
    fn next_frame(&mut self) -> Option<Result<SourceFrame, PipelineError>> {
        self.next().map(|r| r.map_err(|e| PipelineError(e.to_string())))
    }
}

/// Frames made by a function, one call a frame (`None` ends the source).
pub struct FromFn<F>(pub F);

impl<F: FnMut() -> Option<Result<SourceFrame, PipelineError>>> FrameSource for FromFn<F> {
    fn next_frame(&mut self) -> Option<Result<SourceFrame, PipelineError>> {
        (self.0)()
    }
}
