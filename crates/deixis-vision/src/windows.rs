//! Window detection with a YOLO network run from Rust: letterbox (grey 114
//! padding, as ultralytics exports expect), the network on an NCHW RGB input
//! in 0…1, decoding of the YOLOv5 or YOLOv8 output layout (told apart by the
//! output's shape), per-class NMS, and boxes in the original image's pixels.
//! Any ONNX export with one `[1, 3, S, S]` input and one `[1, A, B]` output
//! works: YOLOv5/v7, YOLOv8/v11, and YOLOv3-tiny exported by ultralytics.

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

/// The built-in model: ONNX, input 1×3×288×288, output 1×5×1296 (YOLOv8
/// layout, one class).
pub const BUILTIN_MODEL: &[u8] = include_bytes!("../weights/windows.onnx");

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
}

impl Default for DetectOptions {
    fn default() -> Self {
        DetectOptions {
            classes: vec![0],
            min_score: 0.25,
            nms_iou: 0.45,
            layout: None,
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
    size: u32,
    /// Settings.
    pub options: DetectOptions,
    input: Vec<f32>,
    outputs: Vec<Vec<f32>>,
    out_shape: Vec<usize>,
}

impl WindowDetector {
    /// A detector over a model taking `[1, 3, S, S]`; `out_shape` is its
    /// output's shape (from [`crate::infer::Tract::output_shape`]).
    pub fn new(model: Box<dyn Backend>, out_shape: Vec<usize>, options: DetectOptions) -> Result<Self, DetectError> {
        let s = model.input_shape().to_vec();
        let size = match s[..] {
            [1, 3, h, w] if h == w && h > 0 => h as u32,
            _ => {
                return Err(DetectError(format!(
                    "the model takes {s:?}; a YOLO detector takes one [1, 3, S, S] image"
                )))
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
            options: DetectOptions {
                layout: Some(layout),
                ..options
            },
            input: Vec::new(),
            outputs: Vec::new(),
            out_shape,
        })
    }

    /// deixis's own window detector (trained by `tools/train_windows.py`,
    /// weights in `crates/deixis-vision/weights/`, built into the binary):
    /// one class, window.
    pub fn builtin(options: DetectOptions) -> Result<Self, DetectError> {
        let m = crate::infer::Tract::from_onnx_bytes(BUILTIN_MODEL)?;
        let shape = m
            .output_shape(0)
            .ok_or_else(|| DetectError("the built-in model's output is not fixed".into()))?;
        Self::new(Box::new(m), shape, options)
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
                let m = crate::infer::Ort::from_onnx_bytes(&crate::infer::ort_library(model_dir), BUILTIN_MODEL, 1)?;
                let shape = m
                    .output_shape(0)
                    .ok_or_else(|| DetectError("the built-in model's output is not fixed".into()))?;
                Self::new(Box::new(m), shape, options)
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
        let shape = m
            .output_shape(0)
            .ok_or_else(|| DetectError(format!("{}: the output shape is not fixed", path.display())))?;
        Self::new(Box::new(m), shape, options).map_err(|e| DetectError(format!("{}: {}", path.display(), e.0)))
    }

    /// The network's input side.
    pub fn input_size(&self) -> u32 {
        self.size
    }

    /// The windows of one image, best first.
    pub fn detect(&mut self, img: &RgbImage) -> Result<Vec<Window>, DetectError> {
        if img.width() == 0 || img.height() == 0 {
            return Ok(Vec::new());
        }
        let lb = Letterbox::new(img.width(), img.height(), self.size);
        letterbox_nchw(img, &lb, &mut self.input);
        self.model.run(&self.input, &mut self.outputs)?;
        let out = self
            .outputs
            .first()
            .ok_or_else(|| DetectError("the model gave no output".into()))?;
        let layout = self.options.layout.unwrap_or(Layout::V5);
        let c = decode(
            out,
            &self.out_shape,
            layout,
            &self.options.classes,
            self.options.min_score,
        )
        .map_err(DetectError)?;
        let kept = nms(c, self.options.nms_iou);
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        Ok(kept
            .iter()
            .filter_map(|k: &Candidate| {
                let (x1, y1) = lb.to_image(k.b[0], k.b[1]);
                let (x2, y2) = lb.to_image(k.b[2], k.b[3]);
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
    let s = lb.size as usize;
    out.clear();
    out.resize(3 * s * s, 114.0 / 255.0);
    let (iw, ih) = (img.width() as usize, img.height() as usize);
    let raw = img.as_raw();
    for y in 0..s {
        let Some((y0, y1, fy)) = taps(y, lb.pad_y, lb.scale, ih) else {
            continue;
        };
        for x in 0..s {
            let Some((x0, x1, fx)) = taps(x, lb.pad_x, lb.scale, iw) else {
                continue;
            };
            for c in 0..3 {
                let p = |xx: usize, yy: usize| f32::from(raw[(yy * iw + xx) * 3 + c]);
                let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
                let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
                out[(c * s + y) * s + x] = (top * (1.0 - fy) + bottom * fy) / 255.0;
            }
        }
    }
}
