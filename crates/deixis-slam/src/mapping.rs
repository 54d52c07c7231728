//! Local mapping, run for each new keyframe on a snapshot of the map (in a
//! second thread): new points triangulated against the covisible keyframes,
//! recent points culled when tracking rarely finds them, local bundle
//! adjustment over the keyframe, its neighbours and their points. The result
//! is a list of changes that the tracker merges at a fixed frame, so that the
//! output does not depend on thread timing.

use crate::ba::{Edge, Problem};
use crate::geometry::{parallax, triangulate, Intrinsics, Se3};
use crate::map::{Map, MapPoint, TH_LOW};
use crate::orb::hamming;
use crate::pnp::CHI2_2D;
use nalgebra::{Matrix3, Vector3};

/// Settings of local mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MappingParams {
    /// Covisible keyframes used for triangulation and adjustment.
    pub neighbours: usize,
    /// Covisible keyframes searched for new points.
    pub triangulation_neighbours: usize,
    /// Levenberg–Marquardt iterations before and after outlier removal.
    pub ba_iterations: (usize, usize),
    /// Smallest parallax of a new point, degrees.
    pub min_parallax_deg: f64,
}

impl Default for MappingParams {
    fn default() -> Self {
        MappingParams {
            neighbours: 10,
            triangulation_neighbours: 6,
            ba_iterations: (5, 10),
            // ORB-SLAM: cos parallax < 0.9998.
            min_parallax_deg: 1.15,
        }
    }
}

/// Changes made by local mapping.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Changes {
    /// New points; their `obs` name the keypoints they take.
    pub new_points: Vec<MapPoint>,
    /// Adjusted keyframe poses.
    pub poses: Vec<(usize, Se3)>,
    /// Adjusted point positions.
    pub positions: Vec<(usize, Vector3<f64>)>,
    /// Observations found to be outliers: (point, keyframe).
    pub outliers: Vec<(usize, usize)>,
    /// Points culled.
    pub culled: Vec<usize>,
}

impl Changes {
    /// Applies the changes to the map they were computed from (or to one
    /// that has since only gained tracking statistics).
    pub fn apply(&self, map: &mut Map) {
        for &(kf, pose) in &self.poses {
            if let Some(k) = map.keyframes.get_mut(kf) {
                k.pose = pose;
            }
        }
        for &(p, x) in &self.positions {
            if let Some(pt) = map.points.get_mut(p) {
                pt.pos = x;
            }
        }
        for &(p, kf) in &self.outliers {
            map.forget(p, kf);
        }
        for &p in &self.culled {
            map.cull(p);
        }
        for np in &self.new_points {
            let free = np.obs.iter().all(|&(kf, kp)| {
                map.keyframes
                    .get(kf)
                    .and_then(|k| k.points.get(kp))
                    .is_some_and(|s| s.is_none())
            });
            if !free {
                continue;
            }
            let id = map.points.len();
            let mut pt = np.clone();
            pt.obs.clear();
            map.points.push(pt);
            for &(kf, kp) in &np.obs {
                map.observe(id, kf, kp);
            }
        }
    }
}

fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}

/// Local mapping for keyframe `kf` of `map`.
pub fn local_mapping(map: &Map, kf: usize, k: &Intrinsics, p: &MappingParams) -> Changes {
    let mut ch = Changes::default();
    let Some(cur) = map.keyframes.get(kf) else { return ch };
    // Neighbours: covisible keyframes, else the latest ones.
    let mut neigh: Vec<usize> = map.covisible(kf).iter().take(p.neighbours).map(|c| c.0).collect();
    for i in (0..map.keyframes.len()).rev() {
        if neigh.len() >= 2 {
            break;
        }
        if i != kf && !neigh.contains(&i) {
            neigh.push(i);
        }
    }
    // Culling of recent points (ORB-SLAM's MapPointCulling): found in under
    // a quarter of the frames that should see them, or two keyframes old and
    // still seen by only two.
    for (i, pt) in map.points.iter().enumerate() {
        if pt.bad || pt.first_kf + 3 < kf {
            continue;
        }
        let ratio = f64::from(pt.found) / f64::from(pt.visible.max(1));
        if (pt.visible > 0 && ratio < 0.25) || (kf >= pt.first_kf + 2 && pt.obs.len() <= 2) {
            ch.culled.push(i);
        }
    }
    // Triangulation against each neighbour.
    let fc = &cur.features;
    let c1 = cur.pose.centre();
    let med_depth = |kfi: usize| -> f64 {
        let kk = &map.keyframes[kfi];
        let mut d: Vec<f64> = kk
            .points
            .iter()
            .flatten()
            .map(|&q| kk.pose.apply(&map.points[q].pos).z)
            .filter(|z| *z > 0.0)
            .collect();
        if d.is_empty() {
            return f64::INFINITY;
        }
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    };
    let mut taken_cur: Vec<bool> = cur.points.iter().map(|s| s.is_some()).collect();
    let cos_min = p.min_parallax_deg.to_radians().cos();
    for &n in neigh.iter().take(p.triangulation_neighbours) {
        let other = &map.keyframes[n];
        let c2 = other.pose.centre();
        let baseline = (c2 - c1).norm();
        if baseline / med_depth(n) < 0.01 {
            continue;
        }
        // x_other = R12 x_cur + t12; essential E = [t]× R.
        let rel = other.pose.compose(&cur.pose.inverse());
        let e = skew(&rel.t) * rel.r;
        let fo = &other.features;
        let mut taken_other: Vec<bool> = other.points.iter().map(|s| s.is_some()).collect();
        // For each free keypoint of the new keyframe, the best free keypoint
        // of the neighbour near its epipolar line.
        let mut best_other: Vec<Option<(usize, u32)>> = vec![None; fo.kps.len()];
        for (i, kp) in fc.kps.iter().enumerate() {
            if taken_cur[i] {
                continue;
            }
            let x1 = k.normalise(kp.u, kp.v);
            let l = e * Vector3::new(x1[0], x1[1], 1.0);
            let ln = (l.x * l.x + l.y * l.y).sqrt();
            if ln <= 0.0 {
                continue;
            }
            let (mut bd, mut bj) = (TH_LOW + 1, usize::MAX);
            for (j, kq) in fo.kps.iter().enumerate() {
                if taken_other[j] {
                    continue;
                }
                let x2 = k.normalise(kq.u, kq.v);
                let dist = (l.x * x2[0] + l.y * x2[1] + l.z).abs() / ln * k.fx;
                if dist * dist * kq.inv_sigma2() > 3.841 {
                    continue;
                }
                let h = hamming(&fc.desc[i], &fo.desc[j]);
                if h < bd {
                    bd = h;
                    bj = j;
                }
            }
            if bj != usize::MAX && best_other[bj].is_none_or(|(_, d)| bd < d) {
                best_other[bj] = Some((i, bd));
            }
        }
        for (j, m) in best_other.iter().enumerate() {
            let Some((i, _)) = *m else { continue };
            if taken_cur[i] || taken_other[j] {
                continue;
            }
            let (a, b) = (&fc.kps[i], &fo.kps[j]);
            let (x1, x2) = (k.normalise(a.u, a.v), k.normalise(b.u, b.v));
            let Some(x) = triangulate(&cur.pose, &other.pose, x1, x2) else {
                continue;
            };
            let (y1, y2) = (cur.pose.apply(&x), other.pose.apply(&x));
            if y1.z <= 0.0 || y2.z <= 0.0 {
                continue;
            }
            if parallax(&x, &c1, &c2).cos() > cos_min {
                continue;
            }
            let err = |y: &Vector3<f64>, kp: &crate::map::Keypoint| -> f64 {
                k.project(y).map_or(f64::INFINITY, |q| {
                    ((q[0] - kp.u).powi(2) + (q[1] - kp.v).powi(2)) * kp.inv_sigma2()
                })
            };
            if err(&y1, a) > CHI2_2D || err(&y2, b) > CHI2_2D {
                continue;
            }
            taken_cur[i] = true;
            taken_other[j] = true;
            ch.new_points.push(MapPoint {
                pos: x,
                desc: fc.desc[i],
                obs: vec![(kf, i), (n, j)],
                first_kf: kf,
                visible: 1,
                found: 1,
                bad: false,
            });
        }
    }
    // Local bundle adjustment: the keyframe and its neighbours free, other
    // keyframes that see their points fixed; the first keyframe always fixed
    // (gauge).
    let mut local: Vec<usize> = vec![kf];
    local.extend(neigh.iter().copied());
    let mut pb = Problem::default();
    let mut cam_slot = vec![usize::MAX; map.keyframes.len()];
    for &l in &local {
        cam_slot[l] = pb.cameras.len();
        pb.cameras.push(map.keyframes[l].pose);
        pb.fixed.push(l == 0);
    }
    let culled: std::collections::BTreeSet<usize> = ch.culled.iter().copied().collect();
    let mut pt_ids: Vec<usize> = Vec::new();
    let mut pt_slot = std::collections::BTreeMap::new();
    for &l in &local {
        for q in map.keyframes[l].points.iter().flatten() {
            if !map.points[*q].bad && !culled.contains(q) && !pt_slot.contains_key(q) {
                pt_slot.insert(*q, pt_ids.len());
                pt_ids.push(*q);
            }
        }
    }
    for &q in &pt_ids {
        pb.points.push(map.points[q].pos);
    }
    // One edge per observation; `edge_of` names its (point, keyframe), the
    // point usize::MAX for a new one.
    let mut edge_of: Vec<(usize, usize)> = Vec::new();
    let edge = |o: usize, kp: usize, slot: usize, cam_slot: &[usize]| {
        let kpt = &map.keyframes[o].features.kps[kp];
        Edge {
            camera: cam_slot[o],
            point: slot,
            pixel: [kpt.u, kpt.v],
            inv_sigma2: kpt.inv_sigma2(),
        }
    };
    for (slot, &q) in pt_ids.iter().enumerate() {
        for &(o, kp) in &map.points[q].obs {
            if cam_slot[o] == usize::MAX {
                cam_slot[o] = pb.cameras.len();
                pb.cameras.push(map.keyframes[o].pose);
                pb.fixed.push(true);
            }
            pb.edges.push(edge(o, kp, slot, &cam_slot));
            edge_of.push((q, o));
        }
    }
    // New points join the adjustment too.
    let first_new = pb.points.len();
    for np in &ch.new_points {
        let slot = pb.points.len();
        pb.points.push(np.pos);
        for &(o, kp) in &np.obs {
            pb.edges.push(edge(o, kp, slot, &cam_slot));
            edge_of.push((usize::MAX, o));
        }
    }
    if pb.fixed.iter().all(|&f| !f) {
        if let Some(f) = pb.fixed.first_mut() {
            *f = true;
        }
    }
    let mut active = vec![true; pb.edges.len()];
    pb.optimise(k, &active, p.ba_iterations.0);
    let err = pb.errors2(k);
    for (a, e) in active.iter_mut().zip(&err) {
        *a = *e < CHI2_2D;
    }
    pb.optimise(k, &active, p.ba_iterations.1);
    let err = pb.errors2(k);
    let mut bad_new = vec![false; ch.new_points.len()];
    for (i, e) in err.iter().enumerate() {
        if *e < CHI2_2D {
            continue;
        }
        let (q, o) = edge_of[i];
        if q == usize::MAX {
            bad_new[pb.edges[i].point - first_new] = true;
        } else {
            ch.outliers.push((q, o));
        }
    }
    for &l in &local {
        if l != 0 {
            ch.poses.push((l, pb.cameras[cam_slot[l]]));
        }
    }
    for (slot, &q) in pt_ids.iter().enumerate() {
        ch.positions.push((q, pb.points[slot]));
    }
    let mut kept = Vec::with_capacity(ch.new_points.len());
    for (i, mut np) in std::mem::take(&mut ch.new_points).into_iter().enumerate() {
        if !bad_new[i] {
            np.pos = pb.points[first_new + i];
            kept.push(np);
        }
    }
    ch.new_points = kept;
    ch
}
