//! `deixis select`: replay an observation log and print decisions.

use crate::io::read;
use anyhow::{bail, Context, Result};
use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, FrameOut, SelectOptions};
use deixis_core::hold::{HoldEngine, HoldParams};
use deixis_core::log::{decision_to_json, decision_to_json_3d, Decision, Header, Line, StreamReader};
use deixis_core::select::Method;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;

/// Replay an observation log and print decisions as JSON Lines.
#[derive(clap::Args)]
#[command(
    after_help = "Prints one line per trial (frames sharing `trial`); when frames carry no trial,
one per pointing hold found on the stream (`hold-1`, ..., with `t_start` and
`t_end`, decided when the hold ends or after 4 s of it), or per window of
--window-s seconds with --segment windows:
  {\"trial\": \"exp1-p3-a2\", \"method\": \"fused-ray\", \"window\": \"w3\", \"frames\": 64,
   \"votes\": {\"none\": 23, \"w3\": 41}, \"target_px\": [180.2, 300.7]}

Examples:
  deixis select --log flight.jsonl
  deixis select --log flight.jsonl --method paper-3d --per-frame --smooth 1
  deixis select --log flight.jsonl --height-m 1.82      # no calibration: general model"
)]
pub struct Args {
    /// The observation log (JSON Lines, format deixis-observations v1); `-`
    /// reads a live stream on standard input and prints each decision as
    /// soon as its trial (or time window) ends.
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// A calibration file (JSON); overrides the log's own.
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// The selector: fused-ray (ours, default), paper-3d or paper-2d.
    #[arg(long, default_value = "fused-ray")]
    method: String,
    /// Keypoint smoothing: mean of the last N present values (1 = off).
    #[arg(long, default_value_t = 10)]
    smooth: usize,
    /// Decision window in seconds for frames without a trial (with
    /// `--segment windows`).
    #[arg(long, default_value_t = 4.0)]
    window_s: f64,
    /// Frames without a trial: decided per pointing hold (`holds`, the
    /// default) or per tumbling window of --window-s seconds (`windows`).
    #[arg(long, default_value = "holds", value_parser = ["holds", "windows"])]
    segment: String,
    /// One line per frame instead of per decision.
    #[arg(long)]
    per_frame: bool,
    /// Add `window_camera_m` to each decision: the chosen window's centre on
    /// the facade in the camera frame (x right, y down, z forward), metres —
    /// where to fly. fused-ray only; null otherwise.
    #[arg(long)]
    target_3d: bool,
    /// The user's height, m, for the general model (used when neither the log
    /// nor --calibration has a calibration).
    #[arg(long)]
    height_m: Option<f64>,
}

fn resolve_calibration(a: &Args, method: Method, header: &Header) -> Result<Calibration> {
    Ok(match &a.calibration {
        Some(p) => Calibration::from_json_str(&read(p)?).with_context(|| format!("{}", p.display()))?,
        None => match &header.calibration {
            Some(c) => c.clone(),
            None => {
                if method != Method::Paper2d {
                    eprintln!(
                        "deixis: note: no calibration in the log or given; using the general model (average adult{})",
                        a.height_m.map_or(" of 1.70 m".to_string(), |h| format!(", {h} m tall"))
                    );
                }
                Calibration::general(&header.camera, a.height_m)
            }
        },
    })
}

fn decision_line(a: &Args, d: &Decision) -> String {
    if a.target_3d {
        decision_to_json_3d(d)
    } else {
        decision_to_json(d)
    }
}

fn frame_line(f: &FrameOut) -> String {
    json!({"trial": f.trial, "t": f.t, "window": f.window, "target_px": f.target_px}).to_string()
}

/// Replays a log line by line: standard input (`live`: each decision
/// printed as its trial ends) or a file (everything computed before anything
/// is printed, so an error half-way prints nothing). Either way one frame is
/// held at a time: a file costs the memory a stream does.
fn stream(a: &Args, method: Method, input: impl std::io::BufRead, name: &str, live: bool) -> Result<()> {
    let opts = SelectOptions {
        method,
        smooth: a.smooth,
        window_s: a.window_s,
    };
    let mut engine = Engine::new(opts);
    // Per frame, the windows' engine says each frame's vote.
    let mut holds = (a.segment == "holds" && !a.per_frame).then(|| HoldEngine::new(opts, HoldParams::default()));
    let mut reader = StreamReader::default();
    let mut calibration: Option<Calibration> = None;
    let mut out = std::io::stdout().lock();
    let per_frame = a.per_frame;
    let mut held = String::new();
    for (i, line) in input.split(b'\n').enumerate() {
        let n = i + 1;
        let line = line.with_context(|| format!("cannot read {name}"))?;
        let line = String::from_utf8(line).map_err(|e| {
            anyhow::anyhow!(
                "{name}: line {n}, byte {}: not valid UTF-8 text",
                e.utf8_error().valid_up_to() + 1
            )
        })?;
        match reader
            .line(line.trim_end_matches('\r'))
            .with_context(|| name.to_string())?
        {
            Line::Blank => {}
            Line::Header(h) => calibration = Some(resolve_calibration(a, method, &h)?),
            Line::Frame(f) => {
                let (Some(h), Some(cal)) = (reader.header(), calibration.as_ref()) else {
                    continue;
                };
                let d = match holds.as_mut() {
                    Some(he) => he.push(h, cal, &f),
                    None => engine.push(h, cal, &f, &mut |fo: &FrameOut| {
                        if per_frame {
                            held.push_str(&frame_line(fo));
                            held.push('\n');
                        }
                    }),
                };
                if let Some(d) = d.filter(|_| !per_frame) {
                    held.push_str(&decision_line(a, &d));
                    held.push('\n');
                }
                if live && !held.is_empty() {
                    out.write_all(held.as_bytes())
                        .context("cannot write to standard output")?;
                    out.flush().context("cannot write to standard output")?;
                    held.clear();
                }
            }
        }
    }
    let (Some(h), Some(cal)) = (reader.header(), calibration.as_ref()) else {
        bail!("{name}: the log is empty: line 1 must be the header");
    };
    let last = match holds.as_mut() {
        Some(he) => he.flush(h, cal),
        None => engine.flush(h, cal).into_iter().collect(),
    };
    for d in last.iter().filter(|_| !per_frame) {
        held.push_str(&decision_line(a, d));
        held.push('\n');
    }
    out.write_all(held.as_bytes())
        .context("cannot write to standard output")?;
    out.flush().context("cannot write to standard output")
}

pub fn run(a: Args) -> Result<()> {
    let method = Method::parse(&a.method)
        .with_context(|| format!("unknown method `{}` (fused-ray, paper-3d, paper-2d)", a.method))?;
    SelectOptions {
        method,
        smooth: a.smooth,
        window_s: a.window_s,
    }
    .check()
    .map_err(anyhow::Error::msg)?;
    if let Some(h) = a.height_m {
        deixis_core::calibration::check_range("height_m", h).map_err(|m| anyhow::anyhow!("--height-m: {m}"))?;
    }
    if a.log.as_os_str() == "-" {
        return stream(&a, method, std::io::stdin().lock(), "standard input", true);
    }
    let name = a.log.display().to_string();
    let file = std::fs::File::open(&a.log).with_context(|| format!("cannot read {name}"))?;
    if file.metadata().is_ok_and(|m| m.is_dir()) {
        bail!("cannot read {name}: it is a folder, not a file");
    }
    stream(&a, method, std::io::BufReader::new(file), &name, false)
}
