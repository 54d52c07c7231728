//! Accuracy on logs unlike the paper's protocols: users anywhere in the view
//! (off-centre), 2–3 px keypoint noise, missed and false boxes, bystanders,
//! gestures at windows, at the wall between them, and T-poses. `fused-ray`
//! must reach F1 ≥ 0.90 and MCC ≥ 0.75 there, far above `paper-3d`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::anthropometry::Proportions;
use deixis_core::camera::Camera;
use deixis_core::engine::SelectOptions;
use deixis_core::log::{Decision, Truth};
use deixis_core::metrics::Confusion;
use deixis_core::select::Method;
use deixis_sim::experiment::decide;
use deixis_sim::geom::UavCamera;
use deixis_sim::human::{Human, Pose};
use deixis_sim::observe::{Noise, TrialSpec};
use deixis_sim::protocol::{self, point_at, CalibrationMode, Protocol, User};
use deixis_sim::scene::Building;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The trials `keep` accepts, scored; every trial of a simulated run is
/// decided exactly once.
fn score(truth: &[Truth], decisions: &[Decision], keep: impl Fn(&Truth) -> bool) -> Confusion {
    deixis_sim::experiment::score(truth, decisions, keep).expect("every trial decided once")
}

/// The bar of issue 2 for the default method.
const MIN_F1: f64 = 0.90;
const MIN_MCC: f64 = 0.75;

/// Off-centre F1 and MCC as measured (seeds 21–23, 480 trials a setting;
/// README, "Our method"): independent 2 px, 3 px, and 2 px with 1.5 px
/// persisting. A trial or two either way moves F1 by about 0.005.
const OFF_CENTRE_MEASURED: [(f64, f64, f64, f64); 3] = [
    (2.0, 0.0, 0.970, 0.945),
    (3.0, 0.0, 0.960, 0.929),
    (2.0, 1.5, 0.949, 0.909),
];
const OFF_CENTRE_TOL: f64 = 0.012;

fn off_centre(seed: u64, trials: usize, sigma_px: f64) -> Protocol {
    off_centre_with(seed, trials, sigma_px, Noise::default().keypoint_corr_sigma_px)
}

fn off_centre_with(seed: u64, trials: usize, sigma_px: f64, corr_px: f64) -> Protocol {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let users: Vec<User> = [1.62, 1.71, 1.80, 1.88]
        .iter()
        .enumerate()
        .map(|(i, &h)| User::varied(&format!("u{i}"), h, seed))
        .collect();
    let building = Building {
        distance_m: 14.0,
        floors: 3,
        columns: 5,
        pitch_m: 3.2,
        ..Building::default()
    };
    let windows = building.windows();
    let mut out = Vec::new();
    for k in 0..trials {
        let ui = k % users.len();
        let u = &users[ui];
        let height = 1.8 + 1.2 * rng.gen::<f64>();
        let camera = UavCamera {
            intrinsics: Camera::BEBOP2,
            position_m: [0.0, 0.0, height],
            yaw_rad: 0.0,
            pitch_rad: (4.0 + 6.0 * rng.gen::<f64>()).to_radians(),
        };
        // Anywhere across the view (up to ±29° off the axis), but in it: the
        // neck and the mid-hip inside the image.
        let (x, y) = loop {
            let y = 3.0 + 5.0 * rng.gen::<f64>();
            let x = (rng.gen::<f64>() - 0.5) * 1.1 * y;
            let probe = Human {
                position_m: [x, y],
                heading_rad: 0.0,
                height_m: u.height_m,
                pose: Pose::Hanging,
                proportions: u.proportions,
            };
            let j = probe.joints();
            if [1usize, 8].iter().all(|&k| {
                camera
                    .project(j[k])
                    .is_some_and(|(uv, _)| uv[0] > 20.0 && uv[0] < 836.0 && uv[1] > 20.0 && uv[1] < 460.0)
            }) {
                break (x, y);
            }
        };
        let base = Human {
            position_m: [x, y],
            heading_rad: (rng.gen::<f64>() - 0.5) * 0.4,
            height_m: u.height_m,
            pose: Pose::Hanging,
            proportions: u.proportions,
        };
        let kind = rng.gen::<f64>();
        let pose = if kind < 0.6 {
            let w = &windows[rng.gen_range(0..windows.len())];
            point_at(&base, w.centre(building.distance_m), None)
        } else if kind < 0.8 {
            // The wall halfway between two columns, at a window's height.
            let w = &windows[rng.gen_range(0..windows.len() - 1)];
            point_at(
                &base,
                [
                    w.x1 + 0.5 * (building.pitch_m - building.window_w_m),
                    building.distance_m,
                    0.5 * (w.z0 + w.z1),
                ],
                None,
            )
        } else {
            Pose::TPose
        };
        out.push((
            TrialSpec {
                name: format!("oc-{k}"),
                experiment: "off-centre".into(),
                row: 1,
                building: building.clone(),
                camera,
                human: Human { pose, ..base },
                frames: 64,
                fps: 16.0,
                t0: 0.0,
            },
            ui,
        ));
    }
    let noise = Noise {
        keypoint_sigma_px: sigma_px,
        keypoint_corr_sigma_px: corr_px,
        box_miss: 0.1,
        false_box_rate: 0.1,
        bystander_prob: 0.3,
        aim_sigma_deg: 0.5,
        ..Noise::default()
    };
    Protocol {
        name: "off-centre".into(),
        camera: Camera::BEBOP2,
        noise,
        users,
        trials: out,
    }
}

/// Our own, harder noise model adds an error that persists over frames (AR(1),
/// 1.5 px): no fusion over time removes it. The bar there is lower.
const MIN_F1_CORRELATED: f64 = 0.85;
const MIN_MCC_CORRELATED: f64 = 0.70;

fn pooled(
    sigma: f64,
    corr: f64,
    seeds: std::ops::Range<u64>,
) -> (deixis_core::metrics::Confusion, deixis_core::metrics::Confusion) {
    let mut ours = deixis_core::metrics::Confusion::default();
    let mut paper = deixis_core::metrics::Confusion::default();
    for seed in seeds {
        let p = off_centre_with(seed, 160, sigma, corr);
        let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
        let positives = run.truth.iter().filter(|t| t.window.is_some()).count();
        assert!(
            positives > 40 && positives < 140,
            "a mix of positives and negatives: {positives}"
        );
        ours.merge(&score(&run.truth, &decide(&run, SelectOptions::default()), |_| true));
        let p3 = SelectOptions {
            method: Method::Paper3d,
            ..SelectOptions::default()
        };
        paper.merge(&score(&run.truth, &decide(&run, p3), |_| true));
    }
    (ours, paper)
}

#[test]
fn fused_ray_is_accurate_off_centre() {
    // 480 trials per setting (3 seeds × 160).
    for (sigma, corr, f1, mcc) in OFF_CENTRE_MEASURED {
        let (ours, paper) = pooled(sigma, corr, 21..24);
        let (f, m) = (ours.f1().unwrap(), ours.mcc().unwrap());
        eprintln!(
            "iid {sigma} px + AR(1) {corr} px: fused-ray F1 {f:.3} MCC {m:.3} ({ours:?}); paper-3d F1 {:?}",
            paper.f1()
        );
        assert!(
            (f - f1).abs() <= OFF_CENTRE_TOL,
            "σ {sigma}/{corr}: F1 {f:.3}, measured {f1}"
        );
        assert!(
            (m - mcc).abs() <= OFF_CENTRE_TOL,
            "σ {sigma}/{corr}: MCC {m:.3}, measured {mcc}"
        );
        let (min_f1, min_mcc) = if corr > 0.0 {
            (MIN_F1_CORRELATED, MIN_MCC_CORRELATED)
        } else {
            (MIN_F1, MIN_MCC)
        };
        assert!(f >= min_f1 && m >= min_mcc, "the bar: {ours:?}");
        if corr == 0.0 {
            assert!(f > paper.f1().unwrap_or(0.0) + 0.5);
        }
    }
}

#[test]
fn general_model_average_body_matches_average_user() {
    // With average proportions the general model is exact up to scale, and
    // fused-ray is scale-free: the same decisions as the user's own calibration
    // made without noise.
    let mut p = off_centre(5, 40, 2.0);
    p.users = p
        .users
        .iter()
        .map(|u| User {
            proportions: Proportions::AVERAGE,
            ..u.clone()
        })
        .collect();
    for t in p.trials.iter_mut() {
        t.0.human.proportions = Proportions::AVERAGE;
    }
    let a = protocol::run(&p, 5, CalibrationMode::GeneralWithHeight, |_, _| {});
    let b = protocol::run(&p, 5, CalibrationMode::General, |_, _| {});
    let da = decide(&a, SelectOptions::default());
    let db = decide(&b, SelectOptions::default());
    assert_eq!(
        da.iter().map(|d| &d.window).collect::<Vec<_>>(),
        db.iter().map(|d| &d.window).collect::<Vec<_>>()
    );
}

#[test]
#[ignore = "a diagnostic: prints every wrong decision"]
fn diagnose() {
    let seed: u64 = std::env::var("SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(22);
    let sigma: f64 = std::env::var("SIGMA").ok().and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let corr: f64 = std::env::var("CORR").ok().and_then(|s| s.parse().ok()).unwrap_or(1.5);
    let mut p = off_centre_with(seed, 160, sigma, corr);
    if std::env::var("NOISE0").is_ok() {
        p.noise = Noise {
            keypoint_sigma_px: 0.0,
            keypoint_corr_sigma_px: 0.0,
            keypoint_dropout: 0.0,
            skeleton_miss: 0.0,
            box_sigma_px: 0.0,
            box_miss: 0.0,
            false_box_rate: 0.0,
            map_depth_sigma: 0.0,
            map_px_sigma: 0.0,
            bystander_prob: 0.0,
            aim_sigma_deg: 0.0,
            ..Noise::default()
        };
    }
    let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
    let all = decide(&run, SelectOptions::default());
    let by: std::collections::HashMap<&str, &deixis_core::log::Decision> =
        all.iter().map(|d| (d.trial.as_str(), d)).collect();
    for ((spec, _), t) in p.trials.iter().zip(run.truth.iter()) {
        let d = by[t.trial.as_str()];
        if t.window != d.window {
            let truth_px = spec
                .human
                .arm_ray()
                .and_then(|(o, dd)| spec.building.cast(o, dd))
                .and_then(|h| spec.camera.project(h))
                .map(|x| [x.0[0].round(), x.0[1].round()]);
            eprintln!(
                "{} pose {:?} truth {:?} got {:?} true_px {:?} fused {:?} votes {:?}",
                t.trial,
                matches!(spec.human.pose, Pose::TPose),
                t.window,
                d.window,
                truth_px,
                d.target_px.map(|p| [p[0].round(), p[1].round()]),
                d.votes
            );
        }
    }
}

#[test]
#[ignore = "a diagnostic: writes the off-centre logs to /tmp/offcentre"]
fn write_logs() {
    let p = off_centre(22, 160, 3.0);
    let run = protocol::run(&p, 22, CalibrationMode::True, |_, _| {});
    std::fs::create_dir_all("/tmp/offcentre").unwrap();
    for (name, log) in &run.logs {
        std::fs::write(format!("/tmp/offcentre/{name}.jsonl"), deixis_core::log::write_log(log)).unwrap();
    }
}

#[test]
#[ignore = "a diagnostic: one trial frame by frame"]
fn one_trial() {
    use deixis_core::select::{fused, FrameInput, Workspace};
    let name = std::env::var("TRIAL").unwrap_or_else(|_| "oc-22".into());
    let seed: u64 = std::env::var("SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(22);
    let sigma: f64 = std::env::var("SIGMA").ok().and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let p = off_centre(seed, 160, sigma);
    let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
    for (_, log) in &run.logs {
        let cal = log.header.calibration.clone().unwrap();
        let mut tracker = deixis_core::tracking::UserTracker::default();
        let mut ws = Workspace::default();
        for f in log.frames.iter().filter(|f| f.trial.as_deref() == Some(name.as_str())) {
            let Some(i) = tracker.pick(&f.people) else {
                eprintln!("no user");
                continue;
            };
            let u = f.people[i];
            let input = FrameInput {
                camera: &log.header.camera,
                calibration: &cal,
                user: &u,
                windows: &f.windows,
                map_points: &f.map_points,
            };
            let up = [0.0, -1.0, 0.0];
            let arm = fused::arm_ray(&input, up);
            let r = fused::select(&input, &mut ws);
            let tb_pts = f
                .map_points
                .iter()
                .filter(|m| {
                    u.get(1)
                        .is_some_and(|n| (m.u - n.x).abs() < 15.0 && m.v > n.y && m.v < n.y + 45.0)
                })
                .count();
            eprintln!(
                "t {:.3} person {i} arm {:?} -> {:?} torso-ish points {tb_pts}",
                f.t,
                arm.map(|a| (
                    a.shoulder.map(|x| (x * 100.0).round() / 100.0),
                    a.wrist.map(|x| (x * 100.0).round() / 100.0)
                )),
                r
            );
        }
    }
}

#[test]
#[ignore = "a measurement: F1 and MCC over many trials"]
fn measure() {
    let cases: Vec<(f64, f64)> = std::env::var("CASES")
        .ok()
        .map(|s| {
            s.split(";")
                .map(|c| {
                    let v: Vec<f64> = c.split(",").map(|x| x.parse().unwrap()).collect();
                    (v[0], v[1])
                })
                .collect()
        })
        .unwrap_or(vec![(2.0, 0.0), (3.0, 0.0), (2.0, 1.5), (3.0, 1.5)]);
    for (sigma, corr) in cases {
        let mut c = deixis_core::metrics::Confusion::default();
        for seed in 100..105u64 {
            let mut p = off_centre_with(seed, 160, sigma, corr);
            let env = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
            if let Some(v) = env("MAPD") {
                p.noise.map_depth_sigma = v;
            }
            if let Some(v) = env("MAPPX") {
                p.noise.map_px_sigma = v;
            }
            if let Some(v) = env("BOX") {
                p.noise.box_sigma_px = v;
                p.noise.box_miss = v / 20.0;
                p.noise.false_box_rate = v / 20.0;
            }
            if let Some(v) = env("BYST") {
                p.noise.bystander_prob = v;
            }
            if let Some(v) = env("DROP") {
                p.noise.keypoint_dropout = v;
                p.noise.skeleton_miss = v;
            }
            let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
            c.merge(&score(&run.truth, &decide(&run, SelectOptions::default()), |_| true));
        }
        eprintln!(
            "iid {sigma} px + AR(1) {corr} px: {} trials, F1 {:.3} MCC {:.3} {c:?}",
            c.total(),
            c.f1().unwrap(),
            c.mcc().unwrap()
        );
    }
}

#[test]
fn fused_ray_says_where_the_window_is() {
    // Table 2's Exp3: every gesture at a known window. The decision's
    // window_camera_m against the window's true centre in the camera frame.
    let p = protocol::table2(1);
    let run = protocol::run(&p, 9, CalibrationMode::True, |_, _| {});
    let d = decide(&run, SelectOptions::default());
    let by: std::collections::HashMap<&str, &deixis_core::log::Decision> =
        d.iter().map(|d| (d.trial.as_str(), d)).collect();
    let mut rel = Vec::new();
    for (spec, _) in p.trials.iter().filter(|t| t.0.experiment == "exp3") {
        let d = by[spec.name.as_str()];
        let Some(w) = d.window.as_deref() else { continue };
        let win = spec.building.windows().into_iter().find(|x| x.id == w).unwrap();
        let truth = spec.camera.to_camera(win.centre(spec.building.distance_m));
        let est = d.window_camera_m.expect("fused-ray gives the window's position");
        let err = ((est[0] - truth[0]).powi(2) + (est[1] - truth[1]).powi(2) + (est[2] - truth[2]).powi(2)).sqrt();
        rel.push(err / truth[2]);
    }
    rel.sort_by(f64::total_cmp);
    let median = rel[rel.len() / 2];
    eprintln!(
        "window position error: median {:.1}% of the distance over {} windows, worst {:.1}%",
        100.0 * median,
        rel.len(),
        100.0 * rel[rel.len() - 1]
    );
    assert!(rel.len() >= 28);
    assert!(median < 0.03, "{median}");
}

#[test]
fn paper_3d_needs_the_calibration_distance_and_the_centre() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../examples/calibration-distance.toml"
    ))
    .unwrap();
    let p = deixis_sim::scenario::parse(&text).unwrap().protocol(1);
    let run = protocol::run(&p, 1, CalibrationMode::True, |_, _| {});
    let f1 = |m: Method, e: &str| {
        let d = decide(
            &run,
            SelectOptions {
                method: m,
                ..SelectOptions::default()
            },
        );
        score(&run.truth, &d, |t| t.experiment.as_deref() == Some(e))
            .f1()
            .unwrap_or(0.0)
    };
    // Without noise: paper-3d is right at 3 m on the image centre only.
    assert_eq!(f1(Method::Paper3d, "centre-3m"), 1.0);
    assert_eq!(f1(Method::Paper3d, "centre-6m"), 0.0);
    assert!(f1(Method::Paper3d, "off-3m") < 1.0);
    for e in ["centre-3m", "centre-6m", "off-3m"] {
        assert_eq!(f1(Method::FusedRay, e), 1.0, "{e}");
    }
}

/// Gesture recognition (issue 13): on the non-pointing trials — every
/// gesture, idle standing, the T-pose, each facing away, towards the UAV and
/// side on, and pointing while facing the UAV — the default method decides
/// none; the paper's protocols keep their F1.
#[test]
fn non_pointing_trials_decide_none_and_the_tables_keep_their_f1() {
    let p = protocol::gestures(1, 1);
    let run = protocol::run(&p, 1, CalibrationMode::True, |_, _| {});
    let d = decide(&run, SelectOptions::default());
    assert_eq!(d.len(), 624);
    let named: Vec<&str> = d
        .iter()
        .filter(|x| x.window.is_some())
        .map(|x| x.trial.as_str())
        .collect();
    // Measured (seed 1): 621 of 624 none (99.5%); the three left are side-on
    // views (a wave seen edge-on looks like a raised still arm, and one
    // T-pose side on). The bar is 97%.
    eprintln!("named a window: {named:?}");
    assert!(named.len() <= 3 + 3, "{} of 624 named a window: {named:?}", named.len());
    assert!(named.iter().all(|t| t.contains("-side-")), "{named:?}");
    let f1 = |p: &Protocol, exps: &[&str]| {
        let run = protocol::run(p, 1, CalibrationMode::True, |_, _| {});
        let d = decide(&run, SelectOptions::default());
        score(&run.truth, &d, |t| {
            t.experiment.as_deref().is_some_and(|e| exps.contains(&e))
        })
        .f1()
        .unwrap()
    };
    // Measured (seed 1): Table 2 Exp1-3 0.948, Table 3 0.949 (0.899 with the
    // trial's median skeleton and no held bias in the snap).
    let t2 = f1(&protocol::table2(1), &["exp1", "exp2", "exp3"]);
    let t3 = f1(&protocol::table3(1, 1), &["table3"]);
    eprintln!("Table 2 Exp1-3 F1 {t2:.3}, Table 3 F1 {t3:.3}");
    assert!((t2 - 0.948).abs() < 0.015, "{t2}");
    assert!((t3 - 0.949).abs() < 0.015, "{t3}");
}

/// A log whose shoulder keypoints sit above the arm's pivots, as BlazePose's
/// do (README, "From pixels to decision"), and which says so in its header
/// (`keypoints.shoulder_drop`), decides as the joints themselves do; the
/// same log without the field loses the windows.
#[test]
fn a_log_that_gives_its_shoulder_drop_decides_as_the_joints_do() {
    use deixis_core::log::Keypoints;
    use deixis_core::skeleton::joint;
    let drop = BLAZEPOSE_HEAVY_DROP;
    let p = protocol::table3(1, 1);
    let run = protocol::run(&p, 1, CalibrationMode::True, |_, _| {});
    let base = decide(&run, SelectOptions::default());
    let mut raised = run.clone();
    for (_, log) in &mut raised.logs {
        for f in &mut log.frames {
            for s in &mut f.people {
                let (Some(n), Some(h)) = (s.get(joint::NECK), s.get(joint::MID_HIP)) else {
                    continue;
                };
                for j in [joint::R_SHOULDER, joint::L_SHOULDER] {
                    if let Some(k) = &mut s.joints[j] {
                        k.x -= drop * (h.x - n.x);
                        k.y -= drop * (h.y - n.y);
                    }
                }
            }
        }
    }
    let f1 = |run: &protocol::SimRun| {
        let d = decide(run, SelectOptions::default());
        (score(&run.truth, &d, |_| true).f1().unwrap(), d)
    };
    let f_base = score(&run.truth, &base, |_| true).f1().unwrap();
    let (f_unsaid, _) = f1(&raised);
    for (_, log) in &mut raised.logs {
        log.header.keypoints = Some(Keypoints {
            arm_fit: None,
            estimator: Some("test".into()),
            shoulder_drop: drop,
            wrist_reach: None,
            shoulder_out: 0.0,
        });
    }
    let (f_said, said) = f1(&raised);
    eprintln!("Table 3 F1: joints {f_base:.3}, shoulders raised {f_unsaid:.3}, raised and said {f_said:.3}");
    let same = said.iter().zip(&base).filter(|(a, b)| a.window == b.window).count();
    eprintln!("{same} of {} decisions as with the joints", base.len());
    // Measured (seed 1, 396 trials): joints 0.949, raised 0.730, raised and
    // said 0.950 with 395 of 396 decisions unchanged (the gesture rules
    // judge the arm from the keypoints as given, and change one).
    assert!((f_said - f_base).abs() < 0.01, "{f_said} {f_base}");
    assert!((f_unsaid - 0.730).abs() < 0.02, "{f_unsaid}");
    assert!(same >= 392, "{same}");
}

/// BlazePose heavy's measured drop (`deixis_vision::blazepose::
/// SHOULDER_DROP_HEAVY`; this crate does not depend on deixis-vision).
const BLAZEPOSE_HEAVY_DROP: f64 = 0.064;
