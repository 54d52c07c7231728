//! Frame sources: frames with their capture time, from a folder of images,
//! an MP4/H.264 video, a live H.264/RTP stream (`udp://`, `rtsp://`), or
//! frames made in memory (the pixel-level simulator).

use crate::PipelineError;
use deixis_vision::media::Frames;
use deixis_vision::stream::{is_stream, LiveStream};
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

impl FrameSource for LiveStream {
    fn next_frame(&mut self) -> Option<Result<SourceFrame, PipelineError>> {
        self.next().map(|r| r.map_err(|e| PipelineError(e.to_string())))
    }
}

/// Whether `spec` is a live stream (`udp://…`, `rtsp://…`): its frames come
/// at their own pace, and it may be cut and come back.
pub fn is_live(spec: &str) -> bool {
    is_stream(spec)
}

/// Any source by name: a live stream's URL, else a folder of images (at
/// `fps`) or a video file.
pub fn open_any(spec: &str, fps: Option<f64>) -> Result<Box<dyn FrameSource>, PipelineError> {
    if is_stream(spec) {
        Ok(Box::new(
            LiveStream::open(spec).map_err(|e| PipelineError(e.to_string()))?,
        ))
    } else {
        Ok(Box::new(open(Path::new(spec), fps)?))
    }
}
