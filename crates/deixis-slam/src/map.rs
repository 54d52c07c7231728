//! The map: keyframes (a pose and the features of one frame), map points
//! (a position, a descriptor, the keyframes that see it) and the searches
//! that relate a frame's features to them.

use crate::geometry::{Intrinsics, Se3};
use crate::orb::{hamming, Descriptor};
use nalgebra::Vector3;
use std::sync::Arc;

/// Hamming distance under which two descriptors may be the same point
/// (ORB-SLAM's `TH_HIGH`).
pub const TH_HIGH: u32 = 100;
/// Strict Hamming threshold (ORB-SLAM's `TH_LOW`).
pub const TH_LOW: u32 = 50;

/// The pyramid's scale step, as [`crate::orb::OrbParams`]'s default: a
/// keypoint of level l is measured to σ = 1.2^l px.
pub const LEVEL_SCALE: f64 = 1.2;

/// One keypoint, undistorted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// Undistorted pixel x.
    pub u: f64,
    /// Undistorted pixel y.
    pub v: f64,
    /// Pyramid level.
    pub level: u8,
}

impl Keypoint {
    /// σ of its position, px (the level's scale).
    #[inline]
    pub fn sigma(&self) -> f64 {
        LEVEL_SCALE.powi(i32::from(self.level))
    }

    /// 1 / σ², the weight of its reprojection error.
    #[inline]
    pub fn inv_sigma2(&self) -> f64 {
        1.0 / (self.sigma() * self.sigma())
    }
}

/// A grid over the image for radius searches: cell `c` holds
/// `index[start[c]..start[c + 1]]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Grid {
    cell: f64,
    cols: usize,
    rows: usize,
    start: Vec<u32>,
    index: Vec<u32>,
}

impl Grid {
    /// The grid of `kps` over a `width` × `height` image.
    pub fn new(kps: &[Keypoint], width: usize, height: usize, cell: f64) -> Grid {
        let cols = ((width as f64 / cell).ceil() as usize).max(1);
        let rows = ((height as f64 / cell).ceil() as usize).max(1);
        let cell_of = |k: &Keypoint| -> Option<usize> {
            let (cx, cy) = ((k.u / cell).floor(), (k.v / cell).floor());
            (cx >= 0.0 && cy >= 0.0 && (cx as usize) < cols && (cy as usize) < rows)
                .then(|| cy as usize * cols + cx as usize)
        };
        let mut count = vec![0u32; cols * rows + 1];
        for k in kps {
            if let Some(c) = cell_of(k) {
                count[c + 1] += 1;
            }
        }
        for c in 0..cols * rows {
            count[c + 1] += count[c];
        }
        let mut fill = count.clone();
        let mut index = vec![0u32; count[cols * rows] as usize];
        for (i, k) in kps.iter().enumerate() {
            if let Some(c) = cell_of(k) {
                index[fill[c] as usize] = i as u32;
                fill[c] += 1;
            }
        }
        Grid {
            cell,
            cols,
            rows,
            start: count,
            index,
        }
    }

    /// Calls `f` with every keypoint index in the cells touching the square
    /// of half-side `r` around (u, v).
    pub fn around(&self, u: f64, v: f64, r: f64, mut f: impl FnMut(usize)) {
        if self.cols == 0 || !(u.is_finite() && v.is_finite()) {
            return;
        }
        let c0 = ((u - r) / self.cell).floor().max(0.0) as usize;
        let c1 = (((u + r) / self.cell).floor().max(0.0) as usize).min(self.cols - 1);
        let r0 = ((v - r) / self.cell).floor().max(0.0) as usize;
        let r1 = (((v + r) / self.cell).floor().max(0.0) as usize).min(self.rows - 1);
        for row in r0..=r1 {
            for col in c0..=c1 {
                let c = row * self.cols + col;
                for &i in &self.index[self.start[c] as usize..self.start[c + 1] as usize] {
                    f(i as usize);
                }
            }
        }
    }
}

/// The features of one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Features {
    /// Keypoints.
    pub kps: Vec<Keypoint>,
    /// Their descriptors.
    pub desc: Vec<Descriptor>,
    /// Radius-search grid.
    pub grid: Grid,
    /// Image width, px.
    pub width: usize,
    /// Image height, px.
    pub height: usize,
}

/// A keyframe.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyFrame {
    /// Index of the frame it was made from.
    pub frame: usize,
    /// `camera_from_world`.
    pub pose: Se3,
    /// Its features (shared with the frame it was made from).
    pub features: Arc<Features>,
    /// The map point of each keypoint, if any.
    pub points: Vec<Option<usize>>,
}

/// A map point.
#[derive(Debug, Clone, PartialEq)]
pub struct MapPoint {
    /// Position in the world.
    pub pos: Vector3<f64>,
    /// Descriptor: the most distinctive of its observations' ([`Map::refresh_descriptor`]).
    pub desc: Descriptor,
    /// Observations: (keyframe, keypoint).
    pub obs: Vec<(usize, usize)>,
    /// The keyframe that created it.
    pub first_kf: usize,
    /// Frames in whose view it was predicted to be.
    pub visible: u32,
    /// Frames in which it was matched.
    pub found: u32,
    /// Culled.
    pub bad: bool,
}

/// The new index of each entry when those whose `keep` is false go and the
/// rest close up in order (`None`: gone).
pub fn renumbering(keep: impl IntoIterator<Item = bool>) -> Vec<Option<usize>> {
    let mut next = 0;
    keep.into_iter()
        .map(|k| {
            k.then(|| {
                next += 1;
                next - 1
            })
        })
        .collect()
}

/// Renumbers the index `id` of each entry of `v` by `map` (from
/// [`renumbering`]); an entry whose index is gone goes too.
pub fn renumber<T>(v: &mut Vec<T>, map: &[Option<usize>], id: impl Fn(&mut T) -> &mut usize) {
    v.retain_mut(|e| {
        let i = id(e);
        match map[*i] {
            Some(k) => {
                *i = k;
                true
            }
            None => false,
        }
    });
}

/// Keyframes and map points.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Map {
    /// Keyframes, in order of creation.
    pub keyframes: Vec<KeyFrame>,
    /// Map points (culled ones stay, flagged `bad`, so that ids are stable).
    pub points: Vec<MapPoint>,
}

impl Map {
    /// Adds an observation of point `p` by keyframe `kf` at keypoint `kp`.
    pub fn observe(&mut self, p: usize, kf: usize, kp: usize) {
        if let (Some(pt), Some(k)) = (self.points.get_mut(p), self.keyframes.get_mut(kf)) {
            if k.points.get(kp).is_some_and(|s| s.is_none()) && !pt.obs.iter().any(|o| o.0 == kf) {
                k.points[kp] = Some(p);
                pt.obs.push((kf, kp));
                self.refresh_descriptor(p);
            }
        }
    }

    /// Sets point `p`'s descriptor to the most distinctive of its
    /// observations' (ORB-SLAM's choice): the one with the least median
    /// Hamming distance to the others (the earliest on a tie).
    pub fn refresh_descriptor(&mut self, p: usize) {
        let Some(pt) = self.points.get(p) else { return };
        let descs: Vec<Descriptor> = pt
            .obs
            .iter()
            .filter_map(|&(kf, kp)| self.keyframes.get(kf).and_then(|k| k.features.desc.get(kp)).copied())
            .collect();
        if descs.len() < 2 {
            return;
        }
        let mut best = (u32::MAX, descs[0]);
        let mut row = Vec::with_capacity(descs.len());
        for a in &descs {
            row.clear();
            row.extend(descs.iter().map(|b| hamming(a, b)));
            row.sort_unstable();
            let median = row[(row.len() - 1) / 2];
            if median < best.0 {
                best = (median, *a);
            }
        }
        self.points[p].desc = best.1;
    }

    /// Removes the observation of point `p` by keyframe `kf`.
    pub fn forget(&mut self, p: usize, kf: usize) {
        let Some(pt) = self.points.get_mut(p) else { return };
        if let Some(at) = pt.obs.iter().position(|o| o.0 == kf) {
            let (_, kp) = pt.obs.remove(at);
            if let Some(slot) = self.keyframes.get_mut(kf).and_then(|k| k.points.get_mut(kp)) {
                *slot = None;
            }
        }
        if self.points[p].obs.len() < 2 {
            self.cull(p);
        } else {
            self.refresh_descriptor(p);
        }
    }

    /// Culls a point and frees its keypoints.
    pub fn cull(&mut self, p: usize) {
        let Some(pt) = self.points.get_mut(p) else { return };
        pt.bad = true;
        let obs = std::mem::take(&mut pt.obs);
        for (kf, kp) in obs {
            if let Some(slot) = self.keyframes.get_mut(kf).and_then(|k| k.points.get_mut(kp)) {
                *slot = None;
            }
        }
    }

    /// Keyframes that share points with `kf`, most shared first (ties by
    /// index), with the count.
    pub fn covisible(&self, kf: usize) -> Vec<(usize, usize)> {
        let mut count = vec![0usize; self.keyframes.len()];
        if let Some(k) = self.keyframes.get(kf) {
            for p in k.points.iter().flatten() {
                for &(o, _) in &self.points[*p].obs {
                    count[o] += 1;
                }
            }
        }
        let mut out: Vec<(usize, usize)> = count
            .iter()
            .enumerate()
            .filter(|&(i, &c)| i != kf && c > 0)
            .map(|(i, &c)| (i, c))
            .collect();
        out.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        out
    }

    /// Drops the keyframes whose `keep` is false (missing entries keep
    /// theirs), their observations, and every point that is then culled or
    /// seen by fewer than two keyframes; renumbers what stays in order.
    /// Returns the new index of each old keyframe and of each old point
    /// (`None`: dropped). What memory a long flight's map takes is then
    /// bounded by the keyframes kept.
    pub fn compact(&mut self, keep: &[bool]) -> (Vec<Option<usize>>, Vec<Option<usize>>) {
        let kf_map = renumbering((0..self.keyframes.len()).map(|i| keep.get(i).copied().unwrap_or(true)));
        let pt_map = renumbering(
            self.points
                .iter()
                .map(|p| !p.bad && p.obs.iter().filter(|o| kf_map[o.0].is_some()).count() >= 2),
        );
        // `retain` visits the entries once each, in order.
        let mut i = 0;
        self.points.retain(|_| {
            i += 1;
            pt_map[i - 1].is_some()
        });
        for p in &mut self.points {
            renumber(&mut p.obs, &kf_map, |o| &mut o.0);
            p.first_kf = kf_map[p.first_kf].unwrap_or(0);
        }
        let mut i = 0;
        self.keyframes.retain(|_| {
            i += 1;
            kf_map[i - 1].is_some()
        });
        for k in &mut self.keyframes {
            for slot in &mut k.points {
                *slot = slot.and_then(|p| pt_map[p]);
            }
        }
        (kf_map, pt_map)
    }

    /// Good points of the map.
    pub fn good_points(&self) -> usize {
        self.points.iter().filter(|p| !p.bad).count()
    }
}

/// Matches map points to a frame's features by projecting them with `pose`:
/// for each point, the nearest descriptor among keypoints within `radius`
/// px (scaled by the keypoint's level) under `max_dist`, and the best point
/// per keypoint. Fills `matched[kp] = Some((point, distance))` where empty or
/// worse; returns how many points found a keypoint.
#[allow(clippy::too_many_arguments)]
pub fn search_by_projection(
    k: &Intrinsics,
    f: &Features,
    pose: &Se3,
    map: &Map,
    candidates: &[usize],
    radius: f64,
    max_dist: u32,
    matched: &mut [Option<(usize, u32)>],
) -> usize {
    let mut n = 0;
    for &p in candidates {
        let mp = &map.points[p];
        if mp.bad {
            continue;
        }
        let c = pose.apply(&mp.pos);
        let Some([u, v]) = k.project(&c) else { continue };
        if u < 0.0 || v < 0.0 || u >= f.width as f64 || v >= f.height as f64 {
            continue;
        }
        let (mut best, mut best_i, mut second) = (u32::MAX, usize::MAX, u32::MAX);
        let r_max = radius * LEVEL_SCALE.powi(4);
        f.grid.around(u, v, r_max, |i| {
            let kp = &f.kps[i];
            let r = radius * kp.sigma();
            if (kp.u - u).abs() > r || (kp.v - v).abs() > r {
                return;
            }
            if matched[i].is_some_and(|(q, _)| q == p) {
                return;
            }
            let d = hamming(&mp.desc, &f.desc[i]);
            if d < best {
                second = best;
                best = d;
                best_i = i;
            } else if d < second {
                second = d;
            }
        });
        if best_i == usize::MAX || best > max_dist || (second != u32::MAX && f64::from(best) > 0.9 * f64::from(second))
        {
            continue;
        }
        match matched[best_i] {
            Some((_, d)) if d <= best => {}
            _ => {
                if matched[best_i].is_none() {
                    n += 1;
                }
                matched[best_i] = Some((p, best));
            }
        }
    }
    n
}

/// Matches a frame's descriptors to the descriptors of `points` (brute
/// force, nearest under `max_dist` and Lowe's ratio); the best point per
/// keypoint. Returns (keypoint, point) pairs.
pub fn search_by_descriptor(
    f: &Features,
    map: &Map,
    points: &[usize],
    max_dist: u32,
    ratio: f64,
) -> Vec<(usize, usize)> {
    let mut best_for_kp: Vec<Option<(usize, u32)>> = vec![None; f.kps.len()];
    for &p in points {
        let mp = &map.points[p];
        if mp.bad {
            continue;
        }
        let (mut b1, mut b1i, mut b2) = (u32::MAX, usize::MAX, u32::MAX);
        for (i, d) in f.desc.iter().enumerate() {
            let h = hamming(&mp.desc, d);
            if h < b1 {
                b2 = b1;
                b1 = h;
                b1i = i;
            } else if h < b2 {
                b2 = h;
            }
        }
        if b1i == usize::MAX || b1 > max_dist || (b2 != u32::MAX && f64::from(b1) >= ratio * f64::from(b2)) {
            continue;
        }
        if best_for_kp[b1i].is_none_or(|(_, d)| b1 < d) {
            best_for_kp[b1i] = Some((p, b1));
        }
    }
    best_for_kp
        .iter()
        .enumerate()
        .filter_map(|(i, m)| m.map(|(p, _)| (i, p)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A keyframe with one keypoint of descriptor `d`.
    fn keyframe(d: Descriptor) -> KeyFrame {
        let kps = vec![Keypoint {
            u: 10.0,
            v: 10.0,
            level: 0,
        }];
        KeyFrame {
            frame: 0,
            pose: Se3::default(),
            features: Arc::new(Features {
                grid: Grid::new(&kps, 64, 64, 16.0),
                kps,
                desc: vec![d],
                width: 64,
                height: 64,
            }),
            points: vec![None],
        }
    }

    #[test]
    fn a_point_takes_its_most_distinctive_descriptor() {
        // Observed first as an outlier (64 bits set), then as three
        // descriptors one bit each from the centre's (all zero), then as the
        // centre: the centre has the least median distance to the others (1
        // bit; the three 2 bits, the outlier 64 or more).
        let bit = |b: u32| -> Descriptor { [1 << b, 0, 0, 0, 0, 0, 0, 0] };
        let descs: [Descriptor; 5] = [[0, u32::MAX, u32::MAX, 0, 0, 0, 0, 0], bit(0), bit(1), bit(2), [0; 8]];
        let mut map = Map {
            keyframes: descs.iter().map(|&d| keyframe(d)).collect(),
            points: vec![MapPoint {
                pos: Vector3::new(0.0, 0.0, 1.0),
                desc: descs[0],
                obs: Vec::new(),
                first_kf: 0,
                visible: 1,
                found: 1,
                bad: false,
            }],
        };
        // One observation: its own descriptor is kept.
        map.observe(0, 0, 0);
        assert_eq!(map.points[0].desc, descs[0]);
        for kf in 1..5 {
            map.observe(0, kf, 0);
        }
        assert_eq!(map.points[0].desc, descs[4]);
        // Losing the centre recomputes it: the three tie (median 2 bits),
        // the earliest observed is taken.
        map.forget(0, 4);
        assert_eq!(map.points[0].desc, descs[1]);
    }

    #[test]
    fn compacting_drops_keyframes_and_the_points_they_leave_alone() {
        let point = |obs: Vec<(usize, usize)>, bad: bool| MapPoint {
            pos: Vector3::new(0.0, 0.0, 1.0),
            desc: [0; 8],
            obs,
            first_kf: 1,
            visible: 1,
            found: 1,
            bad,
        };
        let mut kfs: Vec<KeyFrame> = (0..4).map(|_| keyframe([0; 8])).collect();
        for k in &mut kfs {
            k.points = vec![None; 3];
        }
        // Point 0 in keyframes 0 and 1 (left with one: dropped), point 1 in
        // 1, 2, 3 (stays, as 0), point 2 culled earlier (dropped),
        // point 3 in 2 and 3 (stays, as 1).
        let obs = [
            vec![(0, 0), (1, 0)],
            vec![(1, 1), (2, 1), (3, 1)],
            vec![],
            vec![(2, 2), (3, 2)],
        ];
        let mut map = Map {
            keyframes: kfs,
            points: obs.iter().enumerate().map(|(i, o)| point(o.clone(), i == 2)).collect(),
        };
        for (p, o) in obs.iter().enumerate() {
            for &(kf, kp) in o {
                map.keyframes[kf].points[kp] = Some(p);
            }
        }
        let (kf_map, pt_map) = map.compact(&[false, true]);
        assert_eq!(kf_map, vec![None, Some(0), Some(1), Some(2)]);
        assert_eq!(pt_map, vec![None, Some(0), None, Some(1)]);
        assert_eq!(map.keyframes.len(), 3);
        assert_eq!(map.points[0].obs, vec![(0, 1), (1, 1), (2, 1)]);
        assert_eq!(map.points[0].first_kf, 0);
        assert_eq!(map.points[1].obs, vec![(1, 2), (2, 2)]);
        assert_eq!(map.keyframes[0].points, vec![None, Some(0), None]);
        assert_eq!(map.keyframes[1].points, vec![None, Some(0), Some(1)]);
        // Every observation names a keypoint that names the point back.
        for (p, pt) in map.points.iter().enumerate() {
            for &(kf, kp) in &pt.obs {
                assert_eq!(map.keyframes[kf].points[kp], Some(p));
            }
        }
    }
}
