//! The simulated person: BODY_25 joints in 3D from average proportions
//! (`deixis_core::anthropometry`), standing, with one arm pointing, both arms
//! open (T-pose), both hanging, or a gesture that is not pointing (waving,
//! marshalling signals, …), some moving over time.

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
    /// A movement that is not pointing (the negative trials of gesture
    /// recognition), some of it moving over time.
    Gesture(Gesture),
}

/// Movements that are not pointing: everyday ones and aircraft marshalling
/// signals (ICAO Annex 2, Appendix 1), as arm directions over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gesture {
    /// The forearm raised and swept side to side at 1.5 Hz.
    Wave {
        /// The waving arm is the right one.
        right: bool,
    },
    /// Both arms straight up.
    BothUp,
    /// Both arms straight out in front, apart.
    BothOut,
    /// Arms crossed in front of the chest.
    ArmsCrossed,
    /// Both hands on the head.
    HandsOnHead,
    /// A hand at the ear.
    PhoneCall {
        /// With the right hand.
        right: bool,
    },
    /// Arms swinging as in walking, 1 Hz.
    Walk,
    /// Marshalling "move left" (right arm out to the side, the left beckoning
    /// overhead); `right: false` is "move right", mirrored.
    MoveSide {
        /// The arm held out is the right one.
        right: bool,
    },
    /// Marshalling "hover": both arms out horizontally, palms down.
    Hover,
    /// Marshalling "move upwards": arms out to the sides, forearms beckoning up.
    MoveUp,
    /// Marshalling "land": arms crossed and extended downwards in front.
    Land,
    /// Marshalling "wave off": both arms waving overhead.
    WaveOff,
}

impl Gesture {
    /// Every gesture, once.
    pub const ALL: [Gesture; 15] = [
        Gesture::Wave { right: true },
        Gesture::Wave { right: false },
        Gesture::BothUp,
        Gesture::BothOut,
        Gesture::ArmsCrossed,
        Gesture::HandsOnHead,
        Gesture::PhoneCall { right: true },
        Gesture::PhoneCall { right: false },
        Gesture::Walk,
        Gesture::MoveSide { right: true },
        Gesture::MoveSide { right: false },
        Gesture::Hover,
        Gesture::MoveUp,
        Gesture::Land,
        Gesture::WaveOff,
    ];

    /// A short name for trial names.
    pub fn name(self) -> &'static str {
        match self {
            Gesture::Wave { right: true } => "wave-right",
            Gesture::Wave { right: false } => "wave-left",
            Gesture::BothUp => "both-up",
            Gesture::BothOut => "both-out",
            Gesture::ArmsCrossed => "arms-crossed",
            Gesture::HandsOnHead => "hands-on-head",
            Gesture::PhoneCall { right: true } => "phone-right",
            Gesture::PhoneCall { right: false } => "phone-left",
            Gesture::Walk => "walk",
            Gesture::MoveSide { right: true } => "move-left",
            Gesture::MoveSide { right: false } => "move-right",
            Gesture::Hover => "hover",
            Gesture::MoveUp => "move-up",
            Gesture::Land => "land",
            Gesture::WaveOff => "wave-off",
        }
    }

    /// Whether the gesture moves over time.
    pub fn moves(self) -> bool {
        matches!(
            self,
            Gesture::Wave { .. } | Gesture::Walk | Gesture::MoveSide { .. } | Gesture::MoveUp | Gesture::WaveOff
        )
    }

    /// (upper arm, forearm) unit directions in the body frame (x right, y
    /// forward, z up) of the right and the left arm at time `t` seconds.
    pub fn arms_at(self, t: f64) -> [(V3, V3); 2] {
        use std::f64::consts::TAU;
        let hang = (unit(HANG), unit(HANG));
        // Mirror a right-arm pair to the left.
        let m = |(u, f): (V3, V3)| ([-u[0], u[1], u[2]], [-f[0], f[1], f[2]]);
        let both = |r: (V3, V3)| [r, m(r)];
        let one = |right: bool, a: (V3, V3)| if right { [a, m(hang)] } else { [hang, m(a)] };
        let sweep = |hz: f64, phase: f64| (TAU * hz * t + phase).sin();
        match self {
            Gesture::Wave { right } => {
                let th = 0.6 * sweep(1.5, 0.0);
                one(right, (unit([0.7, 0.1, 0.7]), unit([th.sin(), 0.1, th.cos()])))
            }
            Gesture::BothUp => both((unit([0.12, 0.05, 1.0]), unit([0.12, 0.05, 1.0]))),
            Gesture::BothOut => both((unit([0.45, 1.0, 0.1]), unit([0.45, 1.0, 0.1]))),
            Gesture::ArmsCrossed => both((unit([0.15, 0.35, -0.92]), unit([-0.95, 0.3, 0.1]))),
            Gesture::HandsOnHead => both((unit([0.85, 0.1, 0.5]), unit([-0.75, 0.0, 0.65]))),
            Gesture::PhoneCall { right } => one(right, (unit([0.25, 0.45, -0.85]), unit([-0.35, -0.25, 0.9]))),
            Gesture::Walk => {
                let a = 0.45 * sweep(1.0, 0.0);
                let swing = |a: f64| {
                    let u = unit([HANG[0], a.sin(), -a.cos()]);
                    let f = unit([HANG[0], (a + 0.3).sin(), -(a + 0.3).cos()]);
                    (u, f)
                };
                [swing(a), m(swing(-a))]
            }
            Gesture::MoveSide { right } => {
                let out = ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]);
                let ph = 0.5 + 0.5 * sweep(1.2, 0.0);
                let beckon = (unit([0.6, 0.1, 0.8]), unit([-ph.sin(), 0.1, ph.cos()]));
                if right {
                    [out, m(beckon)]
                } else {
                    [beckon, m(out)]
                }
            }
            Gesture::Hover => both((unit([1.0, 0.15, 0.0]), unit([1.0, 0.15, 0.0]))),
            Gesture::MoveUp => {
                let ps = 0.9 * (0.5 + 0.5 * sweep(1.0, 0.0));
                both(([1.0, 0.0, 0.0], unit([ps.cos(), 0.0, ps.sin()])))
            }
            Gesture::Land => both((unit([-0.2, 0.5, -0.85]), unit([-0.4, 0.45, -0.8]))),
            Gesture::WaveOff => {
                let th = -0.5 + 0.8 * (0.5 + 0.5 * sweep(1.5, 0.0));
                both((unit([0.5, 0.05, 0.85]), unit([th.sin(), 0.05, th.cos()])))
            }
        }
    }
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

/// Places one arm: the upper arm along `upper`, the forearm along `fore`
/// (body frame, unit), with the person's segment lengths; a straight arm has
/// the two equal (as `pose_arm_with` places it).
fn pose_arm_bent(j: &mut [V3; JOINTS], right: bool, (upper, fore): (V3, V3), h: f64, p: &Proportions) {
    pose_arm_with(j, right, upper, h, p);
    if upper != fore {
        let (e, w) = if right {
            (joint::R_ELBOW, joint::R_WRIST)
        } else {
            (joint::L_ELBOW, joint::L_WRIST)
        };
        let fo = deixis_core::anthropometry::FOREARM * h * p.forearm;
        j[w] = [j[e][0] + fo * fore[0], j[e][1] + fo * fore[1], j[e][2] + fo * fore[2]];
    }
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

    /// The 25 joints in the world frame, m (a moving gesture at t = 0).
    pub fn joints(&self) -> [V3; JOINTS] {
        self.joints_at(0.0)
    }

    /// The 25 joints at time `t` seconds into the trial, world frame, m.
    pub fn joints_at(&self, t: f64) -> [V3; JOINTS] {
        let h = self.height_m;
        let p = &self.proportions;
        let mut j = standing_body_with(h, p);
        let straight = |d: V3| (d, d);
        let [r, l] = match self.pose {
            Pose::Hanging => [straight(unit(HANG)), straight(unit([-HANG[0], HANG[1], HANG[2]]))],
            Pose::TPose => [straight([1.0, 0.0, 0.0]), straight([-1.0, 0.0, 0.0])],
            Pose::Point { right, dir } => {
                let d = unit(self.dir_to_body(dir));
                if right {
                    [straight(d), straight(unit([-HANG[0], HANG[1], HANG[2]]))]
                } else {
                    [straight(unit(HANG)), straight(d)]
                }
            }
            Pose::Gesture(g) => g.arms_at(t),
        };
        pose_arm_bent(&mut j, true, r, h, p);
        pose_arm_bent(&mut j, false, l, h, p);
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
            Pose::Hanging | Pose::Gesture(_) => return None,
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
