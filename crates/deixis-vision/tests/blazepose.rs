//! The BlazePose stage against the real thing: MediaPipe's own landmarks
//! (golden file made by tools/mediapipe_golden.py with mediapipe 0.10.14)
//! and OpenPose's own BODY_25 output on the same photo and video. Needs the
//! models: `scripts/fetch-models.sh` (scripts/test.sh runs it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::testdata;
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions};
use deixis_vision::media::{read_image, Frames};
use std::path::Path;

fn estimator(options: PoseOptions) -> PoseEstimator {
    PoseEstimator::load_tract(&default_model_dir(), options)
        .unwrap_or_else(|e| panic!("{e} — the pose tests need the models: run scripts/fetch-models.sh"))
}

/// The heavy landmark model (the pixel-level default), on tract.
fn heavy_estimator(options: PoseOptions) -> PoseEstimator {
    estimator(PoseOptions {
        model: LandmarkModel::Heavy,
        ..options
    })
}

#[cfg(feature = "ort")]
fn ort_estimator(options: PoseOptions) -> PoseEstimator {
    PoseEstimator::load_ort(&default_model_dir(), options)
        .unwrap_or_else(|e| panic!("{e} — the ort tests need ONNX Runtime: run scripts/fetch-models.sh --ort"))
}

fn still() -> PoseOptions {
    PoseOptions {
        tracking: false,
        ..PoseOptions::default()
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[v.len() / 2]
}

#[test]
fn agrees_with_mediapipe_on_its_own_photos() {
    mediapipe_check(estimator);
}

#[cfg(feature = "ort")]
#[test]
fn ort_agrees_with_mediapipe_on_its_own_photos() {
    mediapipe_check(ort_estimator);
}

#[cfg(feature = "ort")]
#[test]
fn ort_agrees_with_openpose() {
    openpose_check(ort_estimator);
}

fn mediapipe_check(estimator: fn(PoseOptions) -> PoseEstimator) {
    let golden: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/mediapipe-people.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(golden["mediapipe"], "0.10.14");
    // MediaPipe has no tiled second look: compare like with like.
    let mut est = estimator(PoseOptions {
        tiles: false,
        ..still()
    });
    let (mut all, mut compared, mut worst) = (Vec::new(), 0, 0.0f64);
    for e in golden["images"].as_array().unwrap() {
        let name = e["image"].as_str().unwrap();
        let img = read_image(&testdata::path(&format!("people/{name}"))).unwrap();
        let people = est.process(&img).unwrap();
        let Some(g) = e["landmarks"].as_array() else {
            assert!(
                people.is_empty(),
                "{name}: MediaPipe finds nobody, we find {}",
                people.len()
            );
            continue;
        };
        assert!(!people.is_empty(), "{name}: MediaPipe finds a person, we find nobody");
        // MediaPipe reports one person: compare with ours nearest to it.
        let errors = people
            .iter()
            .map(|p| {
                (0..33)
                    .filter(|&k| g[k][3].as_f64().unwrap() > 0.5)
                    .map(|k| {
                        let (x, y) = (g[k][0].as_f64().unwrap(), g[k][1].as_f64().unwrap());
                        (p.landmarks[k].x - x).hypot(p.landmarks[k].y - y)
                    })
                    .collect::<Vec<f64>>()
            })
            .min_by(|a, b| median(a.clone()).total_cmp(&median(b.clone())))
            .unwrap();
        let m = median(errors.clone());
        eprintln!("{name}: median {m:.2} px over {} visible landmarks", errors.len());
        worst = worst.max(m);
        all.extend(errors);
        compared += 1;
    }
    let m = median(all.clone());
    eprintln!(
        "{compared} photos, {} visible landmarks: median {m:.2} px, worst photo's median {worst:.2} px",
        all.len()
    );
    assert!(compared >= 14, "only {compared} photos compared");
    assert!(m < 2.0, "median {m:.2} px");
    assert!(worst < 5.0, "a photo's median is {worst:.2} px");
}

/// Per joint 1..=8 (OpenPose's indices), the distances in units of the
/// person's torso: neck to mid-hip where OpenPose sees the mid-hip, else the
/// shoulder width (the video shows no hips; the shoulders are narrower
/// than the torso is long, so the bound is stricter, not looser).
fn compare_with_openpose(
    ours: &deixis_core::skeleton::Skeleton,
    theirs: &deixis_core::skeleton::Skeleton,
) -> Vec<(usize, f64)> {
    let torso = match (theirs.get(1), theirs.get(8)) {
        (Some(n), Some(h)) => n.dist(&h),
        _ => theirs
            .get(2)
            .zip(theirs.get(5))
            .map(|(a, b)| a.dist(&b))
            .expect("OpenPose has shoulders"),
    };
    (1..=8)
        .filter_map(|j| Some((j, ours.get(j)?.dist(&theirs.get(j)?) / torso)))
        .collect()
}

#[test]
fn agrees_with_openpose_on_a_photo_and_a_video() {
    openpose_check(estimator);
}

/// The heavy model keeps OpenPose's keypoint definition as the full one
/// does (same bounds), so its BODY_25 reads the same downstream.
#[test]
fn heavy_agrees_with_openpose_on_a_photo_and_a_video() {
    openpose_check(heavy_estimator);
}

#[test]
fn landmark_models_by_name() {
    assert_eq!("heavy".parse::<LandmarkModel>(), Ok(LandmarkModel::Heavy));
    assert_eq!("full".parse::<LandmarkModel>(), Ok(LandmarkModel::Full));
    assert!("lite".parse::<LandmarkModel>().unwrap_err().contains("full or heavy"));
    assert_eq!(PoseOptions::default().model, LandmarkModel::Full);
    for m in [LandmarkModel::Full, LandmarkModel::Heavy] {
        assert_eq!(m.name().parse::<LandmarkModel>(), Ok(m));
        assert!(default_model_dir().join(m.file()).exists(), "{}", m.file());
    }
}

fn openpose_check(estimator: fn(PoseOptions) -> PoseEstimator) {
    let mut per_joint: Vec<Vec<f64>> = vec![Vec::new(); 9];
    // The photo: a small person MediaPipe's one look at the frame misses;
    // the tiled second look finds them.
    let mut est = estimator(still());
    let img = read_image(&testdata::path("openpose/COCO_val2014_000000000192.jpg")).unwrap();
    let theirs = deixis_core::openpose::parse_people(
        &std::fs::read_to_string(testdata::path("openpose/COCO_val2014_000000000192_keypoints.json")).unwrap(),
        "photo",
    )
    .unwrap();
    let people = est.process(&img).unwrap();
    assert_eq!(people.len(), 1, "one person in the photo");
    let mut frames = vec![("photo".to_string(), people[0].body25(), theirs[0])];
    // The video, tracked.
    let mut est = estimator(PoseOptions::default());
    let dir = testdata::path("openpose/sign-video/json");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    let video = Frames::open(&testdata::path("openpose/sign-video/video.mp4"), None).unwrap();
    let mut n = 0;
    for (f, file) in video.zip(files.iter()) {
        let f = f.unwrap();
        let theirs = deixis_core::openpose::parse_people(&std::fs::read_to_string(file).unwrap(), "video").unwrap();
        let people = est.process(&f.image).unwrap();
        assert_eq!(people.len(), 1, "frame {}", f.index);
        frames.push((format!("frame {}", f.index), people[0].body25(), theirs[0]));
        n += 1;
    }
    assert_eq!(n, 9, "all 9 video frames");
    assert_eq!(est.detector_runs, 1, "tracking: the detector ran once");
    for (what, ours, theirs) in &frames {
        let d = compare_with_openpose(ours, theirs);
        for &(j, v) in &d {
            per_joint[j].push(v);
        }
        let m = median(d.iter().map(|x| x.1).collect());
        eprintln!("{what}: {} joints compared, median {:.3} torso", d.len(), m);
        assert!(d.len() >= 6, "{what}: only {} of joints 1-8 in both", d.len());
        assert!(m < 0.10, "{what}: median {m:.3} of the torso");
    }
    for (j, v) in per_joint.iter().enumerate().skip(1) {
        if !v.is_empty() {
            eprintln!(
                "joint {j}: median {:.3}, max {:.3} torso over {} frames",
                median(v.clone()),
                v.iter().cloned().fold(0.0, f64::max),
                v.len()
            );
        }
    }
}

/// The ONNX conversion (for ONNX Runtime) computes what the TFLite graph
/// does: both run by tract on the same input.
#[test]
fn onnx_conversion_matches_the_tflite_graph() {
    use deixis_vision::infer::{Backend, Tract};
    for f in ["pose_detection.tflite", "pose_landmark_full.tflite"] {
        let bytes = std::fs::read(default_model_dir().join(f)).expect("models: run scripts/fetch-models.sh");
        let onnx = deixis_vision::onnx::tflite_to_onnx(&bytes, None).unwrap();
        let (mut a, mut b) = (
            Tract::from_tflite_bytes(&bytes, None).unwrap(),
            Tract::from_onnx_bytes(&onnx).unwrap(),
        );
        assert_eq!(a.input_shape(), b.input_shape());
        let n: usize = a.input_shape().iter().product();
        let input: Vec<f32> = (0..n).map(|i| ((i * 7919) % 255) as f32 / 255.0).collect();
        let (mut oa, mut ob) = (Vec::new(), Vec::new());
        a.run(&input, &mut oa).unwrap();
        b.run(&input, &mut ob).unwrap();
        assert_eq!(oa.len(), ob.len());
        for (x, y) in oa.iter().zip(&ob) {
            assert_eq!(x.len(), y.len());
            let scale = x.iter().map(|v| v.abs()).fold(1e-6f32, f32::max);
            let d = x.iter().zip(y).map(|(p, q)| (p - q).abs()).fold(0f32, f32::max);
            assert!(d <= 1e-4 * scale, "{f}: output differs by {d} (scale {scale})");
        }
    }
}

#[test]
fn bad_input_is_an_error_or_nobody_never_a_panic() {
    // Missing models: the message says how to fetch them.
    let e = PoseEstimator::load_tract(Path::new("/nonexistent/models"), still())
        .err()
        .unwrap();
    assert!(e.to_string().contains("fetch-models.sh"), "{e}");
    // A corrupt model file.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("pose_detection.tflite"), b"garbage, not a flatbuffer").unwrap();
    std::fs::write(dir.path().join("pose_landmark_full.tflite"), b"").unwrap();
    let e = PoseEstimator::load_tract(dir.path(), still()).err().unwrap();
    assert!(e.to_string().contains("pose_detection.tflite"), "{e}");
    // A model that is a real TFLite file but the wrong one.
    let models = default_model_dir();
    std::fs::copy(
        models.join("pose_landmark_full.tflite"),
        dir.path().join("pose_detection.tflite"),
    )
    .unwrap();
    std::fs::copy(
        models.join("pose_landmark_full.tflite"),
        dir.path().join("pose_landmark_full.tflite"),
    )
    .unwrap();
    let e = PoseEstimator::load_tract(dir.path(), still()).err().unwrap();
    assert!(e.to_string().contains("detector takes"), "{e}");
    // A corrupt image.
    let bad = dir.path().join("bad.jpg");
    let mut bytes = std::fs::read(testdata::path("people/COCO_val2014_000000000241.jpg")).unwrap();
    bytes.truncate(300);
    std::fs::write(&bad, &bytes).unwrap();
    assert!(read_image(&bad).unwrap_err().to_string().contains("bad.jpg"));
    // Nobody there, and a 1-pixel image: zero people.
    let mut est = estimator(still());
    assert!(est
        .process(&image::RgbImage::from_pixel(856, 480, image::Rgb([90, 120, 160])))
        .unwrap()
        .is_empty());
    assert!(est.process(&image::RgbImage::new(1, 1)).unwrap().is_empty());
    assert!(est.process(&image::RgbImage::new(3, 2000)).unwrap().is_empty());
    // A video cut short: an error, no panic, frames before it intact.
    let video = std::fs::read(testdata::path("openpose/sign-video/video.mp4")).unwrap();
    for keep in [100, video.len() / 2, video.len() - 200] {
        let cut = dir.path().join("cut.mp4");
        std::fs::write(&cut, &video[..keep]).unwrap();
        match Frames::open(&cut, None) {
            Err(e) => assert!(e.to_string().contains("cut.mp4"), "{e}"),
            Ok(frames) => {
                let results: Vec<_> = frames.collect();
                assert!(
                    results.iter().any(|r| r.is_err()) || results.len() < 9,
                    "{keep} bytes: no error"
                );
            }
        }
    }
}

#[test]
fn identical_input_gives_identical_output() {
    let img = read_image(&testdata::path("people/COCO_val2014_000000000536.jpg")).unwrap();
    let (mut a, mut b) = (estimator(still()), estimator(still()));
    let (pa, pb) = (a.process(&img).unwrap(), b.process(&img).unwrap());
    assert_eq!(pa.len(), 2, "the detector finds two of the three people");
    assert_eq!(pa, pb);
    assert_eq!(a.process(&img).unwrap(), pa, "still mode keeps no state");
}

/// The mirrored view finds the same person: each landmark flipped back and
/// its side swapped lands near the view's own (a side left unswapped would
/// put the left shoulder on the right one, a torso width away), and the
/// mirror of the mirror is the view itself.
#[test]
fn mirrored_view_finds_the_same_person() {
    assert_eq!(deixis_vision::blazepose::mirrored(11), 12);
    assert_eq!(deixis_vision::blazepose::mirrored(4), 1);
    assert_eq!(deixis_vision::blazepose::mirrored(0), 0);
    assert!((0..39).all(|k| deixis_vision::blazepose::mirrored(deixis_vision::blazepose::mirrored(k)) == k));
    let img = read_image(&testdata::path("people/COCO_val2014_000000000241.jpg")).unwrap();
    let mut est = estimator(still());
    let people = est.process(&img).unwrap();
    assert!(!people.is_empty(), "somebody in the photo");
    let p = &people[0];
    let (m, _) = est
        .landmarks_in(&img, &p.roi, true)
        .unwrap()
        .expect("the mirrored view finds the person");
    let shoulders = (p.landmarks[11].x - p.landmarks[12].x).hypot(p.landmarks[11].y - p.landmarks[12].y);
    // Joints 11-16 (shoulders, elbows, wrists): the median distance between
    // the view's and the mirror's, in shoulder widths.
    let d: Vec<f64> = (11..=16)
        .map(|k| (p.landmarks[k].x - m.landmarks[k].x).hypot(p.landmarks[k].y - m.landmarks[k].y) / shoulders)
        .collect();
    let med = median(d.clone());
    eprintln!("mirror against view, shoulder widths: {d:?}, median {med:.3}");
    // Measured: 0.079 (the six between 0.037 and 0.118); a side left
    // unswapped would be about 1. The network is deterministic; the
    // tolerance is for another CPU's float rounding.
    const MEASURED: f64 = 0.079;
    assert!((med - MEASURED).abs() < 0.01, "median {med:.3} shoulder widths");
    // The unmirrored call is the view itself.
    let (same, _) = est.landmarks_in(&img, &p.roi, false).unwrap().unwrap();
    assert_eq!(same.landmarks, p.landmarks);
}
