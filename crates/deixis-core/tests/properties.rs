//! Property tests: no input makes a parser or a selector panic, and each
//! geometric routine agrees with a plain reference or an invariant.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::calibration::Calibration;
use deixis_core::camera::Camera;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{self, MapPoint, WindowBox};
use deixis_core::select::fused::{depth_at_length, facade_plane, torso_depth, trimmed_mean, weighted_median, Plane};
use deixis_core::select::paper2d::ray_meets_box;
use deixis_core::select::{fused, paper2d, paper3d, FrameInput, Method, Workspace};
use deixis_core::skeleton::{Keypoint, Skeleton};
use proptest::prelude::*;

const HEADER: &str = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23}}"#;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        -1e4..1e4f64,
        Just(0.0),
        Just(1e300),
        Just(-1e300),
        Just(f64::MIN_POSITIVE),
        -2.0..2.0f64
    ]
}

fn skeleton() -> impl Strategy<Value = Skeleton> {
    proptest::collection::vec((any_f64(), any_f64(), prop_oneof![Just(0.0), 0.01..1.0f64]), 25).prop_map(|v| {
        let mut s = Skeleton::default();
        for (j, (x, y, c)) in v.into_iter().enumerate() {
            if c > 0.0 {
                s.joints[j] = Some(Keypoint { x, y, c });
            }
        }
        s
    })
}

fn boxes() -> impl Strategy<Value = Vec<WindowBox>> {
    proptest::collection::vec((any_f64(), any_f64(), 0.001..500.0f64, 0.001..500.0f64), 0..6).prop_map(to_boxes)
}

/// Boxes from (x, y, width, height), those of no area (a width lost to a
/// huge x) left out.
fn to_boxes(v: Vec<(f64, f64, f64, f64)>) -> Vec<WindowBox> {
    v.into_iter()
        .map(|(x, y, w, h)| WindowBox {
            x1: x,
            y1: y,
            x2: x + w,
            y2: y + h,
            score: None,
            id: None,
        })
        .filter(|b| b.x2 > b.x1 && b.y2 > b.y1)
        .collect()
}

fn points() -> impl Strategy<Value = Vec<MapPoint>> {
    proptest::collection::vec((any_f64(), any_f64(), 1e-6..1e6f64), 0..40)
        .prop_map(|v| v.into_iter().map(|(u, v, depth)| MapPoint { u, v, depth }).collect())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn log_reader_never_panics(s in "\\PC{0,200}") {
        let _ = log::read_log(&s);
        let _ = log::read_log(&format!("{HEADER}\n{s}"));
        let _ = log::read_truth(&s);
        let _ = log::read_decisions(&s);
        let _ = deixis_core::openpose::parse_people(&s, "x");
        let _ = Camera::from_yaml_str(&s);
        let _ = Calibration::from_json_str(&s);
    }

    #[test]
    fn log_reader_survives_mutated_lines(cut in 0usize..460, junk in "[\\[\\]{}:,\"0-9a-z.eE+-]{0,8}") {
        let line = r#"{"trial":"a","t":0.5,"people":[{"pose_keypoints_2d":[1,2,0.5,3,4,0.5,5,6,0.5,7,8,0.5,9,10,0.5,11,12,0.5,13,14,0.5,15,16,0.5,17,18,0.5,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0,0]}],"windows":[{"x1":1,"y1":2,"x2":3,"y2":4,"id":"w1"}],"map_points":[[1,2,3]],"world_from_camera":{"t":[1,2,3],"q":[0,0.6,0,0.8]}}"#;
        let cut = cut.min(line.len());
        let mutated = format!("{}{}{}", &line[..cut], junk, &line[cut..]);
        match log::read_log(&format!("{HEADER}\n{mutated}\n")) {
            Ok(l) => prop_assert_eq!(l.frames.len(), 1),
            Err(e) => prop_assert!(e.to_string().starts_with("line 2")),
        }
    }

    #[test]
    fn selectors_never_panic(user in skeleton(), windows in boxes(), map in points(), cal in skeleton()) {
        let cam = Camera::BEBOP2;
        let calib = Calibration::general(&cam, None);
        let input = FrameInput { camera: &cam, calibration: &calib, user: &user, windows: &windows, map_points: &map };
        let mut ws = Workspace::default();
        for e in [paper2d::select(&input), paper3d::select(&input)].into_iter().flatten() {
            if let Some(t) = e.target_px { prop_assert!(t[0].is_finite() && t[1].is_finite()); }
            if let Some(w) = e.window { prop_assert!(w < windows.len()); }
        }
        if let Some(fused::Ray::Hit { target_px, window, .. }) = fused::select(&input, &mut ws) {
            prop_assert!(target_px[0].is_finite() && target_px[1].is_finite());
            if let Some(w) = window { prop_assert!(w < windows.len()); }
        }
        // A degenerate calibration must not panic either.
        let mut bad = calib.clone();
        bad.keypoints = cal;
        let input = FrameInput { camera: &cam, calibration: &bad, user: &user, windows: &windows, map_points: &map };
        let _ = paper3d::select(&input);
        let _ = fused::select(&input, &mut ws);
    }

    #[test]
    fn engine_never_panics(users in proptest::collection::vec(skeleton(), 1..4), windows in boxes(), map in points(), m in 0usize..3, smooth in 1usize..12) {
        let frames: Vec<log::Frame> = (0..6).map(|i| log::Frame { trial: Some(format!("t{}", i / 3)), t: i as f64, people: users.clone(), windows: windows.clone(), map_points: map.clone(), world_from_camera: None }).collect();
        let header = log::Header { camera: Camera::BEBOP2, calibration: None, keypoints: None, meta: None };
        let cal = Calibration::general(&Camera::BEBOP2, None);
        let mut n = 0;
        Engine::new(SelectOptions { method: Method::ALL[m], smooth, window_s: 4.0 }).run(&header, &cal, &frames, |_| {}, |d| { n += 1; assert_eq!(d.frames, 3); });
        prop_assert_eq!(n, 2);
    }

    #[test]
    fn hold_engine_never_panics(users in proptest::collection::vec(skeleton(), 1..4), windows in boxes(), map in points(), m in 0usize..3, dts in proptest::collection::vec(-0.5..0.5f64, 1..80)) {
        // Frames without a trial, on a clock that may stall or run back.
        let mut t = 0.0;
        let frames: Vec<log::Frame> = dts.iter().enumerate().map(|(i, dt)| { t += dt; log::Frame { trial: None, t, people: if i % 5 == 4 { Vec::new() } else { users.clone() }, windows: windows.clone(), map_points: map.clone(), world_from_camera: None } }).collect();
        let header = log::Header { camera: Camera::BEBOP2, calibration: None, keypoints: None, meta: None };
        let cal = Calibration::general(&Camera::BEBOP2, None);
        let opts = SelectOptions { method: Method::ALL[m], ..SelectOptions::default() };
        deixis_core::hold::HoldEngine::new(opts, deixis_core::hold::HoldParams::default()).run(&header, &cal, &frames, |d| {
            let [a, b] = d.span_s.unwrap();
            assert!(a.is_finite() && b.is_finite() && d.trial.starts_with("hold-"));
            if let Some(c) = d.confidence { assert!((0.0..=1.0).contains(&c.of_decision())); }
        });
    }

    #[test]
    fn projection_round_trip(x in -50.0..50.0f64, y in -50.0..50.0f64, z in 0.1..200.0f64) {
        let cam = Camera::BEBOP2;
        let [u, v] = cam.project([x, y, z]).unwrap();
        let r = cam.ray(u, v);
        prop_assert!((r[0] * z - x).abs() < 1e-9 * (1.0 + x.abs()));
        prop_assert!((r[1] * z - y).abs() < 1e-9 * (1.0 + y.abs()));
    }

    #[test]
    fn ray_box_agrees_with_sampling(ox in -50.0..150.0f64, oy in -50.0..150.0f64, ang in 0.0..std::f64::consts::TAU, bx in 0.0..100.0f64, by in 0.0..100.0f64, w in 1.0..40.0f64, h in 1.0..40.0f64) {
        let d = [ang.cos(), ang.sin()];
        let bb = [bx, by, bx + w, by + h];
        // Reference: walk the ray in small steps.
        let mut hit = false;
        let mut t = 0.0;
        while t < 400.0 {
            let (x, y) = (ox + t * d[0], oy + t * d[1]);
            if x >= bb[0] && x <= bb[2] && y >= bb[1] && y <= bb[3] { hit = true; break; }
            t += 0.01;
        }
        // Grazing rays can differ by a step; only clear cases must agree.
        let fast = ray_meets_box([ox, oy], d, bb);
        if hit { prop_assert!(fast); }
        let shrunk = [bb[0] + 0.05, bb[1] + 0.05, bb[2] - 0.05, bb[3] - 0.05];
        if ray_meets_box([ox, oy], d, shrunk) { prop_assert!(hit); }
    }

    #[test]
    fn depth_gives_the_length(sx in -1.0..1.0f64, sy in -1.0..1.0f64, sz in 2.0..20.0f64, dx in -0.5..0.5f64, dy in -0.5..0.5f64, dz in 0.05..0.6f64) {
        // A wrist behind the shoulder: the farther root puts it back.
        let s = [sx, sy, sz];
        let w = [sx + dx, sy + dy, sz + dz];
        let len = (dx * dx + dy * dy + dz * dz).sqrt();
        let r = [w[0] / w[2], w[1] / w[2], 1.0];
        let z = depth_at_length(r, s, len);
        let p = [r[0] * z, r[1] * z, z];
        let got = ((p[0] - s[0]).powi(2) + (p[1] - s[1]).powi(2) + (p[2] - s[2]).powi(2)).sqrt();
        prop_assert!((got - len).abs() < 1e-6);
        prop_assert!(z >= s[2] - 1e-9 || (z - w[2]).abs() < 1e-6);
    }

    #[test]
    fn torso_depth_is_exact_for_a_vertical_torso(x in -2.0..2.0f64, y in -1.5..1.5f64, z in 2.0..30.0f64, pitch in -0.3..0.3f64, t in 0.3..0.7f64) {
        // World up seen by a camera pitched by `pitch`: (0, −cos, sin).
        let up = [0.0, -pitch.cos(), pitch.sin()];
        let neck = [x, y, z];
        let hip = [x - t * up[0], y - t * up[1], z - t * up[2]];
        prop_assume!(hip[2] > 0.5);
        let r1 = [neck[0] / neck[2], neck[1] / neck[2], 1.0];
        let r8 = [hip[0] / hip[2], hip[1] / hip[2], 1.0];
        let z1 = torso_depth(r1, r8, up, t).unwrap();
        prop_assert!((z1 - z).abs() < 1e-6 * z);
    }

    #[test]
    fn plane_fit_recovers_a_clean_plane(a in -0.5..0.5f64, b in -0.3..0.3f64, c in 5.0..40.0f64, n in 12usize..60) {
        let pts: Vec<[f64; 3]> = (0..n).map(|i| {
            let (x, y) = (((i * 7) % 13) as f64 - 6.0, ((i * 5) % 11) as f64 * 0.7 - 3.0);
            [x, y, a * x + b * y + c]
        }).collect();
        let mut scratch = Vec::new();
        let p: Plane = facade_plane(&pts, &mut scratch).unwrap();
        for q in &pts {
            prop_assert!((q[2] - (p.a * q[0] + p.b * q[1] + p.c)).abs() < 1e-6 * c);
        }
    }

    #[test]
    fn weighted_median_matches_brute_force(v in proptest::collection::vec((-100.0..100.0f64, 0.01..1.0f64), 1..30)) {
        let mut w = v.clone();
        let m = weighted_median(&mut w).unwrap();
        // The weighted median splits the weight: neither side holds more than half.
        let total: f64 = v.iter().map(|p| p.1).sum();
        let below: f64 = v.iter().filter(|p| p.0 < m).map(|p| p.1).sum();
        let above: f64 = v.iter().filter(|p| p.0 > m).map(|p| p.1).sum();
        prop_assert!(below <= 0.5 * total + 1e-9 && above <= 0.5 * total + 1e-9);
    }

    #[test]
    fn trimmed_mean_runs_from_the_mean_to_the_median_and_resists_a_wild_value(
        v in proptest::collection::vec(-100.0..100.0f64, 1..40),
        trim in 0.0..1.0f64,
    ) {
        let mut w = v.clone();
        let t = trimmed_mean(&mut w, trim).unwrap();
        let (lo, hi) = (w[0], w[w.len() - 1]);
        prop_assert!(t >= lo - 1e-9 && t <= hi + 1e-9);
        // No trim is the mean; a full trim is the median.
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        prop_assert!((trimmed_mean(&mut v.clone(), 0.0).unwrap() - mean).abs() < 1e-9);
        let mut m = v.clone();
        let med = deixis_core::select::fused::median(&mut m).unwrap();
        prop_assert_eq!(trimmed_mean(&mut v.clone(), 1.0).unwrap(), med);
        // One wild value among many moves a 20%-trimmed mean by little.
        if v.len() >= 10 {
            let mut wild = v.clone();
            wild[0] = 1e12;
            let a = trimmed_mean(&mut wild, 0.2).unwrap();
            prop_assert!(a.abs() <= 100.0 + 1e-9, "{}", a);
        }
    }
}

proptest! {
    #[test]
    fn yolo_parser_never_panics(s in "[0-9 .eE+\\-a-z\\n]{0,120}") {
        if let Ok(d) = deixis_core::yolo::parse(&s, "x") {
            for det in d {
                if let Some(b) = det.to_box(640, 480) {
                    prop_assert!(b.x2 > b.x1 && b.y2 > b.y1 && b.x1 >= 0.0 && b.y2 <= 480.0);
                }
            }
        }
    }
}

proptest! {
    /// paper-2d keeps its character: it never says none while its line
    /// crosses a box inside the image.
    #[test]
    fn paper2d_never_says_none_when_its_line_crosses_a_box(user in skeleton(), windows in boxes()) {
        let cam = Camera::BEBOP2;
        let cal = Calibration::general(&cam, None);
        let input = FrameInput { camera: &cam, calibration: &cal, user: &user, windows: &windows, map_points: &[] };
        let Some(arm) = deixis_core::skeleton::pointing_arm(&user) else { return Ok(()) };
        let [_, e, w] = arm.joints();
        let (e, w) = (user.get(e).unwrap(), user.get(w).unwrap());
        let d = [w.x - e.x, w.y - e.y];
        prop_assume!(d[0] != 0.0 || d[1] != 0.0);
        let crosses = windows.iter().any(|b| {
            let c = [b.x1.max(0.0), b.y1.max(0.0), b.x2.min(856.0), b.y2.min(480.0)];
            c[0] <= c[2] && c[1] <= c[3] && ray_meets_box([e.x, e.y], d, c)
        });
        let est = paper2d::select(&input).unwrap();
        prop_assert_eq!(est.window.is_some(), crosses);
    }
}

/// The associator as it was written first: every box against every track,
/// greedy by overlap. The grid must give the same names.
fn associate_brute(frames: &[Vec<WindowBox>]) -> Vec<Vec<String>> {
    let mut tracks: Vec<(String, WindowBox)> = Vec::new();
    let mut out = Vec::new();
    for boxes in frames {
        let mut cand = Vec::new();
        for (bi, b) in boxes.iter().enumerate() {
            for (ti, t) in tracks.iter().enumerate() {
                let iou = b.iou(&t.1);
                if iou >= deixis_core::windows::TRACK_IOU {
                    cand.push((iou, bi, ti));
                }
            }
        }
        cand.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut names: Vec<Option<String>> = vec![None; boxes.len()];
        let mut used = vec![false; tracks.len()];
        for (_, bi, ti) in cand {
            if names[bi].is_none() && !used[ti] {
                used[ti] = true;
                names[bi] = Some(tracks[ti].0.clone());
                tracks[ti].1 = boxes[bi].clone();
            }
        }
        for (bi, b) in boxes.iter().enumerate() {
            if names[bi].is_none() {
                let n = format!("t{}", tracks.len() + 1);
                tracks.push((n.clone(), b.clone()));
                names[bi] = Some(n);
            }
        }
        out.push(names.into_iter().flatten().collect());
    }
    out
}

fn sized_boxes() -> impl Strategy<Value = Vec<WindowBox>> {
    proptest::collection::vec(
        (
            0.0..400.0f64,
            0.0..300.0f64,
            prop_oneof![4 => 2.0..30.0f64, 1 => 30.0..400.0f64],
            2.0..40.0f64,
        ),
        0..150,
    )
    .prop_map(to_boxes)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]
    /// The grid-indexed association names every box as the all-pairs
    /// search does, over frames of boxes of mixed sizes.
    #[test]
    fn window_association_matches_all_pairs(frames in proptest::collection::vec(sized_boxes(), 1..5)) {
        let mut a = deixis_core::windows::WindowAssociator::default();
        let mut names = deixis_core::windows::Names::default();
        let mut ids = Vec::new();
        let want = associate_brute(&frames);
        for (f, w) in frames.iter().zip(&want) {
            a.assign(f, &mut names, &mut ids);
            let got: Vec<String> = ids.iter().map(|&i| names.name(i).to_string()).collect();
            prop_assert_eq!(&got, w);
        }
    }
}

/// A person seen from behind, 100 px of torso: neck (100, 100), mid-hip
/// (100, 200), knees at 280, ankles at 360, the right arm raised.
fn standing() -> Skeleton {
    const JOINTS: [(usize, f64, f64); 12] = [
        (1, 100.0, 100.0),
        (2, 70.0, 105.0),
        (3, 50.0, 60.0),
        (4, 35.0, 20.0),
        (5, 130.0, 105.0),
        (8, 100.0, 200.0),
        (9, 85.0, 200.0),
        (10, 85.0, 280.0),
        (11, 85.0, 360.0),
        (12, 115.0, 200.0),
        (13, 115.0, 280.0),
        (14, 115.0, 360.0),
    ];
    let mut s = Skeleton::default();
    for (j, x, y) in JOINTS {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    s
}

#[test]
fn a_box_on_the_legs_is_covered_and_one_beside_or_at_the_hand_is_not() {
    let s = standing();
    // The thighs and the trunk: every sample is within 20 px of a segment.
    assert_eq!(s.body_cover([80.0, 210.0, 120.0, 270.0]), 1.0);
    assert_eq!(s.body_cover([75.0, 110.0, 125.0, 190.0]), 1.0);
    // Beside the body, and around the raised hand (the arms are left out).
    assert_eq!(s.body_cover([200.0, 100.0, 260.0, 160.0]), 0.0);
    assert_eq!(s.body_cover([15.0, 0.0, 55.0, 40.0]), 0.0);
    // A box over the left leg's outer edge: its sample columns at x 95,
    // 105, …, 165, of which the leg (x 115, radius 20) covers four.
    let half = s.body_cover([90.0, 220.0, 170.0, 260.0]);
    assert_eq!(half, 0.5, "{half}");
    // No mid-hip, no torso to measure the body by; an empty box.
    let mut no_hip = s;
    no_hip.joints[8] = None;
    assert_eq!(no_hip.body_cover([80.0, 210.0, 120.0, 270.0]), 0.0);
    assert_eq!(s.body_cover([100.0, 200.0, 100.0, 260.0]), 0.0);
    assert_eq!(s.body_cover([f64::NAN, 200.0, 120.0, 260.0]), 0.0);
}

#[test]
fn a_box_around_the_torso_holds_it_and_one_over_half_of_it_does_not() {
    let s = standing();
    // Neck (100, 100) and mid-hip (100, 200) inside: the person, even where
    // the trunk covers little of the box.
    let wide = [20.0, 60.0, 180.0, 230.0];
    assert!(s.holds_torso(wide));
    assert!(s.body_cover(wide) < 0.5, "{}", s.body_cover(wide));
    // The upper half only, a box beside the body, a box whose edge runs
    // through the neck.
    assert!(!s.holds_torso([60.0, 60.0, 140.0, 150.0]));
    assert!(!s.holds_torso([200.0, 60.0, 260.0, 230.0]));
    assert!(!s.holds_torso([100.0, 60.0, 180.0, 230.0]));
    // No mid-hip, and a NaN box.
    let mut no_hip = s;
    no_hip.joints[8] = None;
    assert!(!no_hip.holds_torso(wide));
    assert!(!s.holds_torso([f64::NAN, 60.0, 180.0, 230.0]));
}

proptest! {
    #[test]
    fn body_cover_is_a_share_and_ignores_the_arms(
        s in skeleton(),
        b in proptest::array::uniform4(any_f64()),
        arm in proptest::array::uniform4((any_f64(), any_f64())),
    ) {
        let c = s.body_cover(b);
        prop_assert!((0.0..=1.0).contains(&c), "{c}");
        let mut moved = s;
        for (j, (x, y)) in [3, 4, 6, 7].into_iter().zip(arm) {
            moved.joints[j] = Some(Keypoint { x, y, c: 0.5 });
        }
        prop_assert_eq!(moved.body_cover(b), c);
    }
}
