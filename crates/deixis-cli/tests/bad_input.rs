//! Bad input never crashes, nothing is half-written, and no file is
//! clobbered: each case of the careful tester's list (issue 16) ends with
//! exit 2 and a message naming the flag or field, its value and its bound,
//! and leaves nothing behind.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{deixis, stderr, write, HEADER};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs `args`, expecting exit 2 and `msg` in the error.
#[track_caller]
fn fails(args: &[&str], msg: &str) -> Output {
    let o = deixis(args);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    assert!(
        stderr(&o).contains(msg),
        "{args:?}: expected `{msg}` in:\n{}",
        stderr(&o)
    );
    o
}

/// The names in `dir`, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().to_string())
        .collect();
    v.sort();
    v
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The simulated Table 2 written into `dir/sim`: its log.
fn simulated_log(dir: &Path) -> PathBuf {
    let sim = dir.join("sim");
    assert!(deixis(&["simulate", "--protocol", "table2", "--write", s(&sim)])
        .status
        .success());
    sim.join("table2-gazebo.jsonl")
}

/// A log of three frames of trial `a`.
fn small_log(dir: &Path) -> PathBuf {
    write(
        dir,
        "log.jsonl",
        &format!(
            "{HEADER}\n{{\"trial\":\"a\",\"t\":0}}\n{{\"trial\":\"a\",\"t\":0.1}}\n{{\"trial\":\"a\",\"t\":0.2}}\n"
        ),
    )
}

#[test]
fn sizes_from_flags_are_bounded_before_allocating() {
    let d = tempfile::tempdir().unwrap();
    let log = small_log(d.path());
    fails(
        &["select", "--log", s(&log), "--smooth", "18446744073709551615"],
        "--smooth 18446744073709551615: must be 1 to 1000 frames",
    );
    fails(
        &["select", "--log", s(&log), "--smooth", "100000000"],
        "--smooth 100000000: must be 1 to 1000 frames",
    );
    fails(
        &["select", "--log", s(&log), "--smooth", "0"],
        "--smooth 0: must be 1 to 1000",
    );
    fails(&["simulate", "--smooth", "0"], "--smooth 0: must be 1 to 1000");
    for n in ["0", "100000"] {
        fails(&["simulate", "--pixels", "--jobs", n], "--jobs must be 1 to 256");
    }
    for k in ["99", "100001"] {
        fails(
            &["simulate", "--pixels", "--h264-kbps", k],
            &format!("--h264-kbps {k}: must be 100 to 100000"),
        );
    }
    fails(
        &["simulate", "--pixels", "--refiner", "/nonexistent/refiner.onnx"],
        "--refiner: cannot read /nonexistent/refiner.onnx",
    );
    fails(
        &["simulate", "--pixels", "--refiner", ""],
        "--refiner: an empty refiner",
    );
    fails(
        &["simulate", "--pixels", "--wrists", "openpose"],
        "unknown --wrists `openpose` (blazepose, movenet)",
    );
    fails(
        &["simulate", "--pixels", "--refiner", "off", "--wrists", "movenet"],
        "--wrists movenet goes with the refiner",
    );
    fails(
        &[
            "simulate",
            "--pixels",
            "--wrists",
            "movenet",
            "--models",
            "/nonexistent",
        ],
        "--wrists movenet: cannot read /nonexistent/movenet_thunder.onnx",
    );
    for e in ["1.5", "-0.1", "NaN", "inf"] {
        fails(
            &["simulate", "--pixels", "--exposure", e],
            &format!("--exposure {}: must be a number from 0 to 1", e.parse::<f64>().unwrap()),
        );
    }
    // A negative number is a value, refused by its range.
    fails(
        &["select", "--log", s(&log), "--window-s", "-1"],
        "--window-s -1: must be 0.05 to 3600 seconds",
    );
    let out = d.path().join("r");
    fails(
        &[
            "render",
            "--out",
            s(&out),
            "--slide-frames",
            "4294967295",
            "--hover-frames",
            "4294967295",
        ],
        "together 1 to 20000 frames",
    );
    fails(
        &[
            "render",
            "--out",
            s(&out),
            "--slide-frames",
            "0",
            "--hover-frames",
            "0",
            "--video",
        ],
        "together 1 to 20000 frames",
    );
    fails(
        &["render", "--out", s(&out), "--slide-m", "NaN"],
        "--slide-m NaN: must be a number from -100 to 100",
    );
    assert!(!out.exists());
    let cam = write(
        d.path(),
        "cam.yaml",
        "image_width: 64\nimage_height: 48\ncamera_matrix:\n  rows: 3\n  cols: 3\n  data: [50, 0, 32, 0, 50, 24, 0, 0, 1]\n",
    );
    for f in ["4000000000", "0"] {
        fails(
            &["slam", "--input", s(d.path()), "--camera", s(&cam), "--features", f],
            &format!("--features {f}: must be 100 to 20000"),
        );
    }
    fails(
        &["pose", "--input", s(d.path()), "--max-people", "0"],
        "--max-people 0: must be 1 to 100",
    );
    // The tiled look for far people: levels 0 to 3, in each command that
    // runs the pose stage.
    for cmd in ["pose", "perceive", "live"] {
        let src = if cmd == "live" { "--source" } else { "--input" };
        let out = d.path().join("never.jsonl");
        let mut args = vec![cmd, src, s(d.path()), "--camera", s(&cam), "--pose-tiles", "4"];
        if cmd == "perceive" {
            args.extend(["--log", s(&out)]);
        }
        fails(&args, "--pose-tiles 4: must be 0 to 3");
        assert!(!out.exists());
    }
    // The refiner of `perceive` and `live`: a file that is not there is
    // named before any frame is read, and nothing is written.
    for cmd in ["perceive", "live"] {
        let src = if cmd == "live" { "--source" } else { "--input" };
        let out = d.path().join("never.jsonl");
        let mut args = vec![
            cmd,
            src,
            s(d.path()),
            "--camera",
            s(&cam),
            "--refiner",
            "/nonexistent/r.onnx",
        ];
        if cmd == "perceive" {
            args.extend(["--log", s(&out)]);
        }
        fails(&args, "cannot read /nonexistent/r.onnx");
        assert!(!out.exists());
        // MoveNet's wrists go with the refiner, and a name not known is
        // refused, before any frame is read.
        let mut base = vec![cmd, src, s(d.path()), "--camera", s(&cam)];
        if cmd == "perceive" {
            base.extend(["--log", s(&out)]);
        }
        let with = |extra: &[&'static str]| [base.clone(), extra.to_vec()].concat();
        fails(
            &with(&["--wrists", "movenet"]),
            "--wrists movenet goes with the refiner",
        );
        fails(
            &with(&["--wrists", "openpose"]),
            "unknown --wrists `openpose` (blazepose, movenet)",
        );
        fails(
            &with(&[
                "--refiner",
                "builtin",
                "--wrists",
                "movenet",
                "--models",
                "/nonexistent",
            ]),
            "--wrists movenet: cannot read /nonexistent/movenet_thunder.onnx",
        );
        assert!(!out.exists());
    }
    fails(
        &["detect", "--input", s(d.path()), "--min-score", "NaN"],
        "--min-score NaN: must be a number from 0 to 1",
    );
    for n in ["0", "5"] {
        fails(
            &["detect", "--input", s(d.path()), "--tiles", n],
            &format!("--tiles {n}: from 1 (the whole image only) to 4"),
        );
    }
    for n in ["0", "100", "4096"] {
        fails(
            &["detect", "--input", s(d.path()), "--input-side", n],
            &format!("input side {n}: expected a multiple of 32 from 32 to 2048"),
        );
    }
    fails(
        &["slam", "--input", s(d.path()), "--camera", s(&cam), "--fps", "1e-320"],
        "--fps 0.00000",
    );
}

#[test]
fn a_camera_too_big_to_draw_is_an_error_not_a_crash() {
    let d = tempfile::tempdir().unwrap();
    let big = HEADER.replace("\"width\":856,\"height\":480", "\"width\":100000,\"height\":100000");
    let log = write(d.path(), "big.jsonl", &format!("{big}\n{{\"trial\":\"a\",\"t\":0}}\n"));
    let png = d.path().join("out.png");
    fails(
        &["draw", "--log", s(&log), "-o", s(&png)],
        "the camera is 100000x100000 px; a drawing is 1 to 8192 px a side",
    );
    assert_eq!(listing(d.path()), ["big.jsonl"]);
}

#[test]
fn outputs_onto_a_fifo_a_symlink_or_a_folder_clobber_nothing() {
    use std::os::unix::fs::FileTypeExt;
    let d = tempfile::tempdir().unwrap();
    // Draw's input: a simulated log.
    let log = simulated_log(d.path());
    // A folder as -o: refused, nothing left beside it.
    let folder = d.path().join("folder");
    std::fs::create_dir(&folder).unwrap();
    fails(
        &["draw", "--log", s(&log), "--trial", "exp3-p2-w3", "-o", s(&folder)],
        "it is a folder",
    );
    assert_eq!(listing(d.path()), ["folder", "sim"]);
    assert!(listing(&folder).is_empty());
    // A missing folder is named.
    fails(
        &[
            "draw",
            "--log",
            s(&log),
            "--trial",
            "exp3-p2-w3",
            "-o",
            s(&d.path().join("nope/t.png")),
        ],
        "the folder",
    );
    // A symlink: its target is written, the link stays.
    let real = d.path().join("real.png");
    std::fs::write(&real, "old").unwrap();
    let link = d.path().join("link.png");
    std::os::unix::fs::symlink(&real, &link).unwrap();
    let o = deixis(&["draw", "--log", s(&log), "--trial", "exp3-p2-w3", "-o", s(&link)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert_eq!(&std::fs::read(&real).unwrap()[1..4], b"PNG");
    // A FIFO: written straight into, still a FIFO.
    let fifo = d.path().join("pipe");
    assert!(Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    let reader = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::read(fifo).unwrap())
    };
    let o = deixis(&["draw", "--log", s(&log), "--trial", "exp3-p2-w3", "-o", s(&fifo)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(&reader.join().unwrap()[1..4], b"PNG");
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    assert_eq!(listing(d.path()), ["folder", "link.png", "pipe", "real.png", "sim"]);
    // calibrate onto a folder: refused before anything is written.
    fails(
        &[
            "calibrate",
            "--log",
            s(&log),
            "--distance-m",
            "3",
            "--torso-m",
            "0.5",
            "--height-m",
            "1.7",
            "-o",
            s(&folder),
        ],
        "",
    );
    assert!(listing(&folder).is_empty());
}

#[test]
fn simulate_write_is_all_or_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    std::fs::create_dir(&out).unwrap();
    // A later file cannot be written: a folder stands at its path.
    std::fs::create_dir(out.join("table3-truth.jsonl")).unwrap();
    fails(&["simulate", "--write", s(&out)], "it is a folder");
    assert_eq!(listing(&out), ["table3-truth.jsonl"]);
    // Into a new folder: made, filled, and gone again on failure.
    let fresh = d.path().join("fresh/deeper");
    std::fs::create_dir_all(d.path().join("fresh")).unwrap();
    let o = deixis(&["simulate", "--protocol", "table2", "--write", s(&fresh)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        listing(&fresh),
        [
            "table2-decisions-fused-ray.jsonl",
            "table2-decisions-paper-2d.jsonl",
            "table2-decisions-paper-3d.jsonl",
            "table2-gazebo.jsonl",
            "table2-truth.jsonl"
        ]
    );
}

/// SIGINT in the middle of a render: exit 130, its temporary files and the
/// folders it made are gone, no broken video under its final name.
#[test]
fn an_interrupted_render_leaves_nothing() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("flight");
    let child = Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args([
            "render",
            "--out",
            s(&out),
            "--slide-frames",
            "3000",
            "--hover-frames",
            "0",
            "--video",
        ])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until frames are being written (the images folder exists).
    let t0 = std::time::Instant::now();
    while !out.join("images").exists() && t0.elapsed().as_secs() < 60 {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    std::thread::sleep(std::time::Duration::from_millis(800));
    assert!(Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(stderr(&o).contains("interrupted"), "{}", stderr(&o));
    assert!(listing(d.path()).is_empty(), "{:?}", listing(d.path()));
}

#[test]
fn a_failing_frame_fails_the_run_and_leaves_no_per_frame_files() {
    let d = tempfile::tempdir().unwrap();
    let imgs = d.path().join("imgs");
    std::fs::create_dir(&imgs).unwrap();
    image::RgbImage::from_pixel(64, 48, image::Rgb([90, 120, 150]))
        .save(imgs.join("a.png"))
        .unwrap();
    std::fs::write(imgs.join("b.png"), b"not a png at all").unwrap();
    let json = d.path().join("json");
    fails(
        &["pose", "--input", s(&imgs), "--openpose-dir", s(&json)],
        "no file was written",
    );
    assert!(!json.exists());
}

#[test]
fn readers_skip_a_bom_and_name_the_line_of_bad_utf8() {
    let d = tempfile::tempdir().unwrap();
    let log = write(
        d.path(),
        "bom.jsonl",
        &format!("\u{feff}{HEADER}\n{{\"trial\":\"a\",\"t\":0}}\n"),
    );
    let o = deixis(&["select", "--log", s(&log), "--method", "paper-2d"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let mut bytes = format!("{HEADER}\n{{\"trial\":\"a\",\"t\":0}}\n").into_bytes();
    bytes.extend_from_slice(b"{\"trial\":\"a\xff\",\"t\":1}\n");
    let bad = d.path().join("bad.jsonl");
    std::fs::write(&bad, bytes).unwrap();
    fails(&["select", "--log", s(&bad)], "line 3, byte 12: not valid UTF-8 text");
    // The same on standard input.
    let mut child = Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args(["select", "--log", "-"])
        .stdin(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    {
        use std::io::Write;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(&std::fs::read(&bad).unwrap()).unwrap();
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("standard input: line 3"), "{}", stderr(&o));
}

#[test]
fn a_non_onnx_detector_model_says_so() {
    let d = tempfile::tempdir().unwrap();
    let m = write(d.path(), "model.bin", "this is no model");
    fails(
        &["detect", "--input", s(d.path()), "--detector-model", s(&m)],
        "not an ONNX model",
    );
}

#[test]
fn values_out_of_range_are_refused_wherever_they_enter() {
    let d = tempfile::tempdir().unwrap();
    let log = small_log(d.path());
    // A calibration file: the same ranges as calibrate's flags.
    let kp = vec!["0"; 75].join(",");
    for (field, v) in [("height_m", "1e300"), ("torso_m", "100")] {
        let (mut h, mut t) = ("1.7", "0.5");
        if field == "height_m" {
            h = v;
        } else {
            t = v;
        }
        let cal = write(
            d.path(),
            "cal.json",
            &format!("{{\"distance_m\":3,\"torso_m\":{t},\"height_m\":{h},\"pose_keypoints_2d\":[{kp}]}}"),
        );
        fails(
            &["select", "--log", s(&log), "--calibration", s(&cal)],
            &format!("{field}`: expected"),
        );
    }
    // A scenario's noise.
    let sc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/scenario.toml")).unwrap();
    let seven = write(
        d.path(),
        "s7.toml",
        &sc.replace("bystander_prob = 0.3", "bystander_prob = 7"),
    );
    fails(
        &["simulate", "--scenario", s(&seven)],
        "noise.bystander_prob = 7: a probability must be 0 to 1",
    );
    let neg = write(
        d.path(),
        "sn.toml",
        &sc.replace("keypoint_sigma_px = 2.5", "keypoint_sigma_px = -1"),
    );
    fails(
        &["simulate", "--scenario", s(&neg)],
        "noise.keypoint_sigma_px = -1: must be 0 to 1000",
    );
    // A name that would reach outside the --write folder.
    let out = d.path().join("out");
    for (from, to) in [
        ("name = \"station-7\"", "name = \"../escape\""),
        ("name = \"alice\"", "name = \"a/b\""),
    ] {
        let bad = write(d.path(), "sname.toml", &sc.replace(from, to));
        fails(
            &["simulate", "--scenario", s(&bad), "--write", s(&out)],
            "letters, digits, `.`, `_` or `-`, not starting with `.` (it names files)",
        );
        assert!(!out.exists());
    }
    assert!(!d.path().join("escape-truth.jsonl").exists());
    // Time beyond what a clock resolves.
    let far = write(d.path(), "far.jsonl", &format!("{HEADER}\n{{\"t\":1e20}}\n"));
    fails(
        &["select", "--log", s(&far)],
        "line 2: field `t`: expected seconds within",
    );
    // detect --eval: labels that are not normalised, as import yolo says.
    let ev = d.path().join("eval");
    std::fs::create_dir_all(ev.join("images")).unwrap();
    std::fs::create_dir_all(ev.join("labels")).unwrap();
    image::RgbImage::from_pixel(64, 48, image::Rgb([90, 120, 150]))
        .save(ev.join("images/a.png"))
        .unwrap();
    write(&ev.join("labels"), "a.txt", "0 32 24 10 10\n");
    fails(&["detect", "--eval", s(&ev)], "coordinates must be normalised");
}

#[test]
fn a_trial_split_across_the_log_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    let log = write(
        d.path(),
        "aba.jsonl",
        &format!(
            "{HEADER}\n{{\"trial\":\"A\",\"t\":0}}\n{{\"trial\":\"B\",\"t\":0.1}}\n{{\"trial\":\"A\",\"t\":0.2}}\n"
        ),
    );
    fails(
        &["select", "--log", s(&log)],
        "line 4: field `trial`: trial `A` comes back after other frames (it ended at line 2)",
    );
}

#[test]
fn eval_refuses_a_trial_twice_in_the_truth() {
    let d = tempfile::tempdir().unwrap();
    let truth = write(
        d.path(),
        "t.jsonl",
        "{\"trial\":\"a\",\"window\":\"w1\"}\n{\"trial\":\"a\",\"window\":\"w1\"}\n",
    );
    let dec = write(d.path(), "d.jsonl", "{\"trial\":\"a\",\"window\":\"w1\"}\n");
    fails(
        &["eval", "--decisions", s(&dec), "--truth", s(&truth)],
        "trial `a` is in the truth twice (entries 1 and 2)",
    );
}

#[test]
fn ate_refuses_coordinates_it_cannot_square() {
    let d = tempfile::tempdir().unwrap();
    let ok = write(d.path(), "a.tum", "0 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 1 0 0 0 0 1\n");
    let huge = write(
        d.path(),
        "b.tum",
        "0 1e200 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 2 1 0 0 0 0 1\n",
    );
    fails(&["ate", "--estimate", s(&huge), "--truth", s(&ok)], "line 1: field `");
    let o = fails(
        &["ate", "--estimate", s(&huge), "--truth", s(&ok)],
        "expected a position within",
    );
    assert!(!String::from_utf8_lossy(&o.stdout).contains("NaN"));
}

/// A log read from a file gives what the same log on standard input gives
/// (the file is streamed the same way).
#[test]
fn select_on_a_file_and_on_stdin_agree() {
    let d = tempfile::tempdir().unwrap();
    let log = simulated_log(d.path());
    let file = deixis(&["select", "--log", s(&log)]);
    assert!(file.status.success());
    let piped = Command::new(env!("CARGO_BIN_EXE_deixis"))
        .args(["select", "--log", "-"])
        .stdin(std::fs::File::open(&log).unwrap())
        .output()
        .unwrap();
    assert!(piped.status.success());
    assert_eq!(file.stdout, piped.stdout);
    assert_eq!(String::from_utf8_lossy(&file.stdout).lines().count(), 104);
}
