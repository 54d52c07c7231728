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
    // Side of the grid's cells this frame, px.
    cell: f64,
    // Scratch: (iou, box index, track index) candidates and claimed flags.
    cand: Vec<(f64, usize, usize)>,
    box_done: Vec<bool>,
    track_done: Vec<bool>,
    // Scratch of the track grid: (cell key, track index) sorted, the tracks
    // larger than a cell, and box sizes.
    grid: Vec<(u64, usize)>,
    big: Vec<usize>,
    sizes: Vec<f64>,
}

/// Cell key of a grid position (both halves as unsigned 32-bit).
fn cell_key(cx: i64, cy: i64) -> u64 {
    ((cx as u32 as u64) << 32) | (cy as u32 as u64)
}

impl WindowAssociator {
    /// Buckets the tracks by the grid cell of their centre; the cell is
    /// twice the median track side, and tracks larger than a cell are kept
    /// apart (checked against every box). Association stays near-linear in
    /// the boxes and tracks instead of their product.
    fn index_tracks(&mut self) {
        self.sizes.clear();
        self.sizes.extend(
            self.tracks
                .iter()
                .map(|t| (t.last[2] - t.last[0]).max(t.last[3] - t.last[1])),
        );
        let mid = self.sizes.len() / 2;
        let median = if self.sizes.is_empty() {
            1.0
        } else {
            *self.sizes.select_nth_unstable_by(mid, f64::total_cmp).1
        };
        self.cell = (2.0 * median).max(1.0);
        let cell = self.cell;
        self.grid.clear();
        self.big.clear();
        for (ti, t) in self.tracks.iter().enumerate() {
            let side = (t.last[2] - t.last[0]).max(t.last[3] - t.last[1]);
            let (cx, cy) = (
                0.5 * (t.last[0] + t.last[2]) / cell,
                0.5 * (t.last[1] + t.last[3]) / cell,
            );
            if side > cell || !cx.is_finite() || !cy.is_finite() || cx.abs() > 1e9 || cy.abs() > 1e9 {
                self.big.push(ti);
            } else {
                self.grid.push((cell_key(cx.floor() as i64, cy.floor() as i64), ti));
            }
        }
        self.grid.sort_unstable();
    }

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
        self.index_tracks();
        let cell = self.cell;
        for (bi, b) in boxes.iter().enumerate() {
            if let Some(name) = &b.id {
                ids[bi] = names.intern(name);
                self.box_done[bi] = true;
                continue;
            }
            let consider = |ti: usize, cand: &mut Vec<(f64, usize, usize)>| {
                let t = &self.tracks[ti];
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
                    cand.push((iou, bi, ti));
                }
            };
            for &ti in &self.big {
                consider(ti, &mut self.cand);
            }
            // A track of at most a cell a side that overlaps the box has its
            // centre within half a cell of it.
            let (gx0, gx1) = (
                ((b.x1 - 0.5 * cell) / cell).floor(),
                ((b.x2 + 0.5 * cell) / cell).floor(),
            );
            let (gy0, gy1) = (
                ((b.y1 - 0.5 * cell) / cell).floor(),
                ((b.y2 + 0.5 * cell) / cell).floor(),
            );
            if !(gx0.is_finite() && gx1.is_finite() && gy0.is_finite() && gy1.is_finite())
                || (gx1 - gx0 + 1.0) * (gy1 - gy0 + 1.0) > self.grid.len() as f64
            {
                // Fewer tracks than cells to look in: look at them all.
                for &(_, ti) in &self.grid {
                    consider(ti, &mut self.cand);
                }
                continue;
            }
            for gx in gx0 as i64..=gx1 as i64 {
                for gy in gy0 as i64..=gy1 as i64 {
                    let k = cell_key(gx, gy);
                    let start = self.grid.partition_point(|e| e.0 < k);
                    for &(kk, ti) in &self.grid[start..] {
                        if kk != k {
                            break;
                        }
                        consider(ti, &mut self.cand);
                    }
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
