//! One frame of each selector with 2 people, 12 boxes and 150 map points, and
//! a whole 64-frame trial through the engine.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{Frame, Header, MapPoint, WindowBox};
use deixis_core::select::{fused, paper2d, paper3d, FrameInput, Method, Workspace};
use deixis_core::skeleton::{Keypoint, Skeleton};

/// A frame like the simulator's: a user pointing up-right, a bystander,
/// a 4×3 grid of windows and 150 map points (20 on the user).
pub fn frame() -> (Camera, Calibration, Frame) {
    let cam = Camera::BEBOP2;
    let cal = Calibration::general(&cam, Some(1.75));
    let mut user = Skeleton::default();
    let pts = [
        (0, 420.0, 150.0),
        (1, 420.0, 175.0),
        (2, 445.0, 176.0),
        (3, 470.0, 160.0),
        (4, 490.0, 146.0),
        (5, 395.0, 176.0),
        (6, 392.0, 215.0),
        (7, 390.0, 250.0),
        (8, 420.0, 265.0),
        (9, 435.0, 265.0),
        (12, 405.0, 265.0),
        (10, 436.0, 320.0),
        (13, 404.0, 320.0),
    ];
    for &(j, x, y) in &pts {
        user.joints[j] = Some(Keypoint { x, y, c: 0.8 });
    }
    let mut by = Skeleton::default();
    for &(j, x, y) in &pts {
        by.joints[j] = Some(Keypoint {
            x: 150.0 + 0.4 * x,
            y: 100.0 + 0.4 * y,
            c: 0.7,
        });
    }
    let mut windows = Vec::new();
    for f in 0..3 {
        for c in 0..4 {
            let (x, y) = (120.0 + 170.0 * c as f64, 40.0 + 90.0 * f as f64);
            windows.push(WindowBox {
                x1: x,
                y1: y,
                x2: x + 60.0,
                y2: y + 55.0,
                score: Some(0.9),
                id: Some(format!("w{}", f * 4 + c + 1)),
            });
        }
    }
    let mut map_points = Vec::new();
    for i in 0..150 {
        let a = i as f64;
        if i < 20 {
            map_points.push(MapPoint {
                u: 405.0 + (a * 1.7) % 30.0,
                v: 180.0 + (a * 3.1) % 80.0,
                depth: 1.0,
            });
        } else {
            map_points.push(MapPoint {
                u: (a * 37.0) % 856.0,
                v: (a * 17.0) % 300.0,
                depth: 2.0 + 0.01 * (a % 7.0),
            });
        }
    }
    (
        cam,
        cal,
        Frame {
            world_from_camera: None,
            trial: Some("t".into()),
            t: 0.0,
            people: vec![by, user],
            windows,
            map_points,
        },
    )
}

fn per_frame(c: &mut Criterion) {
    let (cam, cal, f) = frame();
    let user = f.people[1];
    let input = FrameInput {
        camera: &cam,
        calibration: &cal,
        user: &user,
        windows: &f.windows,
        map_points: &f.map_points,
    };
    assert!(
        fused::select(&input, &mut Workspace::default()).is_some(),
        "the bench frame has an estimate"
    );
    assert!(paper3d::select(&input).is_some());
    c.bench_function("frame/paper-2d", |b| b.iter(|| paper2d::select(black_box(&input))));
    c.bench_function("frame/paper-3d", |b| b.iter(|| paper3d::select(black_box(&input))));
    let mut ws = Workspace::default();
    c.bench_function("frame/fused-ray", |b| {
        b.iter(|| fused::select(black_box(&input), &mut ws))
    });
}

fn trial(c: &mut Criterion) {
    let (cam, cal, f) = frame();
    let frames: Vec<Frame> = (0..64)
        .map(|i| Frame {
            t: i as f64 / 16.0,
            ..f.clone()
        })
        .collect();
    let header = Header {
        camera: cam,
        calibration: None,
        keypoints: None,
        meta: None,
    };
    for m in Method::ALL {
        let mut engine = Engine::new(SelectOptions {
            method: m,
            ..SelectOptions::default()
        });
        c.bench_function(&format!("trial64/{m}"), |b| {
            b.iter(|| {
                let mut n = 0;
                engine.run(&header, &cal, black_box(&frames), |_| n += 1, |_| {});
                n
            })
        });
    }
}

/// Window association without ids: 10 000 and 100 000 boxes (a grid of
/// 8×8 px boxes 400 wide, shifted a pixel a frame) in each of 3 frames.
fn associate(c: &mut Criterion) {
    use deixis_core::log::WindowBox;
    use deixis_core::windows::{Names, WindowAssociator};
    let mut group = c.benchmark_group("associate");
    group.sample_size(10);
    for n in [10_000u32, 100_000] {
        let frames: Vec<Vec<WindowBox>> = (0..3)
            .map(|k| {
                (0..n)
                    .map(|i| {
                        let (x, y) = (f64::from(i % 400) * 10.0 + f64::from(k), f64::from(i / 400) * 10.0);
                        WindowBox {
                            x1: x,
                            y1: y,
                            x2: x + 8.0,
                            y2: y + 8.0,
                            score: None,
                            id: None,
                        }
                    })
                    .collect()
            })
            .collect();
        group.bench_function(format!("{n}-boxes-3-frames"), |b| {
            b.iter(|| {
                let (mut a, mut names, mut ids) = (WindowAssociator::default(), Names::default(), Vec::new());
                for f in &frames {
                    a.assign(black_box(f), &mut names, &mut ids);
                }
                ids.len()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, per_frame, trial, associate);
criterion_main!(benches);
