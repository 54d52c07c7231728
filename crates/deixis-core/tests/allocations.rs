//! Replaying a trial allocates per trial, never per frame: an engine replays a
//! 64-frame and a 640-frame trial with the same number of allocations, once
//! its buffers have grown.
#![allow(clippy::unwrap_used, clippy::expect_used, unsafe_code)] // unsafe: a GlobalAlloc that counts

use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{Frame, Header, MapPoint, WindowBox};
use deixis_core::select::Method;
use deixis_core::skeleton::{Keypoint, Skeleton};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator unchanged; only counts calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn frames(n: usize, trial: &str) -> Vec<Frame> {
    let mut user = Skeleton::default();
    for (j, x, y) in [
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
    ] {
        user.joints[j] = Some(Keypoint { x, y, c: 0.8 });
    }
    let windows: Vec<WindowBox> = (0..12)
        .map(|i| WindowBox {
            x1: 50.0 * i as f64,
            y1: 40.0,
            x2: 50.0 * i as f64 + 40.0,
            y2: 90.0,
            score: None,
            id: if i % 2 == 0 { Some(format!("w{i}")) } else { None },
        })
        .collect();
    let map_points: Vec<MapPoint> = (0..150)
        .map(|i| {
            if i < 20 {
                MapPoint {
                    u: 410.0 + i as f64,
                    v: 200.0,
                    depth: 1.0,
                }
            } else {
                MapPoint {
                    u: (i * 37 % 856) as f64,
                    v: (i * 7 % 120) as f64,
                    depth: 2.0,
                }
            }
        })
        .collect();
    (0..n)
        .map(|k| Frame {
            world_from_camera: None,
            trial: Some(trial.into()),
            t: k as f64 / 16.0,
            people: vec![user],
            windows: windows.clone(),
            map_points: map_points.clone(),
        })
        .collect()
}

#[test]
fn no_allocation_per_frame() {
    let header = Header {
        camera: Camera::BEBOP2,
        calibration: None,
        keypoints: None,
        meta: None,
    };
    let cal = Calibration::general(&Camera::BEBOP2, None);
    let (short, long) = (frames(64, "a"), frames(640, "a"));
    for m in Method::ALL {
        let mut e = Engine::new(SelectOptions {
            method: m,
            ..SelectOptions::default()
        });
        // Warm up: buffers grow to the input's size, track names are made.
        e.run(&header, &cal, &long, |_| {}, |_| {});
        let count = |e: &mut Engine, f: &[Frame]| {
            let before = ALLOCS.load(Ordering::Relaxed);
            e.run(&header, &cal, f, |_| {}, |_| {});
            ALLOCS.load(Ordering::Relaxed) - before
        };
        let a = count(&mut e, &short);
        let b = count(&mut e, &long);
        assert_eq!(a, b, "{m}: {a} allocations for 64 frames, {b} for 640");
    }
}
