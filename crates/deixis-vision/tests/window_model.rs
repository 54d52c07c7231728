//! deixis's own window detector (built in) on the validation photos of
//! ../shared/data/facades: COCO-style AP, precision and recall.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::testdata;
use deixis_vision::ap::{ap50_and_ap50_95, precision_recall_at, ImageBoxes};
use deixis_vision::media::{read_image, Frames};
use deixis_vision::windows::{DetectOptions, WindowDetector};

#[test]
fn builtin_detector_on_the_validation_photos() {
    let mut det = WindowDetector::builtin(DetectOptions {
        min_score: 0.001,
        ..DetectOptions::default()
    })
    .unwrap();
    assert_eq!(det.input_size(), 320);
    // Free height and width: a Bebop 2 frame fills a wide input of at most
    // 320² pixels, a square photo the square.
    assert_eq!(det.input_for(856, 480), (416, 224));
    assert_eq!(det.input_for(1000, 1000), (320, 320));
    let dir = testdata::path("facades/val");
    let Frames::Images { files, .. } = Frames::open(&dir.join("images"), None).unwrap() else {
        panic!("a folder")
    };
    let mut images = Vec::new();
    for f in &files {
        let img = read_image(f).unwrap();
        let stem = f.file_stem().unwrap().to_str().unwrap();
        let text = std::fs::read_to_string(dir.join(format!("labels/{stem}.txt"))).unwrap_or_default();
        let truth = deixis_core::yolo::parse(&text, stem)
            .unwrap()
            .iter()
            .filter(|d| d.class == 0 || d.class == 4)
            .filter_map(|d| d.to_box(img.width(), img.height()))
            .map(|b| [b.x1, b.y1, b.x2, b.y2])
            .collect();
        let found = det.detect(&img).unwrap();
        assert_eq!(found, det.detect(&img).unwrap(), "deterministic");
        images.push(ImageBoxes {
            truth,
            detections: found.iter().map(|w| ([w.x1, w.y1, w.x2, w.y2], w.score)).collect(),
        });
    }
    let (ap50, ap) = ap50_and_ap50_95(&images).unwrap();
    let (p, r) = precision_recall_at(&images, 0.5, 0.5).unwrap();
    eprintln!(
        "{} photos: AP50 {ap50:.3}, AP50:95 {ap:.3}; at score 0.5: precision {p:.3}, recall {r:.3}",
        files.len()
    );
    assert_eq!(files.len(), 57);
    // Measured with the shipped weights (stop 35, CMP counted twice, 45
    // epochs) run at the input of 320² pixels that fits each photo (README,
    // "Windows from images", "The input side"): AP50 0.876, AP50:95 0.528,
    // precision 0.695 and recall 0.917 at 0.5. Within 288², the default
    // until stop 38: 0.878, 0.519, 0.701, 0.923 (the same at 30 epochs:
    // 0.878, 0.509, 0.685, 0.921; stop 32's: 0.878, 0.510, 0.678, 0.927; the
    // weights before them: 0.876, 0.515, 0.712, 0.923). The network is
    // deterministic; the tolerance is for another CPU's float rounding.
    const TOL: f64 = 0.01;
    assert!((ap50 - 0.876).abs() < TOL, "AP50 {ap50:.3}");
    assert!((ap - 0.528).abs() < TOL, "AP50:95 {ap:.3}");
    assert!(
        (p - 0.695).abs() < TOL && (r - 0.917).abs() < TOL,
        "precision {p:.3}, recall {r:.3} at score 0.5"
    );
}

/// The same built-in model on ONNX Runtime (as `deixis live --backend ort`
/// and `deixis detect --backend ort` run it) scores as on tract: the two
/// runtimes differ only in float rounding.
#[cfg(feature = "ort")]
#[test]
fn builtin_detector_on_onnx_runtime_scores_as_on_tract() {
    use deixis_vision::infer::Runtime;
    let opts = DetectOptions {
        min_score: 0.001,
        ..DetectOptions::default()
    };
    let dir = testdata::path("facades/val");
    let models = deixis_vision::blazepose::default_model_dir();
    let score = |rt: Runtime| {
        let mut det = WindowDetector::builtin_on(rt, &models, opts.clone()).expect("scripts/fetch-models.sh --ort");
        deixis_vision::eval::score_folder(&mut det, &dir, &[0, 4], false).unwrap()
    };
    let (t, o) = (score(Runtime::Tract), score(Runtime::Ort));
    eprintln!(
        "AP50 tract {:.4} ort {:.4}; AP50:95 {:.4} {:.4}",
        t.ap50, o.ap50, t.ap50_95, o.ap50_95
    );
    // Measured: equal to the 4th decimal on this machine.
    const TOL: f64 = 0.002;
    assert_eq!(t.photos, o.photos);
    assert!((t.ap50 - o.ap50).abs() < TOL && (t.ap50_95 - o.ap50_95).abs() < TOL);
}
