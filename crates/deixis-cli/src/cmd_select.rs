//! `deixis select`: replay an observation log and print decisions.

use crate::io::read;
use anyhow::{bail, Context, Result};
use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, FrameOut, SelectOptions};
use deixis_core::log::{decision_to_json, decision_to_json_3d, read_log, Decision, Header, Line, StreamReader};
use deixis_core::select::Method;
use serde_json::json;
use std::io::Write;
use std::path::PathBuf;

/// Replay an observation log and print decisions as JSON Lines.
#[derive(clap::Args)]
#[command(
    after_help = "Prints one line per trial (frames sharing `trial`), or per window of --window-s
seconds when frames carry no trial:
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
    /// Decision window in seconds for frames without a trial.
    #[arg(long, default_value_t = 4.0)]
    window_s: f64,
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

/// A live stream on standard input: decisions as trials end.
fn stream(a: &Args, method: Method) -> Result<()> {
    use std::io::BufRead;
    let opts = SelectOptions {
        method,
        smooth: a.smooth,
        window_s: a.window_s,
    };
    let mut engine = Engine::new(opts);
    let mut reader = StreamReader::default();
    let mut calibration: Option<Calibration> = None;
    let stdin = std::io::stdin();
    let mut out = std::io::stdout().lock();
    let per_frame = a.per_frame;
    for line in stdin.lock().lines() {
        let line = line.context("cannot read standard input")?;
        match reader.line(&line).context("standard input")? {
            Line::Blank => {}
            Line::Header(h) => calibration = Some(resolve_calibration(a, method, &h)?),
            Line::Frame(f) => {
                let (Some(h), Some(cal)) = (reader.header(), calibration.as_ref()) else {
                    continue;
                };
                let mut frames = String::new();
                let d = engine.push(h, cal, &f, &mut |fo: &FrameOut| {
                    if per_frame {
                        frames.push_str(&frame_line(fo));
                        frames.push('\n');
                    }
                });
                if let Some(d) = d.filter(|_| !per_frame) {
                    frames.push_str(&decision_line(a, &d));
                    frames.push('\n');
                }
                out.write_all(frames.as_bytes())
                    .context("cannot write to standard output")?;
                out.flush().context("cannot write to standard output")?;
            }
        }
    }
    let (Some(h), Some(cal)) = (reader.header(), calibration.as_ref()) else {
        bail!("standard input: the log is empty: line 1 must be the header");
    };
    if let Some(d) = engine.flush(h, cal).filter(|_| !per_frame) {
        writeln!(out, "{}", decision_line(a, &d)).context("cannot write to standard output")?;
    }
    Ok(())
}

pub fn run(a: Args) -> Result<()> {
    let method = Method::parse(&a.method)
        .with_context(|| format!("unknown method `{}` (fused-ray, paper-3d, paper-2d)", a.method))?;
    if a.smooth == 0 {
        bail!("--smooth must be at least 1");
    }
    if !(a.window_s.is_finite() && a.window_s > 0.0) {
        bail!("--window-s must be a positive number of seconds");
    }
    if let Some(h) = a.height_m {
        if !(h.is_finite() && (0.5..=2.8).contains(&h)) {
            bail!("--height-m must be a person's height in metres (0.5 to 2.8)");
        }
    }
    if a.log.as_os_str() == "-" {
        return stream(&a, method);
    }
    let text = read(&a.log)?;
    let log = read_log(&text).with_context(|| format!("{}", a.log.display()))?;
    let calibration = resolve_calibration(&a, method, &log.header)?;
    let opts = SelectOptions {
        method,
        smooth: a.smooth,
        window_s: a.window_s,
    };
    // Everything is computed before anything is printed.
    let out = std::cell::RefCell::new(String::new());
    let per_frame = a.per_frame;
    Engine::new(opts).run(
        &log.header,
        &calibration,
        &log.frames,
        |f: &FrameOut| {
            if per_frame {
                let mut o = out.borrow_mut();
                o.push_str(&frame_line(f));
                o.push('\n');
            }
        },
        |d| {
            if !per_frame {
                let mut o = out.borrow_mut();
                o.push_str(&decision_line(&a, &d));
                o.push('\n');
            }
        },
    );
    let mut stdout = std::io::stdout().lock();
    stdout
        .write_all(out.into_inner().as_bytes())
        .context("cannot write to standard output")?;
    Ok(())
}
