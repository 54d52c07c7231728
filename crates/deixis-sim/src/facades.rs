//! Rendered facades as photos for a window detector to learn from and be
//! tested on: a building of any size and window grid, in any look and light
//! ([`Facade::varied`]), seen from 6–45 m, straight on or up to 50° aside,
//! from near the ground or from above, through lenses of 45–85°, with
//! sensor noise; its truth is the box of every window in view.
//!
//! Each photo is a pure function of `(seed, index)`, so a set is the same on
//! every machine and in any order it is made.

use crate::geom::UavCamera;
use crate::pixels::{render, Facade, Frame, Light};
use crate::scene::{window_box, Building, MIN_VISIBLE};
use deixis_core::camera::Camera;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One rendered photo and its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The photo.
    pub frame: Frame,
    /// The windows in view (at least [`MIN_VISIBLE`] of each inside),
    /// `[x1, y1, x2, y2]` in pixels, clipped to the image.
    pub boxes: Vec<[f64; 4]>,
    /// The light.
    pub light: Light,
    /// The camera's distance from the facade's plane, m.
    pub distance_m: f64,
    /// The angle between the camera's position and the facade's normal, °.
    pub aside_deg: f64,
}

/// The smallest window kept as truth, px (either side).
const MIN_SIDE_PX: f64 = 2.0;

/// The photo `index` of the set `seed`.
pub fn sample(seed: u64, index: u64) -> Sample {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_add(1));
    let window_w_m: f64 = rng.gen_range(0.7..1.8);
    let window_h_m: f64 = rng.gen_range(0.9..2.2);
    let floor_h_m = (window_h_m + rng.gen_range(0.8..1.8)).max(rng.gen_range(2.8..3.8));
    let building = Building {
        distance_m: (rng.gen_range(6f64.ln()..45f64.ln())).exp(),
        floors: rng.gen_range(2..=9),
        columns: rng.gen_range(3..=14),
        window_w_m,
        window_h_m,
        pitch_m: window_w_m + rng.gen_range(0.5..2.5),
        floor_h_m,
        sill_m: rng.gen_range(0.6..1.4),
        centre_x_m: 0.0,
    };
    let facade = Facade::varied(&building, rng.gen());
    let (width, height) = match rng.gen_range(0..20) {
        0..=11 => (856, 480),
        12..=16 => (640, 480),
        _ => (480, 640),
    };
    let hfov = rng.gen_range(45f64..85.0).to_radians();
    let f = f64::from(width) / 2.0 / (hfov / 2.0).tan();
    let intrinsics = Camera {
        width,
        height,
        fx: f,
        fy: f,
        cx: f64::from(width) / 2.0,
        cy: f64::from(height) / 2.0,
    };
    let d = building.distance_m;
    let aside = rng.gen_range(-50f64..50.0).to_radians();
    let position_m = [
        d * aside.tan().clamp(-1.2, 1.2),
        0.0,
        rng.gen_range(1.5..(3.0 + building.wall_top()).min(25.0)),
    ];
    let (x0, x1) = building.wall_x();
    let top = building.wall_top();
    // Look at some point of the wall, so that windows are in view; a few
    // tries for a view that holds at least one.
    let mut best: Option<(UavCamera, Vec<[f64; 4]>)> = None;
    for _ in 0..8 {
        let target = [
            rng.gen_range(0.8 * x0..0.8 * x1),
            d,
            rng.gen_range(0.15 * top..0.85 * top),
        ];
        let dx = target[0] - position_m[0];
        let cam = UavCamera {
            intrinsics,
            position_m,
            yaw_rad: dx.atan2(d) + rng.gen_range(-3f64..3.0).to_radians(),
            pitch_rad: (position_m[2] - target[2]).atan2(dx.hypot(d)),
        };
        let boxes = boxes_in_view(&cam, &building);
        let enough = !boxes.is_empty();
        if best.as_ref().is_none_or(|b| boxes.len() > b.1.len()) {
            best = Some((cam, boxes));
        }
        if enough {
            break;
        }
    }
    let (cam, boxes) = best.unwrap_or_else(|| {
        let cam = UavCamera {
            intrinsics,
            position_m,
            yaw_rad: 0.0,
            pitch_rad: 0.0,
        };
        (cam, Vec::new())
    });
    let noise = rng.gen_range(0.0..5.0);
    let frame = render(&facade, &cam, &[], noise, rng.gen());
    Sample {
        frame,
        boxes,
        light: facade.light,
        distance_m: d,
        aside_deg: (position_m[0] / d).atan().to_degrees(),
    }
}

/// The boxes of the windows in view.
fn boxes_in_view(cam: &UavCamera, b: &Building) -> Vec<[f64; 4]> {
    b.windows()
        .iter()
        .filter_map(|w| window_box(cam, w, b.distance_m))
        .filter(|(bx, vis)| *vis >= MIN_VISIBLE && bx[2] - bx[0] >= MIN_SIDE_PX && bx[3] - bx[1] >= MIN_SIDE_PX)
        .map(|(bx, _)| bx)
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn a_photo_is_a_function_of_its_seed_and_index() {
        let a = sample(3, 5);
        assert_eq!(a, sample(3, 5));
        assert_ne!(a.frame.rgb, sample(3, 6).frame.rgb);
        assert_ne!(a.frame.rgb, sample(4, 5).frame.rgb);
    }

    #[test]
    fn the_truth_is_the_windows_in_view_and_every_light_occurs() {
        let mut lights = std::collections::BTreeSet::new();
        let mut with_windows = 0;
        for i in 0..40 {
            let s = sample(1, i);
            lights.insert(s.light.name());
            let (w, h) = (s.frame.width as f64, s.frame.height as f64);
            for b in &s.boxes {
                assert!(b[0] >= 0.0 && b[1] >= 0.0 && b[2] <= w && b[3] <= h, "{b:?}");
                assert!(b[2] - b[0] >= MIN_SIDE_PX && b[3] - b[1] >= MIN_SIDE_PX);
            }
            with_windows += usize::from(!s.boxes.is_empty());
            assert!((6.0..=45.0).contains(&s.distance_m));
            assert!(s.aside_deg.abs() <= 50.5);
        }
        assert_eq!(lights.len(), Light::ALL.len(), "{lights:?}");
        assert!(with_windows >= 38, "{with_windows} of 40 photos show a window");
    }
}
