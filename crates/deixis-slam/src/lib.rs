//! # deixis-slam
//!
//! The monocular SLAM stage of deixis, in the manner of ORB-SLAM (Mur-Artal
//! et al. 2015): ORB features ([`orb`]), two-view initialisation choosing
//! between the essential matrix and a homography ([`initialise`]), tracking
//! by constant velocity, projection search and P3P RANSAC with motion-only
//! bundle adjustment ([`pnp`], [`system`]), and local mapping in a second
//! thread: triangulation, culling and local bundle adjustment ([`mapping`],
//! [`ba`]). Each frame gives its pose, tracking state and the map points it
//! sees as `[u, v, depth]` for the observation log. Also what every SLAM
//! evaluation needs: TUM trajectories (`timestamp tx ty tz qx qy qz qw`, the
//! pose `world_from_camera`), association by time, the Sim(3) alignment of
//! Umeyama (1991) and the absolute trajectory error.
//!
//! ```
//! use deixis_slam::trajectory::{parse_tum, align_and_ate};
//! let gt = parse_tum("0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 1 1 0 0 0 0 1\n3 0 1 1 0 0 0 1\n", "gt").unwrap();
//! // The same path at half the scale, shifted: Sim(3) alignment removes both.
//! let est = parse_tum("0 5 5 5 0 0 0 1\n1 5.5 5 5 0 0 0 1\n2 5.5 5.5 5 0 0 0 1\n3 5 5.5 5.5 0 0 0 1\n", "est").unwrap();
//! let r = align_and_ate(&est, &gt, 0.01).unwrap();
//! assert!(r.rmse_m < 1e-9 && (r.scale - 2.0).abs() < 1e-9);
//! ```
#![deny(missing_docs)]

pub mod ba;
pub mod geometry;
pub mod homography;
pub mod initialise;
pub mod map;
pub mod mapping;
pub mod orb;
pub mod pnp;
pub mod system;
pub mod trajectory;
pub mod two_view;
