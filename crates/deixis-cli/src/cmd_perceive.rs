//! `deixis perceive`: the image pipeline. Each frame of a video or a folder
//! of images goes through the three perception stages — people (BlazePose →
//! BODY_25), windows (the built-in detector or a YOLO model), map points
//! (the monocular SLAM, in a thread of its own) — and becomes one frame of
//! an observation log, which `deixis select` turns into decisions.

use crate::io::{out, write_atomic};
use anyhow::{bail, Context, Result};
use deixis_core::camera::CameraFile;
use deixis_core::log::{frame_to_json, header_to_json, Frame as LogFrame, Header, MapPoint, WindowBox};
use deixis_core::skeleton::Skeleton;
use deixis_slam::orb::Gray;
use deixis_slam::system::{FrameResult, Slam, SlamParams};
use deixis_vision::blazepose::{default_model_dir, Person, PoseEstimator, PoseOptions};
use deixis_vision::infer::Runtime;
use deixis_vision::media::{is_video, Frames};
use deixis_vision::windows::{DetectOptions, WindowDetector};
use serde_json::json;
use std::path::PathBuf;
use std::sync::mpsc;

/// Perceive people, windows and map points in a video or images: an observation log.
#[derive(clap::Args)]
#[command(
    after_help = "Writes the observation log (../shared/spec/observation-log.md): the header
with the camera, then one line per frame with the people (BODY_25,
undistorted), the window boxes (undistorted) and the SLAM's map points
[u, v, depth]. `--log -` streams it to standard output as frames are done,
for `deixis select --log -`.

Examples:
  deixis perceive --input flight.mp4 --camera bebop2.yaml --log flight.jsonl
  deixis select --log flight.jsonl --calibration me.json
  deixis perceive --input flight.mp4 --camera bebop2.yaml --log - | deixis select --log - --height-m 1.80"
)]
pub struct Args {
    /// A folder of images (name order) or an MP4/MOV H.264 video.
    #[arg(long, value_name = "PATH")]
    input: PathBuf,
    /// Camera file (ROS camera_info or ORB-SLAM settings YAML).
    #[arg(long, value_name = "FILE")]
    camera: PathBuf,
    /// Where to write the log; `-` streams it to standard output.
    #[arg(long, value_name = "LOG")]
    log: PathBuf,
    /// Trial name for every frame (one pointing gesture); without it
    /// `deixis select` decides over sliding windows of time.
    #[arg(long)]
    trial: Option<String>,
    /// Frame rate of a folder of images; videos carry their own.
    #[arg(long)]
    fps: Option<f64>,
    /// Folder with the BlazePose models [default: $DEIXIS_MODELS, else models/].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Inference runtime for the pose models: tract or ort.
    #[arg(long, default_value = "tract")]
    backend: Runtime,
    /// A YOLO window detector (ONNX) instead of the built-in one.
    #[arg(long, value_name = "FILE")]
    detector_model: Option<PathBuf>,
    /// The window classes of --detector-model.
    #[arg(long, default_value = "0")]
    window_class: String,
    /// Smallest window score kept [default: 0.5 built-in, 0.25 other models].
    #[arg(long)]
    min_score: Option<f64>,
    /// Also write each frame with what was seen drawn on it, as PNG.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
}

/// The bounding box of a distorted box's undistorted corners and edge
/// midpoints.
fn undistort_box(c: &CameraFile, b: [f64; 4]) -> [f64; 4] {
    if c.distortion.is_zero() {
        return b;
    }
    let (mx, my) = (0.5 * (b[0] + b[2]), 0.5 * (b[1] + b[3]));
    let pts = [
        (b[0], b[1]),
        (mx, b[1]),
        (b[2], b[1]),
        (b[2], my),
        (b[2], b[3]),
        (mx, b[3]),
        (b[0], b[3]),
        (b[0], my),
    ];
    let mut o = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for (x, y) in pts {
        let (u, v) = c.distortion.undistort_pixel(&c.camera, x, y);
        o = [o[0].min(u), o[1].min(v), o[2].max(u), o[3].max(v)];
    }
    o
}

pub fn run(a: Args) -> Result<()> {
    let cf = crate::io::camera_file(&a.camera)?;
    let video = is_video(&a.input);
    let dir = a.models.clone().unwrap_or_else(default_model_dir);
    let options = PoseOptions {
        tracking: video,
        ..PoseOptions::default()
    };
    let mut pose = match a.backend {
        Runtime::Tract => PoseEstimator::load_tract(&dir, options)?,
        Runtime::Ort => PoseEstimator::load_ort(&dir, options)?,
    };
    let det_options = DetectOptions {
        classes: crate::io::classes(&a.window_class, "--window-class")?,
        min_score: a
            .min_score
            .unwrap_or(if a.detector_model.is_some() { 0.25 } else { 0.5 }),
        ..DetectOptions::default()
    };
    let mut windows = match &a.detector_model {
        Some(p) => WindowDetector::load_onnx(p, det_options)?,
        None => WindowDetector::builtin(det_options)?,
    };
    let slam = Slam::new(cf.camera, cf.distortion, SlamParams::default())?;
    if let Some(d) = &a.draw {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let header = Header {
        camera: cf.camera,
        calibration: None,
        meta: Some(json!({
            "source": "deixis perceive", "input": a.input.display().to_string(),
            "pose": format!("blazepose-full ({})", pose.backend_name()),
            "windows": a.detector_model.as_ref().map_or("built-in".to_string(), |p| p.display().to_string()),
            "slam": "deixis-slam (map unit: median depth of the first keyframe)",
        })),
    };
    let streaming = a.log.as_os_str() == "-";
    let mut text = header_to_json(&header) + "\n";
    if streaming {
        out(&text)?;
        text.clear();
    }
    // The SLAM runs in a thread of its own, a frame at a time, beside the
    // networks; its results come back in frame order.
    let (to_slam, slam_in) = mpsc::channel::<Gray>();
    let (slam_out, from_slam) = mpsc::channel::<Result<FrameResult, deixis_slam::system::SlamError>>();
    let worker = std::thread::spawn(move || {
        let mut slam = slam;
        for g in slam_in {
            if slam_out.send(slam.track(&g)).is_err() {
                break;
            }
        }
    });
    let (mut n, mut failure) = (0usize, None);
    let (mut people_n, mut windows_n, mut posed) = (0usize, 0usize, 0usize);
    let result: Result<()> = (|| {
        for f in Frames::open(&a.input, a.fps)? {
            let f = match f {
                Ok(f) => f,
                Err(e) => {
                    failure = Some(e);
                    break;
                }
            };
            let (w, h) = (f.image.width(), f.image.height());
            if (w, h) != (cf.camera.width, cf.camera.height) {
                bail!(
                    "{} frame {} is {w}x{h} but the camera file is {}x{}",
                    f.source,
                    f.index,
                    cf.camera.width,
                    cf.camera.height
                );
            }
            to_slam
                .send(Gray::from_rgb(&f.image))
                .context("the SLAM thread stopped")?;
            let people = pose
                .process(&f.image)
                .with_context(|| format!("{} frame {}", f.source, f.index))?;
            let boxes = windows
                .detect(&f.image)
                .with_context(|| format!("{} frame {}", f.source, f.index))?;
            let slam_r = from_slam
                .recv()
                .context("the SLAM thread stopped")?
                .with_context(|| format!("{} frame {}", f.source, f.index))?;
            n += 1;
            posed += usize::from(slam_r.state.has_pose());
            let skeletons: Vec<Skeleton> = people.iter().map(Person::body25).collect();
            if let Some(d) = &a.draw {
                // The frame's last use: draw on it rather than on a copy.
                let mut img = f.image;
                crate::cmd_slam::draw(&mut img, &cf, &slam_r);
                for b in &boxes {
                    let width = (f64::from(w.max(h)) / 400.0).max(2.0);
                    deixis_vision::draw::rect(&mut img, [b.x1, b.y1, b.x2, b.y2], width, [0, 230, 255]);
                }
                for s in &skeletons {
                    deixis_vision::draw::skeleton(&mut img, s);
                }
                let path = d.join(format!("{:06}.png", f.index));
                img.save(&path)
                    .with_context(|| format!("cannot write {}", path.display()))?;
            }
            let mut skel = skeletons;
            crate::cmd_import::undistort_people(&cf, &mut skel);
            people_n += skel.len();
            windows_n += boxes.len();
            let frame = LogFrame {
                trial: a.trial.clone(),
                t: f.t,
                people: skel,
                windows: boxes
                    .iter()
                    .map(|b| {
                        let [x1, y1, x2, y2] = undistort_box(&cf, [b.x1, b.y1, b.x2, b.y2]);
                        WindowBox {
                            x1,
                            y1,
                            x2,
                            y2,
                            score: Some((b.score * 1e4).round() / 1e4),
                            id: None,
                        }
                    })
                    .collect(),
                map_points: slam_r
                    .map_points
                    .iter()
                    .map(|&[u, v, depth]| MapPoint { u, v, depth })
                    .collect(),
            };
            let line = frame_to_json(&frame) + "\n";
            if streaming {
                out(&line)?;
            } else {
                text += &line;
            }
        }
        Ok(())
    })();
    drop(to_slam);
    let _ = worker.join();
    result?;
    if !streaming {
        write_atomic(&a.log, &text)?;
    }
    eprintln!("deixis: {n} frames: {people_n} people, {windows_n} windows, {posed} frames with a SLAM pose");
    if let Some(e) = failure {
        bail!("{e} ({n} frames before it were processed and written)");
    }
    Ok(())
}
