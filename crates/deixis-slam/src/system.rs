//! The monocular SLAM: frames in, per-frame pose, tracking state and the
//! frame's map points out.
//!
//! Each frame: ORB features are extracted and undistorted; before the map
//! exists, two frames with enough parallax initialise it ([`crate::initialise`]);
//! then the pose is predicted by a constant-velocity model, the local map is
//! projected and matched, and the pose found by P3P in RANSAC and refined
//! (motion-only bundle adjustment). When that fails the frame is matched by
//! descriptor to the reference keyframe's points, and when even that fails
//! tracking is lost: the next frames try to relocalise against the whole
//! map, and after `reset_after_lost` frames the map is dropped and
//! initialised anew. Keyframes go to local mapping in a second thread, whose
//! changes are merged after the next frame's features are extracted — at the
//! same point of the sequence whatever the threads' timing, so the output is
//! deterministic.

use crate::geometry::{Intrinsics, Se3};
use crate::initialise::{initialise, InitParams};
use crate::map::{
    renumber, search_by_descriptor, search_by_projection, Features, Grid, KeyFrame, Keypoint, Map, MapPoint, TH_HIGH,
};
use crate::mapping::{local_mapping, Changes, MappingParams};
use crate::orb::{extract, match_descriptors, Gray, OrbParams};
use crate::pnp::{pnp_ransac, refine_pose, Observation, PnpParams};
use deixis_core::camera::{Camera, Distortion};
use nalgebra::Rotation3;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Tracking state of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    /// No map yet (waiting for two frames with enough parallax).
    NotInitialised,
    /// The map was made from this frame and an earlier one.
    Initialised,
    /// Pose tracked against the map.
    Tracking,
    /// Tracking failed on this frame.
    Lost,
}

impl State {
    /// The name used in output: `not_initialised`, `initialised`,
    /// `tracking`, `lost`.
    pub fn name(self) -> &'static str {
        match self {
            State::NotInitialised => "not_initialised",
            State::Initialised => "initialised",
            State::Tracking => "tracking",
            State::Lost => "lost",
        }
    }

    /// Whether the frame has a pose.
    pub fn has_pose(self) -> bool {
        matches!(self, State::Initialised | State::Tracking)
    }
}

/// What the SLAM says of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameResult {
    /// Index of the frame (0, 1, …).
    pub index: usize,
    /// Tracking state.
    pub state: State,
    /// `camera_from_world`, when tracked.
    pub pose: Option<Se3>,
    /// The map points matched in this frame: `[u, v, depth]`, the point's
    /// projection (undistorted pixels) and camera-frame depth, map units.
    pub map_points: Vec<[f64; 3]>,
    /// Whether the frame became a keyframe.
    pub keyframe: bool,
    /// Features extracted.
    pub features: usize,
    /// Times the map has been reset (re-initialised) so far.
    pub resets: usize,
    /// On the frame that initialised the map: the earlier frame it was
    /// initialised with, which is the map's origin (identity pose).
    pub initialised_from: Option<usize>,
    /// Keyframes in the map after this frame.
    pub keyframes_in_map: usize,
    /// Entries of the map's point table after this frame (good points and
    /// culled ones not yet compacted away).
    pub points_in_map: usize,
}

impl FrameResult {
    /// `world_from_camera`, when tracked.
    pub fn world_from_camera(&self) -> Option<Se3> {
        self.pose.map(|p| p.inverse())
    }

    /// `world_from_camera` as the observation log writes it (centre and
    /// unit quaternion, map units), when tracked.
    pub fn camera_pose(&self) -> Option<deixis_core::log::CameraPose> {
        self.world_from_camera().map(|w| deixis_core::log::CameraPose {
            t: [w.t.x, w.t.y, w.t.z],
            q: w.quaternion_xyzw(),
        })
    }
}

/// Errors of the SLAM's input.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SlamError {
    /// A frame whose size is not the camera's.
    #[error("frame {index} is {width}x{height}, the camera is {cam_w}x{cam_h}")]
    FrameSize {
        /// Frame index.
        index: usize,
        /// Frame width.
        width: usize,
        /// Frame height.
        height: usize,
        /// Camera width.
        cam_w: u32,
        /// Camera height.
        cam_h: u32,
    },
    /// The camera is not a camera.
    #[error("camera: {0}")]
    Camera(String),
}

/// Settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlamParams {
    /// ORB extraction.
    pub orb: OrbParams,
    /// Initialisation.
    pub init: InitParams,
    /// Local mapping.
    pub mapping: MappingParams,
    /// Fewest matches between the two initialisation frames.
    pub init_min_matches: usize,
    /// Search radius of the local map projection, px at level 0.
    pub search_radius_px: f64,
    /// Fewest pose inliers for a tracked frame.
    pub min_inliers: usize,
    /// A keyframe at the latest after this many frames.
    pub max_keyframe_gap: usize,
    /// Lost frames after which the map is dropped and initialised again.
    pub reset_after_lost: usize,
    /// Run local mapping in a second thread (the output is the same either way).
    pub threaded: bool,
    /// Keep at most this many keyframes (0: all): when a new one would
    /// exceed it, the oldest go, with the points only they saw, so that a
    /// long flight's map, and the time and memory a frame takes, stay
    /// bounded (`deixis live` keeps 40). Poses already tracked against a
    /// dropped keyframe stay in the trajectory as they were last adjusted.
    pub max_keyframes: usize,
    /// Keep every tracked frame's pose for [`Slam::trajectory`] (`deixis
    /// slam`); off, nothing grows per frame (`deixis live`).
    pub keep_trajectory: bool,
}

impl Default for SlamParams {
    fn default() -> Self {
        SlamParams {
            orb: OrbParams::default(),
            init: InitParams::default(),
            mapping: MappingParams::default(),
            init_min_matches: 100,
            search_radius_px: 15.0,
            min_inliers: 30,
            max_keyframe_gap: 30,
            reset_after_lost: 30,
            threaded: true,
            max_keyframes: 0,
            keep_trajectory: true,
        }
    }
}

impl SlamParams {
    /// For a live stream of any length (`deixis live`): the defaults with
    /// at most 40 keyframes and no trajectory kept, so that neither the
    /// map nor anything else grows with the flight's length.
    pub fn live() -> Self {
        SlamParams {
            max_keyframes: 40,
            keep_trajectory: false,
            ..SlamParams::default()
        }
    }
}

/// The map to write: `map` itself when nothing else holds it, else a copy
/// of it (counted in `copies`).
fn cow<'m>(map: &'m mut Arc<Map>, copies: &mut usize) -> &'m mut Map {
    if Arc::strong_count(map) > 1 {
        *copies += 1;
    }
    Arc::make_mut(map)
}

struct Reference {
    index: usize,
    features: Arc<Features>,
}

enum Job {
    Running(JoinHandle<Changes>),
    Done(Changes),
}

/// The SLAM system.
pub struct Slam {
    camera: Camera,
    distortion: Distortion,
    k: Intrinsics,
    params: SlamParams,
    /// Shared with the local-mapping job while it runs (it reads, the
    /// tracking only reads until the job is merged), and written through
    /// [`Arc::make_mut`] after: the job gets the map without a copy.
    map: Arc<Map>,
    map_copies: usize,
    reference: Option<Reference>,
    last_pose: Option<Se3>,
    last_points: Vec<usize>,
    velocity: Option<Se3>,
    ref_kf: usize,
    last_kf_frame: usize,
    lost: usize,
    resets: usize,
    index: usize,
    job: Option<Job>,
    /// Every posed frame of the current map: (frame index, its reference
    /// keyframe, `frame_from_keyframe`), for [`Slam::trajectory`].
    relative: Vec<(usize, usize, Se3)>,
    /// Trajectory poses whose keyframe was dropped ([`SlamParams::max_keyframes`]).
    settled: Vec<(usize, Se3)>,
}

impl std::fmt::Debug for Slam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Slam")
            .field("keyframes", &self.map.keyframes.len())
            .field("points", &self.map.good_points())
            .field("frame", &self.index)
            .finish()
    }
}

impl Slam {
    /// A SLAM for images of `camera` with `distortion` (plumb_bob).
    pub fn new(camera: Camera, distortion: Distortion, params: SlamParams) -> Result<Slam, SlamError> {
        camera.validate().map_err(SlamError::Camera)?;
        if distortion.coeffs.iter().any(|c| !c.is_finite()) {
            return Err(SlamError::Camera("distortion coefficients are not finite".into()));
        }
        Ok(Slam {
            camera,
            distortion,
            k: Intrinsics::from_camera(&camera),
            params,
            map: Arc::new(Map::default()),
            map_copies: 0,
            reference: None,
            last_pose: None,
            last_points: Vec::new(),
            velocity: None,
            ref_kf: 0,
            last_kf_frame: 0,
            lost: 0,
            resets: 0,
            index: 0,
            job: None,
            relative: Vec::new(),
            settled: Vec::new(),
        })
    }

    /// The map (with mapping merged up to the last processed frame).
    pub fn map(&self) -> &Map {
        &self.map
    }

    /// How many times the map has been copied: the local-mapping job
    /// reads it shared, so only writing to a [`Slam::fork`]ed map copies
    /// it (0 for a system that was never forked).
    pub fn map_copies(&self) -> usize {
        self.map_copies
    }

    /// The intrinsics used.
    pub fn intrinsics(&self) -> Intrinsics {
        self.k
    }

    /// Extracts and undistorts the features of a frame.
    pub fn features(&self, img: &Gray) -> Features {
        let (feats, desc) = extract(img, &self.params.orb);
        let kps: Vec<Keypoint> = feats
            .iter()
            .map(|f| {
                let (u, v) = self.distortion.undistort_pixel(&self.camera, f.x, f.y);
                Keypoint {
                    u,
                    v,
                    level: f.level.min(255) as u8,
                }
            })
            .collect();
        let grid = Grid::new(&kps, img.width, img.height, 16.0);
        Features {
            kps,
            desc,
            grid,
            width: img.width,
            height: img.height,
        }
    }

    /// A copy of the system, after waiting for its pending mapping (for
    /// benchmarks that track the same frame from the same state).
    pub fn fork(&mut self) -> Slam {
        self.finish_mapping();
        Slam {
            camera: self.camera,
            distortion: self.distortion,
            k: self.k,
            params: self.params,
            map: Arc::clone(&self.map),
            map_copies: 0,
            reference: self.reference.as_ref().map(|r| Reference {
                index: r.index,
                features: Arc::clone(&r.features),
            }),
            last_pose: self.last_pose,
            last_points: self.last_points.clone(),
            velocity: self.velocity,
            ref_kf: self.ref_kf,
            last_kf_frame: self.last_kf_frame,
            lost: self.lost,
            resets: self.resets,
            index: self.index,
            job: None,
            relative: self.relative.clone(),
            settled: self.settled.clone(),
        }
    }

    /// The trajectory of the current map as it stands now (ORB-SLAM's
    /// `SaveTrajectoryTUM`): every posed frame as its pose relative to its
    /// reference keyframe at tracking time, composed with that keyframe's
    /// adjusted pose. Frame index and `camera_from_world`. Call
    /// [`Slam::finish_mapping`] first for the last keyframe's adjustment.
    pub fn trajectory(&self) -> Vec<(usize, Se3)> {
        let mut t: Vec<(usize, Se3)> = self.settled.clone();
        t.extend(
            self.relative
                .iter()
                .filter_map(|&(i, kf, rel)| Some((i, rel.compose(&self.map.keyframes.get(kf)?.pose)))),
        );
        if !self.settled.is_empty() {
            t.sort_by_key(|e| e.0);
        }
        t
    }

    /// Waits for local mapping and merges its changes.
    pub fn finish_mapping(&mut self) {
        match self.job.take() {
            Some(Job::Running(h)) => {
                if let Ok(ch) = h.join() {
                    ch.apply(cow(&mut self.map, &mut self.map_copies));
                }
            }
            Some(Job::Done(ch)) => ch.apply(cow(&mut self.map, &mut self.map_copies)),
            None => {}
        }
    }

    /// Processes one frame.
    pub fn track(&mut self, img: &Gray) -> Result<FrameResult, SlamError> {
        let index = self.index;
        if img.width != self.camera.width as usize
            || img.height != self.camera.height as usize
            || img.data.len() != img.width * img.height
        {
            return Err(SlamError::FrameSize {
                index,
                width: img.width,
                height: img.height,
                cam_w: self.camera.width,
                cam_h: self.camera.height,
            });
        }
        let f = Arc::new(self.features(img));
        Ok(self.track_features(f))
    }

    /// Processes one frame's features (from [`Slam::features`]).
    pub fn track_features(&mut self, f: Arc<Features>) -> FrameResult {
        let mut out = self.track_features_only(f);
        out.keyframes_in_map = self.map.keyframes.len();
        out.points_in_map = self.map.points.len();
        out
    }

    fn track_features_only(&mut self, f: Arc<Features>) -> FrameResult {
        let index = self.index;
        self.index += 1;
        // Mapping of the previous keyframe ran while the features were
        // extracted; merge it now, at a fixed point of the sequence.
        self.finish_mapping();
        let mut out = FrameResult {
            index,
            state: State::NotInitialised,
            pose: None,
            map_points: Vec::new(),
            keyframe: false,
            features: f.kps.len(),
            resets: self.resets,
            initialised_from: None,
            keyframes_in_map: 0,
            points_in_map: 0,
        };
        if self.map.keyframes.is_empty() {
            self.try_initialise(index, f, &mut out);
            return out;
        }
        let tracked = self.track_map(&f);
        match tracked {
            Some((pose, matches)) => {
                self.lost = 0;
                out.state = State::Tracking;
                out.pose = Some(pose);
                for &(_, p) in &matches {
                    let c = pose.apply(&self.map.points[p].pos);
                    if let Some([u, v]) = self.k.project(&c) {
                        out.map_points.push([u, v, c.z]);
                    }
                }
                if let Some(last) = self.last_pose {
                    self.velocity = Some(pose.compose(&last.inverse()));
                }
                self.last_pose = Some(pose);
                self.last_points = matches.iter().map(|m| m.1).collect();
                if self.need_keyframe(index, matches.len()) {
                    self.insert_keyframe(index, pose, f, &matches);
                    out.keyframe = true;
                }
                if let Some(kf) = self
                    .map
                    .keyframes
                    .get(self.ref_kf)
                    .filter(|_| self.params.keep_trajectory)
                {
                    self.relative
                        .push((index, self.ref_kf, pose.compose(&kf.pose.inverse())));
                }
            }
            None => {
                self.lost += 1;
                out.state = State::Lost;
                self.velocity = None;
                if self.lost > self.params.reset_after_lost {
                    self.reset();
                    out.resets = self.resets;
                }
            }
        }
        out
    }

    fn reset(&mut self) {
        self.finish_mapping();
        self.map = Arc::new(Map::default());
        self.reference = None;
        self.last_pose = None;
        self.last_points.clear();
        self.velocity = None;
        self.lost = 0;
        self.resets += 1;
        self.relative.clear();
        self.settled.clear();
    }

    fn try_initialise(&mut self, index: usize, f: Arc<Features>, out: &mut FrameResult) {
        let enough = f.kps.len() >= self.params.init_min_matches;
        let Some(r) = &self.reference else {
            if enough {
                self.reference = Some(Reference { index, features: f });
            }
            return;
        };
        let m = match_descriptors(&r.features.desc, &f.desc, 0.8, 64);
        if m.len() < self.params.init_min_matches {
            // Too different: start again from this frame.
            self.reference = enough.then_some(Reference { index, features: f });
            return;
        }
        let x1: Vec<[f64; 2]> = m.iter().map(|&(i, _)| self.norm(&r.features.kps[i])).collect();
        let x2: Vec<[f64; 2]> = m.iter().map(|&(_, j)| self.norm(&f.kps[j])).collect();
        let focal = 0.5 * (self.k.fx + self.k.fy);
        let Ok(init) = initialise(&x1, &x2, focal, &self.params.init) else {
            return;
        };
        let ref_index = r.index;
        let ref_features = Arc::clone(&r.features);
        // Two keyframes and the points; scale: median depth 1 in the first.
        let mut depths: Vec<f64> = init.points.iter().flatten().map(|p| p.z).collect();
        depths.sort_by(f64::total_cmp);
        let med = depths.get(depths.len() / 2).copied().unwrap_or(1.0);
        if med.is_nan() || med <= 0.0 {
            return;
        }
        let s = 1.0 / med;
        let mut map = Map::default();
        map.keyframes.push(KeyFrame {
            frame: ref_index,
            pose: Se3::IDENTITY,
            points: vec![None; ref_features.kps.len()],
            features: ref_features,
        });
        map.keyframes.push(KeyFrame {
            frame: index,
            pose: Se3 {
                r: init.pose.r,
                t: init.pose.t * s,
            },
            points: vec![None; f.kps.len()],
            features: Arc::clone(&f),
        });
        for (mi, p) in init.points.iter().enumerate() {
            let Some(p) = p else { continue };
            let (i, j) = m[mi];
            let id = map.points.len();
            map.points.push(MapPoint {
                pos: p * s,
                desc: map.keyframes[0].features.desc[i],
                obs: Vec::new(),
                first_kf: 0,
                visible: 1,
                found: 1,
                bad: false,
            });
            map.observe(id, 0, i);
            map.observe(id, 1, j);
        }
        // Global adjustment of the two views (first fixed), then the scale
        // set again (the adjustment may move it).
        let ch = local_mapping_ba_only(&map, &self.k, &self.params.mapping);
        ch.apply(&mut map);
        let k1 = &map.keyframes[0];
        let mut d: Vec<f64> = k1
            .points
            .iter()
            .flatten()
            .map(|&q| map.points[q].pos.z)
            .filter(|z| *z > 0.0)
            .collect();
        if d.len() < self.params.init.min_points {
            return;
        }
        d.sort_by(f64::total_cmp);
        let s2 = 1.0 / d[d.len() / 2];
        for p in &mut map.points {
            p.pos *= s2;
        }
        map.keyframes[1].pose.t *= s2;
        let pose = map.keyframes[1].pose;
        out.state = State::Initialised;
        out.initialised_from = Some(ref_index);
        out.pose = Some(pose);
        out.keyframe = true;
        for q in map.keyframes[1].points.iter().flatten() {
            let c = pose.apply(&map.points[*q].pos);
            if let Some([u, v]) = self.k.project(&c) {
                out.map_points.push([u, v, c.z]);
            }
        }
        self.last_points = map.keyframes[1].points.iter().flatten().copied().collect();
        self.map = Arc::new(map);
        // Constant velocity: the initial motion spread over its frames.
        let frames = (index - ref_index).max(1) as f64;
        let rv = Rotation3::from_matrix(&pose.r).scaled_axis() / frames;
        self.velocity = Some(Se3 {
            r: Rotation3::from_scaled_axis(rv).into_inner(),
            t: pose.t / frames,
        });
        self.last_pose = Some(pose);
        self.ref_kf = 1;
        self.last_kf_frame = index;
        self.reference = None;
        if self.params.keep_trajectory {
            self.relative = vec![(ref_index, 0, Se3::IDENTITY), (index, 1, Se3::IDENTITY)];
        }
    }

    fn norm(&self, kp: &Keypoint) -> [f64; 2] {
        self.k.normalise(kp.u, kp.v)
    }

    /// Points of the local map: those seen by the keyframes that see the
    /// last frame's points (most shared first, up to 10) and by the last
    /// three keyframes.
    fn local_points(&self) -> Vec<usize> {
        let nk = self.map.keyframes.len();
        let mut count = vec![0usize; nk];
        for &p in &self.last_points {
            if let Some(pt) = self.map.points.get(p) {
                for &(o, _) in &pt.obs {
                    count[o] += 1;
                }
            }
        }
        let mut kfs: Vec<usize> = (0..nk).filter(|&i| count[i] > 0).collect();
        kfs.sort_by(|&a, &b| count[b].cmp(&count[a]).then(b.cmp(&a)));
        kfs.truncate(10);
        for i in nk.saturating_sub(3)..nk {
            if !kfs.contains(&i) {
                kfs.push(i);
            }
        }
        let mut seen = vec![false; self.map.points.len()];
        let mut out = Vec::new();
        for kf in kfs {
            for p in self.map.keyframes[kf].points.iter().flatten() {
                if !seen[*p] && !self.map.points[*p].bad {
                    seen[*p] = true;
                    out.push(*p);
                }
            }
        }
        out
    }

    fn observations(&self, f: &Features, matches: &[(usize, usize)]) -> Vec<Observation> {
        matches
            .iter()
            .map(|&(kp, p)| Observation {
                point: self.map.points[p].pos,
                pixel: [f.kps[kp].u, f.kps[kp].v],
                inv_sigma2: f.kps[kp].inv_sigma2(),
            })
            .collect()
    }

    /// Pose from matches by RANSAC and refinement; the inlier matches.
    fn solve(&self, f: &Features, matches: &[(usize, usize)], iterations: usize) -> Option<(Se3, Vec<(usize, usize)>)> {
        let obs = self.observations(f, matches);
        let pp = PnpParams {
            iterations,
            min_inliers: self.params.min_inliers.min(15),
            ..PnpParams::default()
        };
        let (pose, inl) = pnp_ransac(&self.k, &obs, &pp)?;
        let kept: Vec<(usize, usize)> = matches.iter().zip(&inl).filter(|x| *x.1).map(|x| *x.0).collect();
        Some((pose, kept))
    }

    /// Matches the local map around `pose` and refines; the pose and the
    /// inlier matches.
    fn refine_with_local_map(
        &self,
        f: &Features,
        pose: Se3,
        radius: f64,
        local: &[usize],
    ) -> (Se3, Vec<(usize, usize)>) {
        let mut matched: Vec<Option<(usize, u32)>> = vec![None; f.kps.len()];
        search_by_projection(
            &self.k,
            f,
            &pose,
            &self.map,
            local,
            radius,
            TH_HIGH / 2 + 14,
            &mut matched,
        );
        let matches: Vec<(usize, usize)> = matched
            .iter()
            .enumerate()
            .filter_map(|(i, m)| m.map(|(p, _)| (i, p)))
            .collect();
        let obs = self.observations(f, &matches);
        let mut inl = vec![true; obs.len()];
        let pose = refine_pose(&self.k, &pose, &obs, &mut inl);
        let kept: Vec<(usize, usize)> = matches.iter().zip(&inl).filter(|x| *x.1).map(|x| *x.0).collect();
        (pose, kept)
    }

    fn track_map(&mut self, f: &Features) -> Option<(Se3, Vec<(usize, usize)>)> {
        let local = self.local_points();
        let mut first: Option<(Se3, Vec<(usize, usize)>)> = None;
        if let Some(last) = self.last_pose {
            // Constant velocity, then the last pose, projected.
            let guesses: Vec<Se3> = match self.velocity {
                Some(v) => vec![v.compose(&last), last],
                None => vec![last],
            };
            for (gi, guess) in guesses.iter().enumerate() {
                let radius = self.params.search_radius_px * if gi == 0 { 1.0 } else { 2.0 };
                let mut matched: Vec<Option<(usize, u32)>> = vec![None; f.kps.len()];
                search_by_projection(&self.k, f, guess, &self.map, &local, radius, TH_HIGH, &mut matched);
                let matches: Vec<(usize, usize)> = matched
                    .iter()
                    .enumerate()
                    .filter_map(|(i, m)| m.map(|(p, _)| (i, p)))
                    .collect();
                if let Some(r) = self.solve(f, &matches, 200) {
                    if r.1.len() >= self.params.min_inliers {
                        first = Some(r);
                        break;
                    }
                }
            }
        }
        if first.is_none() {
            // The reference keyframe's points by descriptor (wide baselines,
            // and recovery), then the whole map (relocalisation).
            let kf_points: Vec<usize> = self
                .map
                .keyframes
                .get(self.ref_kf)
                .map(|k| k.points.iter().flatten().copied().collect())
                .unwrap_or_default();
            // These poses only seed the local-map passes below, which must
            // then find `min_inliers` (ORB-SLAM likewise takes a
            // reference-keyframe pose from few matches and asks more of the
            // local map).
            let seed = self.params.min_inliers / 2;
            let m = search_by_descriptor(f, &self.map, &kf_points, 64, 0.8);
            first = self.solve(f, &m, 500).filter(|r| r.1.len() >= seed);
            if first.is_none() {
                let all: Vec<usize> = (0..self.map.points.len())
                    .filter(|&p| !self.map.points[p].bad)
                    .collect();
                let m = search_by_descriptor(f, &self.map, &all, 64, 0.8);
                first = self.solve(f, &m, 1000).filter(|r| r.1.len() >= seed);
            }
        }
        let (pose, _) = first?;
        // Track the local map: project it with the pose found, match within a
        // small radius, refine.
        let local = {
            let mut l = local;
            if l.is_empty() {
                l = (0..self.map.points.len())
                    .filter(|&p| !self.map.points[p].bad)
                    .collect();
            }
            l
        };
        // A wide pass first (the pose may come from a coarse match against
        // a keyframe far away), then a narrow one.
        let (pose, _) = self.refine_with_local_map(f, pose, 10.0, &local);
        let (pose, matches) = self.refine_with_local_map(f, pose, 4.0, &local);
        // Statistics for culling: predicted visible, and found.
        let mut found = vec![false; self.map.points.len()];
        for &(_, p) in &matches {
            found[p] = true;
        }
        let map = cow(&mut self.map, &mut self.map_copies);
        for &p in &local {
            let pt = &mut map.points[p];
            let c = pose.apply(&pt.pos);
            if let Some([u, v]) = self.k.project(&c) {
                if u >= 0.0 && v >= 0.0 && u < f.width as f64 && v < f.height as f64 {
                    pt.visible += 1;
                    if found[p] {
                        pt.found += 1;
                    }
                }
            }
        }
        (matches.len() >= self.params.min_inliers).then_some((pose, matches))
    }

    fn need_keyframe(&self, index: usize, tracked: usize) -> bool {
        let ref_tracked = self
            .map
            .keyframes
            .get(self.ref_kf)
            .map_or(0, |k| k.points.iter().flatten().count());
        let gap = index.saturating_sub(self.last_kf_frame);
        // ORB-SLAM: after the maximal gap, or when the frame tracks under
        // 90 % of the reference keyframe's points (new ground in view).
        (gap >= self.params.max_keyframe_gap || (tracked as f64) < 0.9 * ref_tracked as f64) && tracked > 15
    }

    /// Drops the oldest keyframes, beside the reference, until `room` more
    /// fit under [`SlamParams::max_keyframes`]; renumbers what refers to
    /// the map (no mapping job is pending: it was merged before tracking).
    /// Returns the new index of each old point.
    fn make_room(&mut self, room: usize) -> Option<Vec<Option<usize>>> {
        let max = self.params.max_keyframes;
        let n = self.map.keyframes.len();
        if max == 0 || n + room <= max {
            return None;
        }
        let mut drop = n + room - max;
        let keep: Vec<bool> = (0..n)
            .map(|i| {
                if drop > 0 && i != self.ref_kf {
                    drop -= 1;
                    false
                } else {
                    true
                }
            })
            .collect();
        // Poses tracked against a keyframe that goes: as last adjusted.
        for &(frame, kf, rel) in &self.relative {
            if !keep[kf] {
                self.settled.push((frame, rel.compose(&self.map.keyframes[kf].pose)));
            }
        }
        let (kf_map, pt_map) = cow(&mut self.map, &mut self.map_copies).compact(&keep);
        renumber(&mut self.relative, &kf_map, |e| &mut e.1);
        self.ref_kf = kf_map[self.ref_kf].unwrap_or(0);
        renumber(&mut self.last_points, &pt_map, |p| p);
        Some(pt_map)
    }

    fn insert_keyframe(&mut self, index: usize, pose: Se3, f: Arc<Features>, matches: &[(usize, usize)]) {
        let mut renumbered;
        let matches = match self.make_room(1) {
            Some(pt_map) => {
                renumbered = matches.to_vec();
                renumber(&mut renumbered, &pt_map, |m| &mut m.1);
                &renumbered[..]
            }
            None => matches,
        };
        let id = self.map.keyframes.len();
        let map = cow(&mut self.map, &mut self.map_copies);
        map.keyframes.push(KeyFrame {
            frame: index,
            pose,
            points: vec![None; f.kps.len()],
            features: f,
        });
        for &(kp, p) in matches {
            map.observe(p, id, kp);
        }
        self.ref_kf = id;
        self.last_kf_frame = index;
        let (k, mp) = (self.k, self.params.mapping);
        if self.params.threaded {
            let snapshot = Arc::clone(&self.map);
            let h = std::thread::spawn(move || local_mapping(&snapshot, id, &k, &mp));
            self.job = Some(Job::Running(h));
        } else {
            self.job = Some(Job::Done(local_mapping(&self.map, id, &k, &mp)));
        }
    }
}

/// Bundle adjustment of a fresh two-keyframe map (no triangulation, no
/// culling): local mapping with no neighbours to search.
fn local_mapping_ba_only(map: &Map, k: &Intrinsics, p: &MappingParams) -> Changes {
    let mp = MappingParams {
        triangulation_neighbours: 0,
        ba_iterations: (10, 10),
        ..*p
    };
    local_mapping(map, 1, k, &mp)
}
