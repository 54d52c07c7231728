//! `deixis import`: other tools' output into an observation log.

use crate::io::{read, write_atomic};
use anyhow::{bail, Context, Result};
use deixis_core::log::{Frame, Header, Log};
use deixis_core::openpose::parse_people;
use serde_json::json;
use std::path::PathBuf;

/// Import other tools' output into an observation log.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand)]
enum What {
    /// OpenPose BODY_25 JSON: a folder of `*_keypoints.json`, one per frame.
    ///
    /// Frames are taken in file-name order at --fps; keypoints are undistorted
    /// with the camera file's distortion, if it has any.
    ///
    /// Example:
    ///   deixis import openpose run/json --camera bebop2.yaml --fps 16 -o run.jsonl
    #[command(verbatim_doc_comment)]
    Openpose(OpenposeArgs),
    /// YOLO detections (`class cx cy w h [score]`, normalised; one `*.txt`
    /// per frame, in name order) into an existing log's `windows`.
    ///
    /// Example:
    ///   deixis import yolo run/labels --log run.jsonl --window-class 0,4 -o run-with-windows.jsonl
    #[command(verbatim_doc_comment)]
    Yolo(YoloArgs),
}

#[derive(clap::Args)]
struct YoloArgs {
    /// Folder of YOLO `*.txt` files, one per frame of the log.
    dir: PathBuf,
    /// The log whose frames get the boxes (its camera gives the image size).
    #[arg(long, value_name = "LOG")]
    log: PathBuf,
    /// The classes that are windows, comma-separated.
    #[arg(long, default_value = "0")]
    window_class: String,
    /// Drop detections scored below this.
    #[arg(long, default_value_t = 0.0)]
    min_score: f64,
    /// Output log.
    #[arg(short = 'o', long, value_name = "LOG")]
    output: PathBuf,
}

#[derive(clap::Args)]
struct OpenposeArgs {
    /// Folder of OpenPose `*_keypoints.json` files.
    dir: PathBuf,
    /// Camera file: ROS camera_info YAML or ORB-SLAM2/3 settings YAML.
    #[arg(long, value_name = "FILE")]
    camera: PathBuf,
    /// Frame rate of the recording, Hz.
    #[arg(long)]
    fps: f64,
    /// Output log.
    #[arg(short = 'o', long, value_name = "LOG")]
    output: PathBuf,
    /// Trial name to give every frame (default: none, so that decisions use
    /// sliding windows of time).
    #[arg(long)]
    trial: Option<String>,
}

pub fn run(a: Args) -> Result<()> {
    match a.what {
        What::Openpose(o) => openpose(o),
        What::Yolo(y) => yolo(y),
    }
}

/// The files of `dir` whose names end with `suffix`, in name order.
fn files_ending(dir: &std::path::Path, suffix: &str) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("cannot read folder {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with(suffix))
        })
        .collect();
    files.sort();
    Ok(files)
}

fn yolo(a: YoloArgs) -> Result<()> {
    let classes: Vec<u32> = crate::io::classes(&a.window_class, "--window-class")?;
    crate::io::in_range_f64("--min-score", a.min_score, 0.0, 1.0)?;
    let mut log = deixis_core::log::read_log(&read(&a.log)?).with_context(|| format!("{}", a.log.display()))?;
    let files = files_ending(&a.dir, ".txt")?;
    if files.len() != log.frames.len() {
        bail!(
            "{} holds {} `*.txt` files but {} has {} frames: one file per frame is needed",
            a.dir.display(),
            files.len(),
            a.log.display(),
            log.frames.len()
        );
    }
    let (w, h) = (log.header.camera.width, log.header.camera.height);
    let mut n = 0;
    for (f, frame) in files.iter().zip(log.frames.iter_mut()) {
        let dets = deixis_core::yolo::parse(&read(f)?, &f.display().to_string())?;
        frame.windows = dets
            .iter()
            .filter(|d| classes.contains(&d.class) && d.score.is_none_or(|s| s >= a.min_score))
            .filter_map(|d| d.to_box(w, h))
            .collect();
        n += frame.windows.len();
    }
    write_atomic(&a.output, &crate::io::log_text(&log)?)?;
    eprintln!(
        "deixis: wrote {n} window boxes into {} frames of {}",
        log.frames.len(),
        a.output.display()
    );
    Ok(())
}

fn openpose(a: OpenposeArgs) -> Result<()> {
    crate::io::check_fps(Some(a.fps))?;
    let cam = crate::io::camera_file(&a.camera)?;
    let files = files_ending(&a.dir, "_keypoints.json")?;
    if files.is_empty() {
        bail!("{} holds no OpenPose `*_keypoints.json` file", a.dir.display());
    }
    let mut frames = Vec::with_capacity(files.len());
    for (i, f) in files.iter().enumerate() {
        let mut people = parse_people(&read(f)?, &f.display().to_string())?;
        deixis_pipeline::undistort::people(&cam, &mut people);
        frames.push(Frame {
            trial: a.trial.clone(),
            t: i as f64 / a.fps,
            people,
            ..Frame::default()
        });
    }
    let header = Header {
        camera: cam.camera,
        calibration: None,
        keypoints: None,
        meta: Some(
            json!({"source": "openpose", "dir": a.dir.display().to_string(), "frames": files.len(), "fps": a.fps}),
        ),
    };
    let n = frames.len();
    write_atomic(&a.output, &crate::io::log_text(&Log { header, frames })?)?;
    eprintln!("deixis: wrote {n} frames to {}", a.output.display());
    Ok(())
}
