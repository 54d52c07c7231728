//! The rendered body in each of its outfits: a sheet with one column per
//! outfit, the user facing the drone in the calibration's T-pose (top) and
//! seen from behind pointing at the facade (bottom), as the pixel-level
//! simulator renders them (build, height, hair and colours drawn from the
//! seed as for a simulated user).
//!
//! `cargo run --release -p deixis-sim --example outfits -- [SEED] [OUT.png]`
#![allow(clippy::unwrap_used, clippy::expect_used)]
use deixis_sim::body::{ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;
use image::{imageops, RgbImage};

/// One panel of the sheet, px.
const PANEL: (u32, u32) = (270, 300);

/// The person's region in the frame: the projected joints' box, grown by a
/// share of its height (more above, for the head), at the panel's aspect.
fn crop(img: &RgbImage, cam: &UavCamera, joints: &[[f64; 3]]) -> RgbImage {
    let uv: Vec<[f64; 2]> = joints.iter().filter_map(|j| cam.project(*j)).map(|(p, _)| p).collect();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for p in &uv {
        (x0, y0, x1, y1) = (x0.min(p[0]), y0.min(p[1]), x1.max(p[0]), y1.max(p[1]));
    }
    let h = (y1 - y0) * 1.35;
    let w = h * f64::from(PANEL.0) / f64::from(PANEL.1);
    let (cx, top) = ((x0 + x1) / 2.0, y0 - 0.2 * (y1 - y0));
    let left = (cx - w / 2.0).clamp(0.0, f64::from(img.width()) - w);
    let top = top.clamp(0.0, f64::from(img.height()) - h);
    let view = imageops::crop_imm(img, left as u32, top as u32, w as u32, h as u32).to_image();
    imageops::resize(&view, PANEL.0, PANEL.1, imageops::FilterType::Triangle)
}

/// The body posed with `arms`, `ahead_m` in front of a Bebop 2 at
/// `camera_m` looking along +y (pitched down by `pitch_deg`), rendered and
/// cropped to one panel.
#[allow(clippy::too_many_arguments)]
fn panel(
    facade: &Facade,
    body: &Body,
    camera_m: [f64; 3],
    pitch_deg: f64,
    arms: &ArmsPose,
    ahead_m: f64,
    heading_rad: f64,
    seed: u64,
) -> RgbImage {
    let cam = UavCamera {
        intrinsics: deixis_core::camera::Camera::BEBOP2,
        position_m: camera_m,
        yaw_rad: 0.0,
        pitch_rad: pitch_deg.to_radians(),
    };
    let posed = body.pose(arms, [0.0, ahead_m], heading_rad);
    let f = render(facade, &cam, &[(body, &posed)], 2.0, seed);
    let img = RgbImage::from_raw(f.width as u32, f.height as u32, f.rgb).unwrap();
    crop(&img, &cam, &posed.joints)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let seed: u64 = a.get(1).map_or(1, |s| s.parse().unwrap());
    let out = a.get(2).map_or("outfits.png".to_string(), |s| s.clone());
    deixis_sim::check_replaceable(std::path::Path::new(&out)).unwrap();
    let assets = BodyAssets::load(&deixis_sim::body::default_dir()).unwrap();
    let n = assets.outfits.len();
    let facade = Facade::new(
        &Building {
            distance_m: 14.0,
            floors: 3,
            columns: 5,
            ..Building::default()
        },
        5,
    );
    let mut sheet = RgbImage::from_pixel(PANEL.0 * n as u32, PANEL.1 * 2, image::Rgb([255, 255, 255]));
    for k in 0..n {
        let mut look = Look::seeded(&assets, seed.wrapping_mul(31).wrapping_add(k as u64));
        look.outfit = k;
        let body = Body::new(&assets, &look, 1.62 + 0.08 * k as f64).unwrap();
        // Top: 3 m ahead, facing the drone, arms out (the calibration).
        let tpose = ArmsPose {
            right: ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            left: ([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        };
        let front = panel(
            &facade,
            &body,
            [0.0, 0.0, 1.5],
            0.0,
            &tpose,
            3.0,
            std::f64::consts::PI,
            seed,
        );
        // Bottom: 4 m ahead of the drone, seen from behind and above,
        // pointing up at the facade with the right arm.
        let dir = unit([0.5, 1.0, 0.35]);
        let point = ArmsPose {
            right: (dir, dir),
            left: body.rest_arms().left,
        };
        let behind = panel(&facade, &body, [0.3, 0.0, 2.2], 6.0, &point, 4.0, 0.0, seed);
        let x = i64::from(PANEL.0) * k as i64;
        imageops::replace(&mut sheet, &front, x, 0);
        imageops::replace(&mut sheet, &behind, x, i64::from(PANEL.1));
    }
    // Written whole beside its name, then renamed over it; never over
    // anything but a regular file.
    let path = std::path::Path::new(&out);
    deixis_sim::check_replaceable(path).unwrap();
    let format = image::ImageFormat::from_path(path).expect("OUT ends in .png or .jpg");
    let tmp = format!("{out}.tmp");
    sheet.save_with_format(&tmp, format).unwrap();
    std::fs::rename(&tmp, path).unwrap();
    eprintln!("wrote {out}: {n} outfits");
}
