//! `deixis slam`: monocular SLAM over a video or a folder of images.

use crate::io::out;
use anyhow::{bail, Context, Result};
use deixis_core::log::{Frame as LogFrame, Header, Log, MapPoint};
use deixis_slam::orb::{Gray, OrbParams};
use deixis_slam::system::{Slam, SlamParams};
use deixis_slam::trajectory::Pose;
use deixis_vision::media::Frames;
use serde_json::json;
use std::path::PathBuf;

/// Track the camera and map the scene with monocular ORB SLAM.
#[derive(clap::Args)]
#[command(after_help = "Extracts ORB features, initialises a map from two views with enough
parallax (essential matrix or homography, as ORB-SLAM), tracks each frame
against the map (constant velocity, projection search, P3P RANSAC and
motion-only bundle adjustment), and maps keyframes in a second thread
(triangulation, culling, local bundle adjustment). The map's unit is the
first keyframe's median depth.

Examples:
  deixis slam --input flight.mp4 --camera bebop2.yaml --log flight.jsonl --trajectory flight.tum
  deixis slam --input photos/ --camera camera.yaml --trajectory photos.tum --draw seen/")]
pub struct Args {
    /// A folder of images (name order) or an MP4/MOV H.264 video.
    #[arg(long, value_name = "PATH")]
    input: PathBuf,
    /// Camera file (ROS camera_info or ORB-SLAM settings YAML): intrinsics
    /// and plumb_bob distortion.
    #[arg(long, value_name = "FILE")]
    camera: PathBuf,
    /// Write an observation log whose frames carry the map points seen.
    #[arg(long, value_name = "LOG")]
    log: Option<PathBuf>,
    /// Write the trajectory (world_from_camera) as TUM lines, one per frame
    /// with a pose, after the last frame: each frame's pose relative to its
    /// keyframe composed with the keyframe's adjusted pose. --json prints the
    /// poses as tracked, frame by frame.
    #[arg(long, value_name = "FILE")]
    trajectory: Option<PathBuf>,
    /// Frame rate of a folder of images (timestamps); videos carry their
    /// own. Without it an image's timestamp is its index.
    #[arg(long)]
    fps: Option<f64>,
    /// Trial name for the log's frames.
    #[arg(long)]
    trial: Option<String>,
    /// Print one JSON line per frame instead of a summary line.
    #[arg(long)]
    json: bool,
    /// Write each frame with its map points drawn (colour by depth), as PNG.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
    /// ORB features per frame.
    #[arg(long, default_value_t = 1500)]
    features: usize,
}

/// ORB features a frame may ask for (`--features`): fewer than 100 cannot
/// initialise a map; 20 000 is over ten times ORB-SLAM's usual 1000-2000.
pub const MIN_FEATURES: usize = 100;
/// See [`MIN_FEATURES`].
pub const MAX_FEATURES: usize = 20_000;

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    crate::io::in_range("--features", a.features, MIN_FEATURES, MAX_FEATURES)?;
    let cf = crate::io::camera_file(&a.camera)?;
    let params = SlamParams {
        orb: OrbParams {
            features: a.features,
            ..OrbParams::default()
        },
        ..SlamParams::default()
    };
    let mut slam = Slam::new(cf.camera, cf.distortion, params).with_context(|| format!("{}", a.camera.display()))?;
    let mut outputs = crate::io::Outputs::new();
    if let Some(d) = &a.draw {
        outputs.folder(d)?;
    }
    let frames = Frames::open(&a.input, a.fps)?;
    let mut log_frames = Vec::new();
    let (mut n, mut tracked, mut keyframes) = (0usize, 0usize, 0usize);
    let mut failure = None;
    // Timestamps so far: the map's origin is an earlier frame.
    let mut times: Vec<f64> = Vec::new();
    for f in frames {
        let f = match f {
            Ok(f) => f,
            Err(e) => {
                // A video cut short: what was tracked stays written.
                failure = Some(e);
                break;
            }
        };
        let gray = Gray::from_rgb(&f.image);
        let r = slam
            .track(&gray)
            .with_context(|| format!("{} frame {}", f.source, f.index))?;
        n += 1;
        times.push(f.t);
        keyframes += usize::from(r.keyframe);
        tracked += usize::from(r.initialised_from.is_some());
        let pose = r.world_from_camera().map(|w| Pose {
            t: f.t,
            position: [w.t.x, w.t.y, w.t.z],
            rotation: w.quaternion_xyzw(),
        });
        tracked += usize::from(pose.is_some());
        if a.json {
            let r6 = |v: f64| (v * 1e6).round() / 1e6;
            let line = json!({
                "image": f.source, "frame": f.index, "t": f.t, "state": r.state.name(),
                "keyframe": r.keyframe, "features": r.features, "map_points": r.map_points.len(),
                "resets": r.resets,
                "world_from_camera": pose.map(|p| [p.position[0], p.position[1], p.position[2], p.rotation[0], p.rotation[1], p.rotation[2], p.rotation[3]].map(r6)),
            });
            out(&format!("{line}\n"))?;
        } else {
            out(&format!(
                "{} frame {} t={:.3}s: {}, {} map points{}\n",
                f.source,
                f.index,
                f.t,
                r.state.name(),
                r.map_points.len(),
                if r.keyframe { ", keyframe" } else { "" }
            ))?;
        }
        if let Some(d) = &a.draw {
            let mut img = f.image;
            deixis_pipeline::draw::map_points(&mut img, &cf, &r.map_points);
            let path = d.join(format!("{:06}.png", f.index));
            outputs.stage(&path, |tmp| img.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        }
        if a.log.is_some() {
            log_frames.push(LogFrame {
                trial: a.trial.clone(),
                t: f.t,
                map_points: r
                    .map_points
                    .iter()
                    .map(|&[u, v, depth]| MapPoint { u, v, depth })
                    .collect(),
                world_from_camera: r.camera_pose(),
                ..LogFrame::default()
            });
        }
    }
    slam.finish_mapping();
    if let Some(p) = &a.log {
        let header = Header {
            camera: cf.camera,
            calibration: None,
            keypoints: None,
            meta: Some(
                json!({"source": "deixis slam", "input": a.input.display().to_string(), "map_unit": "median depth of the first keyframe"}),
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
    if let Some(p) = &a.trajectory {
        // The final trajectory: each frame's pose relative to its keyframe,
        // composed with that keyframe's adjusted pose (as ORB-SLAM saves it).
        let poses: Vec<Pose> = slam
            .trajectory()
            .iter()
            .filter_map(|(i, cw)| {
                let w = cw.inverse();
                Some(Pose {
                    t: *times.get(*i)?,
                    position: [w.t.x, w.t.y, w.t.z],
                    rotation: w.quaternion_xyzw(),
                })
            })
            .collect();
        outputs.text(p, &crate::io::tum_text(&poses)?)?;
    }
    // All or nothing: a frame that fails to decode fails the run.
    if failure.is_none() {
        outputs.commit()?;
    }
    eprintln!(
        "deixis: {n} frames, {tracked} with a pose, {keyframes} keyframes, {} map points",
        slam.map().good_points()
    );
    if let Some(e) = failure {
        bail!("{e} ({n} frames before it were processed; no file was written)");
    }
    Ok(())
}
