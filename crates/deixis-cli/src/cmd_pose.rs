//! `deixis pose`: BODY_25 skeletons from images and video with BlazePose.

use crate::io::out;
use anyhow::{bail, Context, Result};
use deixis_core::log::{Frame as LogFrame, Header, Log};
use deixis_core::skeleton::Skeleton;
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, Person, PoseEstimator, PoseOptions};
use deixis_vision::infer::Runtime;
use deixis_vision::media::{is_video, Frames};
use serde_json::{json, Value};
use std::path::PathBuf;

/// Find people and their BODY_25 skeletons in images or a video.
#[derive(clap::Args)]
#[command(
    after_help = "Runs MediaPipe's BlazePose (person detector, then the full landmark model
on each person's region) and maps its 33 landmarks to OpenPose's BODY_25.
In a video each person is followed from frame to frame, so the detector
runs only when somebody is lost. Models come from scripts/fetch-models.sh.

Examples:
  deixis pose --input flight.mp4 --json > people.jsonl
  deixis pose --input photos/ --openpose-dir json/ --draw seen/
  deixis pose --input flight.mp4 --camera bebop2.yaml --log flight.jsonl"
)]
pub struct Args {
    /// An image, a folder of images (name order) or an MP4/MOV H.264 video.
    #[arg(long, value_name = "PATH")]
    input: PathBuf,
    /// Print one JSON line per frame (BODY_25 people, BlazePose landmarks).
    #[arg(long)]
    json: bool,
    /// Also write OpenPose-format `*_keypoints.json` files into this folder.
    #[arg(long, value_name = "DIR")]
    openpose_dir: Option<PathBuf>,
    /// Also write each frame with its skeletons drawn, as PNG, into this folder.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
    /// Write an observation log of the people (needs --camera).
    #[arg(long, value_name = "LOG", requires = "camera")]
    log: Option<PathBuf>,
    /// Camera file for --log (ROS camera_info or ORB-SLAM YAML); keypoints are
    /// undistorted with its distortion.
    #[arg(long, value_name = "FILE")]
    camera: Option<PathBuf>,
    /// Trial name for the log's frames.
    #[arg(long)]
    trial: Option<String>,
    /// Frame rate of a folder of images (timestamps); videos carry their own.
    /// A folder given a frame rate is a clip: its frames are tracked.
    #[arg(long)]
    fps: Option<f64>,
    /// Treat every frame as a still photo: detect afresh each time (the
    /// default for images and for a folder without --fps; video frames and
    /// a folder with --fps are tracked).
    #[arg(long)]
    no_tracking: bool,
    /// Folder holding pose_detection.tflite and the landmark models
    /// [default: $DEIXIS_MODELS, else the project's models/].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Inference runtime: tract (pure Rust) or ort (ONNX Runtime; needs the
    /// `ort` build feature).
    #[arg(long, default_value = "tract")]
    backend: Runtime,
    /// BlazePose's landmark model: heavy (more accurate on a foreshortened
    /// arm, about 3× the compute) or full (MediaPipe's default, faster).
    #[arg(long, value_name = "MODEL", default_value = "heavy")]
    pose_model: LandmarkModel,
    #[arg(long, value_name = "N", default_value_t = deixis_vision::blazepose::TILE_SIDES.len(), help = crate::io::POSE_TILES_HELP)]
    pose_tiles: usize,
    /// Most people per frame.
    #[arg(long, default_value_t = 4)]
    max_people: usize,
}

fn person_json(p: &Person, s: &Skeleton) -> Value {
    let r3 = |v: f64| (v * 1000.0).round() / 1000.0;
    json!({
        "pose_keypoints_2d": s.to_flat().iter().map(|&v| r3(v)).collect::<Vec<_>>(),
        "score": r3(p.flag),
        "landmarks": p.landmarks.iter().zip(p.z.iter()).map(|(l, z)| [r3(l.x), r3(l.y), r3(*z), r3(l.visibility), r3(l.presence)]).collect::<Vec<_>>(),
        "world_landmarks": p.world.iter().map(|w| w.map(|v| (v * 10000.0).round() / 10000.0)).collect::<Vec<_>>(),
    })
}

fn stem(name: &str) -> &str {
    std::path::Path::new(name)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(name)
}

/// The most people a frame may ask for (`--max-people`).
pub const MAX_PEOPLE: usize = 100;

pub fn run(a: Args) -> Result<()> {
    let video = is_video(&a.input);
    crate::io::in_range("--max-people", a.max_people, 1, MAX_PEOPLE)?;
    crate::io::check_fps(a.fps)?;
    let mut options = PoseOptions {
        tracking: crate::io::pose_tracking(&a.input, a.fps, a.no_tracking),
        max_people: a.max_people,
        model: a.pose_model,
        ..PoseOptions::default()
    };
    crate::io::pose_tiles(a.pose_tiles, &mut options)?;
    let dir = a.models.clone().unwrap_or_else(default_model_dir);
    let mut est = match a.backend {
        Runtime::Tract => PoseEstimator::load_tract(&dir, options)?,
        Runtime::Ort => PoseEstimator::load_ort(&dir, options)?,
    };
    let cam = match &a.camera {
        Some(p) => Some(crate::io::camera_file(p)?),
        None => None,
    };
    let mut outputs = crate::io::Outputs::new();
    for d in [&a.openpose_dir, &a.draw].into_iter().flatten() {
        outputs.folder(d)?;
    }
    let frames = Frames::open(&a.input, a.fps)?;
    let mut log_frames = Vec::new();
    let (mut n, mut found) = (0u64, 0usize);
    let mut failure = None;
    for f in frames {
        let f = match f {
            Ok(f) => f,
            Err(e) => {
                // A video cut short: what was decoded stays written.
                failure = Some(e);
                break;
            }
        };
        let people = est
            .process(&f.image)
            .with_context(|| format!("{} frame {}", f.source, f.index))?;
        n += 1;
        found += people.len();
        let (w, h) = (f.image.width(), f.image.height());
        // BODY_25 once per person, for every output below.
        let skeletons: Vec<Skeleton> = people.iter().map(Person::body25).collect();
        if a.json {
            let line = json!({
                "image": f.source, "frame": f.index, "t": f.t, "width": w, "height": h,
                "people": people.iter().zip(&skeletons).map(|(p, s)| person_json(p, s)).collect::<Vec<_>>(),
            });
            out(&format!("{line}\n"))?;
        } else {
            let joints: Vec<String> = skeletons.iter().map(|s| format!("{}/25", s.present())).collect();
            out(&format!(
                "{} frame {} t={:.3}s: {} people{}{}\n",
                f.source,
                f.index,
                f.t,
                people.len(),
                if joints.is_empty() { "" } else { ", joints " },
                joints.join(" ")
            ))?;
        }
        let name = if video {
            format!("{}_{:012}", stem(&f.source), f.index)
        } else {
            stem(&f.source).to_string()
        };
        if let Some(d) = &a.openpose_dir {
            let doc = json!({"version": 1.3, "people": skeletons.iter().map(|s| json!({
                "person_id": [-1],
                "pose_keypoints_2d": s.to_flat().to_vec(),
                "face_keypoints_2d": [], "hand_left_keypoints_2d": [], "hand_right_keypoints_2d": [],
                "pose_keypoints_3d": [], "face_keypoints_3d": [], "hand_left_keypoints_3d": [], "hand_right_keypoints_3d": [],
            })).collect::<Vec<_>>()});
            outputs.text(&d.join(format!("{name}_keypoints.json")), &format!("{doc}\n"))?;
        }
        if let Some(d) = &a.draw {
            // The frame's last use: draw on it rather than on a copy.
            let mut img = f.image;
            for s in &skeletons {
                deixis_vision::draw::skeleton(&mut img, s);
            }
            let path = d.join(format!("{name}.png"));
            outputs.stage(&path, |tmp| img.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        }
        if let Some(c) = &cam {
            if (c.camera.width, c.camera.height) != (w, h) {
                bail!(
                    "{} frame {} is {w}×{h} but the camera file is {}×{}",
                    f.source,
                    f.index,
                    c.camera.width,
                    c.camera.height
                );
            }
            let mut skel = skeletons;
            deixis_pipeline::undistort::people(c, &mut skel);
            log_frames.push(LogFrame {
                trial: a.trial.clone(),
                t: f.t,
                people: skel,
                ..LogFrame::default()
            });
        }
    }
    if let (Some(p), Some(c)) = (&a.log, cam) {
        let header = Header {
            camera: c.camera,
            calibration: None,
            keypoints: Some(a.pose_model.keypoints()),
            meta: Some(
                json!({"source": "deixis pose", "input": a.input.display().to_string(), "model": format!("blazepose-{}", a.pose_model.name()), "backend": est.backend_name()}),
            ),
        };
        outputs.text(
            p,
            &crate::io::log_text(&Log {
                header,
                frames: log_frames,
            })?,
        )?;
    }
    // All or nothing: a frame that fails to decode fails the run.
    if failure.is_none() {
        outputs.commit()?;
    }
    eprintln!(
        "deixis: {n} frames, {found} people found ({} detector runs, {})",
        est.detector_runs,
        est.backend_name()
    );
    if let Some(e) = failure {
        bail!("{e} ({n} frames before it were processed; no file was written)");
    }
    Ok(())
}
