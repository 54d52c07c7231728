//! The built-in window detector on one 856 × 480 frame end to end
//! (letterbox into 416 × 224, the built-in model's 320² pixels, network,
//! decoding, NMS; within its training side's 288², 352 × 224; and within
//! 384², 512 × 288): a validation facade photo
//! resized to the Bebop 2's frame size; on tract, and with the `ort`
//! feature on ONNX Runtime too.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use deixis_vision::windows::{DetectOptions, WindowDetector};

fn bench(c: &mut Criterion) {
    let p = deixis_core::testdata::path("facades/val/images/img_1.jpg");
    let img = deixis_vision::media::read_image(&p).unwrap();
    let img = image::imageops::resize(&img, 856, 480, image::imageops::FilterType::Triangle);
    let mut det = WindowDetector::builtin(DetectOptions::default()).unwrap();
    assert_eq!(det.input_for(856, 480), (416, 224));
    assert!(!det.detect(&img).unwrap().is_empty(), "windows in the benchmark frame");
    c.bench_function("windows/builtin-856x480", |b| {
        b.iter(|| det.detect(black_box(&img)).unwrap())
    });
    // With a 2 × 2 grid of tiles (`--tiles 2`): five passes.
    let mut tiled = WindowDetector::builtin(DetectOptions {
        tiles: 2,
        ..DetectOptions::default()
    })
    .unwrap();
    c.bench_function("windows/builtin-856x480-tiles2", |b| {
        b.iter(|| tiled.detect(black_box(&img)).unwrap())
    });
    // Within the pixels of the side it was trained at (`--input-side 288`,
    // 352 × 224 for this frame): the default until stop 38, for the ratio.
    let mut trained = WindowDetector::builtin(DetectOptions {
        input_side: Some(deixis_vision::windows::BUILTIN_TRAIN_SIDE as u32),
        ..DetectOptions::default()
    })
    .unwrap();
    assert_eq!(trained.input_for(856, 480), (352, 224));
    c.bench_function("windows/builtin-856x480-side288", |b| {
        b.iter(|| trained.detect(black_box(&img)).unwrap())
    });
    // Within a 384² input's pixels (`--input-side 384`, 512 × 288 for this
    // frame): the side at which the held-out photos pass their bars.
    let mut wide = WindowDetector::builtin(DetectOptions {
        input_side: Some(384),
        ..DetectOptions::default()
    })
    .unwrap();
    assert_eq!(wide.input_for(856, 480), (512, 288));
    c.bench_function("windows/builtin-856x480-side384", |b| {
        b.iter(|| wide.detect(black_box(&img)).unwrap())
    });
    // Models to set beside it (`DEIXIS_BENCH_DETECTORS=a.onnx,b.onnx`), on
    // tract, in the same run: a candidate's cost as a ratio, not a guess.
    for path in std::env::var("DEIXIS_BENCH_DETECTORS")
        .unwrap_or_default()
        .split(',')
        .filter(|s| !s.is_empty())
    {
        let mut d = WindowDetector::load_onnx(std::path::Path::new(path), DetectOptions::default()).unwrap();
        let name = std::path::Path::new(path)
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        d.detect(&img).unwrap();
        c.bench_function(&format!("windows/{name}-856x480"), |b| {
            b.iter(|| d.detect(black_box(&img)).unwrap())
        });
        // A free-size model also within the built-in model's budget and
        // within 384², beside the built-in cases (a fixed-size one takes
        // no input side, and has only the case above).
        for side in [deixis_vision::windows::BUILTIN_SIDE as u32, 384] {
            let Ok(mut d) = WindowDetector::load_onnx(
                std::path::Path::new(path),
                DetectOptions {
                    input_side: Some(side),
                    ..DetectOptions::default()
                },
            ) else {
                continue;
            };
            d.detect(&img).unwrap();
            c.bench_function(&format!("windows/{name}-856x480-side{side}"), |b| {
                b.iter(|| d.detect(black_box(&img)).unwrap())
            });
        }
    }
    // The same model on ONNX Runtime (one intra-op thread), as `deixis live
    // --backend ort` runs it.
    #[cfg(feature = "ort")]
    {
        let dir = deixis_vision::blazepose::default_model_dir();
        let mut det = WindowDetector::builtin_on(deixis_vision::infer::Runtime::Ort, &dir, DetectOptions::default())
            .expect("ONNX Runtime: run scripts/fetch-models.sh --ort");
        assert!(!det.detect(&img).unwrap().is_empty(), "windows in the benchmark frame");
        c.bench_function("windows/builtin-856x480-ort", |b| {
            b.iter(|| det.detect(black_box(&img)).unwrap())
        });
        // Within 384² on ONNX Runtime: the setting of the held-out bars.
        let mut wide = WindowDetector::builtin_on(
            deixis_vision::infer::Runtime::Ort,
            &dir,
            DetectOptions {
                input_side: Some(384),
                ..DetectOptions::default()
            },
        )
        .unwrap();
        assert_eq!(wide.input_for(856, 480), (512, 288));
        c.bench_function("windows/builtin-856x480-side384-ort", |b| {
            b.iter(|| wide.detect(black_box(&img)).unwrap())
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = bench
}
criterion_main!(benches);
