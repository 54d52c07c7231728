//! `deixis live`: a video stream in, the paper's procedure as states, a
//! confirmed MAVLink command out, and a live view in the browser.
//!
//! ```text
//! capture thread ─► latest-frame slot ─► perception + controller ─► view (HTTP, MJPEG)
//!  (paced file,      (a frame not yet     (deixis-pipeline)        ─► events, log
//!   folder, stream)   taken is dropped                            ─► MAVLink thread
//!                     and counted)
//! ```
//!
//! No frame waits behind a slow stage: the capture thread always replaces
//! the frame waiting in the slot, so the pipeline works on the newest frame
//! and the latency stays one frame's processing at most.

pub mod bag;
pub mod http;
pub mod mavlink;
pub mod mount;

use crate::io::read;
use anyhow::{bail, Context, Result};
use deixis_core::calibration::Calibration;
use deixis_core::engine::SelectOptions;
use deixis_core::log::{decision_to_json_3d, frame_to_json, header_to_json};
use deixis_core::select::Method;
use deixis_pipeline::live::{CalibrationSource, Controller, Event, LiveOptions, State};
use deixis_pipeline::{Perception, PerceptionConfig, SourceFrame};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel};
use deixis_vision::infer::Runtime;
use serde_json::{json, Value};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// Run live on a video stream: decide the pointed window, confirm, command the drone.
#[derive(clap::Args)]
#[command(after_help = "The procedure, shown in the live view and written as events:
  waiting-for-slam  slide the drone sideways about a metre
  calibrating       the user faces the drone in a T-pose for 2 s (with
                    --tpose-distance-m; else --calibration or the general model)
  ready             the user turns to the building and points
  pointing          a hold is recognised (one arm straight and still)
  decided           window, agreement of the frames, target in metres
  confirmed         the live view's Confirm, or the other hand raised for 1 s
  command-sent      MAVLink: the window as ROI, a stand-off point in front of it
Nothing goes to the autopilot before a confirmation.

Sources: udp://:5600 (RTP/H.264, the usual drone video link), rtsp://HOST/PATH
(RTP over the RTSP connection), an MP4/MOV H.264 file (paced at its own frame
rate), a folder of images (paced at --fps). A stream that is cut is opened
again each second (--stream-timeout-s). Frames that arrive while the pipeline is busy are
dropped and counted; the newest frame is always the one processed. With
--every-frame a file or folder waits for the pipeline instead (none dropped).

Examples:
  deixis render --person --out flight/
  deixis live --source flight/images --fps 15 --camera flight/camera.yaml --http 127.0.0.1:8080
  deixis live --source rtsp://192.168.42.1/live --camera bebop2.yaml --tpose-distance-m 3 --height-m 1.80 \\
      --mavlink udpout:127.0.0.1:14550 --http 0.0.0.0:8080 --events events.jsonl --log session.jsonl")]
pub struct Args {
    /// The video: udp://[HOST]:PORT (RTP/H.264, e.g. udp://:5600),
    /// rtsp://HOST[:PORT]/PATH, an MP4/MOV (H.264) file or a folder of images.
    #[arg(long, value_name = "SOURCE")]
    source: String,
    /// A live stream that gives no video this long has ended, s (it is
    /// opened again each second until then).
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    stream_timeout_s: f64,
    /// Camera file (ROS camera_info or ORB-SLAM settings YAML).
    #[arg(long, value_name = "FILE")]
    camera: PathBuf,
    /// Frame rate of a folder of images; videos carry their own.
    #[arg(long)]
    fps: Option<f64>,
    /// A file or folder: process every frame, none dropped (at most at the
    /// frames' own rate, slower when the pipeline is), to replay a recorded
    /// flight as it was. A live stream is always taken as it comes.
    #[arg(long)]
    every_frame: bool,
    /// Folder with the BlazePose models [default: $DEIXIS_MODELS, else models/].
    #[arg(long, value_name = "DIR")]
    models: Option<PathBuf>,
    /// Inference runtime for the pose models and the built-in window
    /// detector: tract or ort (ONNX Runtime, the faster: needs the `ort`
    /// build feature).
    #[arg(long, default_value = "tract")]
    backend: Runtime,
    /// BlazePose's landmark model: full (faster, the live default) or heavy.
    #[arg(long, value_name = "MODEL", default_value = "full")]
    pose_model: LandmarkModel,
    #[arg(long, value_name = "N", default_value_t = deixis_vision::blazepose::TILE_SIDES.len(), help = crate::io::POSE_TILES_HELP)]
    pose_tiles: usize,
    /// The selector: fused-ray (ours, default), paper-3d or paper-2d.
    #[arg(long, default_value = "fused-ray")]
    method: String,
    /// Run the window detector on every Nth frame, the last boxes standing
    /// between (a hovering drone's windows hardly move).
    #[arg(long, default_value_t = 3, value_name = "N")]
    windows_every: usize,
    /// Also look for windows in an N × N grid of tiles overlapping by half
    /// (far facades): 1 + N² detector passes, on every --windows-every'th
    /// frame. N at most 4.
    #[arg(long, default_value_t = 1, value_name = "N")]
    tiles: u32,
    /// Run the window detector within the pixels of an N × N input (a
    /// multiple of 32) instead of the model's own budget [default: 320 for
    /// the built-in model; a model of yours, its own]: larger sees small
    /// windows larger, at a cost that grows with N². Only for a model
    /// exported with a free input size (the built-in one is).
    #[arg(long, value_name = "N")]
    input_side: Option<u32>,
    /// The upper-body refiner after BlazePose (`builtin` or an ONNX file),
    /// as `deixis perceive --refiner`: joints 1-8 placed by a network
    /// trained on rendered people. Off by default: it has not been
    /// measured on real people.
    #[arg(long, value_name = "builtin|FILE")]
    refiner: Option<deixis_vision::refine::RefinerModel>,
    /// Whose wrists the log carries: `blazepose`, or `movenet` (MoveNet
    /// Thunder on the upper body, after the refiner, which it needs;
    /// `scripts/fetch-models.sh` converts it; README, "A second network for
    /// the wrists"). As `deixis perceive --wrists`.
    #[arg(long, value_name = "blazepose|movenet", default_value = "blazepose")]
    wrists: String,
    /// A calibration file (JSON) from `deixis calibrate`.
    #[arg(long, value_name = "FILE", conflicts_with = "tpose_distance_m")]
    calibration: Option<PathBuf>,
    /// Calibrate from the user's T-pose, held 2 s facing the drone at this
    /// distance (m).
    #[arg(long, value_name = "M")]
    tpose_distance_m: Option<f64>,
    /// The user's stature, m (the T-pose's and the general model's).
    #[arg(long, value_name = "M")]
    height_m: Option<f64>,
    /// The user's torso (neck to mid-hip), m [default: from the stature].
    #[arg(long, value_name = "M")]
    torso_m: Option<f64>,
    /// Start at calibration without waiting for the SLAM's first pose.
    #[arg(long)]
    no_slam_wait: bool,
    /// How the camera sits on the drone (YAML: rotation, translation_m;
    /// default: looking straight ahead).
    #[arg(long, value_name = "FILE")]
    mount: Option<PathBuf>,
    /// Stop this far short of the window, m.
    #[arg(long, default_value_t = 3.0, value_name = "M")]
    standoff_m: f64,
    /// MAVLink link to the autopilot: udpout:HOST:PORT, tcpout:HOST:PORT or serial:DEV:BAUD.
    #[arg(long, value_name = "LINK")]
    mavlink: Option<String>,
    /// Serve the live view on HOST:PORT (port 0: any free port, printed).
    #[arg(long, value_name = "ADDR")]
    http: Option<String>,
    /// Write the events (states, decisions, buttons, commands, acks) as JSON Lines.
    #[arg(long, value_name = "FILE")]
    events: Option<PathBuf>,
    /// Write the processed frames as an observation log, for `deixis select`.
    #[arg(long, value_name = "FILE")]
    log: Option<PathBuf>,
    /// Write the session as a ROS 2 bag (MCAP, CDR): the events
    /// (std_msgs/String) and each decision's target and stand-off point
    /// (geometry_msgs/PointStamped, camera, map and base_link frames).
    #[arg(long, value_name = "FILE")]
    mcap: Option<PathBuf>,
    /// Also put each processed frame, drawn as the live view shows it, in
    /// the bag (sensor_msgs/CompressedImage, JPEG, half size).
    #[arg(long, requires = "mcap")]
    mcap_images: bool,
    /// After a finite source ends, wait this long for a decision to be confirmed, s.
    #[arg(long, default_value_t = 30.0, value_name = "S")]
    linger_s: f64,
}

/// A button of the live view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ui {
    /// Confirm the decided window.
    Confirm,
    /// Cancel it.
    Cancel,
}

/// The event log: each event a JSON line, on standard error as it happens
/// and in the events file (written to its temporary file as it happens, put
/// in place when the run ends well: all or nothing, as every output).
#[derive(Clone)]
pub struct Events {
    inner: Arc<Mutex<EventsInner>>,
}

struct EventsInner {
    file: Option<std::fs::File>,
    bag: Option<bag::Bag>,
    /// The bag's first failure: the run then ends with it.
    bag_error: Option<String>,
    start: Instant,
    failed: bool,
}

impl EventsInner {
    fn with_bag(&mut self, put: impl FnOnce(&mut bag::Bag) -> Result<()>) {
        if let Some(b) = self.bag.as_mut() {
            if let Err(e) = put(b) {
                self.bag_error.get_or_insert_with(|| format!("{e:#}"));
                self.bag = None;
            }
        }
    }
}

impl Events {
    fn new(tmp: Option<&Path>, bag: Option<&Path>) -> Result<Events> {
        let file = match tmp {
            Some(p) => Some(std::fs::File::create(p).with_context(|| format!("cannot create {}", p.display()))?),
            None => None,
        };
        Ok(Events {
            inner: Arc::new(Mutex::new(EventsInner {
                file,
                bag: bag.map(bag::Bag::create).transpose()?,
                bag_error: None,
                start: Instant::now(),
                failed: false,
            })),
        })
    }

    /// A point into the bag, if there is one.
    fn point(&self, k: bag::Point, p: [f64; 3]) {
        if let Ok(mut g) = self.inner.lock() {
            g.with_bag(|b| b.point(k, p));
        }
    }

    /// A processed frame's observation-log line into the bag, if there is
    /// one.
    fn frame(&self, line: &str) {
        if let Ok(mut g) = self.inner.lock() {
            g.with_bag(|b| b.frame(line));
        }
    }

    /// A frame into the bag, if there is one.
    fn image(&self, jpeg: &[u8]) {
        if let Ok(mut g) = self.inner.lock() {
            g.with_bag(|b| b.image(jpeg));
        }
    }

    /// Closes the bag: its summary written, or the first error it met.
    fn finish_bag(&self) -> Result<()> {
        let Ok(mut g) = self.inner.lock() else {
            bail!("the events' lock was poisoned")
        };
        if let Some(e) = g.bag_error.take() {
            bail!("cannot write the MCAP file: {e}");
        }
        match g.bag.take() {
            Some(b) => b.finish().context("cannot finish the MCAP file"),
            None => Ok(()),
        }
    }

    /// Logs one event, with the wall time since the start.
    pub fn emit(&self, mut v: Value) {
        let Ok(mut g) = self.inner.lock() else { return };
        if let Value::Object(o) = &mut v {
            o.insert(
                "wall_s".into(),
                json!((g.start.elapsed().as_secs_f64() * 1e3).round() / 1e3),
            );
        }
        let line = v.to_string();
        eprintln!("deixis: {line}");
        g.with_bag(|b| b.event(&line));
        let mut failed = g.failed;
        if let Some(f) = g.file.as_mut() {
            if writeln!(f, "{line}").and_then(|()| f.flush()).is_err() && !failed {
                eprintln!("deixis: cannot write the events file; events go on to standard error only");
                failed = true;
            }
        }
        g.failed = failed;
    }
}

/// The frame waiting for the pipeline.
#[derive(Default)]
struct Slot {
    frame: Option<(SourceFrame, Instant)>,
    captured: u64,
    dropped: u64,
    ended: Option<Option<String>>,
}

struct Capture {
    slot: Arc<(Mutex<Slot>, Condvar)>,
    stop: Arc<std::sync::atomic::AtomicBool>,
    handle: Option<std::thread::JoinHandle<()>>,
}

impl Capture {
    /// Reads `spec` in a thread: a file or folder paced at the frames' own
    /// times; a live stream as it comes, opened again each second after it
    /// fails until `--stream-timeout-s` passes without video.
    /// With `every_frame`, a file or folder waits for the pipeline to take
    /// each frame before it puts the next: none is dropped.
    fn start(spec: String, fps: Option<f64>, every_frame: bool, events: Events, give_up: Duration) -> Capture {
        let slot: Arc<(Mutex<Slot>, Condvar)> = Arc::default();
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (s, st) = (slot.clone(), stop.clone());
        let handle = std::thread::spawn(move || {
            let put_end = |why: Option<String>| {
                if let Ok(mut g) = s.0.lock() {
                    g.ended = Some(why);
                }
                s.1.notify_all();
            };
            let live = deixis_pipeline::source::is_live(&spec);
            let stopped = || st.load(std::sync::atomic::Ordering::SeqCst);
            let mut last_video = Instant::now();
            let mut got_video = false;
            let mut lost = false;
            // Times of a live stream that came back go on from the last one.
            let mut offset = 0.0;
            let mut last_t = f64::NEG_INFINITY;
            'open: loop {
                let mut src = match deixis_pipeline::source::open_any(&spec, fps) {
                    Ok(x) => x,
                    Err(e) if live && got_video && last_video.elapsed() >= give_up => {
                        events.emit(json!({"event": "stream", "status": "ended", "error": e.to_string()}));
                        return put_end(None);
                    }
                    Err(e) if live && !stopped() && last_video.elapsed() < give_up => {
                        if !lost {
                            events.emit(json!({"event": "stream", "status": "lost", "error": e.to_string()}));
                            lost = true;
                        }
                        std::thread::sleep(Duration::from_secs(1));
                        continue 'open;
                    }
                    Err(e) => return put_end(Some(e.to_string())),
                };
                let start = Instant::now();
                let mut first: Option<f64> = None;
                while let Some(f) = src.next_frame() {
                    if stopped() {
                        break 'open;
                    }
                    let mut f = match f {
                        Ok(f) => f,
                        Err(e) if live && last_video.elapsed() < give_up => {
                            events.emit(json!({"event": "stream", "status": "lost", "error": e.to_string()}));
                            lost = true;
                            continue 'open;
                        }
                        Err(e) if live && got_video => {
                            // The end of a live session: no video for the timeout.
                            events.emit(json!({"event": "stream", "status": "ended", "error": e.to_string()}));
                            return put_end(None);
                        }
                        Err(e) => return put_end(Some(e.to_string())),
                    };
                    if live {
                        if lost {
                            events.emit(json!({"event": "stream", "status": "back"}));
                            lost = false;
                        }
                        last_video = Instant::now();
                        got_video = true;
                        if f.t + offset <= last_t {
                            offset = last_t - f.t + 1.0 / 30.0;
                        }
                        f.t += offset;
                        last_t = f.t;
                    } else {
                        let t0 = *first.get_or_insert(f.t);
                        let due = start + Duration::from_secs_f64((f.t - t0).clamp(0.0, 1e6));
                        let now = Instant::now();
                        if due > now {
                            std::thread::sleep(due - now);
                        }
                    }
                    if let Ok(mut g) = s.0.lock() {
                        if every_frame && !live {
                            // Until the pipeline has taken the last one.
                            while g.frame.is_some() && !stopped() && !st.load(std::sync::atomic::Ordering::SeqCst) {
                                g = match s.1.wait_timeout(g, Duration::from_millis(100)) {
                                    Ok((g, _)) => g,
                                    Err(_) => return,
                                };
                            }
                        }
                        g.captured += 1;
                        if g.frame.is_some() {
                            g.dropped += 1;
                        }
                        g.frame = Some((f, Instant::now()));
                    }
                    s.1.notify_all();
                }
                if !live || stopped() {
                    break;
                }
            }
            put_end(None);
        });
        Capture {
            slot,
            stop,
            handle: Some(handle),
        }
    }

    /// The newest frame, waiting for one; `Err` with the reason (`None`:
    /// the source ended) when no more come.
    fn next(&self) -> std::result::Result<(SourceFrame, Instant), Option<String>> {
        let (m, cv) = &*self.slot;
        let Ok(mut g) = m.lock() else {
            return Err(Some("the capture thread failed".into()));
        };
        loop {
            if let Some(f) = g.frame.take() {
                // A capture waiting to put the next frame (--every-frame).
                cv.notify_all();
                return Ok(f);
            }
            if let Some(e) = &g.ended {
                return Err(e.clone());
            }
            if stopped() {
                return Err(None);
            }
            g = match cv.wait_timeout(g, Duration::from_millis(100)) {
                Ok((g, _)) => g,
                Err(_) => return Err(Some("the capture thread failed".into())),
            };
        }
    }

    fn counts(&self) -> (u64, u64) {
        self.slot.0.lock().map(|g| (g.captured, g.dropped)).unwrap_or((0, 0))
    }
}

impl Drop for Capture {
    fn drop(&mut self) {
        self.stop.store(true, std::sync::atomic::Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Whether the user asked the session to end (Ctrl-C, SIGTERM).
fn stopped() -> bool {
    crate::io::STOP.load(std::sync::atomic::Ordering::SeqCst)
}

fn calibration_source(a: &Args) -> Result<CalibrationSource> {
    if let Some(h) = a.height_m {
        deixis_core::calibration::check_range("height_m", h).map_err(|m| anyhow::anyhow!("--height-m: {m}"))?;
    }
    Ok(match (&a.calibration, a.tpose_distance_m) {
        (Some(p), _) => CalibrationSource::Given(Box::new(
            Calibration::from_json_str(&read(p)?).with_context(|| format!("{}", p.display()))?,
        )),
        (None, Some(d)) => {
            deixis_core::calibration::check_range("distance_m", d)
                .map_err(|m| anyhow::anyhow!("--tpose-distance-m: {m}"))?;
            let height_m = a.height_m.unwrap_or(deixis_core::anthropometry::DEFAULT_HEIGHT_M);
            let torso_m = a.torso_m.unwrap_or(deixis_core::anthropometry::TORSO * height_m);
            deixis_core::calibration::check_range("torso_m", torso_m).map_err(|m| anyhow::anyhow!("--torso-m: {m}"))?;
            CalibrationSource::TPose {
                distance_m: d,
                torso_m,
                height_m,
            }
        }
        (None, None) => CalibrationSource::General(a.height_m),
    })
}

/// Draws what the controller knows on the annotated frame: the decided
/// window's box (thick, green), the pointed point.
fn annotate(img: &mut image::RgbImage, p: &deixis_pipeline::Perceived, c: &Controller) {
    let Some(g) = c.target() else { return };
    if !matches!(c.state(), State::Decided | State::Confirmed | State::CommandSent) {
        return;
    }
    let Some([u, v]) = g.target_px else { return };
    let w = (f64::from(img.width()) / 200.0).max(3.0);
    // The box the selector snapped the point to: the nearest one, within a
    // tenth of the image's width.
    let gap = |b: &deixis_core::log::WindowBox| {
        let dx = (b.x1 - u).max(u - b.x2).max(0.0);
        let dy = (b.y1 - v).max(v - b.y2).max(0.0);
        dx.hypot(dy)
    };
    let near = p
        .frame
        .windows
        .iter()
        .filter(|b| gap(b) <= 0.1 * f64::from(img.width()))
        .min_by(|a, b| gap(a).total_cmp(&gap(b)))
        .map(|b| [b.x1, b.y1, b.x2, b.y2]);
    if let Some(b) = near {
        deixis_vision::draw::rect(img, b, w, [40, 220, 80]);
    }
    deixis_vision::draw::disc(img, u, v, 1.5 * w, [255, 40, 200]);
}

/// The live view's picture: frames wider than 640 px at half size (a
/// quarter of the pixels to encode; a phone shows no more), JPEG.
fn view_jpeg(img: &image::RgbImage) -> Result<Vec<u8>> {
    let half;
    let img = if img.width() > 640 {
        half = deixis_pipeline::draw::halved(img);
        &half
    } else {
        img
    };
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 75)
        .encode_image(img)
        .context("cannot encode the live view's frame")?;
    Ok(jpeg)
}

/// Frame latencies kept for the summary's median and maximum.
const MAX_LATENCIES: usize = 20_000;

struct Stats {
    started: Instant,
    /// The first and the last processed frame's end.
    first: Option<Instant>,
    last: Option<Instant>,
    processed: u64,
    latency_ms: Vec<f64>,
    decision_ms: Vec<f64>,
}

pub fn run(a: Args) -> Result<()> {
    crate::io::check_fps(a.fps)?;
    if !(1..=100).contains(&a.windows_every) {
        bail!("--windows-every {}: 1 to 100 frames", a.windows_every);
    }
    crate::io::check_tiles(a.tiles)?;
    crate::io::in_range_f64("--standoff-m", a.standoff_m, 0.0, 100.0)?;
    crate::io::in_range_f64("--linger-s", a.linger_s, 0.0, 86_400.0)?;
    if let Some(m) = &a.mavlink {
        mavlink::check_address(m).map_err(|e| anyhow::anyhow!(e))?;
    }
    let live = deixis_pipeline::source::is_live(&a.source);
    if a.source.contains("://") && !live {
        bail!(
            "--source {}: not a source (udp://[HOST]:PORT, rtsp://HOST[:PORT]/PATH, a folder of images or an MP4/MOV file)",
            a.source
        );
    }
    if !live && !Path::new(&a.source).exists() {
        bail!("--source {}: no such file or folder", a.source);
    }
    crate::io::in_range_f64("--stream-timeout-s", a.stream_timeout_s, 1.0, 86_400.0)?;
    let method = Method::parse(&a.method)
        .with_context(|| format!("unknown method `{}` (fused-ray, paper-3d, paper-2d)", a.method))?;
    let mount = match &a.mount {
        Some(p) => mount::Mount::read(p)?,
        None => mount::Mount::default(),
    };
    let cal = calibration_source(&a)?;
    let cf = crate::io::camera_file(&a.camera)?;
    let mut cfg = PerceptionConfig::live(cf, a.models.clone().unwrap_or_else(default_model_dir), a.backend);
    cfg.pose.model = a.pose_model;
    crate::io::pose_tiles(a.pose_tiles, &mut cfg.pose)?;
    cfg.windows_every = a.windows_every;
    cfg.detect.tiles = a.tiles;
    cfg.detect.input_side = a.input_side;
    cfg.refiner.clone_from(&a.refiner);
    cfg.movenet_wrists = crate::io::movenet_wrists(&a.wrists, a.refiner.is_some(), &cfg.models)?;
    let mut perception = Perception::new(cfg)?;
    let header = perception.header(Some(&a.source));
    let mut opts = LiveOptions::new(
        SelectOptions {
            method,
            ..SelectOptions::default()
        },
        cal,
    );
    opts.wait_for_slam = !a.no_slam_wait;
    let mut controller = Controller::new(opts, &header.camera);
    // Outputs all or nothing: written to temporaries, put in place at the end.
    let mut outputs = crate::io::Outputs::new();
    let events_tmp = a.events.as_deref().map(|p| outputs.reserve(p)).transpose()?;
    let bag_tmp = a.mcap.as_deref().map(|p| outputs.reserve(p)).transpose()?;
    let events = Events::new(events_tmp.as_deref(), bag_tmp.as_deref())?;
    let mut log = match &a.log {
        Some(p) => {
            let tmp = outputs.reserve(p)?;
            let mut f = std::io::BufWriter::new(
                std::fs::File::create(&tmp).with_context(|| format!("cannot create {}", tmp.display()))?,
            );
            writeln!(f, "{}", header_to_json(&header))?;
            Some(f)
        }
        None => None,
    };
    // Ctrl-C (or SIGTERM) ends the session as the end of the stream does.
    crate::io::GRACEFUL.store(true, std::sync::atomic::Ordering::SeqCst);
    let view = Arc::new(http::View::default());
    let (ui_tx, ui_rx) = mpsc::channel::<Ui>();
    let server = match &a.http {
        Some(addr) => Some(http::serve(addr, view.clone(), ui_tx.clone(), events.clone())?),
        None => None,
    };
    let autopilot = a.mavlink.clone().map(|m| mavlink::Autopilot::start(m, events.clone()));
    let capture = Capture::start(
        a.source.clone(),
        a.fps,
        a.every_frame,
        events.clone(),
        Duration::from_secs_f64(a.stream_timeout_s),
    );
    events.emit(
        json!({"event": "start", "source": a.source, "state": controller.state().name(),
        "advice": controller.state().advice()}),
    );
    let mut stats = Stats {
        started: Instant::now(),
        first: None,
        last: None,
        processed: 0,
        latency_ms: Vec::new(),
        decision_ms: Vec::new(),
    };
    let mut out = Vec::new();
    let mut captured_at: std::collections::VecDeque<(f64, Instant)> = std::collections::VecDeque::new();
    let mut body_target: Option<([f64; 3], [f64; 3])> = None;
    // One turn of the procedure's bookkeeping: buttons, events, commands.
    let turn = |controller: &mut Controller,
                out: &mut Vec<Event>,
                captured_at: &std::collections::VecDeque<(f64, Instant)>,
                body_target: &mut Option<([f64; 3], [f64; 3])>,
                stats: &mut Stats| {
        while let Ok(cmd) = ui_rx.try_recv() {
            let done = match cmd {
                Ui::Confirm => controller.confirm("the live view", out),
                Ui::Cancel => controller.cancel("the live view", out),
            };
            if !done {
                events.emit(
                    json!({"event": "button-ignored", "button": format!("{cmd:?}").to_lowercase(),
                    "state": controller.state().name()}),
                );
            }
        }
        for e in out.drain(..) {
            match e {
                Event::State { t, to, why } => {
                    events
                        .emit(json!({"event": "state", "t": t, "state": to.name(), "why": why, "advice": to.advice()}));
                }
                Event::Calibrated { t, frames } => {
                    events.emit(json!({"event": "calibrated", "t": t, "frames": frames}))
                }
                Event::HoldStarted { t, arm } => {
                    events.emit(json!({"event": "hold", "t": t, "arm": format!("{arm:?}").to_lowercase()}))
                }
                Event::NoWindow { t, hold, why } => {
                    events.emit(json!({"event": "no-window", "t": t, "hold": hold, "why": why}))
                }
                Event::Decided(g) => {
                    // Latency: from the first frame after the hold's last
                    // extended frame (when the arm came down) to now.
                    let end = captured_at
                        .iter()
                        .find(|(t, _)| *t > g.t_end + 1e-9)
                        .or_else(|| captured_at.iter().rev().find(|(t, _)| *t <= g.t_end + 1e-9))
                        .map(|(_, i)| i.elapsed().as_secs_f64() * 1e3);
                    if let Some(ms) = end {
                        stats.decision_ms.push(ms);
                    }
                    *body_target = g.camera_m.map(|c| {
                        let b = mount.in_body(c);
                        (b, mount::standoff(b, a.standoff_m))
                    });
                    if let Some(c) = g.camera_m {
                        events.point(bag::Point::TargetCamera, c);
                    }
                    if let Some(w) = g.world_m {
                        events.point(bag::Point::TargetWorld, w);
                    }
                    if let Some((b, s)) = *body_target {
                        events.point(bag::Point::TargetBody, bag::frd_to_flu(b));
                        events.point(bag::Point::SetpointBody, bag::frd_to_flu(s));
                    }
                    events.emit(json!({"event": "decided", "hold": g.hold, "window": g.window, "agreement": g.agreement,
                        "t_start": g.t_start, "t_end": g.t_end, "camera_m": g.camera_m, "world_m": g.world_m,
                        "target_body_m": body_target.map(|b| b.0), "setpoint_body_m": body_target.map(|b| b.1),
                        "latency_ms": end, "decision": serde_json::from_str::<Value>(&decision_to_json_3d(&g.decision)).ok()}));
                }
            }
        }
        if controller.state() == State::Confirmed {
            let hold = controller.target().map_or(String::new(), |g| g.hold.clone());
            match (&autopilot, *body_target) {
                (Some(ap), Some((roi, setpoint))) => {
                    ap.send(mavlink::Order { hold, roi, setpoint });
                }
                (Some(_), None) => events.emit(json!({"event": "command", "hold": hold,
                    "status": "not sent: the method gives no 3D target (use fused-ray)"})),
                (None, _) => events.emit(json!({"event": "command", "hold": hold, "status": "not sent: no --mavlink"})),
            }
            controller.command_sent(out);
            for e in out.drain(..) {
                if let Event::State { t, to, why } = e {
                    events.emit(json!({"event": "state", "t": t, "state": to.name(), "why": why}));
                }
            }
        }
    };
    let state_json = |c: &Controller, stats: &Stats, dropped: u64, bt: Option<([f64; 3], [f64; 3])>| {
        let g = c
            .target()
            .filter(|_| matches!(c.state(), State::Decided | State::Confirmed | State::CommandSent));
        let secs = stats.started.elapsed().as_secs_f64();
        json!({"state": c.state().name(), "advice": c.state().advice(),
            "window": g.map(|g| g.window.clone()), "agreement": g.map(|g| g.agreement),
            "target_body_m": g.and(bt.map(|b| b.0)), "setpoint_body_m": g.and(bt.map(|b| b.1)),
            "world_m": g.and_then(|g| g.world_m),
            "frames": stats.processed, "dropped": dropped,
            "fps": if secs > 0.0 { Some(stats.processed as f64 / secs) } else { None }})
        .to_string()
    };
    let failure: Option<String> = loop {
        let (f, at) = match capture.next() {
            Ok(_) if stopped() => break None,
            Ok(x) => x,
            Err(e) => break e,
        };
        captured_at.push_back((f.t, at));
        while captured_at.len() > 600 {
            captured_at.pop_front();
        }
        let p = match perception.perceive(&f, None) {
            Ok(p) => p,
            Err(e) => break Some(e.to_string()),
        };
        controller.push(&header, &p, &mut out);
        turn(&mut controller, &mut out, &captured_at, &mut body_target, &mut stats);
        stats.processed += 1;
        if log.is_some() || a.mcap.is_some() {
            let line = frame_to_json(&p.frame);
            if let Some(l) = log.as_mut() {
                writeln!(l, "{line}")?;
            }
            events.frame(&line);
        }
        let (_, dropped) = capture.counts();
        let watched = server.is_some() && view.watched();
        if watched || a.mcap_images {
            let mut img = f.image;
            deixis_pipeline::draw::perceived(&mut img, &cf, &p);
            annotate(&mut img, &p, &controller);
            let jpeg = view_jpeg(&img)?;
            if a.mcap_images {
                events.image(&jpeg);
            }
            if server.is_some() {
                view.publish(jpeg, state_json(&controller, &stats, dropped, body_target));
            }
        } else if server.is_some() {
            view.set_state(state_json(&controller, &stats, dropped, body_target));
        }
        // The latency of the last MAX_LATENCIES frames (bounded on long flights).
        if stats.latency_ms.len() == MAX_LATENCIES {
            stats.latency_ms.drain(..MAX_LATENCIES / 2);
        }
        stats.latency_ms.push(at.elapsed().as_secs_f64() * 1e3);
        let now = Instant::now();
        stats.first.get_or_insert(now);
        stats.last = Some(now);
    };
    // A finite source ended: a decision still waiting may be confirmed.
    let linger = Instant::now();
    if failure.is_none() && controller.state() == State::Decided {
        events.emit(json!({"event": "source-ended", "waiting_s": a.linger_s, "state": "decided"}));
        while controller.state() == State::Decided && linger.elapsed().as_secs_f64() < a.linger_s && !stopped() {
            std::thread::sleep(Duration::from_millis(50));
            turn(&mut controller, &mut out, &captured_at, &mut body_target, &mut stats);
            let (_, dropped) = capture.counts();
            view.set_state(state_json(&controller, &stats, dropped, body_target));
        }
        if controller.state() == State::Decided {
            events.emit(json!({"event": "unconfirmed", "why": "the source ended and nobody confirmed"}));
        }
    }
    if let Some(l) = log.as_mut() {
        l.flush()?;
    }
    let (captured, dropped) = capture.counts();
    // Frames per second over the processed stretch (n - 1 intervals).
    let fps = match (stats.first, stats.last) {
        (Some(a), Some(b)) if b > a => (stats.processed.saturating_sub(1)) as f64 / (b - a).as_secs_f64(),
        _ => 0.0,
    };
    let summary = json!({"event": "summary", "frames_captured": captured, "frames_processed": stats.processed,
        "frames_dropped": dropped, "fps": fps,
        "latency_ms_median": deixis_core::select::fused::median(&mut stats.latency_ms), "latency_ms_max": stats.latency_ms.iter().copied().fold(None, |m: Option<f64>, x| Some(m.map_or(x, |m| m.max(x)))),
        "decision_latency_ms": stats.decision_ms, "state": controller.state().name()});
    events.emit(summary);
    view.close();
    drop(autopilot);
    drop(server);
    drop(capture);
    let bag = events.finish_bag();
    drop(events);
    drop(log);
    bag?;
    if let Some(e) = failure {
        bail!("{e} ({} frames were processed; no file was written)", stats.processed);
    }
    outputs.commit()
}
