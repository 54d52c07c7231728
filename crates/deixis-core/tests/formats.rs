//! The observation log, truth, decisions, camera files and OpenPose JSON:
//! round trips, the errors bad input gets, and real files from shared/data.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::Camera;
use deixis_core::log::{self, read_log, Frame, MapPoint, WindowBox};
use deixis_core::openpose::parse_people;
use deixis_core::skeleton::{Keypoint, Skeleton};
use deixis_core::FormatError;
use std::path::PathBuf;

const HEADER: &str = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23}}"#;

fn data(rel: &str) -> PathBuf {
    deixis_core::testdata::path(rel)
}

fn kp75(fill: f64) -> String {
    let v: Vec<String> = (0..75)
        .map(|i| {
            if i % 3 == 2 {
                "0.9".into()
            } else {
                format!("{}", fill + i as f64)
            }
        })
        .collect();
    format!("[{}]", v.join(","))
}

fn err_of(text: &str) -> (usize, String, String) {
    match read_log(text).unwrap_err() {
        FormatError::Line { line, field, message } => (line, field, message),
        e => panic!("expected a line error, got {e}"),
    }
}

#[test]
fn round_trip() {
    let mut s = Skeleton::default();
    s.joints[1] = Some(Keypoint {
        x: 10.5,
        y: 20.25,
        c: 0.8,
    });
    s.joints[4] = Some(Keypoint {
        x: 1e-3,
        y: 479.0,
        c: 1.0,
    });
    let f = Frame {
        world_from_camera: Some(log::CameraPose {
            t: [0.25, -1.5, 3.0],
            q: [0.0, 0.6, 0.0, 0.8],
        }),
        trial: Some("exp1-p3-a2".into()),
        t: 0.0625,
        people: vec![s],
        windows: vec![
            WindowBox {
                x1: 154.0,
                y1: 247.5,
                x2: 218.2,
                y2: 321.0,
                score: Some(0.91),
                id: Some("w3".into()),
            },
            WindowBox {
                x1: 1.0,
                y1: 2.0,
                x2: 3.0,
                y2: 4.0,
                score: None,
                id: None,
            },
        ],
        map_points: vec![MapPoint {
            u: 412.5,
            v: 120.0,
            depth: 6.93,
        }],
    };
    let text = format!("{HEADER}\n{}\n", log::frame_to_json(&f));
    let l = read_log(&text).unwrap();
    assert_eq!(l.frames, vec![f]);
    assert_eq!(l.header.camera.width, 856);
    // Writing what was read gives the same text again.
    let again = read_log(&log::write_log(&l)).unwrap();
    assert_eq!(again, l);
}

#[test]
fn missing_keypoint_is_none_not_zero() {
    let mut v = vec!["1".to_string(); 75];
    v[3 * 4 + 2] = "0".into(); // wrist confidence 0
    let text = format!(
        "{HEADER}\n{{\"t\":0,\"people\":[{{\"pose_keypoints_2d\":[{}]}}]}}\n",
        v.join(",")
    );
    let l = read_log(&text).unwrap();
    assert!(l.frames[0].people[0].joints[4].is_none());
    assert!(l.frames[0].people[0].joints[3].is_some());
}

#[test]
fn errors_name_line_and_field() {
    let (line, field, _) = err_of(&format!("{HEADER}\n{{\"t\":0}}\nnot json\n"));
    assert_eq!((line, field.as_str()), (3, "-"));
    let (line, field, msg) = err_of(&format!(
        "{HEADER}\n{{\"t\":0,\"people\":[{{\"pose_keypoints_2d\":[1,2,3]}}]}}\n"
    ));
    assert_eq!((line, field.as_str()), (2, "people[0].pose_keypoints_2d"));
    assert!(msg.contains("75"), "{msg}");
    let (_, field, _) = err_of(&format!(
        "{HEADER}\n{{\"t\":0,\"windows\":[{{\"x1\":10,\"y1\":0,\"x2\":5,\"y2\":9}}]}}\n"
    ));
    assert_eq!(field, "windows[0].x2");
    let (_, field, _) = err_of(&format!("{HEADER}\n{{\"t\":1e999}}\n"));
    assert_eq!(field, "t"); // a number beyond f64 is named, not swallowed as infinity
    let (_, field, _) = err_of(&format!("{HEADER}\n{{\"t\":\"soon\"}}\n"));
    assert_eq!(field, "t");
    let (_, field, _) = err_of(&format!("{HEADER}\n{{\"t\":0,\"map_points\":[[1,2]]}}\n"));
    assert_eq!(field, "map_points[0]");
    let (_, field, _) = err_of(&format!("{HEADER}\n{{\"t\":0,\"map_points\":[[1,2,-3]]}}\n"));
    assert_eq!(field, "map_points[0][2]");
    // The SLAM's pose of the camera: an object of a centre and a unit
    // quaternion, each field named.
    for (pose, want) in [
        ("[1,2,3]", "world_from_camera"),
        ("{\"q\":[0,0,0,1]}", "world_from_camera.t"),
        ("{\"t\":[0,0],\"q\":[0,0,0,1]}", "world_from_camera.t"),
        ("{\"t\":[0,0,\"x\"],\"q\":[0,0,0,1]}", "world_from_camera.t[2]"),
        ("{\"t\":[0,0,0],\"q\":[0,0,0,2]}", "world_from_camera.q"),
        ("{\"t\":[0,0,0],\"q\":[0,0,1]}", "world_from_camera.q"),
    ] {
        let (line, field, msg) = err_of(&format!("{HEADER}\n{{\"t\":0,\"world_from_camera\":{pose}}}\n"));
        assert_eq!((line, field.as_str()), (2, want), "{pose}: {msg}");
    }
    // Null or absent: no pose (the SLAM was not tracking).
    let l = read_log(&format!("{HEADER}\n{{\"t\":0,\"world_from_camera\":null}}\n")).unwrap();
    assert_eq!(l.frames[0].world_from_camera, None);
    let (line, field, _) = err_of(&format!(
        "{HEADER}\n{{\"trial\":\"a\",\"t\":1}}\n{{\"trial\":\"a\",\"t\":0.5}}\n"
    ));
    assert_eq!((line, field.as_str()), (3, "t"));
    let (_, field, _) = err_of(&format!(
        "{HEADER}\n{{\"t\":0,\"people\":[{{\"pose_keypoints_2d\":{}}}]}}\n",
        kp75(0.0).replacen("0.9", "-0.5", 1)
    ));
    assert!(field.starts_with("people[0].pose_keypoints_2d"), "{field}");
}

#[test]
fn header_errors() {
    assert!(matches!(read_log(""), Err(FormatError::File { .. })));
    assert!(matches!(read_log("\n\n"), Err(FormatError::File { .. })));
    let (line, field, _) = err_of(r#"{"format":"deixis-observations","version":1}"#);
    assert_eq!((line, field.as_str()), (1, "camera"));
    let (_, field, _) = err_of(
        r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":-5,"fy":527.0,"cx":427.33,"cy":240.23}}"#,
    );
    assert_eq!(field, "camera");
    let (_, field, _) = err_of(r#"{"format":"other","version":1}"#);
    assert_eq!(field, "format");
    let (_, field, _) = err_of(r#"{"format":"deixis-observations","version":2}"#);
    assert_eq!(field, "version");
    let (_, field, _) = err_of(r#"{"t":0}"#);
    assert_eq!(field, "format");
}

#[test]
fn unknown_fields_are_ignored() {
    let l = read_log(&format!("{HEADER}\n{{\"t\":0,\"extra\":[1,2],\"windows\":[{{\"x1\":0,\"y1\":0,\"x2\":1,\"y2\":1,\"colour\":\"red\"}}]}}\n")).unwrap();
    assert_eq!(l.frames[0].windows.len(), 1);
}

#[test]
fn truth_and_decisions() {
    let t = log::read_truth(
        "{\"trial\":\"a\",\"window\":\"w3\",\"row\":1,\"experiment\":\"exp1\"}\n{\"trial\":\"b\",\"window\":null}\n",
    )
    .unwrap();
    assert_eq!(t[0].window.as_deref(), Some("w3"));
    assert_eq!(t[1].window, None);
    assert_eq!(t[1].row, None);
    assert!(matches!(
        log::read_truth("{\"trial\":\"a\"}\n"),
        Err(FormatError::Line { line: 1, .. })
    ));
    // The pixel level's arm_hidden: read, written back, and refused when
    // not a boolean (naming its line and field).
    let h = log::read_truth(
        "{\"trial\":\"a\",\"window\":\"w3\",\"arm_hidden\":true}\n{\"trial\":\"b\",\"window\":null,\"arm_hidden\":null}\n",
    )
    .unwrap();
    assert_eq!(
        (h[0].arm_hidden, h[1].arm_hidden, t[0].arm_hidden),
        (Some(true), None, None)
    );
    assert_eq!(log::read_truth(&log::truth_to_json(&h[0])).unwrap(), vec![h[0].clone()]);
    assert!(!log::truth_to_json(&t[0]).contains("arm_hidden"));
    match log::read_truth("{\"trial\":\"a\",\"window\":null}\n{\"trial\":\"b\",\"window\":null,\"arm_hidden\":1}\n") {
        Err(FormatError::Line { line: 2, field, .. }) => assert_eq!(field, "arm_hidden"),
        other => panic!("{other:?}"),
    }
    let d = log::Decision {
        window_camera_m: None,
        gesture: None,
        confidence: None,
        span_s: None,
        trial: "a".into(),
        method: "paper-3d".into(),
        window: Some("w3".into()),
        frames: 64,
        votes: vec![("none".into(), 23), ("w3".into(), 41)],
        target_px: Some([180.2, 300.7]),
    };
    let line = log::decision_to_json(&d);
    assert_eq!(
        line,
        r#"{"trial":"a","method":"paper-3d","window":"w3","frames":64,"votes":{"none":23,"w3":41},"target_px":[180.2,300.7]}"#
    );
    let read = log::read_decisions(&line).unwrap();
    assert_eq!(
        (read[0].trial.as_str(), read[0].window.as_deref(), read[0].confidence),
        ("a", Some("w3"), None)
    );
    // With its confidence.
    let d = log::Decision {
        confidence: Some(deixis_core::confidence::Confidence {
            window: Some(0.8),
            none: 0.15,
        }),
        ..d
    };
    let line = log::decision_to_json(&d);
    assert!(
        line.ends_with(r#","p_window":0.8,"p_none":0.15,"confidence":0.8}"#),
        "{line}"
    );
    assert_eq!(log::read_decisions(&line).unwrap()[0].confidence, Some(0.8));
    // A confidence must be a probability, and the error names it.
    for bad in ["1.5", "-0.1", "\"high\""] {
        let l = format!(r#"{{"trial":"a","window":null,"confidence":{bad}}}"#);
        match log::read_decisions(&l) {
            Err(FormatError::Line { line: 1, field, .. }) => assert_eq!(field, "confidence"),
            other => panic!("{bad}: {other:?}"),
        }
    }
}

#[test]
fn ros_camera_info_file() {
    let f = Camera::from_yaml_str(&std::fs::read_to_string(data("slam/herz-jesu-p8/camera.yaml")).unwrap()).unwrap();
    assert_eq!((f.camera.width, f.camera.height), (1536, 1024));
    assert_eq!(
        (f.camera.fx, f.camera.fy, f.camera.cx, f.camera.cy),
        (1379.74, 1382.08, 760.345, 503.405)
    );
    assert!(f.distortion.is_zero());
}

#[test]
fn ros_camera_info_message() {
    let text = "header:\n  frame_id: camera_optical\nheight: 480\nwidth: 856\ndistortion_model: plumb_bob\nD: [0.004974, -0.00013, -0.001212, 0.002192, 0.0]\nK: [537.292878, 0.0, 427.331854, 0.0, 527.000348, 240.226888, 0.0, 0.0, 1.0]\nR: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]\nP: [539.403503, 0.0, 429.275072, 0.0, 0.0, 529.838562, 238.941372, 0.0, 0.0, 0.0, 1.0, 0.0]\n";
    let f = Camera::from_yaml_str(text).unwrap();
    assert_eq!(
        f.camera,
        Camera {
            width: 856,
            height: 480,
            fx: 537.292878,
            fy: 527.000348,
            cx: 427.331854,
            cy: 240.226888
        }
    );
    assert_eq!(f.distortion.coeffs[0], 0.004974);
}

#[test]
fn orbslam_settings() {
    let v2 = "%YAML:1.0\nCamera.fx: 517.306408\nCamera.fy: 516.469215\nCamera.cx: 318.643040\nCamera.cy: 255.313989\nCamera.k1: 0.262383\nCamera.k2: -0.953104\nCamera.p1: -0.005358\nCamera.p2: 0.002628\nCamera.k3: 1.163314\nCamera.width: 640\nCamera.height: 480\nCamera.fps: 30.0\n";
    let f = Camera::from_yaml_str(v2).unwrap();
    assert_eq!(
        (f.camera.width, f.camera.fx, f.camera.cy),
        (640, 517.306408, 255.313989)
    );
    assert_eq!(
        f.distortion.coeffs,
        [0.262383, -0.953104, -0.005358, 0.002628, 1.163314]
    );
    let v3 = "%YAML:1.0\nFile.version: \"1.0\"\nCamera.type: \"PinHole\"\nCamera1.fx: 458.654\nCamera1.fy: 457.296\nCamera1.cx: 367.215\nCamera1.cy: 248.375\nCamera1.k1: -0.28340811\nCamera.width: 752\nCamera.height: 480\n";
    let f = Camera::from_yaml_str(v3).unwrap();
    assert_eq!((f.camera.width, f.camera.fx), (752, 458.654));
    let no_size = "%YAML:1.0\nCamera.fx: 1\nCamera.fy: 1\nCamera.cx: 1\nCamera.cy: 1\n";
    assert!(Camera::from_yaml_str(no_size)
        .unwrap_err()
        .to_string()
        .contains("Camera.width"));
}

#[test]
fn camera_file_errors() {
    assert!(Camera::from_yaml_str("foo: bar\n")
        .unwrap_err()
        .to_string()
        .contains("no intrinsics"));
    assert!(Camera::from_yaml_str("K: [1, 2]\nwidth: 10\nheight: 10\n")
        .unwrap_err()
        .to_string()
        .contains("9 numbers"));
    assert!(Camera::from_yaml_str(": : :\n\t- [").is_err());
    assert!(Camera::from_yaml_str("K: [0, 0, 5, 0, 0, 5, 0, 0, 1]\nwidth: 10\nheight: 10\n").is_err());
}

#[test]
fn undistortion_inverts_distortion() {
    let d = deixis_core::camera::Distortion {
        coeffs: [0.26, -0.95, -0.005, 0.0026, 1.16],
    };
    let cam = Camera {
        width: 640,
        height: 480,
        fx: 517.3,
        fy: 516.5,
        cx: 318.6,
        cy: 255.3,
    };
    for &(x, y) in &[(0.1, -0.2), (-0.3, 0.25), (0.0, 0.0), (0.4, 0.3)] {
        let (xd, yd) = d.distort(x, y);
        let (u, v) = d.undistort_pixel(&cam, cam.cx + cam.fx * xd, cam.cy + cam.fy * yd);
        // Sub-micropixel after convergence.
        assert!(
            (u - (cam.cx + cam.fx * x)).abs() < 1e-6 && (v - (cam.cy + cam.fy * y)).abs() < 1e-6,
            "({x},{y})"
        );
    }
}

#[test]
fn openpose_photo() {
    let text = std::fs::read_to_string(data("openpose/COCO_val2014_000000000192_keypoints.json")).unwrap();
    let people = parse_people(&text, "photo").unwrap();
    assert!(!people.is_empty());
    // The first person's nose and neck as OpenPose wrote them.
    let p = &people[0];
    let nose = p.joints[0].unwrap();
    assert_eq!((nose.x, nose.y, nose.c), (328.099, 219.744, 0.75994));
    let neck = p.joints[1].unwrap();
    assert_eq!((neck.x, neck.y), (322.891, 217.185));
}

#[test]
fn openpose_video_frames() {
    let dir = data("openpose/sign-video/json");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with("_keypoints.json"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 9);
    for f in files {
        let people = parse_people(&std::fs::read_to_string(&f).unwrap(), &f.display().to_string()).unwrap();
        assert_eq!(people.len(), 1, "{}", f.display());
        // The signer faces the camera: both shoulders and the neck are seen.
        for j in [1, 2, 5] {
            assert!(people[0].joints[j].is_some());
        }
    }
}

#[test]
fn openpose_errors() {
    assert!(parse_people("{}", "x").unwrap_err().to_string().contains("people"));
    assert!(parse_people("{\"people\":[{\"pose_keypoints_2d\":[1,2]}]}", "f.json")
        .unwrap_err()
        .to_string()
        .contains("75"));
    assert_eq!(
        parse_people("{\"people\":[{\"pose_keypoints_2d\":[]}]}", "x")
            .unwrap()
            .len(),
        0
    );
}

#[test]
fn yolo_text() {
    use deixis_core::yolo::parse;
    let d = parse("0 0.5 0.5 0.2 0.4\n\n4 0.1 0.2 0.1 0.1 0.87\n", "f.txt").unwrap();
    assert_eq!(d.len(), 2);
    assert_eq!((d[0].class, d[0].score, d[1].score), (0, None, Some(0.87)));
    // 0.5 ± 0.1 of 800 px, 0.5 ± 0.2 of 600 px.
    let b = d[0].to_box(800, 600).unwrap();
    assert_eq!((b.x1, b.y1, b.x2, b.y2), (320.0, 180.0, 480.0, 420.0));
    for (bad, field) in [
        ("0 0.5 0.5 0.2", "-"),
        ("x 0.5 0.5 0.2 0.2", "class"),
        ("0 0.5 a 0.2 0.2", "cy"),
        ("0 0.5 0.5 0 0.2", "w"),
        ("0 0.5 0.5 0.2 0.2 1.5", "score"),
        ("0 9 0.5 0.2 0.2", "-"),
    ] {
        match parse(&format!("0 0.5 0.5 0.1 0.1\n{bad}\n"), "f.txt").unwrap_err() {
            FormatError::Line { line, field: f, .. } => assert_eq!((line, f), (2, format!("f.txt: {field}")), "{bad}"),
            e => panic!("{e}"),
        }
    }
}

#[test]
fn yolo_labels_of_real_facades() {
    let dir = data("facades/val/labels");
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    assert!(files.len() >= 50);
    let mut windows = 0;
    for f in &files {
        let d = deixis_core::yolo::parse(&std::fs::read_to_string(f).unwrap(), &f.display().to_string()).unwrap();
        windows += d.iter().filter(|d| d.class == 0 || d.class == 4).count();
        assert!(d.iter().all(|d| d.to_box(640, 480).is_some()));
    }
    assert!(windows > 300, "{windows} windows in val");
}

/// The header's optional `keypoints` object: read, written back, bounded.
#[test]
fn keypoint_definition_in_the_header() {
    let h = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23},"keypoints":{"estimator":"blazepose-heavy","shoulder_drop":0.064}}"#;
    let l = read_log(&format!("{h}\n")).unwrap();
    let k = l.header.keypoints.clone().unwrap();
    assert_eq!(
        (k.estimator.as_deref(), k.shoulder_drop),
        (Some("blazepose-heavy"), 0.064)
    );
    assert_eq!(l.header.shoulder_drop(), 0.064);
    let back = read_log(&(log::header_to_json(&l.header) + "\n")).unwrap();
    assert_eq!(back.header, l.header);
    // Absent: 0; a drop without an estimator is fine.
    assert_eq!(read_log(&format!("{HEADER}\n")).unwrap().header.shoulder_drop(), 0.0);
    let only = h.replace(r#""estimator":"blazepose-heavy","#, "");
    assert_eq!(
        read_log(&format!("{only}\n"))
            .unwrap()
            .header
            .keypoints
            .unwrap()
            .estimator,
        None
    );
    for (bad, field) in [
        (r#""shoulder_drop":-0.1"#, "keypoints.shoulder_drop"),
        (r#""shoulder_drop":0.9"#, "keypoints.shoulder_drop"),
        (r#""shoulder_drop":"high""#, "keypoints.shoulder_drop"),
    ] {
        let text = h.replace(r#""shoulder_drop":0.064"#, bad);
        let (line, f, message) = err_of(&format!("{text}\n"));
        assert_eq!((line, f.as_str()), (1, field), "{message}");
    }
    let (_, f, _) = err_of(&format!(
        "{}\n",
        h.replace(r#"{"estimator":"blazepose-heavy","shoulder_drop":0.064}"#, "[1]")
    ));
    assert_eq!(f, "keypoints");
    // A shipped arm fit by name: read, written back, and used in place of
    // the drop; a name the build does not ship is refused by field.
    let fitted = h.replace(
        r#""shoulder_drop":0.064"#,
        r#""shoulder_drop":0.064,"arm_fit":"blazepose-heavy""#,
    );
    let l = read_log(&format!("{fitted}\n")).unwrap();
    assert_eq!(
        l.header.keypoints.as_ref().unwrap().arm_fit.as_deref(),
        Some("blazepose-heavy")
    );
    let back = read_log(&(log::header_to_json(&l.header) + "\n")).unwrap();
    assert_eq!(back.header, l.header);
    let mut user = Skeleton::default();
    for (j, x, y) in [
        (1, 400.0, 200.0),
        (8, 402.0, 280.0),
        (2, 430.0, 205.0),
        (4, 447.0, 178.0),
        (5, 370.0, 204.0),
        (7, 360.0, 272.0),
    ] {
        user.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    let fit = deixis_core::arm_fit::ArmFit::builtin("blazepose-heavy").unwrap();
    assert_eq!(l.header.arm_pivots(&user, None), fit.apply(&user));
    assert_ne!(l.header.arm_pivots(&user, None), user.shoulders_lowered(0.064));
    let plain = read_log(&format!("{h}\n")).unwrap();
    assert_eq!(plain.header.arm_pivots(&user, None), user.shoulders_lowered(0.064));
    for bad in [r#""arm_fit":"openpose""#, r#""arm_fit":3"#] {
        let text = h.replace(r#""shoulder_drop":0.064"#, &format!(r#""shoulder_drop":0.064,{bad}"#));
        let (line, f, message) = err_of(&format!("{text}\n"));
        assert_eq!((line, f.as_str()), (1, "keypoints.arm_fit"), "{message}");
    }
    // The wrist on a foreshortened arm: absent is None, read and written
    // back, bounded by field; applied with a calibration only.
    assert_eq!(plain.header.wrist_reach(), None);
    let reach = h.replace(
        r#""shoulder_drop":0.064"#,
        r#""shoulder_drop":0.064,"wrist_reach":{"base":0.104,"slope":0.134}"#,
    );
    let l = read_log(&format!("{reach}\n")).unwrap();
    let r = l.header.wrist_reach().unwrap();
    assert_eq!((r.base, r.slope), (0.104, 0.134));
    let back = read_log(&(log::header_to_json(&l.header) + "\n")).unwrap();
    assert_eq!(back.header, l.header);
    assert_eq!(l.header.arm_pivots(&user, None), user.shoulders_lowered(0.064));
    for (bad, field) in [
        (r#"{"base":-0.1,"slope":0.1}"#, "keypoints.wrist_reach.base"),
        (r#"{"base":0.1,"slope":0.9}"#, "keypoints.wrist_reach.slope"),
        (r#"{"base":0.1}"#, "keypoints.wrist_reach.slope"),
        (r#"0.1"#, "keypoints.wrist_reach"),
    ] {
        let text = h.replace(
            r#""shoulder_drop":0.064"#,
            &format!(r#""shoulder_drop":0.064,"wrist_reach":{bad}"#),
        );
        let (line, f, message) = err_of(&format!("{text}\n"));
        assert_eq!((line, f.as_str()), (1, field), "{message}");
    }
}

/// The shoulders move apart along their line by a share of their distance
/// from the midpoint, which stays; with one shoulder, nothing moves. A log's
/// `keypoints.shoulder_out` is read, written back and bounded.
#[test]
fn shoulders_widened_to_the_pivots() {
    let mut s = Skeleton::default();
    for (j, x, y) in [(1, 100.0, 100.0), (2, 80.0, 104.0), (5, 120.0, 96.0), (8, 100.0, 200.0)] {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    let w = s.shoulders_widened(0.1);
    let (r, l) = (w.joints[2].unwrap(), w.joints[5].unwrap());
    assert!((r.x - 78.0).abs() < 1e-9 && (r.y - 104.4).abs() < 1e-9, "{r:?}");
    assert!((l.x - 122.0).abs() < 1e-9 && (l.y - 95.6).abs() < 1e-9, "{l:?}");
    assert_eq!((w.joints[1], w.joints[8]), (s.joints[1], s.joints[8]));
    let mut one = s;
    one.joints[5] = None;
    assert_eq!(one.shoulders_widened(0.1), one);
    let h = r#"{"format":"deixis-observations","version":1,"camera":{"width":856,"height":480,"fx":537.29,"fy":527.0,"cx":427.33,"cy":240.23},"keypoints":{"estimator":"blazepose-heavy","shoulder_drop":0.064,"shoulder_out":0.112}}"#;
    let l = read_log(&format!("{h}\n")).unwrap();
    assert_eq!(l.header.shoulder_out(), 0.112);
    let back = read_log(&(log::header_to_json(&l.header) + "\n")).unwrap();
    assert_eq!(back.header, l.header);
    assert_eq!(
        l.header.arm_pivots(&s, None),
        s.shoulders_widened(0.112).shoulders_lowered(0.064)
    );
    assert_eq!(read_log(&format!("{HEADER}\n")).unwrap().header.shoulder_out(), 0.0);
    for bad in [
        r#""shoulder_out":-0.1"#,
        r#""shoulder_out":0.7"#,
        r#""shoulder_out":[1]"#,
    ] {
        let text = h.replace(r#""shoulder_out":0.112"#, bad);
        let (line, f, message) = err_of(&format!("{text}\n"));
        assert_eq!((line, f.as_str()), (1, "keypoints.shoulder_out"), "{message}");
    }
}

/// The wrist moves out along the image's shoulder → wrist line by
/// `base − slope · f` torso lengths, f the arm's image length over the
/// torso's against the same ratio in the T-pose; an arm as long as the
/// T-pose's (f ≥ base / slope) stays.
#[test]
fn wrists_reached_on_a_foreshortened_arm() {
    let mut s = Skeleton::default();
    // Torso 100 px; right arm 30 px up and out; left arm 150 px across.
    for (j, x, y) in [
        (1, 100.0, 100.0),
        (8, 100.0, 200.0),
        (2, 80.0, 100.0),
        (4, 80.0 - 18.0, 100.0 - 24.0),
        (5, 120.0, 100.0),
        (7, 270.0, 100.0),
    ] {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    // Full arms 1.5 torsos on both sides: f = 0.2 (right) and 1.0 (left).
    let moved = s.wrists_reached([Some(1.5), Some(1.5)], |f| (0.104 - 0.134 * f).max(0.0));
    let w = moved.joints[4].unwrap();
    let k = (0.104 - 0.134 * 0.2) * 100.0 / 30.0;
    assert!(
        (w.x - (62.0 - 18.0 * k)).abs() < 1e-9 && (w.y - (76.0 - 24.0 * k)).abs() < 1e-9,
        "{w:?}"
    );
    assert_eq!(moved.joints[7], s.joints[7]);
    // No torso, or no full length: nothing moves.
    let mut no_hip = s;
    no_hip.joints[8] = None;
    assert_eq!(no_hip.wrists_reached([Some(1.5); 2], |_| 0.1), no_hip);
    assert_eq!(s.wrists_reached([None; 2], |_| 0.1), s);
}

/// The shoulders move down the torso by the drop; the neck stays; without a
/// torso nothing moves.
#[test]
fn shoulders_lowered_to_the_pivots() {
    let mut s = Skeleton::default();
    for (j, x, y) in [
        (1, 100.0, 100.0),
        (8, 100.0, 200.0),
        (2, 80.0, 100.0),
        (5, 120.0, 102.0),
    ] {
        s.joints[j] = Some(Keypoint { x, y, c: 0.9 });
    }
    let l = s.shoulders_lowered(0.064);
    assert_eq!(l.get(2).map(|k| (k.x, k.y)), Some((80.0, 106.4)));
    assert!((l.get(5).unwrap().y - 108.4).abs() < 1e-12);
    assert_eq!(l.get(1), s.get(1));
    assert_eq!(s.shoulders_lowered(0.0), s);
    let mut no_hip = s;
    no_hip.joints[8] = None;
    assert_eq!(no_hip.shoulders_lowered(0.064), no_hip);
}
