//! Where `deixis live`'s per-frame time goes: the rendered flight's pointing
//! frames through perception with each stage alone, medians of 40 frames.
//! `cargo run --release -p deixis-pipeline --features ort --example live_stages`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::{CameraFile, Distortion};
use deixis_pipeline::flight::{Act, Flight, Script};
use deixis_pipeline::{Perception, PerceptionConfig, Stages};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseOptions};
use deixis_vision::infer::Runtime;
use std::time::Instant;

fn main() {
    let flight = Flight::new(Script {
        acts: vec![(Act::Slide, 1.5), (Act::Point, 3.0)],
        ..Script::default()
    })
    .unwrap();
    let frames: Vec<_> = (0..flight.len()).map(|k| flight.frame(k).unwrap()).collect();
    jpeg_cost(&frames[0].image);
    if std::env::var_os("JPEG_ONLY").is_some() {
        return;
    }
    let camera = CameraFile {
        camera: flight.camera,
        distortion: Distortion::default(),
    };
    let backends: &[Runtime] = if cfg!(feature = "ort") {
        &[Runtime::Tract, Runtime::Ort]
    } else {
        &[Runtime::Tract]
    };
    for &backend in backends {
        for (name, stages) in [
            ("all", Stages::default()),
            ("all, windows every 3rd", Stages::default()),
            (
                "pose",
                Stages {
                    pose: true,
                    windows: false,
                    slam: false,
                },
            ),
            (
                "windows",
                Stages {
                    pose: false,
                    windows: true,
                    slam: false,
                },
            ),
            (
                "slam",
                Stages {
                    pose: false,
                    windows: false,
                    slam: true,
                },
            ),
        ] {
            let mut cfg = PerceptionConfig::new(camera, default_model_dir());
            cfg.backend = backend;
            cfg.stages = stages;
            cfg.windows_every = if name.contains("every 3rd") { 3 } else { 1 };
            cfg.pose = PoseOptions {
                tracking: true,
                model: LandmarkModel::Full,
                ..PoseOptions::default()
            };
            let mut p = Perception::new(cfg).unwrap();
            let mut ms = Vec::new();
            for f in &frames {
                let t0 = Instant::now();
                p.perceive(f, None).unwrap();
                if flight.act(f.index as usize) == Some(Act::Point) {
                    ms.push(t0.elapsed().as_secs_f64() * 1e3);
                }
            }
            ms.sort_by(f64::total_cmp);
            println!(
                "{backend:?} {name}: median {:.1} ms over {} frames",
                ms[ms.len() / 2],
                ms.len()
            );
        }
    }
}

#[allow(dead_code)]
fn jpeg_cost(img: &image::RgbImage) {
    for (name, im) in [
        ("full", img.clone()),
        (
            "half",
            image::imageops::resize(
                img,
                img.width() / 2,
                img.height() / 2,
                image::imageops::FilterType::Triangle,
            ),
        ),
    ] {
        let mut ms = Vec::new();
        for _ in 0..20 {
            let t0 = Instant::now();
            let mut buf = Vec::new();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, 75)
                .encode_image(&im)
                .unwrap();
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        println!("jpeg {name}: median {:.1} ms", ms[10]);
    }
}
