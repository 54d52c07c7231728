//! `deixis detect`: window boxes from images and video with a YOLO model.

use crate::io::out;
use anyhow::{bail, Context, Result};
use deixis_vision::ap::{ap50_and_ap50_95, precision_recall_at, ImageBoxes};
use deixis_vision::media::{read_image, Frames};
use deixis_vision::windows::{DetectOptions, WindowDetector};
use serde_json::json;
use std::path::{Path, PathBuf};

/// Find windows in images or a video (our detector, or a YOLO model of yours).
#[derive(clap::Args)]
#[command(
    after_help = "Any ultralytics ONNX export works (YOLOv5/v7, YOLOv8/v11, YOLOv3-tiny): one
[1, 3, S, S] input, one [1, A, B] output; the layout is told from its
shape. With --eval, scores a folder in YOLO layout (images/ and labels/)
with COCO-style AP50 and AP50:95.

Examples:
  deixis detect --input facade.jpg --detector-model yolov8n-windows.onnx --json
  deixis detect --input flight.mp4 --detector-model m.onnx --window-class 0,4 --draw seen/
  deixis detect --eval ../shared/data/facades/val --detector-model m.onnx --truth-class 0,4"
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
    /// Score the detector on a folder with images/ and labels/ (YOLO txt).
    #[arg(long, value_name = "DIR", conflicts_with = "input")]
    eval: Option<PathBuf>,
    /// Under --eval, the label classes that count as windows.
    #[arg(long, default_value = "0,4")]
    truth_class: String,
    /// Frame rate of a folder of images (timestamps).
    #[arg(long)]
    fps: Option<f64>,
}

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    if let Some(s) = a.min_score {
        crate::io::in_range_f64("--min-score", s, 0.0, 1.0)?;
    }
    let defaults = DetectOptions::for_model(a.detector_model.is_none());
    let options = DetectOptions {
        classes: crate::io::classes(&a.window_class, "--window-class")?,
        min_score: a
            .min_score
            .unwrap_or(if a.eval.is_some() { 0.001 } else { defaults.min_score }),
        ..defaults
    };
    let mut det = match &a.detector_model {
        Some(p) => WindowDetector::load_onnx(p, options)?,
        None => WindowDetector::builtin(options)?,
    };
    if let Some(dir) = &a.eval {
        return eval(
            &mut det,
            dir,
            &crate::io::classes(&a.truth_class, "--truth-class")?,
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

fn eval(det: &mut WindowDetector, dir: &Path, truth_classes: &[usize], json_out: bool) -> Result<()> {
    let images = dir.join("images");
    let labels = dir.join("labels");
    let Frames::Images { files, .. } = Frames::open(&images, None)? else {
        bail!("{} is not a folder of images", images.display());
    };
    let mut per_image = Vec::with_capacity(files.len());
    for f in &files {
        let img = read_image(f)?;
        let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let lf = labels.join(format!("{stem}.txt"));
        let text = if lf.exists() {
            crate::io::read(&lf)?
        } else {
            String::new()
        };
        let truth: Vec<[f64; 4]> = deixis_core::yolo::parse(&text, &lf.display().to_string())?
            .iter()
            .filter(|d| truth_classes.contains(&(d.class as usize)))
            .filter_map(|d| d.to_box(img.width(), img.height()))
            .map(|b| [b.x1, b.y1, b.x2, b.y2])
            .collect();
        let detections = det
            .detect(&img)?
            .iter()
            .map(|w| ([w.x1, w.y1, w.x2, w.y2], w.score))
            .collect();
        per_image.push(ImageBoxes { truth, detections });
    }
    let truths: usize = per_image.iter().map(|i| i.truth.len()).sum();
    let (ap50, ap) =
        ap50_and_ap50_95(&per_image).with_context(|| format!("{} holds no window labels", labels.display()))?;
    // Precision and recall at IoU 0.5 for a few score thresholds.
    let pr: Vec<(f64, f64, f64)> = [0.1, 0.25, 0.4, 0.5, 0.7]
        .iter()
        .filter_map(|&t| precision_recall_at(&per_image, 0.5, t).map(|(p, r)| (t, p, r)))
        .collect();
    if json_out {
        let pr: Vec<_> = pr
            .iter()
            .map(|&(t, p, r)| json!({"min_score": t, "precision": p, "recall": r}))
            .collect();
        let line = json!({"images": files.len(), "windows": truths, "ap50": ap50, "ap50_95": ap, "pr_iou50": pr});
        out(&format!("{line}\n"))?;
    } else {
        let mut text = format!(
            "{} images, {truths} windows: AP50 {ap50:.3}, AP50:95 {ap:.3}\n",
            files.len()
        );
        for (t, p, r) in pr {
            text += &format!("  score >= {t:.2}: precision {p:.3}, recall {r:.3} (IoU 0.5)\n");
        }
        out(&text)?;
    }
    Ok(())
}
