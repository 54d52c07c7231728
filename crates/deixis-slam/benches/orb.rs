//! ORB extraction on an 856 × 480 frame (a Herz-Jesu photo resized to the
//! Bebop 2's frame size), and matching two frames' descriptors.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use deixis_slam::orb::{extract, match_descriptors, Gray, OrbParams};

fn frame(i: usize) -> Gray {
    let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join(format!("../../../shared/data/slam/herz-jesu-p8/images/{i:04}.jpg"));
    Gray::from_image(&image::open(&p).expect("the benchmark reads ../shared/data")).resize(856, 480)
}

fn bench(c: &mut Criterion) {
    let (a, b) = (frame(0), frame(1));
    // ORB-SLAM's settings (1500 features, 8 levels, scale 1.2, FAST 20),
    // as tools/opencv_orb_bench.py gives OpenCV.
    let p = OrbParams::default();
    c.bench_function("orb/extract-856x480", |bch| bch.iter(|| extract(black_box(&a), &p)));
    let seq = OrbParams { parallel: false, ..p };
    c.bench_function("orb/extract-856x480-one-thread", |bch| {
        bch.iter(|| extract(black_box(&a), &seq))
    });
    c.bench_function("orb/resize-856x480-by-1.2", |bch| {
        bch.iter(|| black_box(&a).resize(713, 400))
    });
    c.bench_function("orb/blur-856x480", |bch| bch.iter(|| black_box(&a).blur()));
    let (_, da) = extract(&a, &p);
    let (_, db) = extract(&b, &p);
    c.bench_function("orb/match-1500x1500", |bch| {
        bch.iter(|| match_descriptors(black_box(&da), black_box(&db), 0.8, 64))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
