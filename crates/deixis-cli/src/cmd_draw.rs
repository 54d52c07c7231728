//! `deixis draw`: a picture of what the drone saw in one trial and what the
//! selector made of it.

use crate::io::read;
use anyhow::{anyhow, bail, Context, Result};
use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, FrameOut, SelectOptions};
use deixis_core::log::{read_log, Frame};
use deixis_core::select::Method;
use plotters::prelude::*;
use std::path::PathBuf;

/// Draw one trial of a log: skeletons, window boxes, map points, hits, decision.
#[derive(clap::Args)]
#[command(
    after_help = "Draws the trial's frame in the middle (people, window boxes, map points
coloured by depth), every frame's pointed point (small dots), the trial's
decision (the chosen window filled) and the fused point (cross). With
--frames, over the picture of that frame (the one of the video or folder
nearest its time); without, on a blank page.

Examples:
  deixis simulate --protocol table2 --write out/
  deixis draw --log out/table2-gazebo.jsonl --trial exp3-p6-w2 -o exp3-p6-w2.png
  deixis perceive --input flight.mp4 --camera cam.yaml --log f.jsonl --trial t1
  deixis draw --log f.jsonl --frames flight.mp4 -o t1.png"
)]
pub struct Args {
    /// The observation log.
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// The trial to draw (default: the first).
    #[arg(long)]
    trial: Option<String>,
    /// The selector whose decision is drawn.
    #[arg(long, default_value = "fused-ray")]
    method: String,
    /// A calibration file (default: the log's, or the general model).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// The video or folder of images the log was perceived from: the
    /// drawing is made over the picture of the trial's middle frame (the
    /// log's points are undistorted; a lens with strong distortion puts
    /// them a little off its picture). A folder of folders (`simulate
    /// --pixels --write-frames DIR`'s DIR/<log>) is read as one sequence,
    /// its folders in name order.
    #[arg(long, value_name = "VIDEO|DIR")]
    frames: Option<PathBuf>,
    /// Frame rate of a folder of images, as given to `perceive`; videos
    /// carry their own.
    #[arg(long)]
    fps: Option<f64>,
    /// The PNG to write.
    #[arg(short = 'o', long, value_name = "FILE.png")]
    output: PathBuf,
}

/// The folders of a folder of folders (`simulate --pixels --write-frames`'
/// folder of a log: a folder per clip), in name order; `None` for a video
/// or a folder of images.
fn clip_folders(source: &std::path::Path) -> Result<Option<Vec<PathBuf>>> {
    if !source.is_dir() {
        return Ok(None);
    }
    let mut dirs = Vec::new();
    for e in std::fs::read_dir(source).with_context(|| format!("{}", source.display()))? {
        let e = e.with_context(|| format!("{}", source.display()))?;
        let path = e.path();
        if path.is_dir() {
            dirs.push(path);
        } else {
            // A file: a folder of images, read as one.
            return Ok(None);
        }
    }
    dirs.sort();
    Ok((!dirs.is_empty()).then_some(dirs))
}

/// The picture of the frame of `source` nearest the time `t` (frames come
/// in time order, so the search stops once they move away from it). A
/// folder of clip folders is one sequence, the clips one after another,
/// frame k of it at k / fps.
fn picture_at(source: &std::path::Path, fps: Option<f64>, t: f64) -> Result<image::RgbImage> {
    let (parts, chained) = match clip_folders(source)? {
        Some(dirs) => {
            let fps = fps.with_context(|| {
                format!(
                    "{} is a folder of clip folders: give its frame rate (--fps)",
                    source.display()
                )
            })?;
            (dirs, Some(fps))
        }
        None => (vec![source.to_path_buf()], None),
    };
    let mut best: Option<(f64, image::RgbImage)> = None;
    let mut k = 0u64;
    'parts: for part in &parts {
        let mut frames = deixis_pipeline::source::open(part, fps)?;
        for f in &mut frames {
            let f = f.with_context(|| format!("{}", part.display()))?;
            let ft = chained.map_or(f.t, |fps| k as f64 / fps);
            k += 1;
            let d = (ft - t).abs();
            if best.as_ref().is_some_and(|(b, _)| d > *b) {
                break 'parts;
            }
            best = Some((d, f.image));
        }
    }
    best.map(|(_, img)| img)
        .with_context(|| format!("{} has no frame", source.display()))
}

/// The body's limbs (BODY_25's without face and feet).
fn bones() -> impl Iterator<Item = (usize, usize)> {
    deixis_vision::draw::BODY25_LIMBS
        .into_iter()
        .filter(|&(a, b)| a <= 14 && b <= 14)
}

fn depth_colour(d: f64, lo: f64, hi: f64) -> RGBColor {
    let t = if hi > lo {
        ((d - lo) / (hi - lo)).clamp(0.0, 1.0)
    } else {
        0.5
    };
    RGBColor((255.0 * (1.0 - t)) as u8, (80.0 + 100.0 * t) as u8, (255.0 * t) as u8)
}

/// The largest drawing, px a side (a header may name any camera size).
pub const MAX_SIDE_PX: u32 = 8192;

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    let method = Method::parse(&a.method).with_context(|| format!("unknown method `{}`", a.method))?;
    let log = read_log(&read(&a.log)?).with_context(|| format!("{}", a.log.display()))?;
    let trial = match &a.trial {
        Some(t) => t.clone(),
        None => log
            .frames
            .iter()
            .find_map(|f| f.trial.clone())
            .context("the log has no trial; pass --trial")?,
    };
    let frames: Vec<Frame> = log
        .frames
        .iter()
        .filter(|f| f.trial.as_deref() == Some(trial.as_str()))
        .cloned()
        .collect();
    if frames.is_empty() {
        bail!("{} has no trial `{trial}`", a.log.display());
    }
    let cal = match &a.calibration {
        Some(p) => Calibration::from_json_str(&read(p)?).with_context(|| format!("{}", p.display()))?,
        None => log
            .header
            .calibration
            .clone()
            .unwrap_or_else(|| Calibration::general(&log.header.camera, None)),
    };
    let mut hits: Vec<[f64; 2]> = Vec::new();
    let mut decision = None;
    Engine::new(SelectOptions {
        method,
        ..SelectOptions::default()
    })
    .run(
        &log.header,
        &cal,
        &frames,
        |f: &FrameOut| hits.extend(f.target_px),
        |d| decision = Some(d),
    );
    let decision = decision.context("no decision")?;
    let f = &frames[frames.len() / 2];
    let (w, h) = (log.header.camera.width, log.header.camera.height);
    plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular())
        .map_err(|_| anyhow!("the embedded font does not load"))?;
    if w == 0 || h == 0 || w > MAX_SIDE_PX || h > MAX_SIDE_PX {
        bail!(
            "{}: the camera is {w}x{h} px; a drawing is 1 to {MAX_SIDE_PX} px a side",
            a.log.display()
        );
    }
    let mut pixels = match &a.frames {
        Some(src) => {
            let img = picture_at(src, a.fps, f.t)?;
            if img.dimensions() != (w, h) {
                bail!(
                    "{}: its frames are {}x{} px, the log's camera {w}x{h} px",
                    src.display(),
                    img.width(),
                    img.height()
                );
            }
            img.into_raw()
        }
        None => [250u8, 250, 245].repeat(w as usize * h as usize),
    };
    // Over a picture, the boxes in yellow, the label on a white band.
    let over_picture = a.frames.is_some();
    let box_colour = if over_picture { RGBColor(255, 215, 0) } else { BLACK };
    let mut outputs = crate::io::Outputs::new();
    outputs.stage_as(&a.output, Some("png"), |tmp| {
        {
            let root = BitMapBackend::with_buffer(&mut pixels, (w, h)).into_drawing_area();
            let e = |e: DrawingAreaErrorKind<_>| anyhow!("{e}");
            let (lo, hi) = f.map_points.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), p| {
                (lo.min(p.depth), hi.max(p.depth))
            });
            for p in &f.map_points {
                root.draw(&Circle::new(
                    (p.u as i32, p.v as i32),
                    2,
                    depth_colour(p.depth, lo, hi).filled(),
                ))
                .map_err(e)?;
            }
            for b in &f.windows {
                let chosen = b.id.is_some() && b.id == decision.window;
                let style = if chosen {
                    RGBColor(40, 170, 60).mix(0.5).filled()
                } else {
                    box_colour.stroke_width(2)
                };
                root.draw(&Rectangle::new(
                    [(b.x1 as i32, b.y1 as i32), (b.x2 as i32, b.y2 as i32)],
                    style,
                ))
                .map_err(e)?;
                if let Some(id) = &b.id {
                    root.draw(&Text::new(
                        id.clone(),
                        (b.x1 as i32 + 2, b.y1 as i32 + 2),
                        ("sans-serif", 12),
                    ))
                    .map_err(e)?;
                }
            }
            for (i, s) in f.people.iter().enumerate() {
                let c = if i == 0 {
                    RGBColor(200, 40, 40)
                } else {
                    RGBColor(120, 60, 160)
                };
                for (a, b) in bones() {
                    if let (Some(p), Some(q)) = (s.get(a), s.get(b)) {
                        root.draw(&PathElement::new(
                            vec![(p.x as i32, p.y as i32), (q.x as i32, q.y as i32)],
                            c.stroke_width(2),
                        ))
                        .map_err(e)?;
                    }
                }
            }
            for p in &hits {
                root.draw(&Circle::new(
                    (p[0] as i32, p[1] as i32),
                    2,
                    RGBColor(255, 140, 0).filled(),
                ))
                .map_err(e)?;
            }
            if let Some(t) = decision.target_px {
                let (x, y) = (t[0] as i32, t[1] as i32);
                root.draw(&PathElement::new(vec![(x - 8, y), (x + 8, y)], BLACK.stroke_width(3)))
                    .map_err(e)?;
                root.draw(&PathElement::new(vec![(x, y - 8), (x, y + 8)], BLACK.stroke_width(3)))
                    .map_err(e)?;
            }
            let label = format!(
                "{trial}  {}: {}  ({} frames)",
                method.name(),
                decision.window.as_deref().unwrap_or("none"),
                decision.frames
            );
            if over_picture {
                let width = 9 * label.chars().count() as i32 + 16;
                root.draw(&Rectangle::new([(0, 0), (width, 30)], WHITE.mix(0.8).filled()))
                    .map_err(e)?;
            }
            root.draw(&Text::new(label, (8, 8), ("sans-serif", 16))).map_err(e)?;
            root.present().map_err(e)?;
        }
        let img = image::RgbImage::from_raw(w, h, std::mem::take(&mut pixels))
            .context("the drawing's buffer has the wrong size")?;
        img.save_with_format(tmp, image::ImageFormat::Png)
            .with_context(|| format!("cannot write {}", tmp.display()))?;
        Ok(())
    })?;
    outputs.commit()?;
    eprintln!("deixis: wrote {}", a.output.display());
    Ok(())
}
