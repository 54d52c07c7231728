//! The pose stage on an 856 × 480 frame (frame 0 of the shared sign-language
//! video, resized to the Bebop 2's frame size), per backend: the person
//! detector alone, the landmark model alone (warp, model, decoding), and the
//! whole per-frame stage in tracking mode (the detector does not run while
//! the person is followed), with the full landmark model and the heavy one;
//! and the stage on a frame with nobody in it, with and without the tiled
//! looks for far people.
//! tools/mediapipe_bench.py times MediaPipe's own
//! solution on the same frame for the ratio.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions, TILE_SIDES};
use deixis_vision::media::Frames;

fn frame() -> image::RgbImage {
    let p = deixis_core::testdata::path("openpose/sign-video/video.mp4");
    let f = Frames::open(&p, None).unwrap().next().unwrap().unwrap();
    image::imageops::resize(&f.image, 856, 480, image::imageops::FilterType::Triangle)
}

fn bench_backend(c: &mut Criterion, name: &str, load: fn(PoseOptions) -> PoseEstimator) {
    let img = frame();
    let mut est = load(PoseOptions::default());
    let dets = est.detect(&img).unwrap();
    assert_eq!(dets.len(), 1, "one person in the benchmark frame");
    let roi = dets[0].1;
    c.bench_function(&format!("pose/{name}/detector-856x480"), |b| {
        b.iter(|| est.detect(black_box(&img)).unwrap())
    });
    c.bench_function(&format!("pose/{name}/landmarks"), |b| {
        b.iter(|| est.landmarks(black_box(&img), &roi).unwrap())
    });
    est.process(&img).unwrap();
    // Redetection every 30 frames is part of the stage: leave it on.
    c.bench_function(&format!("pose/{name}/stage-tracking-856x480"), |b| {
        b.iter(|| est.process(black_box(&img)).unwrap())
    });
    // A frame with nobody in it (a facade photo of the St Petersburg
    // validation set, resized), in tracking mode: the whole frame, the
    // half squares and a share of the quarter and eighth ones, against the
    // same down to the quarter squares and the whole frame alone. (Not a flat grey frame: near-zero inputs make denormal
    // activations, which are slow on this CPU and not what a camera sees.)
    let empty = image::imageops::resize(
        &image::open(deixis_core::testdata::path("facades/val/images/img_1.jpg"))
            .unwrap()
            .to_rgb8(),
        856,
        480,
        image::imageops::FilterType::Triangle,
    );
    assert!(est.detect(&empty).unwrap().is_empty(), "nobody in the facade photo");
    for (label, levels) in [
        ("stage-empty-856x480", TILE_SIDES.len()),
        ("stage-empty-to-quarters-856x480", 2),
        ("stage-empty-no-tiles-856x480", 0),
    ] {
        let mut e = load(PoseOptions {
            tiles: levels > 0,
            tile_levels: levels,
            ..PoseOptions::default()
        });
        c.bench_function(&format!("pose/{name}/{label}"), |b| {
            b.iter(|| e.process(black_box(&empty)).unwrap())
        });
    }
    // The heavy landmark model (the pixel-level default), side by side.
    let mut heavy = load(PoseOptions {
        model: LandmarkModel::Heavy,
        ..PoseOptions::default()
    });
    c.bench_function(&format!("pose/{name}/landmarks-heavy"), |b| {
        b.iter(|| heavy.landmarks(black_box(&img), &roi).unwrap())
    });
    heavy.process(&img).unwrap();
    c.bench_function(&format!("pose/{name}/stage-tracking-heavy-856x480"), |b| {
        b.iter(|| heavy.process(black_box(&img)).unwrap())
    });
}

fn tract(o: PoseOptions) -> PoseEstimator {
    PoseEstimator::load_tract(&default_model_dir(), o).expect("models: run scripts/fetch-models.sh")
}

#[cfg(feature = "ort")]
fn ort(o: PoseOptions) -> PoseEstimator {
    PoseEstimator::load_ort(&default_model_dir(), o).expect("ONNX Runtime: run scripts/fetch-models.sh --ort")
}

fn bench(c: &mut Criterion) {
    bench_backend(c, "tract", tract);
    #[cfg(feature = "ort")]
    bench_backend(c, "ort", ort);
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench
}
criterion_main!(benches);
