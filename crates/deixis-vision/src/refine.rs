//! The upper-body refiner: a small network, trained on rendered people
//! (`tools/train_refiner.py`), that reads the pixels around a person's
//! shoulders and says where the rig's joints 1-8 lie (neck, shoulders,
//! elbows, wrists, mid-hip), in the joint definition of the skeleton the
//! pixel simulator scores against rather than BlazePose's. BlazePose's own
//! neck and torso place and scale the crop; the network answers in it.
//!
//! The crop is axis-aligned, centred on the neck, [`CROP_TORSOS`] torso
//! lengths (neck → mid-hip) on a side, sampled bilinearly to
//! [`REFINE_SIDE`]² pixels (black outside the frame), RGB in 0..1, NCHW.
//! The network's 16 outputs are the joints' offsets, in units of the crop's
//! side, x then y, joint by joint: from the crop's centre for a network of
//! 3 input channels; for one of 11, which also reads BlazePose's joints
//! 1-8 as heat maps (a Gaussian of [`HEAT_SIGMA_PX`] at each joint, times
//! its confidence; zero where it is missing), from BlazePose's joint (the
//! crop's centre where it is missing).

use crate::infer::{Backend, InferError, Tract};
use deixis_core::log::WristReach;
use deixis_core::skeleton::{Keypoint, Skeleton};
use image::RgbImage;

/// The built-in refiner's ONNX graph (`tools/train_refiner.py`; its
/// command, data and figures in `weights/refiner.json`).
pub const BUILTIN_REFINER: &[u8] = include_bytes!("../weights/refiner.onnx");

/// The largest refiner file read, bytes (the built-in one is 3.4 MB).
pub const MAX_REFINER_BYTES: u64 = 256 << 20;

/// The network's input side, pixels.
pub const REFINE_SIDE: usize = 128;
/// The crop's side in torso lengths.
pub const CROP_TORSOS: f64 = 3.0;
/// The BODY_25 joints the network answers for, in its output order.
pub const REFINED_JOINTS: [usize; 8] = [1, 2, 3, 4, 5, 6, 7, 8];
/// The spread of the heat maps a refiner with 11 input channels also
/// reads, crop pixels (`tools/train_refiner.py`'s `HEAT_SIGMA`).
pub const HEAT_SIGMA_PX: f64 = 2.0;
/// The joints the pipeline takes from the refiner: the neck, the
/// shoulders and the mid-hip, where it halves BlazePose's error on rendered
/// people it was not trained on. The elbows and wrists stay BlazePose's
/// (and the heavy model's wrist reach is still applied to them): the
/// refiner moves the wrists little, and on the pixel-level tables its
/// wrists lost decisions (README, "The upper-body refiner").
pub const APPLIED_JOINTS: [usize; 4] = [1, 2, 5, 8];
/// The smallest torso, pixels, a crop is taken for (a person smaller is
/// left as BlazePose gave them).
pub const MIN_TORSO_PX: f64 = 8.0;

/// The farthest a crop may reach from the frame's origin, pixels (a frame
/// is at most this big; a skeleton beyond is not a person in it).
pub const MAX_COORD_PX: f64 = 1e6;

/// A square region of the frame, pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crop {
    /// Centre, x.
    pub cx: f64,
    /// Centre, y.
    pub cy: f64,
    /// Side.
    pub side: f64,
}

impl Crop {
    /// The crop a skeleton's neck and mid-hip give, if both are there, the
    /// torso is at least [`MIN_TORSO_PX`] long and the crop lies within
    /// [`MAX_COORD_PX`] of the origin.
    pub fn of(sk: &Skeleton) -> Option<Crop> {
        let (n, h) = (sk.joints[1]?, sk.joints[8]?);
        let torso = (n.x - h.x).hypot(n.y - h.y);
        let near = n.x.abs().max(n.y.abs()) + CROP_TORSOS * torso < MAX_COORD_PX;
        (torso.is_finite() && torso >= MIN_TORSO_PX && near).then_some(Crop {
            cx: n.x,
            cy: n.y,
            side: CROP_TORSOS * torso,
        })
    }

    /// A frame point in the crop's units (offset from the centre over the
    /// side).
    pub fn to_unit(&self, x: f64, y: f64) -> [f64; 2] {
        [(x - self.cx) / self.side, (y - self.cy) / self.side]
    }

    /// A point in the crop's units back in the frame.
    pub fn to_frame(&self, u: f64, v: f64) -> [f64; 2] {
        [self.cx + u * self.side, self.cy + v * self.side]
    }
}

/// Samples `crop` of `img` into `out` (`REFINE_SIDE² × 3` bytes, RGB
/// interleaved), bilinearly, black outside the frame.
pub fn sample(img: &RgbImage, crop: &Crop, out: &mut [u8]) {
    sample_into(img, crop, REFINE_SIDE, out);
}

/// Samples `crop` of `img` into `out` (`n² × 3` bytes, RGB interleaved),
/// bilinearly, black outside the frame.
pub fn sample_into(img: &RgbImage, crop: &Crop, n: usize, out: &mut [u8]) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let step = crop.side / n as f64;
    let x0 = crop.cx - crop.side / 2.0;
    let y0 = crop.cy - crop.side / 2.0;
    let raw = img.as_raw();
    let px = |x: i64, y: i64, c: usize| -> f64 {
        if x < 0 || y < 0 || x >= w || y >= h {
            0.0
        } else {
            f64::from(raw[((y * w + x) * 3) as usize + c])
        }
    };
    for (i, row) in out.chunks_exact_mut(n * 3).take(n).enumerate() {
        let fy = y0 + (i as f64 + 0.5) * step - 0.5;
        let (iy, ty) = (fy.floor(), fy - fy.floor());
        for (j, cell) in row.chunks_exact_mut(3).enumerate() {
            let fx = x0 + (j as f64 + 0.5) * step - 0.5;
            let (ix, tx) = (fx.floor(), fx - fx.floor());
            let (xa, ya) = (ix as i64, iy as i64);
            for (c, v) in cell.iter_mut().enumerate() {
                let top = px(xa, ya, c) * (1.0 - tx) + px(xa + 1, ya, c) * tx;
                let bot = px(xa, ya + 1, c) * (1.0 - tx) + px(xa + 1, ya + 1, c) * tx;
                *v = (top * (1.0 - ty) + bot * ty).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Which refiner to run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RefinerModel {
    /// The weights built into the binary (`weights/refiner.onnx`).
    Builtin,
    /// An ONNX file (`tools/train_refiner.py`'s output).
    File(std::path::PathBuf),
}

impl std::str::FromStr for RefinerModel {
    type Err = String;
    /// `builtin`, or a file's path.
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "" => Err("an empty refiner: `builtin` or an ONNX file".into()),
            "builtin" => Ok(RefinerModel::Builtin),
            p => Ok(RefinerModel::File(p.into())),
        }
    }
}

/// The upper-body refiner and its buffers.
pub struct Refiner {
    net: Box<dyn Backend>,
    bytes: Vec<u8>,
    input: Vec<f32>,
    outputs: Vec<Vec<f32>>,
    /// Whether the network reads BlazePose's joints as heat maps.
    heat: bool,
}

impl std::fmt::Debug for Refiner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Refiner").field("backend", &self.net.name()).finish()
    }
}

impl Refiner {
    /// A refiner from an ONNX file's bytes, on tract.
    pub fn from_onnx_bytes(bytes: &[u8]) -> Result<Refiner, InferError> {
        let net = Tract::from_onnx_bytes_sized(bytes, [1, 3, REFINE_SIDE, REFINE_SIDE])?;
        let heat = match net.input_shape() {
            [1, 3, h, w] if *h == REFINE_SIDE && *w == REFINE_SIDE => false,
            [1, 11, h, w] if *h == REFINE_SIDE && *w == REFINE_SIDE => true,
            s => {
                return Err(InferError(format!(
                    "a refiner takes [1, 3 or 11, {REFINE_SIDE}, {REFINE_SIDE}], not {s:?}"
                )))
            }
        };
        let channels = if heat { 11 } else { 3 };
        Ok(Refiner {
            net: Box::new(net),
            bytes: vec![0; REFINE_SIDE * REFINE_SIDE * 3],
            input: vec![0.0; REFINE_SIDE * REFINE_SIDE * channels],
            outputs: Vec::new(),
            heat,
        })
    }

    /// The refiner `m` names.
    pub fn open(m: &RefinerModel) -> Result<Refiner, InferError> {
        match m {
            RefinerModel::Builtin => Self::from_onnx_bytes(BUILTIN_REFINER),
            RefinerModel::File(p) => Self::load(p),
        }
    }

    /// A refiner from an ONNX file.
    pub fn load(path: &std::path::Path) -> Result<Refiner, InferError> {
        let b = crate::infer::read_model_file(path, MAX_REFINER_BYTES, "a refiner's", "")?;
        Self::from_onnx_bytes(&b).map_err(|e| InferError(format!("{}: {}", path.display(), e.0)))
    }

    /// The network's answer for the person `sk` of `img`: the joints of
    /// [`REFINED_JOINTS`] in frame pixels, or `None` when no crop is taken.
    pub fn joints(&mut self, img: &RgbImage, sk: &Skeleton) -> Result<Option<[[f64; 2]; 8]>, InferError> {
        let Some(crop) = Crop::of(sk) else {
            return Ok(None);
        };
        let mut bytes = std::mem::take(&mut self.bytes);
        sample(img, &crop, &mut bytes);
        let mut given = [None; 8];
        for (g, &b) in given.iter_mut().zip(&REFINED_JOINTS) {
            *g = sk.joints[b].map(|p| {
                let [u, v] = crop.to_unit(p.x, p.y);
                [u, v, p.c]
            });
        }
        let got = self.in_crop(&bytes, &given);
        self.bytes = bytes;
        Ok(Some(got?.map(|[u, v]| crop.to_frame(u, v))))
    }

    /// The network on a sampled crop (`REFINE_SIDE² × 3` bytes, as
    /// [`sample`] writes) with BlazePose's joints 1-8 in the crop's units
    /// and their confidences (`None` where missing): the joints in the
    /// crop's units.
    pub fn in_crop(&mut self, bytes: &[u8], given: &[Option<[f64; 3]>; 8]) -> Result<[[f64; 2]; 8], InferError> {
        let plane = REFINE_SIDE * REFINE_SIDE;
        if bytes.len() != plane * 3 {
            return Err(InferError(format!(
                "a crop of {} bytes, not {}",
                bytes.len(),
                plane * 3
            )));
        }
        for (i, px) in bytes.chunks_exact(3).enumerate() {
            for (c, &v) in px.iter().enumerate() {
                self.input[c * plane + i] = f32::from(v) / 255.0;
            }
        }
        // Where each output is an offset from, in crop units.
        let mut base = [[0.0f64; 2]; 8];
        if self.heat {
            let n = REFINE_SIDE;
            let (mut gx, mut gy) = ([0.0f32; REFINE_SIDE], [0.0f32; REFINE_SIDE]);
            for (k, g) in given.iter().enumerate() {
                let map = &mut self.input[(3 + k) * plane..(4 + k) * plane];
                let Some([u, v, c]) = *g else {
                    map.fill(0.0);
                    continue;
                };
                base[k] = [u, v];
                let (px, py) = ((u + 0.5) * n as f64, (v + 0.5) * n as f64);
                let gauss = |i: usize, at: f64| {
                    let d = i as f64 + 0.5 - at;
                    (-d * d / (2.0 * HEAT_SIGMA_PX * HEAT_SIGMA_PX)).exp() as f32
                };
                for i in 0..n {
                    gx[i] = gauss(i, px);
                    gy[i] = gauss(i, py) * c as f32;
                }
                for (row, y) in map.chunks_exact_mut(n).zip(gy) {
                    for (q, x) in row.iter_mut().zip(gx) {
                        *q = y * x;
                    }
                }
            }
        }
        self.net.run(&self.input, &mut self.outputs)?;
        let out = self
            .outputs
            .first()
            .filter(|o| o.len() == 16)
            .ok_or_else(|| InferError("the refiner gives other than 16 numbers".into()))?;
        let mut j = [[0.0; 2]; 8];
        for (k, q) in j.iter_mut().enumerate() {
            let (u, v) = (
                base[k][0] + f64::from(out[2 * k]),
                base[k][1] + f64::from(out[2 * k + 1]),
            );
            if !(u.is_finite() && v.is_finite()) {
                return Err(InferError("the refiner gives a number that is not finite".into()));
            }
            *q = [u, v];
        }
        Ok(j)
    }

    /// Moves the joints of [`APPLIED_JOINTS`] that `sk` has to where the
    /// network puts them (a joint BlazePose did not give stays missing;
    /// confidences are kept). Whether anything moved.
    pub fn refine(&mut self, img: &RgbImage, sk: &mut Skeleton) -> Result<bool, InferError> {
        let Some(j) = self.joints(img, sk)? else {
            return Ok(false);
        };
        for (k, &b) in REFINED_JOINTS.iter().enumerate() {
            if !APPLIED_JOINTS.contains(&b) {
                continue;
            }
            if let Some(p) = sk.joints[b] {
                sk.joints[b] = Some(Keypoint {
                    x: j[k][0],
                    y: j[k][1],
                    c: p.c,
                });
            }
        }
        Ok(true)
    }
}

/// How far short of the rig's wrist the heavy model puts the wrist of a
/// foreshortened arm once the refiner has placed the shoulders and the
/// torso (`base − slope · f` torso lengths, as
/// [`crate::blazepose::WRIST_REACH_HEAVY`] for the heavy model alone): the
/// same 400 rendered people, measured in the refined keypoints' definition
/// (the arm from the refined shoulder, f against the refined torso;
/// Theil-Sen over the 164 arms with the wrist in sight and f under 0.9 of
/// 374 found; `ARM_WIDE=1 ARM_REFINER=1 cargo run --release -p
/// deixis-pipeline --example arm_direction -- 400 8`; medians by quarter
/// of f: 0.047, 0.026, -0.026, -0.035 torso lengths). The same run puts the
/// rig's pointing shoulder 0.013 of the half shoulder line beyond the
/// refined one (median; 0.112 beyond BlazePose's), which is why the refined
/// logs name no `shoulder_out`.
pub const WRIST_REACH_HEAVY_REFINED: WristReach = WristReach {
    base: 0.105,
    slope: 0.137,
};

/// The keypoint definition of a log whose joints of [`APPLIED_JOINTS`] the
/// refiner placed after `model`: those are the rig's joints themselves, so
/// no shoulder drop or widening is named; the elbows and wrists are still
/// `model`'s, with the wrist reach measured against the refined shoulders
/// and torso ([`WRIST_REACH_HEAVY_REFINED`] for the heavy model; none for
/// the full model, for which nothing was measured).
pub fn keypoints(model: crate::blazepose::LandmarkModel) -> deixis_core::log::Keypoints {
    deixis_core::log::Keypoints {
        estimator: Some(format!("blazepose-{}+refiner", model.name())),
        shoulder_drop: 0.0,
        shoulder_out: 0.0,
        wrist_reach: match model {
            crate::blazepose::LandmarkModel::Heavy => Some(WRIST_REACH_HEAVY_REFINED),
            crate::blazepose::LandmarkModel::Full => None,
        },
        ..model.keypoints()
    }
}
