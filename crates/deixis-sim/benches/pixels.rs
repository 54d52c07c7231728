//! The pixel-level renderer: one 856×480 frame of the Table 2 scene with a
//! clothed person 4 m away, and the person's posing alone.
#![allow(clippy::unwrap_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use deixis_core::camera::Camera;
use deixis_sim::body::{default_dir, ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;

fn bench(c: &mut Criterion) {
    let a = BodyAssets::load(&default_dir()).unwrap();
    let body = Body::new(&a, &Look::seeded(&a, 1), 1.75).unwrap();
    let dir = unit([0.4, 1.0, 0.3]);
    let arms = ArmsPose {
        right: (dir, dir),
        left: body.rest_arms().left,
    };
    let cam = UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.0, 0.0, 2.5],
        yaw_rad: 0.0,
        pitch_rad: 8f64.to_radians(),
    };
    let f = Facade::new(&Building::default(), 1);
    let posed = body.pose(&arms, [0.0, 4.0], 0.0);
    c.bench_function("pose the body (LBS)", |b| b.iter(|| body.pose(&arms, [0.0, 4.0], 0.0)));
    c.bench_function("render a frame, no person", |b| {
        b.iter(|| render(&f, &cam, &[], 2.0, 1))
    });
    c.bench_function("render a frame with the person", |b| {
        b.iter(|| render(&f, &cam, &[(&body, &posed)], 2.0, 1))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
