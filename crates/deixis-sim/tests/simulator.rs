//! The simulator: projection, ray casting and ground truth, the protocols'
//! trial counts, and determinism.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::anthropometry::Proportions;
use deixis_core::camera::Camera;
use deixis_core::log::write_log;
use deixis_sim::geom::UavCamera;
use deixis_sim::human::{Human, Pose};
use deixis_sim::observe::{simulate_trial, Noise, TrialSpec};
use deixis_sim::protocol::{self, CalibrationMode};
use deixis_sim::scene::{ground_truth, window_box, Building};

fn cam() -> UavCamera {
    UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.0, 0.0, 2.5],
        yaw_rad: 0.0,
        pitch_rad: 0.0,
    }
}

#[test]
fn projection() {
    let c = cam();
    // On the optical axis: the principal point, at the distance as depth.
    let (uv, z) = c.project([0.0, 10.0, 2.5]).unwrap();
    assert!((uv[0] - Camera::BEBOP2.cx).abs() < 1e-9 && (uv[1] - Camera::BEBOP2.cy).abs() < 1e-9);
    assert!((z - 10.0).abs() < 1e-12);
    // 1 m right and 1 m up at 10 m: u = cx + fx/10, v = cy − fy/10.
    let (uv, _) = c.project([1.0, 10.0, 3.5]).unwrap();
    assert!((uv[0] - (Camera::BEBOP2.cx + Camera::BEBOP2.fx / 10.0)).abs() < 1e-9);
    assert!((uv[1] - (Camera::BEBOP2.cy - Camera::BEBOP2.fy / 10.0)).abs() < 1e-9);
    // Behind the camera: nothing.
    assert!(c.project([0.0, -1.0, 2.5]).is_none());
    // Pitched down by θ: a point on the axis of the pitched camera projects to
    // the principal point.
    let p = UavCamera { pitch_rad: 0.2, ..c };
    let (uv, _) = p
        .project([0.0, 10.0 * 0.2f64.cos(), 2.5 - 10.0 * 0.2f64.sin()])
        .unwrap();
    assert!((uv[1] - Camera::BEBOP2.cy).abs() < 1e-9);
    // Yawed right by ψ: the point ahead along the yawed axis.
    let y = UavCamera { yaw_rad: 0.3, ..c };
    let (uv, _) = y.project([10.0 * 0.3f64.sin(), 10.0 * 0.3f64.cos(), 2.5]).unwrap();
    assert!((uv[0] - Camera::BEBOP2.cx).abs() < 1e-9);
}

#[test]
fn windows_and_ground_truth() {
    let b = Building::default();
    let ws = b.windows();
    assert_eq!(ws.len(), 8);
    assert_eq!(ws[0].id, "w1");
    // Column centres at −4.5, −1.5, 1.5, 4.5 m; ground floor 1.0–2.4 m.
    assert!((ws[1].x0 - (-1.5 - 0.6)).abs() < 1e-12 && (ws[1].z1 - 2.4).abs() < 1e-12);
    let c = cam();
    // From (0, 5, 1.4) at w2's centre: w2.
    let o = [0.0, 5.0, 1.4];
    let target = ws[1].centre(b.distance_m);
    let d = deixis_sim::geom::unit(deixis_sim::geom::sub(target, o));
    assert_eq!(ground_truth(&b, &ws, &c, o, d).as_deref(), Some("w2"));
    // At the wall between w2 and w3 (x = 0): none.
    let d = deixis_sim::geom::unit(deixis_sim::geom::sub([0.0, 10.0, 1.7], o));
    assert_eq!(ground_truth(&b, &ws, &c, o, d), None);
    // Away from the building: none.
    assert_eq!(ground_truth(&b, &ws, &c, o, [0.0, -1.0, 0.0]), None);
    // A window outside the image counts as none: look far to the left.
    let away = UavCamera { yaw_rad: -1.2, ..c };
    let d = deixis_sim::geom::unit(deixis_sim::geom::sub(ws[3].centre(b.distance_m), o));
    assert_eq!(ground_truth(&b, &ws, &away, o, d), None);
    let (_, vis) = window_box(&away, &ws[3], b.distance_m).unwrap_or(([0.0; 4], 0.0));
    assert!(vis < 0.5);
}

#[test]
fn human_points_where_asked() {
    let h = Human {
        position_m: [1.0, 4.0],
        heading_rad: 0.0,
        height_m: 1.75,
        pose: Pose::Hanging,
        proportions: Proportions::AVERAGE,
    };
    let target = [3.0, 10.0, 4.0];
    let pose = protocol::point_at(&h, target, None);
    let h = Human { pose, ..h };
    let (o, d) = h.arm_ray().unwrap();
    // The ray from the shoulder passes through the target.
    let t = (target[1] - o[1]) / d[1];
    assert!((o[0] + t * d[0] - target[0]).abs() < 1e-9 && (o[2] + t * d[2] - target[2]).abs() < 1e-9);
    // The right arm for a target on the right; its wrist is an arm's length away.
    assert!(matches!(h.pose, Pose::Point { right: true, .. }));
    let j = h.joints();
    let len = deixis_sim::geom::dot(deixis_sim::geom::sub(j[4], j[2]), deixis_sim::geom::sub(j[4], j[2])).sqrt();
    assert!((len - 0.332 * 1.75).abs() < 1e-9);
}

#[test]
fn protocol_trial_counts() {
    let t2 = protocol::table2(1);
    let count = |p: &protocol::Protocol, e: &str| p.trials.iter().filter(|t| t.0.experiment == e).count();
    assert_eq!(
        (
            count(&t2, "exp0"),
            count(&t2, "exp1"),
            count(&t2, "exp2"),
            count(&t2, "exp3")
        ),
        (24, 24, 24, 32)
    );
    assert!(t2.trials.iter().all(|t| t.0.frames == 64 && t.0.fps == 16.0));
    assert_eq!(protocol::table2(3).trials.len(), 3 * 104);
    let t3 = protocol::table3(1, 1);
    // 6 users × 6 spots × (T-pose + 10 windows), 5 s at 16 fps.
    assert_eq!(t3.trials.len(), 396);
    assert_eq!(t3.users.len(), 6);
    assert!(t3.trials.iter().all(|t| t.0.frames == 80));
    for row in 1..=4 {
        assert_eq!(t3.trials.iter().filter(|t| t.0.row == row).count(), 99);
    }
    let names: std::collections::HashSet<&str> = t3.trials.iter().map(|t| t.0.name.as_str()).collect();
    assert_eq!(names.len(), 396, "trial names are unique");
}

#[test]
fn deterministic() {
    let p = protocol::table2(1);
    let a = protocol::run(&p, 7, CalibrationMode::True, |_, _| {});
    let b = protocol::run(&p, 7, CalibrationMode::True, |_, _| {});
    assert_eq!(write_log(&a.logs[0].1), write_log(&b.logs[0].1));
    assert_eq!(a.truth, b.truth);
    let c = protocol::run(&p, 8, CalibrationMode::True, |_, _| {});
    assert_ne!(write_log(&a.logs[0].1), write_log(&c.logs[0].1));
    // Truth depends on geometry only, not on the noise draws (Table 2 has no aim error).
    assert_eq!(a.truth, c.truth);
}

#[test]
fn observation_model() {
    let spec = TrialSpec {
        name: "x".into(),
        experiment: "e".into(),
        row: 1,
        building: Building::default(),
        camera: cam(),
        human: Human {
            position_m: [0.0, 4.0],
            heading_rad: 0.0,
            height_m: 1.75,
            pose: Pose::TPose,
            proportions: Proportions::AVERAGE,
        },
        frames: 50,
        fps: 16.0,
        t0: 0.0,
    };
    let quiet = Noise {
        keypoint_sigma_px: 0.0,
        keypoint_corr_sigma_px: 0.0,
        keypoint_dropout: 0.0,
        skeleton_miss: 0.0,
        box_miss: 0.0,
        false_box_rate: 0.0,
        bystander_prob: 0.0,
        box_sigma_px: 0.0,
        ..Noise::default()
    };
    let (frames, truth) = simulate_trial(&spec, &quiet, 1);
    assert_eq!(truth.window, None, "a T-pose points at nothing");
    assert_eq!(frames.len(), 50);
    assert!((frames[16].t - 1.0).abs() < 1e-12);
    for f in &frames {
        assert_eq!(f.people.len(), 1);
        // Feet are out of view at 4 m from a camera 2.5 m up: missing, not zero.
        assert!(f.people[0].joints[11].is_none());
        assert!(f.people[0].joints[1].is_some());
        assert_eq!(f.windows.len(), 8, "all eight windows are in view");
        assert!(f.map_points.len() > 100);
    }
    // Every map point lies in the image with a positive depth.
    assert!(frames.iter().flat_map(|f| &f.map_points).all(|p| p.u >= 0.0
        && p.u < 856.0
        && p.v >= 0.0
        && p.v < 480.0
        && p.depth > 0.0));
    // With the default noise some windows are missed and a few joints dropped.
    let (noisy, _) = simulate_trial(
        &spec,
        &Noise {
            bystander_prob: 1.0,
            ..Noise::default()
        },
        1,
    );
    assert!(noisy.iter().any(|f| f
        .windows
        .iter()
        .filter(|b| !b.id.as_deref().unwrap_or("").starts_with("false"))
        .count()
        < 8));
    assert!(noisy.iter().any(|f| f.people.len() == 2), "a bystander appears");
}
