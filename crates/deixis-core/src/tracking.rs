//! User tracking and keypoint smoothing (seed paper, "Discussion"): the
//! biggest skeleton of the first frame is the user; after that, the skeleton
//! nearest the user's previous position. Each keypoint is then the mean of
//! its last N present values.

use crate::skeleton::{Keypoint, Skeleton, JOINTS};

/// Follows the user over the frames of one trial.
#[derive(Debug, Clone, Default)]
pub struct UserTracker {
    prev: Option<[f64; 2]>,
}

impl UserTracker {
    /// Starts afresh (first frame of a trial).
    pub fn reset(&mut self) {
        self.prev = None;
    }

    /// Index of the user among `people`, or `None` when nobody is usable.
    pub fn pick(&mut self, people: &[Skeleton]) -> Option<usize> {
        let best = match self.prev {
            None => {
                // Biggest skeleton; the first one on ties.
                let mut best: Option<(usize, f64)> = None;
                for (i, p) in people.iter().enumerate() {
                    if p.anchor().is_none() {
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
        if let Some(i) = best {
            self.prev = people[i].anchor();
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
