//! The upper-body refiner's crop, sampling and network plumbing.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::skeleton::{Keypoint, Skeleton};
use deixis_vision::refine::{sample, Crop, Refiner, CROP_TORSOS, REFINE_SIDE};
use image::{Rgb, RgbImage};
use proptest::prelude::*;

fn with(joints: &[(usize, f64, f64)]) -> Skeleton {
    let mut s = Skeleton::default();
    for &(j, x, y) in joints {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    s
}

#[test]
fn the_crop_is_centred_on_the_neck_three_torsos_wide() {
    let c = Crop::of(&with(&[(1, 100.0, 50.0), (8, 100.0, 110.0)])).unwrap();
    assert_eq!((c.cx, c.cy, c.side), (100.0, 50.0, CROP_TORSOS * 60.0));
    assert_eq!(c.to_unit(100.0 + 18.0, 50.0 - 36.0), [0.1, -0.2]);
    assert_eq!(c.to_frame(0.1, -0.2), [118.0, 14.0]);
    // No neck, no hip, a torso under 8 px, or a crop out of any frame: none.
    assert!(Crop::of(&with(&[(8, 100.0, 110.0)])).is_none());
    assert!(Crop::of(&with(&[(1, 100.0, 50.0)])).is_none());
    assert!(Crop::of(&with(&[(1, 100.0, 50.0), (8, 100.0, 57.0)])).is_none());
    assert!(Crop::of(&with(&[(1, 2e6, 50.0), (8, 2e6, 110.0)])).is_none());
}

#[test]
fn sampling_reads_the_frame_and_is_black_outside_it() {
    let mut img = RgbImage::from_pixel(200, 100, Rgb([10, 200, 30]));
    img.put_pixel(0, 0, Rgb([255, 255, 255]));
    let mut out = vec![1u8; REFINE_SIDE * REFINE_SIDE * 3];
    // Wholly inside and away from the odd pixel: the frame's colour.
    sample(
        &img,
        &Crop {
            cx: 120.0,
            cy: 50.0,
            side: 60.0,
        },
        &mut out,
    );
    assert!(out.chunks_exact(3).all(|p| p == [10, 200, 30]));
    // Wholly outside: black.
    sample(
        &img,
        &Crop {
            cx: -500.0,
            cy: 50.0,
            side: 60.0,
        },
        &mut out,
    );
    assert!(out.iter().all(|&v| v == 0));
    // Straddling the left edge: black on the left, the colour on the right.
    sample(
        &img,
        &Crop {
            cx: 0.0,
            cy: 50.0,
            side: 64.0,
        },
        &mut out,
    );
    let row = &out[64 * REFINE_SIDE * 3..65 * REFINE_SIDE * 3];
    assert_eq!(&row[..3], &[0, 0, 0]);
    assert_eq!(&row[row.len() - 3..], &[10, 200, 30]);
}

#[test]
fn a_network_of_another_shape_is_refused_or_fails_clearly() {
    // The window detector: 3 channels of free size, but not 16 numbers out.
    let mut r = Refiner::from_onnx_bytes(deixis_vision::windows::BUILTIN_MODEL).unwrap();
    let img = RgbImage::new(320, 240);
    let sk = with(&[(1, 160.0, 80.0), (8, 160.0, 150.0), (2, 140.0, 80.0)]);
    let e = r.joints(&img, &sk).unwrap_err();
    assert!(e.0.contains("16 numbers"), "{}", e.0);
    assert!(Refiner::from_onnx_bytes(b"not a model").is_err());
    // Not a regular file: refused before anything is read.
    let e = Refiner::load(std::path::Path::new("/dev/zero")).unwrap_err();
    assert!(e.0.contains("not a regular file"), "{}", e.0);
    let e = r.in_crop(&[0; 12], &[None; 8]).unwrap_err();
    assert!(e.0.contains("bytes"), "{}", e.0);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Any skeleton, however placed: a crop or none, and sampling never
    /// panics.
    #[test]
    fn any_skeleton_samples_or_is_left(nx in -1e7f64..1e7, ny in -1e7f64..1e7, hx in -1e7f64..1e7, hy in -1e7f64..1e7) {
        let img = RgbImage::new(64, 48);
        let mut out = vec![0u8; REFINE_SIDE * REFINE_SIDE * 3];
        if let Some(c) = Crop::of(&with(&[(1, nx, ny), (8, hx, hy)])) {
            prop_assert!(c.side.is_finite() && c.side >= 8.0 * CROP_TORSOS);
            sample(&img, &c, &mut out);
        }
    }
}
