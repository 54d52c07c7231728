//! `deixis perceive`: the image pipeline. Each frame of a video or a folder
//! of images goes through the three perception stages — people (BlazePose →
//! BODY_25), windows (the built-in detector or a YOLO model), map points
//! (the monocular SLAM, in a thread of its own) — and becomes one frame of
//! an observation log, which `deixis select` turns into decisions.

use crate::io::out;
use anyhow::{bail, Result};
use deixis_core::log::{frame_to_json, header_to_json};
use deixis_pipeline::{FrameSource, Perception, PerceptionConfig};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseOptions};
use deixis_vision::infer::Runtime;
use deixis_vision::windows::DetectOptions;
use std::path::PathBuf;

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
    /// Frame rate of a folder of images; videos carry their own. A folder
    /// given a frame rate is a clip: its people are tracked from frame to
    /// frame, as in a video.
    #[arg(long)]
    fps: Option<f64>,
    /// Treat every frame as a still photo: BlazePose detects afresh each
    /// time (the default for a folder without --fps).
    #[arg(long)]
    no_tracking: bool,
    /// Folder with the BlazePose models [default: $DEIXIS_MODELS, else models/].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Inference runtime for the pose models: tract or ort.
    #[arg(long, default_value = "tract")]
    backend: Runtime,
    /// BlazePose's landmark model: heavy (more accurate on a foreshortened
    /// arm, about 3× the compute) or full (MediaPipe's default, faster).
    #[arg(long, value_name = "MODEL", default_value = "heavy")]
    pose_model: LandmarkModel,
    #[arg(long, value_name = "N", default_value_t = deixis_vision::blazepose::TILE_SIDES.len(), help = crate::io::POSE_TILES_HELP)]
    pose_tiles: usize,
    /// The upper-body refiner after BlazePose (`builtin` or an ONNX file):
    /// joints 1-8 placed by a network trained on rendered people, in the
    /// rig's joint definition (README, "The upper-body refiner"). Off by
    /// default: it has not been measured on real people.
    #[arg(long, value_name = "builtin|FILE")]
    refiner: Option<deixis_vision::refine::RefinerModel>,
    /// Whose wrists the log carries: `blazepose`, or `movenet` (MoveNet
    /// Thunder on the upper body, after the refiner, which it needs;
    /// `scripts/fetch-models.sh` converts it; README, "A second network for
    /// the wrists"). As `simulate --pixels --wrists`.
    #[arg(long, value_name = "blazepose|movenet", default_value = "blazepose")]
    wrists: String,
    /// A YOLO window detector (ONNX) instead of the built-in one.
    #[arg(long, value_name = "FILE")]
    detector_model: Option<PathBuf>,
    /// The window classes of --detector-model.
    #[arg(long, default_value = "0")]
    window_class: String,
    /// Smallest window score kept [default: 0.5 built-in, 0.25 other models].
    #[arg(long)]
    min_score: Option<f64>,
    /// Also look for windows in an N × N grid of tiles overlapping by half,
    /// for far facades; 1 + N² passes of the detector, N at most 4.
    #[arg(long, default_value_t = 1, value_name = "N")]
    tiles: u32,
    /// Run the window detector within the pixels of an N × N input (a
    /// multiple of 32) instead of the model's own budget [default: 320 for
    /// the built-in model; a model of yours, its own]: larger sees small
    /// windows larger, at a cost that grows with N². Only for a model
    /// exported with a free input size (the built-in one is).
    #[arg(long, value_name = "N")]
    input_side: Option<u32>,
    /// Also write each frame with what was seen drawn on it, as PNG.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    if let Some(s) = a.min_score {
        crate::io::in_range_f64("--min-score", s, 0.0, 1.0)?;
    }
    crate::io::check_tiles(a.tiles)?;
    let cf = crate::io::camera_file(&a.camera)?;
    let mut cfg = PerceptionConfig::new(cf, a.models.clone().unwrap_or_else(default_model_dir));
    cfg.backend = a.backend;
    cfg.pose = PoseOptions {
        tracking: crate::io::pose_tracking(&a.input, a.fps, a.no_tracking),
        model: a.pose_model,
        ..PoseOptions::default()
    };
    crate::io::pose_tiles(a.pose_tiles, &mut cfg.pose)?;
    let defaults = DetectOptions::for_model(a.detector_model.is_none());
    cfg.detect = DetectOptions {
        classes: crate::io::classes(&a.window_class, "--window-class")?,
        min_score: a.min_score.unwrap_or(defaults.min_score),
        tiles: a.tiles,
        input_side: a.input_side,
        ..defaults
    };
    cfg.detector_model = a.detector_model.clone();
    cfg.refiner.clone_from(&a.refiner);
    cfg.movenet_wrists = crate::io::movenet_wrists(&a.wrists, a.refiner.is_some(), &cfg.models)?;
    let mut perception = Perception::new(cfg)?;
    let mut outputs = crate::io::Outputs::new();
    if let Some(d) = &a.draw {
        outputs.folder(d)?;
    }
    let header = perception.header(Some(&a.input.display().to_string()));
    let streaming = a.log.as_os_str() == "-";
    let mut text = header_to_json(&header) + "\n";
    if streaming {
        out(&text)?;
        text.clear();
    }
    let mut source = deixis_pipeline::source::open(&a.input, a.fps)?;
    let mut failure = None;
    while let Some(f) = source.next_frame() {
        let f = match f {
            Ok(f) => f,
            Err(e) => {
                failure = Some(e);
                break;
            }
        };
        let p = perception.perceive(&f, a.trial.as_deref())?;
        if let Some(d) = &a.draw {
            // The frame's last use: draw on it rather than on a copy.
            let mut img = f.image;
            deixis_pipeline::draw::perceived(&mut img, &cf, &p);
            let path = d.join(format!("{:06}.png", f.index));
            outputs.stage(&path, |tmp| img.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        }
        let line = frame_to_json(&p.frame) + "\n";
        if streaming {
            out(&line)?;
        } else {
            text += &line;
        }
    }
    if !streaming {
        outputs.text(&a.log, &text)?;
    }
    // All or nothing: a frame that fails to decode fails the run.
    if failure.is_none() {
        outputs.commit()?;
    }
    let n = perception.frames;
    eprintln!(
        "deixis: {n} frames: {} people, {} windows, {} frames with a SLAM pose",
        perception.people, perception.boxes, perception.posed
    );
    if let Some(e) = failure {
        bail!("{e} ({n} frames before it were processed; no file was written)");
    }
    Ok(())
}
