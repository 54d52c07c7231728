//! User tracking and keypoint smoothing (seed paper, "Discussion"): the
//! biggest skeleton of the first frame is the user; after that, the skeleton
//! nearest the user's previous position. Each keypoint is then the mean of
//! its last N present values.

use crate::skeleton::{arm_angles, Keypoint, Skeleton, JOINTS};

/// Follows the user over the frames of one trial.
///
/// The paper's rule (the default) always takes the nearest skeleton, so a
/// frame in which the user is not detected hands the track to a bystander for
/// good. [`UserTracker::gated`] refuses a nearest skeleton farther than the
/// user's torso length (twice, times the frames since the user was last seen): the
/// user is then missing in that frame, and the track waits for them.
#[derive(Debug, Clone, Default)]
pub struct UserTracker {
    prev: Option<[f64; 2]>,
    gated: bool,
    torso_px: f64,
    missing: usize,
}

/// Smallest gate of the gated tracker, px: keypoint noise alone moves a
/// skeleton's anchor by a few pixels.
pub const MIN_GATE_PX: f64 = 20.0;

/// An arm this far from the torso (35°) is raised: the gated tracker's first
/// pick prefers a person pointing.
pub const RAISED_ARM_RAD: f64 = 35.0 * std::f64::consts::PI / 180.0;

/// The gate in torso lengths: a skeleton whose neck is missing is anchored
/// at the mean of its joints, about one torso below, so one is too tight.
pub const GATE_TORSOS: f64 = 2.0;

impl UserTracker {
    /// The paper's tracker.
    pub fn paper() -> UserTracker {
        UserTracker::default()
    }

    /// The gated tracker.
    pub fn gated() -> UserTracker {
        UserTracker {
            gated: true,
            ..UserTracker::default()
        }
    }

    /// Starts afresh (first frame of a trial).
    pub fn reset(&mut self) {
        self.prev = None;
        self.torso_px = 0.0;
        self.missing = 0;
    }

    /// Index of the user among `people`, or `None` when nobody is usable.
    pub fn pick(&mut self, people: &[Skeleton]) -> Option<usize> {
        let best = match self.prev {
            None => {
                // Biggest skeleton; the first one on ties. The gated tracker
                // looks first among those with an arm raised: the user is the
                // one pointing.
                let raised = |p: &Skeleton| arm_angles(p).iter().flatten().any(|&a| a > RAISED_ARM_RAD);
                let any_raised = self.gated && people.iter().any(|p| p.anchor().is_some() && raised(p));
                let mut best: Option<(usize, f64)> = None;
                for (i, p) in people.iter().enumerate() {
                    if p.anchor().is_none() || (any_raised && !raised(p)) {
                        continue;
                    }
                    let a = p.bbox_area();
                    if best.is_none_or(|(_, b)| a > b) {
                        best = Some((i, a));
                    }
                }
                best.map(|b| b.0)
            }
            Some(prev) => {
                let mut best: Option<(usize, f64)> = None;
                for (i, p) in people.iter().enumerate() {
                    let Some(a) = p.anchor() else { continue };
                    let d = (a[0] - prev[0]).hypot(a[1] - prev[1]);
                    if best.is_none_or(|(_, b)| d < b) {
                        best = Some((i, d));
                    }
                }
                best.map(|b| b.0)
            }
        };
        let best = match (best, self.prev) {
            (b, Some(prev)) if self.gated => {
                let gate = (GATE_TORSOS * self.torso_px * (1 + self.missing) as f64).max(MIN_GATE_PX);
                let kept = b.filter(|&i| {
                    let a = people[i].anchor().unwrap_or(prev);
                    (a[0] - prev[0]).hypot(a[1] - prev[1]) <= gate
                });
                // The user is the one pointing: when the followed skeleton
                // has no arm raised and another one has, follow that one (the
                // track started on a bystander, or the user was missed).
                let raised = |p: &Skeleton| arm_angles(p).iter().flatten().any(|&a| a > RAISED_ARM_RAD);
                match kept {
                    Some(i) if raised(&people[i]) => Some(i),
                    _ => people
                        .iter()
                        .enumerate()
                        .filter(|(_, p)| p.anchor().is_some() && raised(p))
                        .max_by(|a, b| a.1.bbox_area().total_cmp(&b.1.bbox_area()))
                        .map(|(i, _)| i)
                        .or(kept),
                }
            }
            (b, _) => b,
        };
        match best {
            Some(i) => {
                self.prev = people[i].anchor();
                self.missing = 0;
                let s = &people[i];
                self.torso_px = match (
                    s.get(crate::skeleton::joint::NECK),
                    s.get(crate::skeleton::joint::MID_HIP),
                ) {
                    (Some(n), Some(h)) => n.dist(&h),
                    // No torso seen: a third of the skeleton's height, about
                    // a torso for a standing person.
                    _ => s
                        .bbox()
                        .map_or(self.torso_px, |b| ((b[3] - b[1]) / 3.0).max(self.torso_px)),
                };
            }
            None => self.missing += 1,
        }
        best
    }
}

/// Mean of the last N present values of each keypoint. A keypoint missing in
/// the current frame stays missing (so `N = 1` is no smoothing at all).
#[derive(Debug, Clone)]
pub struct Smoother {
    n: usize,
    // Ring buffers, JOINTS × n, and how many values each holds.
    buf: Vec<Keypoint>,
    len: [usize; JOINTS],
    head: [usize; JOINTS],
}

impl Smoother {
    /// A smoother over the last `n` values (`n` ≥ 1; 0 is taken as 1).
    pub fn new(n: usize) -> Smoother {
        let n = n.max(1);
        Smoother {
            n,
            buf: vec![Keypoint { x: 0.0, y: 0.0, c: 0.0 }; n * JOINTS],
            len: [0; JOINTS],
            head: [0; JOINTS],
        }
    }

    /// Forgets the history (first frame of a trial).
    pub fn reset(&mut self) {
        self.len = [0; JOINTS];
        self.head = [0; JOINTS];
    }

    /// Feeds the current raw skeleton and returns the smoothed one.
    pub fn push(&mut self, raw: &Skeleton) -> Skeleton {
        let mut out = Skeleton::default();
        for j in 0..JOINTS {
            let Some(k) = raw.joints[j] else { continue };
            let ring = &mut self.buf[j * self.n..(j + 1) * self.n];
            ring[self.head[j]] = k;
            self.head[j] = (self.head[j] + 1) % self.n;
            self.len[j] = (self.len[j] + 1).min(self.n);
            let m = self.len[j];
            let (mut sx, mut sy, mut sc) = (0.0, 0.0, 0.0);
            // The filled slots are the m most recent ones; when m < n they are
            // the first m slots of the ring.
            for v in ring.iter().take(m) {
                sx += v.x;
                sy += v.y;
                sc += v.c;
            }
            let m = m as f64;
            out.joints[j] = Some(Keypoint {
                x: sx / m,
                y: sy / m,
                c: sc / m,
            });
        }
        out
    }
}
