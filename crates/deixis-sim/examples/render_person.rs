//! Renders one frame of a person pointing (PPM on stdout) to look at.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use deixis_sim::body::{Body, BodyAssets, Look};
use deixis_sim::geom::UavCamera;
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let back: f64 = a.get(1).map_or(4.0, |s| s.parse().unwrap());
    let outfit: usize = a.get(2).map_or(0, |s| s.parse().unwrap());
    let t = std::time::Instant::now();
    let assets = BodyAssets::load(&deixis_sim::body::default_dir()).unwrap();
    eprintln!("load {:?}", t.elapsed());
    let mut look = Look::seeded(&assets, 3);
    look.outfit = outfit;
    let body = Body::new(&assets, &look, 1.75).unwrap();
    let b = Building {
        distance_m: 14.0,
        floors: 3,
        columns: 5,
        ..Building::default()
    };
    let f = Facade::new(&b, 5);
    let cam = UavCamera {
        intrinsics: deixis_core::camera::Camera::BEBOP2,
        position_m: [0.3, 0.0, 2.2],
        yaw_rad: 0.0,
        pitch_rad: 6f64.to_radians(),
    };
    let dir = deixis_sim::geom::unit([0.5, 1.0, 0.35]);
    let arms = deixis_sim::body::ArmsPose {
        right: (dir, dir),
        left: body.rest_arms().left,
    };
    let t = std::time::Instant::now();
    let posed = body.pose(&arms, [0.0, back], 0.0);
    eprintln!("pose {:?}", t.elapsed());
    let t = std::time::Instant::now();
    let fr = render(&f, &cam, &[(&body, &posed)], 2.0, 1);
    eprintln!("render {:?}", t.elapsed());
    for (i, j) in posed.joints.iter().enumerate() {
        if let Some((uv, _)) = cam.project(*j) {
            eprintln!("joint {i}: {:.1} {:.1}", uv[0], uv[1]);
        }
    }
    let out = a.get(3).map_or("/tmp/person.png".to_string(), |s| s.clone());
    image::RgbImage::from_raw(fr.width as u32, fr.height as u32, fr.rgb)
        .unwrap()
        .save(&out)
        .unwrap();
}
