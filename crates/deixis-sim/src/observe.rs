//! The observation model: what the perception stages would report of a
//! simulated scene, frame by frame, with their errors.

use crate::geom::{add, mul, sub, UavCamera, V3};
use crate::human::Human;
use crate::scene::{ground_truth, window_box, Building, Window, MIN_VISIBLE};
use deixis_core::log::{Frame, MapPoint, Truth, WindowBox};
use deixis_core::skeleton::{joint, Keypoint, Skeleton, JOINTS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Every error the simulated perception makes. Defaults are "realistic" for
/// an 856×480 camera a few metres from the user; each says why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Noise {
    /// Independent keypoint jitter per joint, axis and frame, px (σ). 2 px:
    /// OpenPose's frame-to-frame jitter on a still person at 3–7 m.
    pub keypoint_sigma_px: f64,
    /// Temporally correlated keypoint error, px (σ of an AR(1) process). 1.5
    /// px: a pose estimator's error persists over frames and does not average
    /// out; this part survives smoothing.
    pub keypoint_corr_sigma_px: f64,
    /// Frame-to-frame correlation of that part (AR(1) coefficient). 0.9 at 16
    /// fps: an error lasting about half a second.
    pub keypoint_corr_rho: f64,
    /// Probability that a joint is missing in a frame. 3%: OpenPose drops
    /// joints now and then even on clear views.
    pub keypoint_dropout: f64,
    /// Probability that the whole skeleton is missing in a frame. 2%.
    pub skeleton_miss: f64,
    /// Window box edge jitter, px (σ). 2 px: YOLO boxes wobble by a few px.
    pub box_sigma_px: f64,
    /// Probability that a visible window is not detected in a frame. 5%.
    pub box_miss: f64,
    /// Expected false boxes per frame. 0.05: a detector at a 0.5 threshold.
    pub false_box_rate: f64,
    /// Map points on the facade per trial. 120: ORB-SLAM tracks a few hundred
    /// points, a good share of them on the building.
    pub map_facade_points: usize,
    /// Map points on the ground per trial. 30.
    pub map_ground_points: usize,
    /// Map points on the user per trial. 20: the paper notes the user is
    /// mapped after a little translation.
    pub map_user_points: usize,
    /// Relative depth error of a map point (σ, fixed per point: triangulation
    /// error). 3%.
    pub map_depth_sigma: f64,
    /// Map point pixel jitter, px (σ). 0.5 px: sub-pixel FAST corners.
    pub map_px_sigma: f64,
    /// Probability that a map point is matched in a frame. 0.85.
    pub map_observe_prob: f64,
    /// Probability that a trial has a bystander (another, farther person).
    pub bystander_prob: f64,
    /// UAV position drift per frame (random walk σ), m. Bounded to ±0.3 m.
    pub drift_sigma_m: f64,
    /// UAV yaw drift per frame (random walk σ), degrees. Bounded to ±2°.
    pub drift_yaw_sigma_deg: f64,
    /// The user's aiming error (σ per axis, fixed per trial), degrees.
    pub aim_sigma_deg: f64,
}

impl Noise {
    /// Checks every field against its meaning: probabilities 0 to 1,
    /// standard deviations and rates finite and not negative, point counts
    /// at most 100 000 a frame, the correlation below 1.
    pub fn validate(&self) -> Result<(), String> {
        let probs = [
            ("keypoint_dropout", self.keypoint_dropout),
            ("skeleton_miss", self.skeleton_miss),
            ("box_miss", self.box_miss),
            ("map_observe_prob", self.map_observe_prob),
            ("bystander_prob", self.bystander_prob),
        ];
        for (k, x) in probs {
            if !(x.is_finite() && (0.0..=1.0).contains(&x)) {
                return Err(format!("noise.{k} = {x}: a probability must be 0 to 1"));
            }
        }
        let sigmas = [
            ("keypoint_sigma_px", self.keypoint_sigma_px, 1000.0),
            ("keypoint_corr_sigma_px", self.keypoint_corr_sigma_px, 1000.0),
            ("box_sigma_px", self.box_sigma_px, 1000.0),
            ("false_box_rate", self.false_box_rate, 100.0),
            ("map_depth_sigma", self.map_depth_sigma, 10.0),
            ("map_px_sigma", self.map_px_sigma, 1000.0),
            ("drift_sigma_m", self.drift_sigma_m, 1.0),
            ("drift_yaw_sigma_deg", self.drift_yaw_sigma_deg, 10.0),
            ("aim_sigma_deg", self.aim_sigma_deg, 90.0),
        ];
        for (k, x, hi) in sigmas {
            if !(x.is_finite() && (0.0..=hi).contains(&x)) {
                return Err(format!("noise.{k} = {x}: must be 0 to {hi}"));
            }
        }
        if !(self.keypoint_corr_rho.is_finite() && (0.0..1.0).contains(&self.keypoint_corr_rho)) {
            return Err(format!(
                "noise.keypoint_corr_rho = {}: a correlation must be 0 to below 1",
                self.keypoint_corr_rho
            ));
        }
        for (k, n) in [
            ("map_facade_points", self.map_facade_points),
            ("map_ground_points", self.map_ground_points),
            ("map_user_points", self.map_user_points),
        ] {
            if n > 100_000 {
                return Err(format!("noise.{k} = {n}: at most 100000 points a frame"));
            }
        }
        Ok(())
    }
}

impl Default for Noise {
    fn default() -> Self {
        Noise {
            keypoint_sigma_px: 2.0,
            keypoint_corr_sigma_px: 1.5,
            keypoint_corr_rho: 0.9,
            keypoint_dropout: 0.03,
            skeleton_miss: 0.02,
            box_sigma_px: 2.0,
            box_miss: 0.05,
            false_box_rate: 0.05,
            map_facade_points: 120,
            map_ground_points: 30,
            map_user_points: 20,
            map_depth_sigma: 0.03,
            map_px_sigma: 0.5,
            map_observe_prob: 0.85,
            bystander_prob: 0.2,
            drift_sigma_m: 0.0,
            drift_yaw_sigma_deg: 0.0,
            aim_sigma_deg: 0.0,
        }
    }
}

/// One pointing gesture to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialSpec {
    /// Trial name (unique in a protocol).
    pub name: String,
    /// Experiment label.
    pub experiment: String,
    /// Row label.
    pub row: i64,
    /// The building.
    pub building: Building,
    /// The UAV camera at the trial's start.
    pub camera: UavCamera,
    /// The user.
    pub human: Human,
    /// Frames of the trial.
    pub frames: usize,
    /// Frame rate, Hz.
    pub fps: f64,
    /// Time of the first frame, s.
    pub t0: f64,
}

/// A standard normal draw (Box–Muller).
pub fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen::<f64>().max(1e-300);
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// A seed for one trial from the run's seed and the trial's name (FNV-1a),
/// so that a trial's draws do not depend on which other trials run.
pub fn trial_seed(seed: u64, name: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325 ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    for b in name.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h
}

/// Rotates unit vector `d` by small angles (yaw about z, then elevation).
fn perturb(d: V3, yaw: f64, el: f64) -> V3 {
    let (s, c) = yaw.sin_cos();
    let d = [d[0] * c + d[1] * s, -d[0] * s + d[1] * c, d[2]];
    let h = d[0].hypot(d[1]);
    let e = d[2].atan2(h) + el;
    let scale = if h > 0.0 { e.cos() / h } else { 0.0 };
    [d[0] * scale, d[1] * scale, e.sin()]
}

struct KeypointNoise {
    corr: [[f64; 2]; JOINTS],
    conf: [f64; JOINTS],
}

impl KeypointNoise {
    fn new(rng: &mut ChaCha8Rng, n: &Noise) -> Self {
        let mut corr = [[0.0; 2]; JOINTS];
        for c in corr.iter_mut() {
            *c = [
                normal(rng) * n.keypoint_corr_sigma_px,
                normal(rng) * n.keypoint_corr_sigma_px,
            ];
        }
        let mut conf = [0.0; JOINTS];
        for c in conf.iter_mut() {
            *c = (0.75 + 0.1 * normal(rng)).clamp(0.2, 0.99);
        }
        KeypointNoise { corr, conf }
    }

    fn observe(&mut self, rng: &mut ChaCha8Rng, n: &Noise, cam: &UavCamera, joints: &[V3; JOINTS]) -> Option<Skeleton> {
        let rho = n.keypoint_corr_rho.clamp(0.0, 0.999);
        let innov = (1.0 - rho * rho).sqrt() * n.keypoint_corr_sigma_px;
        for c in self.corr.iter_mut() {
            c[0] = rho * c[0] + innov * normal(rng);
            c[1] = rho * c[1] + innov * normal(rng);
        }
        let missing_all = rng.gen::<f64>() < n.skeleton_miss;
        let mut s = Skeleton::default();
        for (j, p) in joints.iter().enumerate() {
            let dx = normal(rng) * n.keypoint_sigma_px + self.corr[j][0];
            let dy = normal(rng) * n.keypoint_sigma_px + self.corr[j][1];
            let drop = rng.gen::<f64>() < n.keypoint_dropout;
            let Some((uv, _)) = cam.project(*p) else { continue };
            let uv = [uv[0] + dx, uv[1] + dy];
            if drop || !cam.in_image(uv) {
                continue;
            }
            s.joints[j] = Some(Keypoint {
                x: uv[0],
                y: uv[1],
                c: self.conf[j],
            });
        }
        (!missing_all && s.present() > 0).then_some(s)
    }
}

/// A map point of the trial: where it is and its fixed relative depth error.
struct MapSeed {
    p: V3,
    err: f64,
    on_user: bool,
}

fn sample_map(
    rng: &mut ChaCha8Rng,
    n: &Noise,
    b: &Building,
    windows: &[Window],
    cam: &UavCamera,
    user: &Human,
) -> Vec<MapSeed> {
    let mut out = Vec::new();
    let err = |rng: &mut ChaCha8Rng| n.map_depth_sigma * normal(rng);
    let (wx0, wx1) = b.wall_x();
    let top = b.wall_top();
    let mut tries = 0;
    let mut got = 0;
    while got < n.map_facade_points && tries < 40 * n.map_facade_points.max(1) {
        tries += 1;
        // Half the features sit on window frames (strong corners), half on the wall.
        let p = if rng.gen::<bool>() && !windows.is_empty() {
            let w = &windows[rng.gen_range(0..windows.len())];
            let t: f64 = rng.gen();
            match rng.gen_range(0..4) {
                0 => [w.x0 + t * (w.x1 - w.x0), b.distance_m, w.z0],
                1 => [w.x0 + t * (w.x1 - w.x0), b.distance_m, w.z1],
                2 => [w.x0, b.distance_m, w.z0 + t * (w.z1 - w.z0)],
                _ => [w.x1, b.distance_m, w.z0 + t * (w.z1 - w.z0)],
            }
        } else {
            [
                wx0 + rng.gen::<f64>() * (wx1 - wx0),
                b.distance_m,
                rng.gen::<f64>() * top,
            ]
        };
        if let Some((uv, _)) = cam.project(p) {
            if cam.in_image(uv) {
                got += 1;
                out.push(MapSeed {
                    p,
                    err: err(rng),
                    on_user: false,
                });
            }
        }
    }
    tries = 0;
    got = 0;
    while got < n.map_ground_points && tries < 40 * n.map_ground_points.max(1) {
        tries += 1;
        let p = [
            cam.position_m[0] + (rng.gen::<f64>() - 0.5) * 30.0,
            cam.position_m[1] + rng.gen::<f64>() * (b.distance_m - cam.position_m[1]),
            0.0,
        ];
        if let Some((uv, _)) = cam.project(p) {
            if cam.in_image(uv) {
                got += 1;
                out.push(MapSeed {
                    p,
                    err: err(rng),
                    on_user: false,
                });
            }
        }
    }
    // On the user: the torso's surface that faces the camera, and the legs.
    let j = user.joints();
    let toward = {
        let to_cam = sub(cam.position_m, [user.position_m[0], user.position_m[1], 0.0]);
        let fwd = user.dir_to_world([0.0, 1.0, 0.0]);
        if to_cam[0] * fwd[0] + to_cam[1] * fwd[1] >= 0.0 {
            fwd
        } else {
            mul(fwd, -1.0)
        }
    };
    // Bodies differ: ±30% around the average surface offset.
    let surface = mul(
        toward,
        deixis_core::anthropometry::SURFACE_OFFSET * user.height_m * (0.7 + 0.6 * rng.gen::<f64>()),
    );
    for _ in 0..n.map_user_points {
        let p = if rng.gen::<f64>() < 0.7 {
            let a: f64 = rng.gen::<f64>() * 0.8 + 0.1;
            let t: f64 = rng.gen::<f64>() * 0.9 + 0.05;
            let top = add(mul(j[joint::R_SHOULDER], a), mul(j[joint::L_SHOULDER], 1.0 - a));
            let bottom = add(mul(j[joint::R_HIP], a), mul(j[joint::L_HIP], 1.0 - a));
            add(add(mul(top, 1.0 - t), mul(bottom, t)), surface)
        } else {
            let (hip, ankle) = if rng.gen::<bool>() {
                (j[9], j[11])
            } else {
                (j[12], j[14])
            };
            let t: f64 = rng.gen();
            add(add(mul(hip, 1.0 - t), mul(ankle, t)), mul(surface, 0.6))
        };
        out.push(MapSeed {
            p,
            err: err(rng),
            on_user: true,
        });
    }
    out
}

/// A bystander: farther from the UAV than the user, off to a side, arms
/// hanging, facing a random way.
fn bystander(rng: &mut ChaCha8Rng, user: &Human, b: &Building, cam: &UavCamera) -> Human {
    let dy = (b.distance_m - user.position_m[1] - 1.0).max(1.0);
    let y = user.position_m[1] + 1.5 + rng.gen::<f64>() * dy.min(8.0);
    let side = if rng.gen::<bool>() { 1.0 } else { -1.0 };
    let x = cam.position_m[0] + side * (1.5 + rng.gen::<f64>() * 3.0);
    Human {
        position_m: [x, y],
        heading_rad: (rng.gen::<f64>() - 0.5) * std::f64::consts::TAU,
        height_m: 1.6 + 0.25 * rng.gen::<f64>(),
        pose: crate::human::Pose::Hanging,
        proportions: deixis_core::anthropometry::Proportions::AVERAGE,
    }
}

/// Simulates one trial: its frames and its ground truth.
pub fn simulate_trial(spec: &TrialSpec, n: &Noise, seed: u64) -> (Vec<Frame>, Truth) {
    let b = &spec.building;
    let windows = &b.windows();
    let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, &spec.name));
    let mut human = spec.human;
    if let crate::human::Pose::Point { right, dir } = human.pose {
        let s = n.aim_sigma_deg.to_radians();
        let d = perturb(dir, s * normal(&mut rng), s * normal(&mut rng));
        human.pose = crate::human::Pose::Point { right, dir: d };
    }
    let truth_window = match human.pose {
        crate::human::Pose::Point { .. } => human
            .arm_ray()
            .and_then(|(o, d)| ground_truth(b, windows, &spec.camera, o, d)),
        _ => None,
    };
    let truth = Truth {
        trial: spec.name.clone(),
        window: truth_window,
        row: Some(spec.row),
        experiment: Some(spec.experiment.clone()),
        arm_hidden: None,
    };

    let by = (rng.gen::<f64>() < n.bystander_prob).then(|| bystander(&mut rng, &human, b, &spec.camera));
    let slam_scale = (rng.gen::<f64>() * (5.0f64.ln() - 0.2f64.ln()) + 0.2f64.ln()).exp();
    let map = sample_map(&mut rng, n, b, windows, &spec.camera, &human);
    let user_joints = human.joints();
    let by_joints = by.map(|h| h.joints());
    let mut user_noise = KeypointNoise::new(&mut rng, n);
    let mut by_noise = KeypointNoise::new(&mut rng, n);
    let mut cam = spec.camera;
    let mut frames = Vec::with_capacity(spec.frames);
    let mut false_boxes = 0usize;
    for k in 0..spec.frames {
        if k > 0 && (n.drift_sigma_m > 0.0 || n.drift_yaw_sigma_deg > 0.0) {
            for a in 0..3 {
                let d = cam.position_m[a] + n.drift_sigma_m * normal(&mut rng) - spec.camera.position_m[a];
                cam.position_m[a] = spec.camera.position_m[a] + d.clamp(-0.3, 0.3);
            }
            let dy = cam.yaw_rad + n.drift_yaw_sigma_deg.to_radians() * normal(&mut rng) - spec.camera.yaw_rad;
            cam.yaw_rad = spec.camera.yaw_rad + dy.clamp(-2f64.to_radians(), 2f64.to_radians());
        }
        let mut people = Vec::with_capacity(2);
        let moving = match human.pose {
            crate::human::Pose::Gesture(g) => g.moves(),
            _ => false,
        };
        let now_joints;
        let uj = if moving {
            now_joints = human.joints_at(k as f64 / spec.fps.max(1e-3));
            &now_joints
        } else {
            &user_joints
        };
        let user_obs = user_noise.observe(&mut rng, n, &cam, uj);
        let by_obs = by_joints.and_then(|j| by_noise.observe(&mut rng, n, &cam, &j));
        // The order of OpenPose's people carries no meaning.
        let user_first = rng.gen::<bool>();
        for s in if user_first {
            [user_obs, by_obs]
        } else {
            [by_obs, user_obs]
        }
        .into_iter()
        .flatten()
        {
            people.push(s);
        }

        let mut boxes = Vec::new();
        for w in windows {
            let Some((bx, vis)) = window_box(&cam, w, b.distance_m) else {
                continue;
            };
            if vis < MIN_VISIBLE || rng.gen::<f64>() < n.box_miss {
                continue;
            }
            let j = |rng: &mut ChaCha8Rng| n.box_sigma_px * normal(rng);
            let (x1, y1, x2, y2) = (
                bx[0] + j(&mut rng),
                bx[1] + j(&mut rng),
                bx[2] + j(&mut rng),
                bx[3] + j(&mut rng),
            );
            let (x2, y2) = (x2.max(x1 + 1.0), y2.max(y1 + 1.0));
            boxes.push(WindowBox {
                x1,
                y1,
                x2,
                y2,
                score: Some((0.85 + 0.05 * normal(&mut rng)).clamp(0.3, 0.99)),
                id: Some(w.id.clone()),
            });
        }
        let mut fb = n.false_box_rate;
        while fb > 0.0 && rng.gen::<f64>() < fb.min(1.0) {
            fb -= 1.0;
            let (iw, ih) = (f64::from(cam.intrinsics.width), f64::from(cam.intrinsics.height));
            let (w, h) = (20.0 + rng.gen::<f64>() * 50.0, 25.0 + rng.gen::<f64>() * 60.0);
            let x1 = rng.gen::<f64>() * (iw - w);
            let y1 = rng.gen::<f64>() * (ih - h);
            false_boxes += 1;
            boxes.push(WindowBox {
                x1,
                y1,
                x2: x1 + w,
                y2: y1 + h,
                score: Some(0.5 + 0.2 * rng.gen::<f64>()),
                id: Some(format!("false{false_boxes}")),
            });
        }

        // The user hides what is behind their body.
        let body_box = {
            let mut bb = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
            for j in [1usize, 2, 5, 8, 9, 12, 10, 13, 11, 14] {
                if let Some((uv, _)) = cam.project(user_joints[j]) {
                    bb = [bb[0].min(uv[0]), bb[1].min(uv[1]), bb[2].max(uv[0]), bb[3].max(uv[1])];
                }
            }
            bb
        };
        let user_depth = cam.to_camera(user_joints[joint::NECK])[2];
        let mut map_points = Vec::with_capacity(map.len());
        for m in &map {
            if rng.gen::<f64>() >= n.map_observe_prob {
                continue;
            }
            let Some((uv, z)) = cam.project(m.p) else { continue };
            let uv = [
                uv[0] + n.map_px_sigma * normal(&mut rng),
                uv[1] + n.map_px_sigma * normal(&mut rng),
            ];
            if !cam.in_image(uv) {
                continue;
            }
            let behind_user = !m.on_user
                && z > user_depth
                && uv[0] >= body_box[0]
                && uv[0] <= body_box[2]
                && uv[1] >= body_box[1]
                && uv[1] <= body_box[3];
            if behind_user {
                continue;
            }
            let depth = z * slam_scale * (1.0 + m.err).max(0.05);
            map_points.push(MapPoint {
                u: uv[0],
                v: uv[1],
                depth,
            });
        }
        frames.push(Frame {
            world_from_camera: None,
            trial: Some(spec.name.clone()),
            t: spec.t0 + k as f64 / spec.fps,
            people,
            windows: boxes,
            map_points,
        });
    }
    (frames, truth)
}
