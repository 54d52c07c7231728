//! The pipeline on rendered frames: perception of a rendered person against
//! the rig, a SLAM thread that panics, and a reduced pixel-level protocol
//! (the CI run of `deixis simulate --pixels`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::{Camera, CameraFile, Distortion};
use deixis_core::skeleton::joint;
use deixis_pipeline::pixels::{rig_skeleton, Oracle, PixelOptions};
use deixis_pipeline::{Perception, PerceptionConfig, SourceFrame, Stages};
use deixis_sim::body::{default_dir, ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;
use deixis_slam::system::{Slam, SlamParams};
use deixis_vision::blazepose::default_model_dir;

fn camera_file() -> CameraFile {
    CameraFile {
        camera: Camera::BEBOP2,
        distortion: Distortion::default(),
    }
}

fn frame(img: deixis_sim::pixels::Frame, index: u64) -> SourceFrame {
    SourceFrame {
        source: "rendered".into(),
        index,
        t: index as f64 / 16.0,
        image: deixis_pipeline::pixels::rendered_image(img).unwrap(),
    }
}

fn scene(back_m: f64) -> (Facade, UavCamera, Body, deixis_sim::body::Posed) {
    let a = BodyAssets::load(&default_dir()).unwrap();
    let body = Body::new(&a, &Look::seeded(&a, 11), 1.75).unwrap();
    let b = Building::default();
    let cam = UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.0, 0.0, 2.5],
        yaw_rad: 0.0,
        pitch_rad: 8f64.to_radians(),
    };
    let dir = unit([0.5, 1.0, 0.25]);
    let arms = ArmsPose {
        right: (dir, dir),
        left: body.rest_arms().left,
    };
    let posed = body.pose(&arms, [0.5, back_m], 0.0);
    (Facade::new(&b, 2), cam, body, posed)
}

/// BlazePose on a rendered person seen from behind at 4 and 6 m: the
/// shoulders, elbows and wrists against the rig's joints.
#[test]
fn blazepose_finds_the_rendered_person_near_the_rig_joints() {
    for (back, bound_px) in [(4.0, 12.0), (6.0, 12.0)] {
        let (f, cam, body, posed) = scene(back);
        let mut cfg = PerceptionConfig::new(camera_file(), default_model_dir());
        cfg.stages = Stages {
            pose: true,
            windows: false,
            slam: false,
        };
        let mut p = Perception::new(cfg).unwrap();
        let got = p
            .perceive(&frame(render(&f, &cam, &[(&body, &posed)], 2.0, 1), 0), None)
            .unwrap();
        assert_eq!(got.frame.people.len(), 1, "at {back} m");
        let s = got.frame.people[0];
        let rig = rig_skeleton(&cam, &posed.joints);
        let mut errs: Vec<f64> = (2..=7)
            .filter_map(|j| Some(s.joints[j]?.dist(&rig.joints[j]?)))
            .collect();
        errs.sort_by(f64::total_cmp);
        println!("{back} m: joints 2-7 errors {errs:.1?} px");
        assert!(errs.len() >= 5, "{errs:?}");
        assert!(errs[errs.len() / 2] < bound_px, "{errs:?}");
        // No left/right swap: the right shoulder is on the image's right
        // (seen from behind).
        assert!(s.joints[joint::R_SHOULDER].unwrap().x > s.joints[joint::L_SHOULDER].unwrap().x);
    }
}

/// A panic inside the SLAM thread reaches the caller as an error that
/// says so, never as silence or a hang.
#[test]
fn a_panic_in_the_slam_thread_is_an_error() {
    let mut cfg = PerceptionConfig::new(camera_file(), default_model_dir());
    cfg.stages = Stages {
        pose: false,
        windows: false,
        slam: true,
    };
    let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), SlamParams::default()).unwrap();
    let mut n = 0;
    let tracker = move |g: &deixis_slam::orb::Gray| {
        n += 1;
        if n == 3 {
            panic!("map corrupted at frame 2");
        }
        slam.track(g)
    };
    let mut p = Perception::with_tracker(cfg, Some(tracker)).unwrap();
    let (f, cam, body, posed) = scene(4.0);
    let img = render(&f, &cam, &[(&body, &posed)], 0.0, 1);
    for k in 0..2 {
        assert!(p.perceive(&frame(img.clone(), k), None).is_ok());
    }
    let e = p.perceive(&frame(img.clone(), 2), None).unwrap_err().to_string();
    assert!(
        e.contains("SLAM thread panicked") && e.contains("map corrupted at frame 2"),
        "{e}"
    );
    // And after it, every frame is refused the same way.
    let e = p.perceive(&frame(img, 3), None).unwrap_err().to_string();
    assert!(e.contains("SLAM thread"), "{e}");
}

/// A frame of another size than the camera's is refused, naming both.
#[test]
fn a_frame_of_another_size_is_refused() {
    let mut cfg = PerceptionConfig::new(camera_file(), default_model_dir());
    cfg.stages = Stages {
        pose: false,
        windows: true,
        slam: true,
    };
    let mut p = Perception::new(cfg).unwrap();
    let f = SourceFrame {
        source: "small".into(),
        index: 0,
        t: 0.0,
        image: image::RgbImage::new(64, 48),
    };
    let e = p.perceive(&f, None).unwrap_err().to_string();
    assert!(e.contains("64x48") && e.contains("856x480"), "{e}");
}

/// The reduced pixel-level run of CI: four clips of Table 2 (user at 3 m,
/// the 3 fixed angles, each a clip, and the four windows), every stage's truth swapped in
/// (so the scores are those of selection alone, the harness checked), then
/// the real chain on the same clips with its per-stage account. The clips
/// run on two threads; the oracles' run on one gives the same logs, and the
/// real chain's figures were measured one clip at a time.
#[test]
fn reduced_pixel_level_table2() {
    let p = deixis_sim::protocol::table2(1);
    let mut o = PixelOptions::new(default_model_dir());
    o.every = 8;
    o.gesture_frames = Some(16);
    o.slide_frames = 24;
    o.oracle = Oracle {
        pose: true,
        windows: true,
        map: true,
    };
    o.jobs = 2;
    let mut seen = Vec::new();
    let r = deixis_pipeline::pixels::run(&p, &o, |done, total| seen.push((done, total))).unwrap();
    assert_eq!(seen, (1..=4).map(|k| (k, 4)).collect::<Vec<_>>());
    assert_eq!(r.run.truth.len(), 3 * 3 + 4, "{:?}", r.run.truth);
    o.jobs = 1;
    let one = deixis_pipeline::pixels::run(&p, &o, |_, _| {}).unwrap();
    assert!(one.run == r.run, "the logs depend on the number of jobs");
    o.jobs = 2;
    let score = |run: &deixis_sim::protocol::SimRun, m| {
        let d = deixis_sim::experiment::decide(
            run,
            deixis_core::engine::SelectOptions {
                method: m,
                smooth: 10,
                window_s: 4.0,
            },
        );
        deixis_sim::experiment::score(&run.truth, &d, |_| true).expect("every trial decided once")
    };
    let c = score(&r.run, deixis_core::select::Method::FusedRay);
    println!("oracles: fused-ray {c:?}\n{}", r.account.summary());
    assert_eq!(r.account.boxes_fp + r.account.boxes_fn, 0);
    // Measured: 4 TP, 9 TN of 13 (seed 1; 4 TP, 8 TN, 1 FP before the
    // gesture rules).
    assert_eq!((c.tp, c.tn), (4, 9), "{c:?}");
    // The rig's pointing wrist behind the body (measured: 32 of the 208
    // gesture frames; two trials hidden in every frame): no pose stage sees
    // where those arms end.
    assert_eq!((r.account.wrist_frames, r.account.wrist_hidden), (208, 32));
    assert_eq!(r.account.hidden_trials.len(), 2, "{:?}", r.account.hidden_trials);
    // The truth says the same of each trial (`deixis eval --by arm`).
    let hidden: Vec<&str> = r
        .run
        .truth
        .iter()
        .filter(|t| t.arm_hidden == Some(true))
        .map(|t| t.trial.as_str())
        .collect();
    assert_eq!(hidden, r.account.hidden_trials);
    o.oracle = Oracle::default();
    let r = deixis_pipeline::pixels::run(&p, &o, |_, _| {}).unwrap();
    let c = score(&r.run, deixis_core::select::Method::FusedRay);
    println!("real chain: fused-ray {c:?}\n{}", r.account.summary());
    let a = &r.account;
    // Measured (seed 1, 208 gesture frames, BlazePose heavy, the built-in
    // detector at its 0.5 threshold): the user found in every frame,
    // joints 2-7 4.9 px from the rig (median; 6.8 with the full model), box
    // recall 1.00 and precision 0.975 (1664 matched, 42 false, none on the
    // person to drop; stop 35's weights, CMP counted twice, 45 epochs,
    // within 320², the default since stop 38: the 42 are one dark blotch of
    // the ground's texture in the frame's corner, boxed at 0.50-0.52 in
    // the Exp2 clip; within 288², 0 false; at
    // 30 epochs 133 boxes on the person, dropped by the perception's
    // `ON_BODY`, precision 0.926 before the drop; stop 32's weights,
    // trained with dusk copies, 0.996 and 6 false;
    // the weights before them 0.90, 191
    // false, and in a 288 square rather than the fitted 352 × 224, 96 false
    // and 0.95; the detector trained on St Petersburg alone gave 0.91 and
    // 1.00), every
    // gesture frame posed by the SLAM. The real
    // chain's decisions here: fused-ray 4 TP, 8 TN, 1 FP, 0 FN with the
    // wrist of a foreshortened arm moved out and the shoulders widened (the
    // log's keypoints.wrist_reach and shoulder_out; on the whole of Table 2
    // Exp1-3 F1 0.714 -> 0.776, README); 4/7/2/0 with the reach alone;
    // 3/9/0/1 with neither, from the arm's pivot (the log's
    // keypoints.shoulder_drop); 3/7/2/1 from the shoulder keypoint, 2/9/0/2
    // with the full model and the 0.25 threshold (README).
    assert_eq!(a.user_found, a.frames);
    let mut e = a.joint_err_px.clone();
    e.sort_by(f64::total_cmp);
    let med = e[e.len() / 2];
    assert!((med - 4.9).abs() < 0.5, "joint error median {med}");
    let recall = a.boxes_tp as f64 / (a.boxes_tp + a.boxes_fn) as f64;
    let precision = a.boxes_tp as f64 / (a.boxes_tp + a.boxes_fp) as f64;
    assert!(
        recall > 0.99 && (precision - 0.975).abs() < 0.01,
        "{recall} {precision}"
    );
    assert!(a.boxes_on_body <= 3, "{} dropped on the person", a.boxes_on_body);
    assert_eq!(a.slam_posed, a.frames);
    assert_eq!(
        (c.tp, c.tn, c.fp, c.fn_),
        (4, 8, 1, 0),
        "the real chain changed: {c:?}; update the README and this"
    );
    // What `deixis simulate --pixels` runs by default: the built-in
    // upper-body refiner after BlazePose. Measured (the same 13 trials):
    // joints 2-7 4.0 px from the rig (the refiner places the neck,
    // shoulders and mid-hip; 4.9 without); the same decisions (with the
    // 30-epoch CMP-twice weights 4 TP, 6 TN, 3 FP, 0 FN: two trials whose
    // truth is none named a window). With stop 39's wrist reach measured
    // against the refined shoulders (0.105 / 0.137, was the heavy model's
    // 0.115 / 0.168) the decisions are the same.
    o.refiner = Some(deixis_vision::refine::RefinerModel::Builtin);
    let r = deixis_pipeline::pixels::run(&p, &o, |_, _| {}).unwrap();
    let c = score(&r.run, deixis_core::select::Method::FusedRay);
    println!("real chain, refined: fused-ray {c:?}\n{}", r.account.summary());
    let mut e = r.account.joint_err_px.clone();
    e.sort_by(f64::total_cmp);
    let med = e[e.len() / 2];
    assert!((med - 4.0).abs() < 0.3, "joint error median with the refiner {med}");
    assert_eq!(
        (c.tp, c.tn, c.fp, c.fn_),
        (4, 8, 1, 0),
        "the refined chain changed: {c:?}; update the README and this"
    );
    // The log names its estimator, so every decision's confidence is the
    // estimated keypoints' model's (README, "How sure a decision is"), and
    // its calibration on these 13 trials is what was measured.
    let judged = deixis_sim::experiment::judged_of(&r.run, &[deixis_core::select::Method::FusedRay]);
    assert_eq!(judged.len(), 13);
    for j in &judged {
        assert_eq!(
            j.decision.confidence,
            deixis_core::confidence::assess(&j.decision, true)
        );
        assert!(j.decision.confidence.is_some());
    }
    let e = deixis_core::confidence::ece(&deixis_sim::experiment::reliability_of(&judged)).unwrap();
    println!("refined chain: ECE of the estimated keypoints' model on 13 trials {e:.4}");
    assert!((e - REDUCED_ECE).abs() < 0.005, "ECE {e:.4}, measured {REDUCED_ECE}");
}

/// The estimated keypoints' confidence model's ECE on the reduced Table 2's
/// 13 refined decisions, measured: high, because 8 of them are nones that
/// are right, and the model, fitted on Tables 2 and 3 pooled, gives the
/// none of a pointing user whose rays met no window about 0.47 (0.054 on the 203 decisions of the held-out tables of
/// record; on Table 2 alone 0.247; README, "How sure a decision is").
const REDUCED_ECE: f64 = 0.3526;

/// The pipeline: perception into the engine, a decision when a trial ends
/// and the last one at the end of the stream; a protocol whose camera is too
/// big to render is refused before anything is allocated.
#[test]
fn the_pipeline_decides_as_trials_end() {
    let mut cfg = PerceptionConfig::new(camera_file(), default_model_dir());
    cfg.stages = Stages {
        pose: true,
        windows: true,
        slam: false,
    };
    let mut pl = deixis_pipeline::Pipeline::new(
        Perception::new(cfg).unwrap(),
        deixis_core::engine::SelectOptions {
            method: deixis_core::select::Method::Paper2d,
            smooth: 1,
            window_s: 4.0,
        },
        None,
    );
    let (f, cam, body, posed) = scene(4.0);
    let img = render(&f, &cam, &[(&body, &posed)], 0.0, 1);
    let mut decided = Vec::new();
    for (k, trial) in ["a", "a", "a", "b", "b"].iter().enumerate() {
        let s = pl.step(&frame(img.clone(), k as u64), Some(trial)).unwrap();
        assert_eq!(s.perceived.frame.trial.as_deref(), Some(*trial));
        assert_eq!(s.perceived.frame.people.len(), 1);
        decided.extend(s.decision.map(|d| (k, d.trial, d.frames)));
    }
    decided.extend(pl.finish().map(|d| (5, d.trial, d.frames)));
    assert_eq!(decided, vec![(3, "a".to_string(), 3), (5, "b".to_string(), 2)]);
    assert_eq!(pl.perception().frames, 5);

    let mut p = deixis_sim::protocol::table2(1);
    p.camera.width = 100_000;
    let e = deixis_pipeline::pixels::run(&p, &PixelOptions::new(default_model_dir()), |_, _| {})
        .unwrap_err()
        .to_string();
    assert!(e.contains("100000x480") && e.contains("4096"), "{e}");
}

/// The gestures at pixel level (issue 13): six non-pointing trials of the
/// gestures protocol's first clip, rendered with the rig moving as the
/// skeleton simulator moves it, through BlazePose, the detector and the
/// SLAM: `fused-ray` decides none in each, and the wave's wrist, as
/// BlazePose finds it, sweeps where the arms held out stay.
#[test]
fn reduced_pixel_level_gestures_decide_none() {
    const KEEP: [&str; 6] = [
        "g-user1-s1-r1-away-wave-right",
        "g-user1-s1-r1-away-both-out",
        "g-user1-s1-r1-away-phone-right",
        "g-user1-s1-r1-away-move-left",
        "g-user1-s1-r1-camera-point",
        "g-user1-s1-r1-side-wave-right",
    ];
    let mut p = deixis_sim::protocol::gestures(1, 1);
    p.trials.retain(|(spec, _)| KEEP.contains(&spec.name.as_str()));
    assert_eq!(p.trials.len(), KEEP.len());
    let mut o = PixelOptions::new(default_model_dir());
    o.gesture_frames = Some(16);
    o.slide_frames = 24;
    let r = deixis_pipeline::pixels::run(&p, &o, |_, _| {}).unwrap();
    let d = deixis_sim::experiment::decide(&r.run, deixis_core::engine::SelectOptions::default());
    println!("{}", r.account.summary());
    for x in &d {
        println!(
            "{} {:?} {:?}",
            x.trial,
            x.window,
            x.gesture.map(|g| (g.pointing, g.facing))
        );
    }
    assert_eq!(d.len(), KEEP.len());
    assert!(d.iter().all(|x| x.window.is_none()), "a window named");
    // The right wrist's horizontal spread over the trial (BlazePose's, px).
    let spread = |trial: &str| {
        let xs: Vec<f64> = r
            .run
            .logs
            .iter()
            .flat_map(|l| &l.1.frames)
            .filter(|f| f.trial.as_deref() == Some(trial))
            .filter_map(|f| f.people.first().and_then(|s| s.joints[joint::R_WRIST]).map(|k| k.x))
            .collect();
        assert!(xs.len() >= 8, "{trial}: the right wrist in {} frames", xs.len());
        xs.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - xs.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    // Measured: the wave 35.5 px, the arms held out 4.0 px (pose noise).
    let (wave, out) = (spread(KEEP[0]), spread(KEEP[1]));
    println!("right wrist spread: wave {wave:.1} px, arms out {out:.1} px");
    assert!(wave > 25.0 && out < 6.0, "wave {wave}, arms out {out}");
}

/// The drone hovering 2 m up at frame `f` (16 fps), a few centimetres of
/// drift, as `examples/far_users.rs` flies it.
fn hovering(f: u64) -> UavCamera {
    let t = f as f64 / 16.0;
    UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.03 * (0.9 * t).sin(), 0.03 * (0.6 * t).sin(), 2.0],
        yaw_rad: 0.0,
        pitch_rad: 4f64.to_radians(),
    }
}

/// Nobody in view, nobody found: two of the empty scenes of
/// `examples/far_users.rs` (seed 1, its scenes 5 and 7), 16 frames each from
/// a hovering drone, with the tiled looks down to the quarter and to the
/// eighth squares. Before the tiled looks' region bound
/// (`MAX_TILE_REGION`), the example found a false person in 11 frames of
/// scene 7 down to the quarter squares, and in 7 frames of scene 5 and 11
/// of scene 7 down to the eighth squares (regions of 425–2060 px).
#[test]
fn empty_scenes_show_nobody_in_the_tiles() {
    use deixis_sim::render::value_hash;
    use deixis_vision::blazepose::{LandmarkModel, PoseEstimator, PoseOptions};
    let seed = 1u64;
    for p in [5u64, 7] {
        let b = Building {
            distance_m: 12.0 + 13.0 * value_hash(seed, p as i64, 99),
            floors: 3,
            columns: 6,
            ..Building::default()
        };
        let facade = Facade::new(&b, seed ^ p);
        for levels in [2, 3] {
            let mut est = PoseEstimator::load_tract(
                &default_model_dir(),
                PoseOptions {
                    tile_levels: levels,
                    model: LandmarkModel::Heavy,
                    ..PoseOptions::default()
                },
            )
            .unwrap();
            for f in 0..16u64 {
                let cam = hovering(f);
                let img = render(&facade, &cam, &[], 2.0, seed ^ (p << 16) ^ f);
                let img = deixis_pipeline::pixels::rendered_image(img).unwrap();
                let got = est.process(&img).unwrap();
                assert!(
                    got.is_empty(),
                    "scene {p}, {levels} levels, frame {f}: a false person, region {:?}",
                    got.iter().map(|q| q.roi.size).collect::<Vec<_>>()
                );
            }
        }
    }
}

/// Far users (issue 12): one person 12, 16 and 25 m ahead of a hovering
/// drone (75, 52 and 34 px tall), seen from behind over 12 frames,
/// BlazePose heavy in tracking mode as the pipeline runs it. The whole frame
/// finds them in no frame; the tiled looks find them (within the frames a
/// level's squares are spread over), the eighth squares also at 25 m, and
/// the crop around the last pose keeps them, near the rig's joints; nobody
/// else is found. (`examples/far_users.rs` measures 10 people
/// a distance from 4 to 25 m.)
#[test]
fn far_users_are_found_in_tiles_and_kept() {
    use deixis_vision::blazepose::{LandmarkModel, PoseEstimator, PoseOptions};
    let a = BodyAssets::load(&default_dir()).unwrap();
    let body = Body::new(&a, &Look::seeded(&a, 5), 1.75).unwrap();
    const FRAMES: u64 = 12;
    let mut seen = Vec::new();
    for d in [12.0, 16.0, 25.0] {
        let b = Building {
            distance_m: d + 12.0,
            floors: 3,
            columns: 6,
            ..Building::default()
        };
        let facade = Facade::new(&b, 3);
        let posed = body.pose(&body.rest_arms(), [0.5, d], 0.0);
        // The whole frame alone; the tiles down to the quarter squares; down
        // to the eighth squares (the default).
        let mut found = [0; 3];
        let mut errs = Vec::new();
        for (k, levels) in [0, 2, 3].into_iter().enumerate() {
            let mut est = PoseEstimator::load_tract(
                &default_model_dir(),
                PoseOptions {
                    tiles: levels > 0,
                    tile_levels: levels,
                    model: LandmarkModel::Heavy,
                    ..PoseOptions::default()
                },
            )
            .unwrap();
            let mut first = None;
            for f in 0..FRAMES {
                let cam = hovering(f);
                let img = render(&facade, &cam, &[(&body, &posed)], 2.0, f);
                let img = deixis_pipeline::pixels::rendered_image(img).unwrap();
                let rig = rig_skeleton(&cam, &posed.joints);
                let torso = rig.get(joint::NECK).unwrap().dist(&rig.get(joint::MID_HIP).unwrap());
                for p in est.process(&img).unwrap() {
                    let s = p.body25();
                    assert!(
                        s.get(joint::NECK).unwrap().dist(&rig.get(joint::NECK).unwrap()) < torso,
                        "{d} m, {levels} levels, frame {f}: somebody found who is not the user"
                    );
                    found[k] += 1;
                    first = first.or(Some(f));
                    if k == 2 {
                        errs.extend((2..=7).filter_map(|j| Some(s.get(j)?.dist(&rig.get(j)?))));
                    }
                }
            }
            // Once found, kept in every later frame.
            assert_eq!(
                first.map(|f| FRAMES - f),
                Some(found[k]).filter(|&n| n > 0),
                "{d} m, {levels} levels"
            );
        }
        errs.sort_by(f64::total_cmp);
        let med = errs.get(errs.len() / 2).copied().unwrap_or(f64::NAN);
        println!("{d} m: found {found:?} of {FRAMES} frames, joints 2-7 median {med:.1} px (eighths)");
        seen.push((found, med));
    }
    // Measured: 12 and 16 m found from the second frame by the quarter
    // squares (the first frame's share missed them), then kept; 25 m found
    // only by the eighth squares, from the fifth frame; 1.0, 0.8 and 0.6 px
    // from the rig.
    assert_eq!(
        seen.iter().map(|s| s.0).collect::<Vec<_>>(),
        vec![[0, 11, 11], [0, 11, 11], [0, 0, 8]]
    );
    for (_, med) in seen {
        assert!(med < 1.5, "joint error {med}");
    }
}

/// Motion blur: with the shutter open, the slide's frames (the camera moving
/// 1 m) are the mean of renders along it and differ from the instant's,
/// while the gestures' frames of a still camera and a still person are the
/// same to the byte; the logs' meta records the exposure.
#[test]
fn an_open_shutter_blurs_what_moves_and_nothing_else() {
    let dir = std::env::temp_dir().join(format!("deixis-exposure-{}", std::process::id()));
    let p = deixis_sim::protocol::table2(1);
    let mut o = PixelOptions::new(default_model_dir());
    // Two clips of the one user: each leaves its frames in a folder of its
    // own (they once overwrote each other), named by its first frame's
    // number among the user's (6 + 3 × 2 before the second) and its first
    // trial.
    o.every = 16;
    o.gesture_frames = Some(2);
    o.slide_frames = 6;
    o.oracle = Oracle {
        pose: true,
        windows: true,
        map: true,
    };
    let mut frames = Vec::new();
    for (k, exposure) in [0.0, 1.0].into_iter().enumerate() {
        o.exposure = exposure;
        o.frames_dir = Some(dir.join(k.to_string()));
        let r = deixis_pipeline::pixels::run(&p, &o, |_, _| {}).unwrap();
        assert_eq!(r.run.logs.len(), 1);
        let meta = r.run.logs[0].1.header.meta.as_ref().unwrap();
        assert_eq!(meta["exposure"], exposure);
        let log = dir.join(k.to_string()).join(&r.run.logs[0].0);
        let sorted = |d: &std::path::Path| {
            let mut v: Vec<_> = std::fs::read_dir(d).unwrap().map(|e| e.unwrap().path()).collect();
            v.sort();
            v
        };
        let clips = sorted(&log);
        let names: Vec<_> = clips.iter().map(|c| c.file_name().unwrap().to_str().unwrap()).collect();
        assert_eq!(names, ["000000-exp0-p1-a1", "000012-exp2-p1-a1"], "one folder per clip");
        // The log's time of each frame is its number among the user's
        // frames over the frame rate: the clips' folders read in order (as
        // `deixis draw --frames` reads them) keep the log's times.
        let fps = p.trials[0].0.fps;
        let numbers: Vec<f64> = r.run.logs[0].1.frames.iter().map(|f| f.t * fps).collect();
        let want = [6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 18.0, 19.0, 20.0, 21.0, 22.0, 23.0];
        assert!(
            numbers.len() == want.len() && numbers.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9),
            "{numbers:?}"
        );
        let mut rendered = 0;
        for c in &clips {
            let pngs = sorted(c);
            rendered += pngs.len();
            frames.push(
                pngs.iter()
                    .map(|n| image::open(n).unwrap().to_rgb8())
                    .collect::<Vec<_>>(),
            );
        }
        // Every frame rendered, none lost to another clip's: each clip's
        // slide (not in the log) and the gestures' frames of the log.
        assert_eq!(rendered, 2 * o.slide_frames + r.run.logs[0].1.frames.len());
    }
    std::fs::remove_dir_all(&dir).unwrap();
    let (instant, open) = (&frames[0], &frames[2]);
    assert_eq!(instant.len(), open.len());
    assert!(instant.len() > 6, "{} frames", instant.len());
    for (k, (a, b)) in instant.iter().zip(open).enumerate() {
        let differ = a.as_raw().iter().zip(b.as_raw()).filter(|(x, y)| x != y).count();
        if k < 6 {
            // The slide moves 0.2 m a frame here: the blur reaches most of
            // the picture (measured: 77-85% of the channels).
            assert!(
                differ * 10 > a.as_raw().len() * 7,
                "slide frame {k}: {differ} channels differ"
            );
        } else {
            assert_eq!(differ, 0, "still frame {k}");
        }
    }
}
