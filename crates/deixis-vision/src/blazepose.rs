//! BlazePose run from Rust: MediaPipe's two-stage pose pipeline
//! (`pose_landmark_cpu.pbtxt`) on any [`Backend`].
//!
//! 1. The person detector sees the frame letterboxed to 224×224 (range −1…1);
//!    its SSD outputs are decoded on the 2254 anchors, weighted-NMS'd, and
//!    each detection gives a rotated square region from its hip and
//!    full-body keypoints ([`roi_from_detection`]).
//! 2. The landmark model sees each region warped to 256×256 (range 0…1) and
//!    gives 39 landmarks (33 body + 2 for the next region + 4 unused),
//!    visibility and presence logits, a pose flag, a 64×64 heatmap (used to
//!    refine the landmarks, kernel 7) and 3D world landmarks in metres.
//! 3. The landmarks are projected back to the frame; in tracking mode the
//!    next frame's region comes from landmarks 33 and 34, so the detector
//!    only runs when a person is lost (and every [`PoseOptions::redetect_every`]
//!    frames, to find people who walk in).
//!
//! Image coordinates follow MediaPipe's: `x = normalised x × width`, with
//! pixel `i` sampled at `i` (OpenCV's warp convention).

use std::path::{Path, PathBuf};

use image::RgbImage;

use crate::infer::{Backend, InferError};
use crate::pose::{
    body25_from_blazepose, decode_detections, detector_anchors, roi_from_detection, weighted_nms, Anchor, Landmark,
    PersonDetection, Roi,
};
use deixis_core::log::{Keypoints, WristReach};
use deixis_core::skeleton::Skeleton;

/// The detector's input side.
pub const DETECTOR_INPUT: usize = 224;
/// The landmark model's input side.
pub const LANDMARK_INPUT: usize = 256;
/// Landmarks the model outputs (33 body, 2 alignment, 4 unused).
pub const MODEL_LANDMARKS: usize = 39;
/// Heatmap side.
pub const HEATMAP: usize = 64;
/// The refinement window (MediaPipe's `kernel_size`).
pub const REFINE_KERNEL: usize = 7;
/// Heatmap confidence below which a landmark is not refined.
pub const REFINE_MIN_CONFIDENCE: f32 = 0.5;

/// Where the models live unless told otherwise: `$DEIXIS_MODELS`, else
/// `models/` of the project (where `scripts/fetch-models.sh` puts them).
pub fn default_model_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("DEIXIS_MODELS") {
        return PathBuf::from(d);
    }
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../models"))
}

/// File names of the two models in the model folder.
pub const DETECTOR_FILE: &str = "pose_detection.tflite";
/// See [`DETECTOR_FILE`]: the full landmark model (MediaPipe's default).
pub const LANDMARK_FILE: &str = "pose_landmark_full.tflite";
/// The heavy landmark model (MediaPipe's `model_complexity=2`).
pub const LANDMARK_HEAVY_FILE: &str = "pose_landmark_heavy.tflite";

/// Which of BlazePose's landmark models runs. Both take 256×256 and give the
/// same outputs; heavy is about 3× the compute and more accurate on a
/// foreshortened arm (README, "Pixels to decision").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum LandmarkModel {
    /// `pose_landmark_full.tflite` (MediaPipe's default).
    #[default]
    Full,
    /// `pose_landmark_heavy.tflite`.
    Heavy,
}

impl LandmarkModel {
    /// The model's file in the model folder.
    pub fn file(self) -> &'static str {
        match self {
            LandmarkModel::Full => LANDMARK_FILE,
            LandmarkModel::Heavy => LANDMARK_HEAVY_FILE,
        }
    }

    /// Its name on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LandmarkModel::Full => "full",
            LandmarkModel::Heavy => "heavy",
        }
    }

    /// The keypoint definition its BODY_25 carries, for a log's header:
    /// where the arm's pivot lies below its shoulder keypoint
    /// ([`SHOULDER_DROP_HEAVY`], [`SHOULDER_DROP_FULL`]). No arm fit
    /// ([`deixis_core::arm_fit`]) is named.
    pub fn keypoints(self) -> Keypoints {
        let (estimator, shoulder_drop, wrist_reach, shoulder_out) = match self {
            LandmarkModel::Full => ("blazepose-full", SHOULDER_DROP_FULL, None, 0.0),
            LandmarkModel::Heavy => (
                "blazepose-heavy",
                SHOULDER_DROP_HEAVY,
                Some(WRIST_REACH_HEAVY),
                SHOULDER_OUT_HEAVY,
            ),
        };
        Keypoints {
            estimator: Some(estimator.into()),
            shoulder_drop,
            // The shipped arm fit is not named: measured on the pixel-level
            // tables it gains Table 3 and loses more of Table 2 (README,
            // "The arm fit"). A log opts in by naming it.
            arm_fit: None,
            wrist_reach,
            shoulder_out,
        }
    }
}

/// How far below the heavy model's shoulder keypoint the arm's pivot (the
/// rig's shoulder joint) lies, in torso lengths along the torso: the median
/// over 60 rendered people pointing, seen from 2-5 m behind (quartiles
/// 0.049-0.092; `ARM_BIAS=1 cargo run --release -p deixis-pipeline
/// --example arm_direction -- 60 3 heavy`).
pub const SHOULDER_DROP_HEAVY: f64 = 0.064;
/// The same for the full model (58 people found of 60; quartiles
/// 0.060-0.109).
pub const SHOULDER_DROP_FULL: f64 = 0.071;

/// How far short of the rig's wrist, along its own shoulder → wrist line,
/// the heavy model puts the wrist of a foreshortened arm, as a line in the
/// arm's foreshortening f (its image length over the torso's, against the
/// T-pose's ratio): Theil-Sen over the 196 arms with the wrist in sight and
/// f under 0.9 of 374 rendered people found of 400 (`ARM_WIDE=1 cargo run
/// --release -p deixis-pipeline --example arm_direction -- 400 8`; medians
/// by quarter of f: 0.047, 0.021, -0.026, -0.028 torso lengths). 0 from
/// f = 0.68 on. Not measured for the full model, whose logs say none.
pub const WRIST_REACH_HEAVY: WristReach = WristReach {
    base: 0.115,
    slope: 0.168,
};

/// How far beyond the heavy model's shoulder keypoints the rig's shoulder
/// joints lie along the shoulder line, as a share of half the line: the
/// median over the same 400 people (`ARM_WIDE=1 ... arm_direction -- 400
/// 8`, the pointing shoulder). Not measured for the full model.
pub const SHOULDER_OUT_HEAVY: f64 = 0.112;

impl std::str::FromStr for LandmarkModel {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "full" => Ok(LandmarkModel::Full),
            "heavy" => Ok(LandmarkModel::Heavy),
            _ => Err(format!("unknown landmark model {s:?}: full or heavy")),
        }
    }
}

/// Settings of the pipeline (MediaPipe's defaults).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseOptions {
    /// Detections scoring below are dropped (`min_detection_confidence`).
    pub min_detection_score: f64,
    /// NMS overlap (`min_suppression_threshold`).
    pub nms_iou: f64,
    /// A region whose pose flag falls below is lost (`min_tracking_confidence`).
    pub min_pose_flag: f64,
    /// Follow people from frame to frame (video) rather than detect afresh.
    pub tracking: bool,
    /// In tracking mode, also run the detector every this many frames
    /// (0: only when nobody is tracked).
    pub redetect_every: u32,
    /// Most people per frame.
    pub max_people: usize,
    /// When the whole frame shows nobody, look again in tiles (people far
    /// away); MediaPipe has no such pass.
    pub tiles: bool,
    /// How many levels of [`TILE_SIDES`] the tiled look goes down to (all
    /// three by default; 2 stops at the quarter squares, as before stop 28).
    pub tile_levels: usize,
    /// The landmark model.
    pub model: LandmarkModel,
}

impl Default for PoseOptions {
    fn default() -> Self {
        PoseOptions {
            min_detection_score: 0.5,
            nms_iou: 0.3,
            min_pose_flag: 0.5,
            tracking: true,
            redetect_every: 30,
            max_people: 4,
            tiles: true,
            tile_levels: TILE_SIDES.len(),
            model: LandmarkModel::Full,
        }
    }
}

/// One person found in a frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Person {
    /// The 33 landmarks in image pixels.
    pub landmarks: [Landmark; 33],
    /// Depth of each landmark relative to the hips, in the same pixel scale
    /// as x (MediaPipe's `z × width`).
    pub z: [f64; 33],
    /// Metric 3D landmarks (metres, origin between the hips, camera-aligned
    /// axes turned by the region's rotation as MediaPipe does).
    pub world: [[f64; 3]; 33],
    /// The landmark model's pose flag (probability a person is there).
    pub flag: f64,
    /// The region the landmark model saw.
    pub roi: Roi,
}

impl Person {
    /// The person as OpenPose's BODY_25.
    pub fn body25(&self) -> Skeleton {
        body25_from_blazepose(&self.landmarks)
    }
}

fn sigmoid(x: f32) -> f64 {
    1.0 / (1.0 + (-f64::from(x)).exp())
}

/// What a warp samples outside the image.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Border {
    /// Black (the detector's `BORDER_ZERO`).
    Zero,
    /// The nearest edge pixel (ImageToTensor's default, the landmark model's).
    Replicate,
}

/// Samples the rotated rectangle (centre `c`, size `w`×`h` px, rotation
/// `rot` rad) of `img` into an `out_w`×`out_h` RGB tensor, bilinear, each
/// value `v·scale + offset` (MediaPipe's ImageToTensor on OpenCV: the
/// rectangle's corners map to the tensor's).
#[allow(clippy::too_many_arguments)]
pub fn warp_into(
    img: &RgbImage,
    border: Border,
    c: (f64, f64),
    size: (f64, f64),
    rot: f64,
    out_w: usize,
    out_h: usize,
    scale: f32,
    offset: f32,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.resize(out_w * out_h * 3, offset);
    let (iw, ih) = (img.width() as i64, img.height() as i64);
    let raw = img.as_raw();
    let (s, co) = rot.sin_cos();
    let (sx, sy) = (size.0 / out_w as f64, size.1 / out_h as f64);
    // Source of tensor pixel (i, j): c + R·((i·sx − w/2), (j·sy − h/2)).
    let (x0, y0) = (-size.0 / 2.0, -size.1 / 2.0);
    for j in 0..out_h {
        let dy = y0 + j as f64 * sy;
        for i in 0..out_w {
            let dx = x0 + i as f64 * sx;
            let mut x = c.0 + dx * co - dy * s;
            let mut y = c.1 + dx * s + dy * co;
            if border == Border::Replicate {
                x = x.clamp(0.0, (iw - 1) as f64);
                y = y.clamp(0.0, (ih - 1) as f64);
            }
            if !(x > -1.0 && y > -1.0 && x < iw as f64 && y < ih as f64) {
                continue;
            }
            let (xf, yf) = (x.floor(), y.floor());
            let (ax, ay) = ((x - xf) as f32, (y - yf) as f32);
            let (xi, yi) = (xf as i64, yf as i64);
            let mut acc = [0f32; 3];
            for (dyi, wy) in [(0i64, 1.0 - ay), (1, ay)] {
                let yy = yi + dyi;
                if yy < 0 || yy >= ih || wy == 0.0 {
                    continue;
                }
                for (dxi, wx) in [(0i64, 1.0 - ax), (1, ax)] {
                    let xx = xi + dxi;
                    if xx < 0 || xx >= iw || wx == 0.0 {
                        continue;
                    }
                    let p = ((yy * iw + xx) * 3) as usize;
                    let w = wx * wy;
                    acc[0] += w * f32::from(raw[p]);
                    acc[1] += w * f32::from(raw[p + 1]);
                    acc[2] += w * f32::from(raw[p + 2]);
                }
            }
            let o = (j * out_w + i) * 3;
            // OpenCV rounds the warped 8-bit value before the conversion.
            out[o] = acc[0].round() * scale + offset;
            out[o + 1] = acc[1].round() * scale + offset;
            out[o + 2] = acc[2].round() * scale + offset;
        }
    }
}

/// Refines normalised landmark positions with the heatmap (HWC, `HEATMAP`²
/// × `MODEL_LANDMARKS` logits) as `RefineLandmarksFromHeatmapCalculator`
/// does: the sigmoid-weighted mean position over a 7×7 window around each
/// landmark, where the window's peak is confident enough.
pub fn refine_with_heatmap(xy: &mut [[f64; 2]], heatmap: &[f32]) {
    let n = MODEL_LANDMARKS;
    if heatmap.len() != HEATMAP * HEATMAP * n {
        return;
    }
    let off = (REFINE_KERNEL - 1) / 2;
    for (k, p) in xy.iter_mut().enumerate().take(n) {
        let (cc, cr) = ((p[0] * HEATMAP as f64) as i64, (p[1] * HEATMAP as f64) as i64);
        if cc < 0 || cr < 0 || cc >= HEATMAP as i64 || cr >= HEATMAP as i64 {
            continue;
        }
        let (cc, cr) = (cc as usize, cr as usize);
        let (c0, c1) = (cc.saturating_sub(off), (cc + off + 1).min(HEATMAP));
        let (r0, r1) = (cr.saturating_sub(off), (cr + off + 1).min(HEATMAP));
        let (mut sum, mut wc, mut wr, mut max) = (0f64, 0f64, 0f64, 0f32);
        for r in r0..r1 {
            for c in c0..c1 {
                let conf = sigmoid(heatmap[(r * HEATMAP + c) * n + k]);
                sum += conf;
                max = max.max(conf as f32);
                wc += c as f64 * conf;
                wr += r as f64 * conf;
            }
        }
        if max >= REFINE_MIN_CONFIDENCE && sum > 0.0 {
            p[0] = wc / HEATMAP as f64 / sum;
            p[1] = wr / HEATMAP as f64 / sum;
        }
    }
}

/// The landmark that BlazePose landmark `k` becomes in a mirror: left and
/// right swapped (the nose and the alignment points stay).
pub fn mirrored(k: usize) -> usize {
    match k {
        1..=3 => k + 3,
        4..=6 => k - 3,
        7..=32 if k % 2 == 1 => k + 1,
        8..=32 => k - 1,
        _ => k,
    }
}

/// The region for the next frame from a person's alignment landmarks (33:
/// hips centre, 34: the point fixing size and rotation), as
/// `pose_landmarks_to_roi.pbtxt` makes it.
pub fn roi_from_alignment(hip: (f64, f64), top: (f64, f64)) -> Roi {
    let d = PersonDetection {
        b: [0.0; 4],
        keypoints: [[hip.0, hip.1], [top.0, top.1], [0.0; 2], [0.0; 2]],
        score: 1.0,
    };
    roi_from_detection(&d, 1, 1)
}

/// The model outputs the pipeline reads: all of the detector's; the landmark
/// model's without the segmentation mask (output 2), whose decoder is then
/// not computed at all.
fn outputs_used(file: &str) -> Option<&'static [usize]> {
    (file == LANDMARK_FILE || file == LANDMARK_HEAVY_FILE).then_some(&[0, 1, 3, 4])
}

/// Reads a model file, saying how to fetch it when it is missing.
fn read_model(p: &Path) -> Result<Vec<u8>, PoseError> {
    if !p.exists() {
        return Err(PoseError(format!(
            "model {} not found: run scripts/fetch-models.sh (or set DEIXIS_MODELS to the folder holding {DETECTOR_FILE}, {LANDMARK_FILE} and {LANDMARK_HEAVY_FILE})",
            p.display()
        )));
    }
    std::fs::read(p).map_err(|e| PoseError(format!("cannot read model {}: {e}", p.display())))
}

/// A failure of the pose stage.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PoseError(pub String);

impl From<InferError> for PoseError {
    fn from(e: InferError) -> Self {
        PoseError(e.0)
    }
}

/// Sides of the detector's tiled looks, as fractions of the frame's long
/// side, coarse to fine. A square of half the side sees a person down to
/// about 110 px tall in an 856-px frame (8 m from the Bebop 2); a quarter
/// sees them at half that, an eighth (107 px, seen 2.1× larger by the
/// detector) down to about 35 px, 20–25 m away (`examples/far_users.rs` in
/// `deixis-pipeline`).
pub const TILE_SIDES: [f64; 3] = [0.5, 0.25, 0.125];

/// On a video, each level's squares are spread over this many frames (a
/// look takes the next share of them, in turn): the half squares all at
/// once, the 18 quarter squares of an 856 × 480 frame over 4 frames, its 84
/// eighth squares over 16 (6 a look, every square within a second at 16
/// fps). A still image gets every square of every level it reaches.
pub const TILE_LOOKS: [usize; 3] = [1, 4, 16];

/// The largest region, as a multiple of its square's side, that a tiled
/// look keeps: in empty rendered scenes (`examples/far_users.rs`, the
/// "nobody" row) the false people found in quarter and eighth squares had
/// regions of 300–2000 px, about 3–10 times their square, while a person
/// found 20 m away has a region of 55–60 px, about half an eighth square.
pub const MAX_TILE_REGION: f64 = 1.5;

/// Centres of squares of side `s` covering a `w` × `h` image, neighbours
/// overlapping by a third of `s` at least (one centred square along a side
/// no longer than `s`).
pub fn tile_centres(w: f64, h: f64, s: f64) -> Vec<(f64, f64)> {
    let steps = |len: f64| -> Vec<f64> {
        if len <= s {
            return vec![len / 2.0];
        }
        let n = ((len - s) / (0.66 * s)).ceil() as usize + 1;
        (0..n)
            .map(|i| s / 2.0 + (len - s) * i as f64 / (n - 1) as f64)
            .collect()
    };
    let xs = steps(w);
    steps(h)
        .into_iter()
        .flat_map(|cy| xs.iter().map(move |&cx| (cx, cy)))
        .collect()
}

/// The pose stage: two models, the anchors, options and the people being
/// tracked. Buffers are reused from frame to frame.
pub struct PoseEstimator {
    detector: Box<dyn Backend>,
    landmarker: Box<dyn Backend>,
    anchors: Vec<Anchor>,
    /// Settings.
    pub options: PoseOptions,
    tracks: Vec<Roi>,
    frame: u64,
    input: Vec<f32>,
    outputs: Vec<Vec<f32>>,
    /// Detector runs so far (for reports and tests).
    pub detector_runs: u64,
    /// Looks that reached each tile level on a video (see
    /// [`PoseEstimator::detect`]).
    empty_looks: [u64; TILE_SIDES.len()],
}

impl PoseEstimator {
    /// A pose stage over two loaded models.
    pub fn new(
        detector: Box<dyn Backend>,
        landmarker: Box<dyn Backend>,
        options: PoseOptions,
    ) -> Result<Self, PoseError> {
        if detector.input_shape() != [1, DETECTOR_INPUT, DETECTOR_INPUT, 3] {
            return Err(PoseError(format!(
                "the detector takes {:?}, not BlazePose's 1×224×224×3",
                detector.input_shape()
            )));
        }
        if landmarker.input_shape() != [1, LANDMARK_INPUT, LANDMARK_INPUT, 3] {
            return Err(PoseError(format!(
                "the landmark model takes {:?}, not BlazePose's 1×256×256×3",
                landmarker.input_shape()
            )));
        }
        Ok(PoseEstimator {
            detector,
            landmarker,
            anchors: detector_anchors(),
            options,
            tracks: Vec::new(),
            frame: 0,
            input: Vec::new(),
            outputs: Vec::new(),
            detector_runs: 0,
            empty_looks: [0; TILE_SIDES.len()],
        })
    }

    /// Loads both models from `dir` with tract, with a message saying how
    /// to fetch them when they are missing.
    pub fn load_tract(dir: &Path, options: PoseOptions) -> Result<Self, PoseError> {
        let load = |f: &str| -> Result<Box<dyn Backend>, PoseError> {
            let p = dir.join(f);
            let bytes = read_model(&p)?;
            let m = crate::infer::Tract::from_tflite_bytes(&bytes, outputs_used(f))
                .map_err(|e| PoseError(format!("{}: {}", p.display(), e.0)))?;
            Ok(Box::new(m))
        };
        Self::new(load(DETECTOR_FILE)?, load(options.model.file())?, options)
    }

    /// Loads both models for ONNX Runtime (cargo feature `ort`).
    /// The TFLite files are converted to ONNX in memory
    /// ([`crate::onnx`]); the runtime library comes from
    /// [`crate::infer::ort_library`]. Two intra-op threads.
    pub fn load_ort(dir: &Path, options: PoseOptions) -> Result<Self, PoseError> {
        #[cfg(feature = "ort")]
        {
            let lib = crate::infer::ort_library(dir);
            let load = |f: &str| -> Result<Box<dyn Backend>, PoseError> {
                let bytes = read_model(&dir.join(f))?;
                let m = crate::infer::Ort::from_tflite_bytes(&lib, &bytes, outputs_used(f), 2)
                    .map_err(|e| PoseError(format!("{}: {}", dir.join(f).display(), e.0)))?;
                Ok(Box::new(m))
            };
            Self::new(load(DETECTOR_FILE)?, load(options.model.file())?, options)
        }
        #[cfg(not(feature = "ort"))]
        {
            let _ = (dir, options);
            Err(PoseError(
                "this deixis was built without the `ort` feature: rebuild with `--features ort`, or use --backend tract"
                    .into(),
            ))
        }
    }

    /// The backends' name.
    pub fn backend_name(&self) -> &'static str {
        self.landmarker.name()
    }

    /// Forgets the people being tracked (a new video).
    pub fn reset(&mut self) {
        self.tracks.clear();
        self.frame = 0;
        self.empty_looks = [0; TILE_SIDES.len()];
    }

    /// Runs the detector on the square of side `side` centred at `c` (px):
    /// detections in image-normalised coordinates.
    fn detect_square(&mut self, img: &RgbImage, c: (f64, f64), side: f64) -> Result<Vec<PersonDetection>, PoseError> {
        warp_into(
            img,
            Border::Zero,
            c,
            (side, side),
            0.0,
            DETECTOR_INPUT,
            DETECTOR_INPUT,
            1.0 / 127.5,
            -1.0,
            &mut self.input,
        );
        self.detector.run(&self.input, &mut self.outputs)?;
        self.detector_runs += 1;
        let (boxes, scores) = match self.outputs.as_slice() {
            [b, s, ..] => (b, s),
            _ => return Err(PoseError("the detector gave fewer than two outputs".into())),
        };
        let mut dets =
            decode_detections(boxes, scores, &self.anchors, self.options.min_detection_score).map_err(PoseError)?;
        // Square-normalised → image-normalised (MediaPipe's letterbox removal
        // for the whole frame).
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let (x0, y0) = (c.0 - side / 2.0, c.1 - side / 2.0);
        let fx = |u: f64| (x0 + u * side) / w;
        let fy = |v: f64| (y0 + v * side) / h;
        for d in &mut dets {
            d.b = [fx(d.b[0]), fy(d.b[1]), fx(d.b[2]), fy(d.b[3])];
            for k in &mut d.keypoints {
                *k = [fx(k[0]), fy(k[1])];
            }
        }
        Ok(dets)
    }

    /// Runs the detector on the frame: regions of the people in it, best
    /// first. The whole frame first, as MediaPipe does; when that finds
    /// nobody and [`PoseOptions::tiles`] is on, overlapping squares of each
    /// side of [`TILE_SIDES`] in turn (coarse to fine, until one finds
    /// somebody), so that a person far from the drone (too small for the
    /// 224-pixel view of the whole frame) is still found. On a video
    /// (tracking on) each look that reaches a level takes the next
    /// 1/[`TILE_LOOKS`] of its squares, in turn, so that a frame with nobody
    /// in it costs a few detector runs a level, and every square of a level
    /// is looked at within its [`TILE_LOOKS`] frames; a still image gets
    /// them all.
    pub fn detect(&mut self, img: &RgbImage) -> Result<Vec<(PersonDetection, Roi)>, PoseError> {
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let side = w.max(h);
        let mut dets = self.detect_square(img, (w / 2.0, h / 2.0), side)?;
        if self.options.tiles {
            for (level, frac) in TILE_SIDES.into_iter().enumerate().take(self.options.tile_levels) {
                if !dets.is_empty() {
                    break;
                }
                let centres = tile_centres(w, h, side * frac);
                let (start, take) = if self.options.tracking {
                    // A share of the level's squares a look, in turn.
                    let take = centres.len().div_ceil(TILE_LOOKS[level]);
                    let start = (self.empty_looks[level] as usize).wrapping_mul(take) % centres.len().max(1);
                    self.empty_looks[level] += 1;
                    (start, take)
                } else {
                    (0, centres.len())
                };
                for i in 0..take {
                    let (cx, cy) = centres[(start + i) % centres.len()];
                    let found = self.detect_square(img, (cx, cy), side * frac)?;
                    // A person much larger than the square would have been
                    // seen in a coarser look: such a region is a texture
                    // the detector took for a body, not a far person.
                    dets.extend(found.into_iter().filter(|d| {
                        roi_from_detection(d, img.width(), img.height()).size <= MAX_TILE_REGION * side * frac
                    }));
                }
            }
        }
        let dets = weighted_nms(dets, self.options.nms_iou);
        Ok(dets
            .into_iter()
            .map(|d| (d, roi_from_detection(&d, img.width(), img.height())))
            .collect())
    }

    /// Runs the landmark model on one region; `None` when its pose flag says
    /// nobody is there.
    pub fn landmarks(&mut self, img: &RgbImage, roi: &Roi) -> Result<Option<(Person, Roi)>, PoseError> {
        self.landmarks_in(img, roi, false)
    }

    /// [`Self::landmarks`] on the region seen in a mirror (`mirror`): the
    /// model sees the crop flipped left to right, and its landmarks are
    /// flipped back and their left and right sides swapped, so that the
    /// person is the same person. The network's error on a mirrored view
    /// is not the mirror of its error on the view, so averaging the two
    /// averages part of it away.
    pub fn landmarks_in(
        &mut self,
        img: &RgbImage,
        roi: &Roi,
        mirror: bool,
    ) -> Result<Option<(Person, Roi)>, PoseError> {
        if !(roi.size.is_finite() && roi.size > 1.0 && roi.cx.is_finite() && roi.cy.is_finite()) {
            return Ok(None);
        }
        // A negative width samples the rectangle from right to left.
        let sx = if mirror { -roi.size } else { roi.size };
        warp_into(
            img,
            Border::Replicate,
            (roi.cx, roi.cy),
            (sx, roi.size),
            roi.rotation,
            LANDMARK_INPUT,
            LANDMARK_INPUT,
            1.0 / 255.0,
            0.0,
            &mut self.input,
        );
        self.landmarker.run(&self.input, &mut self.outputs)?;
        // Landmarks, pose flag, heatmap, world landmarks (the segmentation
        // mask is pruned at load).
        let [lm, flag, heat, world, ..] = self.outputs.as_slice() else {
            return Err(PoseError("the landmark model gave fewer than four outputs".into()));
        };
        if lm.len() != MODEL_LANDMARKS * 5 || world.len() != MODEL_LANDMARKS * 3 || flag.is_empty() {
            return Err(PoseError(format!(
                "unexpected landmark outputs ({} and {} values)",
                lm.len(),
                world.len()
            )));
        }
        let flag = f64::from(flag[0]);
        if flag.is_nan() || flag < self.options.min_pose_flag {
            return Ok(None);
        }
        let mut xy = [[0f64; 2]; MODEL_LANDMARKS];
        for (k, p) in xy.iter_mut().enumerate() {
            *p = [
                f64::from(lm[k * 5]) / LANDMARK_INPUT as f64,
                f64::from(lm[k * 5 + 1]) / LANDMARK_INPUT as f64,
            ];
        }
        refine_with_heatmap(&mut xy, heat);
        let mut m = [0usize; MODEL_LANDMARKS];
        for (k, v) in m.iter_mut().enumerate() {
            *v = if mirror { mirrored(k) } else { k };
        }
        if mirror {
            for p in &mut xy {
                p[0] = 1.0 - p[0];
            }
        }
        let sign = if mirror { -1.0 } else { 1.0 };
        let mut landmarks = [Landmark {
            x: 0.0,
            y: 0.0,
            visibility: 0.0,
            presence: 0.0,
        }; 33];
        let mut z = [0f64; 33];
        let mut wl = [[0f64; 3]; 33];
        let (s, c) = roi.rotation.sin_cos();
        for (o, &k) in m.iter().enumerate().take(33) {
            // Landmark `o` of the person is the model's landmark `k` (its
            // mirror image when the view is mirrored).
            let (x, y) = roi.to_image(xy[k][0], xy[k][1]);
            landmarks[o] = Landmark {
                x,
                y,
                visibility: sigmoid(lm[k * 5 + 3]),
                presence: sigmoid(lm[k * 5 + 4]),
            };
            z[o] = f64::from(lm[k * 5 + 2]) / LANDMARK_INPUT as f64 * roi.size;
            let (wx, wy, wz) = (
                sign * f64::from(world[k * 3]),
                f64::from(world[k * 3 + 1]),
                f64::from(world[k * 3 + 2]),
            );
            wl[o] = [wx * c - wy * s, wx * s + wy * c, wz];
        }
        let hip = roi.to_image(xy[33][0], xy[33][1]);
        let top = roi.to_image(xy[34][0], xy[34][1]);
        let next = roi_from_alignment(hip, top);
        Ok(Some((
            Person {
                landmarks,
                z,
                world: wl,
                flag,
                roi: *roi,
            },
            next,
        )))
    }

    /// Finds the people of one frame (a still image when `options.tracking`
    /// is off, the next video frame otherwise).
    pub fn process(&mut self, img: &RgbImage) -> Result<Vec<Person>, PoseError> {
        if img.width() < 2 || img.height() < 2 {
            self.tracks.clear();
            return Ok(Vec::new());
        }
        let o = self.options;
        let redetect = !o.tracking
            || self.tracks.is_empty()
            || (o.redetect_every > 0 && self.frame % u64::from(o.redetect_every) == 0);
        self.frame += 1;
        let mut rois: Vec<Roi> = if o.tracking {
            std::mem::take(&mut self.tracks)
        } else {
            Vec::new()
        };
        if redetect {
            for (_, r) in self.detect(img)? {
                // A detection of somebody already tracked adds nothing.
                if !rois
                    .iter()
                    .any(|t| (t.cx - r.cx).hypot(t.cy - r.cy) < 0.25 * t.size.max(r.size))
                {
                    rois.push(r);
                }
            }
        }
        rois.truncate(o.max_people);
        let mut people: Vec<Person> = Vec::with_capacity(rois.len());
        let mut next = Vec::with_capacity(rois.len());
        for r in &rois {
            if let Some((p, n)) = self.landmarks(img, r)? {
                // Two regions that converged on one person: keep the first.
                if next
                    .iter()
                    .any(|t: &Roi| (t.cx - n.cx).hypot(t.cy - n.cy) < 0.25 * t.size.max(n.size))
                {
                    continue;
                }
                people.push(p);
                next.push(n);
            }
        }
        if o.tracking {
            self.tracks = next;
        }
        Ok(people)
    }
}
