//! The `deixis` binary end to end: exit codes, errors that name the line and
//! field, nothing half-written, help with examples, the OpenPose import on
//! real files, and the round trip simulate --write → select → eval.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{deixis, stderr, stdout, write, HEADER};
use std::path::{Path, PathBuf};
use std::process::Command;

fn data(rel: &str) -> PathBuf {
    deixis_core::testdata::path(rel)
}

#[test]
fn help_has_examples() {
    for cmd in [
        "simulate",
        "select",
        "calibrate",
        "eval",
        "import",
        "ate",
        "draw",
        "pose",
        "detect",
        "slam",
        "render",
        "perceive",
    ] {
        let o = deixis(&[cmd, "--help"]);
        assert!(o.status.success(), "{cmd} --help");
        let text = stdout(&o);
        assert!(
            text.to_lowercase().contains("example") || cmd == "import",
            "{cmd} --help has an example:\n{text}"
        );
    }
    assert!(stdout(&deixis(&["import", "openpose", "--help"])).contains("Example"));
}

#[test]
fn bad_logs_exit_2_naming_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases = [
        (
            format!("{HEADER}\n{{\"t\":0,\"people\":[{{\"pose_keypoints_2d\":[1,2,3]}}]}}\n"),
            "line 2: field `people[0].pose_keypoints_2d`",
        ),
        (
            format!("{HEADER}\n{{\"t\":0,\"windows\":[{{\"x1\":9,\"y1\":0,\"x2\":3,\"y2\":5}}]}}\n"),
            "line 2: field `windows[0].x2`",
        ),
        (format!("{HEADER}\n{{\"t\":0}}\n{{oops\n"), "line 3"),
        (String::new(), "empty"),
        (
            "{\"format\":\"deixis-observations\",\"version\":1}\n".to_string(),
            "line 1: field `camera`",
        ),
    ];
    for (i, (text, want)) in cases.iter().enumerate() {
        let log = write(dir.path(), &format!("bad{i}.jsonl"), text);
        let o = deixis(&["select", "--log", log.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "case {i}");
        assert!(stdout(&o).is_empty(), "nothing printed on error");
        assert!(stderr(&o).contains(want), "case {i}: {} lacks {want}", stderr(&o));
    }
    let o = deixis(&["select", "--log", "/nonexistent.jsonl"]);
    assert_eq!(o.status.code(), Some(2));
    let o = deixis(&["select", "--log", "x", "--method", "magic"]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn select_prints_the_spec_fields() {
    let dir = tempfile::tempdir().unwrap();
    let log = write(dir.path(), "l.jsonl", &format!("{HEADER}\n{{\"trial\":\"a\",\"t\":0,\"people\":[],\"windows\":[],\"map_points\":[]}}\n{{\"trial\":\"a\",\"t\":0.1}}\n"));
    let o = deixis(&["select", "--log", log.to_str().unwrap(), "--method", "paper-3d"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The spec's fields first, as they were; then the added ones: what the
    // skeletons showed (nobody here) and the confidence.
    let line = stdout(&o);
    let (spec, added) = line.trim().split_at(
        r#"{"trial":"a","method":"paper-3d","window":null,"frames":2,"votes":{"none":2},"target_px":null"#.len(),
    );
    assert_eq!(
        spec,
        r#"{"trial":"a","method":"paper-3d","window":null,"frames":2,"votes":{"none":2},"target_px":null"#
    );
    assert!(
        added.starts_with(r#","pointing":null,"arm":null,"facing":"unknown","p_window":null,"p_none":"#),
        "{added}"
    );
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(v["confidence"], v["p_none"]);
    assert!(v["p_none"].as_f64().is_some_and(|p| p > 0.0 && p < 1.0));
    let o = deixis(&["select", "--log", log.to_str().unwrap(), "--per-frame", "--smooth", "1"]);
    let text = stdout(&o);
    let lines: Vec<&str> = text.lines().map(str::trim).collect();
    assert_eq!(
        lines,
        vec![
            r#"{"trial":"a","t":0.0,"window":null,"target_px":null}"#,
            r#"{"trial":"a","t":0.1,"window":null,"target_px":null}"#
        ]
    );
    // No calibration anywhere: the general model, said on stderr.
    assert!(stderr(&o).contains("general model"));
}

#[test]
fn import_openpose_real_video_and_nothing_half_written() {
    let dir = tempfile::tempdir().unwrap();
    let cam = write(dir.path(), "cam.yaml", "image_width: 1280\nimage_height: 720\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1000.0, 0.0, 640.0, 0.0, 1000.0, 360.0, 0.0, 0.0, 1.0]\n");
    let out = dir.path().join("video.jsonl");
    let o = deixis(&[
        "import",
        "openpose",
        data("openpose/sign-video/json").to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--fps",
        "25",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&out).unwrap();
    let log = deixis_core::log::read_log(&text).unwrap();
    assert_eq!(log.frames.len(), 9);
    assert_eq!(log.header.camera.width, 1280);
    assert!((log.frames[8].t - 8.0 / 25.0).abs() < 1e-12);
    assert!(log.frames.iter().all(|f| f.people.len() == 1));
    // The first frame's neck is OpenPose's own number.
    let first: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(data("openpose/sign-video/json/video_000000000000_keypoints.json")).unwrap(),
    )
    .unwrap();
    let neck_x = first["people"][0]["pose_keypoints_2d"][3].as_f64().unwrap();
    assert_eq!(log.frames[0].people[0].joints[1].unwrap().x, neck_x);
    // A corrupt file in the folder: exit 2, and the output is not written.
    let bad = tempfile::tempdir().unwrap();
    std::fs::copy(
        data("openpose/sign-video/json/video_000000000000_keypoints.json"),
        bad.path().join("a_keypoints.json"),
    )
    .unwrap();
    std::fs::write(
        bad.path().join("b_keypoints.json"),
        "{\"people\": [{\"pose_keypoints_2d\": [1, 2]}]}",
    )
    .unwrap();
    let out2 = dir.path().join("never.jsonl");
    let o = deixis(&[
        "import",
        "openpose",
        bad.path().to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--fps",
        "25",
        "-o",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("b_keypoints.json"), "{}", stderr(&o));
    assert!(!out2.exists());
    // A camera file without intrinsics.
    let nocam = write(dir.path(), "nocam.yaml", "camera_name: x\n");
    let o = deixis(&[
        "import",
        "openpose",
        bad.path().to_str().unwrap(),
        "--camera",
        nocam.to_str().unwrap(),
        "--fps",
        "25",
        "-o",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no intrinsics"));
}

#[test]
fn calibrate_from_simulated_tpose() {
    // A log of one T-pose frame made by the general model.
    let cam = deixis_core::camera::Camera::BEBOP2;
    let g = deixis_core::calibration::Calibration::general(&cam, Some(1.8));
    let frame = deixis_core::log::Frame {
        trial: None,
        t: 0.0,
        people: vec![g.keypoints],
        ..Default::default()
    };
    let log = deixis_core::log::Log {
        header: deixis_core::log::Header {
            camera: cam,
            calibration: None,
            keypoints: None,
            meta: None,
        },
        frames: vec![frame.clone(), deixis_core::log::Frame { t: 0.1, ..frame }],
    };
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "t.jsonl", &deixis_core::log::write_log(&log));
    let out = dir.path().join("cal.json");
    let o = deixis(&[
        "calibrate",
        "--log",
        p.to_str().unwrap(),
        "--distance-m",
        "3",
        "--torso-m",
        "0.52",
        "--height-m",
        "1.8",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cal = deixis_core::calibration::Calibration::from_json_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!((cal.distance_m, cal.torso_m, cal.height_m), (3.0, 0.52, 1.8));
    assert_eq!(cal.keypoints.joints[4], g.keypoints.joints[4]);
    // Hanging arms are no T-pose: a clear error.
    let hang = write(dir.path(), "h.jsonl", &format!("{HEADER}\n{{\"t\":0}}\n"));
    let o = deixis(&[
        "calibrate",
        "--log",
        hang.to_str().unwrap(),
        "--distance-m",
        "3",
        "--torso-m",
        "0.5",
        "--height-m",
        "1.7",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no T-pose"));
}

#[test]
fn eval_table_and_errors() {
    let dir = tempfile::tempdir().unwrap();
    let truth = write(
        dir.path(),
        "t.jsonl",
        "{\"trial\":\"a\",\"window\":\"w1\",\"row\":1}\n{\"trial\":\"b\",\"window\":null,\"row\":2}\n",
    );
    let dec = write(
        dir.path(),
        "d.jsonl",
        "{\"trial\":\"a\",\"window\":\"w1\"}\n{\"trial\":\"b\",\"window\":\"w2\"}\n",
    );
    // `deixis eval` of decisions `d` against truth `t`, with `extra`.
    let eval = |d: &std::path::Path, t: &std::path::Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--decisions",
            d.to_str().unwrap(),
            "--truth",
            t.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        deixis(&args)
    };
    let o = eval(&dec, &truth, &["--by", "row"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = stdout(&o);
    // all: TP 1, FP 1 → precision 0.5, recall 1, F1 0.667; MCC N/A (no TN, no FN).
    let all = s.lines().find(|l| l.starts_with("all")).unwrap();
    assert!(
        all.contains("0.500") && all.contains("0.667") && all.contains("N/A"),
        "{s}"
    );
    assert!(s.lines().any(|l| l.starts_with("row 2")));
    let o = eval(&dec, &truth, &["--json"]);
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["all"]["mcc"], serde_json::Value::Null);
    assert_eq!(v["all"]["tp"], 1);
    let short = write(dir.path(), "s.jsonl", "{\"trial\":\"a\",\"window\":\"w1\"}\n");
    let o = eval(&short, &truth, &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no decision"));
    // --by arm: the trials whose pointing wrist the body hid (as simulate
    // --pixels writes them) apart from the rest; a truth without the field
    // is all in sight.
    let hid = write(
        dir.path(),
        "h.jsonl",
        "{\"trial\":\"a\",\"window\":\"w1\",\"arm_hidden\":true}\n{\"trial\":\"b\",\"window\":null}\n",
    );
    for (t, groups) in [
        (&hid, vec![("arm hidden", 1), ("arm in sight", 1)]),
        (&truth, vec![("arm in sight", 2)]),
    ] {
        let o = eval(&dec, t, &["--by", "arm", "--json"]);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
        let got: Vec<(String, u64)> = v["groups"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, g)| (k.clone(), g["trials"].as_u64().unwrap()))
            .collect();
        let want: Vec<(String, u64)> = groups.iter().map(|(k, n)| (k.to_string(), *n)).collect();
        assert_eq!(got, want, "{}", stdout(&o));
    }
    let o = eval(&dec, &truth, &["--by", "user"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`row`, `experiment` or `arm`"), "{}", stderr(&o));
}

#[test]
fn simulate_write_select_eval_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    let o = deixis(&[
        "simulate",
        "--protocol",
        "table2",
        "--json",
        "--seed",
        "5",
        "--write",
        d,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let sim: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    let cols = &sim["protocols"][0]["columns"];
    let exp123 = cols
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["column"] == "Exp123")
        .unwrap();
    for method in ["paper-3d", "fused-ray"] {
        let sel = deixis(&[
            "select",
            "--log",
            &format!("{d}/table2-gazebo.jsonl"),
            "--method",
            method,
        ]);
        assert!(sel.status.success(), "{}", stderr(&sel));
        let dec = dir.path().join(format!("{method}.jsonl"));
        std::fs::write(&dec, sel.stdout).unwrap();
        // The decisions select prints are the ones simulate wrote.
        assert_eq!(
            std::fs::read_to_string(&dec).unwrap(),
            std::fs::read_to_string(format!("{d}/table2-decisions-{method}.jsonl")).unwrap()
        );
        let ev = deixis(&[
            "eval",
            "--decisions",
            dec.to_str().unwrap(),
            "--truth",
            &format!("{d}/table2-truth.jsonl"),
            "--by",
            "experiment",
            "--json",
        ]);
        assert!(ev.status.success(), "{}", stderr(&ev));
        let v: serde_json::Value = serde_json::from_str(&stdout(&ev)).unwrap();
        let mut tp = 0;
        let mut fp = 0;
        let mut fn_ = 0;
        let mut tn = 0;
        for e in ["exp1", "exp2", "exp3"] {
            tp += v["groups"][e]["tp"].as_u64().unwrap();
            fp += v["groups"][e]["fp"].as_u64().unwrap();
            fn_ += v["groups"][e]["fn"].as_u64().unwrap();
            tn += v["groups"][e]["tn"].as_u64().unwrap();
        }
        let m = &exp123["methods"][method];
        assert_eq!(
            (tp, fp, fn_, tn),
            (
                m["tp"].as_u64().unwrap(),
                m["fp"].as_u64().unwrap(),
                m["fn"].as_u64().unwrap(),
                m["tn"].as_u64().unwrap()
            ),
            "{method}"
        );
    }
}

#[test]
fn simulate_is_deterministic() {
    let a = deixis(&["simulate", "--json", "--seed", "3", "--protocol", "table2"]);
    let b = deixis(&["simulate", "--json", "--seed", "3", "--protocol", "table2"]);
    assert_eq!(stdout(&a), stdout(&b));
}

/// The simulated Table 2 written into a new folder: the folder and its
/// observation log's path.
fn table2_written() -> (tempfile::TempDir, String) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_str().unwrap();
    assert!(deixis(&["simulate", "--protocol", "table2", "--write", d])
        .status
        .success());
    let log = format!("{d}/table2-gazebo.jsonl");
    (dir, log)
}

#[test]
fn select_streams_standard_input() {
    use std::io::Write;
    let (_dir, log_path) = table2_written();
    let log = std::fs::read(&log_path).unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args(["select", "--log", "-"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&log).unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success());
    // A stream gives the decisions a file gives.
    let file = deixis(&["select", "--log", &log_path]);
    assert_eq!(stdout(&o), stdout(&file));
    assert_eq!(stdout(&o).lines().count(), 104);
}

#[test]
fn import_yolo_into_a_log() {
    let dir = tempfile::tempdir().unwrap();
    let labels = dir.path().join("labels");
    std::fs::create_dir(&labels).unwrap();
    // Three real label files from the facades data, as three frames.
    let src = data("facades/val/labels");
    let mut files: Vec<_> = std::fs::read_dir(&src).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for (i, f) in files.iter().take(3).enumerate() {
        std::fs::copy(f, labels.join(format!("frame_{i:03}.txt"))).unwrap();
    }
    let log = write(
        dir.path(),
        "in.jsonl",
        &format!("{HEADER}\n{{\"t\":0}}\n{{\"t\":0.1}}\n{{\"t\":0.2}}\n"),
    );
    let out = dir.path().join("out.jsonl");
    let o = deixis(&[
        "import",
        "yolo",
        labels.to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "--window-class",
        "0,4",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let l = deixis_core::log::read_log(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let want: usize = files
        .iter()
        .take(3)
        .map(|f| {
            std::fs::read_to_string(f)
                .unwrap()
                .lines()
                .filter(|l| l.starts_with("0 ") || l.starts_with("4 "))
                .count()
        })
        .sum();
    assert_eq!(l.frames.iter().map(|f| f.windows.len()).sum::<usize>(), want);
    assert!(l
        .frames
        .iter()
        .flat_map(|f| &f.windows)
        .all(|b| b.x2 <= 856.0 && b.y2 <= 480.0 && b.id.is_none()));
    // One file too few: a clear error, nothing written.
    std::fs::remove_file(labels.join("frame_002.txt")).unwrap();
    let out2 = dir.path().join("never.jsonl");
    let o = deixis(&[
        "import",
        "yolo",
        labels.to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("one file per frame"));
    assert!(!out2.exists());
}

#[test]
fn ate_on_the_real_orbslam_run() {
    let o = deixis(&[
        "ate",
        "--estimate",
        data("slam/trajectories/freiburg1_xyz-ORB_kf_mono.txt")
            .to_str()
            .unwrap(),
        "--truth",
        data("slam/trajectories/freiburg1_xyz-groundtruth.txt")
            .to_str()
            .unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(&stdout(&o)).unwrap();
    assert_eq!(v["pairs"], 32);
    assert!(v["rmse_m"].as_f64().unwrap() < 0.02);
}

#[test]
fn draw_a_trial() {
    let (dir, log) = table2_written();
    let png = dir.path().join("t.png");
    let o = deixis(&[
        "draw",
        "--log",
        &log,
        "--trial",
        "exp3-p2-w3",
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    // 856 × 480, as the camera.
    assert_eq!(u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]), 856);
    let o = deixis(&[
        "draw",
        "--log",
        &log,
        "--trial",
        "nope",
        "-o",
        dir.path().join("x.png").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("no trial `nope`"));
}

/// `draw --frames`: the drawing is made over the picture of the frame
/// nearest the trial's middle frame in time (each frame here is one flat
/// colour that names its index), and frames of another size than the
/// log's camera are refused.
#[test]
fn draw_over_the_frames() {
    let (dir, log) = table2_written();
    // The trial's middle frame: its times start at 0, 16 a second.
    let ts: Vec<f64> = std::fs::read_to_string(&log)
        .unwrap()
        .lines()
        .filter(|l| l.contains("\"exp3-p2-w3\""))
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["t"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let want = (ts[ts.len() / 2] * 16.0).round() as u8;
    assert_eq!(want, 32);
    let (frames, small) = (dir.path().join("frames"), dir.path().join("small"));
    std::fs::create_dir_all(&frames).unwrap();
    std::fs::create_dir_all(&small).unwrap();
    for k in 0..48u8 {
        image::RgbImage::from_pixel(856, 480, image::Rgb([k, 100, 200]))
            .save(frames.join(format!("{k:06}.png")))
            .unwrap();
    }
    image::RgbImage::from_pixel(64, 64, image::Rgb([0, 0, 0]))
        .save(small.join("000000.png"))
        .unwrap();
    let png = dir.path().join("over.png");
    let draw_at = |src: &Path, out: &Path, fps: &[&str]| {
        let mut args = vec![
            "draw",
            "--log",
            &log,
            "--trial",
            "exp3-p2-w3",
            "--frames",
            src.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(fps);
        deixis(&args)
    };
    let draw = |src: &Path, out: &Path| draw_at(src, out, &["--fps", "16"]);
    let o = draw(&frames, &png);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&png).unwrap().to_rgb8();
    assert_eq!(img.dimensions(), (856, 480));
    // A corner nothing is drawn on shows the picture of frame 32.
    assert_eq!(img.get_pixel(855, 479).0, [want, 100, 200]);
    // The same frames as `simulate --pixels --write-frames` leaves a log's:
    // a folder per clip, read in name order as one sequence.
    let clips = dir.path().join("clips");
    for k in 0..48u8 {
        let (part, n) = if k < 20 {
            (clips.join("000000-first"), k)
        } else {
            (clips.join("000020-second"), k - 20)
        };
        std::fs::create_dir_all(&part).unwrap();
        std::fs::copy(frames.join(format!("{k:06}.png")), part.join(format!("{n:06}.png"))).unwrap();
    }
    let over_clips = dir.path().join("over-clips.png");
    let o = draw(&clips, &over_clips);
    assert!(o.status.success(), "{}", stderr(&o));
    let img = image::open(&over_clips).unwrap().to_rgb8();
    assert_eq!(img.get_pixel(855, 479).0, [want, 100, 200]);
    // Without a frame rate, such a folder's times are unknown.
    let o = draw_at(&clips, &dir.path().join("no-fps.png"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("give its frame rate (--fps)"), "{}", stderr(&o));
    let bad = dir.path().join("bad.png");
    let o = draw(&small, &bad);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("its frames are 64x64 px, the log's camera 856x480 px"),
        "{}",
        stderr(&o)
    );
    assert!(!bad.exists());
}

/// `deixis pose` on the real video: a JSON line per frame with BODY_25
/// people, OpenPose files that `import openpose` reads back, drawings, an
/// observation log that `select` replays; and clear errors on bad input.
#[test]
fn pose_on_the_real_video() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cam = write(
        d,
        "cam.yaml",
        "image_width: 1280\nimage_height: 720\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1000.0, 0.0, 640.0, 0.0, 1000.0, 360.0, 0.0, 0.0, 1.0]\n",
    );
    let (json, draw, log) = (d.join("json"), d.join("seen"), d.join("log.jsonl"));
    let video = data("openpose/sign-video/video.mp4");
    let o = deixis(&[
        "pose",
        "--input",
        video.to_str().unwrap(),
        "--json",
        "--openpose-dir",
        json.to_str().unwrap(),
        "--draw",
        draw.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "--trial",
        "sign",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 9);
    for (i, l) in lines.iter().enumerate() {
        assert_eq!(l["frame"], i as u64);
        assert_eq!(l["image"], "video.mp4");
        assert_eq!((l["width"].as_u64(), l["height"].as_u64()), (Some(1280), Some(720)));
        let people = l["people"].as_array().unwrap();
        assert_eq!(people.len(), 1);
        let k = people[0]["pose_keypoints_2d"].as_array().unwrap();
        assert_eq!(k.len(), 75);
        // The neck is seen, near the top-middle of the frame.
        let (x, y, c) = (k[3].as_f64().unwrap(), k[4].as_f64().unwrap(), k[5].as_f64().unwrap());
        assert!(
            c > 0.5 && (500.0..800.0).contains(&x) && (250.0..450.0).contains(&y),
            "neck {x} {y} {c}"
        );
        assert_eq!(people[0]["landmarks"].as_array().unwrap().len(), 33);
        assert_eq!(people[0]["world_landmarks"].as_array().unwrap().len(), 33);
    }
    assert_eq!(std::fs::read_dir(&draw).unwrap().count(), 9);
    assert!(draw.join("video_000000000000.png").exists());
    // The OpenPose files read back through the importer.
    let back = d.join("back.jsonl");
    let o = deixis(&[
        "import",
        "openpose",
        json.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--fps",
        "24",
        "-o",
        back.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(&back).unwrap().lines().count(), 10);
    // The log says which keypoints it holds: the heavy model's, whose arm
    // pivots below the shoulder keypoint (fused-ray reads it).
    let parsed = deixis_core::log::read_log(&std::fs::read_to_string(&log).unwrap()).unwrap();
    let k = parsed.header.keypoints.unwrap();
    assert_eq!(k.estimator.as_deref(), Some("blazepose-heavy"));
    assert_eq!(k.shoulder_drop, deixis_vision::blazepose::SHOULDER_DROP_HEAVY);
    assert_eq!(k.wrist_reach, Some(deixis_vision::blazepose::WRIST_REACH_HEAVY));
    assert_eq!(k.shoulder_out, deixis_vision::blazepose::SHOULDER_OUT_HEAVY);
    assert_eq!(parsed.header.meta.unwrap()["model"], "blazepose-heavy");
    // The log replays.
    let o = deixis(&["select", "--log", log.to_str().unwrap(), "--method", "paper-2d"]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stdout(&o).contains("\"trial\":\"sign\""), "{}", stdout(&o));
    // Bad input: exit 2 with a message, nothing written.
    let o = deixis(&["pose", "--input", "/nonexistent.mp4"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nonexistent"), "{}", stderr(&o));
    let bad = write(d, "bad.jpg", "not a jpeg");
    let o = deixis(&["pose", "--input", bad.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("bad.jpg"), "{}", stderr(&o));
    let o = deixis(&["pose", "--input", video.to_str().unwrap(), "--models", "/nonexistent"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("fetch-models.sh"), "{}", stderr(&o));
}

/// `deixis detect` with a model brought by the user (here a tiny ONNX model
/// whose YOLOv8 output is a fixed table), on an image, in JSON, drawn, and
/// `--eval` on a folder in YOLO layout.
#[test]
fn detect_with_an_onnx_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // One window at (32, 32) 16×8 in the 64×64 input, 8 empty columns.
    let mut t = vec![0f32; 6 * 9];
    for (k, v) in [32.0, 32.0, 16.0, 8.0, 0.9, 0.0].iter().enumerate() {
        t[k * 9] = *v;
    }
    let model = d.join("m.onnx");
    std::fs::write(&model, deixis_vision::onnx::constant_output_model(64, &[1, 6, 9], &t)).unwrap();
    std::fs::create_dir_all(d.join("set/images")).unwrap();
    std::fs::create_dir_all(d.join("set/labels")).unwrap();
    let img = d.join("set/images/a.png");
    image::RgbImage::new(128, 64).save(&img).unwrap();
    // The truth: the same box (48..80 × 24..40 of 128 × 64), class 4.
    write(&d.join("set/labels"), "a.txt", "4 0.5 0.5 0.25 0.25\n");
    let o = deixis(&[
        "detect",
        "--input",
        img.to_str().unwrap(),
        "--detector-model",
        model.to_str().unwrap(),
        "--json",
        "--draw",
        d.join("seen").to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v["image"], "a.png");
    assert_eq!((v["width"].as_u64(), v["height"].as_u64()), (Some(128), Some(64)));
    let w = &v["windows"][0];
    assert_eq!(
        (w["x1"].as_f64(), w["y1"].as_f64(), w["x2"].as_f64(), w["y2"].as_f64()),
        (Some(48.0), Some(24.0), Some(80.0), Some(40.0))
    );
    assert!(d.join("seen/a.png").exists());
    let o = deixis(&[
        "detect",
        "--eval",
        d.join("set").to_str().unwrap(),
        "--detector-model",
        model.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    assert_eq!(v["ap50"].as_f64(), Some(1.0));
    assert_eq!(v["most_missed"], serde_json::json!([]), "nothing missed");
    // A model that is not a detector, a missing one.
    let o = deixis(&[
        "detect",
        "--input",
        img.to_str().unwrap(),
        "--detector-model",
        img.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = deixis(&[
        "detect",
        "--input",
        img.to_str().unwrap(),
        "--detector-model",
        "/nonexistent.onnx",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nonexistent.onnx"), "{}", stderr(&o));
}

/// `deixis ate --json` of a TUM estimate against a truth: (RMSE, truth's
/// path length), m.
fn ate(estimate: &std::path::Path, truth: &std::path::Path) -> (f64, f64) {
    let o = deixis(&[
        "ate",
        "--estimate",
        estimate.to_str().unwrap(),
        "--truth",
        truth.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_str(stdout(&o).trim()).unwrap();
    (v["rmse_m"].as_f64().unwrap(), v["truth_path_m"].as_f64().unwrap())
}

#[test]
fn slam_on_a_rendered_flight_then_ate() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flight");
    let o = deixis(&[
        "render",
        "--out",
        out.to_str().unwrap(),
        "--slide-frames",
        "30",
        "--hover-frames",
        "15",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (imgs, cam, truth) = (out.join("images"), out.join("camera.yaml"), out.join("groundtruth.tum"));
    let (log, tum, draw) = (
        dir.path().join("slam.jsonl"),
        dir.path().join("slam.tum"),
        dir.path().join("seen"),
    );
    let o = deixis(&[
        "slam",
        "--input",
        imgs.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--fps",
        "30",
        "--log",
        log.to_str().unwrap(),
        "--trajectory",
        tum.to_str().unwrap(),
        "--draw",
        draw.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 45);
    assert!(lines.iter().any(|l| l["state"] == "initialised"));
    assert_eq!(lines.last().unwrap()["state"], "tracking");
    assert!(lines.last().unwrap()["world_from_camera"].as_array().unwrap().len() == 7);
    // The log reads back, its frames carry the map points.
    let text = std::fs::read_to_string(&log).unwrap();
    let parsed = deixis_core::log::read_log(&text).unwrap();
    assert_eq!(parsed.frames.len(), 45);
    assert!(parsed.frames.last().unwrap().map_points.len() > 300);
    assert!(std::fs::read_dir(&draw).unwrap().count() == 45);
    // TUM lines: timestamp and 7 numbers; frames are 1/30 s apart.
    let t = std::fs::read_to_string(&tum).unwrap();
    assert!(t.lines().count() >= 30 && t.lines().all(|l| l.split_whitespace().count() == 8));
    let (rmse, len) = ate(&tum, &truth);
    assert!(rmse < 0.02 * len, "ATE {rmse} m over {len} m");
}

/// The flight as a camera records it: motion blur over the whole frame
/// interval, sensor noise, H.264 at 4 Mbit/s in an MP4; `deixis slam` reads
/// the video through the real decoder.
#[test]
fn slam_on_an_encoded_noisy_blurred_video() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("flight");
    let o = deixis(&[
        "render",
        "--out",
        out.to_str().unwrap(),
        "--slide-frames",
        "30",
        "--hover-frames",
        "15",
        "--exposure",
        "1",
        "--noise",
        "4",
        "--video",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (video, cam, truth, tum) = (
        out.join("flight.mp4"),
        out.join("camera.yaml"),
        out.join("groundtruth.tum"),
        dir.path().join("slam.tum"),
    );
    let size = std::fs::metadata(&video).unwrap().len();
    // About 4 Mbit/s over 1.5 s.
    assert!((200_000..2_000_000).contains(&size), "{size} bytes");
    let o = deixis(&[
        "slam",
        "--input",
        video.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--trajectory",
        tum.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 45);
    assert_eq!(lines.last().unwrap()["state"], "tracking");
    let (rmse, len) = ate(&tum, &truth);
    eprintln!("encoded, noisy, blurred flight: ATE {rmse:.4} m over a {len:.3} m path, {size} bytes of video");
    assert!(rmse < 0.02 * len, "ATE {rmse} m over {len} m");
    // Bad settings are refused before anything is written.
    let o = deixis(&["render", "--out", out.to_str().unwrap(), "--exposure", "2"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--exposure"), "{}", stderr(&o));
}

#[test]
fn slam_on_the_herz_jesu_photos() {
    let dir = tempfile::tempdir().unwrap();
    let tum = dir.path().join("hj.tum");
    let o = deixis(&[
        "slam",
        "--input",
        data("slam/herz-jesu-p8/images").to_str().unwrap(),
        "--camera",
        data("slam/herz-jesu-p8/camera.yaml").to_str().unwrap(),
        "--trajectory",
        tum.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    assert_eq!(text.lines().filter(|l| l.contains(": tracking")).count(), 6, "{text}");
    // One line per photo, timestamps 0..7 (the photos' indices).
    let t: Vec<f64> = std::fs::read_to_string(&tum)
        .unwrap()
        .lines()
        .map(|l| l.split_whitespace().next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(t, (0..8).map(f64::from).collect::<Vec<_>>());
}

#[test]
fn slam_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    // A camera file without intrinsics.
    let cam = write(dir.path(), "nocam.yaml", "image_width: 856\nimage_height: 480\n");
    let imgs = data("slam/herz-jesu-p8/images");
    let o = deixis(&[
        "slam",
        "--input",
        imgs.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("nocam.yaml"), "{}", stderr(&o));
    // Frames of another size than the camera's.
    let bebop = write(
        dir.path(),
        "bebop.yaml",
        "image_width: 856\nimage_height: 480\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [537.3, 0, 427.3, 0, 527.0, 240.2, 0, 0, 1]\ndistortion_model: plumb_bob\ndistortion_coefficients:\n  rows: 1\n  cols: 5\n  data: [0, 0, 0, 0, 0]\n",
    );
    let o = deixis(&[
        "slam",
        "--input",
        imgs.to_str().unwrap(),
        "--camera",
        bebop.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("1536x1024") && stderr(&o).contains("856x480"),
        "{}",
        stderr(&o)
    );
    // A video that ends mid-stream: the frames before the cut are written,
    // then a clear error.
    let video = std::fs::read(data("openpose/sign-video/video.mp4")).unwrap();
    let cut = write_bytes(dir.path(), "cut.mp4", &video[..video.len() * 2 / 3]);
    let vcam = write(
        dir.path(),
        "video.yaml",
        &format!(
            "image_width: {}\nimage_height: {}\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [600, 0, 320, 0, 600, 180, 0, 0, 1]\n",
            video_size().0,
            video_size().1
        ),
    );
    let tum = dir.path().join("cut.tum");
    let o = deixis(&[
        "slam",
        "--input",
        cut.to_str().unwrap(),
        "--camera",
        vcam.to_str().unwrap(),
        "--trajectory",
        tum.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no file was written") || stderr(&o).contains("cut.mp4"),
        "{}",
        stderr(&o)
    );
    // All or nothing: no trajectory of the frames before the cut.
    assert!(!tum.exists());
}

fn write_bytes(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// The shared test video's frame size.
fn video_size() -> (u32, u32) {
    let mut frames = deixis_vision::media::Frames::open(&data("openpose/sign-video/video.mp4"), None).unwrap();
    let f = frames.next().unwrap().unwrap();
    (f.image.width(), f.image.height())
}

/// The image pipeline: people, windows and map points into one observation
/// log, streamed into `select`.
#[test]
fn perceive_photos_and_video_into_one_log() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("hj.jsonl");
    let o = deixis(&[
        "perceive",
        "--input",
        data("slam/herz-jesu-p8/images").to_str().unwrap(),
        "--camera",
        data("slam/herz-jesu-p8/camera.yaml").to_str().unwrap(),
        "--log",
        log.to_str().unwrap(),
        "--trial",
        "hj",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let parsed = deixis_core::log::read_log(&std::fs::read_to_string(&log).unwrap()).unwrap();
    assert_eq!(parsed.frames.len(), 8);
    assert_eq!(parsed.header.camera.width, 1536);
    assert!(
        parsed.frames.iter().all(|f| !f.windows.is_empty()),
        "windows in every photo"
    );
    assert!(
        parsed.frames[1..].iter().all(|f| f.map_points.len() >= 50),
        "map points once initialised"
    );
    // The SLAM's pose of the camera on every frame it tracks: the photos
    // are taken walking along the facade, so the centre moves each time.
    let centres: Vec<[f64; 3]> = parsed.frames[1..]
        .iter()
        .map(|f| f.world_from_camera.expect("a pose where there are map points").t)
        .collect();
    assert!(
        centres
            .windows(2)
            .all(|c| (0..3).map(|i| (c[1][i] - c[0][i]).powi(2)).sum::<f64>() > 1e-4),
        "{centres:?}"
    );
    // The video, streamed: a person in every frame, and `select --log -`
    // reads the stream.
    let cam = write(
        dir.path(),
        "cam.yaml",
        "image_width: 1280\nimage_height: 720\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [1000.0, 0.0, 640.0, 0.0, 1000.0, 360.0, 0.0, 0.0, 1.0]\n",
    );
    let video = data("openpose/sign-video/video.mp4");
    let o = deixis(&[
        "perceive",
        "--input",
        video.to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--log",
        "-",
        "--trial",
        "sign",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stream = o.stdout.clone();
    let parsed = deixis_core::log::read_log(&String::from_utf8(stream.clone()).unwrap()).unwrap();
    assert_eq!(parsed.frames.len(), 9);
    assert!(parsed.frames.iter().all(|f| f.people.len() == 1));
    let mut child = Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args(["select", "--log", "-", "--height-m", "1.75"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&stream).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let d: serde_json::Value = serde_json::from_str(stdout(&out).trim()).unwrap();
    assert_eq!((d["trial"].as_str(), d["frames"].as_u64()), (Some("sign"), Some(9)));
}

/// A stream without trials (60 s of a simulated user, a few pointing
/// gestures among other movement): one decision per pointing hold, with its
/// span; the tumbling windows on request.
#[test]
fn select_decides_per_hold_on_an_untrimmed_stream() {
    let dir = tempfile::tempdir().unwrap();
    let s = deixis_sim::protocol::untrimmed(1, 1).remove(0);
    let log = write(dir.path(), "stream.jsonl", &deixis_core::log::write_log(&s.log));
    let o = deixis(&["select", "--log", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = stdout(&o).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    // As the library decides it (the test of deixis-sim scores these).
    let (_, want) = deixis_sim::experiment::untrimmed_score(
        std::slice::from_ref(&s),
        deixis_core::engine::SelectOptions::default(),
        deixis_core::hold::HoldParams::default(),
    );
    assert_eq!(lines.len(), want[0].len());
    assert!(!lines.is_empty());
    for (l, d) in lines.iter().zip(&want[0]) {
        assert_eq!(l["trial"], d.trial.as_str());
        assert_eq!(l["window"].as_str(), d.window.as_deref());
        let [a, b] = d.span_s.unwrap();
        assert!((l["t_start"].as_f64().unwrap() - a).abs() < 1e-9 && (l["t_end"].as_f64().unwrap() - b).abs() < 1e-9);
    }
    // The pointing gestures at a window, each decided in its hold.
    let right = s
        .segments
        .iter()
        .filter(|g| g.pointing() && g.window.is_some())
        .filter(|g| {
            lines.iter().any(|l| {
                l["window"].as_str() == g.window.as_deref()
                    && l["t_start"].as_f64().unwrap() < g.t1
                    && l["t_end"].as_f64().unwrap() > g.t0
            })
        })
        .count();
    assert!(right >= 4, "{right} of the stream's 5 gestures at a window");
    let o = deixis(&["select", "--log", log.to_str().unwrap(), "--segment", "windows"]);
    assert!(o.status.success());
    assert_eq!(stdout(&o).lines().count(), 15, "60 s in 4-s windows");
    assert!(stdout(&o).starts_with(r#"{"trial":"window-1""#));
}

/// `simulate --pixels --write --write-frames`, then `perceive` on one of the
/// clip folders it left, with the clip's frame rate and the refiner the run
/// used: the people, the window boxes, the map points and the SLAM's camera
/// pose of every logged frame are the run's, number for number (README, "From pixels to
/// decision"). A folder given `--fps` is a clip, so its people are tracked
/// as the run tracks them; without `--fps` it is still photos.
#[test]
fn perceive_on_a_written_clip_gives_the_runs_log() {
    let dir = tempfile::tempdir().unwrap();
    let (w, f) = (dir.path().join("w"), dir.path().join("f"));
    let o = deixis(&[
        "simulate",
        "--pixels",
        "--protocol",
        "table2",
        "--every",
        "32",
        "--gesture-frames",
        "4",
        "--slide-frames",
        "24",
        "--methods",
        "fused-ray",
        "--write",
        w.to_str().unwrap(),
        "--write-frames",
        f.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let run = deixis_core::log::read_log(&std::fs::read_to_string(w.join("table2-gazebo.jsonl")).unwrap()).unwrap();
    let clips: Vec<PathBuf> = std::fs::read_dir(f.join("table2-gazebo"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(clips.len(), 1, "{clips:?}");
    // The clip folder's name starts with its first frame's number.
    let name = clips[0].file_name().unwrap().to_str().unwrap().to_string();
    let first: u32 = name[..6].parse().unwrap();
    let cam = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../examples/bebop2.yaml");
    let perceived = |extra: &[&str]| {
        let log = dir.path().join(format!("p{}.jsonl", extra.len()));
        let mut args = vec![
            "perceive",
            "--input",
            clips[0].to_str().unwrap(),
            "--camera",
            cam.to_str().unwrap(),
            "--refiner",
            "builtin",
            "--log",
            log.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = deixis(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        deixis_core::log::read_log(&std::fs::read_to_string(&log).unwrap()).unwrap()
    };
    let same = |p: &deixis_core::log::Log| -> (usize, usize) {
        let (mut compared, mut equal) = (0, 0);
        for r in &run.frames {
            let k = (r.t * 16.0).round() as i64 - i64::from(first);
            let q = p.frames.iter().find(|q| ((q.t * 16.0).round() as i64) == k).unwrap();
            compared += 1;
            let boxes = |b: &[deixis_core::log::WindowBox]| -> Vec<[f64; 4]> {
                b.iter().map(|b| [b.x1, b.y1, b.x2, b.y2]).collect()
            };
            if q.people == r.people
                && boxes(&q.windows) == boxes(&r.windows)
                && q.map_points == r.map_points
                && q.world_from_camera.is_some()
                && q.world_from_camera == r.world_from_camera
            {
                equal += 1;
            }
        }
        (compared, equal)
    };
    let (n, eq) = same(&perceived(&["--fps", "16"]));
    // Measured: the 12 gesture frames of the clip's 3 trials, every one equal.
    assert_eq!((n, eq), (12, 12));
    // As still photos, each frame detected afresh, the people differ in
    // every frame (measured), the boxes, map points and poses do not.
    let (n, eq) = same(&perceived(&["--fps", "16", "--no-tracking"]));
    assert_eq!((n, eq), (12, 0));
    // The calibration's T-pose frames, perceived and calibrated with the
    // header's torso and height, give the header's calibration.
    let (cal_log, cal) = (dir.path().join("tpose.jsonl"), dir.path().join("cal.json"));
    let o = deixis(&[
        "perceive",
        "--input",
        f.join("table2-gazebo-calibration").to_str().unwrap(),
        "--camera",
        cam.to_str().unwrap(),
        "--refiner",
        "builtin",
        "--fps",
        "16",
        "--log",
        cal_log.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let head: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(w.join("table2-gazebo.jsonl"))
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    let c = &head["calibration"];
    let (torso, height) = (c["torso_m"].to_string(), c["height_m"].to_string());
    let o = deixis(&[
        "calibrate",
        "--log",
        cal_log.to_str().unwrap(),
        "--distance-m",
        "3",
        "--torso-m",
        &torso,
        "--height-m",
        &height,
        "-o",
        cal.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let got: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&cal).unwrap()).unwrap();
    assert_eq!(&got, c);
}
