//! Decoding and NMS on hand-made tensors, the letterbox round trip, and AP on
//! the real facade labels.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_vision::ap::{ap50_and_ap50_95, average_precision, ImageBoxes};
use deixis_vision::detect::{decode, iou, nms, Candidate, Layout, Letterbox};
use proptest::prelude::*;
use std::path::PathBuf;

#[test]
fn yolov8_layout() {
    // [1, 4 + 2 classes, 3 boxes], column-major per box: box 0 window 0.9,
    // box 1 class-1 0.8 (not a window), box 2 window 0.2 (below threshold).
    #[rustfmt::skip]
    let data: Vec<f32> = vec![
        100.0, 200.0, 300.0,  // cx
        50.0,  60.0,  70.0,   // cy
        20.0,  10.0,  10.0,   // w
        40.0,  10.0,  10.0,   // h
        0.9,   0.1,   0.2,    // class 0
        0.05,  0.8,   0.1,    // class 1
    ];
    let c = decode(&data, &[1, 6, 3], Layout::V8, &[0], 0.25).unwrap();
    assert_eq!(
        c,
        vec![Candidate {
            b: [90.0, 30.0, 110.0, 70.0],
            score: 0.9f32 as f64,
            class: 0
        }]
    );
    let both = decode(&data, &[1, 6, 3], Layout::V8, &[0, 1], 0.25).unwrap();
    assert_eq!(both.len(), 2);
    assert!(decode(&data, &[1, 6, 3], Layout::V8, &[5], 0.25)
        .unwrap_err()
        .contains("2 classes"));
    assert!(decode(&data, &[1, 6, 4], Layout::V8, &[0], 0.25).is_err());
}

#[test]
fn yolov5_layout() {
    // [1, 2 boxes, 5 + 1 class]: score = objectness × class score.
    let data: Vec<f32> = vec![10.0, 10.0, 4.0, 4.0, 0.5, 0.8, 50.0, 50.0, 8.0, 8.0, 0.9, 0.2];
    let c = decode(&data, &[1, 2, 6], Layout::V5, &[0], 0.3).unwrap();
    assert_eq!(c.len(), 1);
    assert!((c[0].score - 0.4).abs() < 1e-6);
    assert_eq!(c[0].b, [8.0, 8.0, 12.0, 12.0]);
}

#[test]
fn nms_by_class_and_score() {
    let k = nms(
        vec![
            Candidate {
                b: [0.0, 0.0, 10.0, 10.0],
                score: 0.7,
                class: 0,
            },
            Candidate {
                b: [1.0, 0.0, 11.0, 10.0],
                score: 0.9,
                class: 0,
            }, // IoU 0.82 with the first
            Candidate {
                b: [1.0, 0.0, 11.0, 10.0],
                score: 0.6,
                class: 1,
            }, // other class: kept
            Candidate {
                b: [20.0, 0.0, 30.0, 10.0],
                score: 0.5,
                class: 0,
            },
        ],
        0.5,
    );
    assert_eq!(k.iter().map(|c| c.score).collect::<Vec<_>>(), vec![0.9, 0.6, 0.5]);
}

proptest! {
    #[test]
    fn letterbox_round_trip(w in 1u32..5000, h in 1u32..5000, size in 32u32..1280, fx in 0.0..1.0f64, fy in 0.0..1.0f64) {
        let lb = Letterbox::new(w, h, size);
        let (x, y) = (fx * f64::from(w), fy * f64::from(h));
        let (ix, iy) = lb.to_input(x, y);
        // Inside the input square, and back where it came from.
        prop_assert!(ix >= -1e-9 && ix <= f64::from(size) + 1e-9 && iy >= -1e-9 && iy <= f64::from(size) + 1e-9);
        let (bx, by) = lb.to_image(ix, iy);
        prop_assert!((bx - x).abs() < 1e-6 * (1.0 + x) && (by - y).abs() < 1e-6 * (1.0 + y));
    }

    #[test]
    fn fitted_input_keeps_its_budget_and_beats_the_square(w in 1u32..5000, h in 1u32..5000, side in 1u32..41) {
        // A free-size network's input for a w × h image within side² cells
        // of 32 px: sides multiples of 32, the area kept, and the image
        // never shown smaller than in the square of the same budget.
        let area = u64::from(side * 32).pow(2);
        let (iw, ih) = Letterbox::fit(w, h, area, 32);
        prop_assert!(iw % 32 == 0 && ih % 32 == 0 && iw >= 32 && ih >= 32);
        prop_assert!(u64::from(iw) * u64::from(ih) <= area, "{iw}x{ih} over {area}");
        let fitted = Letterbox::rect(w, h, iw, ih).scale;
        let square = Letterbox::new(w, h, side * 32).scale;
        prop_assert!(fitted >= square - 1e-12, "{fitted} < {square} for {w}x{h} in {iw}x{ih}");
    }

    #[test]
    fn decode_never_panics(data in proptest::collection::vec(-1e6f32..1e6, 0..60), a in 0usize..8, b in 0usize..8) {
        let _ = decode(&data, &[1, a, b], Layout::V8, &[0], 0.1);
        let _ = decode(&data, &[1, a, b], Layout::V5, &[0], 0.1);
    }

    #[test]
    fn nms_keeps_no_overlapping_pair(boxes in proptest::collection::vec((0.0..100.0f64, 0.0..100.0f64, 1.0..30.0f64, 0.0..1.0f64), 0..30)) {
        let c: Vec<Candidate> = boxes.iter().map(|&(x, y, s, score)| Candidate { b: [x, y, x + s, y + s], score, class: 0 }).collect();
        let k = nms(c, 0.5);
        for i in 0..k.len() {
            for j in i + 1..k.len() {
                prop_assert!(iou(&k[i].b, &k[j].b) <= 0.5);
            }
        }
    }
}

#[test]
fn ap_by_hand() {
    // One image, two windows. Detections: a hit (0.9), a miss (0.8), the
    // second window (0.7). Precision/recall: (0.5, 1), (0.5, 0.5), (1, 0.667);
    // the envelope is 1 up to recall 0.5, 0.667 after: AP = (51·1 + 50·0.667)/101.
    let im = ImageBoxes {
        truth: vec![[0.0, 0.0, 10.0, 10.0], [20.0, 0.0, 30.0, 10.0]],
        detections: vec![
            ([0.0, 0.0, 10.0, 10.0], 0.9),
            ([50.0, 50.0, 60.0, 60.0], 0.8),
            ([20.0, 0.0, 30.0, 10.0], 0.7),
        ],
    };
    let ap = average_precision(&[im], 0.5).unwrap();
    assert!((ap - (51.0 + 50.0 * 2.0 / 3.0) / 101.0).abs() < 1e-12);
    assert_eq!(average_precision(&[ImageBoxes::default()], 0.5), None);
}

fn data(rel: &str) -> PathBuf {
    deixis_core::testdata::path(rel)
}

#[test]
fn ap_of_the_labels_themselves_and_of_jittered_ones() {
    // The val labels as perfect detections: AP50 = AP50:95 = 1. Shifted by a
    // tenth of their size, AP50 stays 1 while AP50:95 drops.
    let dir = data("facades/val/labels");
    let mut images = Vec::new();
    let mut shifted = Vec::new();
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files {
        let d = deixis_core::yolo::parse(&std::fs::read_to_string(&f).unwrap(), "x").unwrap();
        let truth: Vec<[f64; 4]> = d
            .iter()
            .filter(|d| d.class == 0 || d.class == 4)
            .filter_map(|d| d.to_box(640, 480))
            .map(|b| [b.x1, b.y1, b.x2, b.y2])
            .collect();
        let det = truth
            .iter()
            .enumerate()
            .map(|(i, b)| (*b, 1.0 - i as f64 * 1e-4))
            .collect();
        let sh = truth
            .iter()
            .enumerate()
            .map(|(i, b)| {
                let dx = 0.1 * (b[2] - b[0]);
                ([b[0] + dx, b[1], b[2] + dx, b[3]], 1.0 - i as f64 * 1e-4)
            })
            .collect();
        images.push(ImageBoxes {
            truth: truth.clone(),
            detections: det,
        });
        shifted.push(ImageBoxes { truth, detections: sh });
    }
    let (a50, a5095) = ap50_and_ap50_95(&images).unwrap();
    assert!((a50 - 1.0).abs() < 1e-12 && (a5095 - 1.0).abs() < 1e-12);
    let (s50, s5095) = ap50_and_ap50_95(&shifted).unwrap();
    assert!((s50 - 1.0).abs() < 1e-12, "IoU of a 10% shift is 0.82");
    assert!(s5095 < 0.8 && s5095 > 0.5, "{s5095}");
}
