//! A long flight through what `deixis live` runs per frame (perception with
//! the window detector on every 3rd frame, the SLAM on its thread, the
//! procedure's controller), as fast as the machine goes: the rendered
//! procedure (slide, T-pose, turn, point, confirm gesture) played forwards
//! and backwards until MINUTES of video at its frame rate have passed, so
//! that the drone slides to and fro and the SLAM keeps making keyframes.
//! Every minute of video it prints the process's resident memory (VmRSS),
//! the SLAM's map (keyframes, point-table entries) and the median time a
//! frame took; at the end the peak (VmHWM) and the trend of memory over
//! the second half (least-squares slope, MiB per minute of video).
//!
//! `cargo run --release -p deixis-pipeline --features ort --example soak -- [MINUTES] [live|unbounded] [ort|tract]`
//! (10, live, ort): `live` is `deixis live`'s SLAM (at most 40 keyframes,
//! no trajectory kept), `unbounded` the offline defaults.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::{CameraFile, Distortion};
use deixis_core::engine::SelectOptions;
use deixis_pipeline::flight::{Flight, Script};
use deixis_pipeline::live::{CalibrationSource, Controller, LiveOptions};
use deixis_pipeline::{Perception, PerceptionConfig};
use deixis_slam::system::SlamParams;
use deixis_vision::blazepose::default_model_dir;
use deixis_vision::infer::Runtime;
use std::time::Instant;

/// A field of /proc/self/status, in MiB.
fn status_mib(field: &str) -> f64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    s.lines()
        .find(|l| l.starts_with(field))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse::<f64>().ok())
        .map_or(f64::NAN, |kb| kb / 1024.0)
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let minutes: f64 = a.get(1).map_or(10.0, |s| s.parse().unwrap());
    let slam = match a.get(2).map_or("live", String::as_str) {
        "live" => SlamParams::live(),
        "unbounded" => SlamParams::default(),
        s => panic!("{s}: live or unbounded"),
    };
    let backend: Runtime = a.get(3).map_or("ort", String::as_str).parse().unwrap();
    let flight = Flight::new(Script::default()).unwrap();
    let frames: Vec<_> = (0..flight.len()).map(|k| flight.frame(k).unwrap()).collect();
    let fps = Script::default().fps;
    let total = (minutes * 60.0 * fps).round() as usize;
    eprintln!(
        "{} rendered frames at {fps} fps, played to and fro: {total} frames ({minutes} min), {backend:?}, max_keyframes {}",
        frames.len(),
        slam.max_keyframes
    );
    let camera = CameraFile {
        camera: flight.camera,
        distortion: Distortion::default(),
    };
    let mut cfg = PerceptionConfig::live(camera, default_model_dir(), backend);
    cfg.slam = slam;
    let mut perception = Perception::new(cfg).expect("models: run scripts/fetch-models.sh --ort");
    let header = perception.header(None);
    let mut controller = Controller::new(
        LiveOptions::new(SelectOptions::default(), CalibrationSource::General(Some(1.75))),
        &header.camera,
    );
    let mut out = Vec::new();
    let per_minute = (60.0 * fps).round() as usize;
    let (mut ms, mut trend) = (Vec::with_capacity(per_minute), Vec::new());
    let mut decisions = 0;
    let n = frames.len();
    for k in 0..total {
        // To and fro: 0, 1, …, n-1, n-2, …, 1, 0, 1, …
        let cycle = k % (2 * n - 2);
        let mut f = frames[if cycle < n { cycle } else { 2 * n - 2 - cycle }].clone();
        f.index = k as u64;
        f.t = k as f64 / fps;
        let t0 = Instant::now();
        let p = perception.perceive(&f, None).unwrap();
        controller.push(&header, &p, &mut out);
        decisions += out
            .iter()
            .filter(|e| matches!(e, deixis_pipeline::live::Event::Decided(_)))
            .count();
        out.clear();
        ms.push(t0.elapsed().as_secs_f64() * 1e3);
        let r = p.slam.as_ref().unwrap();
        let resets = r.resets;
        if (k + 1) % per_minute == 0 {
            ms.sort_by(f64::total_cmp);
            let rss = status_mib("VmRSS:");
            let minute = (k + 1) / per_minute;
            trend.push((minute as f64, rss));
            println!(
                "minute {minute:3}: RSS {rss:7.1} MiB, map {:4} keyframes {:6} points, frame median {:5.1} ms, SLAM resets {resets}, decisions {decisions}",
                r.keyframes_in_map,
                r.points_in_map,
                ms[ms.len() / 2]
            );
            ms.clear();
        }
    }
    let half = &trend[trend.len() / 2..];
    let m = half.len() as f64;
    let (sx, sy) = half.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0, a.1 + p.1));
    let (mx, my) = (sx / m, sy / m);
    let (sxy, sxx) = half.iter().fold((0.0, 0.0), |a, p| {
        (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.0 - mx).powi(2))
    });
    println!(
        "peak RSS (VmHWM) {:.1} MiB; RSS over the second half: slope {:+.2} MiB per minute of video",
        status_mib("VmHWM:"),
        if sxx > 0.0 { sxy / sxx } else { 0.0 }
    );
}
