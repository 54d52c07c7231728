//! The simulated person: BODY_25 joints in 3D from average proportions
//! (`deixis_core::anthropometry`), standing, with one arm pointing, both arms
//! open (T-pose) or both hanging.

use crate::geom::{unit, V3};
use deixis_core::anthropometry::{pose_arm_with, standing_body_with, Proportions};
use deixis_core::skeleton::{joint, JOINTS};

/// What the arms do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pose {
    /// Both arms hang.
    Hanging,
    /// Both arms straight out in the frontal plane.
    TPose,
    /// One arm points along `dir` (world frame); the other hangs.
    Point {
        /// The right arm (else the left).
        right: bool,
        /// Unit direction, world frame.
        dir: V3,
    },
}

/// A standing person.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Human {
    /// Ground position (x, y), m.
    pub position_m: [f64; 2],
    /// Heading, rad: 0 faces +y (the building), positive turns towards +x.
    pub heading_rad: f64,
    /// Stature, m.
    pub height_m: f64,
    /// Arms.
    pub pose: Pose,
    /// How the person's segments depart from the average.
    pub proportions: Proportions,
}

/// A hanging right arm, body frame: down, a little out and forward (the
/// left arm's mirrors x).
pub const HANG: V3 = [0.12, 0.05, -0.99];

impl Human {
    /// World position of a body-frame point.
    pub fn body_to_world(&self, p: V3) -> V3 {
        let (s, c) = self.heading_rad.sin_cos();
        // body x (right) → (c, −s, 0); body y (forward) → (s, c, 0).
        [
            self.position_m[0] + p[0] * c + p[1] * s,
            self.position_m[1] - p[0] * s + p[1] * c,
            p[2],
        ]
    }

    /// Body-frame direction of a world direction.
    pub fn dir_to_body(&self, d: V3) -> V3 {
        let (s, c) = self.heading_rad.sin_cos();
        [d[0] * c - d[1] * s, d[0] * s + d[1] * c, d[2]]
    }

    /// World direction of a body-frame direction.
    pub fn dir_to_world(&self, d: V3) -> V3 {
        let (s, c) = self.heading_rad.sin_cos();
        [d[0] * c + d[1] * s, -d[0] * s + d[1] * c, d[2]]
    }

    /// The 25 joints in the world frame, m.
    pub fn joints(&self) -> [V3; JOINTS] {
        let h = self.height_m;
        let p = &self.proportions;
        let mut j = standing_body_with(h, p);
        let (rd, ld) = match self.pose {
            Pose::Hanging => (unit(HANG), unit([-HANG[0], HANG[1], HANG[2]])),
            Pose::TPose => ([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            Pose::Point { right, dir } => {
                let d = unit(self.dir_to_body(dir));
                if right {
                    (d, unit([-HANG[0], HANG[1], HANG[2]]))
                } else {
                    (unit(HANG), d)
                }
            }
        };
        pose_arm_with(&mut j, true, rd, h, p);
        pose_arm_with(&mut j, false, ld, h, p);
        let mut out = [[0.0; 3]; JOINTS];
        for (o, p) in out.iter_mut().zip(j.iter()) {
            *o = self.body_to_world(*p);
        }
        out
    }

    /// The true pointing ray (shoulder, unit direction along the straight
    /// arm) of the pointing arm, or of the right arm in the T-pose.
    pub fn arm_ray(&self) -> Option<(V3, V3)> {
        let j = self.joints();
        let (s, w) = match self.pose {
            Pose::Hanging => return None,
            Pose::TPose => (joint::R_SHOULDER, joint::R_WRIST),
            Pose::Point { right: true, .. } => (joint::R_SHOULDER, joint::R_WRIST),
            Pose::Point { right: false, .. } => (joint::L_SHOULDER, joint::L_WRIST),
        };
        Some((j[s], unit(crate::geom::sub(j[w], j[s]))))
    }

    /// Whether `target` is on the person's right (or straight ahead): the
    /// side whose arm points at it.
    pub fn on_right(&self, target: V3) -> bool {
        let rel = crate::geom::sub(target, [self.position_m[0], self.position_m[1], 0.0]);
        self.dir_to_body(rel)[0] >= 0.0
    }
}
