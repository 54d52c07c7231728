//! The pixel-level simulator's renderer: the protocol's building — a wall
//! with the [`Building`]'s windows drawn as windows (frames, sills, glass
//! reflecting the sky, curtains and lit rooms behind some) — the ground and
//! the sky, ray cast per pixel (four samples where a pixel straddles an
//! edge), and rigged people ([`crate::body`]) rasterised over it with a
//! z-buffer at 2×2 samples per pixel and Lambert shading. Colour, 8 bits per
//! channel, as a camera gives them; the geometry is exactly the protocol's,
//! so the truth of every frame (window boxes, joints, the pointed window)
//! is that of the skeleton-level simulator.

use crate::body::{Body, Posed};
use crate::geom::{add, cross, dot, mul, sub, unit, UavCamera, V3};
use crate::render::{hash, sensor_normal, texture};
use crate::scene::{Building, Window};

/// The light a scene is seen in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Light {
    /// A clear day (the protocols' light).
    Day,
    /// A grey sky: flat, dimmer, a grey reflection in the glass.
    Overcast,
    /// A low, warm sun: orange cast, bright reflections.
    LowSun,
    /// Dusk: dark, a deep blue sky, a third of the rooms lit.
    Dusk,
    /// Night: the wall barely seen, half the rooms lit.
    Night,
}

impl Light {
    /// Every light, in order.
    pub const ALL: [Light; 5] = [Light::Day, Light::Overcast, Light::LowSun, Light::Dusk, Light::Night];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Light::Day => "day",
            Light::Overcast => "overcast",
            Light::LowSun => "low-sun",
            Light::Dusk => "dusk",
            Light::Night => "night",
        }
    }

    /// What lights the lit surfaces (wall, ground, frames, people): a
    /// per-channel factor.
    fn ambient(self) -> V3 {
        match self {
            Light::Day => [1.0, 1.0, 1.0],
            Light::Overcast => [0.78, 0.80, 0.84],
            Light::LowSun => [1.05, 0.82, 0.58],
            Light::Dusk => [0.26, 0.26, 0.36],
            Light::Night => [0.07, 0.07, 0.10],
        }
    }

    /// The sky at the horizon and at the zenith.
    fn sky(self) -> (V3, V3) {
        match self {
            Light::Day => (SKY_HORIZON, SKY_ZENITH),
            Light::Overcast => ([0.80, 0.81, 0.82], [0.62, 0.64, 0.67]),
            Light::LowSun => ([0.98, 0.72, 0.45], [0.40, 0.50, 0.72]),
            Light::Dusk => ([0.55, 0.38, 0.35], [0.06, 0.08, 0.22]),
            Light::Night => ([0.06, 0.06, 0.09], [0.01, 0.01, 0.03]),
        }
    }

    /// The share of rooms lit behind the glass.
    fn lit(self) -> f64 {
        match self {
            Light::Dusk => 0.35,
            Light::Night => 0.5,
            _ => 0.1,
        }
    }
}

/// The scene's look.
#[derive(Debug, Clone, PartialEq)]
pub struct Facade {
    /// The building (geometry of the protocol).
    pub building: Building,
    /// Texture and style seed.
    pub seed: u64,
    /// Wall colour (linear 0–1 RGB), multiplied by the texture.
    pub wall: V3,
    /// Window frame colour.
    pub frame: V3,
    /// The light.
    pub light: Light,
    /// Width of the window frames, m.
    pub frame_w_m: f64,
    /// Whether the windows have a central mullion.
    pub mullion: bool,
    /// Whether the wall has courses of masonry.
    pub courses: bool,
    windows: Vec<Window>,
}

/// Wall colours (linear RGB): brick, render, concrete, stone, painted wood.
const WALLS: [V3; 10] = [
    [0.72, 0.42, 0.32],
    [0.85, 0.78, 0.62],
    [0.62, 0.62, 0.60],
    [0.80, 0.70, 0.55],
    [0.55, 0.35, 0.28],
    [0.92, 0.91, 0.88],
    [0.40, 0.40, 0.42],
    [0.86, 0.76, 0.40],
    [0.45, 0.55, 0.62],
    [0.70, 0.80, 0.72],
];
/// Window frame colours.
const FRAMES: [V3; 5] = [
    [0.92, 0.92, 0.90],
    [0.30, 0.20, 0.12],
    [0.15, 0.16, 0.17],
    [0.55, 0.56, 0.58],
    [0.20, 0.32, 0.25],
];
/// The protocols' facades draw from the first walls and frames only.
const PROTOCOL_WALLS: usize = 5;
const PROTOCOL_FRAMES: usize = 3;

impl Facade {
    /// A facade for `building`, its colours drawn from `seed`.
    pub fn new(building: &Building, seed: u64) -> Facade {
        let pick = |k: i64, n: usize| ((hash(seed, k, 7) * n as f64) as usize).min(n - 1);
        Facade {
            building: building.clone(),
            seed,
            wall: WALLS[pick(1, PROTOCOL_WALLS)],
            frame: FRAMES[pick(2, PROTOCOL_FRAMES)],
            light: Light::Day,
            frame_w_m: 0.07,
            mullion: true,
            courses: true,
            windows: building.windows(),
        }
    }

    /// A facade of any look for `building`, drawn from `seed`: the wall's
    /// colour from a wider palette (brick, render, concrete, stone, painted
    /// wood), the frames' colour and width, mullions or none, courses or a
    /// plain wall, and the light.
    pub fn varied(building: &Building, seed: u64) -> Facade {
        let u = |k: i64| hash(seed, k, 29);
        let pick = |k: i64, n: usize| ((u(k) * n as f64) as usize).min(n - 1);
        Facade {
            building: building.clone(),
            seed,
            wall: WALLS[pick(1, WALLS.len())],
            frame: FRAMES[pick(2, FRAMES.len())],
            light: Light::ALL[pick(3, Light::ALL.len())],
            frame_w_m: 0.04 + 0.1 * u(4),
            mullion: u(5) < 0.5,
            courses: u(6) < 0.5,
            windows: building.windows(),
        }
    }
}

const SKY_HORIZON: V3 = [0.78, 0.84, 0.90];
const SKY_ZENITH: V3 = [0.35, 0.55, 0.85];

/// Which region a ray meets (for the edge test): 0 sky, 1 ground, 2 wall,
/// 3 + 3·k + part for window k (0 frame, 1 sill, 2 glass).
fn classify(f: &Facade, o: V3, d: V3) -> (u32, f64, V3) {
    let b = &f.building;
    let mut best = (0u32, f64::INFINITY, [0.0; 3]);
    if d[1] > 1e-9 {
        let t = (b.distance_m - o[1]) / d[1];
        let p = add(o, mul(d, t));
        let (x0, x1) = b.wall_x();
        if t > 0.0 && p[0] >= x0 && p[0] <= x1 && p[2] >= 0.0 && p[2] <= b.wall_top() {
            let mut id = 2;
            // The grid is regular: find the column and floor directly.
            let col = ((p[0] - b.centre_x_m) / b.pitch_m + (b.columns as f64 - 1.0) / 2.0).round();
            let floor = ((p[2] - b.sill_m - 0.5 * b.window_h_m) / b.floor_h_m).round();
            if col >= 0.0 && floor >= 0.0 && (col as usize) < b.columns && (floor as usize) < b.floors {
                let k = floor as usize * b.columns + col as usize;
                if let Some(w) = f.windows.get(k) {
                    let fw = f.frame_w_m;
                    if p[0] >= w.x0 && p[0] <= w.x1 && p[2] >= w.z0 && p[2] <= w.z1 {
                        let inner = p[0] > w.x0 + fw && p[0] < w.x1 - fw && p[2] > w.z0 + fw && p[2] < w.z1 - fw;
                        let mullion = f.mullion && (p[0] - 0.5 * (w.x0 + w.x1)).abs() < 0.5 * fw;
                        id = 3 + 3 * k as u32 + if inner && !mullion { 2 } else { 0 };
                    } else if p[0] >= w.x0 - 0.08 && p[0] <= w.x1 + 0.08 && p[2] < w.z0 && p[2] >= w.z0 - 0.1 {
                        id = 3 + 3 * k as u32 + 1;
                    }
                }
            }
            best = (id, t, p);
        }
    }
    if d[2] < -1e-9 {
        let t = -o[2] / d[2];
        let p = add(o, mul(d, t));
        if t > 0.0 && t < best.1 && p[1] < b.distance_m {
            best = (1, t, p);
        }
    }
    best
}

/// Each channel of `a` times that of `b`.
fn times(a: V3, b: V3) -> V3 {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

fn shade(f: &Facade, region: u32, d: V3, p: V3) -> V3 {
    let s = f.seed;
    let light = f.light.ambient();
    let (horizon, zenith) = f.light.sky();
    match region {
        0 => {
            let e = d[2].clamp(0.0, 1.0).sqrt();
            add(mul(horizon, 1.0 - e), mul(zenith, e))
        }
        1 => {
            let t = texture(s ^ 0x1234, p[0], p[1], 0.3, 0.0, 1.0);
            let g = 0.28 + 0.32 * t;
            times([g, g * 0.98, g * 0.95], light)
        }
        2 => {
            let t = texture(s, p[0], p[2], 0.22, 0.0, 1.0);
            // Courses of masonry: a faint dark line every 0.3 m.
            let course = if f.courses && (p[2] / 0.3).fract() < 0.06 {
                0.85
            } else {
                1.0
            };
            times(mul(f.wall, (0.62 + 0.5 * t) * course), light)
        }
        r => {
            let k = (r - 3) / 3;
            match (r - 3) % 3 {
                0 => times(mul(f.frame, 0.95 + 0.05 * hash(s, i64::from(k), 3)), light),
                1 => times(mul(f.frame, 0.8), light),
                _ => {
                    let w = &f.windows[k as usize];
                    let u = (p[0] - w.x0) / (w.x1 - w.x0);
                    let v = (p[2] - w.z0) / (w.z1 - w.z0);
                    let kind = hash(s, i64::from(k), 11);
                    let curtain = hash(s, i64::from(k), 12);
                    let lit = kind > 1.0 - f.light.lit();
                    if kind < 0.35 && (u < 0.1 + 0.3 * curtain || u > 0.9 - 0.3 * curtain) {
                        // A curtain with folds, lit from the room or not.
                        let fold = 0.85 + 0.15 * (u * 60.0).sin();
                        let c = [0.85, 0.80 - 0.3 * curtain, 0.70 - 0.4 * curtain];
                        let by = if lit { [0.9, 0.8, 0.6] } else { light };
                        return times(mul(c, fold), by);
                    }
                    if lit {
                        // A lit room.
                        return [0.95, 0.85, 0.55];
                    }
                    // Glass: the sky reflected, darkened, with smudges.
                    let r = texture(s ^ 0x77, p[0], p[2], 0.35, 0.0, 1.0);
                    let refl = add(mul(horizon, 0.3 + 0.25 * v), mul([0.05, 0.06, 0.08], 1.0 - v));
                    mul(refl, 0.6 + 0.5 * r)
                }
            }
        }
    }
}

/// Camera-frame depth (z) of what pixel (u, v) shows of the building or
/// the ground, people aside; `None` for the sky.
pub fn depth(f: &Facade, cam: &UavCamera, u: f64, v: f64) -> Option<f64> {
    let [ax, ay, az] = cam.axes();
    let r = cam.intrinsics.ray(u, v);
    // The ray with unit z in the camera frame: its parameter is the depth.
    let (region, t, _) = classify(f, cam.position_m, add(add(mul(ax, r[0]), mul(ay, r[1])), az));
    (region != 0).then_some(t)
}

/// A rendered colour frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// RGB, row-major, 3 bytes a pixel.
    pub rgb: Vec<u8>,
}

fn to_u8(c: V3) -> [u8; 3] {
    c.map(|x| (x * 255.0).round().clamp(0.0, 255.0) as u8)
}

/// Direction of the light (towards the sun), world frame.
const SUN: V3 = [0.35, -0.55, 0.76];

/// Renders the facade and the posed people seen by `cam`, then adds
/// Gaussian sensor noise of `noise_sigma` grey levels (seeded by
/// `noise_seed`; 0 for none).
pub fn render(f: &Facade, cam: &UavCamera, people: &[(&Body, &Posed)], noise_sigma: f64, noise_seed: u64) -> Frame {
    let k = cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    let [ax, ay, az] = cam.axes();
    let o = cam.position_m;
    let dir = |u: f64, v: f64| {
        let r = k.ray(u, v);
        unit(add(add(mul(ax, r[0]), mul(ay, r[1])), az))
    };
    let mut rgb = vec![0u8; w * h * 3];
    // Regions at the pixel corners, a row at a time: a pixel whose four
    // corners meet one region is shaded once at its centre, else at four
    // samples (its edges are antialiased).
    let corner_row = |y: usize, out: &mut Vec<u32>| {
        out.clear();
        out.extend((0..=w).map(|x| classify(f, o, dir(x as f64 - 0.5, y as f64 - 0.5)).0));
    };
    let (mut above, mut below) = (Vec::with_capacity(w + 1), Vec::with_capacity(w + 1));
    corner_row(0, &mut above);
    let quarter = [(-0.25, -0.25), (0.25, -0.25), (-0.25, 0.25), (0.25, 0.25)];
    for y in 0..h {
        corner_row(y + 1, &mut below);
        for x in 0..w {
            let (u, v) = (x as f64, y as f64);
            let c0 = above[x];
            let same = above[x + 1] == c0 && below[x] == c0 && below[x + 1] == c0;
            let c = if same {
                let d = dir(u, v);
                let (r, _, p) = classify(f, o, d);
                shade(f, r, d, p)
            } else {
                let mut s = [0.0; 3];
                for &(a, b) in &quarter {
                    let d = dir(u + a, v + b);
                    let (r, _, p) = classify(f, o, d);
                    s = add(s, shade(f, r, d, p));
                }
                mul(s, 0.25)
            };
            rgb[(y * w + x) * 3..][..3].copy_from_slice(&to_u8(c));
        }
        std::mem::swap(&mut above, &mut below);
    }
    for (body, posed) in people {
        rasterise(&mut rgb, w, h, cam, body, posed, f.light.ambient());
    }
    if noise_sigma > 0.0 {
        for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
            let z = noise_sigma * sensor_normal(noise_seed, i);
            for c in px {
                *c = (f64::from(*c) + z).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    Frame {
        width: w,
        height: h,
        rgb,
    }
}

/// What the sensor records over an open shutter: each channel of each pixel
/// the mean of `exposure` (frames rendered without noise at the times the
/// shutter passes through, [`crate::render::SHUTTER_SAMPLES`]: motion blur),
/// then Gaussian noise of `noise_sigma` grey levels seeded by `noise_seed`
/// (the same per pixel as [`render`]'s), rounded to 8 bits. One frame with
/// its noise is [`render`]'s frame with that noise. `None` if there are no
/// frames or their sizes differ.
pub fn expose(exposure: &[Frame], noise_sigma: f64, noise_seed: u64) -> Option<Frame> {
    let first = exposure.first()?;
    if exposure
        .iter()
        .any(|f| (f.width, f.height) != (first.width, first.height) || f.rgb.len() != first.rgb.len())
    {
        return None;
    }
    let n = exposure.len() as f64;
    let mut rgb = vec![0u8; first.rgb.len()];
    for (i, px) in rgb.chunks_exact_mut(3).enumerate() {
        let z = if noise_sigma > 0.0 {
            noise_sigma * sensor_normal(noise_seed, i)
        } else {
            0.0
        };
        for (c, out) in px.iter_mut().enumerate() {
            let s: u32 = exposure.iter().map(|f| u32::from(f.rgb[i * 3 + c])).sum();
            *out = (f64::from(s) / n + z).round().clamp(0.0, 255.0) as u8;
        }
    }
    Some(Frame {
        width: first.width,
        height: first.height,
        rgb,
    })
}

/// Draws one posed body over `rgb`: triangles at 2×2 samples a pixel with a
/// z-buffer, each sample shaded by its triangle's normal (two-sided
/// Lambert), resolved by averaging with the background.
fn rasterise(rgb: &mut [u8], w: usize, h: usize, cam: &UavCamera, body: &Body, posed: &Posed, light: V3) {
    const S: usize = 2;
    let k = cam.intrinsics;
    let cv: Vec<V3> = posed.verts.iter().map(|&p| cam.to_camera(p)).collect();
    // Screen positions at S× resolution; sample (i, j) sits at pixel
    // ((i + 0.5)/S − 0.5, …).
    let sp: Vec<Option<[f64; 3]>> = cv
        .iter()
        .map(|c| {
            k.project(*c).filter(|_| c[2] > 0.05).map(|uv| {
                [
                    (uv[0] + 0.5) * S as f64 - 0.5,
                    (uv[1] + 0.5) * S as f64 - 0.5,
                    1.0 / c[2],
                ]
            })
        })
        .collect();
    let (mut x0, mut y0, mut x1, mut y1) = (f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
    for p in sp.iter().flatten() {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    let (ws, hs) = ((w * S) as f64, (h * S) as f64);
    if !(x0 < ws && y0 < hs && x1 >= 0.0 && y1 >= 0.0) {
        return;
    }
    // The box in whole pixels, clipped.
    let px0 = (x0.max(0.0) as usize) / S;
    let py0 = (y0.max(0.0) as usize) / S;
    let px1 = ((x1.min(ws - 1.0) as usize) / S + 1).min(w);
    let py1 = ((y1.min(hs - 1.0) as usize) / S + 1).min(h);
    let (bw, bh) = ((px1 - px0) * S, (py1 - py0) * S);
    let mut zbuf = vec![0.0f64; bw * bh];
    let mut col = vec![[0.0f64; 3]; bw * bh];
    let (ox, oy) = ((px0 * S) as f64, (py0 * S) as f64);
    for &(t, m) in &body.tris {
        let [a, b, c] = t.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (sp[a], sp[b], sp[c]) else {
            continue;
        };
        let n = unit(cross(
            sub(posed.verts[b], posed.verts[a]),
            sub(posed.verts[c], posed.verts[a]),
        ));
        // Two-sided: the normal that faces the camera.
        let to_cam = sub(cam.position_m, posed.verts[a]);
        let n = if dot(n, to_cam) < 0.0 { mul(n, -1.0) } else { n };
        let lambert = dot(n, unit(SUN)).max(0.0);
        let shade = 0.38 + 0.62 * lambert;
        let colour = times(mul(body.colours[m as usize], shade), light);
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let bx0 = (pa[0].min(pb[0]).min(pc[0]) - ox).ceil().max(0.0) as usize;
        let by0 = (pa[1].min(pb[1]).min(pc[1]) - oy).ceil().max(0.0) as usize;
        let bx1 = ((pa[0].max(pb[0]).max(pc[0]) - ox).floor()).min(bw as f64 - 1.0);
        let by1 = ((pa[1].max(pb[1]).max(pc[1]) - oy).floor()).min(bh as f64 - 1.0);
        if bx1 < 0.0 || by1 < 0.0 {
            continue;
        }
        for sy in by0..=by1 as usize {
            let yy = sy as f64 + oy;
            for sx in bx0..=bx1 as usize {
                let xx = sx as f64 + ox;
                let w0 = ((pb[0] - xx) * (pc[1] - yy) - (pb[1] - yy) * (pc[0] - xx)) / area;
                let w1 = ((pc[0] - xx) * (pa[1] - yy) - (pc[1] - yy) * (pa[0] - xx)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let iz = w0 * pa[2] + w1 * pb[2] + w2 * pc[2];
                let i = sy * bw + sx;
                if iz > zbuf[i] {
                    zbuf[i] = iz;
                    col[i] = colour;
                }
            }
        }
    }
    for py in py0..py1 {
        for px in px0..px1 {
            let mut sum = [0.0; 3];
            let mut covered = 0;
            for j in 0..S {
                for i in 0..S {
                    let q = ((py - py0) * S + j) * bw + (px - px0) * S + i;
                    if zbuf[q] > 0.0 {
                        sum = add(sum, col[q]);
                        covered += 1;
                    }
                }
            }
            if covered == 0 {
                continue;
            }
            let o = (py * w + px) * 3;
            let bg = [rgb[o], rgb[o + 1], rgb[o + 2]].map(|c| f64::from(c) / 255.0);
            let n = (S * S) as f64;
            let c = add(sum, mul(bg, n - covered as f64));
            rgb[o..o + 3].copy_from_slice(&to_u8(mul(c, 1.0 / n)));
        }
    }
}

/// The camera depth (m) of the nearest surface of the posed `body` that
/// covers pixel (`u`, `v`), or `None` when the body does not cover it. With
/// it a joint's visibility is known: a joint is hidden when a surface lies
/// well in front of it (the arm behind the head, seen from behind).
pub fn body_depth(cam: &UavCamera, body: &Body, posed: &Posed, u: f64, v: f64) -> Option<f64> {
    let k = cam.intrinsics;
    let sp: Vec<Option<[f64; 3]>> = posed
        .verts
        .iter()
        .map(|&p| {
            let c = cam.to_camera(p);
            k.project(c)
                .filter(|_| c[2] > 0.05)
                .map(|uv| [uv[0], uv[1], 1.0 / c[2]])
        })
        .collect();
    let mut best: Option<f64> = None;
    for &(t, _) in &body.tris {
        let [a, b, c] = t.map(|i| i as usize);
        let (Some(pa), Some(pb), Some(pc)) = (sp[a], sp[b], sp[c]) else {
            continue;
        };
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let w0 = ((pb[0] - u) * (pc[1] - v) - (pb[1] - v) * (pc[0] - u)) / area;
        let w1 = ((pc[0] - u) * (pa[1] - v) - (pc[1] - v) * (pa[0] - u)) / area;
        let w2 = 1.0 - w0 - w1;
        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
            continue;
        }
        let iz = w0 * pa[2] + w1 * pb[2] + w2 * pc[2];
        if iz > 0.0 && best.is_none_or(|z| 1.0 / iz < z) {
            best = Some(1.0 / iz);
        }
    }
    best
}
