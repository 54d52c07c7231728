//! ORB features (Rublee et al. 2011) as ORB-SLAM extracts them: FAST-9
//! corners on an image pyramid (scale 1.2, 8 levels), spread over the image by
//! a grid with a lower threshold where a cell has none, oriented by the
//! intensity centroid, described by 256 steered binary tests on a smoothed
//! image; and Hamming matching with a ratio test.
//!
//! The test pattern is drawn from an isotropic Gaussian (BRIEF's G II, σ = S/5
//! for the 31-pixel patch) with a fixed seed, not OpenCV's learned table.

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

    #[inline]
    fn at(&self, x: usize, y: usize) -> u8 {
        self.data[y * self.width + x]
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
        // Source columns and weights, once per output column.
        let cols: Vec<(usize, usize, u32)> = (0..w)
            .map(|x| {
                let fx = ((x as f64 + 0.5) * sx - 0.5).clamp(0.0, (self.width - 1) as f64);
                let x0 = fx.floor() as usize;
                (
                    x0,
                    (x0 + 1).min(self.width - 1),
                    ((fx - x0 as f64) * 256.0).round() as u32,
                )
            })
            .collect();
        for y in 0..h {
            let fy = ((y as f64 + 0.5) * sy - 0.5).clamp(0.0, (self.height - 1) as f64);
            let y0 = fy.floor() as usize;
            let y1 = (y0 + 1).min(self.height - 1);
            let ty = ((fy - y0 as f64) * 256.0).round() as u32;
            let (r0, r1) = (
                &self.data[y0 * self.width..(y0 + 1) * self.width],
                &self.data[y1 * self.width..(y1 + 1) * self.width],
            );
            for (o, &(x0, x1, tx)) in out[y * w..(y + 1) * w].iter_mut().zip(&cols) {
                let top = u32::from(r0[x0]) * (256 - tx) + u32::from(r0[x1]) * tx;
                let bottom = u32::from(r1[x0]) * (256 - tx) + u32::from(r1[x1]) * tx;
                *o = ((top * (256 - ty) + bottom * ty + (1 << 15)) >> 16) as u8;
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
        const K: [u32; 7] = [18, 34, 49, 54, 49, 34, 18];
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 {
            return self.clone();
        }
        let clampx = |x: isize| x.clamp(0, w as isize - 1) as usize;
        let mut tmp = vec![0u32; w * h];
        for y in 0..h {
            let row = &self.data[y * w..(y + 1) * w];
            let t = &mut tmp[y * w..(y + 1) * w];
            for x in 0..w {
                let mut acc = 0u32;
                if x >= 3 && x + 3 < w {
                    for (k, c) in K.iter().enumerate() {
                        acc += c * u32::from(row[x + k - 3]);
                    }
                } else {
                    for (k, c) in K.iter().enumerate() {
                        acc += c * u32::from(row[clampx(x as isize + k as isize - 3)]);
                    }
                }
                t[x] = acc;
            }
        }
        let mut out = vec![0u8; w * h];
        for y in 0..h {
            let ys: [usize; 7] =
                std::array::from_fn(|k| (y as isize + k as isize - 3).clamp(0, h as isize - 1) as usize);
            let o = &mut out[y * w..(y + 1) * w];
            for (x, ox) in o.iter_mut().enumerate() {
                let mut acc = 0u32;
                for (k, c) in K.iter().enumerate() {
                    acc += c * tmp[ys[k] * w + x];
                }
                *ox = ((acc + (1 << 15)) >> 16).min(255) as u8;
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

/// Half the descriptor patch (31 × 31).
const HALF_PATCH: isize = 15;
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
#[inline]
fn fast9(data: &[u8], i: usize, off: &[isize; 16], t: u8) -> Option<f64> {
    let p = i32::from(data[i]);
    let t = i32::from(t);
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
    let mut ring = [0i32; 16];
    for (k, r) in ring.iter_mut().enumerate() {
        *r = v(k);
    }
    for sign in [1, -1] {
        let mut run = 0;
        for k in 0..25 {
            let q = ring[k % 16];
            let pass = if sign == 1 { q > p + t } else { q < p - t };
            if pass {
                run += 1;
                if run >= 9 {
                    let score: i32 = ring.iter().map(|&q| ((q - p) * sign - t).max(0)).sum();
                    return Some(f64::from(score));
                }
            } else {
                run = 0;
            }
        }
    }
    None
}

/// Orientation by the intensity centroid of the circular patch.
fn angle(img: &Gray, x: usize, y: usize) -> f64 {
    let (mut m01, mut m10) = (0i64, 0i64);
    for dy in -HALF_PATCH..=HALF_PATCH {
        let span = ((HALF_PATCH * HALF_PATCH - dy * dy) as f64).sqrt() as isize;
        for dx in -span..=span {
            let v = i64::from(img.at((x as isize + dx) as usize, (y as isize + dy) as usize));
            m10 += dx as i64 * v;
            m01 += dy as i64 * v;
        }
    }
    (m01 as f64).atan2(m10 as f64)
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
    for (i, o) in rotated_patterns()[bin].iter().enumerate() {
        let v0 = img.data[(centre + isize::from(o[1]) * w + isize::from(o[0])) as usize];
        let v1 = img.data[(centre + isize::from(o[3]) * w + isize::from(o[2])) as usize];
        if v0 < v1 {
            d[i / 32] |= 1 << (i % 32);
        }
    }
    d
}

/// The features of one pyramid level (`want` of them, at most).
fn level_features(lv: &Gray, level: usize, want: usize, p: &OrbParams) -> (Vec<Feature>, Vec<Descriptor>) {
    // Corner scores over the usable area, cell by cell.
    let (x0, x1, y0, y1) = (EDGE, lv.width - EDGE, EDGE, lv.height - EDGE);
    let mut cand: Vec<(f64, usize, usize)> = Vec::new();
    let off = circle_offsets(lv.width);
    let mut cy = y0;
    while cy < y1 {
        let mut cx = x0;
        while cx < x1 {
            let (ex, ey) = ((cx + p.cell).min(x1), (cy + p.cell).min(y1));
            for t in [p.threshold, p.min_threshold] {
                let before = cand.len();
                for y in cy..ey {
                    for x in cx..ex {
                        if let Some(score) = fast9(&lv.data, y * lv.width + x, &off, t) {
                            cand.push((score, x, y));
                        }
                    }
                }
                if cand.len() > before {
                    break;
                }
            }
            cx += p.cell;
        }
        cy += p.cell;
    }
    // 3 × 3 non-maximum suppression on the score (scores are sums of at
    // most 16 exceedances of 255: they fit 16 bits).
    let mut score_map = vec![0u16; lv.width * lv.height];
    for &(s, x, y) in &cand {
        score_map[y * lv.width + x] = s as u16;
    }
    cand.retain(|&(s, x, y)| {
        let s = s as u16;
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
    cand.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.2.cmp(&b.2)).then(a.1.cmp(&b.1)));
    let cols = (x1 - x0).div_ceil(p.cell);
    let mut taken = vec![0usize; cols * (y1 - y0).div_ceil(p.cell)];
    let per_cell = (want / taken.len().max(1)).max(1);
    let mut chosen: Vec<(f64, usize, usize)> = Vec::with_capacity(want);
    let mut rest = Vec::new();
    for c in cand {
        let cell = ((c.2 - y0) / p.cell) * cols + (c.1 - x0) / p.cell;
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
            response: score,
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
    let mut pyramid: Vec<Gray> = Vec::with_capacity(p.levels);
    for level in 0..p.levels {
        if level == 0 {
            pyramid.push(img.clone());
            continue;
        }
        let s = p.scale.powi(level as i32);
        let (w, h) = (
            (img.width as f64 / s).round() as usize,
            (img.height as f64 / s).round() as usize,
        );
        if w < 2 * EDGE + 1 || h < 2 * EDGE + 1 {
            break;
        }
        // From the previous level: each step is a small scale change.
        let next = pyramid[level - 1].resize(w, h);
        pyramid.push(next);
    }
    let want = |level: usize| (first * f.powi(level as i32)).round().max(1.0) as usize;
    // Two groups of levels of about equal area: level 0 with levels 3 and
    // 4 (1 + 0.33 + 0.23 of level 0's area), and the others.
    let (mine, theirs): (Vec<usize>, Vec<usize>) = (0..pyramid.len()).partition(|&l| l == 0 || l == 3 || l == 4);
    let mut results: Vec<Option<(Vec<Feature>, Vec<Descriptor>)>> = vec![None; pyramid.len()];
    std::thread::scope(|sc| {
        let pyr = &pyramid;
        let other = sc.spawn(move || {
            theirs
                .iter()
                .map(|&l| (l, level_features(&pyr[l], l, want(l), p)))
                .collect::<Vec<_>>()
        });
        for &l in &mine {
            results[l] = Some(level_features(&pyramid[l], l, want(l), p));
        }
        match other.join() {
            Ok(v) => {
                for (l, r) in v {
                    results[l] = Some(r);
                }
            }
            Err(_) => {
                // Levels whose thread failed are recomputed below.
            }
        }
    });
    let mut feats = Vec::new();
    let mut descs = Vec::new();
    for (l, r) in results.into_iter().enumerate() {
        let (fl, dl) = r.unwrap_or_else(|| level_features(&pyramid[l], l, want(l), p));
        feats.extend(fl);
        descs.extend(dl);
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
