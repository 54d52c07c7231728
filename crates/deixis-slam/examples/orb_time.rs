//! Times ORB extraction on an 856 × 480 frame (the Herz-Jesu photo 0 resized,
//! as `tools/opencv_orb_bench.py` gives OpenCV): the median of 200 runs on
//! two threads and on one. A developer aid beside the criterion bench, for
//! runs interleaved with the OpenCV script.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use deixis_slam::orb::{extract, Gray, OrbParams};
use std::time::Instant;

fn median_ms(f: &mut dyn FnMut()) -> f64 {
    for _ in 0..10 {
        f();
    }
    let mut t: Vec<f64> = (0..200)
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/slam/herz-jesu-p8/images/0000.jpg");
    let g = Gray::from_image(&image::open(&p).unwrap()).resize(856, 480);
    let two = OrbParams::default();
    let one = OrbParams { parallel: false, ..two };
    let n = extract(&g, &two).0.len();
    let a = median_ms(&mut || {
        std::hint::black_box(extract(&g, &two));
    });
    let b = median_ms(&mut || {
        std::hint::black_box(extract(&g, &one));
    });
    println!("deixis-slam ORB, {n} features: median {a:.2} ms on two threads, {b:.2} ms on one");
}
