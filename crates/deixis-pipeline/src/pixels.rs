//! The pixel-level simulator: a protocol's trials rendered as clips — the
//! drone slides 1 m sideways to initialise the SLAM, then the user holds
//! each gesture — with rigged, clothed people ([`deixis_sim::body`]) in the
//! protocol's scene ([`deixis_sim::pixels`]), run through the real
//! [`Perception`] (BlazePose, the window detector, the SLAM), written as
//! observation logs with the same truth as the skeleton-level simulator, so
//! that selection and the metrics are unchanged. Each user is calibrated
//! from rendered T-pose frames through the same pose stage, so the
//! calibration's lengths are measured with the gesture's keypoints.
//!
//! Oracles swap a stage's output for the truth (the rig's joints
//! projected, the true window boxes, map points on the true surfaces), so
//! each loss can be put down to its stage.

use crate::{Perception, PerceptionConfig, PipelineError, SourceFrame, Stages};
use deixis_core::anthropometry::SURFACE_OFFSET;
use deixis_core::calibration::{Calibration, PAPER_CALIBRATION_DISTANCE_M};
use deixis_core::camera::{CameraFile, Distortion};
use deixis_core::log::{Header, Log, MapPoint, Truth, WindowBox};
use deixis_core::skeleton::{joint, Keypoint, Skeleton, JOINTS};
use deixis_sim::body::{ArmsPose, Body, BodyAssets, Look, Posed};
use deixis_sim::geom::{add, mul, sub, unit, UavCamera, V3};
use deixis_sim::human::{Human, Pose, HANG};
use deixis_sim::observe::trial_seed;
use deixis_sim::pixels::{expose, render, Facade};
use deixis_sim::protocol::{Protocol, SimRun};
use deixis_sim::render::SHUTTER_SAMPLES;
use deixis_sim::scene::{ground_truth, window_box, Window, MIN_VISIBLE};
use deixis_vision::blazepose::{LandmarkModel, PoseOptions};
use deixis_vision::detect::iou;
use deixis_vision::infer::Runtime;
use deixis_vision::media::H264Link;
use serde_json::json;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

/// Which stages are replaced by their truth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Oracle {
    /// The rig's BODY_25 joints instead of BlazePose's.
    pub pose: bool,
    /// The true window boxes instead of the detector's.
    pub windows: bool,
    /// Map points on the true surfaces instead of the SLAM's.
    pub map: bool,
}

/// How to run a protocol at pixel level.
#[derive(Debug, Clone)]
pub struct PixelOptions {
    /// The BlazePose models.
    pub models: PathBuf,
    /// Runtime of the pose models.
    pub backend: Runtime,
    /// BlazePose's landmark model.
    pub pose_model: LandmarkModel,
    /// Stages replaced by truth.
    pub oracle: Oracle,
    /// Frames of the initial 1 m slide.
    pub slide_frames: usize,
    /// Frames rendered per gesture (the protocol's frame count when `None`).
    pub gesture_frames: Option<usize>,
    /// Keep every `every`-th clip (user at a place) of the protocol.
    pub every: usize,
    /// Sensor noise, grey levels (σ).
    pub noise_sigma: f64,
    /// The run's seed (looks, textures, noise).
    pub seed: u64,
    /// Where to leave every rendered frame as a PNG,
    /// `DIR/<log>/<base>-<first trial>/NNNNNN.png`: a folder per clip, since
    /// each clip starts anew, `base` its first frame's number among the
    /// user's (slides included; the log's time of a clip's frame k is
    /// (base + k) / fps); the calibration's as `DIR/<log>-calibration/`. So that
    /// `deixis perceive` can be run on a clip, and `deixis draw --frames
    /// DIR/<log>` on the log.
    pub frames_dir: Option<PathBuf>,
    /// Clips rendered and perceived at once, each on a thread of its own
    /// (with its SLAM on another).
    pub jobs: usize,
    /// Each frame through an H.264 link at this bit rate (kbit/s) before
    /// perception, as a drone's stream arrives (`None`: the frames as
    /// rendered).
    pub h264_kbps: Option<u32>,
    /// The upper-body refiner (ONNX) after BlazePose (`None`: BlazePose's
    /// joints as they come, with the heavy model's corrections named).
    pub refiner: Option<deixis_vision::refine::RefinerModel>,
    /// MoveNet's wrists in place of BlazePose's, after the refiner
    /// (`deixis_vision::movenet`).
    pub movenet_wrists: bool,
    /// The shutter open for this fraction of the frame interval: each frame
    /// of a moving camera or a moving person the mean of five renders along
    /// it (motion blur, [`deixis_sim::render::SHUTTER_SAMPLES`]); 0, the
    /// default, an instant.
    pub exposure: f64,
}

impl PixelOptions {
    /// Defaults: the real stages, the heavy landmark model, 30 slide frames,
    /// the protocol's gesture length, every clip, σ = 2 sensor noise, one
    /// clip at a time.
    pub fn new(models: PathBuf) -> PixelOptions {
        PixelOptions {
            models,
            backend: Runtime::Tract,
            pose_model: LandmarkModel::Heavy,
            oracle: Oracle::default(),
            slide_frames: 30,
            gesture_frames: None,
            every: 1,
            noise_sigma: 2.0,
            seed: 1,
            frames_dir: None,
            jobs: 1,
            h264_kbps: None,
            refiner: None,
            movenet_wrists: false,
            exposure: 0.0,
        }
    }
}

/// What each stage got right, against the rendered truth.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageAccount {
    /// Gesture frames perceived.
    pub frames: usize,
    /// Pixel error of joints 2–7 (shoulders, elbows, wrists) found, px.
    pub joint_err_px: Vec<f64>,
    /// Joints 2–7 in view but not found (or the user not found).
    pub joints_missing: usize,
    /// Frames in which the user was found.
    pub user_found: usize,
    /// Window boxes matched to a true box at IoU ≥ 0.5.
    pub boxes_tp: usize,
    /// Boxes matching no true box.
    pub boxes_fp: usize,
    /// True boxes in view not matched.
    pub boxes_fn: usize,
    /// The detector's boxes dropped for lying on a person
    /// ([`crate::perception::ON_BODY`]); not in the three counts above.
    pub boxes_on_body: usize,
    /// Gesture frames with a SLAM pose.
    pub slam_posed: usize,
    /// Per frame with map points: median relative depth error of the map
    /// points after the best scale (the map's unit is arbitrary).
    pub depth_err: Vec<f64>,
    /// Seconds spent rendering.
    pub render_s: f64,
    /// Seconds spent in perception.
    pub perceive_s: f64,
    /// Frames rendered (slides, calibrations and gestures).
    pub rendered: usize,
    /// Gesture frames of pointing trials with the pointing wrist in view.
    pub wrist_frames: usize,
    /// Of those, frames where the body hides the pointing wrist (a surface
    /// more than [`HIDDEN_M`] in front of it: the hand behind the head or
    /// the shoulder, seen from behind).
    pub wrist_hidden: usize,
    /// Pointing trials whose wrist is hidden in more than half their frames:
    /// no pose estimator sees where that arm ends.
    pub hidden_trials: Vec<String>,
}

/// A joint is hidden when the body's nearest surface at its pixel lies more
/// than this in front of it (a wrist is about 3 cm in radius and the hand
/// around it reaches 10 cm; the head or the torso in front is 15 cm or more).
pub const HIDDEN_M: f64 = 0.10;

fn median(v: &[f64]) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    Some(s[s.len() / 2])
}

impl StageAccount {
    /// A summary, one line a stage.
    pub fn summary(&self) -> String {
        let f = |x: Option<f64>| x.map_or("N/A".to_string(), |v| format!("{v:.2}"));
        let mut e = self.joint_err_px.clone();
        e.sort_by(f64::total_cmp);
        let p90 = e.get(e.len() * 9 / 10).copied();
        let (tp, fp, fn_) = (self.boxes_tp as f64, self.boxes_fp as f64, self.boxes_fn as f64);
        format!(
            "pose: user found in {}/{} frames; joints 2-7: median error {} px, 90th percentile {} px, {} missing\n\
             windows: recall {} precision {} ({} matched, {} false, {} missed; {} dropped on the person)\n\
             slam: posed in {}/{} gesture frames; map-point depth error after scale, median of frames {}\n\
             pointing wrist hidden by the body in {}/{} gesture frames ({} trials mostly hidden)\n\
             time: {} frames rendered, {:.0} ms a frame rendering, {:.0} ms a frame perceiving",
            self.user_found,
            self.frames,
            f(median(&self.joint_err_px)),
            f(p90),
            self.joints_missing,
            f((tp + fn_ > 0.0).then(|| tp / (tp + fn_))),
            f((tp + fp > 0.0).then(|| tp / (tp + fp))),
            self.boxes_tp,
            self.boxes_fp,
            self.boxes_fn,
            self.boxes_on_body,
            self.slam_posed,
            self.frames,
            f(median(&self.depth_err)),
            self.wrist_hidden,
            self.wrist_frames,
            self.hidden_trials.len(),
            self.rendered,
            1e3 * self.render_s / self.rendered.max(1) as f64,
            1e3 * self.perceive_s / self.rendered.max(1) as f64,
        )
    }
}

/// A pixel-level run: the logs and truth (as the skeleton-level run's) and
/// the per-stage account.
#[derive(Debug, Clone)]
pub struct PixelRun {
    /// Logs and truth.
    pub run: SimRun,
    /// The stages against the truth.
    pub account: StageAccount,
}

/// The arms of a simulated pose on the rig at `t` seconds into its trial (a
/// moving gesture moves as the skeleton simulator moves it), and the
/// pointing direction re-aimed from the rig's own shoulder at the point the
/// protocol's ray meets the facade (so that the rendered arm points where
/// the trial says).
fn arms_for(body: &Body, h: &Human, facade_y: f64, t: f64) -> (ArmsPose, Option<(V3, V3)>) {
    let hang = |right: bool| {
        let d = unit([if right { HANG[0] } else { -HANG[0] }, HANG[1], HANG[2]]);
        (d, d)
    };
    match h.pose {
        Pose::Hanging => (
            ArmsPose {
                right: hang(true),
                left: hang(false),
            },
            None,
        ),
        Pose::TPose => (
            ArmsPose {
                right: ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
                left: ([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            },
            None,
        ),
        Pose::Gesture(g) => {
            let [right, left] = g.arms_at(t);
            (ArmsPose { right, left }, None)
        }
        Pose::Point { right, dir } => {
            // Where the protocol's ray goes, from the joint model's shoulder.
            let (o, _) = h.arm_ray().unwrap_or(([0.0; 3], dir));
            let s_world = h.body_to_world(body.shoulders()[usize::from(!right)]);
            let d = if dir[1] > 1e-6 {
                let l = (facade_y - o[1]) / dir[1];
                unit(sub(add(o, mul(dir, l)), s_world))
            } else {
                dir
            };
            let db = h.dir_to_body(d);
            let arms = if right {
                ArmsPose {
                    right: (db, db),
                    left: hang(false),
                }
            } else {
                ArmsPose {
                    right: hang(true),
                    left: (db, db),
                }
            };
            (arms, Some((s_world, d)))
        }
    }
}

/// A rendered frame as an image; an error when its pixels do not fill its
/// size.
pub fn rendered_image(f: deixis_sim::pixels::Frame) -> Result<image::RgbImage, PipelineError> {
    let size = |n: usize| u32::try_from(n).ok();
    size(f.width)
        .zip(size(f.height))
        .and_then(|(w, h)| image::RgbImage::from_raw(w, h, f.rgb))
        .ok_or_else(|| PipelineError("a rendered frame of the wrong size".into()))
}

fn to_image(f: deixis_sim::pixels::Frame, index: u64, t: f64, source: &str) -> Result<SourceFrame, PipelineError> {
    let image = rendered_image(f)?;
    Ok(SourceFrame {
        source: source.to_string(),
        index,
        t,
        image,
    })
}

/// The rig's joints as a skeleton seen by `cam` (joints out of view
/// missing).
pub fn rig_skeleton(cam: &UavCamera, joints: &[V3; JOINTS]) -> Skeleton {
    let mut s = Skeleton::default();
    for (j, p) in joints.iter().enumerate() {
        if let Some((uv, _)) = cam.project(*p) {
            if cam.in_image(uv) {
                s.joints[j] = Some(Keypoint {
                    x: uv[0],
                    y: uv[1],
                    c: 1.0,
                });
            }
        }
    }
    s
}

/// The windows in view (at least [`MIN_VISIBLE`] of the box inside the
/// image): name and box.
fn true_boxes(cam: &UavCamera, b: &deixis_sim::scene::Building, windows: &[Window]) -> Vec<(String, [f64; 4])> {
    windows
        .iter()
        .filter_map(|w| window_box(cam, w, b.distance_m).map(|x| (w, x)))
        .filter(|(_, (_, vis))| *vis >= MIN_VISIBLE)
        .map(|(w, (bx, _))| (w.id.clone(), bx))
        .collect()
}

/// Map points on the true surfaces: the facade's window corners and wall,
/// and the user's torso surface, at their true depth (metres as the map
/// unit; the selectors rescale it).
fn oracle_map(
    cam: &UavCamera,
    b: &deixis_sim::scene::Building,
    j: &[V3; JOINTS],
    height_m: f64,
    seed: u64,
) -> Vec<MapPoint> {
    let mut out = Vec::new();
    let mut push = |p: V3| {
        if let Some((uv, z)) = cam.project(p) {
            if cam.in_image(uv) {
                out.push(MapPoint {
                    u: uv[0],
                    v: uv[1],
                    depth: z,
                });
            }
        }
    };
    for w in b.windows() {
        for c in w.corners(b.distance_m) {
            push(c);
        }
    }
    let (x0, x1) = b.wall_x();
    for k in 0..120 {
        let (a, c) = (
            deixis_sim::render::value_hash(seed, k, 1),
            deixis_sim::render::value_hash(seed, k, 2),
        );
        push([x0 + a * (x1 - x0), b.distance_m, c * b.wall_top()]);
    }
    let to_cam = unit(sub(cam.position_m, j[joint::NECK]));
    let off = mul([to_cam[0], to_cam[1], 0.0], SURFACE_OFFSET * height_m);
    for k in 0..20 {
        let (a, t) = (
            0.1 + 0.8 * deixis_sim::render::value_hash(seed, k, 3),
            0.05 + 0.9 * deixis_sim::render::value_hash(seed, k, 4),
        );
        let top = add(mul(j[joint::R_SHOULDER], a), mul(j[joint::L_SHOULDER], 1.0 - a));
        let bot = add(mul(j[joint::R_HIP], a), mul(j[joint::L_HIP], 1.0 - a));
        push(add(add(mul(top, 1.0 - t), mul(bot, t)), off));
    }
    out
}

/// What sees a clip's frames: the perception, behind the video link when
/// the run has one.
struct Eye {
    perc: Perception,
    link: Option<H264Link>,
}

impl Eye {
    /// The perception of `stages` for frames of `cam` at `fps`, behind the
    /// run's link.
    fn new(cam: &UavCamera, fps: f64, opts: &PixelOptions, stages: Stages) -> Result<Eye, PipelineError> {
        let link = match opts.h264_kbps {
            Some(k) => Some(
                H264Link::new(cam.intrinsics.width, cam.intrinsics.height, fps, k.saturating_mul(1000))
                    .map_err(|e| PipelineError(e.to_string()))?,
            ),
            None => None,
        };
        Ok(Eye {
            perc: perception(cam, opts, stages)?,
            link,
        })
    }
}

/// Where the camera is and how the person stands at an offset from a
/// frame's time, in frame intervals: what the open shutter sweeps.
type Sweep<'a> = &'a dyn Fn(f64) -> (UavCamera, Posed);

/// Renders one frame, passes it through the link, perceives it and counts
/// the time of each. With `sweep` (a moving camera or person) and an
/// exposure, the frame is the mean of renders along the open shutter, the
/// one at the frame's time being of `cam` and `people`.
#[allow(clippy::too_many_arguments)]
fn shoot(
    eye: &mut Eye,
    facade: &Facade,
    cam: &UavCamera,
    people: &[(&Body, &Posed)],
    sweep: Option<Sweep<'_>>,
    opts: &PixelOptions,
    index: u64,
    t: f64,
    source: &str,
    trial: Option<&str>,
    account: &mut StageAccount,
) -> Result<crate::Perceived, PipelineError> {
    let t0 = std::time::Instant::now();
    let seed = opts.seed ^ index;
    let img = match (sweep, people) {
        (Some(at), [(body, _)]) if opts.exposure > 0.0 => {
            let renders: Vec<_> = SHUTTER_SAMPLES
                .iter()
                .map(|&o| {
                    if o == 0.0 {
                        render(facade, cam, people, 0.0, seed)
                    } else {
                        let (c, posed) = at(o * opts.exposure);
                        render(facade, &c, &[(body, &posed)], 0.0, seed)
                    }
                })
                .collect();
            expose(&renders, opts.noise_sigma, seed).ok_or_else(|| PipelineError("no frame exposed".into()))?
        }
        _ => render(facade, cam, people, opts.noise_sigma, seed),
    };
    account.render_s += t0.elapsed().as_secs_f64();
    account.rendered += 1;
    let mut f = to_image(img, index, t, source)?;
    if let Some(link) = &mut eye.link {
        link.pass(&mut f.image).map_err(|e| PipelineError(e.to_string()))?;
    }
    if let Some(dir) = &opts.frames_dir {
        let d = dir.join(source);
        let path = d.join(format!("{index:06}.png"));
        std::fs::create_dir_all(&d)
            .map_err(|e| e.to_string())
            .and_then(|()| f.image.save(&path).map_err(|e| e.to_string()))
            .map_err(|e| PipelineError(format!("cannot write {}: {e}", path.display())))?;
    }
    let t0 = std::time::Instant::now();
    let got = eye.perc.perceive(&f, trial)?;
    account.perceive_s += t0.elapsed().as_secs_f64();
    Ok(got)
}

/// Builds the perception for one clip.
fn perception(cam: &UavCamera, opts: &PixelOptions, stages: Stages) -> Result<Perception, PipelineError> {
    let mut cfg = PerceptionConfig::new(
        CameraFile {
            camera: cam.intrinsics,
            distortion: Distortion::default(),
        },
        opts.models.clone(),
    );
    cfg.backend = opts.backend;
    cfg.pose = PoseOptions {
        tracking: true,
        model: opts.pose_model,
        ..PoseOptions::default()
    };
    cfg.stages = stages;
    cfg.refiner.clone_from(&opts.refiner);
    cfg.movenet_wrists = opts.movenet_wrists;
    Perception::new(cfg)
}

/// The user's calibration from rendered T-pose frames at the paper's 3 m,
/// facing the drone, through the pose stage (or the rig, with the pose
/// oracle).
fn calibrate(
    body: &Body,
    facade: &Facade,
    camera: &deixis_core::camera::Camera,
    opts: &PixelOptions,
    source: &str,
    account: &mut StageAccount,
) -> Result<Calibration, PipelineError> {
    let d = PAPER_CALIBRATION_DISTANCE_M;
    let cam = UavCamera {
        intrinsics: *camera,
        position_m: [0.0, facade.building.distance_m - 8.0 - d, 1.5],
        yaw_rad: 0.0,
        pitch_rad: 0.0,
    };
    let h = Human {
        position_m: [0.0, cam.position_m[1] + d],
        heading_rad: std::f64::consts::PI,
        height_m: body.height_m,
        pose: Pose::TPose,
        proportions: deixis_core::anthropometry::Proportions::AVERAGE,
    };
    let (arms, _) = arms_for(body, &h, facade.building.distance_m, 0.0);
    let posed = body.pose(&arms, h.position_m, h.heading_rad);
    let mut eye = Eye::new(
        &cam,
        CALIBRATION_FPS,
        opts,
        Stages {
            pose: !opts.oracle.pose,
            windows: false,
            slam: false,
        },
    )?;
    let mut skels = Vec::new();
    for k in 0..10u64 {
        let got = shoot(
            &mut eye,
            facade,
            &cam,
            &[(body, &posed)],
            None,
            opts,
            k,
            k as f64 / CALIBRATION_FPS,
            source,
            None,
            account,
        )?;
        if opts.oracle.pose {
            skels.push(rig_skeleton(&cam, &posed.joints));
        } else if let Some(s) = got.frame.people.first() {
            skels.push(*s);
        }
    }
    let j = &posed.joints;
    let torso = deixis_sim::geom::norm(sub(j[joint::NECK], j[joint::MID_HIP]));
    Ok(Calibration::from_tpose(&skels, d, torso, body.height_m)
        .map(|c| c.0)
        .unwrap_or_else(|| Calibration::general(camera, Some(body.height_m))))
}

/// The calibration's frame rate (its 10 T-pose frames).
const CALIBRATION_FPS: f64 = 16.0;

/// The largest image side the pixel-level run renders (4K UHD is 3840).
pub const MAX_SIDE_PX: u64 = 4096;

/// What one clip gives: its frames (for the user's log), its trials'
/// truth and its account.
struct ClipOut {
    frames: Vec<deixis_core::log::Frame>,
    truth: Vec<Truth>,
    account: StageAccount,
}

impl StageAccount {
    /// Adds another part of the run's account (a clip's, a calibration's).
    fn absorb(&mut self, o: StageAccount) {
        self.frames += o.frames;
        self.joint_err_px.extend(o.joint_err_px);
        self.joints_missing += o.joints_missing;
        self.user_found += o.user_found;
        self.boxes_tp += o.boxes_tp;
        self.boxes_fp += o.boxes_fp;
        self.boxes_fn += o.boxes_fn;
        self.boxes_on_body += o.boxes_on_body;
        self.slam_posed += o.slam_posed;
        self.depth_err.extend(o.depth_err);
        self.render_s += o.render_s;
        self.perceive_s += o.perceive_s;
        self.rendered += o.rendered;
        self.wrist_frames += o.wrist_frames;
        self.wrist_hidden += o.wrist_hidden;
        self.hidden_trials.extend(o.hidden_trials);
    }
}

/// Runs protocol `p` at pixel level, its clips on `opts.jobs` threads (the
/// output does not depend on how many). `progress(done, total)` after each
/// clip.
pub fn run(
    p: &Protocol,
    opts: &PixelOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<PixelRun, PipelineError> {
    // Frames are rendered whole in memory: bound the size a scenario may ask.
    let (w, h) = (u64::from(p.camera.width), u64::from(p.camera.height));
    if w == 0 || h == 0 || w > MAX_SIDE_PX || h > MAX_SIDE_PX {
        return Err(PipelineError(format!(
            "a camera of {w}x{h} cannot be rendered: each side must be 1 to {MAX_SIDE_PX} px"
        )));
    }
    let assets = BodyAssets::load(&deixis_sim::body::default_dir()).map_err(|e| PipelineError(e.to_string()))?;
    // Clips: consecutive trials of one user at one place, seen from one spot.
    let mut clips: Vec<Vec<usize>> = Vec::new();
    for (i, (spec, ui)) in p.trials.iter().enumerate() {
        let same = clips.last().and_then(|c| c.last()).is_some_and(|&k| {
            let (s, u) = &p.trials[k];
            u == ui
                && s.camera == spec.camera
                && s.human.position_m == spec.human.position_m
                && s.building == spec.building
        });
        if same {
            if let Some(c) = clips.last_mut() {
                c.push(i);
            }
        } else {
            clips.push(vec![i]);
        }
    }
    let every = opts.every.max(1);
    let clips: Vec<Vec<usize>> = clips.into_iter().step_by(every).collect();
    // Where each clip's frames start in its user's frames, the clips one
    // after another (slides included): the log's time of a clip's frame k
    // is (base + k) / fps, so a user's frame folders, read in order, keep
    // the log's times.
    let mut rendered = vec![0u64; p.users.len()];
    let bases: Vec<u64> = clips
        .iter()
        .map(|c| {
            let ui = p.trials[c[0]].1;
            let base = rendered[ui];
            let gestures: usize = c
                .iter()
                .map(|&k| opts.gesture_frames.unwrap_or(p.trials[k].0.frames))
                .sum();
            rendered[ui] += (opts.slide_frames + gestures) as u64;
            base
        })
        .collect();
    // Each user's body and calibration, before the clips: the users in the
    // order their first clip comes, each calibrated in front of the facade
    // of that clip.
    let mut users: Vec<usize> = Vec::new();
    for c in &clips {
        let ui = p.trials[c[0]].1;
        if !users.contains(&ui) {
            users.push(ui);
        }
    }
    // The first error stops the workers taking more clips.
    let failed = AtomicBool::new(false);
    let jobs = opts.jobs.max(1);
    let calibrated = deixis_sim::par_map(
        users.len(),
        jobs,
        |k| {
            attempt(&failed, || {
                let ui = users[k];
                let first = clips.iter().find(|c| p.trials[c[0]].1 == ui).map_or(0, |c| c[0]);
                let facade = Facade::new(
                    &p.trials[first].0.building,
                    trial_seed(opts.seed, &format!("facade-{}", p.name)),
                );
                let u = &p.users[ui];
                let look = Look::seeded(&assets, trial_seed(opts.seed, &format!("look-{}", u.name)));
                let body = Body::new(&assets, &look, u.height_m).map_err(|e| PipelineError(e.to_string()))?;
                let source = format!("{}-{}-calibration", p.name, u.name);
                let mut account = StageAccount::default();
                let cal = calibrate(&body, &facade, &p.camera, opts, &source, &mut account)?;
                Ok((body, cal, account))
            })
        },
        |_| {},
    )
    .map_err(PipelineError)?;
    let mut account = StageAccount::default();
    let mut bodies: Vec<Option<(Body, Calibration)>> = vec![None; p.users.len()];
    for (k, r) in calibrated.into_iter().enumerate() {
        let (body, cal, a) = r?;
        account.absorb(a);
        bodies[users[k]] = Some((body, cal));
    }
    let total = clips.len();
    let outs = deixis_sim::par_map(
        total,
        jobs,
        |ci| {
            attempt(&failed, || {
                let clip = &clips[ci];
                let ui = p.trials[clip[0]].1;
                match &bodies[ui] {
                    Some((body, _)) => run_clip(
                        p,
                        opts,
                        clip,
                        body,
                        &format!("{}-{}", p.name, p.users[ui].name),
                        bases[ci],
                    ),
                    None => Err(PipelineError(format!("user {} was not calibrated", p.users[ui].name))),
                }
            })
        },
        |done| progress(done, total),
    )
    .map_err(PipelineError)?;
    // The users' logs, in the order of their first clip, each clip's frames
    // in clip order.
    let mut logs: Vec<(String, Log)> = Vec::new();
    let mut truth = Vec::new();
    for ((clip, out), base) in clips.iter().zip(outs).zip(&bases) {
        let mut out = out?;
        let shift = *base as f64 / p.trials[clip[0]].0.fps;
        for f in &mut out.frames {
            f.t += shift;
        }
        let ui = p.trials[clip[0]].1;
        let log_name = format!("{}-{}", p.name, p.users[ui].name);
        let li = match logs.iter().position(|l| l.0 == log_name) {
            Some(i) => i,
            None => {
                let cal = bodies[ui].as_ref().map(|b| b.1.clone());
                logs.push((
                    log_name,
                    Log {
                        header: Header {
                            camera: p.camera,
                            calibration: cal,
                            // The rig's joints are the pivots themselves.
                            keypoints: (!opts.oracle.pose).then(|| match (&opts.refiner, opts.movenet_wrists) {
                                (Some(_), true) => deixis_vision::movenet::keypoints(opts.pose_model),
                                (Some(_), false) => deixis_vision::refine::keypoints(opts.pose_model),
                                (None, _) => opts.pose_model.keypoints(),
                            }),
                            meta: Some(json!({"source": "deixis-sim --pixels", "protocol": p.name,
                                "user": p.users[ui].name, "height_m": p.users[ui].height_m, "seed": opts.seed,
                                "oracle": {"pose": opts.oracle.pose, "windows": opts.oracle.windows, "map": opts.oracle.map},
                                "h264_kbps": opts.h264_kbps, "exposure": opts.exposure})),
                        },
                        frames: Vec::new(),
                    },
                ));
                logs.len() - 1
            }
        };
        logs[li].1.frames.extend(out.frames);
        truth.extend(out.truth);
        account.absorb(out.account);
    }
    // Frames of one log must be in time order per user: each clip was
    // shifted by its base above; a user whose clips differ in frame rate
    // may still overlap, so shift a clip after the last where it does.
    for (_, l) in &mut logs {
        let mut offset = 0.0;
        let mut last = f64::NEG_INFINITY;
        for f in &mut l.frames {
            if f.t + offset <= last {
                offset = last - f.t + 1.0;
            }
            f.t += offset;
            last = f.t;
        }
    }
    Ok(PixelRun {
        run: SimRun { logs, truth },
        account,
    })
}

/// `f()`, unless an earlier task failed (`failed`); `failed` is set when it
/// fails, so that the workers take no more tasks after the first error.
fn attempt<T>(failed: &AtomicBool, f: impl FnOnce() -> Result<T, PipelineError>) -> Result<T, PipelineError> {
    if failed.load(Ordering::Relaxed) {
        return Err(PipelineError("stopped after another clip's error".into()));
    }
    let r = f();
    if r.is_err() {
        failed.store(true, Ordering::Relaxed);
    }
    r
}

/// One clip: the slide, then each of its trials' gestures, rendered and
/// perceived by a perception of its own, with the account of its frames.
fn run_clip(
    p: &Protocol,
    opts: &PixelOptions,
    clip: &[usize],
    body: &Body,
    log_name: &str,
    base: u64,
) -> Result<ClipOut, PipelineError> {
    let (spec0, _) = &p.trials[clip[0]];
    let facade = Facade::new(&spec0.building, trial_seed(opts.seed, &format!("facade-{}", p.name)));
    let mut account = StageAccount::default();
    let mut frames = Vec::new();
    let mut truth = Vec::new();
    let fps = spec0.fps;
    let mut eye = Eye::new(
        &spec0.camera,
        fps,
        opts,
        Stages {
            pose: !opts.oracle.pose,
            windows: !opts.oracle.windows,
            slam: !opts.oracle.map,
        },
    )?;
    let b = &spec0.building;
    let mut index = 0u64;
    // The clip's frames, a sequence of their own (the SLAM starts anew):
    // `DIR/<log>/<base>-<first trial>/` under `--write-frames`, so that
    // name order is clip order.
    let clip_source = format!("{log_name}/{base:06}-{}", spec0.name);
    let drift = p.noise.drift_sigma_m > 0.0;
    let frame_cam_at = |k: f64| {
        let mut c = spec0.camera;
        if drift {
            let t = k / fps;
            c.position_m[0] += 0.03 * (0.9 * t).sin();
            c.position_m[1] += 0.03 * (0.6 * t + 0.5).sin();
            c.position_m[2] += 0.015 * (1.3 * t).sin();
            c.yaw_rad += 0.3f64.to_radians() * (0.7 * t).sin();
        }
        c
    };
    let frame_cam = |k: u64| frame_cam_at(k as f64);
    // The slide: 1 m to the right, ending where the gestures are seen
    // from; the user stands with arms hanging.
    let stand = Human {
        pose: Pose::Hanging,
        ..spec0.human
    };
    let (arms, _) = arms_for(body, &stand, b.distance_m, 0.0);
    let posed = body.pose(&arms, stand.position_m, stand.heading_rad);
    let right = spec0.camera.axes()[0];
    let slide_cam = |k: f64| {
        let s = (k / (opts.slide_frames.max(2) - 1) as f64).min(1.0) - 1.0;
        let mut c = frame_cam(0);
        c.position_m = add(c.position_m, mul(right, s));
        c
    };
    for k in 0..opts.slide_frames {
        let c = slide_cam(k as f64);
        let t = index as f64 / fps;
        let at = |o: f64| (slide_cam((k as f64 + o).max(0.0)), posed.clone());
        shoot(
            &mut eye,
            &facade,
            &c,
            &[(body, &posed)],
            Some(&at),
            opts,
            index,
            t,
            &clip_source,
            None,
            &mut account,
        )?;
        index += 1;
    }
    let windows = b.windows();
    for &ti in clip {
        let (spec, _) = &p.trials[ti];
        let (arms, ray) = arms_for(body, &spec.human, b.distance_m, 0.0);
        let mut posed: Posed = body.pose(&arms, spec.human.position_m, spec.human.heading_rad);
        let moves = matches!(spec.human.pose, Pose::Gesture(g) if g.moves());
        let truth_window = match (spec.human.pose, ray) {
            (Pose::Point { .. }, Some((o, d))) => ground_truth(b, &windows, &spec.camera, o, d),
            _ => None,
        };
        truth.push(Truth {
            trial: spec.name.clone(),
            window: truth_window,
            row: Some(spec.row),
            experiment: Some(spec.experiment.clone()),
            // Known once the trial's frames are rendered, below.
            arm_hidden: None,
        });
        let n = opts.gesture_frames.unwrap_or(spec.frames);
        let pointing_wrist = match spec.human.pose {
            Pose::Point { right, .. } => Some(if right { joint::R_WRIST } else { joint::L_WRIST }),
            _ => None,
        };
        let (mut seen, mut hidden) = (0usize, 0usize);
        for k in 0..n {
            let cam = frame_cam(index);
            let t = index as f64 / fps;
            if moves && k > 0 {
                let (arms, _) = arms_for(body, &spec.human, b.distance_m, k as f64 / fps);
                posed = body.pose(&arms, spec.human.position_m, spec.human.heading_rad);
            }
            let people = [(body, &posed)];
            let trial = Some(spec.name.as_str());
            // What the shutter sweeps: the camera's drift, a moving arm.
            let at = |o: f64| {
                let c = frame_cam_at(index as f64 + o);
                let p = if moves {
                    let (arms, _) = arms_for(body, &spec.human, b.distance_m, ((k as f64 + o) / fps).max(0.0));
                    body.pose(&arms, spec.human.position_m, spec.human.heading_rad)
                } else {
                    posed.clone()
                };
                (c, p)
            };
            let dropped = eye.perc.on_body;
            let mut got = shoot(
                &mut eye,
                &facade,
                &cam,
                &people,
                (drift || moves).then_some(&at as Sweep<'_>),
                opts,
                index,
                t,
                &clip_source,
                trial,
                &mut account,
            )?;
            index += 1;
            account.boxes_on_body += eye.perc.on_body - dropped;
            let rig = rig_skeleton(&cam, &posed.joints);
            if let Some(j) = pointing_wrist {
                let c = cam.to_camera(posed.joints[j]);
                if let Some(k) = rig.joints[j] {
                    seen += 1;
                    let front = deixis_sim::pixels::body_depth(&cam, body, &posed, k.x, k.y);
                    hidden += usize::from(front.is_some_and(|z| z < c[2] - HIDDEN_M));
                }
            }
            let tb = true_boxes(&cam, b, &windows);
            // The account, against the truth.
            account.frames += 1;
            if opts.oracle.pose {
                got.frame.people = vec![rig];
            }
            let user = got.frame.people.iter().min_by(|a, c| {
                let d = |s: &Skeleton| match (s.joints[joint::NECK], rig.joints[joint::NECK]) {
                    (Some(x), Some(y)) => x.dist(&y),
                    _ => f64::INFINITY,
                };
                d(a).total_cmp(&d(c))
            });
            account.user_found += usize::from(user.is_some());
            for j in 2..=7 {
                match (user.and_then(|s| s.joints[j]), rig.joints[j]) {
                    (Some(a), Some(t)) => account.joint_err_px.push(a.dist(&t)),
                    (None, Some(_)) => account.joints_missing += 1,
                    _ => {}
                }
            }
            if opts.oracle.windows {
                got.frame.windows = tb
                    .iter()
                    .map(|(id, bx)| WindowBox {
                        x1: bx[0],
                        y1: bx[1],
                        x2: bx[2],
                        y2: bx[3],
                        score: Some(1.0),
                        id: Some(id.clone()),
                    })
                    .collect();
            }
            // Match found boxes to the true ones (IoU >= 0.5, best
            // first); a matched box takes its window's name, as an
            // annotator labels a detection, so that a decision can be
            // scored against the truth's names (the box itself stays
            // the detector's; unmatched boxes stay unnamed and the
            // engine tracks them as `t1`, `t2`, …).
            let mut used = vec![false; tb.len()];
            for wb in &mut got.frame.windows {
                let bx = [wb.x1, wb.y1, wb.x2, wb.y2];
                let best = (0..tb.len())
                    .filter(|&k| !used[k])
                    .max_by(|&x, &y| iou(&bx, &tb[x].1).total_cmp(&iou(&bx, &tb[y].1)));
                match best {
                    Some(k) if iou(&bx, &tb[k].1) >= 0.5 => {
                        used[k] = true;
                        account.boxes_tp += 1;
                        wb.id = Some(tb[k].0.clone());
                    }
                    _ => account.boxes_fp += 1,
                }
            }
            account.boxes_fn += used.iter().filter(|u| !**u).count();
            if opts.oracle.map {
                got.frame.map_points = oracle_map(&cam, b, &posed.joints, body.height_m, opts.seed ^ index);
            } else {
                account.slam_posed += usize::from(got.slam.as_ref().is_some_and(|r| r.state.has_pose()));
            }
            // Depth error after the best scale, on points that show the
            // building or the ground (off the person's joints' box).
            let sk = rig;
            let pts: Vec<(f64, f64)> = got
                .frame
                .map_points
                .iter()
                .filter(|m| !near_person(&sk, m.u, m.v))
                .filter_map(|m| deixis_sim::pixels::depth(&facade, &cam, m.u, m.v).map(|t| (m.depth, t)))
                .collect();
            if pts.len() >= 10 {
                let ratios: Vec<f64> = pts.iter().map(|(m, t)| t / m).collect();
                if let Some(s) = median(&ratios) {
                    let errs: Vec<f64> = pts.iter().map(|(m, t)| (s * m - t).abs() / t).collect();
                    if let Some(e) = median(&errs) {
                        account.depth_err.push(e);
                    }
                }
            }
            frames.push(got.frame);
        }
        account.wrist_frames += seen;
        account.wrist_hidden += hidden;
        let arm_hidden = pointing_wrist.map(|_| 2 * hidden > seen);
        if arm_hidden == Some(true) {
            account.hidden_trials.push(spec.name.clone());
        }
        if let Some(t) = truth.last_mut() {
            t.arm_hidden = arm_hidden;
        }
    }
    Ok(ClipOut { frames, truth, account })
}

/// Whether (u, v) lies within the person's joints' box grown by a quarter
/// of its height on every side.
fn near_person(s: &Skeleton, u: f64, v: f64) -> bool {
    let Some([x0, y0, x1, y1]) = s.bbox() else { return false };
    let m = 0.25 * (y1 - y0).max(1.0);
    u >= x0 - m && u <= x1 + m && v >= y0 - m && v <= y1 + m
}
