//! What `deixis live` does per frame, at 856 × 480 with a person in view:
//! perception (BlazePose's full landmark model in tracking mode, the
//! built-in window detector on every 3rd frame as `deixis live` runs it,
//! the SLAM on its thread), the procedure's
//! controller, and the live view's picture (drawing, halving, JPEG: as when
//! somebody watches). Frames are the
//! rendered flight of `deixis render --person` (the user pointing, seen by
//! the hovering drone), after its slide has initialised the SLAM; per
//! backend. Frames per second = 1 / the median; `deixis live` reports the
//! same from whole runs (its `summary` event).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{criterion_group, criterion_main, Criterion};
use deixis_core::camera::{CameraFile, Distortion};
use deixis_core::engine::SelectOptions;
use deixis_pipeline::flight::{Act, Flight, Script};
use deixis_pipeline::live::{CalibrationSource, Controller, LiveOptions};
use deixis_pipeline::{Perception, PerceptionConfig, SourceFrame};
use deixis_vision::blazepose::default_model_dir;
use deixis_vision::infer::Runtime;

fn frames() -> (Flight, Vec<SourceFrame>, Vec<SourceFrame>) {
    let flight = Flight::new(Script {
        acts: vec![(Act::Slide, 1.5), (Act::Point, 2.0)],
        ..Script::default()
    })
    .unwrap();
    let all: Vec<SourceFrame> = (0..flight.len()).map(|k| flight.frame(k).unwrap()).collect();
    let slide = all
        .iter()
        .filter(|f| flight.act(f.index as usize) == Some(Act::Slide))
        .cloned()
        .collect();
    let point = all
        .into_iter()
        .filter(|f| flight.act(f.index as usize) == Some(Act::Point))
        .collect();
    (flight, slide, point)
}

fn bench_backend(
    c: &mut Criterion,
    name: &str,
    backend: Runtime,
    slide: &[SourceFrame],
    point: &[SourceFrame],
    flight: &Flight,
) {
    let camera = CameraFile {
        camera: flight.camera,
        distortion: Distortion::default(),
    };
    // As `deixis live` runs it: the window detector on every 3rd frame.
    let cfg = PerceptionConfig::live(camera, default_model_dir(), backend);
    let mut perception = Perception::new(cfg).expect("models: run scripts/fetch-models.sh --ort");
    let header = perception.header(None);
    let mut opts = LiveOptions::new(SelectOptions::default(), CalibrationSource::General(Some(1.75)));
    opts.wait_for_slam = false;
    let mut controller = Controller::new(opts, &header.camera);
    let mut out = Vec::new();
    for f in slide {
        let p = perception.perceive(f, None).unwrap();
        controller.push(&header, &p, &mut out);
    }
    assert!(perception.posed > 0, "the slide initialises the SLAM");
    let mut k = 0usize;
    let mut t = slide.last().map_or(0.0, |f| f.t);
    let mut jpeg = Vec::new();
    c.bench_function(&format!("live/{name}/frame-856x480-person"), |b| {
        b.iter(|| {
            let mut f = point[k % point.len()].clone();
            k += 1;
            t += 1.0 / 15.0;
            f.t = t;
            let p = perception.perceive(&f, None).unwrap();
            controller.push(&header, &p, &mut out);
            out.clear();
            // Somebody watches the live view: its picture every frame.
            let mut img = f.image;
            deixis_pipeline::draw::perceived(&mut img, &camera, &p);
            let half = deixis_pipeline::draw::halved(&img);
            jpeg.clear();
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 75)
                .encode_image(&half)
                .unwrap();
            assert!(!p.frame.people.is_empty(), "the user is in view");
        })
    });
}

fn bench(c: &mut Criterion) {
    let (flight, slide, point) = frames();
    bench_backend(c, "tract", Runtime::Tract, &slide, &point, &flight);
    #[cfg(feature = "ort")]
    bench_backend(c, "ort", Runtime::Ort, &slide, &point, &flight);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
