//! A ray-cast renderer of textured scenes, for testing the monocular SLAM
//! against exact ground truth: a facade with windows, the ground before it
//! and a person-sized box, seen by the UAV camera along a flight that first
//! slides sideways (the paper's initialisation manoeuvre) and then hovers
//! with drift.
//!
//! World frame: x along the facade, y away from the camera towards the
//! facade, z up. Textures are continuous functions of the surface point
//! (seeded value noise passed through a steep sigmoid), so every view of a
//! surface point sees the same texture and corners stay put between frames.

use crate::geom::{add, dot, mul, sub, V3};
use deixis_core::camera::{Camera, Distortion};

/// What a pixel shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Surface {
    /// Nothing (sky).
    Sky = 0,
    /// The facade.
    Facade = 1,
    /// The ground.
    Ground = 2,
    /// The person-sized box.
    Person = 3,
}

/// The scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TexturedScene {
    /// Distance of the facade plane (y), m.
    pub facade_y: f64,
    /// Facade extent in x (half-width), m.
    pub facade_half_width: f64,
    /// Facade height, m.
    pub facade_height: f64,
    /// Centre of the person box's footprint (x, y), m.
    pub person_xy: [f64; 2],
    /// Person box size (x, y, z), m.
    pub person_size: V3,
    /// Texture seed.
    pub seed: u64,
}

impl Default for TexturedScene {
    fn default() -> Self {
        TexturedScene {
            facade_y: 12.0,
            facade_half_width: 20.0,
            facade_height: 14.0,
            person_xy: [0.0, 4.0],
            person_size: [0.5, 0.3, 1.8],
            seed: 1,
        }
    }
}

/// A camera pose: `camera_from_world` rotation (rows are the camera's axes in
/// the world) and the camera centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Rotation, rows = camera x (right), y (down), z (forward) in the world.
    pub rotation: [[f64; 3]; 3],
    /// Camera centre in the world, m.
    pub centre: V3,
}

impl CameraPose {
    /// A camera at `centre` looking along +y, turned by `yaw` (rad, about z)
    /// and pitched down by `pitch` (rad).
    pub fn looking(centre: V3, yaw: f64, pitch: f64) -> CameraPose {
        let (sy, cy) = yaw.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        // Forward, then right and down.
        let fwd = [-sy * cp, cy * cp, -sp];
        let right = [cy, sy, 0.0];
        let down = [
            fwd[1] * right[2] - fwd[2] * right[1],
            fwd[2] * right[0] - fwd[0] * right[2],
            fwd[0] * right[1] - fwd[1] * right[0],
        ];
        CameraPose {
            rotation: [right, down, fwd],
            centre,
        }
    }

    /// A world point in the camera's frame.
    pub fn to_camera(&self, p: V3) -> V3 {
        let d = sub(p, self.centre);
        [
            dot(self.rotation[0], d),
            dot(self.rotation[1], d),
            dot(self.rotation[2], d),
        ]
    }

    /// Rotation as a unit quaternion (x, y, z, w) of `world_from_camera`.
    pub fn world_from_camera_quaternion(&self) -> [f64; 4] {
        // world_from_camera = rotationᵀ: its columns are the camera's axes.
        let r = self.rotation;
        let m = |i: usize, j: usize| r[j][i];
        let tr = m(0, 0) + m(1, 1) + m(2, 2);
        let (x, y, z, w);
        if tr > 0.0 {
            let s = (tr + 1.0).sqrt() * 2.0;
            w = 0.25 * s;
            x = (m(2, 1) - m(1, 2)) / s;
            y = (m(0, 2) - m(2, 0)) / s;
            z = (m(1, 0) - m(0, 1)) / s;
        } else if m(0, 0) > m(1, 1) && m(0, 0) > m(2, 2) {
            let s = (1.0 + m(0, 0) - m(1, 1) - m(2, 2)).sqrt() * 2.0;
            w = (m(2, 1) - m(1, 2)) / s;
            x = 0.25 * s;
            y = (m(0, 1) + m(1, 0)) / s;
            z = (m(0, 2) + m(2, 0)) / s;
        } else if m(1, 1) > m(2, 2) {
            let s = (1.0 + m(1, 1) - m(0, 0) - m(2, 2)).sqrt() * 2.0;
            w = (m(0, 2) - m(2, 0)) / s;
            x = (m(0, 1) + m(1, 0)) / s;
            y = 0.25 * s;
            z = (m(1, 2) + m(2, 1)) / s;
        } else {
            let s = (1.0 + m(2, 2) - m(0, 0) - m(1, 1)).sqrt() * 2.0;
            w = (m(1, 0) - m(0, 1)) / s;
            x = (m(0, 2) + m(2, 0)) / s;
            y = (m(1, 2) + m(2, 1)) / s;
            z = 0.25 * s;
        }
        [x, y, z, w]
    }
}

/// One rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Rendered {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Grey levels, row-major.
    pub gray: Vec<u8>,
    /// Camera-frame depth (z) per pixel, m; infinity for sky.
    pub depth: Vec<f32>,
    /// What each pixel shows.
    pub surface: Vec<Surface>,
}

/// A uniform value in [0, 1) hashed from a seed and two integers (the
/// textures' and the sensor noise's source of randomness).
pub fn value_hash(seed: u64, i: i64, j: i64) -> f64 {
    hash(seed, i, j)
}

pub(crate) fn hash(seed: u64, i: i64, j: i64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add((i as u64).wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add((j as u64).wrapping_mul(0x94D0_49BB_1331_11EB));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// Value noise in [0, 1] at (u, v) on a lattice of unit cells.
pub(crate) fn noise(seed: u64, u: f64, v: f64) -> f64 {
    let (fu, fv) = (u.floor(), v.floor());
    let (i, j) = (fu as i64, fv as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (a, b) = (s(u - fu), s(v - fv));
    let h00 = hash(seed, i, j);
    let h10 = hash(seed, i + 1, j);
    let h01 = hash(seed, i, j + 1);
    let h11 = hash(seed, i + 1, j + 1);
    (h00 * (1.0 - a) + h10 * a) * (1.0 - b) + (h01 * (1.0 - a) + h11 * a) * b
}

/// A blotchy texture of cell size `cell` (m): two octaves of noise through a
/// steep sigmoid, grey levels between `lo` and `hi`.
pub(crate) fn texture(seed: u64, u: f64, v: f64, cell: f64, lo: f64, hi: f64) -> f64 {
    let n = 0.65 * noise(seed, u / cell, v / cell) + 0.35 * noise(seed ^ 0xABCD, 2.3 * u / cell, 2.3 * v / cell);
    let s = 1.0 / (1.0 + (-(n - 0.5) * 14.0).exp());
    lo + (hi - lo) * s
}

impl TexturedScene {
    /// Window frames on the facade: 1.2 m wide, 1.5 m high, on a 3 m × 3.2 m
    /// grid from 1.5 m above the ground.
    fn window_shade(&self, x: f64, z: f64) -> Option<f64> {
        let (gx, gz) = (3.0, 3.2);
        let cx = (x / gx).round() * gx;
        let row = ((z - 1.5 - 0.75) / gz).round();
        if row < 0.0 {
            return None;
        }
        let cz = 1.5 + 0.75 + row * gz;
        if cz + 0.75 > self.facade_height - 0.5 {
            return None;
        }
        let (dx, dz) = ((x - cx).abs(), (z - cz).abs());
        if dx < 0.6 && dz < 0.75 {
            if dx > 0.52 || dz > 0.67 || dx < 0.03 {
                return Some(225.0);
            }
            // Glass with reflections.
            return Some(texture(self.seed ^ 0x77, x, z, 0.35, 20.0, 90.0));
        }
        None
    }

    /// Casts a ray; the hit's distance along `d` (unit), surface and grey.
    fn cast(&self, o: V3, d: V3) -> (f64, Surface, f64) {
        let mut best = (f64::INFINITY, Surface::Sky, 200.0);
        // Facade plane y = facade_y.
        if d[1] > 1e-9 {
            let t = (self.facade_y - o[1]) / d[1];
            let p = add(o, mul(d, t));
            if t > 0.0 && p[0].abs() <= self.facade_half_width && p[2] >= 0.0 && p[2] <= self.facade_height {
                let g = self
                    .window_shade(p[0], p[2])
                    .unwrap_or_else(|| texture(self.seed, p[0], p[2], 0.22, 70.0, 200.0));
                best = (t, Surface::Facade, g);
            }
        }
        // Ground z = 0, in front of the facade.
        if d[2] < -1e-9 {
            let t = -o[2] / d[2];
            let p = add(o, mul(d, t));
            if t > 0.0 && t < best.0 && p[1] < self.facade_y {
                best = (
                    t,
                    Surface::Ground,
                    texture(self.seed ^ 0x1234, p[0], p[1], 0.3, 40.0, 170.0),
                );
            }
        }
        // The person box (slab test).
        let half = [self.person_size[0] / 2.0, self.person_size[1] / 2.0];
        let lo = [self.person_xy[0] - half[0], self.person_xy[1] - half[1], 0.0];
        let hi = [
            self.person_xy[0] + half[0],
            self.person_xy[1] + half[1],
            self.person_size[2],
        ];
        let (mut t0, mut t1, mut axis) = (0.0f64, f64::INFINITY, usize::MAX);
        for a in 0..3 {
            if d[a].abs() < 1e-12 {
                if o[a] < lo[a] || o[a] > hi[a] {
                    t1 = -1.0;
                }
                continue;
            }
            let (mut ta, mut tb) = ((lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]);
            if ta > tb {
                std::mem::swap(&mut ta, &mut tb);
            }
            if ta > t0 {
                t0 = ta;
                axis = a;
            }
            t1 = t1.min(tb);
        }
        if t0 <= t1 && t0 > 0.0 && t0 < best.0 {
            let p = add(o, mul(d, t0));
            // Texture coordinates on the face hit.
            let (u, v) = match axis {
                0 => (p[1], p[2]),
                1 => (p[0], p[2]),
                _ => (p[0], p[1]),
            };
            best = (
                t0,
                Surface::Person,
                texture(self.seed ^ 0x9999, u, v, 0.06, 30.0, 230.0),
            );
        }
        best
    }

    /// Renders the scene seen from `pose` by `camera` (pinhole, no
    /// distortion).
    pub fn render(&self, camera: &Camera, pose: &CameraPose) -> Rendered {
        self.render_distorted(camera, &Distortion::default(), pose)
    }

    /// Renders through a lens with plumb_bob `distortion`: each pixel shows
    /// the ray of its undistorted position. `depth` is the camera-frame z of
    /// what the pixel shows.
    pub fn render_distorted(&self, camera: &Camera, distortion: &Distortion, pose: &CameraPose) -> Rendered {
        let (w, h) = (camera.width as usize, camera.height as usize);
        let mut out = Rendered {
            width: w,
            height: h,
            gray: vec![0; w * h],
            depth: vec![f32::INFINITY; w * h],
            surface: vec![Surface::Sky; w * h],
        };
        let r = pose.rotation;
        for y in 0..h {
            for x in 0..w {
                let (ux, uy) = distortion.undistort_pixel(camera, x as f64, y as f64);
                let rc = camera.ray(ux, uy);
                // World direction = rotationᵀ · ray.
                let dw = [
                    r[0][0] * rc[0] + r[1][0] * rc[1] + r[2][0],
                    r[0][1] * rc[0] + r[1][1] * rc[1] + r[2][1],
                    r[0][2] * rc[0] + r[1][2] * rc[1] + r[2][2],
                ];
                let n = dot(dw, dw).sqrt();
                let d = mul(dw, 1.0 / n);
                let (t, s, g) = self.cast(pose.centre, d);
                let i = y * w + x;
                out.gray[i] = g.round().clamp(0.0, 255.0) as u8;
                out.surface[i] = s;
                if t.is_finite() {
                    // z = t · (d · forward) = t / n (the ray has z = 1).
                    out.depth[i] = (t / n) as f32;
                }
            }
        }
        out
    }
}

/// The flight of the SLAM tests: `slide` frames moving `slide_m` metres to
/// the right at constant speed (the paper's initialisation manoeuvre), then
/// `hover` frames of slow drift (±`drift_m` in each axis, ±1° yaw) around the
/// end point. Starts at (x0, 0, height) looking along +y, pitched down 4°.
pub fn slide_and_hover(slide: usize, hover: usize, slide_m: f64, drift_m: f64, height: f64) -> Vec<CameraPose> {
    (0..slide + hover)
        .map(|i| slide_and_hover_at(slide, slide_m, drift_m, height, i as f64))
        .collect()
}

/// The pose of [`slide_and_hover`] at a fractional frame index `f` (frame
/// `i` at `f = i`; between the slide's last frame and the first of hovering
/// the camera stays at the end point): what the camera passes through while
/// the shutter is open.
pub fn slide_and_hover_at(slide: usize, slide_m: f64, drift_m: f64, height: f64, f: f64) -> CameraPose {
    let x0 = -slide_m / 2.0;
    let pitch = 4f64.to_radians();
    if f < slide as f64 {
        let s = (f / (slide.max(2) - 1) as f64).min(1.0);
        return CameraPose::looking([x0 + slide_m * s, 0.0, height], 0.0, pitch);
    }
    let end = [x0 + slide_m, 0.0, height];
    let t = (f - slide as f64) / 30.0;
    let c = [
        end[0] + drift_m * (0.9 * t).sin(),
        end[1] + drift_m * (0.6 * t + 0.5).sin() - drift_m * 0.5f64.sin(),
        end[2] + drift_m * 0.5 * (1.3 * t).sin(),
    ];
    let yaw = 1f64.to_radians() * (0.7 * t).sin();
    CameraPose::looking(c, yaw, pitch)
}

/// What a real camera adds to a clean frame: each pixel the mean of the
/// frames rendered along the exposure (`exposure`, one per pose the camera
/// passes through while the shutter is open: motion blur), then Gaussian
/// sensor noise of `sigma` grey levels (seeded: the same `seed` gives the
/// same noise), rounded and clamped to 8 bits. Depth and surfaces are those
/// of the middle frame.
pub fn expose(mut exposure: Vec<Rendered>, sigma: f64, seed: u64) -> Option<Rendered> {
    let n = exposure.len();
    if n == 0 || exposure.iter().any(|r| r.gray.len() != exposure[0].gray.len()) {
        return None;
    }
    let mut sum = vec![0u32; exposure[0].gray.len()];
    for r in &exposure {
        for (s, &g) in sum.iter_mut().zip(&r.gray) {
            *s += u32::from(g);
        }
    }
    let mut out = exposure.swap_remove(n / 2);
    for (i, (o, s)) in out.gray.iter_mut().zip(&sum).enumerate() {
        *o = (f64::from(*s) / n as f64 + sigma * sensor_normal(seed, i))
            .round()
            .clamp(0.0, 255.0) as u8;
    }
    Some(out)
}

/// Where in the frame interval the renders of one exposure are taken, as
/// fractions of the open shutter centred on the frame's time: five, so
/// that a blur of a few pixels is smooth (`deixis render --exposure` and
/// the pixel-level run's `exposure`).
pub const SHUTTER_SAMPLES: [f64; 5] = [-0.4, -0.2, 0.0, 0.2, 0.4];

/// The sensor noise of pixel `pixel` under `seed`: a standard normal,
/// Box–Muller on two hashed uniforms (the same seed and pixel, the same
/// value).
pub fn sensor_normal(seed: u64, pixel: usize) -> f64 {
    let (u1, u2) = (hash(seed, pixel as i64, 1).max(1e-12), hash(seed, pixel as i64, 2));
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn exposure_averages_and_noise_is_seeded_with_the_given_sigma() {
        let cam = Camera::BEBOP2;
        let scene = TexturedScene::default();
        let still = scene.render(&cam, &slide_and_hover_at(45, 1.0, 0.05, 1.8, 10.0));
        // One frame without noise: itself; none: nothing.
        assert_eq!(expose(vec![still.clone()], 0.0, 1), Some(still.clone()));
        assert_eq!(expose(vec![], 1.0, 1), None);
        // The same frame three times plus noise: the frame's depth and
        // surfaces, the noise the same for the same seed, σ as asked.
        let noisy = expose(vec![still.clone(); 3], 4.0, 7).unwrap();
        assert_eq!(noisy, expose(vec![still.clone(); 3], 4.0, 7).unwrap());
        assert_ne!(noisy.gray, expose(vec![still.clone(); 3], 4.0, 8).unwrap().gray);
        assert_eq!((&noisy.depth, &noisy.surface), (&still.depth, &still.surface));
        let d: Vec<f64> = noisy
            .gray
            .iter()
            .zip(&still.gray)
            .filter(|(_, &g)| (16..240).contains(&g))
            .map(|(&a, &b)| f64::from(a) - f64::from(b))
            .collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let sd = (d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / d.len() as f64).sqrt();
        assert!(mean.abs() < 0.05 && (sd - 4.0).abs() < 0.1, "mean {mean}, sd {sd}");
        // Frames along a slide: each pixel the rounded mean.
        let a = scene.render(&cam, &slide_and_hover_at(45, 1.0, 0.05, 1.8, 0.0));
        let b = scene.render(&cam, &slide_and_hover_at(45, 1.0, 0.05, 1.8, 1.0));
        let m = expose(vec![a.clone(), b.clone()], 0.0, 1).unwrap();
        for ((&x, &y), &z) in a.gray.iter().zip(&b.gray).zip(&m.gray) {
            assert_eq!(z, ((f64::from(x) + f64::from(y)) / 2.0).round() as u8);
        }
        // The poses at whole frames are the flight's.
        let flight = slide_and_hover(45, 10, 1.0, 0.05, 1.8);
        for (i, p) in flight.iter().enumerate() {
            assert_eq!(*p, slide_and_hover_at(45, 1.0, 0.05, 1.8, i as f64));
        }
    }

    #[test]
    fn depth_and_surfaces_are_those_of_the_geometry() {
        let cam = Camera::BEBOP2;
        let scene = TexturedScene::default();
        let pose = CameraPose::looking([0.0, 0.0, 1.6], 0.0, 0.0);
        let r = scene.render(&cam, &pose);
        // The principal point looks straight at the person box's front face.
        let (x, y) = (cam.cx.round() as usize, cam.cy.round() as usize);
        let i = y * r.width + x;
        assert_eq!(r.surface[i], Surface::Person);
        assert!((f64::from(r.depth[i]) - (4.0 - 0.15)).abs() < 0.01);
        // Top corners: facade at 12 m / cos of the ray's angle in z.
        assert_eq!(r.surface[0], Surface::Facade);
        assert!((f64::from(r.depth[0]) - 12.0).abs() < 1e-3);
        // The bottom row shows the ground.
        assert_eq!(r.surface[(r.height - 1) * r.width], Surface::Ground);
        let q = pose.world_from_camera_quaternion();
        assert!((q.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
    }
}
