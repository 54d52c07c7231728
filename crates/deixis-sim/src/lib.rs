//! # deixis-sim
//!
//! The simulator the selectors are measured on: a facade with a grid of
//! windows, a person of average proportions pointing with a straight arm, the
//! UAV's pinhole camera, and the errors of pose estimation, window detection
//! and monocular SLAM. It rebuilds the seed paper's experiments (Tables 2 and
//! 3) and writes observation logs with ground truth.
//!
//! ```
//! let p = deixis_sim::protocol::table2(1);
//! assert_eq!(p.trials.len(), 24 + 24 + 24 + 32);
//! ```
#![deny(missing_docs)]

pub mod body;
pub mod experiment;
pub mod facades;
pub mod geom;
pub mod human;
pub mod observe;
pub mod pixels;
pub mod protocol;
pub mod render;
pub mod scenario;
pub mod scene;
