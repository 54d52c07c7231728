//! The SLAM per frame on the rendered flight (deixis-sim's textured facade,
//! 856 × 480): tracking one hovering frame from the same state (features
//! given, and with their extraction), and local mapping of one keyframe.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, BatchSize, Criterion};
use deixis_core::camera::{Camera, Distortion};
use deixis_sim::render::{slide_and_hover, TexturedScene};
use deixis_slam::mapping::{local_mapping, MappingParams};
use deixis_slam::orb::Gray;
use deixis_slam::system::{Slam, SlamParams};
use std::sync::Arc;

fn bench(c: &mut Criterion) {
    let cam = Camera::BEBOP2;
    let scene = TexturedScene::default();
    let flight = slide_and_hover(45, 40, 1.0, 0.05, 1.8);
    let frames: Vec<Gray> = flight
        .iter()
        .map(|p| {
            let r = scene.render(&cam, p);
            Gray {
                width: r.width,
                height: r.height,
                data: r.gray,
            }
        })
        .collect();
    let mut slam = Slam::new(cam, Distortion::default(), SlamParams::default()).unwrap();
    let last = frames.len() - 1;
    for f in &frames[..last] {
        slam.track(f).unwrap();
    }
    let next = &frames[last];
    let feats = Arc::new(slam.features(next));
    c.bench_function("slam/extract-856x480", |b| b.iter(|| slam.features(black_box(next))));
    c.bench_function("slam/track-features-856x480", |b| {
        b.iter_batched(
            || slam.fork(),
            |mut s| s.track_features(Arc::clone(&feats)),
            BatchSize::SmallInput,
        )
    });
    c.bench_function("slam/track-frame-856x480", |b| {
        b.iter_batched(
            || slam.fork(),
            |mut s| s.track(black_box(next)).unwrap(),
            BatchSize::SmallInput,
        )
    });
    let map = slam.fork().map().clone();
    let kf = map.keyframes.len() - 1;
    let k = slam.intrinsics();
    c.bench_function("slam/local-mapping-keyframe", |b| {
        b.iter(|| local_mapping(black_box(&map), kf, &k, &MappingParams::default()))
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
