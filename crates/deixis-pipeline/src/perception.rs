//! Per-frame perception: one frame in, one observation-log frame out —
//! people (BlazePose → BODY_25), window boxes (the built-in detector or a
//! YOLO model), the SLAM's current-frame map points (in a thread of its own,
//! beside the networks), everything undistorted with the camera file.

use crate::{undistort, PipelineError, SourceFrame};
use deixis_core::camera::CameraFile;
use deixis_core::log::{Frame as LogFrame, Header, Keypoints, MapPoint, WindowBox};
use deixis_core::skeleton::Skeleton;
use deixis_slam::orb::Gray;
use deixis_slam::system::{FrameResult, Slam, SlamError, SlamParams};
use deixis_vision::blazepose::{Person, PoseEstimator, PoseOptions};
use deixis_vision::infer::Runtime;
use deixis_vision::movenet::MoveNet;
use deixis_vision::refine::{Refiner, RefinerModel};
use deixis_vision::windows::{DetectOptions, Window, WindowDetector};
use std::path::PathBuf;
use std::sync::mpsc;
use std::thread::JoinHandle;

/// Which stages run (a stage switched off reports nothing; the pixel-level
/// simulator puts its truth there instead).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stages {
    /// People.
    pub pose: bool,
    /// Window boxes.
    pub windows: bool,
    /// Map points.
    pub slam: bool,
}

impl Default for Stages {
    fn default() -> Self {
        Stages {
            pose: true,
            windows: true,
            slam: true,
        }
    }
}

/// How to build a [`Perception`].
#[derive(Debug, Clone)]
pub struct PerceptionConfig {
    /// The camera (intrinsics and distortion).
    pub camera: CameraFile,
    /// Folder with the BlazePose models.
    pub models: PathBuf,
    /// Inference runtime of the pose models and the built-in window
    /// detector.
    pub backend: Runtime,
    /// Pose options (tracking between frames for video).
    pub pose: PoseOptions,
    /// A YOLO window detector (ONNX) instead of the built-in one.
    pub detector_model: Option<PathBuf>,
    /// Detector options.
    pub detect: DetectOptions,
    /// SLAM parameters.
    pub slam: SlamParams,
    /// Stages to run.
    pub stages: Stages,
    /// Run the window detector on every Nth frame only (the frame index
    /// modulo N is 0), the boxes of the last detection standing for the
    /// frames between: a hovering drone's windows hardly move, and the
    /// detector is a third of a frame's time. 1 (every frame) by default;
    /// `deixis live` uses 3.
    pub windows_every: usize,
    /// The upper-body refiner (ONNX) run on each person BlazePose finds
    /// (`deixis_vision::refine`); the log's keypoints are then the
    /// refiner's, with no corrections named.
    pub refiner: Option<RefinerModel>,
    /// MoveNet's wrists (`deixis_vision::movenet`, from the model folder)
    /// in place of BlazePose's, after the refiner (an error without one).
    pub movenet_wrists: bool,
}

impl PerceptionConfig {
    /// Every stage with its defaults, the models from `models`.
    pub fn new(camera: CameraFile, models: PathBuf) -> PerceptionConfig {
        PerceptionConfig {
            camera,
            models,
            backend: Runtime::Tract,
            pose: PoseOptions::default(),
            detector_model: None,
            detect: DetectOptions::builtin(),
            slam: SlamParams::default(),
            stages: Stages::default(),
            windows_every: 1,
            refiner: None,
            movenet_wrists: false,
        }
    }

    /// As `deixis live` runs it (and its bench and soak): BlazePose's full
    /// model tracking from frame to frame, the window detector on every
    /// 3rd frame, the SLAM bounded for a flight of any length
    /// ([`SlamParams::live`]), on `backend`.
    pub fn live(camera: CameraFile, models: PathBuf, backend: Runtime) -> PerceptionConfig {
        PerceptionConfig {
            backend,
            pose: PoseOptions {
                tracking: true,
                model: deixis_vision::blazepose::LandmarkModel::Full,
                ..PoseOptions::default()
            },
            slam: SlamParams::live(),
            windows_every: 3,
            ..PerceptionConfig::new(camera, models)
        }
    }
}

/// One frame's perception.
#[derive(Debug)]
pub struct Perceived {
    /// The observation-log frame (undistorted).
    pub frame: LogFrame,
    /// The people as found, in the distorted frame.
    pub people: Vec<Person>,
    /// The window boxes as found, in the distorted frame.
    pub boxes: Vec<Window>,
    /// The SLAM's result, when the SLAM runs.
    pub slam: Option<FrameResult>,
}

type SlamReply = Result<FrameResult, SlamError>;

struct SlamThread {
    to: Option<mpsc::Sender<Gray>>,
    from: mpsc::Receiver<SlamReply>,
    handle: Option<JoinHandle<()>>,
}

impl SlamThread {
    fn start(mut track: impl FnMut(&Gray) -> SlamReply + Send + 'static) -> SlamThread {
        let (to, rx) = mpsc::channel::<Gray>();
        let (tx, from) = mpsc::channel::<SlamReply>();
        let handle = std::thread::spawn(move || {
            for g in rx {
                if tx.send(track(&g)).is_err() {
                    break;
                }
            }
        });
        SlamThread {
            to: Some(to),
            from,
            handle: Some(handle),
        }
    }

    /// Why the thread stopped: its panic message, if it panicked.
    fn stopped(&mut self) -> PipelineError {
        self.to = None;
        let why = match self.handle.take().map(JoinHandle::join) {
            Some(Err(p)) => {
                let msg = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "no message".into());
                format!("the SLAM thread panicked: {msg}")
            }
            _ => "the SLAM thread stopped".into(),
        };
        PipelineError(why)
    }

    fn send(&mut self, g: Gray) -> Result<(), PipelineError> {
        match &self.to {
            Some(to) if to.send(g).is_ok() => Ok(()),
            _ => Err(self.stopped()),
        }
    }

    fn recv(&mut self) -> Result<SlamReply, PipelineError> {
        match self.from.recv() {
            Ok(r) => Ok(r),
            Err(_) => Err(self.stopped()),
        }
    }
}

impl Drop for SlamThread {
    fn drop(&mut self) {
        self.to = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// The share of a window box that a person's trunk and legs may cover
/// ([`Skeleton::body_cover`]) before the box counts as the person and is
/// dropped (as is a box that holds the person's whole torso,
/// [`Skeleton::holds_torso`]). On a reduced pixel-level Table 2 (`--every 6`, 320 gesture
/// frames) the detector's 52 boxes on the person were 0.7–0.8 covered and
/// the 2560 true windows' boxes not at all.
pub const ON_BODY: f64 = 0.5;

/// The perception stages, loaded once, run frame after frame.
pub struct Perception {
    camera: CameraFile,
    pose: Option<PoseEstimator>,
    windows: Option<WindowDetector>,
    slam: Option<SlamThread>,
    describe: [String; 3],
    keypoints: Option<Keypoints>,
    refiner: Option<Refiner>,
    movenet: Option<MoveNet>,
    windows_every: usize,
    last_boxes: Vec<Window>,
    /// Frames perceived.
    pub frames: usize,
    /// People found, over all frames.
    pub people: usize,
    /// Window boxes found, over all frames.
    pub boxes: usize,
    /// The detector's boxes dropped for lying on a person
    /// ([`ON_BODY`]), over all frames.
    pub on_body: usize,
    /// Frames with a SLAM pose.
    pub posed: usize,
}

impl Perception {
    /// Loads the models and starts the SLAM thread.
    pub fn new(cfg: PerceptionConfig) -> Result<Perception, PipelineError> {
        let slam = if cfg.stages.slam {
            let mut s = Slam::new(cfg.camera.camera, cfg.camera.distortion, cfg.slam)
                .map_err(|e| PipelineError(format!("the camera: {e}")))?;
            Some(move |g: &Gray| s.track(g))
        } else {
            None
        };
        Self::with_tracker(cfg, slam)
    }

    /// As [`Perception::new`], with `track` in the SLAM's place on its
    /// thread (for tests of what the pipeline does when the SLAM fails).
    pub fn with_tracker(
        cfg: PerceptionConfig,
        track: Option<impl FnMut(&Gray) -> Result<FrameResult, SlamError> + Send + 'static>,
    ) -> Result<Perception, PipelineError> {
        let pose = if cfg.stages.pose {
            Some(
                match cfg.backend {
                    Runtime::Tract => PoseEstimator::load_tract(&cfg.models, cfg.pose),
                    Runtime::Ort => PoseEstimator::load_ort(&cfg.models, cfg.pose),
                }
                .map_err(|e| PipelineError(e.to_string()))?,
            )
        } else {
            None
        };
        let windows = if cfg.stages.windows {
            Some(
                match &cfg.detector_model {
                    Some(p) => WindowDetector::load_onnx(p, cfg.detect.clone()),
                    None => WindowDetector::builtin_on(cfg.backend, &cfg.models, cfg.detect.clone()),
                }
                .map_err(|e| PipelineError(e.to_string()))?,
            )
        } else {
            None
        };
        let refiner = match (&cfg.refiner, cfg.stages.pose) {
            (Some(p), true) => Some(Refiner::open(p).map_err(|e| PipelineError(e.to_string()))?),
            _ => None,
        };
        let movenet = if cfg.movenet_wrists && cfg.stages.pose {
            if cfg.refiner.is_none() {
                // The log's keypoint definition is the refined one's.
                return Err(PipelineError("MoveNet's wrists go with the refiner".into()));
            }
            Some(MoveNet::load(&cfg.models).map_err(|e| PipelineError(e.to_string()))?)
        } else {
            None
        };
        let slam = track.map(SlamThread::start);
        let describe = [
            pose.as_ref().map_or("off".into(), |p| {
                format!("blazepose-{} ({})", cfg.pose.model.name(), p.backend_name())
            }),
            match (&windows, &cfg.detector_model) {
                (None, _) => "off".into(),
                (Some(_), Some(p)) => p.display().to_string(),
                (Some(_), None) => "built-in".into(),
            },
            if slam.is_some() {
                "deixis-slam (map unit: median depth of the first keyframe)".into()
            } else {
                "off".into()
            },
        ];
        Ok(Perception {
            camera: cfg.camera,
            pose,
            windows,
            slam,
            describe,
            keypoints: cfg.stages.pose.then(|| match (&refiner, &movenet) {
                (Some(_), Some(_)) => deixis_vision::movenet::keypoints(cfg.pose.model),
                (Some(_), None) => deixis_vision::refine::keypoints(cfg.pose.model),
                (None, _) => cfg.pose.model.keypoints(),
            }),
            refiner,
            movenet,
            windows_every: cfg.windows_every.max(1),
            last_boxes: Vec::new(),
            frames: 0,
            people: 0,
            boxes: 0,
            on_body: 0,
            posed: 0,
        })
    }

    /// The camera file.
    pub fn camera(&self) -> &CameraFile {
        &self.camera
    }

    /// The log header for this perception's frames (`input` names the
    /// source in the header's meta).
    pub fn header(&self, input: Option<&str>) -> Header {
        let mut meta = serde_json_meta(&self.describe);
        if let Some(i) = input {
            meta.insert("input".into(), i.into());
        }
        Header {
            camera: self.camera.camera,
            calibration: None,
            keypoints: self.keypoints.clone(),
            meta: Some(serde_json::Value::Object(meta)),
        }
    }

    /// Turns one frame into one log frame labelled `trial`.
    pub fn perceive(&mut self, f: &SourceFrame, trial: Option<&str>) -> Result<Perceived, PipelineError> {
        let cam = &self.camera.camera;
        let (w, h) = (f.image.width(), f.image.height());
        let at = || format!("{} frame {}", f.source, f.index);
        if (w, h) != (cam.width, cam.height) {
            return Err(PipelineError(format!(
                "{} is {w}x{h} but the camera file is {}x{}",
                at(),
                cam.width,
                cam.height
            )));
        }
        if let Some(s) = &mut self.slam {
            s.send(Gray::from_rgb(&f.image))?;
        }
        let people = match &mut self.pose {
            Some(p) => p
                .process(&f.image)
                .map_err(|e| PipelineError(e.to_string()).context(at()))?,
            None => Vec::new(),
        };
        let mut boxes = match &mut self.windows {
            Some(d) if self.frames % self.windows_every == 0 => {
                let b = d
                    .detect(&f.image)
                    .map_err(|e| PipelineError(e.to_string()).context(at()))?;
                if self.windows_every > 1 {
                    self.last_boxes.clone_from(&b);
                }
                b
            }
            Some(_) => self.last_boxes.clone(),
            None => Vec::new(),
        };
        let slam = match &mut self.slam {
            Some(s) => Some(s.recv()?.map_err(|e| PipelineError(e.to_string()).context(at()))?),
            None => None,
        };
        let mut skeletons: Vec<Skeleton> = people.iter().map(Person::body25).collect();
        if let Some(r) = &mut self.refiner {
            for s in &mut skeletons {
                r.refine(&f.image, s)
                    .map_err(|e| PipelineError(e.to_string()).context(at()))?;
            }
        }
        if let Some(m) = &mut self.movenet {
            for s in &mut skeletons {
                m.place_wrists(&f.image, s)
                    .map_err(|e| PipelineError(e.to_string()).context(at()))?;
            }
        }
        // A box over a person's trunk or legs is the person (trousers and
        // jackets can look like a window to the detector): the person
        // stands between the camera and the facade, so no window shows
        // there. So is a box around the whole torso.
        let before = boxes.len();
        boxes.retain(|b| {
            let b = [b.x1, b.y1, b.x2, b.y2];
            skeletons.iter().all(|s| s.body_cover(b) < ON_BODY && !s.holds_torso(b))
        });
        self.on_body += before - boxes.len();
        undistort::people(&self.camera, &mut skeletons);
        self.frames += 1;
        self.people += skeletons.len();
        self.boxes += boxes.len();
        self.posed += usize::from(slam.as_ref().is_some_and(|r| r.state.has_pose()));
        let frame = LogFrame {
            world_from_camera: slam.as_ref().and_then(FrameResult::camera_pose),
            trial: trial.map(str::to_string),
            t: f.t,
            people: skeletons,
            windows: boxes
                .iter()
                .map(|b| {
                    let [x1, y1, x2, y2] = undistort::window_box(&self.camera, [b.x1, b.y1, b.x2, b.y2]);
                    WindowBox {
                        x1,
                        y1,
                        x2,
                        y2,
                        score: Some((b.score * 1e4).round() / 1e4),
                        id: None,
                    }
                })
                .collect(),
            map_points: slam
                .iter()
                .flat_map(|r| r.map_points.iter())
                .map(|&[u, v, depth]| MapPoint { u, v, depth })
                .collect(),
        };
        Ok(Perceived {
            frame,
            people,
            boxes,
            slam,
        })
    }
}

fn serde_json_meta(d: &[String; 3]) -> serde_json::Map<String, serde_json::Value> {
    let mut m = serde_json::Map::new();
    m.insert("source".into(), "deixis perceive".into());
    m.insert("pose".into(), d[0].clone().into());
    m.insert("windows".into(), d[1].clone().into());
    m.insert("slam".into(), d[2].clone().into());
    m
}
