//! The rigged body: loading the MakeHuman files, shaping, fitting outfits,
//! posing by forward kinematics and skinning, and rendering it in the
//! protocol's scene.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::Camera;
use deixis_core::skeleton::joint;
use deixis_sim::body::{default_dir, ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{dot, norm, sub, unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;
use std::sync::OnceLock;

fn assets() -> &'static BodyAssets {
    static A: OnceLock<BodyAssets> = OnceLock::new();
    A.get_or_init(|| BodyAssets::load(&default_dir()).unwrap())
}

#[test]
fn assets_load_with_every_outfit_shoe_and_hair() {
    let a = assets();
    assert_eq!(a.outfits.len(), 4);
    assert_eq!(a.shoes.len(), 2);
    assert_eq!(a.hair.len(), 2);
    let names: Vec<&str> = a.outfits.iter().map(|p| p.name.as_str()).collect();
    assert!(names.contains(&"male_worksuit01"), "{names:?}");
}

#[test]
fn the_body_has_its_stature_and_the_arm_points_where_asked() {
    let a = assets();
    for (seed, h) in [(1u64, 1.58), (2, 1.75), (3, 1.86)] {
        let look = Look::seeded(a, seed);
        let body = Body::new(a, &look, h).unwrap();
        let dir = unit([0.4, 0.9, 0.3]);
        let arms = ArmsPose {
            right: (dir, dir),
            left: body.rest_arms().left,
        };
        let p = body.pose(&arms, [1.0, 5.0], 0.0);
        // Stature: the soles at 0, the top of the head at h (the hair and
        // the outfit stand a little proud of the skin).
        let top = p.verts.iter().map(|v| v[2]).fold(f64::MIN, f64::max);
        let bottom = p.verts.iter().map(|v| v[2]).fold(f64::MAX, f64::min);
        assert!(bottom > -0.03 && bottom < 0.02, "soles at {bottom}");
        assert!((top - h).abs() < 0.06, "top {top} for {h}");
        // The straight arm: shoulder → elbow → wrist along `dir`.
        let j = &p.joints;
        for (a_, b_) in [(joint::R_SHOULDER, joint::R_ELBOW), (joint::R_ELBOW, joint::R_WRIST)] {
            let d = unit(sub(j[b_], j[a_]));
            assert!(dot(d, dir) > 0.999_999, "segment {a_}->{b_}: {d:?}");
        }
        // The rig's proportions (MakeHuman's joints): upper arm (humeral
        // head to elbow) 0.14-0.15 of the stature, shoulders 0.20 apart.
        let upper = norm(sub(j[joint::R_ELBOW], j[joint::R_SHOULDER])) / h;
        let width = norm(sub(j[joint::L_SHOULDER], j[joint::R_SHOULDER])) / h;
        assert!((0.13..0.17).contains(&upper), "upper arm {upper}");
        assert!((0.18..0.23).contains(&width), "shoulders {width}");
        // Facing +y: the right shoulder on +x, the nose in front.
        assert!(j[joint::R_SHOULDER][0] > j[joint::L_SHOULDER][0]);
        assert!(j[joint::NOSE][1] > j[joint::NECK][1]);
    }
}

#[test]
fn turning_the_body_turns_joints_and_mesh_together() {
    let a = assets();
    let body = Body::new(a, &Look::seeded(a, 4), 1.7).unwrap();
    let arms = body.rest_arms();
    let p0 = body.pose(&arms, [0.0, 0.0], 0.0);
    let p1 = body.pose(&arms, [2.0, 3.0], std::f64::consts::PI);
    for (u, v) in p0.verts.iter().zip(&p1.verts).step_by(97) {
        assert!((v[0] - (2.0 - u[0])).abs() < 1e-9 && (v[1] - (3.0 - u[1])).abs() < 1e-9);
    }
    // The rest pose is reproduced exactly when asked for it.
    assert_eq!(body.pose(&arms, [0.0, 0.0], 0.0), p0);
}

#[test]
fn a_malformed_target_names_its_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let src = default_dir();
    // A copy of the folder with one broken target file.
    fn copy(from: &std::path::Path, to: &std::path::Path) {
        std::fs::create_dir_all(to).unwrap();
        for e in std::fs::read_dir(from).unwrap() {
            let e = e.unwrap();
            let t = to.join(e.file_name());
            if e.path().is_dir() {
                copy(&e.path(), &t);
            } else {
                std::fs::copy(e.path(), &t).unwrap();
            }
        }
    }
    copy(&src, dir.path());
    let t = dir
        .path()
        .join("makehuman/targets/macrodetails/asian-male-young.target");
    let mut text = std::fs::read_to_string(&t).unwrap();
    text.push_str("12 0.1 oops 0.3\n");
    let n = text.lines().count();
    std::fs::write(&t, text).unwrap();
    let e = BodyAssets::load(dir.path()).unwrap_err().to_string();
    assert!(
        e.contains("asian-male-young.target") && e.contains(&format!("line {n}")),
        "{e}"
    );
    std::fs::write(
        &t,
        std::fs::read_to_string(src.join("makehuman/targets/macrodetails/asian-male-young.target")).unwrap(),
    )
    .unwrap();
    // A skeleton whose root has a parent below it: a cycle, refused.
    let sk = dir.path().join("makehuman/rigs/default.mhskel");
    let mut j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&sk).unwrap()).unwrap();
    j["bones"]["root"]["parent"] = "spine05".into();
    std::fs::write(&sk, j.to_string()).unwrap();
    let e = BodyAssets::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("cycle"), "{e}");
    std::fs::remove_file(dir.path().join("makehuman/rigs/default.mhskel")).unwrap();
    let e = BodyAssets::load(dir.path()).unwrap_err().to_string();
    assert!(e.contains("cannot read") && e.contains("default.mhskel"), "{e}");
}

#[test]
fn rendering_shows_the_person_over_the_facade_and_is_deterministic() {
    let a = assets();
    let body = Body::new(a, &Look::seeded(a, 5), 1.75).unwrap();
    let b = Building::default();
    let f = Facade::new(&b, 3);
    let cam = UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.0, 0.0, 2.5],
        yaw_rad: 0.0,
        pitch_rad: 8f64.to_radians(),
    };
    let dir = unit([0.3, 1.0, 0.2]);
    let arms = ArmsPose {
        right: (dir, dir),
        left: body.rest_arms().left,
    };
    let posed = body.pose(&arms, [0.0, 4.0], 0.0);
    let with = render(&f, &cam, &[(&body, &posed)], 0.0, 1);
    let without = render(&f, &cam, &[], 0.0, 1);
    assert_eq!(with, render(&f, &cam, &[(&body, &posed)], 0.0, 1));
    let px = |img: &deixis_sim::pixels::Frame, p: [f64; 3]| {
        let (uv, _) = cam.project(p).unwrap();
        let i = (uv[1].round() as usize * img.width + uv[0].round() as usize) * 3;
        [img.rgb[i], img.rgb[i + 1], img.rgb[i + 2]]
    };
    // The middle of the back (between shoulders and hips) shows the person.
    let j = &posed.joints;
    let mid = [
        0.5 * (j[joint::NECK][0] + j[joint::MID_HIP][0]),
        0.5 * (j[joint::NECK][1] + j[joint::MID_HIP][1]),
        0.5 * (j[joint::NECK][2] + j[joint::MID_HIP][2]),
    ];
    assert_ne!(px(&with, mid), px(&without, mid));
    // Far from the person the two frames are the same.
    let n_diff = with.rgb.iter().zip(&without.rgb).filter(|(x, y)| x != y).count() / 3;
    let share = n_diff as f64 / (with.width * with.height) as f64;
    assert!(share > 0.01 && share < 0.12, "person covers {share}");
    // Glass at a window's centre is darker than the wall beside it.
    let w = &b.windows()[0];
    let c = w.centre(b.distance_m);
    let grey = |p: [u8; 3]| p.iter().map(|&x| f64::from(x)).sum::<f64>() / 3.0;
    let wall = [w.x1 + 0.6, b.distance_m, c[2]];
    assert!(grey(px(&without, c)) + 20.0 < grey(px(&without, wall)) || grey(px(&without, c)) > 200.0);
}

/// The body's depth at a pixel tells a visible joint from a hidden one: seen
/// from behind at head height, a hand pointing straight ahead is behind the
/// head; the same hand held out sideways is in sight, at its own depth.
#[test]
fn body_depth_tells_a_hidden_wrist_from_a_visible_one() {
    let a = assets();
    let body = Body::new(a, &Look::seeded(a, 2), 1.75).unwrap();
    let posed_with = |dir: [f64; 3]| {
        let arms = ArmsPose {
            right: (dir, dir),
            left: body.rest_arms().left,
        };
        body.pose(&arms, [0.0, 4.0], 0.0)
    };
    // Straight ahead, along the camera's axis through the shoulder.
    let ahead = posed_with([0.0, 1.0, 0.0]);
    let s = ahead.joints[joint::R_SHOULDER];
    let cam = UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [s[0], 0.5, s[2]],
        yaw_rad: 0.0,
        pitch_rad: 0.0,
    };
    let depth_of = |posed: &deixis_sim::body::Posed, j: usize| {
        let c = cam.to_camera(posed.joints[j]);
        let (uv, _) = cam.project(posed.joints[j]).unwrap();
        (c[2], deixis_sim::pixels::body_depth(&cam, &body, posed, uv[0], uv[1]))
    };
    let (z, front) = depth_of(&ahead, joint::R_WRIST);
    let front = front.unwrap();
    assert!(front < z - 0.3, "the wrist at {z} m, the body in front at {front} m");
    let sideways = posed_with([1.0, 0.0, 0.0]);
    let (z, front) = depth_of(&sideways, joint::R_WRIST);
    let front = front.unwrap();
    assert!(
        (z - front) > 0.0 && (z - front) < 0.06,
        "the wrist at {z} m, its skin at {front} m"
    );
    // Off the body: nothing.
    assert_eq!(deixis_sim::pixels::body_depth(&cam, &body, &sideways, 2.0, 2.0), None);
}

/// The open shutter: the mean of the renders along it, then the noise.
/// One render exposed with noise is the render with that noise; a still
/// scene's renders average to themselves; an arm swept across the shutter
/// leaves a trail of the in-between, and the rest of the frame is as still.
#[test]
fn an_exposure_averages_its_renders_then_adds_the_noise() {
    use deixis_sim::pixels::expose;
    let a = assets();
    let body = Body::new(a, &Look::seeded(a, 2), 1.75).unwrap();
    let b = Building::default();
    let f = Facade::new(&b, 3);
    let cam = UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [0.0, 0.0, 1.6],
        yaw_rad: 0.0,
        pitch_rad: 0.0,
    };
    let posed_at = |t: f64| {
        let d = unit([(1.2 * t).cos(), 0.0, (1.2 * t).sin()]);
        let arms = ArmsPose {
            right: (d, d),
            left: body.rest_arms().left,
        };
        body.pose(&arms, [0.0, 4.0], std::f64::consts::PI)
    };
    let clean: Vec<_> = (0..5)
        .map(|k| render(&f, &cam, &[(&body, &posed_at(0.2 * f64::from(k)))], 0.0, 1))
        .collect();
    // One frame: render's own noise, pixel for pixel.
    assert_eq!(
        expose(&clean[..1], 3.0, 9),
        Some(render(&f, &cam, &[(&body, &posed_at(0.0))], 3.0, 9))
    );
    assert_eq!(expose(&clean[..1], 0.0, 9).as_ref(), Some(&clean[0]));
    // Still renders average to themselves.
    assert_eq!(expose(&vec![clean[2].clone(); 5], 0.0, 9).as_ref(), Some(&clean[2]));
    // The swept arm: each channel the rounded mean of the five.
    let blur = expose(&clean, 0.0, 9).unwrap();
    let mut trail = 0;
    for (i, &v) in blur.rgb.iter().enumerate() {
        let s: u32 = clean.iter().map(|c| u32::from(c.rgb[i])).sum();
        assert_eq!(v, (f64::from(s) / 5.0).round() as u8, "channel {i}");
        trail += usize::from(clean.iter().any(|c| c.rgb[i] != clean[0].rgb[i]));
    }
    // The trail is the arm's sweep through 0.8 rad: 0.93% of the frame's
    // channels measured, more than the arm moved between two renders.
    const TRAIL: f64 = 0.0093;
    let share = trail as f64 / blur.rgb.len() as f64;
    let step = clean[0].rgb.iter().zip(&clean[1].rgb).filter(|(x, y)| x != y).count() as f64 / blur.rgb.len() as f64;
    assert!(
        (share - TRAIL).abs() < 0.0005 && share > 2.0 * step,
        "trail {share}, one step {step}"
    );
    // Nothing to expose, or renders of two sizes: none.
    assert_eq!(expose(&[], 1.0, 1), None);
    let mut small = clean[0].clone();
    small.width -= 1;
    small.rgb.truncate(small.width * small.height * 3);
    assert_eq!(expose(&[clean[0].clone(), small], 0.0, 1), None);
}
