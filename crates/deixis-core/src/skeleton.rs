//! The OpenPose BODY_25 skeleton. A joint with confidence 0 is missing, and
//! is `None` here: no arithmetic can swallow it.

/// Number of BODY_25 joints.
pub const JOINTS: usize = 25;

/// BODY_25 joint indices used by the selectors.
pub mod joint {
    /// Nose.
    pub const NOSE: usize = 0;
    /// Neck (P1 of the paper).
    pub const NECK: usize = 1;
    /// Right shoulder (P2).
    pub const R_SHOULDER: usize = 2;
    /// Right elbow (P3).
    pub const R_ELBOW: usize = 3;
    /// Right wrist (P4).
    pub const R_WRIST: usize = 4;
    /// Left shoulder (P5).
    pub const L_SHOULDER: usize = 5;
    /// Left elbow (P6).
    pub const L_ELBOW: usize = 6;
    /// Left wrist (P7).
    pub const L_WRIST: usize = 7;
    /// Mid-hip (P8).
    pub const MID_HIP: usize = 8;
    /// Right hip.
    pub const R_HIP: usize = 9;
    /// Right knee.
    pub const R_KNEE: usize = 10;
    /// Right ankle.
    pub const R_ANKLE: usize = 11;
    /// Left hip.
    pub const L_HIP: usize = 12;
    /// Left knee.
    pub const L_KNEE: usize = 13;
    /// Left ankle.
    pub const L_ANKLE: usize = 14;
    /// Right eye.
    pub const R_EYE: usize = 15;
    /// Left eye.
    pub const L_EYE: usize = 16;
}

/// One detected joint: image position in pixels and the detector's confidence
/// in (0, 1].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// u, pixels.
    pub x: f64,
    /// v, pixels.
    pub y: f64,
    /// Confidence, > 0.
    pub c: f64,
}

impl Keypoint {
    /// Euclidean pixel distance.
    #[inline]
    pub fn dist(&self, o: &Keypoint) -> f64 {
        (self.x - o.x).hypot(self.y - o.y)
    }
}

/// A BODY_25 skeleton.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Skeleton {
    /// Joints 0..24; `None` where missing.
    pub joints: [Option<Keypoint>; JOINTS],
}

/// Why 75 numbers do not make a skeleton.
#[derive(Debug, Clone, PartialEq)]
pub enum SkeletonError {
    /// Not 75 numbers.
    Length(usize),
    /// Element i is not finite.
    NotFinite(usize),
    /// Confidence at element i is negative.
    NegativeConfidence(usize),
}

impl std::fmt::Display for SkeletonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SkeletonError::Length(n) => write!(f, "expected 75 numbers (x, y, c for 25 joints), found {n}"),
            SkeletonError::NotFinite(i) => write!(f, "element {i} is not a finite number"),
            SkeletonError::NegativeConfidence(i) => write!(f, "element {i} is a negative confidence"),
        }
    }
}

impl Skeleton {
    /// From OpenPose's flat `[x0, y0, c0, x1, …]` array.
    pub fn from_flat(v: &[f64]) -> Result<Skeleton, SkeletonError> {
        if v.len() != 3 * JOINTS {
            return Err(SkeletonError::Length(v.len()));
        }
        let mut s = Skeleton::default();
        for j in 0..JOINTS {
            let (x, y, c) = (v[3 * j], v[3 * j + 1], v[3 * j + 2]);
            for (k, val) in [x, y, c].iter().enumerate() {
                if !val.is_finite() {
                    return Err(SkeletonError::NotFinite(3 * j + k));
                }
            }
            if c < 0.0 {
                return Err(SkeletonError::NegativeConfidence(3 * j + 2));
            }
            if c > 0.0 {
                s.joints[j] = Some(Keypoint { x, y, c });
            }
        }
        Ok(s)
    }

    /// OpenPose's flat array; missing joints are written `0, 0, 0`.
    pub fn to_flat(&self) -> [f64; 3 * JOINTS] {
        let mut out = [0.0; 3 * JOINTS];
        for (j, k) in self.joints.iter().enumerate() {
            if let Some(k) = k {
                out[3 * j] = k.x;
                out[3 * j + 1] = k.y;
                out[3 * j + 2] = k.c;
            }
        }
        out
    }

    /// Both shoulders moved down the torso (neck → mid-hip) by `drop` of its
    /// image length: from the shoulder keypoints to the arm's pivots (see
    /// [`crate::log::Keypoints`]). The neck stays. Unchanged without neck or
    /// mid-hip, or when `drop` is 0.
    pub fn shoulders_lowered(&self, drop: f64) -> Skeleton {
        let mut s = *self;
        if drop == 0.0 {
            return s;
        }
        let (Some(n), Some(h)) = (self.get(joint::NECK), self.get(joint::MID_HIP)) else {
            return s;
        };
        let (dx, dy) = (drop * (h.x - n.x), drop * (h.y - n.y));
        for j in [joint::R_SHOULDER, joint::L_SHOULDER] {
            if let Some(k) = &mut s.joints[j] {
                k.x += dx;
                k.y += dy;
            }
        }
        s
    }

    /// The shoulders moved apart along their line, each by `share` of its
    /// distance from their midpoint (which stays, and so does the neck).
    /// Nothing moves unless both shoulders are present.
    pub fn shoulders_widened(&self, share: f64) -> Skeleton {
        let mut s = *self;
        if share == 0.0 {
            return s;
        }
        let (Some(a), Some(b)) = (self.get(joint::R_SHOULDER), self.get(joint::L_SHOULDER)) else {
            return s;
        };
        let (mx, my) = (0.5 * (a.x + b.x), 0.5 * (a.y + b.y));
        for j in [joint::R_SHOULDER, joint::L_SHOULDER] {
            if let Some(q) = s.joints[j].as_mut() {
                q.x = mx + (1.0 + share) * (q.x - mx);
                q.y = my + (1.0 + share) * (q.y - my);
            }
        }
        s
    }

    /// The wrists moved out along the arm (the shoulder → wrist line in the
    /// image) by `reach(f)` torso lengths (neck → mid-hip in the image),
    /// where `f` is the arm's foreshortening as the image shows it: its
    /// length over the torso's, divided by the same ratio for the full arm
    /// (`arm_over_torso`, by side: right, left). A pose estimator that pulls
    /// a foreshortened arm's wrist towards its shoulder is put back. Nothing
    /// moves without a torso or for an arm of no length.
    pub fn wrists_reached(&self, arm_over_torso: [Option<f64>; 2], reach: impl Fn(f64) -> f64) -> Skeleton {
        let mut s = *self;
        let (Some(n), Some(h)) = (self.get(joint::NECK), self.get(joint::MID_HIP)) else {
            return s;
        };
        let torso = (h.x - n.x).hypot(h.y - n.y);
        if torso <= 1e-9 {
            return s;
        }
        let arms = [(joint::R_SHOULDER, joint::R_WRIST), (joint::L_SHOULDER, joint::L_WRIST)];
        for ((sj, wj), full) in arms.into_iter().zip(arm_over_torso) {
            let (Some(sh), Some(w), Some(full)) = (self.get(sj), s.joints[wj].as_mut(), full) else {
                continue;
            };
            let len = (w.x - sh.x).hypot(w.y - sh.y);
            if len <= 1e-9 || full <= 1e-9 {
                continue;
            }
            let k = reach(len / torso / full) * torso / len;
            w.x += k * (w.x - sh.x);
            w.y += k * (w.y - sh.y);
        }
        s
    }

    /// Joint j, if present.
    #[inline]
    pub fn get(&self, j: usize) -> Option<Keypoint> {
        self.joints.get(j).copied().flatten()
    }

    /// Number of present joints.
    pub fn present(&self) -> usize {
        self.joints.iter().filter(|j| j.is_some()).count()
    }

    /// Axis-aligned bounding box of present joints: `[x1, y1, x2, y2]`.
    pub fn bbox(&self) -> Option<[f64; 4]> {
        let mut b: Option<[f64; 4]> = None;
        for k in self.joints.iter().flatten() {
            b = Some(match b {
                None => [k.x, k.y, k.x, k.y],
                Some(b) => [b[0].min(k.x), b[1].min(k.y), b[2].max(k.x), b[3].max(k.y)],
            });
        }
        b
    }

    /// Area of [`Skeleton::bbox`], px².
    pub fn bbox_area(&self) -> f64 {
        self.bbox().map_or(0.0, |b| (b[2] - b[0]) * (b[3] - b[1]))
    }

    /// The share of the box `[x1, y1, x2, y2]` that this person's trunk and
    /// legs cover in the image: the body as capsules of radius
    /// [`BODY_RADIUS`] × the torso (neck→mid-hip) along neck→mid-hip, the
    /// shoulders, the hips, shoulder→hip on each side and hip→knee→ankle,
    /// sampled on an 8 × 8 grid of the box. The arms are left out: a
    /// pointing arm seen from behind lies over the window it points at.
    /// 0 without a neck and a mid-hip, or for an empty box.
    pub fn body_cover(&self, b: [f64; 4]) -> f64 {
        const SEGMENTS: [(usize, usize); 9] = [
            (joint::NECK, joint::MID_HIP),
            (joint::R_SHOULDER, joint::L_SHOULDER),
            (joint::R_HIP, joint::L_HIP),
            (joint::R_SHOULDER, joint::R_HIP),
            (joint::L_SHOULDER, joint::L_HIP),
            (joint::R_HIP, joint::R_KNEE),
            (joint::R_KNEE, joint::R_ANKLE),
            (joint::L_HIP, joint::L_KNEE),
            (joint::L_KNEE, joint::L_ANKLE),
        ];
        const GRID: usize = 8;
        let (Some(neck), Some(hip)) = (self.get(joint::NECK), self.get(joint::MID_HIP)) else {
            return 0.0;
        };
        let r = BODY_RADIUS * neck.dist(&hip);
        let (w, h) = (b[2] - b[0], b[3] - b[1]);
        if !(w > 0.0 && h > 0.0 && r > 0.0) {
            return 0.0;
        }
        let mut inside = 0usize;
        for i in 0..GRID {
            for j in 0..GRID {
                let x = b[0] + (i as f64 + 0.5) / GRID as f64 * w;
                let y = b[1] + (j as f64 + 0.5) / GRID as f64 * h;
                let on = SEGMENTS.iter().any(|&(a, c)| match (self.get(a), self.get(c)) {
                    (Some(a), Some(c)) => segment_distance([x, y], a, c) < r,
                    _ => false,
                });
                inside += usize::from(on);
            }
        }
        inside as f64 / (GRID * GRID) as f64
    }

    /// Whether the box `[x1, y1, x2, y2]` holds this person's whole torso in
    /// the image: the neck and the mid-hip both inside it. Seen from a drone
    /// above the user's chest, the line of sight through the torso meets the
    /// ground, not the facade, so such a box is the person, however little
    /// of it the trunk covers (legs out of the frame, arms raised). False
    /// without a neck or a mid-hip, or for an empty or NaN box.
    pub fn holds_torso(&self, b: [f64; 4]) -> bool {
        let inside = |k: Keypoint| k.x > b[0] && k.x < b[2] && k.y > b[1] && k.y < b[3];
        match (self.get(joint::NECK), self.get(joint::MID_HIP)) {
            (Some(n), Some(h)) => inside(n) && inside(h),
            _ => false,
        }
    }

    /// The point tracking follows: the neck, or when missing the mean of the
    /// present joints.
    pub fn anchor(&self) -> Option<[f64; 2]> {
        if let Some(n) = self.get(joint::NECK) {
            return Some([n.x, n.y]);
        }
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for k in self.joints.iter().flatten() {
            sx += k.x;
            sy += k.y;
            n += 1;
        }
        (n > 0).then(|| [sx / n as f64, sy / n as f64])
    }
}

/// The radius of the trunk and legs in [`Skeleton::body_cover`], a share of
/// the torso (neck→mid-hip): wide enough for clothes.
pub const BODY_RADIUS: f64 = 0.2;

/// The distance of `p` from the segment `a`–`b`, px.
fn segment_distance(p: [f64; 2], a: Keypoint, b: Keypoint) -> f64 {
    let (vx, vy) = (b.x - a.x, b.y - a.y);
    let l2 = vx * vx + vy * vy;
    let t = if l2 > 0.0 {
        (((p[0] - a.x) * vx + (p[1] - a.y) * vy) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p[0] - a.x - t * vx).hypot(p[1] - a.y - t * vy)
}

/// The joints of one arm: shoulder, elbow, wrist.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arm {
    /// Joints 2, 3, 4.
    Right,
    /// Joints 5, 6, 7.
    Left,
}

impl Arm {
    /// (shoulder, elbow, wrist) indices.
    pub fn joints(self) -> [usize; 3] {
        match self {
            Arm::Right => [joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST],
            Arm::Left => [joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST],
        }
    }
}

/// The pointing arm as `paper-methods.md` pins it: of the usable arms (its
/// three joints, neck and mid-hip present), the one whose shoulder→wrist vector
/// makes the larger angle with neck→mid-hip; ties go to the right arm.
pub fn pointing_arm(s: &Skeleton) -> Option<Arm> {
    let neck = s.get(joint::NECK)?;
    let hip = s.get(joint::MID_HIP)?;
    let torso = [hip.x - neck.x, hip.y - neck.y];
    let angle = |arm: Arm| -> Option<f64> {
        let [sh, el, wr] = arm.joints();
        let (sh, _el, wr) = (s.get(sh)?, s.get(el)?, s.get(wr)?);
        let a = [wr.x - sh.x, wr.y - sh.y];
        let cross = a[0] * torso[1] - a[1] * torso[0];
        let dot = a[0] * torso[0] + a[1] * torso[1];
        Some(cross.abs().atan2(dot))
    };
    match (angle(Arm::Right), angle(Arm::Left)) {
        (Some(r), Some(l)) => Some(if l > r { Arm::Left } else { Arm::Right }),
        (Some(_), None) => Some(Arm::Right),
        (None, Some(_)) => Some(Arm::Left),
        (None, None) => None,
    }
}

/// The angle (radians) of each arm's shoulder→wrist with the torso
/// (neck→mid-hip, or the image's down when either is missing): `[right, left]`,
/// `None` for an arm without shoulder or wrist. A hanging arm makes about 0,
/// a pointing one more.
pub fn arm_angles(s: &Skeleton) -> [Option<f64>; 2] {
    let torso = match (s.get(joint::NECK), s.get(joint::MID_HIP)) {
        (Some(n), Some(h)) if n.dist(&h) > 0.0 => [h.x - n.x, h.y - n.y],
        _ => [0.0, 1.0],
    };
    let angle = |arm: Arm| -> Option<f64> {
        let [sh, _, wr] = arm.joints();
        let (a, b) = (s.get(sh)?, s.get(wr)?);
        let v = [b.x - a.x, b.y - a.y];
        Some(
            (v[0] * torso[1] - v[1] * torso[0])
                .abs()
                .atan2(v[0] * torso[0] + v[1] * torso[1]),
        )
    };
    [angle(Arm::Right), angle(Arm::Left)]
}
