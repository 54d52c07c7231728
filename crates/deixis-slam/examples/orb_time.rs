//! Times the stages of ORB extraction on an 856 × 480 frame (a developer aid).
#![allow(clippy::unwrap_used, clippy::expect_used)]
use deixis_slam::orb::{extract, Gray, OrbParams};
use std::time::Instant;

fn main() {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/slam/herz-jesu-p8/images/0000.jpg");
    let g = Gray::from_image(&image::open(&p).unwrap()).resize(856, 480);
    let params = OrbParams {
        features: 1500,
        ..OrbParams::default()
    };
    let t = Instant::now();
    let mut n = 0;
    for _ in 0..20 {
        n += extract(&g, &params).0.len();
    }
    println!(
        "extract: {:.1} ms per frame ({} features)",
        t.elapsed().as_secs_f64() * 1000.0 / 20.0,
        n / 20
    );
    let t = Instant::now();
    for _ in 0..20 {
        let _ = g.blur();
    }
    println!("blur level 0: {:.2} ms", t.elapsed().as_secs_f64() * 1000.0 / 20.0);
    let t = Instant::now();
    for _ in 0..20 {
        let _ = g.resize(713, 400);
    }
    println!("resize: {:.2} ms", t.elapsed().as_secs_f64() * 1000.0 / 20.0);
}
