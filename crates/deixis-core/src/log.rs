//! The observation log (`deixis-observations`, version 1), ground truth and
//! decision files, exactly as `spec/observation-log.md` defines them.
//!
//! Reading is strict: a malformed line is an error naming its line number and
//! field, and nothing is dropped silently. Unknown fields are ignored.

use crate::calibration::Calibration;
use crate::camera::Camera;
use crate::error::FormatError;
use crate::json::{
    as_array, as_f64, as_object, finite, join, keypoints_json, opt_str, parse_keypoints, req, req_f64, At,
};
use crate::skeleton::Skeleton;
use serde_json::{json, Map, Value};

/// The format name on line 1.
pub const FORMAT: &str = "deixis-observations";
/// The format version this crate reads and writes.
pub const VERSION: u64 = 1;

/// Line 1 of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct Header {
    /// Intrinsics of the image the keypoints refer to.
    pub camera: Camera,
    /// The user's calibration, when the log carries one.
    pub calibration: Option<Calibration>,
    /// What the keypoints are, when their producer says (the pose stage
    /// does): how its shoulder keypoint relates to the arm's pivot.
    pub keypoints: Option<Keypoints>,
    /// Free-form metadata, kept as written.
    pub meta: Option<Value>,
}

/// The largest [`Keypoints::shoulder_drop`] a log may give: half a torso.
pub const MAX_SHOULDER_DROP: f64 = 0.5;

/// The header's optional `keypoints` object: the keypoint definition of the
/// pose estimator that wrote the log.
///
/// OpenPose and BlazePose mark the shoulder at the top of the shoulder's
/// outline; the arm turns about the humeral head, below it. Seen on rendered
/// people whose joints are known, BlazePose's shoulder sits a fairly
/// constant fraction of the torso above the joint (README, "From pixels to
/// decision"). `fused-ray` casts its ray from the pivot: the shoulder moved
/// down the torso (neck → mid-hip in the image) by `shoulder_drop` of its
/// length. A log without the object (the simulator's skeletons are the
/// joints themselves, an import does not know) means 0.
#[derive(Debug, Clone, PartialEq)]
pub struct Keypoints {
    /// The estimator, free text (`"blazepose-heavy"`).
    pub estimator: Option<String>,
    /// The arm's pivot below the shoulder keypoint, in torso lengths
    /// (0 to [`MAX_SHOULDER_DROP`]).
    pub shoulder_drop: f64,
    /// The name of a shipped arm fit ([`crate::arm_fit::ArmFit::builtins`])
    /// that takes this estimator's shoulders and wrists to the arm's joints;
    /// where a log names one, `fused-ray` casts its ray from the fitted
    /// joints in place of the shoulder drop.
    pub arm_fit: Option<String>,
    /// How far short of the wrist joint, along the arm in the image, this
    /// estimator puts the wrist keypoint of a foreshortened arm
    /// ([`WristReach`]); `None` when not said.
    pub wrist_reach: Option<WristReach>,
    /// How far beyond this estimator's shoulder keypoints the arm's pivots
    /// lie along the shoulder line (away from the shoulders' midpoint), as a
    /// share of half the line (0 to [`MAX_SHOULDER_DROP`]; 0 when not said):
    /// `fused-ray` widens the shoulders by it first.
    pub shoulder_out: f64,
}

/// A pose estimator's wrist on a foreshortened arm, short of the joint along
/// the arm by `base − slope · f` torso lengths (never less than 0, at most
/// [`MAX_SHOULDER_DROP`]), where `f` is the arm's image length over the
/// torso's, divided by the calibration's (the T-pose's) same ratio.
/// `fused-ray` moves the wrists out by it before the shoulder drop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WristReach {
    /// Torso lengths at f = 0.
    pub base: f64,
    /// Torso lengths less per unit of f.
    pub slope: f64,
}

impl WristReach {
    /// Torso lengths the wrist is short by at foreshortening `f`.
    pub fn at(&self, f: f64) -> f64 {
        (self.base - self.slope * f).clamp(0.0, MAX_SHOULDER_DROP)
    }
}

impl Header {
    /// How far the arm's pivots lie beyond the shoulder keypoints along the
    /// shoulder line, as a share of half of it (0 when not said).
    pub fn shoulder_out(&self) -> f64 {
        self.keypoints.as_ref().map_or(0.0, |k| k.shoulder_out)
    }

    /// The estimator's wrist on a foreshortened arm, if the log says.
    pub fn wrist_reach(&self) -> Option<WristReach> {
        self.keypoints.as_ref().and_then(|k| k.wrist_reach)
    }

    /// The shoulder keypoint's drop to the arm's pivot (0 when not said).
    pub fn shoulder_drop(&self) -> f64 {
        self.keypoints.as_ref().map_or(0.0, |k| k.shoulder_drop)
    }

    /// The user's arm as the ray should be cast from it, in the log's own
    /// keypoint definition: the shipped arm fit the log names applied, or
    /// else the shoulders moved down by the drop it gives (unchanged when
    /// it says neither).
    pub fn arm_pivots(&self, user: &crate::skeleton::Skeleton, cal: Option<&Calibration>) -> crate::skeleton::Skeleton {
        use crate::skeleton::joint;
        let widened = user.shoulders_widened(self.shoulder_out());
        let user = &widened;
        match self.arm_fit() {
            Some(fit) => fit.apply(user),
            None => match (self.wrist_reach(), cal) {
                (Some(r), Some(cal)) => {
                    let full = |s, e, w| {
                        let t = cal.d18_px();
                        (t > 1e-9).then(|| (cal.d_px(s, e) + cal.d_px(e, w)) / t)
                    };
                    let sides = [
                        full(joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST),
                        full(joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST),
                    ];
                    user.wrists_reached(sides, |f| r.at(f))
                        .shoulders_lowered(self.shoulder_drop())
                }
                _ => user.shoulders_lowered(self.shoulder_drop()),
            },
        }
    }

    /// The calibration as the arm of [`Header::arm_pivots`] is measured: with
    /// the arm fit the log names, its arms rescaled to the fit's joints
    /// ([`crate::arm_fit::ArmFit::calibration`]); else as it is.
    pub fn arm_calibration<'a>(&self, cal: &'a Calibration) -> std::borrow::Cow<'a, Calibration> {
        match self.arm_fit() {
            Some(fit) => std::borrow::Cow::Owned(fit.calibration(cal)),
            None => std::borrow::Cow::Borrowed(cal),
        }
    }

    /// The shipped arm fit the log names, if any.
    pub fn arm_fit(&self) -> Option<&'static crate::arm_fit::ArmFit> {
        self.keypoints
            .as_ref()
            .and_then(|k| k.arm_fit.as_deref())
            .and_then(crate::arm_fit::ArmFit::builtin)
    }
}

/// A detected window box in pixels, `x1 < x2`, `y1 < y2`.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowBox {
    /// Left, px.
    pub x1: f64,
    /// Top, px.
    pub y1: f64,
    /// Right, px.
    pub x2: f64,
    /// Bottom, px.
    pub y2: f64,
    /// Detector score, when given.
    pub score: Option<f64>,
    /// Stable identity, when the producer knows it.
    pub id: Option<String>,
}

impl WindowBox {
    /// Whether (x, y) lies in the box (edges included).
    #[inline]
    pub fn contains(&self, x: f64, y: f64) -> bool {
        x >= self.x1 && x <= self.x2 && y >= self.y1 && y <= self.y2
    }
    /// Centre, px.
    #[inline]
    pub fn centre(&self) -> [f64; 2] {
        [(self.x1 + self.x2) * 0.5, (self.y1 + self.y2) * 0.5]
    }
    /// Intersection over union with another box.
    pub fn iou(&self, o: &WindowBox) -> f64 {
        let w = (self.x2.min(o.x2) - self.x1.max(o.x1)).max(0.0);
        let h = (self.y2.min(o.y2) - self.y1.max(o.y1)).max(0.0);
        let inter = w * h;
        let union = (self.x2 - self.x1) * (self.y2 - self.y1) + (o.x2 - o.x1) * (o.y2 - o.y1) - inter;
        if union > 0.0 {
            inter / union
        } else {
            0.0
        }
    }
}

/// A SLAM map point seen in the frame: pixel position and camera-frame depth
/// in the SLAM's own, unknown scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapPoint {
    /// u, px.
    pub u: f64,
    /// v, px.
    pub v: f64,
    /// Depth (camera z), SLAM units.
    pub depth: f64,
}

/// The camera's pose in the SLAM's world for one frame (`world_from_camera`:
/// a point in the camera frame, x right, y down, z ahead, to the world),
/// in the SLAM's map units, as TUM trajectories write it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// The camera centre in the world, map units.
    pub t: [f64; 3],
    /// The rotation as a unit quaternion `[x, y, z, w]`.
    pub q: [f64; 4],
}

/// One frame of a log.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Frame {
    /// The trial (decision window) the frame belongs to.
    pub trial: Option<String>,
    /// Time, seconds.
    pub t: f64,
    /// Every skeleton the pose estimator saw.
    pub people: Vec<Skeleton>,
    /// Window boxes.
    pub windows: Vec<WindowBox>,
    /// Current-frame map points.
    pub map_points: Vec<MapPoint>,
    /// The SLAM's pose of the camera, when it has one (optional).
    pub world_from_camera: Option<CameraPose>,
}

/// A whole observation log.
#[derive(Debug, Clone, PartialEq)]
pub struct Log {
    /// Line 1.
    pub header: Header,
    /// Lines 2..n.
    pub frames: Vec<Frame>,
}

fn parse_line(line: &str, lineno: usize) -> Result<Value, FormatError> {
    serde_json::from_str::<Value>(line).map_err(|e| FormatError::line(lineno, "-", format!("not valid JSON: {e}")))
}

fn line_object(v: &Value, lineno: usize) -> Result<&Map<String, Value>, FormatError> {
    as_object(
        v,
        At {
            line: lineno,
            field: "-",
        },
    )
}

/// An optional share of the keypoints' header (`shoulder_drop`,
/// `shoulder_out`, `wrist_reach`'s terms): `None` when absent or null, else
/// a number from 0 to [`MAX_SHOULDER_DROP`] (`unit` names it in the error).
fn share(
    obj: &serde_json::Map<String, Value>,
    key: &str,
    lineno: usize,
    prefix: &str,
    unit: &str,
) -> Result<Option<f64>, FormatError> {
    if matches!(obj.get(key), None | Some(Value::Null)) {
        return Ok(None);
    }
    let v = req_f64(obj, key, lineno, prefix)?;
    if !(0.0..=MAX_SHOULDER_DROP).contains(&v) {
        return Err(FormatError::line(
            lineno,
            format!("{prefix}.{key}"),
            format!("expected 0 to {MAX_SHOULDER_DROP} {unit}, found {v}"),
        ));
    }
    Ok(Some(v))
}

/// Parses the header line.
pub fn parse_header(line: &str, lineno: usize) -> Result<Header, FormatError> {
    let v = parse_line(line, lineno)?;
    let o = line_object(&v, lineno)?;
    match o.get("format") {
        Some(Value::String(s)) if s == FORMAT => {}
        Some(other) => {
            return Err(FormatError::line(
                lineno,
                "format",
                format!("expected \"{FORMAT}\", found {other}"),
            ));
        }
        None => {
            return Err(FormatError::line(
                lineno,
                "format",
                format!(
                    "missing: line 1 must be the header {{\"format\": \"{FORMAT}\", \"version\": 1, \"camera\": …}}"
                ),
            ))
        }
    }
    match o.get("version").and_then(Value::as_u64) {
        Some(VERSION) => {}
        _ => return Err(FormatError::line(lineno, "version", format!("expected {VERSION}"))),
    }
    let cam = as_object(
        req(o, "camera", lineno, "")?,
        At {
            line: lineno,
            field: "camera",
        },
    )?;
    let camera = parse_camera(cam, lineno)?;
    let calibration = match o.get("calibration") {
        None | Some(Value::Null) => None,
        Some(c) => Some(Calibration::from_json(c, lineno, "calibration")?),
    };
    let keypoints = match o.get("keypoints") {
        None | Some(Value::Null) => None,
        Some(k) => {
            let k = as_object(
                k,
                At {
                    line: lineno,
                    field: "keypoints",
                },
            )?;
            let drop = share(k, "shoulder_drop", lineno, "keypoints", "torso lengths")?.unwrap_or(0.0);
            let wrist_reach = match k.get("wrist_reach") {
                None | Some(Value::Null) => None,
                Some(r) => {
                    let r = as_object(
                        r,
                        At {
                            line: lineno,
                            field: "keypoints.wrist_reach",
                        },
                    )?;
                    let mut v = [0.0; 2];
                    for (slot, name) in v.iter_mut().zip(["base", "slope"]) {
                        // Both are required: absent, `req_f64` names it.
                        *slot = match share(r, name, lineno, "keypoints.wrist_reach", "torso lengths")? {
                            Some(x) => x,
                            None => req_f64(r, name, lineno, "keypoints.wrist_reach")?,
                        };
                    }
                    Some(WristReach {
                        base: v[0],
                        slope: v[1],
                    })
                }
            };
            let shoulder_out =
                share(k, "shoulder_out", lineno, "keypoints", "of the half shoulder line")?.unwrap_or(0.0);
            let arm_fit = opt_str(k, "arm_fit", lineno, "keypoints")?;
            if let Some(name) = &arm_fit {
                if crate::arm_fit::ArmFit::builtin(name).is_none() {
                    let known: Vec<&str> = crate::arm_fit::ArmFit::builtins()
                        .iter()
                        .map(|f| f.name.as_str())
                        .collect();
                    return Err(FormatError::line(
                        lineno,
                        "keypoints.arm_fit",
                        format!("no shipped arm fit is named {name:?} (this build has {known:?})"),
                    ));
                }
            }
            Some(Keypoints {
                estimator: opt_str(k, "estimator", lineno, "keypoints")?,
                shoulder_drop: drop,
                arm_fit,
                wrist_reach,
                shoulder_out,
            })
        }
    };
    Ok(Header {
        camera,
        calibration,
        keypoints,
        meta: o.get("meta").cloned(),
    })
}

fn parse_camera(cam: &Map<String, Value>, lineno: usize) -> Result<Camera, FormatError> {
    let size = |k: &str| -> Result<u32, FormatError> {
        let x = req_f64(cam, k, lineno, "camera")?;
        crate::camera::pixel_size(x).ok_or_else(|| {
            FormatError::line(
                lineno,
                join("camera", k),
                format!("expected a positive whole number of pixels, found {x}"),
            )
        })
    };
    let camera = Camera {
        width: size("width")?,
        height: size("height")?,
        fx: req_f64(cam, "fx", lineno, "camera")?,
        fy: req_f64(cam, "fy", lineno, "camera")?,
        cx: req_f64(cam, "cx", lineno, "camera")?,
        cy: req_f64(cam, "cy", lineno, "camera")?,
    };
    camera.validate().map_err(|m| FormatError::line(lineno, "camera", m))?;
    Ok(camera)
}

/// The largest |t| of a frame, seconds: Unix time (1.8e9 s in 2027) fits,
/// and f64 still resolves microseconds there; at 1e20 s it resolves 16 384 s.
pub const MAX_T_S: f64 = 1e10;

/// Parses a frame line.
pub fn parse_frame(line: &str, lineno: usize) -> Result<Frame, FormatError> {
    let v = parse_line(line, lineno)?;
    let o = line_object(&v, lineno)?;
    let trial = opt_str(o, "trial", lineno, "")?;
    let t = req_f64(o, "t", lineno, "")?;
    if t.abs() > MAX_T_S {
        return Err(FormatError::line(
            lineno,
            "t",
            format!("expected seconds within ±{MAX_T_S:e} (the clock's resolution is lost beyond), found {t}"),
        ));
    }
    let mut frame = Frame {
        trial,
        t,
        ..Frame::default()
    };
    if let Some(p) = o.get("people") {
        for (i, person) in as_array(
            p,
            At {
                line: lineno,
                field: "people",
            },
        )?
        .iter()
        .enumerate()
        {
            let pf = format!("people[{i}]");
            let po = as_object(
                person,
                At {
                    line: lineno,
                    field: &pf,
                },
            )?;
            let kf = format!("{pf}.pose_keypoints_2d");
            let k = po
                .get("pose_keypoints_2d")
                .ok_or_else(|| FormatError::line(lineno, &kf, "missing required field"))?;
            frame.people.push(parse_keypoints(k, lineno, &kf)?);
        }
    }
    if let Some(w) = o.get("windows") {
        for (i, b) in as_array(
            w,
            At {
                line: lineno,
                field: "windows",
            },
        )?
        .iter()
        .enumerate()
        {
            let bf = format!("windows[{i}]");
            let bo = as_object(
                b,
                At {
                    line: lineno,
                    field: &bf,
                },
            )?;
            let x1 = req_f64(bo, "x1", lineno, &bf)?;
            let y1 = req_f64(bo, "y1", lineno, &bf)?;
            let x2 = req_f64(bo, "x2", lineno, &bf)?;
            let y2 = req_f64(bo, "y2", lineno, &bf)?;
            if x2 <= x1 {
                return Err(FormatError::line(
                    lineno,
                    format!("{bf}.x2"),
                    format!("x2 ({x2}) must be greater than x1 ({x1})"),
                ));
            }
            if y2 <= y1 {
                return Err(FormatError::line(
                    lineno,
                    format!("{bf}.y2"),
                    format!("y2 ({y2}) must be greater than y1 ({y1})"),
                ));
            }
            let score = match bo.get("score") {
                None | Some(Value::Null) => None,
                Some(s) => {
                    let f = format!("{bf}.score");
                    Some(as_f64(
                        s,
                        At {
                            line: lineno,
                            field: &f,
                        },
                    )?)
                }
            };
            let id = opt_str(bo, "id", lineno, &bf)?;
            frame.windows.push(WindowBox {
                x1,
                y1,
                x2,
                y2,
                score,
                id,
            });
        }
    }
    if let Some(m) = o.get("map_points") {
        for (i, p) in as_array(
            m,
            At {
                line: lineno,
                field: "map_points",
            },
        )?
        .iter()
        .enumerate()
        {
            let pf = format!("map_points[{i}]");
            let a = as_array(
                p,
                At {
                    line: lineno,
                    field: &pf,
                },
            )?;
            if a.len() != 3 {
                return Err(FormatError::line(
                    lineno,
                    &pf,
                    format!("expected [u, v, depth], found {} numbers", a.len()),
                ));
            }
            let mut x = [0.0; 3];
            for (k, val) in a.iter().enumerate() {
                let f = format!("{pf}[{k}]");
                x[k] = as_f64(
                    val,
                    At {
                        line: lineno,
                        field: &f,
                    },
                )?;
            }
            if x[2] <= 0.0 {
                return Err(FormatError::line(
                    lineno,
                    format!("{pf}[2]"),
                    format!("depth must be positive, found {}", x[2]),
                ));
            }
            frame.map_points.push(MapPoint {
                u: x[0],
                v: x[1],
                depth: x[2],
            });
        }
    }
    match o.get("world_from_camera") {
        None | Some(Value::Null) => {}
        Some(v) => frame.world_from_camera = Some(parse_camera_pose(v, lineno)?),
    }
    Ok(frame)
}

/// `{"t": [x, y, z], "q": [qx, qy, qz, qw]}`; the quaternion must have unit
/// length within 1e-3 (it is then normalised).
fn parse_camera_pose(v: &Value, lineno: usize) -> Result<CameraPose, FormatError> {
    const FIELD: &str = "world_from_camera";
    let o = as_object(
        v,
        At {
            line: lineno,
            field: FIELD,
        },
    )?;
    let numbers = |key: &str, n: usize, what: &str| -> Result<Vec<f64>, FormatError> {
        let f = format!("{FIELD}.{key}");
        let a = o
            .get(key)
            .ok_or_else(|| FormatError::line(lineno, &f, "missing required field"))?;
        let a = as_array(
            a,
            At {
                line: lineno,
                field: &f,
            },
        )?;
        if a.len() != n {
            return Err(FormatError::line(
                lineno,
                &f,
                format!("expected {what}, found {} numbers", a.len()),
            ));
        }
        a.iter()
            .enumerate()
            .map(|(k, x)| {
                let fk = format!("{f}[{k}]");
                as_f64(
                    x,
                    At {
                        line: lineno,
                        field: &fk,
                    },
                )
            })
            .collect()
    };
    let t = numbers("t", 3, "[x, y, z]")?;
    let q = numbers("q", 4, "[qx, qy, qz, qw]")?;
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > 1e-3 {
        return Err(FormatError::line(
            lineno,
            format!("{FIELD}.q"),
            format!("a rotation is a unit quaternion, this one has length {n}"),
        ));
    }
    Ok(CameraPose {
        t: [t[0], t[1], t[2]],
        q: [q[0] / n, q[1] / n, q[2] / n, q[3] / n],
    })
}

/// Reads a log line by line, as a live stream arrives, with the same checks
/// as [`read_log`]: the first non-blank line must be the header (a UTF-8
/// byte-order mark before it is skipped), time must not go backwards within
/// a trial, and a trial's frames are consecutive (a trial that comes back
/// after another would be decided twice).
#[derive(Debug, Clone, Default)]
pub struct StreamReader {
    lineno: usize,
    header: Option<Header>,
    last: Option<(Option<String>, f64)>,
    /// Trials already ended, with the line of their last frame.
    ended: std::collections::HashMap<String, usize>,
    last_line: usize,
}

/// What a line of a log was.
#[derive(Debug, Clone, PartialEq)]
pub enum Line {
    /// A blank line.
    Blank,
    /// The header (line 1).
    Header(Box<Header>),
    /// A frame.
    Frame(Frame),
}

impl StreamReader {
    /// The header, once read.
    pub fn header(&self) -> Option<&Header> {
        self.header.as_ref()
    }

    /// Parses the next line.
    pub fn line(&mut self, text: &str) -> Result<Line, FormatError> {
        self.lineno += 1;
        let n = self.lineno;
        if text.trim().is_empty() {
            return Ok(Line::Blank);
        }
        if self.header.is_none() {
            let h = parse_header(text.strip_prefix('\u{feff}').unwrap_or(text), n)?;
            self.header = Some(h.clone());
            return Ok(Line::Header(Box::new(h)));
        }
        let f = parse_frame(text, n)?;
        if let Some((trial, t)) = &self.last {
            if *trial == f.trial && f.t < *t {
                return Err(FormatError::line(
                    n,
                    "t",
                    format!("time goes backwards within a trial ({} after {t})", f.t),
                ));
            }
            if *trial != f.trial {
                if let Some(name) = &f.trial {
                    if let Some(&at) = self.ended.get(name) {
                        return Err(FormatError::line(
                            n,
                            "trial",
                            format!(
                                "trial `{name}` comes back after other frames (it ended at line {at}): a trial's frames must be consecutive"
                            ),
                        ));
                    }
                }
                if let Some(name) = trial {
                    self.ended.insert(name.clone(), self.last_line);
                }
            }
        }
        self.last = Some((f.trial.clone(), f.t));
        self.last_line = n;
        Ok(Line::Frame(f))
    }
}

/// Reads a whole log. An empty log, a missing header or a decreasing time
/// within a trial are errors.
pub fn read_log(text: &str) -> Result<Log, FormatError> {
    let mut r = StreamReader::default();
    let mut frames = Vec::new();
    for l in text.lines() {
        if let Line::Frame(f) = r.line(l)? {
            frames.push(f);
        }
    }
    let header = r
        .header
        .ok_or_else(|| FormatError::file("observation log", "the log is empty: line 1 must be the header"))?;
    Ok(Log { header, frames })
}

/// The header as a JSON line (no trailing newline).
pub fn header_to_json(h: &Header) -> String {
    let c = &h.camera;
    let mut o = Map::new();
    o.insert("format".into(), json!(FORMAT));
    o.insert("version".into(), json!(VERSION));
    o.insert(
        "camera".into(),
        json!({"width": c.width, "height": c.height, "fx": finite(c.fx), "fy": finite(c.fy), "cx": finite(c.cx), "cy": finite(c.cy)}),
    );
    if let Some(cal) = &h.calibration {
        o.insert("calibration".into(), cal.to_json());
    }
    if let Some(k) = &h.keypoints {
        let mut ko = Map::new();
        if let Some(e) = &k.estimator {
            ko.insert("estimator".into(), json!(e));
        }
        ko.insert("shoulder_drop".into(), finite(k.shoulder_drop));
        if let Some(a) = &k.arm_fit {
            ko.insert("arm_fit".into(), json!(a));
        }
        if k.shoulder_out != 0.0 {
            ko.insert("shoulder_out".into(), finite(k.shoulder_out));
        }
        if let Some(r) = k.wrist_reach {
            ko.insert(
                "wrist_reach".into(),
                json!({"base": finite(r.base), "slope": finite(r.slope)}),
            );
        }
        o.insert("keypoints".into(), Value::Object(ko));
    }
    if let Some(m) = &h.meta {
        o.insert("meta".into(), m.clone());
    }
    Value::Object(o).to_string()
}

/// A frame as a JSON line (no trailing newline).
pub fn frame_to_json(f: &Frame) -> String {
    let mut o = Map::new();
    if let Some(t) = &f.trial {
        o.insert("trial".into(), json!(t));
    }
    o.insert("t".into(), finite(f.t));
    o.insert(
        "people".into(),
        Value::Array(
            f.people
                .iter()
                .map(|p| json!({"pose_keypoints_2d": keypoints_json(p)}))
                .collect(),
        ),
    );
    o.insert(
        "windows".into(),
        Value::Array(
            f.windows
                .iter()
                .map(|b| {
                    let mut m = Map::new();
                    m.insert("x1".into(), finite(b.x1));
                    m.insert("y1".into(), finite(b.y1));
                    m.insert("x2".into(), finite(b.x2));
                    m.insert("y2".into(), finite(b.y2));
                    if let Some(s) = b.score {
                        m.insert("score".into(), finite(s));
                    }
                    if let Some(id) = &b.id {
                        m.insert("id".into(), json!(id));
                    }
                    Value::Object(m)
                })
                .collect(),
        ),
    );
    o.insert(
        "map_points".into(),
        Value::Array(
            f.map_points
                .iter()
                .map(|p| json!([finite(p.u), finite(p.v), finite(p.depth)]))
                .collect(),
        ),
    );
    if let Some(c) = &f.world_from_camera {
        o.insert(
            "world_from_camera".into(),
            json!({"t": c.t.map(finite), "q": c.q.map(finite)}),
        );
    }
    Value::Object(o).to_string()
}

/// Writes a whole log as text.
pub fn write_log(log: &Log) -> String {
    let mut s = header_to_json(&log.header);
    s.push('\n');
    for f in &log.frames {
        s.push_str(&frame_to_json(f));
        s.push('\n');
    }
    s
}

/// One line of `truth.jsonl`.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    /// Trial name.
    pub trial: String,
    /// The window pointed at, or `None`.
    pub window: Option<String>,
    /// Row label, when given.
    pub row: Option<i64>,
    /// Experiment label, when given.
    pub experiment: Option<String>,
    /// Whether the body hid the pointing arm's wrist from the camera in
    /// most of the trial's frames (pixel-level runs say so; `None`
    /// elsewhere, and for a trial with no pointing arm).
    pub arm_hidden: Option<bool>,
}

/// Reads a truth file.
pub fn read_truth(text: &str) -> Result<Vec<Truth>, FormatError> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let n = i + 1;
        let v = parse_line(l, n)?;
        let o = line_object(&v, n)?;
        let trial =
            opt_str(o, "trial", n, "")?.ok_or_else(|| FormatError::line(n, "trial", "missing required field"))?;
        if !o.contains_key("window") {
            return Err(FormatError::line(
                n,
                "window",
                "missing required field (null for no window)",
            ));
        }
        let window = opt_str(o, "window", n, "")?;
        let row = match o.get("row") {
            None | Some(Value::Null) => None,
            Some(r) => Some(
                r.as_i64()
                    .ok_or_else(|| FormatError::line(n, "row", "expected a whole number"))?,
            ),
        };
        let experiment = opt_str(o, "experiment", n, "")?;
        let arm_hidden = match o.get("arm_hidden") {
            None | Some(Value::Null) => None,
            Some(h) => Some(
                h.as_bool()
                    .ok_or_else(|| FormatError::line(n, "arm_hidden", "expected true or false"))?,
            ),
        };
        out.push(Truth {
            trial,
            window,
            row,
            experiment,
            arm_hidden,
        });
    }
    Ok(out)
}

/// A truth line as JSON.
pub fn truth_to_json(t: &Truth) -> String {
    let mut o = Map::new();
    o.insert("trial".into(), json!(t.trial));
    o.insert("window".into(), json!(t.window));
    if let Some(r) = t.row {
        o.insert("row".into(), json!(r));
    }
    if let Some(e) = &t.experiment {
        o.insert("experiment".into(), json!(e));
    }
    if let Some(h) = t.arm_hidden {
        o.insert("arm_hidden".into(), json!(h));
    }
    Value::Object(o).to_string()
}

/// One decision, as `deixis select` prints it.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Trial (or window) name.
    pub trial: String,
    /// Method name.
    pub method: String,
    /// The selected window, or `None`.
    pub window: Option<String>,
    /// Frames in the decision window.
    pub frames: usize,
    /// Votes per candidate (`"none"` for none), sorted by name.
    pub votes: Vec<(String, usize)>,
    /// The method's pointed image point for the trial, when it has one.
    pub target_px: Option<[f64; 2]>,
    /// The chosen window's centre on the facade, camera coordinates (x right,
    /// y down, z forward), metres, when the method knows it (`fused-ray`):
    /// where the drone should fly. Not a field of the spec's decision line;
    /// [`decision_to_json_3d`] writes it.
    pub window_camera_m: Option<[f64; 3]>,
    /// What the user's skeletons showed (`fused-ray`): whether they pointed,
    /// with which arm, and where they faced. Added to the decision line as
    /// `pointing`, `arm` and `facing` (readers of the spec ignore them).
    pub gesture: Option<crate::gesture::Assessment>,
    /// How sure the decision is ([`crate::confidence`]): added to the
    /// decision line as `p_window` (its window right; null for none),
    /// `p_none` (no window pointed at) and `confidence` (the decision right).
    pub confidence: Option<crate::confidence::Confidence>,
    /// The hold decided, by the log's clock (first and last frame, s), when
    /// the decision is of a pointing hold found on an untrimmed stream
    /// ([`crate::hold`]): added as `t_start` and `t_end`.
    pub span_s: Option<[f64; 2]>,
}

/// A decision as a JSON line.
pub fn decision_to_json(d: &Decision) -> String {
    let mut votes = Map::new();
    for (k, v) in &d.votes {
        votes.insert(k.clone(), json!(v));
    }
    let mut o = Map::new();
    o.insert("trial".into(), json!(d.trial));
    o.insert("method".into(), json!(d.method));
    o.insert("window".into(), json!(d.window));
    o.insert("frames".into(), json!(d.frames));
    o.insert("votes".into(), Value::Object(votes));
    o.insert(
        "target_px".into(),
        d.target_px.map_or(Value::Null, |p| json!([finite(p[0]), finite(p[1])])),
    );
    if let Some(g) = &d.gesture {
        o.insert("pointing".into(), json!(g.pointing));
        o.insert(
            "arm".into(),
            json!(g.arm.map(|a| match a {
                crate::skeleton::Arm::Right => "right",
                crate::skeleton::Arm::Left => "left",
            })),
        );
        o.insert("facing".into(), json!(g.facing.name()));
    }
    if let Some([t0, t1]) = d.span_s {
        o.insert("t_start".into(), finite(t0));
        o.insert("t_end".into(), finite(t1));
    }
    if let Some(c) = &d.confidence {
        o.insert("p_window".into(), c.window.map_or(Value::Null, finite));
        o.insert("p_none".into(), json!(finite(c.none)));
        o.insert("confidence".into(), json!(finite(c.of_decision())));
    }
    Value::Object(o).to_string()
}

/// A decision as a JSON line with `window_camera_m` added (null when unknown).
pub fn decision_to_json_3d(d: &Decision) -> String {
    let mut v: Value = serde_json::from_str(&decision_to_json(d)).unwrap_or(Value::Null);
    if let Value::Object(o) = &mut v {
        o.insert(
            "window_camera_m".into(),
            d.window_camera_m
                .map_or(Value::Null, |p| json!([finite(p[0]), finite(p[1]), finite(p[2])])),
        );
    }
    v.to_string()
}

/// A decision line as `eval` reads it.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionLine {
    /// The trial (or hold) decided.
    pub trial: String,
    /// The window decided, or `None`.
    pub window: Option<String>,
    /// The decision's `confidence` (the probability that it is right),
    /// when the line carries one.
    pub confidence: Option<f64>,
}

/// Reads a decisions file (only `trial` and `window` are needed; a
/// `confidence` must be a probability when given).
pub fn read_decisions(text: &str) -> Result<Vec<DecisionLine>, FormatError> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let n = i + 1;
        let v = parse_line(l, n)?;
        let o = line_object(&v, n)?;
        let trial =
            opt_str(o, "trial", n, "")?.ok_or_else(|| FormatError::line(n, "trial", "missing required field"))?;
        if !o.contains_key("window") {
            return Err(FormatError::line(n, "window", "missing required field (null for none)"));
        }
        let confidence = match o.get("confidence") {
            None | Some(Value::Null) => None,
            Some(c) => {
                let p = as_f64(
                    c,
                    At {
                        line: n,
                        field: "confidence",
                    },
                )?;
                if !(0.0..=1.0).contains(&p) {
                    return Err(FormatError::line(
                        n,
                        "confidence",
                        format!("{p} is not a probability (0 to 1)"),
                    ));
                }
                Some(p)
            }
        };
        out.push(DecisionLine {
            trial,
            window: opt_str(o, "window", n, "")?,
            confidence,
        });
    }
    Ok(out)
}
