//! MoveNet (the converted ONNX graph on tract, and the decoding here)
//! against the same graph on onnxruntime with the graph's decoding in numpy
//! (golden file made by `tools/movenet_eval.py golden`). Needs the model:
//! `scripts/fetch-models.sh` (scripts/test.sh runs it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::skeleton::{Keypoint, Skeleton};
use deixis_core::testdata;
use deixis_vision::blazepose::default_model_dir;
use deixis_vision::media::read_image;
use deixis_vision::movenet::{crop_of, MoveNet, KEYPOINTS, MOVENET_FILE};
use deixis_vision::refine::Crop;

/// The farthest a keypoint lies from onnxruntime's, px (measured: 0.149 px
/// over the 68 keypoints of the four photos, from JPEG decoding and the
/// order of float sums), but for [`NEAR_TIES`].
const KEYPOINT_TOLERANCE_PX: f64 = 0.2;
/// The same for the scores (measured: 0.0050).
const SCORE_TOLERANCE: f64 = 0.006;
/// Keypoints whose heat-map peak may fall in the next cell, where two cells
/// score within float noise of each other (measured: one, a hip of
/// `COCO_val2014_000000000241.jpg`, 2.07 px and 0.072 off).
const NEAR_TIES: usize = 1;

fn movenet() -> MoveNet {
    MoveNet::load(&default_model_dir()).expect("scripts/fetch-models.sh fetches the MoveNet model")
}

#[test]
fn agrees_with_onnxruntime_on_photos() {
    let golden: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/movenet-people.json")).unwrap(),
    )
    .unwrap();
    // The golden file was made with the model the fetch script checks.
    let script =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/fetch-models.sh")).unwrap();
    assert!(script.contains(golden["model_sha256"].as_str().unwrap()));
    assert!(default_model_dir().join(MOVENET_FILE).is_file());
    let mut m = movenet();
    let mut per: Vec<(f64, f64, String)> = vec![];
    for e in golden["images"].as_array().unwrap() {
        let img = read_image(&testdata::path(&format!("people/{}", e["file"].as_str().unwrap()))).unwrap();
        let (w, h) = (f64::from(img.width()), f64::from(img.height()));
        let crop = Crop {
            cx: w / 2.0,
            cy: h / 2.0,
            side: w.max(h),
        };
        let got = m.keypoints(&img, &crop).unwrap();
        let want = e["keypoints"].as_array().unwrap();
        assert_eq!(want.len(), KEYPOINTS);
        for (g, k) in got.iter().zip(want) {
            let k: Vec<f64> = k.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
            per.push((
                (g[0] - k[0]).hypot(g[1] - k[1]),
                (g[2] - k[2]).abs(),
                e["file"].to_string(),
            ));
        }
    }
    per.sort_by(|a, b| b.0.total_cmp(&a.0));
    println!("farthest keypoints: {:?}", &per[..3]);
    assert_eq!(per.len(), 4 * KEYPOINTS);
    for (i, (d, ds, name)) in per.iter().enumerate() {
        if i >= NEAR_TIES {
            assert!(*d <= KEYPOINT_TOLERANCE_PX, "{name}: {d} px");
            assert!(*ds <= SCORE_TOLERANCE, "{name}: score {ds}");
        }
    }
}

fn skeleton(points: &[(usize, f64, f64)]) -> Skeleton {
    let mut sk = Skeleton::default();
    for &(i, x, y) in points {
        sk.joints[i] = Some(Keypoint { x, y, c: 0.9 });
    }
    sk
}

#[test]
fn wrists_move_and_nothing_else() {
    let img = read_image(&testdata::path("people/COCO_val2014_000000000192.jpg")).unwrap();
    let mut m = movenet();
    // The batter's neck, mid-hip and wrists, about where BlazePose puts them.
    let before = skeleton(&[
        (1, 330.0, 222.0),
        (8, 331.0, 277.0),
        (4, 308.0, 287.0),
        (5, 345.0, 226.0),
    ]);
    let mut sk = before;
    assert!(m.place_wrists(&img, &mut sk).unwrap());
    for i in 0..25 {
        if i == 4 {
            let (a, b) = (before.joints[4].unwrap(), sk.joints[4].unwrap());
            assert!((a.x, a.y) != (b.x, b.y), "the wrist moved");
            assert!((a.x - b.x).hypot(a.y - b.y) < 30.0, "and stays on the person");
            assert_eq!(a.c, b.c, "its confidence kept");
        } else {
            assert_eq!(before.joints[i], sk.joints[i], "joint {i}");
        }
    }
    // The same input, the same output.
    let mut again = before;
    m.place_wrists(&img, &mut again).unwrap();
    assert_eq!(again, sk);
    // A missing wrist stays missing; no neck or mid-hip, nothing moves.
    let mut no_wrists = skeleton(&[(1, 330.0, 222.0), (8, 331.0, 277.0)]);
    assert!(!m.place_wrists(&img, &mut no_wrists).unwrap());
    let mut no_torso = skeleton(&[(4, 308.0, 287.0)]);
    assert!(!m.place_wrists(&img, &mut no_torso).unwrap());
    assert_eq!(no_torso.joints[4].unwrap().x, 308.0);
}

#[test]
fn crops_off_the_frame_or_degenerate_are_no_panic() {
    let img = read_image(&testdata::path("people/COCO_val2014_000000000192.jpg")).unwrap();
    let mut m = movenet();
    for (n, h) in [
        ((-5000.0, -5000.0), (-4900.0, -4800.0)),
        ((1e5, 1e5), (1e5, 1e5 + 40.0)),
        ((10.0, 10.0), (10.0, 12.0)),
        ((f64::NAN, 3.0), (4.0, 50.0)),
        ((1e300, 0.0), (0.0, 0.0)),
    ] {
        let mut sk = skeleton(&[(1, n.0, n.1), (8, h.0, h.1), (4, 300.0, 200.0), (7, 310.0, 200.0)]);
        let crop = crop_of(&sk);
        if let Some(c) = crop {
            assert!(c.side.is_finite() && c.side >= 8.0 * 3.0 - 1e-9);
        }
        // Far off the frame the crop is black; the wrists land somewhere
        // finite or the call says why, never a panic.
        match m.place_wrists(&img, &mut sk) {
            Ok(_) => assert!(sk.joints[4].is_none_or(|p| p.x.is_finite() && p.y.is_finite())),
            Err(e) => assert!(!e.0.is_empty()),
        }
    }
}
