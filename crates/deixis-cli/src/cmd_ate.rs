//! `deixis ate`: absolute trajectory error of a SLAM run after Sim(3) alignment.

use crate::io::read;
use anyhow::{bail, Context, Result};
use deixis_slam::trajectory::{align_and_ate, parse_tum, path_length};
use std::path::PathBuf;

/// Absolute trajectory error of a TUM trajectory against ground truth.
#[derive(clap::Args)]
#[command(
    after_help = "The estimate is aligned to the ground truth by the Sim(3) of Umeyama (1991)
(rotation, translation and scale: a monocular map has no scale), poses paired
by timestamp within --max-dt-s.

Example:
  deixis ate --estimate run.tum --truth groundtruth.txt"
)]
pub struct Args {
    /// The estimated trajectory (TUM: timestamp tx ty tz qx qy qz qw).
    #[arg(long, value_name = "FILE")]
    estimate: PathBuf,
    /// The ground truth (TUM).
    #[arg(long, value_name = "FILE")]
    truth: PathBuf,
    /// Largest time difference of a pair, s.
    #[arg(long, default_value_t = 0.02)]
    max_dt_s: f64,
    /// Print JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> Result<()> {
    if !(a.max_dt_s.is_finite() && a.max_dt_s >= 0.0) {
        bail!("--max-dt-s must be a non-negative number of seconds");
    }
    let est = parse_tum(&read(&a.estimate)?, &a.estimate.display().to_string())?;
    let gt = parse_tum(&read(&a.truth)?, &a.truth.display().to_string())?;
    let r = align_and_ate(&est, &gt, a.max_dt_s).with_context(|| {
        format!(
            "fewer than 3 poses of {} pair with {} within {} s, or they are collinear",
            a.estimate.display(),
            a.truth.display(),
            a.max_dt_s
        )
    })?;
    let len = path_length(&gt);
    if a.json {
        crate::io::out(&format!(
            "{}\n",
            serde_json::json!({"rmse_m": r.rmse_m, "mean_m": r.mean_m, "max_m": r.max_m, "pairs": r.pairs, "scale": r.scale, "truth_path_m": len})
        ))
    } else {
        crate::io::out(&format!(
            "ATE after Sim(3) alignment: RMSE {:.4} m, mean {:.4} m, max {:.4} m over {} of {} poses; scale {:.4}; ground-truth path {:.2} m\n",
            r.rmse_m,
            r.mean_m,
            r.max_m,
            r.pairs,
            est.len(),
            r.scale,
            len
        ))
    }
}
