//! Accuracy on logs unlike the paper's protocols: users anywhere in the view
//! (off-centre), 2–3 px keypoint noise, missed and false boxes, bystanders,
//! gestures at windows, at the wall between them, and T-poses. `fused-ray`
//! must reach F1 ≥ 0.90 and MCC ≥ 0.75 there, far above `paper-3d`.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::anthropometry::Proportions;
use deixis_core::camera::Camera;
use deixis_core::engine::SelectOptions;
use deixis_core::select::Method;
use deixis_sim::experiment::{decide, score};
use deixis_sim::geom::UavCamera;
use deixis_sim::human::{Human, Pose};
use deixis_sim::observe::{Noise, TrialSpec};
use deixis_sim::protocol::{self, point_at, CalibrationMode, Protocol, User};
use deixis_sim::scene::Building;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The bar of issue 2 for the default method.
const MIN_F1: f64 = 0.90;
const MIN_MCC: f64 = 0.75;

fn off_centre(seed: u64, trials: usize, sigma_px: f64) -> Protocol {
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
        let y = 3.0 + 5.0 * rng.gen::<f64>();
        let x = (rng.gen::<f64>() - 0.5) * 1.1 * y; // up to ±29° off the axis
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
        let height = 1.8 + 1.2 * rng.gen::<f64>();
        out.push((
            TrialSpec {
                name: format!("oc-{k}"),
                experiment: "off-centre".into(),
                row: 1,
                building: building.clone(),
                camera: UavCamera {
                    intrinsics: Camera::BEBOP2,
                    position_m: [0.0, 0.0, height],
                    yaw_rad: 0.0,
                    pitch_rad: (4.0 + 6.0 * rng.gen::<f64>()).to_radians(),
                },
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

#[test]
fn fused_ray_is_accurate_off_centre() {
    for (seed, sigma) in [(21u64, 2.0), (22, 3.0)] {
        let p = off_centre(seed, 160, sigma);
        let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
        let positives = run.truth.iter().filter(|t| t.window.is_some()).count();
        assert!(
            positives > 40 && positives < 140,
            "a mix of positives and negatives: {positives}"
        );
        let ours = score(&run.truth, &decide(&run, SelectOptions::default()), |_| true);
        let paper = score(
            &run.truth,
            &decide(
                &run,
                SelectOptions {
                    method: Method::Paper3d,
                    ..SelectOptions::default()
                },
            ),
            |_| true,
        );
        eprintln!(
            "σ {sigma} px: fused-ray F1 {:?} MCC {:?} ({ours:?}); paper-3d F1 {:?}",
            ours.f1(),
            ours.mcc(),
            paper.f1()
        );
        assert!(ours.f1().unwrap() >= MIN_F1, "σ {sigma}: F1 {:?}", ours.f1());
        assert!(ours.mcc().unwrap() >= MIN_MCC, "σ {sigma}: MCC {:?}", ours.mcc());
        assert!(ours.f1().unwrap() > paper.f1().unwrap_or(0.0) + 0.3);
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
    let p = off_centre(22, 160, 3.0);
    let run = protocol::run(&p, 22, CalibrationMode::True, |_, _| {});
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
    let p = off_centre(22, 160, 3.0);
    let run = protocol::run(&p, 22, CalibrationMode::True, |_, _| {});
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
                    let n = u.get(1).unwrap();
                    (m.u - n.x).abs() < 15.0 && m.v > n.y && m.v < n.y + 45.0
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
