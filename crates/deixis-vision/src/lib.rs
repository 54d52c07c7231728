//! # deixis-vision
//!
//! Perception from images. For now the model-independent half of window
//! detection: the letterbox that fits a frame to a network's square input and
//! maps boxes back, the decoders of the YOLOv5 and YOLOv8 output layouts,
//! non-maximum suppression, and COCO-style average precision. The networks
//! themselves (a window detector we train, the pose model) are to come.
//!
//! ```
//! use deixis_vision::detect::{Letterbox, nms, Candidate};
//! let lb = Letterbox::new(856, 480, 320);
//! let (x, y) = lb.to_input(428.0, 240.0);
//! assert_eq!(lb.to_image(x, y), (428.0, 240.0));
//! let kept = nms(vec![Candidate { b: [0.0, 0.0, 10.0, 10.0], score: 0.9, class: 0 }, Candidate { b: [1.0, 1.0, 10.0, 10.0], score: 0.8, class: 0 }], 0.5);
//! assert_eq!(kept.len(), 1);
//! ```
#![deny(missing_docs)]

pub mod ap;
pub mod blazepose;
pub mod detect;
pub mod draw;
pub mod eval;
pub mod infer;
pub mod media;
pub mod movenet;
pub mod onnx;
pub mod pose;
pub mod refine;
pub mod stream;
pub mod tflite;
pub mod windows;
