//! Pictures of what perception saw: map points coloured by depth (near
//! red, far blue), window boxes and skeletons, drawn on the frame itself.

use crate::Perceived;
use deixis_core::camera::CameraFile;

/// Colour of a depth relative to the frame's median: near red, far blue.
fn depth_colour(d: f64, med: f64) -> [u8; 3] {
    let s = ((d / med).ln() / 0.7).clamp(-1.0, 1.0);
    let t = 0.5 * (s + 1.0);
    [
        (255.0 * (1.0 - t)) as u8,
        (160.0 * (1.0 - (2.0 * t - 1.0).abs())) as u8,
        (255.0 * t) as u8,
    ]
}

/// Draws map points `[u, v, depth]` (undistorted pixels) back into the
/// distorted frame they were seen in.
pub fn map_points(img: &mut image::RgbImage, c: &CameraFile, points: &[[f64; 3]]) {
    let mut d: Vec<f64> = points.iter().map(|p| p[2]).collect();
    d.sort_by(f64::total_cmp);
    let med = d.get(d.len() / 2).copied().unwrap_or(1.0);
    let k = &c.camera;
    let radius = (f64::from(img.width()) / 350.0).max(2.5);
    for &[u, v, z] in points {
        let (x, y) = c.distortion.distort((u - k.cx) / k.fx, (v - k.cy) / k.fy);
        deixis_vision::draw::disc(img, k.cx + k.fx * x, k.cy + k.fy * y, radius, depth_colour(z, med));
    }
}

/// Draws a frame's perception on it: map points, window boxes (as found)
/// and skeletons (as found).
pub fn perceived(img: &mut image::RgbImage, c: &CameraFile, p: &Perceived) {
    if let Some(r) = &p.slam {
        map_points(img, c, &r.map_points);
    }
    let width = (f64::from(img.width().max(img.height())) / 400.0).max(2.0);
    for b in &p.boxes {
        deixis_vision::draw::rect(img, [b.x1, b.y1, b.x2, b.y2], width, [0, 230, 255]);
    }
    for s in p.people.iter().map(|q| q.body25()) {
        deixis_vision::draw::skeleton(img, &s);
    }
}

/// The image at half its size, each pixel the mean of a 2 × 2 block (an odd
/// last row or column is dropped): the live view's frame, a quarter of the
/// pixels to encode.
pub fn halved(img: &image::RgbImage) -> image::RgbImage {
    let (w, h) = (img.width() / 2, img.height() / 2);
    let src = img.as_raw();
    let stride = img.width() as usize * 3;
    let mut out = vec![0u8; w as usize * h as usize * 3];
    for y in 0..h as usize {
        let (r0, r1) = (2 * y * stride, (2 * y + 1) * stride);
        let row = &mut out[y * w as usize * 3..(y + 1) * w as usize * 3];
        for x in 0..w as usize {
            for c in 0..3 {
                let i = 6 * x + c;
                let s = u16::from(src[r0 + i])
                    + u16::from(src[r0 + i + 3])
                    + u16::from(src[r1 + i])
                    + u16::from(src[r1 + i + 3]);
                row[3 * x + c] = ((s + 2) / 4) as u8;
            }
        }
    }
    image::RgbImage::from_raw(w, h, out).unwrap_or_default()
}

#[cfg(test)]
mod tests {
    #[test]
    fn halving_averages_blocks() {
        let img = image::RgbImage::from_fn(5, 3, |x, y| image::Rgb([(10 * x) as u8, (100 * y) as u8, 7]));
        let h = super::halved(&img);
        assert_eq!(h.dimensions(), (2, 1));
        // (0,0),(10,0),(0,100),(10,100) → 5, 50, 7.
        assert_eq!(h.get_pixel(0, 0).0, [5, 50, 7]);
        assert_eq!(h.get_pixel(1, 0).0, [25, 50, 7]);
        assert_eq!(super::halved(&image::RgbImage::new(1, 1)).dimensions(), (0, 0));
    }
}
