//! Bad input to the SLAM: clear errors or a "lost" state, never a panic.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::{Camera, Distortion};
use deixis_sim::render::{slide_and_hover, TexturedScene};
use deixis_slam::orb::Gray;
use deixis_slam::system::{Slam, SlamError, SlamParams, State};
use proptest::prelude::*;

fn rendered(n: usize) -> Vec<Gray> {
    let scene = TexturedScene::default();
    slide_and_hover(n, 0, 0.5, 0.0, 1.8)
        .iter()
        .map(|p| {
            let r = scene.render(&Camera::BEBOP2, p);
            Gray {
                width: r.width,
                height: r.height,
                data: r.gray,
            }
        })
        .collect()
}

fn blank() -> Gray {
    Gray {
        width: 856,
        height: 480,
        data: vec![128; 856 * 480],
    }
}

#[test]
fn blank_frames_never_initialise_and_a_frame_of_another_size_is_an_error() {
    let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), SlamParams::default()).unwrap();
    for _ in 0..3 {
        let r = slam.track(&blank()).unwrap();
        assert_eq!((r.state, r.features, r.map_points.len()), (State::NotInitialised, 0, 0));
    }
    let small = Gray {
        width: 640,
        height: 480,
        data: vec![0; 640 * 480],
    };
    let e = slam.track(&small).unwrap_err();
    assert!(matches!(e, SlamError::FrameSize { width: 640, .. }));
    assert!(
        e.to_string().contains("640x480") && e.to_string().contains("856x480"),
        "{e}"
    );
    // A buffer shorter than its stated size is refused too.
    let broken = Gray {
        width: 856,
        height: 480,
        data: vec![0; 100],
    };
    assert!(slam.track(&broken).is_err());
}

#[test]
fn blank_frames_while_tracking_are_lost_then_the_map_is_reset() {
    let frames = rendered(30);
    let params = SlamParams {
        reset_after_lost: 5,
        ..SlamParams::default()
    };
    let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), params).unwrap();
    let mut tracked = false;
    for f in &frames {
        tracked |= slam.track(f).unwrap().state.has_pose();
    }
    assert!(tracked, "the rendered slide initialises");
    let mut states = Vec::new();
    for _ in 0..7 {
        let r = slam.track(&blank()).unwrap();
        states.push((r.state, r.resets));
    }
    assert!(states[..5].iter().all(|s| s.0 == State::Lost && s.1 == 0), "{states:?}");
    assert!(states[5].1 == 1 && states[6].0 == State::NotInitialised, "{states:?}");
    // The scene again: a new map is made.
    let again = frames
        .iter()
        .map(|f| slam.track(f).unwrap().state)
        .any(|s| s.has_pose());
    assert!(again);
}

#[test]
fn a_camera_that_is_not_one_is_refused() {
    let mut c = Camera::BEBOP2;
    c.fx = 0.0;
    assert!(matches!(
        Slam::new(c, Distortion::default(), SlamParams::default()),
        Err(SlamError::Camera(_))
    ));
    let mut c = Camera::BEBOP2;
    c.cx = f64::NAN;
    assert!(Slam::new(c, Distortion::default(), SlamParams::default()).is_err());
    let d = Distortion {
        coeffs: [f64::INFINITY, 0.0, 0.0, 0.0, 0.0],
    };
    assert!(Slam::new(Camera::BEBOP2, d, SlamParams::default()).is_err());
    // A camera file without intrinsics.
    let e = Camera::from_yaml_str("image_width: 856\nimage_height: 480\ncamera_name: x\n").unwrap_err();
    assert!(!e.to_string().is_empty());
}

#[test]
fn identical_input_gives_identical_output() {
    let frames = rendered(24);
    let run = |threaded: bool| {
        let p = SlamParams {
            threaded,
            ..SlamParams::default()
        };
        let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), p).unwrap();
        let out: Vec<_> = frames.iter().map(|f| slam.track(f).unwrap()).collect();
        slam.finish_mapping();
        (out, slam.trajectory())
    };
    let a = run(true);
    assert_eq!(a, run(true));
    // The mapping thread changes nothing but the timing.
    assert_eq!(a, run(false));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(12))]
    /// Random images (noise, stripes, constant patches) of the camera's size:
    /// any state, never a panic.
    #[test]
    fn random_frames_never_panic(seed in any::<u64>(), kind in 0u8..3) {
        let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), SlamParams::default()).unwrap();
        let mut s = seed | 1;
        for _ in 0..3 {
            let data: Vec<u8> = (0..856 * 480)
                .map(|i| {
                    s ^= s << 13;
                    s ^= s >> 7;
                    s ^= s << 17;
                    match kind {
                        0 => (s >> 56) as u8,
                        1 => if (i % 856) / 7 % 2 == 0 { 30 } else { 220 },
                        _ => if s % 97 == 0 { 255 } else { 0 },
                    }
                })
                .collect();
            let r = slam.track(&Gray { width: 856, height: 480, data }).unwrap();
            prop_assert!(r.map_points.iter().all(|p| p.iter().all(|v| v.is_finite())));
        }
    }
}
