//! Letterbox, YOLO output decoding and non-maximum suppression.

/// How a `width` × `height` image is fitted into a network input (a square
/// or, for a free-size network, [`Letterbox::fit`]'s rectangle): scaled by
/// `scale` to keep its aspect, centred, padded.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    /// Image → input scale.
    pub scale: f64,
    /// Left padding, input px.
    pub pad_x: f64,
    /// Top padding, input px.
    pub pad_y: f64,
    /// Input width, px.
    pub width: u32,
    /// Input height, px.
    pub height: u32,
}

impl Letterbox {
    /// The letterbox of a `width` × `height` image into a `size` square.
    pub fn new(width: u32, height: u32, size: u32) -> Letterbox {
        Self::rect(width, height, size, size)
    }

    /// The letterbox of a `width` × `height` image into an `in_w` × `in_h`
    /// input: scaled to fit, centred, padded.
    pub fn rect(width: u32, height: u32, in_w: u32, in_h: u32) -> Letterbox {
        let (w, h, sw, sh) = (
            f64::from(width.max(1)),
            f64::from(height.max(1)),
            f64::from(in_w.max(1)),
            f64::from(in_h.max(1)),
        );
        let scale = (sw / w).min(sh / h);
        Letterbox {
            scale,
            pad_x: (sw - w * scale) / 2.0,
            pad_y: (sh - h * scale) / 2.0,
            width: in_w.max(1),
            height: in_h.max(1),
        }
    }

    /// The input of a free-size network (sides multiples of `stride`, at
    /// most `area` pixels) that shows a `width` × `height` image largest:
    /// (input width, input height). A 16:9 frame gets a wide input rather
    /// than a square one half padding.
    pub fn fit(width: u32, height: u32, area: u64, stride: u32) -> (u32, u32) {
        let st = u64::from(stride.max(1));
        let (w, h) = (f64::from(width.max(1)), f64::from(height.max(1)));
        let mut best = (st, st);
        let mut best_scale = 0.0;
        let mut iw = st;
        while iw * st <= area.max(st * st) {
            let ih = ((area / iw) / st * st).max(st);
            let s = (iw as f64 / w).min(ih as f64 / h);
            // A larger scale wins; at the same scale, the smaller input.
            if s > best_scale + 1e-12 || ((s - best_scale).abs() <= 1e-12 && iw * ih < best.0 * best.1) {
                best = (iw, ih);
                best_scale = s;
            }
            iw += st;
        }
        (
            u32::try_from(best.0).unwrap_or(u32::MAX),
            u32::try_from(best.1).unwrap_or(u32::MAX),
        )
    }
    /// Image pixel → input pixel.
    pub fn to_input(&self, x: f64, y: f64) -> (f64, f64) {
        (x * self.scale + self.pad_x, y * self.scale + self.pad_y)
    }
    /// Input pixel → image pixel.
    pub fn to_image(&self, x: f64, y: f64) -> (f64, f64) {
        ((x - self.pad_x) / self.scale, (y - self.pad_y) / self.scale)
    }
}

/// A detection before suppression: box `[x1, y1, x2, y2]`, score, class.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Box corners.
    pub b: [f64; 4],
    /// Confidence.
    pub score: f64,
    /// Class index.
    pub class: usize,
}

/// The output layouts of the YOLO families.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// YOLOv5 (and v7, YOLOv3 via the ultralytics export): `[N, 5 + classes]`
    /// rows `cx cy w h objectness class-scores…`.
    V5,
    /// YOLOv8: `[4 + classes, N]`, columns `cx cy w h class-scores…`, no
    /// objectness.
    V8,
}

fn corners(cx: f64, cy: f64, w: f64, h: f64) -> [f64; 4] {
    [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0]
}

/// Decodes a YOLO output tensor (row-major `data` of `shape`, batch 1 or no
/// batch axis) into candidates of the wanted classes scoring at least
/// `min_score`, in the network's input pixels. `Err` names what does not fit.
pub fn decode(
    data: &[f32],
    shape: &[usize],
    layout: Layout,
    classes: &[usize],
    min_score: f64,
) -> Result<Vec<Candidate>, String> {
    let dims: Vec<usize> = match shape {
        [1, a, b] | [a, b] => vec![*a, *b],
        _ => return Err(format!("expected an output of shape [1, A, B], found {shape:?}")),
    };
    let (a, b) = (dims[0], dims[1]);
    if a.checked_mul(b) != Some(data.len()) {
        return Err(format!("the output holds {} numbers, not {a} × {b}", data.len()));
    }
    // V5 stores a box per row, V8 a box per column.
    let (n, attrs) = match layout {
        Layout::V5 => (a, b),
        Layout::V8 => (b, a),
    };
    let get = |i: usize, k: usize| -> f64 {
        f64::from(match layout {
            Layout::V5 => data[i * b + k],
            Layout::V8 => data[k * b + i],
        })
    };
    let first = if layout == Layout::V5 { 5 } else { 4 };
    if attrs <= first {
        return Err(format!(
            "{layout:?} needs more than {first} attributes per box, found {attrs}"
        ));
    }
    let nc = attrs - first;
    if let Some(&c) = classes.iter().find(|&&c| c >= nc) {
        return Err(format!("class {c} asked for, but the model has {nc} classes"));
    }
    let mut out = Vec::new();
    for i in 0..n {
        let obj = if layout == Layout::V5 { get(i, 4) } else { 1.0 };
        for &c in classes {
            let score = obj * get(i, first + c);
            if score.is_finite() && score >= min_score {
                let (cx, cy, w, h) = (get(i, 0), get(i, 1), get(i, 2), get(i, 3));
                if [cx, cy, w, h].iter().all(|v| v.is_finite()) && w > 0.0 && h > 0.0 {
                    out.push(Candidate {
                        b: corners(cx, cy, w, h),
                        score,
                        class: c,
                    });
                }
            }
        }
    }
    Ok(out)
}

/// Intersection over union of two boxes.
pub fn iou(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let w = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let h = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = w * h;
    let union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter;
    if union > 0.0 {
        inter / union
    } else {
        0.0
    }
}

/// Greedy non-maximum suppression per class: highest score first; a box
/// overlapping a kept box of its class by more than `iou_max` is dropped.
pub fn nms(mut c: Vec<Candidate>, iou_max: f64) -> Vec<Candidate> {
    c.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.b[0].total_cmp(&b.b[0]))
            .then(a.b[1].total_cmp(&b.b[1]))
    });
    let mut kept: Vec<Candidate> = Vec::new();
    for x in c {
        if kept.iter().all(|k| k.class != x.class || iou(&k.b, &x.b) <= iou_max) {
            kept.push(x);
        }
    }
    kept
}
