//! Window detection with a YOLO network run from Rust: letterbox (grey 114
//! padding, as ultralytics exports expect), the network on an NCHW RGB input
//! in 0…1, decoding of the YOLOv5 or YOLOv8 output layout (told apart by the
//! output's shape), per-class NMS, and boxes in the original image's pixels.
//! Any ONNX export with one `[1, 3, S, S]` input and one `[1, A, B]` output
//! works: YOLOv5/v7, YOLOv8/v11, and YOLOv3-tiny exported by ultralytics.
//! A model exported with a free input height and width (the built-in one;
//! ultralytics' `dynamic=True`) is run at the input of its pixel budget that
//! shows each image largest ([`Letterbox::fit`]): a 16:9 frame fills a wide
//! input instead of a square one half padding.

use image::RgbImage;

use crate::detect::{decode, nms, Candidate, Layout, Letterbox};
use crate::infer::{Backend, InferError};

/// A failure of the window detector.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct DetectError(pub String);

impl From<InferError> for DetectError {
    fn from(e: InferError) -> Self {
        DetectError(e.0)
    }
}

/// One window found: corners in image pixels and the detector's score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    /// Left, px.
    pub x1: f64,
    /// Top, px.
    pub y1: f64,
    /// Right, px.
    pub x2: f64,
    /// Bottom, px.
    pub y2: f64,
    /// Score (0…1).
    pub score: f64,
    /// The model's class.
    pub class: usize,
}

/// The built-in model: ONNX, input 1×3×H×W with H and W free (multiples of
/// 32), output 1×5×(H/8·W/8) (YOLOv8 layout, one class). Run within the
/// pixels of a [`BUILTIN_SIDE`]² input.
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../weights/windows.onnx");

/// The built-in model's pixel budget is this side squared: 416 × 224 for an
/// 856 × 480 frame. The model was trained at [`BUILTIN_TRAIN_SIDE`]; the
/// budget was chosen on the held-out photos of its three sources, as the
/// smallest side at which all three pass their bars, and it costs 1.10–1.14×
/// the training side's frame (README, "The input side").
pub const BUILTIN_SIDE: usize = 320;

/// The square side the built-in model was trained at (`tools/train_windows.py
/// --size`); its budget until stop 38.
pub const BUILTIN_TRAIN_SIDE: usize = 288;

/// The stride the sides of a free-size input are multiples of (the
/// network's coarsest).
pub const FREE_STRIDE: u32 = 32;

/// The largest [`DetectOptions::input_side`] taken.
pub const MAX_INPUT_SIDE: u32 = 2048;

/// The smallest score kept from the built-in model unless told otherwise
/// (`detect`, `perceive`, the pipeline and `simulate --pixels` alike): its
/// precision/recall trade-off on the held-out photos (README, "Windows from
/// images"). A model you bring keeps [`DetectOptions::default`]'s 0.25.
pub const BUILTIN_MIN_SCORE: f64 = 0.5;

/// Settings of the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectOptions {
    /// The model's classes that are windows.
    pub classes: Vec<usize>,
    /// Detections scoring below are dropped.
    pub min_score: f64,
    /// Boxes of one class overlapping more are suppressed.
    pub nms_iou: f64,
    /// The output layout; `None` tells it from the output's shape.
    pub layout: Option<Layout>,
    /// Besides the whole image, look at an N × N grid of tiles overlapping
    /// by half (each 2/(N+1) of the image's side), so that small windows are
    /// seen larger; 1 looks at the whole image only. Costs 1 + N² passes;
    /// taken as at most [`MAX_TILES`].
    pub tiles: u32,
    /// Run a free-size model within the pixels of a side × side input
    /// instead of its own budget (the built-in model's [`BUILTIN_SIDE`]):
    /// larger sees small windows larger, at a cost that grows with the
    /// area. A positive multiple of [`FREE_STRIDE`] up to
    /// [`MAX_INPUT_SIDE`]; a model of one fixed input size refuses it.
    pub input_side: Option<u32>,
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions {
            classes: vec![0],
            min_score: 0.25,
            nms_iou: 0.45,
            layout: None,
            tiles: 1,
            input_side: None,
        }
    }
}

impl DetectOptions {
    /// The defaults for the built-in model: [`BUILTIN_MIN_SCORE`].
    pub fn builtin() -> Self {
        DetectOptions {
            min_score: BUILTIN_MIN_SCORE,
            ..DetectOptions::default()
        }
    }

    /// The defaults for the built-in model or for a model you bring.
    pub fn for_model(builtin: bool) -> Self {
        if builtin {
            DetectOptions::builtin()
        } else {
            DetectOptions::default()
        }
    }
}

/// The output layout from the output's shape `[1, A, B]`: YOLOv8 puts the
/// few attributes first (`4 + classes` rows, thousands of columns), YOLOv5
/// the many boxes first.
pub fn guess_layout(shape: &[usize]) -> Option<Layout> {
    let (a, b) = match shape {
        [1, a, b] | [a, b] => (*a, *b),
        _ => return None,
    };
    Some(if a < b { Layout::V8 } else { Layout::V5 })
}

/// A YOLO window detector over a loaded model.
pub struct WindowDetector {
    model: Box<dyn Backend>,
    /// The input's side; for a free-size model, the side of its budget.
    size: u32,
    free: bool,
    /// Settings.
    pub options: DetectOptions,
    input: Vec<f32>,
    columns: Vec<ColumnTaps>,
    outputs: Vec<Vec<f32>>,
    out_shape: Vec<usize>,
}

impl WindowDetector {
    /// A detector over a model taking `[1, 3, S, S]`, or `[1, 3, H, W]`
    /// with H and W free (then run within the pixels of its current
    /// square input, [`Backend::free_size`]).
    pub fn new(mut model: Box<dyn Backend>, options: DetectOptions) -> Result<Self, DetectError> {
        let s = model.input_shape().to_vec();
        let free = model.free_size();
        let mut size = match s[..] {
            [1, 3, h, w] if h == w && h > 0 => u32::try_from(h).map_err(|_| DetectError(format!("input {s:?}")))?,
            _ => {
                return Err(DetectError(format!(
                    "the model takes {s:?}; a YOLO detector takes one [1, 3, S, S] image"
                )))
            }
        };
        if let Some(side) = options.input_side {
            if !free {
                return Err(DetectError(format!(
                    "input side {side} asked for, but the model's input is fixed at {size} × {size} (an input side needs a model exported with a free height and width)"
                )));
            }
            if side == 0 || side % FREE_STRIDE != 0 || side > MAX_INPUT_SIDE {
                return Err(DetectError(format!(
                    "input side {side}: expected a multiple of {FREE_STRIDE} from {FREE_STRIDE} to {MAX_INPUT_SIDE}"
                )));
            }
            size = side;
        }
        let out_shape = match model.output_shape(0) {
            Some(o) => o,
            None => {
                // A runtime that learns a free output's shape by running.
                let mut outputs = Vec::new();
                model.run(&vec![0.0; s.iter().product()], &mut outputs)?;
                model
                    .output_shape(0)
                    .ok_or_else(|| DetectError("the model's output shape is unknown".into()))?
            }
        };
        let layout = options.layout.or_else(|| guess_layout(&out_shape)).ok_or_else(|| {
            DetectError(format!(
                "the model's output {out_shape:?} is not a YOLO [1, A, B] output"
            ))
        })?;
        let attrs = match layout {
            Layout::V5 => out_shape.last().copied().unwrap_or(0).saturating_sub(5),
            Layout::V8 => out_shape
                .get(out_shape.len().saturating_sub(2))
                .copied()
                .unwrap_or(0)
                .saturating_sub(4),
        };
        if attrs == 0 {
            return Err(DetectError(format!(
                "the model's output {out_shape:?} has no class scores"
            )));
        }
        if let Some(c) = options.classes.iter().find(|&&c| c >= attrs) {
            return Err(DetectError(format!(
                "window class {c} asked for, but the model has {attrs} classes"
            )));
        }
        Ok(WindowDetector {
            model,
            size,
            free,
            options: DetectOptions {
                layout: Some(layout),
                ..options
            },
            input: Vec::new(),
            columns: Vec::new(),
            outputs: Vec::new(),
            out_shape,
        })
    }

    /// deixis's own window detector (trained by `tools/train_windows.py`,
    /// weights in `crates/deixis-vision/weights/`, built into the binary):
    /// one class, window.
    pub fn builtin(options: DetectOptions) -> Result<Self, DetectError> {
        let m = crate::infer::Tract::from_onnx_bytes_sized(BUILTIN_MODEL, [1, 3, BUILTIN_SIDE, BUILTIN_SIDE])?;
        Self::new(Box::new(m), options)
    }

    /// The built-in detector on the given runtime: tract, or ONNX Runtime
    /// (cargo feature `ort`; its library from
    /// [`crate::infer::ort_library`]`(model_dir)`), one intra-op thread,
    /// since it runs beside the pose and the SLAM.
    pub fn builtin_on(
        runtime: crate::infer::Runtime,
        model_dir: &std::path::Path,
        options: DetectOptions,
    ) -> Result<Self, DetectError> {
        match runtime {
            crate::infer::Runtime::Tract => Self::builtin(options),
            #[cfg(feature = "ort")]
            crate::infer::Runtime::Ort => {
                let m = crate::infer::Ort::from_onnx_bytes_sized(
                    &crate::infer::ort_library(model_dir),
                    BUILTIN_MODEL,
                    1,
                    [1, 3, BUILTIN_SIDE, BUILTIN_SIDE],
                )?;
                Self::new(Box::new(m), options)
            }
            #[cfg(not(feature = "ort"))]
            crate::infer::Runtime::Ort => {
                let _ = model_dir;
                Err(DetectError(
                    "this deixis was built without the `ort` feature: rebuild with `--features ort`, or use --backend tract".into(),
                ))
            }
        }
    }

    /// Loads an ONNX model file with tract.
    pub fn load_onnx(path: &std::path::Path, options: DetectOptions) -> Result<Self, DetectError> {
        let m = crate::infer::Tract::load_onnx(path)?;
        Self::new(Box::new(m), options).map_err(|e| DetectError(format!("{}: {}", path.display(), e.0)))
    }

    /// The network's input side; for a free-size model, the side of the
    /// square whose pixels each input keeps within.
    pub fn input_size(&self) -> u32 {
        self.size
    }

    /// The network's input (width, height) for a `width` × `height` image
    /// or region: the square, or for a free-size model [`Letterbox::fit`].
    pub fn input_for(&self, width: u32, height: u32) -> (u32, u32) {
        if self.free {
            Letterbox::fit(width, height, u64::from(self.size) * u64::from(self.size), FREE_STRIDE)
        } else {
            (self.size, self.size)
        }
    }

    /// The windows of one image, best first.
    pub fn detect(&mut self, img: &RgbImage) -> Result<Vec<Window>, DetectError> {
        if img.width() == 0 || img.height() == 0 {
            return Ok(Vec::new());
        }
        let whole = Region::whole(img);
        let n = self.options.tiles.clamp(1, MAX_TILES);
        let mut c = self.candidates(img, whole)?;
        if n > 1 {
            for k in 0..n * n {
                let r = whole.tile(n, k % n, k / n);
                let inner = self.candidates(img, r)?;
                c.extend(inner.into_iter().filter(|k| !r.cuts(&k.b, whole)));
            }
        }
        let kept = nms(c, self.options.nms_iou);
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        Ok(kept
            .iter()
            .filter_map(|k: &Candidate| {
                let [x1, y1, x2, y2] = k.b;
                let (x1, y1, x2, y2) = (x1.clamp(0.0, w), y1.clamp(0.0, h), x2.clamp(0.0, w), y2.clamp(0.0, h));
                (x2 > x1 && y2 > y1).then_some(Window {
                    x1,
                    y1,
                    x2,
                    y2,
                    score: k.score.min(1.0),
                    class: k.class,
                })
            })
            .collect())
    }

    /// The network's candidates on region `r` of `img`, in image pixels,
    /// before suppression.
    fn candidates(&mut self, img: &RgbImage, r: Region) -> Result<Vec<Candidate>, DetectError> {
        let (iw, ih) = self.input_for(r.w, r.h);
        let shape = [1, 3, ih as usize, iw as usize];
        // A free-size model's output changes with its input (a video keeps one).
        let reshaped = self.free && self.model.input_shape() != shape;
        if reshaped {
            self.model.set_input_shape(&shape)?;
        }
        let lb = Letterbox::rect(r.w, r.h, iw, ih);
        letterbox_region_with(img, r, &lb, &mut self.input, &mut self.columns);
        self.model.run(&self.input, &mut self.outputs)?;
        if reshaped {
            self.out_shape = self
                .model
                .output_shape(0)
                .ok_or_else(|| DetectError("the model's output shape is unknown".into()))?;
        }
        let out = self
            .outputs
            .first()
            .ok_or_else(|| DetectError("the model gave no output".into()))?;
        let layout = self.options.layout.unwrap_or(Layout::V5);
        let mut c = decode(
            out,
            &self.out_shape,
            layout,
            &self.options.classes,
            self.options.min_score,
        )
        .map_err(DetectError)?;
        let (ox, oy) = (f64::from(r.x), f64::from(r.y));
        for k in &mut c {
            let (x1, y1) = lb.to_image(k.b[0], k.b[1]);
            let (x2, y2) = lb.to_image(k.b[2], k.b[3]);
            k.b = [x1 + ox, y1 + oy, x2 + ox, y2 + oy];
        }
        Ok(c)
    }
}

/// The most tiles a side ([`DetectOptions::tiles`]).
pub const MAX_TILES: u32 = 4;

/// A rectangle of an image, px.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Region {
    /// Left.
    pub x: u32,
    /// Top.
    pub y: u32,
    /// Width (≥ 1).
    pub w: u32,
    /// Height (≥ 1).
    pub h: u32,
}

impl Region {
    /// The whole of `img`.
    pub fn whole(img: &RgbImage) -> Region {
        Region {
            x: 0,
            y: 0,
            w: img.width().max(1),
            h: img.height().max(1),
        }
    }

    /// Tile (`i`, `j`) of an `n` × `n` grid overlapping by half: each tile
    /// 2/(n+1) of the side, one every 1/(n+1).
    pub fn tile(self, n: u32, i: u32, j: u32) -> Region {
        let n = n.max(1);
        let part = |len: u32, k: u32| {
            let (len, k, n) = (u64::from(len), u64::from(k.min(n - 1)), u64::from(n));
            let start = len * k / (n + 1);
            let end = (len * (k + 2) / (n + 1)).min(len);
            (start as u32, ((end - start) as u32).max(1))
        };
        let (x, w) = part(self.w, i);
        let (y, h) = part(self.h, j);
        Region {
            x: self.x + x,
            y: self.y + y,
            w,
            h,
        }
    }

    /// Whether box `b` (image px) touches an edge of this region that is
    /// not an edge of `outer`: a window cut by the tile, seen whole in
    /// another pass.
    fn cuts(&self, b: &[f64; 4], outer: Region) -> bool {
        const MARGIN: f64 = 2.0;
        let (x0, y0) = (f64::from(self.x), f64::from(self.y));
        let (x1, y1) = (x0 + f64::from(self.w), y0 + f64::from(self.h));
        (self.x > outer.x && b[0] <= x0 + MARGIN)
            || (self.y > outer.y && b[1] <= y0 + MARGIN)
            || (self.x + self.w < outer.x + outer.w && b[2] >= x1 - MARGIN)
            || (self.y + self.h < outer.y + outer.h && b[3] >= y1 - MARGIN)
    }
}

/// The two source pixels and the weight of the second for input pixel `i`
/// along an axis of `n` pixels (pixel centres aligned); `None` in the padding.
fn taps(i: usize, pad: f64, scale: f64, n: usize) -> Option<(usize, usize, f32)> {
    let t = (i as f64 + 0.5 - pad) / scale - 0.5;
    if t < -0.5 || t > n as f64 - 0.5 {
        return None;
    }
    let t = t.clamp(0.0, (n - 1) as f64);
    let i0 = t.floor() as usize;
    Some((i0, (i0 + 1).min(n - 1), (t - t.floor()) as f32))
}

/// The letterboxed image as an NCHW RGB tensor in 0…1, grey (114) padding,
/// bilinear resampling (pixel centres aligned).
pub fn letterbox_nchw(img: &RgbImage, lb: &Letterbox, out: &mut Vec<f32>) {
    letterbox_region_nchw(img, Region::whole(img), lb, out);
}

/// As [`letterbox_nchw`], of region `r` of `img` (`lb` made for its size).
pub fn letterbox_region_nchw(img: &RgbImage, r: Region, lb: &Letterbox, out: &mut Vec<f32>) {
    letterbox_region_with(img, r, lb, out, &mut Vec::new());
}

/// A column's two source pixels (byte offsets in a row) and the weight of
/// the second; `None` in the padding.
type ColumnTaps = Option<(usize, usize, f32)>;

/// [`letterbox_region_nchw`] with the columns' taps in `cols`, a buffer kept
/// between frames (computed once a call, not once a row).
fn letterbox_region_with(img: &RgbImage, r: Region, lb: &Letterbox, out: &mut Vec<f32>, cols: &mut Vec<ColumnTaps>) {
    let (sw, sh) = (lb.width as usize, lb.height as usize);
    out.clear();
    out.resize(3 * sw * sh, 114.0 / 255.0);
    let iw = img.width() as usize;
    let (rx, ry) = (r.x as usize, r.y as usize);
    // The region, clipped to the image.
    let rw = (r.w as usize).min(iw.saturating_sub(rx));
    let rh = (r.h as usize).min((img.height() as usize).saturating_sub(ry));
    if rw == 0 || rh == 0 {
        return;
    }
    cols.clear();
    cols.extend(
        (0..sw).map(|x| taps(x, lb.pad_x, lb.scale, rw).map(|(x0, x1, fx)| ((x0 + rx) * 3, (x1 + rx) * 3, fx))),
    );
    let raw = img.as_raw();
    let plane = sw * sh;
    for y in 0..sh {
        let Some((y0, y1, fy)) = taps(y, lb.pad_y, lb.scale, rh) else {
            continue;
        };
        let row0 = &raw[(y0 + ry) * iw * 3..(y0 + ry + 1) * iw * 3];
        let row1 = &raw[(y1 + ry) * iw * 3..(y1 + ry + 1) * iw * 3];
        for (x, t) in cols.iter().enumerate() {
            let Some((a, b, fx)) = *t else {
                continue;
            };
            for c in 0..3 {
                let top = f32::from(row0[a + c]) * (1.0 - fx) + f32::from(row0[b + c]) * fx;
                let bottom = f32::from(row1[a + c]) * (1.0 - fx) + f32::from(row1[b + c]) * fx;
                out[c * plane + y * sw + x] = (top * (1.0 - fy) + bottom * fy) / 255.0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn whole(w: u32, h: u32) -> Region {
        Region { x: 0, y: 0, w, h }
    }

    #[test]
    fn tiles_overlap_by_half_and_hold_every_small_window_whole() {
        for (w, h) in [(856, 480), (1000, 1333), (7, 5)] {
            for n in 2..=MAX_TILES {
                let r = whole(w, h);
                let tiles: Vec<Region> = (0..n * n).map(|k| r.tile(n, k % n, k / n)).collect();
                for t in &tiles {
                    assert!(t.x + t.w <= w && t.y + t.h <= h, "{t:?} in {w}x{h}");
                    assert!(t.w >= 1 && t.h >= 1);
                }
                // Every box no larger than half a tile, anywhere, lies whole
                // inside a tile and away from its cut edges.
                let (bw, bh) = (
                    f64::from(w) / f64::from(n + 1) - 5.0,
                    f64::from(h) / f64::from(n + 1) - 5.0,
                );
                if bw < 1.0 || bh < 1.0 {
                    continue;
                }
                for i in 0..20 {
                    for j in 0..20 {
                        let x = (f64::from(w) - bw) * f64::from(i) / 19.0;
                        let y = (f64::from(h) - bh) * f64::from(j) / 19.0;
                        let b = [x, y, x + bw, y + bh];
                        assert!(
                            tiles.iter().any(|t| {
                                let inside = b[0] >= f64::from(t.x)
                                    && b[1] >= f64::from(t.y)
                                    && b[2] <= f64::from(t.x + t.w)
                                    && b[3] <= f64::from(t.y + t.h);
                                inside && !t.cuts(&b, r)
                            }),
                            "{b:?} in {w}x{h}, {n} tiles"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_box_on_a_tile_edge_is_cut_unless_the_edge_is_the_image_s() {
        let r = whole(900, 600);
        let t = r.tile(2, 1, 0); // the top right tile: x 300..900, y 0..400
        assert_eq!(
            t,
            Region {
                x: 300,
                y: 0,
                w: 600,
                h: 400
            }
        );
        assert!(
            t.cuts(&[300.0, 100.0, 340.0, 140.0], r),
            "on the left edge, inside the image"
        );
        assert!(t.cuts(&[500.0, 360.0, 540.0, 399.0], r), "on the bottom edge");
        assert!(!t.cuts(&[860.0, 0.0, 900.0, 40.0], r), "on the image's own corner");
        assert!(!t.cuts(&[500.0, 100.0, 540.0, 140.0], r), "inside");
    }

    #[test]
    fn a_region_is_letterboxed_as_the_same_crop_would_be() {
        let img = RgbImage::from_fn(64, 48, |x, y| {
            image::Rgb([(x * 4) as u8, (y * 5) as u8, ((x + y) * 2) as u8])
        });
        let r = Region {
            x: 10,
            y: 6,
            w: 40,
            h: 30,
        };
        let crop = image::imageops::crop_imm(&img, r.x, r.y, r.w, r.h).to_image();
        let lb = Letterbox::new(r.w, r.h, 32);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        letterbox_region_nchw(&img, r, &lb, &mut a);
        letterbox_nchw(&crop, &lb, &mut b);
        assert_eq!(a, b);
        // A region past the image's edge reads only the image.
        letterbox_region_nchw(
            &img,
            Region {
                x: 60,
                y: 40,
                w: 40,
                h: 30,
            },
            &lb,
            &mut a,
        );
        assert_eq!(a.len(), 3 * 32 * 32);
    }
}
