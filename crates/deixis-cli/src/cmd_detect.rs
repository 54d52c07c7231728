//! `deixis detect`: window boxes from images and video with a YOLO model.

use crate::io::out;
use anyhow::{Context, Result};
use deixis_vision::ap::Size;
use deixis_vision::eval::{score_folder, FolderScore};
use deixis_vision::infer::Runtime;
use deixis_vision::media::Frames;
use deixis_vision::windows::{DetectOptions, WindowDetector};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Find windows in images or a video (our detector, or a YOLO model of yours).
#[derive(clap::Args)]
#[command(
    after_help = "Any ultralytics ONNX export works (YOLOv5/v7, YOLOv8/v11, YOLOv3-tiny): one
[1, 3, S, S] input, one [1, A, B] output; the layout is told from its
shape. With --eval, scores folders in YOLO layout (images/ and labels/)
COCO-style: a table with a row per folder of AP50, AP50:95, AP50 of the
small (< 32x32 px), medium and large windows with their counts, and
precision and recall at score 0.5; then, per folder, the three photos
that miss the most windows at 0.5 (a folder's score sums over its
windows, so one photo of many can decide it). --held-out scores only the held-out
fifth of each folder (every 5th photo in name order), the photos
tools/train_windows.py --train-fifths leaves out of training.

Examples:
  deixis detect --input facade.jpg --detector-model yolov8n-windows.onnx --json
  deixis detect --input flight.mp4 --detector-model m.onnx --window-class 0,4 --draw seen/
  deixis detect --eval ../shared/data/facades/val --detector-model m.onnx --truth-class 0,4
  deixis detect --eval ../shared/data/facades-cmp --held-out --truth-class 0"
)]
pub struct Args {
    /// An image, a folder of images (name order) or an MP4/MOV H.264 video.
    #[arg(long, value_name = "PATH", required_unless_present = "eval")]
    input: Option<PathBuf>,
    /// A detector of your own: an ONNX file [default: the built-in one].
    #[arg(long, value_name = "FILE")]
    detector_model: Option<PathBuf>,
    /// The model's classes that are windows, comma-separated (the built-in
    /// model has one, 0).
    #[arg(long, default_value = "0")]
    window_class: String,
    /// Drop boxes scoring below this [default: 0.5 for the built-in model,
    /// whose scores estimate the box's IoU; 0.25 for yours; 0.001 under
    /// --eval, as COCO scores].
    #[arg(long)]
    min_score: Option<f64>,
    /// Print one JSON line per image or frame.
    #[arg(long)]
    json: bool,
    /// Also write each frame with its boxes drawn, as PNG, into this folder.
    #[arg(long, value_name = "DIR")]
    draw: Option<PathBuf>,
    /// Score the detector on folders with images/ and labels/ (YOLO txt).
    #[arg(long, value_name = "DIR", num_args = 1.., conflicts_with = "input")]
    eval: Vec<PathBuf>,
    /// Under --eval, score each folder's held-out fifth only.
    #[arg(long, requires = "eval")]
    held_out: bool,
    /// Under --eval, the label classes that count as windows.
    #[arg(long, default_value = "0,4")]
    truth_class: String,
    /// Also look at an N × N grid of tiles overlapping by half, for small
    /// windows (far facades); 1 + N² passes of the network, N at most 4.
    #[arg(long, default_value_t = 1, value_name = "N")]
    tiles: u32,
    /// Run the window detector within the pixels of an N × N input (a
    /// multiple of 32) instead of the model's own budget [default: 320 for
    /// the built-in model; a model of yours, its own]: larger sees small
    /// windows larger, at a cost that grows with N². Only for a model
    /// exported with a free input size (the built-in one is).
    #[arg(long, value_name = "N")]
    input_side: Option<u32>,
    /// Frame rate of a folder of images (timestamps).
    #[arg(long)]
    fps: Option<f64>,
    /// Runtime of the built-in detector: tract (pure Rust) or ort (ONNX
    /// Runtime, one thread; needs the `ort` build feature and
    /// scripts/fetch-models.sh --ort). A model of yours runs on tract.
    #[arg(long, default_value = "tract", conflicts_with = "detector_model")]
    backend: Runtime,
    /// Folder with ONNX Runtime's library, for --backend ort [default:
    /// models/ next to the workspace, or ORT_DYLIB_PATH].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    crate::io::check_tiles(a.tiles)?;
    if let Some(s) = a.min_score {
        crate::io::in_range_f64("--min-score", s, 0.0, 1.0)?;
    }
    let defaults = DetectOptions::for_model(a.detector_model.is_none());
    let options = DetectOptions {
        classes: crate::io::classes(&a.window_class, "--window-class")?,
        min_score: a
            .min_score
            .unwrap_or(if a.eval.is_empty() { defaults.min_score } else { 0.001 }),
        tiles: a.tiles,
        input_side: a.input_side,
        ..defaults
    };
    let mut det = match &a.detector_model {
        Some(p) => WindowDetector::load_onnx(p, options)?,
        None => WindowDetector::builtin_on(
            a.backend,
            &a.models
                .clone()
                .unwrap_or_else(deixis_vision::blazepose::default_model_dir),
            options,
        )?,
    };
    if !a.eval.is_empty() {
        return eval(
            &mut det,
            &a.eval,
            &crate::io::classes(&a.truth_class, "--truth-class")?,
            a.held_out,
            a.json,
        );
    }
    let input = a.input.as_deref().unwrap_or(Path::new("."));
    let video = deixis_vision::media::is_video(input);
    let mut outputs = crate::io::Outputs::new();
    if let Some(d) = &a.draw {
        outputs.folder(d)?;
    }
    let (mut n, mut found) = (0u64, 0usize);
    for f in Frames::open(input, a.fps)? {
        let f = f?;
        let windows = det
            .detect(&f.image)
            .with_context(|| format!("{} frame {}", f.source, f.index))?;
        n += 1;
        found += windows.len();
        let r2 = |v: f64| (v * 100.0).round() / 100.0;
        if a.json {
            let line = json!({
                "image": f.source, "frame": f.index, "width": f.image.width(), "height": f.image.height(),
                "windows": windows.iter().map(|w| json!({"x1": r2(w.x1), "y1": r2(w.y1), "x2": r2(w.x2), "y2": r2(w.y2), "score": (w.score * 1e4).round() / 1e4})).collect::<Vec<_>>(),
            });
            out(&format!("{line}\n"))?;
        } else {
            out(&format!("{} frame {}: {} windows\n", f.source, f.index, windows.len()))?;
        }
        if let Some(d) = &a.draw {
            let mut img = f.image; // its last use: draw on it, not on a copy
            let width = (f64::from(img.width().max(img.height())) / 400.0).max(2.0);
            for w in &windows {
                deixis_vision::draw::rect(&mut img, [w.x1, w.y1, w.x2, w.y2], width, [0, 230, 255]);
            }
            let stem = Path::new(&f.source)
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("frame");
            let name = if video {
                format!("{stem}_{:012}.png", f.index)
            } else {
                format!("{stem}.png")
            };
            outputs.stage(&d.join(&name), |tmp| img.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        }
    }
    outputs.commit()?;
    eprintln!("deixis: {n} frames, {found} windows");
    Ok(())
}

fn eval(
    det: &mut WindowDetector,
    dirs: &[PathBuf],
    truth_classes: &[usize],
    held_out: bool,
    json_out: bool,
) -> Result<()> {
    let mut rows: Vec<(String, FolderScore)> = Vec::with_capacity(dirs.len());
    for dir in dirs {
        let s = score_folder(det, dir, truth_classes, held_out).map_err(|e| anyhow::anyhow!("{}", e.0))?;
        rows.push((dir.display().to_string(), s));
    }
    // Four decimals: a bar such as AP50 ≥ 0.80 is read from these.
    let r4 = |v: f64| (v * 1e4).round() / 1e4;
    let at = |s: &FolderScore, t: f64| s.pr_iou50.iter().find(|x| (x.0 - t).abs() < 1e-9).map(|x| (x.1, x.2));
    if json_out {
        let mut text = String::new();
        for (name, s) in &rows {
            let pr: Vec<_> = s
                .pr_iou50
                .iter()
                .map(|&(t, p, r)| json!({"min_score": t, "precision": r4(p), "recall": r4(r)}))
                .collect();
            let sizes: serde_json::Map<String, serde_json::Value> = Size::ALL
                .iter()
                .enumerate()
                .map(|(k, z)| {
                    (
                        z.name().to_string(),
                        json!({"windows": s.windows_by_size[k], "ap50": s.ap50_by_size[k].map(r4)}),
                    )
                })
                .collect();
            let missed: Vec<_> = s
                .most_missed
                .iter()
                .map(|m| json!({"photo": m.photo, "windows": m.windows, "missed": m.missed}))
                .collect();
            let line = json!({
                "folder": name, "held_out": held_out, "images": s.photos, "windows": s.windows,
                "ap50": r4(s.ap50), "ap50_95": r4(s.ap50_95), "by_size": sizes, "pr_iou50": pr,
                "most_missed": missed,
            });
            text += &format!("{line}\n");
        }
        return out(&text);
    }
    let width = rows.iter().map(|r| r.0.len()).max().unwrap_or(6).max(6);
    let mut text = format!(
        "{:<width$}  photos  windows   AP50  AP50:95   AP50 small (n)   medium (n)    large (n)  P@0.5  R@0.5\n",
        if held_out { "folder (held-out fifth)" } else { "folder" }
    );
    let cell = |ap: Option<f64>, n: usize| match ap {
        Some(v) => format!("{v:.3} ({n})"),
        None => format!("- ({n})"),
    };
    for (name, s) in &rows {
        let (p, r) = at(s, 0.5).map_or(("-".to_string(), "-".to_string()), |(p, r)| {
            (format!("{p:.3}"), format!("{r:.3}"))
        });
        text += &format!(
            "{name:<width$}  {:>6}  {:>7}  {:.3}    {:.3}  {:>15}  {:>11}  {:>11}  {p:>5}  {r:>5}\n",
            s.photos,
            s.windows,
            s.ap50,
            s.ap50_95,
            cell(s.ap50_by_size[0], s.windows_by_size[0]),
            cell(s.ap50_by_size[1], s.windows_by_size[1]),
            cell(s.ap50_by_size[2], s.windows_by_size[2]),
        );
    }
    // A folder's score sums over its windows: the photos that weigh most.
    for (name, s) in &rows {
        if s.most_missed.is_empty() {
            continue;
        }
        let list: Vec<String> = s
            .most_missed
            .iter()
            .map(|m| format!("{} {} of {}", m.photo, m.missed, m.windows))
            .collect();
        text += &format!("most windows missed at 0.5, {name}: {}\n", list.join(", "));
    }
    out(&text)
}
