//! `deixis render`: the simulator's textured scene along the paper's flight,
//! as images with exact ground truth, for trying `deixis slam`.

use crate::io::write_atomic;
use anyhow::{Context, Result};
use deixis_core::camera::Camera;
use deixis_sim::render::{slide_and_hover, TexturedScene};
use deixis_slam::trajectory::{write_tum, Pose};
use std::path::PathBuf;

/// Render a synthetic flight: PNG frames, the camera and the true trajectory.
#[derive(clap::Args)]
#[command(
    after_help = "A textured facade with windows 12 m away, the ground, and a person-sized
box 4 m away, seen by the Bebop 2 camera (856x480) at 30 fps: first a slide
of --slide-m metres to the right (the paper's initialisation manoeuvre),
then hovering with drift. Writes OUT/images/000000.png…, OUT/camera.yaml
(ROS camera_info) and OUT/groundtruth.tum (world_from_camera, metres).

Example:
  deixis render --out flight/
  deixis slam --input flight/images --camera flight/camera.yaml --fps 30 --trajectory flight/slam.tum
  deixis ate --estimate flight/slam.tum --truth flight/groundtruth.tum"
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
    /// Texture seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
}

/// The camera file of the rendered frames (no distortion).
fn camera_yaml(c: &Camera) -> String {
    format!(
        "# deixis render: the Bebop 2 camera, pinhole, no distortion\nimage_width: {}\nimage_height: {}\ncamera_name: deixis-render\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [{}, 0.0, {}, 0.0, {}, {}, 0.0, 0.0, 1.0]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0.0, 0.0, 0.0, 0.0, 0.0]\n",
        c.width, c.height, c.fx, c.cx, c.fy, c.cy
    )
}

pub fn run(a: Args) -> Result<()> {
    let cam = Camera::BEBOP2;
    let scene = TexturedScene {
        seed: a.seed,
        ..TexturedScene::default()
    };
    let flight = slide_and_hover(a.slide_frames, a.hover_frames, a.slide_m, a.drift_m, 1.8);
    let images = a.out.join("images");
    std::fs::create_dir_all(&images).with_context(|| format!("cannot create {}", images.display()))?;
    let mut truth = Vec::with_capacity(flight.len());
    for (i, pose) in flight.iter().enumerate() {
        let r = scene.render(&cam, pose);
        let img = image::GrayImage::from_raw(r.width as u32, r.height as u32, r.gray)
            .context("rendered frame has the wrong size")?;
        let path = images.join(format!("{i:06}.png"));
        img.save(&path)
            .with_context(|| format!("cannot write {}", path.display()))?;
        truth.push(Pose {
            t: i as f64 / 30.0,
            position: pose.centre,
            rotation: pose.world_from_camera_quaternion(),
        });
    }
    write_atomic(&a.out.join("camera.yaml"), &camera_yaml(&cam))?;
    write_atomic(&a.out.join("groundtruth.tum"), &write_tum(&truth))?;
    eprintln!("deixis: {} frames in {}", flight.len(), a.out.display());
    Ok(())
}
