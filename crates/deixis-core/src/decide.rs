//! The temporal decision (seed paper: "we consider a 4 s-window to identify
//! the Mode and make a decision"): each frame votes for a window or for none;
//! the mode wins; a tie goes to the candidate voted most recently.

/// Votes of one decision window. Candidates are window ids; `None` is "none".
#[derive(Debug, Clone, Default)]
pub struct Votes {
    // (candidate, count, frame index of the latest vote)
    tally: Vec<(Option<u32>, usize, usize)>,
    frame: usize,
}

impl Votes {
    /// Clears the tally, keeping its memory.
    pub fn reset(&mut self) {
        self.tally.clear();
        self.frame = 0;
    }

    /// Records the next frame's vote.
    pub fn vote(&mut self, c: Option<u32>) {
        self.frame += 1;
        let f = self.frame;
        match self.tally.iter_mut().find(|e| e.0 == c) {
            Some(e) => {
                e.1 += 1;
                e.2 = f;
            }
            None => self.tally.push((c, 1, f)),
        }
    }

    /// Frames voted.
    pub fn frames(&self) -> usize {
        self.frame
    }

    /// The mode; ties to the most recent vote. `None` (no votes) is "none".
    pub fn winner(&self) -> Option<u32> {
        self.tally
            .iter()
            .max_by(|a, b| a.1.cmp(&b.1).then(a.2.cmp(&b.2)))
            .and_then(|e| e.0)
    }

    /// (candidate, count) pairs.
    pub fn counts(&self) -> impl Iterator<Item = (Option<u32>, usize)> + '_ {
        self.tally.iter().map(|e| (e.0, e.1))
    }
}
