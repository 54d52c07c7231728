//! Bring-your-own YOLO: tiny ONNX models built here, whose output is a
//! hand-made tensor in the YOLOv8 or YOLOv5 layout, run through tract and the
//! detector — layout told from the shape, letterbox undone, NMS, classes.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_vision::windows::{DetectOptions, WindowDetector};

fn tiny_model(side: i64, dims: &[i64], out: &[f32]) -> Vec<u8> {
    deixis_vision::onnx::constant_output_model(side, dims, out)
}

fn detector(model: &[u8], classes: Vec<usize>) -> Result<WindowDetector, String> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tiny.onnx");
    std::fs::write(&p, model).unwrap();
    WindowDetector::load_onnx(
        &p,
        DetectOptions {
            classes,
            ..DetectOptions::default()
        },
    )
    .map_err(|e| e.0)
}

// Boxes in the 64×64 input: a window at (32, 32) 16×8, a near duplicate
// (suppressed), a box of class 1, and empty rows (as real outputs have more
// boxes than attributes, which is how the layout is told).
const N: usize = 9;
const BOXES: [[f32; 6]; N] = [
    // cx, cy, w, h, class 0, class 1
    [32.0, 32.0, 16.0, 8.0, 0.9, 0.0],
    [33.0, 32.0, 16.0, 8.0, 0.8, 0.0],
    [10.0, 40.0, 8.0, 8.0, 0.05, 0.95],
    [0.0; 6],
    [0.0; 6],
    [0.0; 6],
    [0.0; 6],
    [0.0; 6],
    [0.0; 6],
];

fn check(det: &mut WindowDetector) {
    // 128 × 64: scale 0.5, padded 16 px top and bottom.
    let img = image::RgbImage::new(128, 64);
    let w = det.detect(&img).unwrap();
    assert_eq!(w.len(), 1, "{w:?}");
    let b = w[0];
    assert!((b.x1 - 48.0).abs() < 1e-4 && (b.y1 - 24.0).abs() < 1e-4, "{b:?}");
    assert!((b.x2 - 80.0).abs() < 1e-4 && (b.y2 - 40.0).abs() < 1e-4, "{b:?}");
    assert!((b.score - 0.9).abs() < 1e-6);
}

#[test]
fn yolov8_layout() {
    // [1, 4 + 2, N]: attributes in rows, boxes in columns.
    let mut t = vec![0f32; 6 * N];
    for (i, bx) in BOXES.iter().enumerate() {
        for (k, v) in bx.iter().enumerate() {
            t[k * N + i] = *v;
        }
    }
    let dims = [1, 6, N as i64];
    let mut det = detector(&tiny_model(64, &dims, &t), vec![0]).unwrap();
    assert_eq!(det.input_size(), 64);
    check(&mut det);
    // Both classes as windows: the class-1 box too.
    let mut det = detector(&tiny_model(64, &dims, &t), vec![0, 1]).unwrap();
    assert_eq!(det.detect(&image::RgbImage::new(128, 64)).unwrap().len(), 2);
}

#[test]
fn yolov5_layout() {
    // [1, N, 5 + 2]: a box per row, objectness before the class scores.
    let mut t = Vec::new();
    for bx in BOXES {
        t.extend_from_slice(&bx[..4]);
        t.push(1.0);
        t.extend_from_slice(&bx[4..]);
    }
    let mut det = detector(&tiny_model(64, &[1, N as i64, 7], &t), vec![0]).unwrap();
    check(&mut det);
}

#[test]
fn odd_images_and_models_are_errors_not_panics() {
    let mut t = vec![0f32; 6 * N];
    t[0] = 32.0;
    let model = tiny_model(64, &[1, 6, N as i64], &t);
    let mut det = detector(&model, vec![0]).unwrap();
    assert!(det.detect(&image::RgbImage::new(1, 1)).unwrap().is_empty());
    assert!(det.detect(&image::RgbImage::new(10_000, 10_000)).unwrap().is_empty());
    // A class the model does not have.
    let e = detector(&model, vec![5]).err().unwrap();
    assert!(e.contains("class 5"), "{e}");
    // Not a detector: a non-square input, an output that is not [1, A, B].
    let e = detector(&[], vec![0]).err().unwrap();
    assert!(e.contains("tiny.onnx"), "{e}");
    let e = detector(b"definitely not onnx", vec![0]).err().unwrap();
    assert!(e.contains("tiny.onnx"), "{e}");
    let e = detector(&tiny_model(64, &[6 * N as i64], &t), vec![0]).err().unwrap();
    assert!(e.contains("YOLO"), "{e}");
}

#[test]
fn an_input_side_needs_a_free_size_model_and_a_multiple_of_32() {
    // A model of one fixed 64 × 64 input refuses another side (its output
    // does not matter here).
    let t = vec![0f32; 6 * N];
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("tiny.onnx");
    std::fs::write(&p, tiny_model(64, &[1, 6, N as i64], &t)).unwrap();
    let with_side = |side| {
        WindowDetector::load_onnx(
            &p,
            DetectOptions {
                input_side: Some(side),
                ..DetectOptions::default()
            },
        )
        .err()
        .map(|e| e.0)
    };
    let e = with_side(128).unwrap();
    assert!(e.contains("fixed at 64 × 64"), "{e}");
    // The built-in model's input is free: it takes a side, and the frame's
    // input grows with it.
    let builtin = |side| {
        WindowDetector::builtin(DetectOptions {
            input_side: side,
            ..DetectOptions::default()
        })
    };
    assert_eq!(builtin(None).unwrap().input_for(856, 480), (416, 224));
    assert_eq!(builtin(Some(288)).unwrap().input_for(856, 480), (352, 224));
    let d = builtin(Some(384)).unwrap();
    assert_eq!((d.input_size(), d.input_for(856, 480)), (384, (512, 288)));
    assert_eq!(builtin(Some(384)).unwrap().input_for(1000, 1000), (384, 384));
    for bad in [0, 100, 383, 2080] {
        let e = builtin(Some(bad)).err().unwrap().0;
        assert!(e.contains("multiple of 32"), "{bad}: {e}");
    }
    assert!(builtin(Some(2048)).is_ok());
}
