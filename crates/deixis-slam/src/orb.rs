//! ORB features (Rublee et al. 2011) as ORB-SLAM extracts them: FAST-9
//! corners on an image pyramid (scale 1.2, 8 levels), spread over the image by
//! a grid with a lower threshold where a cell has none, oriented by the
//! intensity centroid, described by 256 steered binary tests on a smoothed
//! image; and Hamming matching with a ratio test.
//!
//! The test pattern is drawn from an isotropic Gaussian (BRIEF's G II, σ = S/5
//! for the 31-pixel patch) with a fixed seed, not OpenCV's learned table.
//!
//! Speed without `unsafe` or a SIMD crate: the segment test runs on sixteen
//! pixels at a time as byte-lane arrays, the blur and the
//! resize as shifted row slices in 16-bit lanes, the angle 32 columns at a
//! time; the compiler vectorises them. Each is tested against its plain
//! definition and gives the same integers.

/// An 8-bit grey image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Gray {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Pixels.
    pub data: Vec<u8>,
}

impl Gray {
    /// A grey image from an RGB or grey buffer decoded by the `image` crate.
    pub fn from_image(img: &image::DynamicImage) -> Gray {
        let g = img.to_luma8();
        Gray {
            width: g.width() as usize,
            height: g.height() as usize,
            data: g.into_raw(),
        }
    }

    /// A grey image from an 8-bit RGB image (the `image` crate's luma weights).
    pub fn from_rgb(img: &image::RgbImage) -> Gray {
        let g = image::imageops::grayscale(img);
        Gray {
            width: g.width() as usize,
            height: g.height() as usize,
            data: g.into_raw(),
        }
    }

    /// Bilinear resize to `w` × `h`, in 8-bit fixed point (weights in 1/256).
    pub fn resize(&self, w: usize, h: usize) -> Gray {
        let mut out = vec![0u8; w * h];
        if self.width == 0 || self.height == 0 || w == 0 || h == 0 {
            return Gray {
                width: w,
                height: h,
                data: out,
            };
        }
        let (sx, sy) = (self.width as f64 / w as f64, self.height as f64 / h as f64);
        // Source column and weight, once per output column (the column
        // after the last is the last again).
        let cols: Vec<(u32, u32)> = (0..w)
            .map(|x| {
                let fx = ((x as f64 + 0.5) * sx - 0.5).clamp(0.0, (self.width - 1) as f64);
                let x0 = fx.floor();
                (x0 as u32, ((fx - x0) * 256.0).round() as u32)
            })
            .collect();
        // Each output row: its two source rows blended down (16 bits:
        // ≤ 255 · 256, vectorised), then that row interpolated across. The
        // sum is the same integer as across first and then down: one
        // rounding.
        let mut down = vec![0u16; self.width + 1];
        for y in 0..h {
            let fy = ((y as f64 + 0.5) * sy - 0.5).clamp(0.0, (self.height - 1) as f64);
            let y0 = fy.floor() as usize;
            let y1 = (y0 + 1).min(self.height - 1);
            let ty = ((fy - y0 as f64) * 256.0).round() as u16;
            let (r0, r1) = (
                &self.data[y0 * self.width..(y0 + 1) * self.width],
                &self.data[y1 * self.width..(y1 + 1) * self.width],
            );
            for ((d, &a), &b) in down.iter_mut().zip(r0).zip(r1) {
                *d = u16::from(a) * (256 - ty) + u16::from(b) * ty;
            }
            down[self.width] = down[self.width - 1];
            for (o, &(x0, tx)) in out[y * w..(y + 1) * w].iter_mut().zip(&cols) {
                let (a, b) = match down.get(x0 as usize..x0 as usize + 2) {
                    Some(&[a, b]) => (u32::from(a), u32::from(b)),
                    _ => (0, 0),
                };
                *o = ((a * (256 - tx) + b * tx + (1 << 15)) >> 16) as u8;
            }
        }
        Gray {
            width: w,
            height: h,
            data: out,
        }
    }

    /// Separable Gaussian blur (7 taps, σ = 2, as ORB-SLAM blurs before the
    /// descriptor), integer weights summing to 256, edges replicated.
    pub fn blur(&self) -> Gray {
        const K: [u16; 7] = [18, 34, 49, 54, 49, 34, 18];
        let (w, h) = (self.width, self.height);
        if w < 7 || h == 0 || self.data.len() != w * h {
            return self.blur_scalar();
        }
        // Horizontal, exact in 16 bits (Σ K·v ≤ 256 · 255), the symmetric
        // taps paired: the interior as one pass over seven shifted slices
        // (vectorised), the three columns at each edge with the edge
        // replicated. Kept as its high and low bytes, so that the vertical
        // pass stays in 16 bits too, in a ring of the last eight rows.
        let across = |y: usize, hi: &mut [u16], lo: &mut [u16]| {
            let row = &self.data[y * w..(y + 1) * w];
            let n = w - 6;
            let (r0, r1, r2, r3) = (&row[..n], &row[1..n + 1], &row[2..n + 2], &row[3..n + 3]);
            let (r4, r5, r6) = (&row[4..n + 4], &row[5..n + 5], &row[6..n + 6]);
            let (hi, lo) = (&mut hi[..w], &mut lo[..w]);
            for i in 0..n {
                let v = |r: &[u8]| u16::from(r[i]);
                let t = K[0] * (v(r0) + v(r6)) + K[1] * (v(r1) + v(r5)) + K[2] * (v(r2) + v(r4)) + K[3] * v(r3);
                hi[i + 3] = t >> 8;
                lo[i + 3] = t & 0xff;
            }
            for x in (0..3).chain(w - 3..w) {
                let mut t = 0u16;
                for (k, &c) in K.iter().enumerate() {
                    let xi = (x as isize + k as isize - 3).clamp(0, w as isize - 1) as usize;
                    t += c * u16::from(row[xi]);
                }
                hi[x] = t >> 8;
                lo[x] = t & 0xff;
            }
        };
        let (mut hi, mut lo) = (vec![0u16; 8 * w], vec![0u16; 8 * w]);
        let slot = |y: usize| (y % 8) * w..(y % 8 + 1) * w;
        for y in 0..3.min(h) {
            across(y, &mut hi[slot(y)], &mut lo[slot(y)]);
        }
        // Vertical, rows replicated at the edges, on the two halves: with
        // A = Σ K·hi and B = Σ K·lo (each ≤ 255 · 256), the rounded
        // (256 A + B + 2¹⁵) / 2¹⁶ is (A + 128 + ⌊B / 256⌋) / 256, which
        // stays under 2¹⁶ because A + B / 256 = Σ K·v / 256 ≤ 255 · 256.
        let mut out = vec![0u8; w * h];
        for y in 0..h {
            if y + 3 < h {
                across(y + 3, &mut hi[slot(y + 3)], &mut lo[slot(y + 3)]);
            }
            // Where rows y − 3 … y + 3 (clamped) start in the ring.
            let r: [usize; 7] = std::array::from_fn(|k| ((y + k).saturating_sub(3).min(h - 1) % 8) * w);
            let o = &mut out[y * w..(y + 1) * w];
            let [a0, a1, a2, a3, a4, a5, a6] = r.map(|s| &hi[s..s + w]);
            let [b0, b1, b2, b3, b4, b5, b6] = r.map(|s| &lo[s..s + w]);
            for i in 0..w {
                let sa = K[0] * (a0[i] + a6[i]) + K[1] * (a1[i] + a5[i]) + K[2] * (a2[i] + a4[i]) + K[3] * a3[i];
                let sb = K[0] * (b0[i] + b6[i]) + K[1] * (b1[i] + b5[i]) + K[2] * (b2[i] + b4[i]) + K[3] * b3[i];
                o[i] = ((sa + 128 + (sb >> 8)) >> 8) as u8;
            }
        }
        Gray {
            width: w,
            height: h,
            data: out,
        }
    }

    /// The same blur, pixel by pixel (narrow images, and the reference of
    /// the fast one).
    fn blur_scalar(&self) -> Gray {
        const K: [u32; 7] = [18, 34, 49, 54, 49, 34, 18];
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || self.data.len() != w * h {
            return self.clone();
        }
        let at = |x: isize, y: isize| -> u32 {
            u32::from(self.data[y.clamp(0, h as isize - 1) as usize * w + x.clamp(0, w as isize - 1) as usize])
        };
        let mut out = vec![0u8; w * h];
        for y in 0..h as isize {
            for x in 0..w as isize {
                let mut acc = 1u32 << 15;
                for (j, cy) in K.iter().enumerate() {
                    let mut row = 0u32;
                    for (i, cx) in K.iter().enumerate() {
                        row += cx * at(x + i as isize - 3, y + j as isize - 3);
                    }
                    acc += cy * row;
                }
                out[y as usize * w + x as usize] = (acc >> 16).min(255) as u8;
            }
        }
        Gray {
            width: w,
            height: h,
            data: out,
        }
    }
}

/// Extraction settings (ORB-SLAM's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbParams {
    /// Features wanted over all levels.
    pub features: usize,
    /// Pyramid scale between levels.
    pub scale: f64,
    /// Pyramid levels.
    pub levels: usize,
    /// FAST threshold.
    pub threshold: u8,
    /// FAST threshold where a grid cell finds nothing at `threshold`.
    pub min_threshold: u8,
    /// Grid cell side, px.
    pub cell: usize,
    /// Extract the pyramid levels on two threads (the output is the same).
    pub parallel: bool,
}

impl Default for OrbParams {
    fn default() -> Self {
        OrbParams {
            features: 1500,
            scale: 1.2,
            levels: 8,
            threshold: 20,
            min_threshold: 7,
            cell: 30,
            parallel: true,
        }
    }
}

/// A feature: position in the full-resolution image, pyramid level, angle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Feature {
    /// x, px (level 0).
    pub x: f64,
    /// y, px (level 0).
    pub y: f64,
    /// Pyramid level.
    pub level: usize,
    /// Orientation, rad.
    pub angle: f64,
    /// Corner strength.
    pub response: f64,
}

/// A 256-bit binary descriptor.
pub type Descriptor = [u32; 8];

/// Border kept free so that a rotated patch stays inside the image.
const EDGE: usize = 19;

const CIRCLE: [(isize, isize); 16] = [
    (0, -3),
    (1, -3),
    (2, -2),
    (3, -1),
    (3, 0),
    (3, 1),
    (2, 2),
    (1, 3),
    (0, 3),
    (-1, 3),
    (-2, 2),
    (-3, 1),
    (-3, 0),
    (-3, -1),
    (-2, -2),
    (-1, -3),
];

/// The circle's offsets in a row-major image of width `w`.
fn circle_offsets(w: usize) -> [isize; 16] {
    CIRCLE.map(|(dx, dy)| dy * w as isize + dx)
}

/// FAST-9 segment test at pixel index `i` (at least 3 px from every edge):
/// nine contiguous circle pixels all brighter than p + t or all darker than
/// p − t. Returns the score (sum of the exceedances) of a corner.
/// (The tests' reference: the production path is [`prefilter_row`] then
/// [`fast9_arc`].)
#[cfg(test)]
fn fast9(data: &[u8], i: usize, off: &[isize; 16], t8: u8) -> Option<f64> {
    let p = i32::from(data[i]);
    let t = i32::from(t8);
    let v = |k: usize| i32::from(data[(i as isize + off[k]) as usize]);
    // Quick rejection: any arc of nine holds one of two opposite circle
    // pixels, and two of the four compass pixels.
    let (hi, lo) = (p + t, p - t);
    let out = |q: i32| q > hi || q < lo;
    let (c0, c8) = (v(0), v(8));
    if !out(c0) && !out(c8) {
        return None;
    }
    let (c4, c12) = (v(4), v(12));
    if !out(c4) && !out(c12) {
        return None;
    }
    let c = [c0, c4, c8, c12];
    let bright = c.iter().filter(|&&q| q > hi).count();
    let dark = c.iter().filter(|&&q| q < lo).count();
    if bright < 2 && dark < 2 {
        return None;
    }
    let code = fast9_code(data, i, off, t8);
    (code != 0).then(|| f64::from(fast9_score(data, i, off, t8, code)))
}

/// The FAST-9 arc test of pixel `i` at threshold `t`: bit 0 set if nine
/// contiguous circle pixels are brighter than p + t, bit 1 if darker than
/// p − t (never both: two arcs of nine need eighteen pixels). Bounds in
/// 8-bit saturating arithmetic: p + t over 255 leaves nothing brighter,
/// p − t under 0 nothing darker, as in wider arithmetic. The scalar form of
/// [`fast_row`].
#[inline]
fn fast9_code(data: &[u8], i: usize, off: &[isize; 16], t: u8) -> u8 {
    let p8 = data[i];
    let (hi, lo) = (p8.saturating_add(t), p8.saturating_sub(t));
    let (mut bright_m, mut dark_m) = (0u32, 0u32);
    for (k, o) in off.iter().enumerate() {
        let q = data.get(i.wrapping_add_signed(*o)).copied().unwrap_or(p8);
        bright_m |= u32::from(q > hi) << k;
        dark_m |= u32::from(q < lo) << k;
    }
    // An arc of nine is a run of nine set bits in the mask doubled to 32
    // bits.
    let arc9 = |m: u32| -> u8 {
        let d = m | (m << 16);
        let a = d & (d >> 1);
        let a = a & (a >> 2);
        let a = a & (a >> 4);
        // a has bit i set where bits i..i+8 of d are (8 wide), then one more.
        u8::from((a & (d >> 8)) != 0)
    };
    arc9(bright_m) | (arc9(dark_m) << 1)
}

/// The score of a FAST corner whose [`fast9_code`] is `code`: the sum of
/// the exceedances, Σ max(0, q − p − t) for a bright corner (= q ⊖ (p + t),
/// saturating), Σ max(0, p − t − q) for a dark one.
#[inline]
fn fast9_score(data: &[u8], i: usize, off: &[isize; 16], t: u8, code: u8) -> u32 {
    let p8 = data[i];
    let (hi, lo) = (p8.saturating_add(t), p8.saturating_sub(t));
    let ring = off
        .iter()
        .map(|o| data.get(i.wrapping_add_signed(*o)).copied().unwrap_or(p8));
    if code & 1 != 0 {
        ring.map(|q| u32::from(q.saturating_sub(hi))).sum()
    } else {
        ring.map(|q| u32::from(lo.saturating_sub(q))).sum()
    }
}

/// Sixteen 8-bit lanes: plain arrays, which the compiler turns into vector
/// instructions.
type Lanes = [u8; 16];

#[inline(always)]
fn lanes(f: impl Fn(usize) -> u8) -> Lanes {
    let mut r = [0u8; 16];
    for (l, v) in r.iter_mut().enumerate() {
        *v = f(l);
    }
    r
}

/// [`fast9_code`] of the pixels `x0..x1` of row `y` (at least 3 px from
/// every edge) into `out[..x1 - x0]`, sixteen pixels at a time and without
/// branches: every circle pixel is compared once (bit 0 brighter, bit 1
/// darker), then runs of 2, 4, 8 and 9 are formed by and-ing codes along
/// the circle.
fn fast_row(img: &Gray, y: usize, x0: usize, x1: usize, t: u8, out: &mut [u8]) {
    let w = img.width;
    let n = x1 - x0;
    let out = &mut out[..n];
    if n < 16 {
        let off = circle_offsets(w);
        for (k, o) in out.iter_mut().enumerate() {
            *o = fast9_code(&img.data, y * w + x0 + k, &off, t);
        }
        return;
    }
    let ring: [&[u8]; 16] = std::array::from_fn(|k| {
        let (dx, dy) = CIRCLE[k];
        let start = ((y as isize + dy) * w as isize + x0 as isize + dx) as usize;
        &img.data[start..start + n]
    });
    let centre = &img.data[y * w + x0..y * w + x1];
    let load = |s: &[u8], j: usize| -> Lanes {
        let mut v = [0u8; 16];
        v.copy_from_slice(&s[j..j + 16]);
        v
    };
    let mut j = 0;
    loop {
        // The last block overlaps the one before rather than run past the
        // row.
        let at = j.min(n - 16);
        let p = load(centre, at);
        let hi = lanes(|l| p[l].saturating_add(t));
        let lo = lanes(|l| p[l].saturating_sub(t));
        // Brighter: q ⊖ hi > 0; darker: lo ⊖ q > 0 (saturating
        // differences, clamped to 1).
        let classify = |r: &[u8]| {
            let q = load(r, at);
            lanes(|l| q[l].saturating_sub(hi[l]).min(1) | (lo[l].saturating_sub(q[l]).min(1) << 1))
        };
        // First the four compass pixels: an arc of nine holds two
        // neighbouring ones; a block where no pixel has them has no corner.
        let (c0, c4, c8, c12) = (
            classify(ring[0]),
            classify(ring[4]),
            classify(ring[8]),
            classify(ring[12]),
        );
        let pairs = lanes(|l| (c0[l] & c4[l]) | (c4[l] & c8[l]) | (c8[l] & c12[l]) | (c12[l] & c0[l]));
        if u128::from_ne_bytes(pairs) == 0 {
            out[at..at + 16].fill(0);
            if at + 16 >= n {
                break;
            }
            j += 16;
            continue;
        }
        let mut code = [[0u8; 16]; 16];
        for (c, r) in code.iter_mut().zip(&ring) {
            *c = classify(r);
        }
        let mut run2 = [[0u8; 16]; 16];
        let mut run4 = [[0u8; 16]; 16];
        let mut run8 = [[0u8; 16]; 16];
        for k in 0..16 {
            run2[k] = lanes(|l| code[k][l] & code[(k + 1) % 16][l]);
        }
        for k in 0..16 {
            run4[k] = lanes(|l| run2[k][l] & run2[(k + 2) % 16][l]);
        }
        for k in 0..16 {
            run8[k] = lanes(|l| run4[k][l] & run4[(k + 4) % 16][l]);
        }
        let mut any = [0u8; 16];
        for k in 0..16 {
            any = lanes(|l| any[l] | (run8[k][l] & code[(k + 8) % 16][l]));
        }
        out[at..at + 16].copy_from_slice(&any);
        if at + 16 >= n {
            break;
        }
        j += 16;
    }
}

/// Half-widths of the circular patch's rows (ORB-SLAM's `umax`):
/// ⌊√(15² − dy²)⌋.
const SPAN: [usize; 16] = {
    let mut s = [0usize; 16];
    let mut dy = 0;
    while dy < 16 {
        // By integer search.
        let r2 = 15 * 15 - dy * dy;
        let mut v = 0usize;
        while (v + 1) * (v + 1) <= r2 {
            v += 1;
        }
        s[dy] = v;
        dy += 1;
    }
    s
};

/// Per patch row dy, over the 32 columns dx = −16 … 15: dx inside the
/// patch, 0 outside (`.0`), and 1 inside, 0 outside (`.1`).
const PATCH_WEIGHTS: ([[i16; 32]; 16], [[i16; 32]; 16]) = {
    let (mut wx, mut inside) = ([[0i16; 32]; 16], [[0i16; 32]; 16]);
    let mut dy = 0;
    while dy < 16 {
        let mut l = 0;
        while l < 32 {
            let dx = l as isize - 16;
            if dx.unsigned_abs() <= SPAN[dy] {
                wx[dy][l] = dx as i16;
                inside[dy][l] = 1;
            }
            l += 1;
        }
        dy += 1;
    }
    (wx, inside)
};

/// Orientation by the intensity centroid of the circular patch (radius 15
/// around a pixel at least 16 px from the left edge and 15 px from the
/// others): m10 = Σ dx·v, m01 = Σ dy·v, with rows ±dy taken in pairs, 32
/// columns at a time against the patch's weights.
fn angle(img: &Gray, x: usize, y: usize) -> f64 {
    let w = img.width;
    let d = &img.data;
    let row = |r: usize| -> [i16; 32] {
        let mut v = [0i16; 32];
        if let Some(s) = d.get(r * w + x - 16..r * w + x + 16) {
            for (o, &p) in v.iter_mut().zip(s) {
                *o = i16::from(p);
            }
        }
        v
    };
    let (wx, inside) = &PATCH_WEIGHTS;
    let centre = row(y);
    let mut m10: i32 = centre.iter().zip(&wx[0]).map(|(&v, &c)| i32::from(v * c)).sum();
    let mut m01: i32 = 0;
    for dy in 1..16 {
        let (a, b) = (row(y + dy), row(y - dy));
        let (mut s10, mut s01) = (0i32, 0i32);
        for l in 0..32 {
            s10 += i32::from(wx[dy][l]) * i32::from(a[l] + b[l]);
            s01 += i32::from(inside[dy][l] * (a[l] - b[l]));
        }
        m10 += s10;
        m01 += dy as i32 * s01;
    }
    f64::from(m01).atan2(f64::from(m10))
}

/// The 256 test pairs, drawn once from a seeded Gaussian.
fn pattern() -> &'static [[(f64, f64); 2]; 256] {
    static P: std::sync::OnceLock<[[(f64, f64); 2]; 256]> = std::sync::OnceLock::new();
    P.get_or_init(|| {
        // splitmix64: a fixed, portable sequence.
        let mut s: u64 = 0x0123_4567_89ab_cdef;
        let mut next = || {
            s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut gauss = || {
            let (u1, u2) = (next().max(1e-12), next());
            (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
        };
        let sigma = 31.0 / 5.0;
        let mut p = [[(0.0, 0.0); 2]; 256];
        for pair in p.iter_mut() {
            for pt in pair.iter_mut() {
                *pt = (
                    (gauss() * sigma).clamp(-13.0, 13.0),
                    (gauss() * sigma).clamp(-13.0, 13.0),
                );
            }
        }
        p
    })
}

/// Angle steps of the precomputed turned patterns: 1°, so that a test
/// point 13 px from the centre moves by at most 0.12 px against the exact
/// rotation (Rublee et al. used 12° steps; wide baselines want finer).
const ANGLE_BINS: usize = 360;

/// The test pattern turned by each of [`ANGLE_BINS`] angles, as rounded
/// (dx, dy) pixel offsets.
fn rotated_patterns() -> &'static [[[i8; 4]; 256]] {
    static P: std::sync::OnceLock<Vec<[[i8; 4]; 256]>> = std::sync::OnceLock::new();
    P.get_or_init(|| {
        (0..ANGLE_BINS)
            .map(|b| {
                let a = b as f64 * std::f64::consts::TAU / ANGLE_BINS as f64;
                let (s, c) = a.sin_cos();
                let mut out = [[0i8; 4]; 256];
                for (o, pair) in out.iter_mut().zip(pattern().iter()) {
                    for (k, &(px, py)) in pair.iter().enumerate() {
                        o[2 * k] = (c * px - s * py).round() as i8;
                        o[2 * k + 1] = (s * px + c * py).round() as i8;
                    }
                }
                out
            })
            .collect()
    })
}

fn describe(img: &Gray, x: usize, y: usize, a: f64) -> Descriptor {
    let bin = ((a.rem_euclid(std::f64::consts::TAU) / std::f64::consts::TAU * ANGLE_BINS as f64).round() as usize)
        % ANGLE_BINS;
    let w = img.width as isize;
    let centre = (y * img.width + x) as isize;
    let mut d = [0u32; 8];
    let pat = &rotated_patterns()[bin];
    for (word, tests) in d.iter_mut().zip(pat.chunks_exact(32)) {
        let mut bits = 0u32;
        for (j, o) in tests.iter().enumerate() {
            let v0 = img.data[(centre + isize::from(o[1]) * w + isize::from(o[0])) as usize];
            let v1 = img.data[(centre + isize::from(o[3]) * w + isize::from(o[2])) as usize];
            bits |= u32::from(v0 < v1) << j;
        }
        *word = bits;
    }
    d
}

/// Calls `f(k)` for each `k`, in increasing order, where `m[k] != 0`
/// (eight mask bytes at a time: most are empty), for masks of
/// [`fast9_code`]s.
#[inline]
fn for_each_set(m: &[u8], mut f: impl FnMut(usize)) {
    let lanes = u64::from_ne_bytes([3; 8]);
    let mut chunks = m.chunks_exact(8);
    let mut base = 0;
    let mut visit = |mut word: u64, base: usize| {
        // The lowest set bit names the byte; then that byte is cleared.
        while word != 0 {
            let byte = word.trailing_zeros() / 8;
            f(base + byte as usize);
            word &= !(0xff << (8 * byte));
        }
    };
    for c in &mut chunks {
        let mut b = [0u8; 8];
        b.copy_from_slice(c);
        visit(u64::from_le_bytes(b) & lanes, base);
        base += 8;
    }
    let mut b = [0u8; 8];
    b[..chunks.remainder().len()].copy_from_slice(chunks.remainder());
    visit(u64::from_le_bytes(b) & lanes, base);
}

/// The features of one pyramid level (`want` of them, at most).
fn level_features(lv: &Gray, level: usize, want: usize, p: &OrbParams) -> (Vec<Feature>, Vec<Descriptor>) {
    // Candidates as one integer each, in the order they are ranked: score
    // down, then row, then column (every key distinct, so an unstable sort
    // gives the one order). Scores are sums of at most 16 exceedances of 255:
    // they fit 16 bits.
    const POS: u32 = 24;
    const POS_MASK: u64 = (1 << POS) - 1;
    let key = |score: u32, x: usize, y: usize| -> u64 {
        ((u64::from(u16::MAX) - u64::from(score.min(u32::from(u16::MAX)))) << (2 * POS))
            | ((y as u64 & POS_MASK) << POS)
            | (x as u64 & POS_MASK)
    };
    let unkey = |k: u64| -> (u16, usize, usize) {
        (
            u16::MAX - (k >> (2 * POS)) as u16,
            (k & POS_MASK) as usize,
            ((k >> POS) & POS_MASK) as usize,
        )
    };
    // Corners at the threshold over the usable area, row by row; then, in
    // each grid cell without one, at the lower threshold.
    let (x0, x1, y0, y1) = (EDGE, lv.width - EDGE, EDGE, lv.height - EDGE);
    let off = circle_offsets(lv.width);
    let (mw, cell) = (x1 - x0, p.cell.max(1));
    let cols = mw.div_ceil(cell);
    let mut found = vec![0u32; cols * (y1 - y0).div_ceil(cell)];
    let mut cand: Vec<u64> = Vec::new();
    let mut row = vec![0u8; mw];
    for y in y0..y1 {
        fast_row(lv, y, x0, x1, p.threshold, &mut row);
        let in_row = &mut found[((y - y0) / cell) * cols..];
        for_each_set(&row, |k| {
            let score = fast9_score(&lv.data, y * lv.width + x0 + k, &off, p.threshold, row[k]);
            cand.push(key(score, x0 + k, y));
            in_row[k / cell] += 1;
        });
    }
    for (c, _) in found.iter().enumerate().filter(|(_, &n)| n == 0) {
        let (cx, cy) = (x0 + (c % cols) * cell, y0 + (c / cols) * cell);
        let (ex, ey) = ((cx + cell).min(x1), (cy + cell).min(y1));
        for y in cy..ey {
            let m = &mut row[..ex - cx];
            fast_row(lv, y, cx, ex, p.min_threshold, m);
            for_each_set(m, |k| {
                let score = fast9_score(&lv.data, y * lv.width + cx + k, &off, p.min_threshold, m[k]);
                cand.push(key(score, cx + k, y));
            });
        }
    }
    // 3 × 3 non-maximum suppression on the score.
    let mut score_map = vec![0u16; lv.width * lv.height];
    for &k in &cand {
        let (s, x, y) = unkey(k);
        score_map[y * lv.width + x] = s;
    }
    cand.retain(|&k| {
        let (s, x, y) = unkey(k);
        for dy in -1isize..=1 {
            for dx in -1isize..=1 {
                if dx == 0 && dy == 0 {
                    continue;
                }
                let q = score_map[(y as isize + dy) as usize * lv.width + (x as isize + dx) as usize];
                if q > s || (q == s && (dy < 0 || (dy == 0 && dx < 0))) {
                    return false;
                }
            }
        }
        true
    });
    // Spread: the best of each cell first, then the rest by score.
    cand.sort_unstable();
    let mut taken = vec![0usize; found.len()];
    let per_cell = (want / taken.len().max(1)).max(1);
    let mut chosen: Vec<(u16, usize, usize)> = Vec::with_capacity(want);
    let mut rest = Vec::new();
    for c in cand.into_iter().map(unkey) {
        let cell = ((c.2 - y0) / cell) * cols + (c.1 - x0) / cell;
        if taken[cell] < per_cell && chosen.len() < want {
            taken[cell] += 1;
            chosen.push(c);
        } else {
            rest.push(c);
        }
    }
    chosen.extend(rest.into_iter().take(want.saturating_sub(chosen.len())));
    let blurred = lv.blur();
    let s = p.scale.powi(level as i32);
    let mut feats = Vec::with_capacity(chosen.len());
    let mut descs = Vec::with_capacity(chosen.len());
    for (score, x, y) in chosen {
        let a = angle(lv, x, y);
        feats.push(Feature {
            x: x as f64 * s,
            y: y as f64 * s,
            level,
            angle: a,
            response: f64::from(score),
        });
        descs.push(describe(&blurred, x, y, a));
    }
    (feats, descs)
}

/// Extracts ORB features and descriptors from a grey image. The pyramid
/// levels are processed on two threads (the result does not depend on it).
pub fn extract(img: &Gray, p: &OrbParams) -> (Vec<Feature>, Vec<Descriptor>) {
    if img.width < 2 * EDGE + 1
        || img.height < 2 * EDGE + 1
        || img.data.len() != img.width * img.height
        || p.levels == 0
        || p.scale.is_nan()
        || p.scale <= 1.0
    {
        return (Vec::new(), Vec::new());
    }
    // Features per level: a geometric series in 1/scale² (ORB-SLAM).
    let f = 1.0 / (p.scale * p.scale);
    let first = p.features as f64 * (1.0 - f) / (1.0 - f.powi(p.levels as i32));
    // Level sizes; a level is resized from the one before (each step a
    // small scale change).
    let sizes: Vec<(usize, usize)> = (0..p.levels)
        .map(|l| {
            let s = p.scale.powi(l as i32);
            (
                (img.width as f64 / s).round() as usize,
                (img.height as f64 / s).round() as usize,
            )
        })
        .take_while(|&(w, h)| w > 2 * EDGE && h > 2 * EDGE)
        .collect();
    let want = |level: usize| (first * f.powi(level as i32)).round().max(1.0) as usize;
    // Two threads of about equal work: this one takes levels 0 and 1 (1.69
    // of level 0's area), the other builds the pyramid (handing level 1
    // over as soon as it is made) and takes levels 2 and below (1.40, plus
    // the resizing).
    let sizes = &sizes;
    let level1 = |img: &Gray| sizes.get(1).map(|&(w, h)| img.resize(w, h));
    let mut results: Vec<Option<(Vec<Feature>, Vec<Descriptor>)>> = vec![None; sizes.len()];
    if !p.parallel {
        results[0] = Some(level_features(img, 0, want(0), p));
    }
    std::thread::scope(|sc| {
        if !p.parallel {
            return;
        }
        let (tx, rx) = std::sync::mpsc::channel::<std::sync::Arc<Gray>>();
        let other = sc.spawn(move || {
            let mut out = Vec::new();
            let Some(l1) = level1(img) else { return out };
            let mut prev = std::sync::Arc::new(l1);
            // The receiver may be gone only if this thread's twin failed.
            let _ = tx.send(std::sync::Arc::clone(&prev));
            for (l, &(w, h)) in sizes.iter().enumerate().skip(2) {
                prev = std::sync::Arc::new(prev.resize(w, h));
                out.push((l, level_features(&prev, l, want(l), p)));
            }
            out
        });
        results[0] = Some(level_features(img, 0, want(0), p));
        if sizes.len() > 1 {
            // Level 1 from the other thread, or made here if it failed.
            let l1 = rx.recv().ok().or_else(|| level1(img).map(std::sync::Arc::new));
            if let Some(l1) = l1 {
                results[1] = Some(level_features(&l1, 1, want(1), p));
            }
        }
        if let Ok(v) = other.join() {
            for (l, r) in v {
                results[l] = Some(r);
            }
        }
    });
    if results.iter().skip(1).any(Option::is_none) {
        // Sequential extraction, or the other thread failed (it cannot on
        // valid input): the missing levels here, rather than lose them.
        if let Some(mut prev) = level1(img) {
            if results[1].is_none() {
                results[1] = Some(level_features(&prev, 1, want(1), p));
            }
            for (l, &(w, h)) in sizes.iter().enumerate().skip(2) {
                prev = prev.resize(w, h);
                if results[l].is_none() {
                    results[l] = Some(level_features(&prev, l, want(l), p));
                }
            }
        }
    }
    let mut feats = Vec::new();
    let mut descs = Vec::new();
    for r in results.into_iter().flatten() {
        feats.extend(r.0);
        descs.extend(r.1);
    }
    (feats, descs)
}

/// Hamming distance of two descriptors.
#[inline]
pub fn hamming(a: &Descriptor, b: &Descriptor) -> u32 {
    a.iter().zip(b).map(|(x, y)| (x ^ y).count_ones()).sum()
}

/// Mutual nearest neighbours by Hamming distance, with Lowe's ratio test and
/// an absolute cap: pairs (index in `a`, index in `b`).
pub fn match_descriptors(a: &[Descriptor], b: &[Descriptor], ratio: f64, max_distance: u32) -> Vec<(usize, usize)> {
    let best = |from: &[Descriptor], to: &[Descriptor]| -> Vec<Option<(usize, u32, u32)>> {
        from.iter()
            .map(|d| {
                let (mut b1, mut b2) = ((usize::MAX, u32::MAX), u32::MAX);
                for (j, e) in to.iter().enumerate() {
                    let h = hamming(d, e);
                    if h < b1.1 {
                        b2 = b1.1;
                        b1 = (j, h);
                    } else if h < b2 {
                        b2 = h;
                    }
                }
                (b1.0 != usize::MAX).then_some((b1.0, b1.1, b2))
            })
            .collect()
    };
    let ab = best(a, b);
    let ba = best(b, a);
    let mut out = Vec::new();
    for (i, m) in ab.iter().enumerate() {
        let Some((j, d1, d2)) = *m else { continue };
        let mutual = ba[j].is_some_and(|(k, _, _)| k == i);
        if mutual && d1 <= max_distance && (f64::from(d1) < ratio * f64::from(d2)) {
            out.push((i, j));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(w: usize, h: usize, seed: u64) -> Gray {
        let mut s = seed | 1;
        let data = (0..w * h)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                (s >> 56) as u8
            })
            .collect();
        Gray {
            width: w,
            height: h,
            data,
        }
    }

    #[test]
    fn fast_paths_equal_the_plain_definitions() {
        let img = noise(97, 61, 3);
        // The separable, vectorised blur against the 7 × 7 sum.
        assert_eq!(img.blur(), img.blur_scalar());
        // ... and on images of a few rows or columns (the ring of rows, the
        // edges).
        for (w, h) in [
            (7, 1),
            (7, 2),
            (8, 3),
            (9, 4),
            (20, 6),
            (21, 7),
            (30, 9),
            (6, 5),
            (1, 8),
        ] {
            let small = noise(w, h, (w * 31 + h) as u64);
            assert_eq!(small.blur(), small.blur_scalar(), "{w}x{h}");
        }
        // The paired-row angle against the plain sum over the disc.
        let plain = |x: usize, y: usize| {
            let (mut m01, mut m10) = (0i64, 0i64);
            for dy in -15isize..=15 {
                let span = ((225 - dy * dy) as f64).sqrt() as isize;
                for dx in -span..=span {
                    let v = i64::from(img.data[(y as isize + dy) as usize * img.width + (x as isize + dx) as usize]);
                    m10 += dx as i64 * v;
                    m01 += dy as i64 * v;
                }
            }
            (m01 as f64).atan2(m10 as f64)
        };
        for (x, y) in [(20, 20), (40, 30), (76, 40), (50, 45)] {
            assert_eq!(angle(&img, x, y), plain(x, y));
        }
        // The row-cached resize against the plain bilinear formula.
        for (w, h) in [(81, 51), (97, 61), (40, 70)] {
            let r = img.resize(w, h);
            let (sx, sy) = (img.width as f64 / w as f64, img.height as f64 / h as f64);
            for y in 0..h {
                for x in 0..w {
                    let fx = ((x as f64 + 0.5) * sx - 0.5).clamp(0.0, (img.width - 1) as f64);
                    let fy = ((y as f64 + 0.5) * sy - 0.5).clamp(0.0, (img.height - 1) as f64);
                    let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
                    let (x1, y1) = ((x0 + 1).min(img.width - 1), (y0 + 1).min(img.height - 1));
                    let tx = ((fx - x0 as f64) * 256.0).round() as u32;
                    let ty = ((fy - y0 as f64) * 256.0).round() as u32;
                    let px = |x: usize, y: usize| u32::from(img.data[y * img.width + x]);
                    let top = px(x0, y0) * (256 - tx) + px(x1, y0) * tx;
                    let bottom = px(x0, y1) * (256 - tx) + px(x1, y1) * tx;
                    let want = ((top * (256 - ty) + bottom * ty + (1 << 15)) >> 16) as u8;
                    assert_eq!(r.data[y * w + x], want, "{w}x{h} at ({x}, {y})");
                }
            }
        }
        // FAST by bit masks against the plain run count, on every pixel.
        let plain_fast = |i: usize, t: i32| -> Option<f64> {
            let off = circle_offsets(img.width);
            let p = i32::from(img.data[i]);
            let ring: Vec<i32> = off
                .iter()
                .map(|o| i32::from(img.data[(i as isize + o) as usize]))
                .collect();
            for sign in [1, -1] {
                let mut run = 0;
                for k in 0..25 {
                    if (ring[k % 16] - p) * sign > t {
                        run += 1;
                        if run >= 9 {
                            return Some(f64::from(
                                ring.iter().map(|&q| ((q - p) * sign - t).max(0)).sum::<i32>(),
                            ));
                        }
                    } else {
                        run = 0;
                    }
                }
            }
            None
        };
        let offs = circle_offsets(img.width);
        let mut corners = 0;
        for y in 3..img.height - 3 {
            for x in 3..img.width - 3 {
                let i = y * img.width + x;
                for t in [7u8, 20] {
                    let f = fast9(&img.data, i, &offs, t);
                    assert_eq!(f, plain_fast(i, i32::from(t)), "({x}, {y}) at {t}");
                    corners += usize::from(f.is_some());
                }
            }
        }
        assert!(corners > 100);
        // One thread or two: the same features.
        let big = noise(300, 200, 9);
        let par = extract(&big, &OrbParams::default());
        let seq = extract(
            &big,
            &OrbParams {
                parallel: false,
                ..OrbParams::default()
            },
        );
        assert!(!par.0.is_empty() && par == seq);
        // The sixteen-lane row test equals the scalar one on every pixel
        // (and on rows narrower than sixteen).
        let mut m = vec![0u8; img.width - 6];
        for y in 3..img.height - 3 {
            for t in [20u8, 7] {
                for (xa, xb) in [(3, img.width - 3), (5, 17), (40, 50)] {
                    fast_row(&img, y, xa, xb, t, &mut m);
                    for x in xa..xb {
                        assert_eq!(
                            m[x - xa],
                            fast9_code(&img.data, y * img.width + x, &offs, t),
                            "({x}, {y}) at {t}"
                        );
                    }
                }
            }
        }
    }
}
