//! # deixis-core
//!
//! The selection engine of deixis: which window of a building a person points
//! at, from what a drone's single camera saw. It reads and writes the
//! observation log (the seam between perception and selection), tracks the
//! user, smooths keypoints, runs a selector (the seed paper's `paper-2d` and
//! `paper-3d`, and our `fused-ray`), decides over a time window and scores
//! decisions with the paper's metrics.
//!
//! ```
//! use deixis_core::{log, engine::{Engine, SelectOptions}, calibration::Calibration};
//! let text = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23}}
//! {"trial":"a","t":0.0,"people":[],"windows":[],"map_points":[]}"#;
//! let log = log::read_log(text).unwrap();
//! let cal = Calibration::general(&log.header.camera, None);
//! let mut decisions = Vec::new();
//! Engine::new(SelectOptions::default()).run(&log.header, &cal, &log.frames, |_| {}, |d| decisions.push(d));
//! assert_eq!(decisions[0].window, None); // nobody in view: no window
//! ```
#![deny(missing_docs)]

pub mod anthropometry;
pub mod arm_fit;
pub mod calibration;
pub mod camera;
pub mod confidence;
pub mod decide;
pub mod engine;
pub mod error;
pub mod gesture;
pub mod hold;
mod json;
pub mod log;
pub mod metrics;
pub mod openpose;
pub mod select;
pub mod skeleton;
pub mod testdata;
pub mod tracking;
pub mod windows;
pub mod yolo;

pub use error::FormatError;
