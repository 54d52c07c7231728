//! Tracking, smoothing, window association, the temporal decision, metrics
//! and the replay engine.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::decide::Votes;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{Frame, Header, WindowBox};
use deixis_core::metrics::{outcome, Confusion, Outcome};
use deixis_core::select::Method;
use deixis_core::skeleton::{Keypoint, Skeleton};
use deixis_core::tracking::{Smoother, UserTracker};
use deixis_core::windows::{Names, WindowAssociator};

fn person(cx: f64, cy: f64, size: f64) -> Skeleton {
    let mut s = Skeleton::default();
    for j in 0..25 {
        let a = j as f64;
        s.joints[j] = Some(Keypoint {
            x: cx + size * (a * 0.37).sin(),
            y: cy + size * (a * 0.71).cos(),
            c: 0.8,
        });
    }
    s.joints[1] = Some(Keypoint { x: cx, y: cy, c: 0.8 });
    s
}

#[test]
fn tracker_biggest_first_then_nearest() {
    let mut t = UserTracker::default();
    let small = person(100.0, 100.0, 10.0);
    let big = person(400.0, 200.0, 50.0);
    assert_eq!(t.pick(&[small, big]), Some(1));
    // Next frame the user shrank (walked away) but is still nearest.
    let user_far = person(410.0, 205.0, 5.0);
    let stranger_big = person(150.0, 100.0, 80.0);
    assert_eq!(t.pick(&[stranger_big, user_far]), Some(1));
    // Nobody: no user, and the previous position is kept.
    assert_eq!(t.pick(&[]), None);
    assert_eq!(t.pick(&[stranger_big, person(412.0, 206.0, 5.0)]), Some(1));
    t.reset();
    assert_eq!(t.pick(&[stranger_big, person(412.0, 206.0, 5.0)]), Some(0));
}

#[test]
fn tracker_uses_mean_when_neck_missing() {
    let mut t = UserTracker::default();
    let mut a = person(100.0, 100.0, 30.0);
    t.pick(&[a]);
    a.joints[1] = None;
    let b = person(500.0, 100.0, 30.0);
    assert_eq!(t.pick(&[b, a]), Some(1));
}

#[test]
fn smoother_means_last_n_present_values() {
    let mut s = Smoother::new(3);
    let mk = |x: Option<f64>| {
        let mut k = Skeleton::default();
        k.joints[4] = x.map(|x| Keypoint { x, y: 2.0 * x, c: 0.5 });
        k
    };
    assert_eq!(s.push(&mk(Some(3.0))).joints[4].unwrap().x, 3.0);
    assert_eq!(s.push(&mk(Some(6.0))).joints[4].unwrap().x, 4.5);
    // Missing now: missing out, history kept.
    assert!(s.push(&mk(None)).joints[4].is_none());
    assert_eq!(s.push(&mk(Some(9.0))).joints[4].unwrap().x, 6.0); // (3+6+9)/3
    let k = s.push(&mk(Some(12.0))).joints[4].unwrap(); // (6+9+12)/3
    assert_eq!((k.x, k.y), (9.0, 18.0));
    let mut off = Smoother::new(1);
    assert_eq!(off.push(&mk(Some(7.0))).joints[4].unwrap().x, 7.0);
    assert_eq!(off.push(&mk(Some(8.0))).joints[4].unwrap().x, 8.0);
}

fn b(x1: f64, y1: f64, x2: f64, y2: f64) -> WindowBox {
    WindowBox {
        x1,
        y1,
        x2,
        y2,
        score: None,
        id: None,
    }
}

#[test]
fn window_tracks_by_overlap() {
    let mut a = WindowAssociator::default();
    let mut names = Names::default();
    let mut ids = Vec::new();
    a.assign(
        &[b(0.0, 0.0, 10.0, 10.0), b(50.0, 50.0, 60.0, 60.0)],
        &mut names,
        &mut ids,
    );
    assert_eq!((names.name(ids[0]), names.name(ids[1])), ("t1", "t2"));
    // Shifted a little and in the other order: same names.
    a.assign(
        &[b(51.0, 50.0, 61.0, 60.0), b(1.0, 0.0, 11.0, 10.0)],
        &mut names,
        &mut ids,
    );
    assert_eq!((names.name(ids[0]), names.name(ids[1])), ("t2", "t1"));
    // A new box far away gets a new name; a box with an id keeps it.
    let mut with_id = b(200.0, 0.0, 210.0, 10.0);
    with_id.id = Some("w9".into());
    a.assign(&[b(100.0, 100.0, 110.0, 110.0), with_id], &mut names, &mut ids);
    assert_eq!((names.name(ids[0]), names.name(ids[1])), ("t3", "w9"));
}

#[test]
fn votes_mode_and_recent_tie() {
    let mut v = Votes::default();
    assert_eq!(v.winner(), None);
    for c in [Some(1), None, Some(1), None] {
        v.vote(c);
    }
    // 2–2: none was voted last.
    assert_eq!(v.winner(), None);
    v.vote(Some(1));
    assert_eq!(v.winner(), Some(1));
    v.reset();
    for c in [None, Some(2), Some(3)] {
        v.vote(c);
    }
    assert_eq!(v.winner(), Some(3));
}

#[test]
fn metrics_and_not_applicable() {
    assert_eq!(outcome(Some("w1"), Some("w1")), Outcome::Tp);
    assert_eq!(outcome(Some("w1"), Some("w2")), Outcome::Fp);
    assert_eq!(outcome(None, Some("w2")), Outcome::Fp);
    assert_eq!(outcome(Some("w1"), None), Outcome::Fn);
    assert_eq!(outcome(None, None), Outcome::Tn);
    // TP 6, FP 2, FN 1, TN 3: accuracy 9/12 = 0.75, precision 6/8, recall 6/7,
    // F1 12/15 = 0.8, MCC (18 − 2)/√(8·7·5·4) = 16/√1120 = 0.478091444.
    let c = Confusion {
        tp: 6,
        fp: 2,
        fn_: 1,
        tn: 3,
    };
    assert_eq!(c.accuracy(), Some(0.75));
    assert_eq!(c.precision(), Some(0.75));
    assert!((c.recall().unwrap() - 6.0 / 7.0).abs() < 1e-12);
    assert!((c.f1().unwrap() - 0.8).abs() < 1e-12);
    assert!((c.mcc().unwrap() - 0.478_091_444).abs() < 1e-9);
    // The paper's Exp0: no negatives decided, MCC N/A, precision defined.
    let e = Confusion {
        tp: 5,
        fp: 19,
        fn_: 0,
        tn: 0,
    };
    assert_eq!(e.mcc(), None);
    assert!(e.precision().is_some());
    let empty = Confusion::default();
    assert_eq!(
        (empty.accuracy(), empty.f1(), empty.precision(), empty.recall()),
        (None, None, None, None)
    );
}

fn header() -> Header {
    Header {
        camera: Camera::BEBOP2,
        calibration: None,
        keypoints: None,
        meta: None,
    }
}

#[test]
fn engine_groups_by_trial_and_by_time() {
    let cal = Calibration::general(&Camera::BEBOP2, None);
    let f = |trial: Option<&str>, t: f64| Frame {
        trial: trial.map(String::from),
        t,
        ..Frame::default()
    };
    let frames = vec![f(Some("a"), 0.0), f(Some("a"), 0.1), f(Some("b"), 0.0)];
    let mut ds = Vec::new();
    let mut n = 0;
    Engine::new(SelectOptions::default()).run(&header(), &cal, &frames, |_| n += 1, |d| ds.push(d));
    assert_eq!(n, 3);
    assert_eq!(
        ds.iter().map(|d| (d.trial.as_str(), d.frames)).collect::<Vec<_>>(),
        vec![("a", 2), ("b", 1)]
    );
    assert_eq!(ds[0].votes, vec![("none".to_string(), 2)]);
    // The confidence comes from the model of the log's kind of keypoints:
    // the skeletons' when the header names no estimator, the estimated
    // keypoints' when it does (the same decision, other probabilities).
    let mut est = header();
    est.keypoints = Some(deixis_core::log::Keypoints {
        estimator: Some("blazepose-heavy+refiner".into()),
        shoulder_drop: 0.0,
        arm_fit: None,
        wrist_reach: None,
        shoulder_out: 0.0,
    });
    let mut de = Vec::new();
    Engine::new(SelectOptions::default()).run(&est, &cal, &frames, |_| {}, |d| de.push(d));
    for (d, e) in ds.iter().zip(&de) {
        assert_eq!((&d.window, &d.votes), (&e.window, &e.votes));
        assert_eq!(d.confidence, deixis_core::confidence::assess(d, false));
        assert_eq!(e.confidence, deixis_core::confidence::assess(e, true));
        assert_ne!(d.confidence, e.confidence);
    }
    // Without trials: windows of 4 s from the first frame.
    let frames: Vec<Frame> = (0..100).map(|i| f(None, 10.0 + i as f64 * 0.1)).collect();
    let mut ds = Vec::new();
    Engine::new(SelectOptions {
        method: Method::Paper3d,
        ..SelectOptions::default()
    })
    .run(&header(), &cal, &frames, |_| {}, |d| ds.push(d));
    assert_eq!(ds.iter().map(|d| d.frames).collect::<Vec<_>>(), vec![40, 40, 20]);
    assert_eq!(ds[0].trial, "window-1");
}

#[test]
fn general_model_proportions() {
    // 1.70 m: torso (0.818 − 0.530)·1.70 = 0.4896 m; T-pose keypoints at 3 m.
    let c = Calibration::general(&Camera::BEBOP2, None);
    assert!((c.torso_m - 0.4896).abs() < 1e-12);
    assert_eq!(c.distance_m, 3.0);
    // Arm (0.186 + 0.146)·1.70 = 0.5644 m, measured back from the pixels.
    let arm = c.segment_m_rays(&Camera::BEBOP2, 2, 3).unwrap() + c.segment_m_rays(&Camera::BEBOP2, 3, 4).unwrap();
    assert!((arm - 0.5644).abs() < 1e-9);
    let tall = Calibration::general(&Camera::BEBOP2, Some(1.9));
    assert!((tall.torso_m - 0.288 * 1.9).abs() < 1e-12);
    assert!(deixis_core::calibration::is_tpose(&c.keypoints));
}

/// A person standing with both arms hanging, neck at (cx, cy).
fn standing(cx: f64, cy: f64, size: f64) -> Skeleton {
    let mut s = Skeleton::default();
    for (j, x, y) in [
        (1, 0.0, 0.0),
        (8, 0.0, 1.0),
        (2, -0.3, 0.0),
        (3, -0.32, 0.5),
        (4, -0.33, 1.0),
        (5, 0.3, 0.0),
        (6, 0.32, 0.5),
        (7, 0.33, 1.0),
        (11, -0.2, 2.0),
        (14, 0.2, 2.0),
    ] {
        s.joints[j] = Some(Keypoint {
            x: cx + size * x,
            y: cy + size * y,
            c: 0.9,
        });
    }
    s
}

#[test]
fn gated_tracker_waits_for_the_user() {
    let user = standing(400.0, 200.0, 50.0);
    let bystander = standing(100.0, 120.0, 20.0);
    // The paper's rule hands the track to the bystander when the user is
    // missed for one frame, and keeps it there.
    let mut paper = UserTracker::paper();
    assert_eq!(paper.pick(&[bystander, user]), Some(1));
    assert_eq!(paper.pick(&[bystander]), Some(0));
    assert_eq!(paper.pick(&[bystander, user]), Some(0));
    // The gated tracker calls the user missing instead, and finds them again.
    let mut gated = UserTracker::gated();
    assert_eq!(gated.pick(&[bystander, user]), Some(1));
    assert_eq!(gated.pick(&[bystander]), None);
    assert_eq!(gated.pick(&[bystander, standing(405.0, 202.0, 50.0)]), Some(1));
}

#[test]
fn gated_tracker_starts_with_the_person_pointing() {
    // A bigger person with hanging arms and a smaller one pointing sideways.
    let mut hanging = Skeleton::default();
    let mut pointing = Skeleton::default();
    for (j, x, y) in [
        (1, 0.0, 0.0),
        (8, 0.0, 100.0),
        (2, -20.0, 0.0),
        (4, -22.0, 60.0),
        (5, 20.0, 0.0),
        (7, 22.0, 60.0),
        (11, 0.0, 200.0),
    ] {
        hanging.joints[j] = Some(Keypoint {
            x: 300.0 + 2.0 * x,
            y: 100.0 + 2.0 * y,
            c: 0.9,
        });
    }
    for (j, x, y) in [
        (1, 0.0, 0.0),
        (8, 0.0, 100.0),
        (2, -20.0, 0.0),
        (4, -80.0, -10.0),
        (5, 20.0, 0.0),
        (7, 22.0, 60.0),
        (11, 0.0, 200.0),
    ] {
        pointing.joints[j] = Some(Keypoint {
            x: 600.0 + x,
            y: 100.0 + y,
            c: 0.9,
        });
    }
    assert_eq!(UserTracker::paper().pick(&[hanging, pointing]), Some(0));
    assert_eq!(UserTracker::gated().pick(&[hanging, pointing]), Some(1));
}

#[test]
fn gated_tracker_follows_the_person_pointing() {
    // The track starts on a bystander (the user was missed in frame 1); as
    // soon as the user shows up pointing, the track moves to them.
    let bystander = standing(100.0, 120.0, 20.0);
    let mut user = standing(400.0, 200.0, 50.0);
    user.joints[4] = Some(Keypoint {
        x: 400.0 - 40.0,
        y: 190.0,
        c: 0.9,
    }); // right wrist out to the side
    let mut gated = UserTracker::gated();
    assert_eq!(gated.pick(&[bystander]), Some(0));
    assert_eq!(gated.pick(&[bystander, user]), Some(1));
    assert_eq!(gated.pick(&[user, bystander]), Some(0));
}
