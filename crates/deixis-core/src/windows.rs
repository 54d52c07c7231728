//! Window identities over frames. Boxes that carry an `id` keep it; boxes
//! without one are associated with the tracks of earlier frames by overlap
//! and get stable track names (`t1`, `t2`, … in order of first sight).

use crate::log::WindowBox;
use std::collections::HashMap;

/// Interns window names as small integers, so per-frame code handles no
/// strings.
#[derive(Debug, Clone, Default)]
pub struct Names {
    names: Vec<String>,
    index: HashMap<String, u32>,
}

impl Names {
    /// The id of `name`, adding it when new.
    pub fn intern(&mut self, name: &str) -> u32 {
        if let Some(&i) = self.index.get(name) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push(name.to_string());
        self.index.insert(name.to_string(), i);
        i
    }
    /// The name of id `i`.
    pub fn name(&self, i: u32) -> &str {
        self.names.get(i as usize).map_or("?", String::as_str)
    }
}

/// Minimum IoU for a box to continue a track.
pub const TRACK_IOU: f64 = 0.3;

#[derive(Debug, Clone)]
struct Track {
    id: u32,
    last: [f64; 4],
    seen_frame: usize,
}

/// Gives every box of every frame a window id.
#[derive(Debug, Clone, Default)]
pub struct WindowAssociator {
    tracks: Vec<Track>,
    frame: usize,
    next: usize,
    // Scratch: (iou, box index, track index) candidates and claimed flags.
    cand: Vec<(f64, usize, usize)>,
    box_done: Vec<bool>,
    track_done: Vec<bool>,
}

impl WindowAssociator {
    /// Writes into `ids` the id of each box of `boxes`.
    pub fn assign(&mut self, boxes: &[WindowBox], names: &mut Names, ids: &mut Vec<u32>) {
        ids.clear();
        ids.resize(boxes.len(), u32::MAX);
        self.frame += 1;
        self.cand.clear();
        self.box_done.clear();
        self.box_done.resize(boxes.len(), false);
        self.track_done.clear();
        self.track_done.resize(self.tracks.len(), false);
        for (bi, b) in boxes.iter().enumerate() {
            if let Some(name) = &b.id {
                ids[bi] = names.intern(name);
                self.box_done[bi] = true;
                continue;
            }
            for (ti, t) in self.tracks.iter().enumerate() {
                let tb = WindowBox {
                    x1: t.last[0],
                    y1: t.last[1],
                    x2: t.last[2],
                    y2: t.last[3],
                    score: None,
                    id: None,
                };
                let iou = b.iou(&tb);
                if iou >= TRACK_IOU {
                    self.cand.push((iou, bi, ti));
                }
            }
        }
        // Greedy: best overlaps first; ties by box then track order.
        self.cand
            .sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        for &(_, bi, ti) in &self.cand {
            if self.box_done[bi] || self.track_done[ti] {
                continue;
            }
            self.box_done[bi] = true;
            self.track_done[ti] = true;
            ids[bi] = self.tracks[ti].id;
            let b = &boxes[bi];
            self.tracks[ti].last = [b.x1, b.y1, b.x2, b.y2];
            self.tracks[ti].seen_frame = self.frame;
        }
        for (bi, b) in boxes.iter().enumerate() {
            if self.box_done[bi] {
                continue;
            }
            self.next += 1;
            let id = names.intern(&format!("t{}", self.next));
            ids[bi] = id;
            self.tracks.push(Track {
                id,
                last: [b.x1, b.y1, b.x2, b.y2],
                seen_frame: self.frame,
            });
        }
    }
}
