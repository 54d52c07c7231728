//! The model-independent half of BlazePose (MediaPipe Pose), the pose model
//! deixis will run: the SSD anchors and box decoding of the person detector,
//! weighted NMS, the rotated region of interest the landmark model sees, and
//! the mapping of BlazePose's 33 landmarks to OpenPose's BODY_25.
//!
//! Numbers are those of MediaPipe's graphs for `pose_detection.tflite`
//! (224×224 input) and `pose_landmark_full.tflite` (256×256): the
//! `SsdAnchorsCalculator`, `TensorsToDetectionsCalculator` and
//! `AlignmentPointsRectsCalculator` options of `pose_detection_cpu.pbtxt` and
//! `pose_detection_to_roi.pbtxt` in mediapipe 0.10.

use deixis_core::skeleton::{Keypoint, Skeleton};

/// An SSD anchor: centre and size, normalised to the input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Anchor {
    /// Centre x.
    pub x: f64,
    /// Centre y.
    pub y: f64,
    /// Width (1 with fixed anchor size).
    pub w: f64,
    /// Height.
    pub h: f64,
}

/// The pose detector's anchors: 5 layers with strides 8, 16, 32, 32, 32 on a
/// 224 input, two anchors per cell (aspect 1 and the interpolated scale),
/// fixed size, offset 0.5. Layers of one stride share their cells, so the
/// three stride-32 layers give 6 anchors a cell: 2254 in all.
pub fn detector_anchors() -> Vec<Anchor> {
    const STRIDES: [usize; 5] = [8, 16, 32, 32, 32];
    const INPUT: usize = 224;
    let mut out = Vec::with_capacity(2254);
    let mut layer = 0;
    while layer < STRIDES.len() {
        // Consecutive layers with the same stride are merged.
        let mut last = layer;
        let mut per_cell = 0;
        while last < STRIDES.len() && STRIDES[last] == STRIDES[layer] {
            per_cell += 2; // aspect ratio 1.0 and interpolated_scale_aspect_ratio 1.0
            last += 1;
        }
        let side = INPUT.div_ceil(STRIDES[layer]);
        for y in 0..side {
            for x in 0..side {
                for _ in 0..per_cell {
                    out.push(Anchor {
                        x: (x as f64 + 0.5) / side as f64,
                        y: (y as f64 + 0.5) / side as f64,
                        w: 1.0,
                        h: 1.0,
                    });
                }
            }
        }
        layer = last;
    }
    out
}

/// A decoded person detection: box and the 4 keypoints (normalised), score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonDetection {
    /// Box `[x1, y1, x2, y2]`, normalised.
    pub b: [f64; 4],
    /// Keypoints: 0 mid-hip, 1 a point fixing the full body's size and
    /// rotation, 2 mid-shoulder, 3 a point fixing the upper body's.
    pub keypoints: [[f64; 2]; 4],
    /// Sigmoid score.
    pub score: f64,
}

/// Scale of the raw coordinates: the input side (MediaPipe's x/y/w/h_scale).
pub const DETECTOR_SCALE: f64 = 224.0;
/// Raw scores are clipped to ±100 before the sigmoid.
pub const SCORE_CLIP: f64 = 100.0;

/// Decodes the detector's raw outputs (`boxes`: 12 numbers per anchor — box
/// centre and size, then 4 keypoints; `scores`: one logit per anchor) into
/// detections scoring at least `min_score`.
pub fn decode_detections(
    boxes: &[f32],
    scores: &[f32],
    anchors: &[Anchor],
    min_score: f64,
) -> Result<Vec<PersonDetection>, String> {
    if boxes.len() != anchors.len() * 12 || scores.len() != anchors.len() {
        return Err(format!(
            "expected {} box values and {} scores for {} anchors, found {} and {}",
            anchors.len() * 12,
            anchors.len(),
            anchors.len(),
            boxes.len(),
            scores.len()
        ));
    }
    let mut out = Vec::new();
    for (i, a) in anchors.iter().enumerate() {
        let logit = f64::from(scores[i]).clamp(-SCORE_CLIP, SCORE_CLIP);
        let score = 1.0 / (1.0 + (-logit).exp());
        if score.is_nan() || score < min_score {
            continue;
        }
        let r = |k: usize| f64::from(boxes[i * 12 + k]) / DETECTOR_SCALE;
        let (cx, cy) = (r(0) * a.w + a.x, r(1) * a.h + a.y);
        let (w, h) = (r(2) * a.w, r(3) * a.h);
        let mut keypoints = [[0.0; 2]; 4];
        for (k, kp) in keypoints.iter_mut().enumerate() {
            *kp = [r(4 + 2 * k) * a.w + a.x, r(5 + 2 * k) * a.h + a.y];
        }
        let b = [cx - w / 2.0, cy - h / 2.0, cx + w / 2.0, cy + h / 2.0];
        if b.iter().chain(keypoints.iter().flatten()).all(|v| v.is_finite()) && w > 0.0 && h > 0.0 {
            out.push(PersonDetection { b, keypoints, score });
        }
    }
    Ok(out)
}

/// MediaPipe's weighted NMS: the best detection absorbs every detection
/// overlapping it by more than `iou_min`, its box and keypoints becoming their
/// score-weighted mean.
pub fn weighted_nms(mut d: Vec<PersonDetection>, iou_min: f64) -> Vec<PersonDetection> {
    d.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut out = Vec::new();
    while let Some(best) = d.first().copied() {
        let (group, rest): (Vec<PersonDetection>, Vec<PersonDetection>) =
            d.into_iter().partition(|x| crate::detect::iou(&best.b, &x.b) > iou_min);
        d = rest;
        let total: f64 = group.iter().map(|g| g.score).sum();
        let mut m = best;
        if total > 0.0 {
            m.b = [0, 1, 2, 3].map(|k| group.iter().map(|g| g.b[k] * g.score).sum::<f64>() / total);
            for k in 0..4 {
                for c in 0..2 {
                    m.keypoints[k][c] = group.iter().map(|g| g.keypoints[k][c] * g.score).sum::<f64>() / total;
                }
            }
        }
        out.push(m);
    }
    out
}

/// A rotated square region of the image, pixels: centre, side, rotation
/// (radians, clockwise in image coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Roi {
    /// Centre x, px.
    pub cx: f64,
    /// Centre y, px.
    pub cy: f64,
    /// Side, px.
    pub size: f64,
    /// Rotation, rad.
    pub rotation: f64,
}

/// The landmark model's region from a detection, as
/// `AlignmentPointsRectsCalculator` + `RectTransformationCalculator` make it
/// for the full body: centred at keypoint 0 (mid-hip), the side twice the
/// distance to keypoint 1, turned so that keypoint 1 is straight up (target
/// angle 90°), then enlarged 1.25 times; `width`×`height` is the image.
pub fn roi_from_detection(d: &PersonDetection, width: u32, height: u32) -> Roi {
    let (w, h) = (f64::from(width), f64::from(height));
    let (x0, y0) = (d.keypoints[0][0] * w, d.keypoints[0][1] * h);
    let (x1, y1) = (d.keypoints[1][0] * w, d.keypoints[1][1] * h);
    let rotation = normalise_angle(std::f64::consts::FRAC_PI_2 - (-(y1 - y0)).atan2(x1 - x0));
    let size = 2.0 * (x1 - x0).hypot(y1 - y0) * 1.25;
    Roi {
        cx: x0,
        cy: y0,
        size,
        rotation,
    }
}

fn normalise_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    a - t * ((a + std::f64::consts::PI) / t).floor()
}

impl Roi {
    /// A point of the region's unit square (0..1, as the landmark model
    /// reports it) in image pixels.
    pub fn to_image(&self, u: f64, v: f64) -> (f64, f64) {
        let (x, y) = ((u - 0.5) * self.size, (v - 0.5) * self.size);
        let (s, c) = self.rotation.sin_cos();
        (self.cx + x * c - y * s, self.cy + x * s + y * c)
    }
}

/// One BlazePose landmark in image pixels, with visibility and presence
/// (probabilities, after the sigmoid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmark {
    /// x, px.
    pub x: f64,
    /// y, px.
    pub y: f64,
    /// Visibility.
    pub visibility: f64,
    /// Presence.
    pub presence: f64,
}

/// Joints below this confidence are written missing (`c = 0`), as OpenPose
/// drops its weak joints.
pub const MIN_CONFIDENCE: f64 = 0.05;

/// BlazePose's 33 landmarks as OpenPose's BODY_25: neck and mid-hip are the
/// midpoints of the shoulders and hips; the small toes have no source and
/// stay missing. A joint's confidence is min(visibility, presence) (the
/// lower of its sources for the midpoints).
pub fn body25_from_blazepose(l: &[Landmark; 33]) -> Skeleton {
    let conf = |m: &Landmark| m.visibility.min(m.presence);
    let one = |i: usize| (l[i].x, l[i].y, conf(&l[i]));
    let mid = |a: usize, b: usize| {
        (
            (l[a].x + l[b].x) / 2.0,
            (l[a].y + l[b].y) / 2.0,
            conf(&l[a]).min(conf(&l[b])),
        )
    };
    // BODY_25 index → source.
    let src: [Option<(f64, f64, f64)>; 25] = [
        Some(one(0)),      // 0 nose
        Some(mid(11, 12)), // 1 neck
        Some(one(12)),     // 2 right shoulder
        Some(one(14)),     // 3 right elbow
        Some(one(16)),     // 4 right wrist
        Some(one(11)),     // 5 left shoulder
        Some(one(13)),     // 6 left elbow
        Some(one(15)),     // 7 left wrist
        Some(mid(23, 24)), // 8 mid-hip
        Some(one(24)),     // 9 right hip
        Some(one(26)),     // 10 right knee
        Some(one(28)),     // 11 right ankle
        Some(one(23)),     // 12 left hip
        Some(one(25)),     // 13 left knee
        Some(one(27)),     // 14 left ankle
        Some(one(5)),      // 15 right eye
        Some(one(2)),      // 16 left eye
        Some(one(8)),      // 17 right ear
        Some(one(7)),      // 18 left ear
        Some(one(31)),     // 19 left big toe (foot index)
        None,              // 20 left small toe
        Some(one(29)),     // 21 left heel
        Some(one(32)),     // 22 right big toe
        None,              // 23 right small toe
        Some(one(30)),     // 24 right heel
    ];
    let mut s = Skeleton::default();
    for (j, v) in src.iter().enumerate() {
        if let Some((x, y, c)) = v {
            if *c >= MIN_CONFIDENCE && x.is_finite() && y.is_finite() {
                s.joints[j] = Some(Keypoint {
                    x: *x,
                    y: *y,
                    c: c.min(1.0),
                });
            }
        }
    }
    s
}
