//! `deixis render`: the simulator's textured scene along the paper's flight,
//! as images with exact ground truth, for trying `deixis slam`.

use anyhow::{Context, Result};
use deixis_core::camera::Camera;
use deixis_sim::render::{expose, slide_and_hover_at, TexturedScene, SHUTTER_SAMPLES};
use deixis_slam::trajectory::Pose;
use deixis_vision::media::VideoWriter;
use std::path::PathBuf;

/// Render a synthetic flight: PNG frames, the camera and the true trajectory.
#[derive(clap::Args)]
#[command(
    after_help = "A textured facade with windows 12 m away, the ground, and a person-sized
box 4 m away, seen by the Bebop 2 camera (856x480) at 30 fps: first a slide
of --slide-m metres to the right (the paper's initialisation manoeuvre),
then hovering with drift. Writes OUT/images/000000.png…, OUT/camera.yaml
(ROS camera_info) and OUT/groundtruth.tum (world_from_camera, metres); with
--video also OUT/flight.mp4 (H.264). --exposure and --noise make the frames
look as a real camera's: motion blur over the open shutter (five renders
along it) and seeded Gaussian sensor noise. The truth is the pose at the
middle of each exposure.

Example:
  deixis render --out flight/
  deixis slam --input flight/images --camera flight/camera.yaml --fps 30 --trajectory flight/slam.tum
  deixis ate --estimate flight/slam.tum --truth flight/groundtruth.tum
  deixis render --out real/ --exposure 1 --noise 4 --video
  deixis slam --input real/flight.mp4 --camera real/camera.yaml --trajectory real/slam.tum"
)]
pub struct Args {
    /// Output folder.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Frames of the sideways slide.
    #[arg(long, default_value_t = 45)]
    slide_frames: usize,
    /// Frames of hovering after it.
    #[arg(long, default_value_t = 75)]
    hover_frames: usize,
    /// Length of the slide, m.
    #[arg(long, default_value_t = 1.0)]
    slide_m: f64,
    /// Amplitude of the hovering drift, m.
    #[arg(long, default_value_t = 0.05)]
    drift_m: f64,
    /// Texture seed (and the sensor noise's).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Shutter open for this fraction of the frame interval (0: instant,
    /// 1: the whole 1/30 s).
    #[arg(long, default_value_t = 0.0, value_name = "FRACTION")]
    exposure: f64,
    /// Sensor noise, standard deviation in grey levels.
    #[arg(long, default_value_t = 0.0, value_name = "SIGMA")]
    noise: f64,
    /// Also write OUT/flight.mp4, H.264.
    #[arg(long)]
    video: bool,
    /// Bit rate of the video, kbit/s.
    #[arg(long, default_value_t = 4000)]
    bitrate_kbps: u32,
    /// Render the live procedure instead: the pixel simulator's facade and a
    /// rigged, clothed person 3 m ahead who holds a T-pose facing the drone,
    /// turns, points at a ground-floor window, lowers the arm and raises the
    /// other hand to confirm (OUT/images, OUT/camera.yaml, OUT/flight.json
    /// with the window and the phases' times; for `deixis live`).
    #[arg(long)]
    person: bool,
    /// Frames per second of --person.
    #[arg(long, default_value_t = 15.0, requires = "person")]
    person_fps: f64,
    /// The ground-floor window --person points at, by column (0: leftmost of 4).
    #[arg(long, default_value_t = 2, requires = "person")]
    column: usize,
    /// The phases of --person, NAME:SECONDS,… (slide, t-pose, stand, point,
    /// confirm) [default: slide:1.5,t-pose:2.5,stand:1,point:3,stand:0.7,confirm:1.6,stand:1].
    #[arg(long, requires = "person", value_name = "PHASES")]
    acts: Option<String>,
    /// Render N photos of facades instead, for a window detector: buildings
    /// of any size and window grid, in any look and light (day, overcast,
    /// low sun, dusk, night), from 6–45 m, up to 50° aside, in YOLO layout
    /// (OUT/images/*.jpg, OUT/labels/*.txt, class 0 "window") with
    /// OUT/dataset.json (each photo's light, distance and angle). --seed
    /// picks the set; a set is the same on any machine.
    #[arg(long, value_name = "N", conflicts_with = "person")]
    facades: Option<usize>,
}

/// The camera file of the rendered frames (no distortion).
fn camera_yaml(c: &Camera) -> String {
    format!(
        "# deixis render: the Bebop 2 camera, pinhole, no distortion\nimage_width: {}\nimage_height: {}\ncamera_name: deixis-render\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}, 0.0, {}, 0.0, {}, {}, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.0, 0.0, 0.0, 0.0, 0.0]\n",
        c.width, c.height, c.fx, c.cx, c.fy, c.cy
    )
}

/// The most frames a render may ask for (slide and hover together): 11 min
/// at 30 fps, about 5 GB of PNG.
pub const MAX_FRAMES: usize = 20_000;

/// With `--video`, OUT/flight.mp4's writer (a temporary, put in place by
/// the commit).
fn video(a: &Args, outputs: &mut crate::io::Outputs, cam: &Camera, fps: f64) -> Result<Option<VideoWriter>> {
    if !a.video {
        return Ok(None);
    }
    let path = outputs.reserve(&a.out.join("flight.mp4"))?;
    Ok(Some(VideoWriter::create(
        &path,
        cam.width,
        cam.height,
        fps,
        a.bitrate_kbps.saturating_mul(1000),
    )?))
}

/// `--person`: the live procedure's flight.
fn person(a: &Args) -> Result<()> {
    use deixis_pipeline::flight::{Flight, Script};
    let mut script = Script {
        fps: a.person_fps,
        column: a.column,
        seed: a.seed,
        ..Script::default()
    };
    if let Some(text) = &a.acts {
        script.acts = deixis_pipeline::flight::Act::parse_script(text).map_err(|e| anyhow::anyhow!("--acts: {e}"))?;
    }
    let flight = Flight::new(script)?;
    if flight.len() > MAX_FRAMES {
        anyhow::bail!(
            "--acts at --person-fps {}: {} frames, more than {MAX_FRAMES}",
            a.person_fps,
            flight.len()
        );
    }
    let cam = flight.camera;
    let images = a.out.join("images");
    let mut outputs = crate::io::Outputs::new();
    outputs.folder(&images)?;
    let mut video = video(a, &mut outputs, &cam, a.person_fps)?;
    for k in 0..flight.len() {
        let f = flight.frame(k)?;
        let path = images.join(format!("{k:06}.png"));
        outputs.stage(&path, |tmp| f.image.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        if let Some(v) = video.as_mut() {
            v.write(&f.image)?;
        }
    }
    if let Some(v) = video {
        v.finish()?;
    }
    let phases: Vec<serde_json::Value> = flight
        .phases()
        .iter()
        .map(|(act, t0, t1)| serde_json::json!({"act": act.name(), "t_start": t0, "t_end": t1}))
        .collect();
    let truth = serde_json::json!({"window": flight.window, "fps": a.person_fps, "frames": flight.len(),
        "user": {"distance_m": flight.script.distance_m, "height_m": flight.script.height_m,
                 "torso_m": flight.torso_m}, "phases": phases});
    outputs.text(&a.out.join("camera.yaml"), &camera_yaml(&cam))?;
    outputs.text(
        &a.out.join("flight.json"),
        &(serde_json::to_string_pretty(&truth)? + "\n"),
    )?;
    outputs.commit()?;
    eprintln!(
        "deixis: {} frames in {}; the user points at {}",
        flight.len(),
        a.out.display(),
        flight.window
    );
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    if !(100..=100_000).contains(&a.bitrate_kbps) {
        anyhow::bail!("--bitrate-kbps {}: must be 100 to 100000", a.bitrate_kbps);
    }
    if a.person {
        return person(&a);
    }
    if let Some(n) = a.facades {
        return facades(&a.out, n, a.seed);
    }
    if !(0.0..=1.0).contains(&a.exposure) {
        anyhow::bail!(
            "--exposure {} is not a fraction of the frame interval (0-1)",
            a.exposure
        );
    }
    if !(a.noise.is_finite() && a.noise >= 0.0 && a.noise <= 255.0) {
        anyhow::bail!(
            "--noise {} is not a standard deviation in grey levels (0 to 255)",
            a.noise
        );
    }
    let n = a.slide_frames.saturating_add(a.hover_frames);
    if n == 0 || n > MAX_FRAMES {
        anyhow::bail!(
            "--slide-frames {} and --hover-frames {}: together 1 to {MAX_FRAMES} frames",
            a.slide_frames,
            a.hover_frames
        );
    }
    crate::io::in_range_f64("--slide-m", a.slide_m, -100.0, 100.0)?;
    crate::io::in_range_f64("--drift-m", a.drift_m, 0.0, 10.0)?;
    let cam = Camera::BEBOP2;
    let scene = TexturedScene {
        seed: a.seed,
        ..TexturedScene::default()
    };
    let at = |f: f64| slide_and_hover_at(a.slide_frames, a.slide_m, a.drift_m, 1.8, f);
    let images = a.out.join("images");
    let mut outputs = crate::io::Outputs::new();
    outputs.folder(&images)?;
    let mut video = video(&a, &mut outputs, &cam, 30.0)?;
    let mut truth = Vec::with_capacity(n);
    for i in 0..n {
        // Five renders spread over the open shutter, centred on the frame.
        let offsets: &[f64] = if a.exposure > 0.0 { &SHUTTER_SAMPLES } else { &[0.0] };
        let exposure = offsets
            .iter()
            .map(|o| scene.render(&cam, &at(i as f64 + o * a.exposure)))
            .collect();
        let r = expose(exposure, a.noise, a.seed.rotate_left(32) ^ i as u64).context("no frame rendered")?;
        let img = image::GrayImage::from_raw(r.width as u32, r.height as u32, r.gray)
            .context("rendered frame has the wrong size")?;
        let path = images.join(format!("{i:06}.png"));
        outputs.stage(&path, |tmp| img.save(tmp).map_err(|e| anyhow::anyhow!("{e}")))?;
        if let Some(v) = video.as_mut() {
            v.write(&image::DynamicImage::ImageLuma8(img).to_rgb8())?;
        }
        let pose = at(i as f64);
        truth.push(Pose {
            t: i as f64 / 30.0,
            position: pose.centre,
            rotation: pose.world_from_camera_quaternion(),
        });
    }
    if let Some(v) = video {
        v.finish()?;
    }
    outputs.text(&a.out.join("camera.yaml"), &camera_yaml(&cam))?;
    outputs.text(&a.out.join("groundtruth.tum"), &crate::io::tum_text(&truth)?)?;
    outputs.commit()?;
    eprintln!("deixis: {n} frames in {}", a.out.display());
    Ok(())
}

/// The most photos `--facades` renders.
const MAX_FACADES: usize = 100_000;

/// `--facades N`: a detector's photo set, rendered on every core a batch at
/// a time.
fn facades(out: &std::path::Path, n: usize, seed: u64) -> Result<()> {
    if n == 0 || n > MAX_FACADES {
        anyhow::bail!("--facades {n}: must be 1 to {MAX_FACADES}");
    }
    let mut outputs = crate::io::Outputs::new();
    outputs.folder(&out.join("images"))?;
    outputs.folder(&out.join("labels"))?;
    let threads = std::thread::available_parallelism().map_or(1, |t| t.get());
    let mut index = Vec::with_capacity(n);
    let mut windows = 0;
    let batch = 16 * threads;
    for start in (0..n).step_by(batch) {
        let end = (start + batch).min(n);
        let rendered = deixis_sim::par_map(
            end - start,
            threads,
            |k| deixis_sim::facades::sample(seed, (start + k) as u64),
            |_| {},
        )
        .map_err(|e| anyhow::anyhow!("rendering: {e}"))?;
        for (i, s) in (start..end).zip(rendered) {
            let name = format!("facade_{seed}_{i:06}");
            let (w, h) = (s.frame.width, s.frame.height);
            let img = image::RgbImage::from_raw(w as u32, h as u32, s.frame.rgb)
                .context("a rendered frame of the wrong size")?;
            // JPEG at a quality drawn from the photo's index: the artefacts
            // of a real camera's files.
            let quality = 70 + (deixis_sim::render::value_hash(seed, i as i64, 17) * 26.0) as u8;
            outputs.stage(&out.join("images").join(format!("{name}.jpg")), |tmp| {
                let f = std::io::BufWriter::new(std::fs::File::create(tmp)?);
                image::codecs::jpeg::JpegEncoder::new_with_quality(f, quality)
                    .encode_image(&img)
                    .map_err(|e| anyhow::anyhow!("{e}"))
            })?;
            let (w, h) = (w as f64, h as f64);
            let mut labels = String::new();
            for b in &s.boxes {
                labels += &format!(
                    "0 {:.6} {:.6} {:.6} {:.6}\n",
                    (b[0] + b[2]) / 2.0 / w,
                    (b[1] + b[3]) / 2.0 / h,
                    (b[2] - b[0]) / w,
                    (b[3] - b[1]) / h
                );
            }
            windows += s.boxes.len();
            outputs.stage(&out.join("labels").join(format!("{name}.txt")), |tmp| {
                Ok(std::fs::write(tmp, labels.as_bytes())?)
            })?;
            index.push(serde_json::json!({
                "image": format!("images/{name}.jpg"), "windows": s.boxes.len(), "light": s.light.name(),
                "distance_m": (s.distance_m * 100.0).round() / 100.0, "aside_deg": (s.aside_deg * 10.0).round() / 10.0,
                "jpeg_quality": quality,
            }));
        }
    }
    let meta = serde_json::json!({
        "generator": "deixis render --facades", "seed": seed, "photos": n, "windows": windows,
        "class": "0 window", "photos_list": index,
    });
    let text = serde_json::to_string_pretty(&meta)?;
    outputs.stage(&out.join("dataset.json"), |tmp| {
        Ok(std::fs::write(tmp, text.as_bytes())?)
    })?;
    outputs.commit()?;
    eprintln!("deixis: {n} facade photos, {windows} windows, in {}", out.display());
    Ok(())
}
