//! Drawing what a stage saw onto its frame: skeletons and boxes, with
//! anti-aliasing left out on purpose (the pictures are for looking, and
//! stay byte-identical from run to run).

use deixis_core::skeleton::Skeleton;
use image::{Rgb, RgbImage};

/// OpenPose's BODY_25 limbs (joint pairs), in its own drawing order.
pub const BODY25_LIMBS: [(usize, usize); 24] = [
    (1, 8),
    (1, 2),
    (1, 5),
    (2, 3),
    (3, 4),
    (5, 6),
    (6, 7),
    (8, 9),
    (9, 10),
    (10, 11),
    (8, 12),
    (12, 13),
    (13, 14),
    (1, 0),
    (0, 15),
    (15, 17),
    (0, 16),
    (16, 18),
    (14, 19),
    (19, 20),
    (14, 21),
    (11, 22),
    (22, 23),
    (11, 24),
];

/// A filled disc of radius `r` at `(x, y)`, clipped to the image.
pub fn disc(img: &mut RgbImage, x: f64, y: f64, r: f64, c: [u8; 3]) {
    if !(x.is_finite() && y.is_finite() && r.is_finite()) {
        return;
    }
    let (w, h) = (i64::from(img.width()), i64::from(img.height()));
    let (x0, x1) = (((x - r).floor() as i64).max(0), ((x + r).ceil() as i64).min(w - 1));
    let (y0, y1) = (((y - r).floor() as i64).max(0), ((y + r).ceil() as i64).min(h - 1));
    for yy in y0..=y1 {
        for xx in x0..=x1 {
            if (xx as f64 - x).hypot(yy as f64 - y) <= r {
                img.put_pixel(xx as u32, yy as u32, Rgb(c));
            }
        }
    }
}

/// A line `width` pixels wide from `a` to `b`.
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: [u8; 3]) {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    if !len.is_finite() || len > 1e5 {
        return;
    }
    let steps = (len / (width / 2.0).max(0.5)).ceil().max(1.0) as usize;
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        disc(img, a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, width / 2.0, c);
    }
}

/// The outline of an axis-aligned box.
pub fn rect(img: &mut RgbImage, b: [f64; 4], width: f64, c: [u8; 3]) {
    let [x1, y1, x2, y2] = b;
    line(img, (x1, y1), (x2, y1), width, c);
    line(img, (x2, y1), (x2, y2), width, c);
    line(img, (x2, y2), (x1, y2), width, c);
    line(img, (x1, y2), (x1, y1), width, c);
}

/// A BODY_25 skeleton: limbs in OpenPose's colours, joints as dots; the
/// stroke scales with the image.
pub fn skeleton(img: &mut RgbImage, s: &Skeleton) {
    let width = (f64::from(img.width().max(img.height())) / 250.0).max(2.0);
    for (k, &(a, b)) in BODY25_LIMBS.iter().enumerate() {
        if let (Some(p), Some(q)) = (s.get(a), s.get(b)) {
            // A hue wheel over the limbs, as OpenPose colours them.
            let h = k as f64 / BODY25_LIMBS.len() as f64 * 6.0;
            let x = (1.0 - (h % 2.0 - 1.0).abs()) * 255.0;
            let c = match h as u32 {
                0 => [255.0, x, 0.0],
                1 => [x, 255.0, 0.0],
                2 => [0.0, 255.0, x],
                3 => [0.0, x, 255.0],
                4 => [x, 0.0, 255.0],
                _ => [255.0, 0.0, x],
            };
            line(img, (p.x, p.y), (q.x, q.y), width, c.map(|v| v as u8));
        }
    }
    for k in s.joints.iter().flatten() {
        disc(img, k.x, k.y, width * 0.9, [255, 255, 255]);
    }
}
