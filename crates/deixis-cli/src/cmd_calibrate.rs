//! `deixis calibrate`: average the tracked user's T-pose frames into a
//! calibration file.

use crate::io::{read, write_atomic};
use anyhow::{bail, Context, Result};
use deixis_core::calibration::Calibration;
use deixis_core::log::read_log;
use deixis_core::tracking::UserTracker;
use std::path::PathBuf;

/// Build a calibration file from the user's T-pose frames.
#[derive(clap::Args)]
#[command(
    after_help = "Example: record a few seconds of the user standing with both arms straight out to
the sides, facing the UAV at a known distance, then:
  deixis calibrate --log tpose.jsonl --distance-m 3 --torso-m 0.52 --height-m 1.78 -o me.json
  deixis select --log flight.jsonl --calibration me.json

Frames where both arms stand 60°–120° out from the torso count as T-pose;
each joint is the mean of its present values over them."
)]
pub struct Args {
    /// The observation log of the calibration recording.
    #[arg(long, value_name = "FILE")]
    log: PathBuf,
    /// Distance from the camera to the user, m (the paper used 3).
    #[arg(long)]
    distance_m: f64,
    /// The user's torso, neck to mid-hip, m.
    #[arg(long)]
    torso_m: f64,
    /// The user's height, m.
    #[arg(long)]
    height_m: f64,
    /// Write the calibration here (default: standard output).
    #[arg(short = 'o', long, value_name = "FILE")]
    output: Option<PathBuf>,
}

pub fn run(a: Args) -> Result<()> {
    for (flag, name, v) in [
        ("--distance-m", "distance_m", a.distance_m),
        ("--torso-m", "torso_m", a.torso_m),
        ("--height-m", "height_m", a.height_m),
    ] {
        deixis_core::calibration::check_range(name, v).map_err(|m| anyhow::anyhow!("{flag}: {m}"))?;
    }
    let log = read_log(&read(&a.log)?).with_context(|| format!("{}", a.log.display()))?;
    let mut tracker = UserTracker::default();
    let mut user = Vec::new();
    let mut last_trial: Option<&Option<String>> = None;
    for f in &log.frames {
        if last_trial != Some(&f.trial) {
            tracker.reset();
            last_trial = Some(&f.trial);
        }
        if let Some(i) = tracker.pick(&f.people) {
            user.push(f.people[i]);
        }
    }
    let Some((cal, used)) = Calibration::from_tpose(&user, a.distance_m, a.torso_m, a.height_m) else {
        bail!(
            "no T-pose frame in {} ({} frames with a user): the user must face the camera with both arms straight out to the sides, and joints 1-8 must be seen",
            a.log.display(),
            user.len()
        );
    };
    eprintln!(
        "deixis: calibration averaged over {used} T-pose frames of {} with a user",
        user.len()
    );
    let text = format!("{}\n", cal.to_json());
    match &a.output {
        Some(p) => write_atomic(p, &text)?,
        None => crate::io::out(&text)?,
    }
    Ok(())
}
