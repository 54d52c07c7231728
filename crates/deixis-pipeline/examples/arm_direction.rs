//! Which evidence gives the pointing direction best, from pixels: rendered
//! people pointing at a facade 10-25 m ahead, seen from 2-5 m behind (the
//! paper's real-world runs), through BlazePose. Per trial, the error of the
//! arm's direction in the camera frame from (a) the 2D shoulder→wrist line
//! with the wrist's depth from the true arm length (what `fused-ray` does,
//! here with a perfect calibration and the true shoulder depth), (b) the
//! landmark model's metric world landmarks, shoulder→wrist and
//! shoulder→index fingertip, (c) its per-landmark relative depth `z`; and
//! the 2D direction error of shoulder→wrist in the image. Also the ray
//! through the hand (the midpoint of the index and pinky landmarks) at
//! [`HAND_REACHES`] of the true arm length, and the shoulder width over the
//! torso of the skeleton against the rig's (the slope of one on the other).
//!
//! `cargo run --release -p deixis-pipeline --example arm_direction -- [TRIALS] [SEED] [full|heavy]`
//! (heavy by default); with `ARM_BIAS=1` it also prints, per trial, where
//! BlazePose puts the pointing arm's joints against the rig's (px and in
//! torso lengths), and the median offset of the shoulder along the torso.
//!
//! With `ARM_VARIED=1` the pointing arm is the right or the left one, the
//! user turns up to ±20° from the building (both drawn per trial) and the
//! building has up to five floors, so that the people cover what Table 3
//! renders; `ARM_WIDE=1` (varied) also puts the user 2-8 m ahead and up to
//! 0.6 of that to the side, the drone 1.5-3.5 m up, and half the people
//! pointing in a direction across Table 2's span rather than at a window; the test-time views are skipped. `ARM_DUMP=FILE` (varied)
//! writes one CSV row a person found: the BODY_25 joints 0-8 and 15-18 as
//! the pose stage gives them (x, y, c; NaN where missing), the rig's joints
//! 1-8 projected, the pointing arm's true shoulder, elbow and wrist in
//! the camera frame, and BlazePose's wrist and hand landmarks 15-22 (x, y,
//! visibility). `ARM_FRAMES=DIR` writes each frame a person was
//! found in as DIR/NNNNN.png and a row of DIR/frames.csv (the landmark
//! region, the rig's joints 1-8 projected, the refined or BlazePose BODY_25
//! joints 1-8, BlazePose's landmarks 11-16, the pointing shoulder and wrist
//! in the camera frame, the intrinsics), for another pose model to be scored
//! on the same people. `ARM_FIT=FILE` (varied) fits the arm correction of
//! `deixis_core::arm_fit` on the people found and writes it as the shipped
//! file's content (`crates/deixis-core/data/arm_fit.json` is
//! `ARM_FIT=... arm_direction 700 7`). Every run also reports the direction
//! with the shipped fit applied to BlazePose's skeleton. With
//! `ARM_REFINER=1` the built-in upper-body refiner places its joints
//! (`deixis_vision::refine::APPLIED_JOINTS`) on every skeleton first, as
//! `simulate --pixels` does, so that what is measured (the wrist reach, the
//! shoulders' width) is measured in the refined keypoints' definition.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::Camera;
use deixis_sim::body::{default_dir, ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{dot, norm, sub, unit, UavCamera, V3};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::render::value_hash;
use deixis_sim::scene::Building;
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions};

fn angle(a: V3, b: V3) -> f64 {
    dot(unit(a), unit(b)).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The joint at length `l` from `root` along the camera ray `ray` (z = 1),
/// the farther root (the closest approach when the ray passes too far), as
/// the vector root → joint.
fn along_ray(ray: V3, root: V3, l: f64) -> V3 {
    let (aa, bb, cc) = (dot(ray, ray), -2.0 * dot(ray, root), dot(root, root) - l * l);
    let disc = bb * bb - 4.0 * aa * cc;
    let z = if disc >= 0.0 {
        (-bb + disc.sqrt()) / (2.0 * aa)
    } else {
        -bb / (2.0 * aa)
    };
    sub([ray[0] * z, ray[1] * z, z], root)
}

/// The ridge penalty of the arm fit (chosen on seed 7's people, leaving one
/// outfit out at a time, among 0.01, 0.1, 1 and 10).
const ARM_FIT_LAMBDA: f64 = 0.1;

/// BlazePose's wrist and hand landmarks a dump row carries (15-22: the
/// wrists, pinkies, index fingers and thumbs, left before right).
const HAND_LANDMARKS: [usize; 8] = [15, 16, 17, 18, 19, 20, 21, 22];

/// The hand's distance from the shoulder tried, over the arm's (shoulder to
/// wrist): the hand's far point is the midpoint of the index and pinky
/// landmarks, about a palm beyond the wrist.
const HAND_REACHES: [f64; 3] = [1.15, 1.2, 1.25];

/// The BODY_25 joints a dump row carries.
const DUMP_JOINTS: [usize; 13] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 15, 16, 17, 18];

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let trials: u64 = a.get(1).map_or(40, |s| s.parse().unwrap());
    let seed: u64 = a.get(2).map_or(1, |s| s.parse().unwrap());
    let model: LandmarkModel = a.get(3).map_or(LandmarkModel::Heavy, |s| s.parse().unwrap());
    let assets = BodyAssets::load(&default_dir()).unwrap();
    let mut pose = PoseEstimator::load_tract(
        &default_model_dir(),
        PoseOptions {
            tracking: false,
            model,
            ..PoseOptions::default()
        },
    )
    .unwrap();
    // ARM_ENSEMBLE=1: the other landmark model too, on the same frame, for
    // the direction from the two models' shoulder and wrist averaged.
    let mut other = std::env::var_os("ARM_ENSEMBLE").map(|_| {
        PoseEstimator::load_tract(
            &default_model_dir(),
            PoseOptions {
                tracking: false,
                model: match model {
                    LandmarkModel::Heavy => LandmarkModel::Full,
                    LandmarkModel::Full => LandmarkModel::Heavy,
                },
                ..PoseOptions::default()
            },
        )
        .unwrap()
    });
    let (mut e_other, mut e_mean) = (vec![], vec![]);
    let frames_dir = std::env::var_os("ARM_FRAMES").map(std::path::PathBuf::from);
    if let Some(d) = &frames_dir {
        std::fs::create_dir_all(d).unwrap();
    }
    let mut frames_csv = String::from(
        "trial,right,roi_cx,roi_cy,roi_size,roi_rot,\
         r1x,r1y,r2x,r2y,r3x,r3y,r4x,r4y,r5x,r5y,r6x,r6y,r7x,r7y,r8x,r8y,\
         b1x,b1y,b1c,b2x,b2y,b2c,b3x,b3y,b3c,b4x,b4y,b4c,b5x,b5y,b5c,b6x,b6y,b6c,b7x,b7y,b7c,b8x,b8y,b8c,\
         m11x,m11y,m11v,m12x,m12y,m12v,m13x,m13y,m13v,m14x,m14y,m14v,m15x,m15y,m15v,m16x,m16y,m16v,\
         sX,sY,sZ,wX,wY,wZ,fx,fy,cx,cy\n",
    );
    let mut refiner = std::env::var_os("ARM_REFINER")
        .map(|_| deixis_vision::refine::Refiner::open(&deixis_vision::refine::RefinerModel::Builtin).unwrap());
    // The keypoint definition the skeletons below are in.
    let keypoints = match refiner {
        Some(_) => deixis_vision::refine::keypoints(model),
        None => model.keypoints(),
    };
    let k = Camera::BEBOP2;
    let (mut e2d, mut elen, mut ewl, mut ewi, mut ez, mut found) = (vec![], vec![], vec![], vec![], vec![], 0);
    let (mut eel, mut emix) = (vec![], vec![]);
    // (a6) the hand as the ray's far point, at HAND_REACHES of the arm; and
    // the shoulder width over the torso, the rig's against the pose stage's.
    let mut ehand: Vec<Vec<f64>> = vec![vec![]; HAND_REACHES.len()];
    let mut ehand_mix: Vec<Vec<f64>> = vec![vec![]; HAND_REACHES.len()];
    let mut widths: Vec<(f64, f64)> = vec![];
    let (mut esh, mut emir, mut epair, mut ejit, mut ejit1) = (vec![], vec![], vec![], vec![], vec![]);
    let mut drop_s = vec![];
    // The wrist on a foreshortened arm: (foreshortening as the image shows
    // it, how far BlazePose's wrist falls short of the rig's along its own
    // shoulder → wrist line, torso lengths), for `keypoints.wrist_reach`.
    let mut reach_pts: Vec<(f64, f64)> = vec![];
    // The same arms' wrist across the line (torso lengths, + where the
    // rig's wrist lies on the neck's side of BlazePose's line).
    let mut lift_pts: Vec<(f64, f64)> = vec![];
    // The shoulders' width: how far beyond BlazePose's pointing shoulder the
    // rig's lies along BlazePose's shoulder line (from the shoulders'
    // midpoint), as a share of the half-line, for `keypoints.shoulder_out`.
    let mut out_share: Vec<f64> = vec![];
    let fit_out = std::env::var_os("ARM_FIT");
    let wide = std::env::var_os("ARM_WIDE").is_some();
    let varied =
        wide || std::env::var_os("ARM_VARIED").is_some() || std::env::var_os("ARM_DUMP").is_some() || fit_out.is_some();
    let shipped =
        deixis_core::arm_fit::ArmFit::builtin(LandmarkModel::Heavy.keypoints().estimator.as_deref().unwrap_or(""));
    let (mut fit_x, mut fit_y, mut efit, mut arm_scale) = (vec![], vec![], vec![], vec![]);
    // Both files are written whole at the end (beside their names, then
    // renamed over them), and refused before the run if they are not
    // regular files.
    for f in [&fit_out, &std::env::var_os("ARM_DUMP")].into_iter().flatten() {
        deixis_sim::check_replaceable(std::path::Path::new(f)).unwrap();
    }
    let mut dump = std::env::var_os("ARM_DUMP").map(|f| {
        let mut h = vec![
            "trial".to_string(),
            "right".into(),
            "outfit".into(),
            "back".into(),
            "dist".into(),
        ];
        for j in DUMP_JOINTS {
            h.extend([format!("x{j}"), format!("y{j}"), format!("c{j}")]);
        }
        for j in 1..=8 {
            h.extend([format!("rx{j}"), format!("ry{j}")]);
        }
        for n in ["s", "e", "w"] {
            h.extend([format!("{n}X"), format!("{n}Y"), format!("{n}Z")]);
        }
        for m in HAND_LANDMARKS {
            h.extend([format!("mx{m}"), format!("my{m}"), format!("mv{m}")]);
        }
        (f, h.join(",") + "\n")
    });
    for t in 0..trials {
        let r = |i: i64| value_hash(seed, t as i64, i);
        let look = Look::seeded(&assets, seed ^ t);
        let body = Body::new(&assets, &look, 1.6 + 0.25 * r(1)).unwrap();
        let dist = 10.0 + 15.0 * r(2);
        // The wide scene also covers Table 2's views: the user up to 8 m
        // ahead and off to the side, the drone 1.5-3.5 m up.
        let back = if wide { 2.0 + 6.0 * r(3) } else { 2.0 + 3.0 * r(3) };
        let height = if wide { 1.5 + 2.0 * r(4) } else { 1.7 + 1.3 * r(4) };
        let user_x = if wide { (r(10) - 0.5) * 1.2 * back } else { 0.0 };
        let right = !varied || r(7) < 0.5;
        let heading = if varied { (r(8) - 0.5) * 40f64.to_radians() } else { 0.0 };
        let b = Building {
            distance_m: back + dist,
            floors: if varied { 3 + (r(9) * 3.0) as usize } else { 3 },
            columns: 5,
            pitch_m: 3.5,
            window_h_m: 1.5,
            ..Building::default()
        };
        let cam = UavCamera {
            intrinsics: k,
            position_m: [(r(5) - 0.5) * 2.0, 0.0, height],
            yaw_rad: 0.0,
            pitch_rad: ((height - 0.9).atan2(back) - 18f64.to_radians()).clamp(-10f64.to_radians(), 15f64.to_radians()),
        };
        let ws = b.windows();
        let w = &ws[((r(6) * ws.len() as f64) as usize).min(ws.len() - 1)];
        let user = [user_x, back];
        // Varied: half the people point at a window, half in a direction
        // drawn from Table 2's span (±60° across, -15° to 45° up).
        let target = if wide && r(11) < 0.5 {
            let (az, el) = ((r(12) - 0.5) * 120f64.to_radians(), (-15.0 + 60.0 * r(13)).to_radians());
            let s0 = [user[0], user[1], 1.4];
            [
                s0[0] + 10.0 * el.cos() * az.sin(),
                s0[1] + 10.0 * el.cos() * az.cos(),
                s0[2] + 10.0 * el.sin(),
            ]
        } else {
            w.centre(b.distance_m)
        };
        let human = deixis_sim::human::Human {
            position_m: user,
            heading_rad: heading,
            height_m: 1.7,
            pose: deixis_sim::human::Pose::Hanging,
            proportions: deixis_core::anthropometry::Proportions::AVERAGE,
        };
        let side = usize::from(!right);
        let s_world = human.body_to_world(body.shoulders()[side]);
        let dir = human.dir_to_body(unit(sub(target, s_world)));
        let rest = body.rest_arms();
        let arms = if right {
            ArmsPose {
                right: (dir, dir),
                left: rest.left,
            }
        } else {
            ArmsPose {
                right: rest.right,
                left: (dir, dir),
            }
        };
        let posed = body.pose(&arms, user, heading);
        // The pointing arm's BODY_25 joints (shoulder, elbow, wrist) and
        // BlazePose's landmarks for them.
        let (js, je, jw) = if right { (2, 3, 4) } else { (5, 6, 7) };
        let (ms, me, mw) = if right { (12, 14, 16) } else { (11, 13, 15) };
        let img = render(&Facade::new(&b, seed ^ t), &cam, &[(&body, &posed)], 2.0, t);
        let img = deixis_pipeline::pixels::rendered_image(img).unwrap();
        pose.reset();
        let people = pose.process(&img).unwrap();
        let j = &posed.joints;
        let (s3, w3) = (cam.to_camera(j[js]), cam.to_camera(j[jw]));
        let d_true = sub(w3, s3);
        let Some(p) = people.iter().min_by(|x, y| {
            let d = |q: &deixis_vision::blazepose::Person| {
                let (u, _) = cam.project(j[js]).unwrap();
                (q.landmarks[ms].x - u[0]).hypot(q.landmarks[ms].y - u[1])
            };
            d(x).total_cmp(&d(y))
        }) else {
            continue;
        };
        found += 1;
        // The skeleton as the pose stage writes it.
        let mut bp = p.body25();
        if let Some(r) = &mut refiner {
            r.refine(&img, &mut bp).unwrap();
        }
        if let Some(dir) = &frames_dir {
            // ARM_FRAMES=DIR: the frame as PNG and one CSV row for another
            // pose model to be scored on the same people.
            img.save(dir.join(format!("{t:05}.png"))).unwrap();
            let mut row = vec![
                t as f64,
                f64::from(u8::from(right)),
                p.roi.cx,
                p.roi.cy,
                p.roi.size,
                p.roi.rotation,
            ];
            for q in &j[1..=8] {
                row.extend(cam.project(*q).map(|(u, _)| u).unwrap_or([f64::NAN; 2]));
            }
            for q in &bp.joints[1..=8] {
                row.extend(q.map(|q| [q.x, q.y, q.c]).unwrap_or([f64::NAN; 3]));
            }
            for l in &p.landmarks[11..=16] {
                row.extend([l.x, l.y, l.visibility]);
            }
            row.extend(s3);
            row.extend(w3);
            row.extend([k.fx, k.fy, k.cx, k.cy]);
            let cells: Vec<String> = row.iter().map(|v| format!("{v:.4}")).collect();
            frames_csv.push_str(&cells.join(","));
            frames_csv.push('\n');
        }
        if std::env::var_os("ARM_BIAS").is_some() {
            // BlazePose's right shoulder, elbow and wrist against the rig's,
            // image px, with the arm's elevation and the torso's length.
            let px = |i: usize| cam.project(j[i]).unwrap().0;
            let tor = {
                let (n, h) = (px(1), px(8));
                (n[0] - h[0]).hypot(n[1] - h[1])
            };
            let el = (target[2] - s_world[2]).atan2((target[1] - s_world[1]).hypot(target[0] - s_world[0]));
            let off = |i: usize| {
                bp.joints[i]
                    .map(|k| [k.x - px(i)[0], k.y - px(i)[1]])
                    .unwrap_or([f64::NAN; 2])
            };
            let (os, oe, ow) = (off(js), off(je), off(jw));
            // The shoulder's offset along the torso (neck → mid-hip), in
            // torso lengths: positive is below the rig's joint.
            let (n, h) = (px(1), px(8));
            let along = (os[0] * (h[0] - n[0]) + os[1] * (h[1] - n[1])) / (tor * tor);
            if along.is_finite() {
                drop_s.push(along);
            }
            println!(
                "bias el {:5.1} torso {tor:5.1} px  shoulder {:5.1} {:5.1}  elbow {:5.1} {:5.1}  wrist {:5.1} {:5.1}  lshoulder {:5.1} {:5.1}",
                el.to_degrees(), os[0], os[1], oe[0], oe[1], ow[0], ow[1], off(5)[0], off(5)[1]
            );
        }
        {
            // The foreshortening f as the selector sees it: the arm's image
            // length over the torso's, over the full arm's metric ratio to
            // the torso (the torso taken at the shoulder's depth).
            let px = |i: usize| cam.project(j[i]).unwrap().0;
            let (n, h) = (px(1), px(8));
            let tor = (n[0] - h[0]).hypot(n[1] - h[1]);
            let low = bp.shoulders_lowered(keypoints.shoulder_drop);
            if let (Some(bs), Some(bw), Some(bn), Some(bh)) =
                (low.joints[js], bp.joints[jw], bp.joints[1], bp.joints[8])
            {
                let (lb, tb) = ((bw.x - bs.x).hypot(bw.y - bs.y), (bn.x - bh.x).hypot(bn.y - bh.y));
                if bw.c >= 0.5 && lb > 1e-9 && tb > 1e-9 && tor > 1e-9 {
                    let torso_m = tor * s3[2] / k.fx;
                    let f = (lb / tb) / (norm(d_true) / torso_m);
                    let rw = px(jw);
                    let short = -((bw.x - rw[0]) * (bw.x - bs.x) + (bw.y - rw[1]) * (bw.y - bs.y)) / lb / tor;
                    reach_pts.push((f, short));
                    // Across the line: the rig's wrist on the torso's upper
                    // side of BlazePose's shoulder → wrist line (+).
                    let (ax, ay) = ((bw.x - bs.x) / lb, (bw.y - bs.y) / lb);
                    let (ux, uy) = (n[0] - h[0], n[1] - h[1]);
                    let sign = if -ay * ux + ax * uy >= 0.0 { 1.0 } else { -1.0 };
                    lift_pts.push((f, sign * (-(rw[0] - bw.x) * ay + (rw[1] - bw.y) * ax) / tor));
                }
            }
        }
        if let (Some(a), Some(b)) = (bp.joints[2], bp.joints[5]) {
            let (mx, my) = (0.5 * (a.x + b.x), 0.5 * (a.y + b.y));
            let q = if right { a } else { b };
            let (ux, uy) = (q.x - mx, q.y - my);
            let l2 = ux * ux + uy * uy;
            if l2 > 1e-12 {
                let r = cam.project(j[js]).unwrap().0;
                out_share.push(((r[0] - q.x) * ux + (r[1] - q.y) * uy) / l2);
            }
        }
        // (2D) the image direction of shoulder→wrist.
        let (ps, pw) = (cam.project(j[js]).unwrap().0, cam.project(j[jw]).unwrap().0);
        let (ls, lw) = (&p.landmarks[ms], &p.landmarks[mw]);
        let t2 = [pw[0] - ps[0], pw[1] - ps[1], 0.0];
        let g2 = [lw.x - ls.x, lw.y - ls.y, 0.0];
        e2d.push(angle(t2, g2));
        // (a) depth from the true length, farther root, true shoulder depth.
        let l = norm(d_true);
        let ray = k.ray(lw.x, lw.y);
        let d_len = along_ray(ray, s3, l);
        elen.push(angle(d_len, d_true));
        // (a') the same through the elbow: shoulder→elbow with the upper
        // arm's true length.
        let le = &p.landmarks[me];
        let e3 = cam.to_camera(j[je]);
        let lu = norm(sub(e3, s3));
        let ray_e = k.ray(le.x, le.y);
        let d_el = along_ray(ray_e, s3, lu);
        eel.push(angle(d_el, d_true));
        // (a'') both, averaged as unit vectors.
        let m = deixis_sim::geom::add(unit(d_len), unit(d_el));
        emix.push(angle(m, d_true));
        // (a6) the hand: the midpoint of BlazePose's index and pinky
        // landmarks (mw + 4, mw + 2), cast from the true shoulder at k times
        // the true arm length; and that ray averaged with the wrist's.
        let (li, lp) = (&p.landmarks[mw + 4], &p.landmarks[mw + 2]);
        let ray_h = k.ray(0.5 * (li.x + lp.x), 0.5 * (li.y + lp.y));
        for (i, &reach) in HAND_REACHES.iter().enumerate() {
            let d_hand = along_ray(ray_h, s3, reach * l);
            ehand[i].push(angle(d_hand, d_true));
            ehand_mix[i].push(angle(deixis_sim::geom::add(unit(d_len), unit(d_hand)), d_true));
        }
        // The shoulder width over the torso, the rig's and the skeleton's
        // the log carries (refined with ARM_REFINER).
        if let (Some(a), Some(b), Some(n), Some(h)) = (bp.joints[2], bp.joints[5], bp.joints[1], bp.joints[8]) {
            let px = |i: usize| cam.project(j[i]).unwrap().0;
            let (r2, r5, r1, r8) = (px(2), px(5), px(1), px(8));
            let (tr, tb) = ((r1[0] - r8[0]).hypot(r1[1] - r8[1]), (n.x - h.x).hypot(n.y - h.y));
            if tr > 1e-9 && tb > 1e-9 {
                widths.push((
                    (r2[0] - r5[0]).hypot(r2[1] - r5[1]) / tr,
                    (a.x - b.x).hypot(a.y - b.y) / tb,
                ));
            }
        }
        // (a3) the same with BlazePose's shoulder too (at the true depth),
        // from the view, the mirrored view, their mean, and the mean over
        // jittered regions (shifted, scaled, turned) with their mirrors.
        let from_px = |sx: f64, sy: f64, wx: f64, wy: f64| {
            let rs = k.ray(sx, sy);
            let s_est = [rs[0] * s3[2], rs[1] * s3[2], s3[2]];
            angle(along_ray(k.ray(wx, wy), s_est, l), d_true)
        };
        esh.push(from_px(ls.x, ls.y, lw.x, lw.y));
        if let Some(o) = other.as_mut() {
            o.reset();
            let near =
                |q: &deixis_vision::blazepose::Person| (q.landmarks[ms].x - ls.x).hypot(q.landmarks[ms].y - ls.y);
            if let Some(q) = o
                .process(&img)
                .unwrap()
                .iter()
                .min_by(|x, y| near(x).total_cmp(&near(y)))
            {
                let (qs, qw) = (&q.landmarks[ms], &q.landmarks[mw]);
                e_other.push(from_px(qs.x, qs.y, qw.x, qw.y));
                e_mean.push(from_px(
                    0.5 * (qs.x + ls.x),
                    0.5 * (qs.y + ls.y),
                    0.5 * (qw.x + lw.x),
                    0.5 * (qw.y + lw.y),
                ));
            }
        }
        // (a4) the same from the skeleton the log carries, with the shipped
        // arm fit applied (shoulder and wrist moved to the fitted joints).
        if let Some(fit) = shipped {
            let m = fit.apply(&bp);
            if let (Some(fs), Some(fw)) = (m.get(js), m.get(jw)) {
                efit.push(from_px(fs.x, fs.y, fw.x, fw.y));
            }
        }
        if fit_out.is_some() {
            // The calibration's T-pose, 3 m ahead facing the drone (as the
            // pixel simulator calibrates): BlazePose's arm against the
            // rig's, in pixels of the same frame.
            let tcam = UavCamera {
                intrinsics: k,
                position_m: [0.0, 0.0, 1.5],
                yaw_rad: 0.0,
                pitch_rad: 0.0,
            };
            let tpose = ArmsPose {
                right: ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
                left: ([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
            };
            let tposed = body.pose(&tpose, [0.0, 3.0], std::f64::consts::PI);
            let timg = render(&Facade::new(&b, seed ^ t), &tcam, &[(&body, &tposed)], 2.0, t);
            let timg = image::RgbImage::from_raw(timg.width as u32, timg.height as u32, timg.rgb).unwrap();
            pose.reset();
            let rig_t = deixis_pipeline::pixels::rig_skeleton(&tcam, &tposed.joints);
            if let Some(q) = pose.process(&timg).unwrap().first() {
                let bt = q.body25();
                let len = |sk: &deixis_core::skeleton::Skeleton, a: usize, b: usize| {
                    let (p, q) = (sk.get(a)?, sk.get(b)?);
                    Some((p.x - q.x).hypot(p.y - q.y))
                };
                for (a, e, w) in [(2, 3, 4), (5, 6, 7)] {
                    if let (Some(r1), Some(r2), Some(b1), Some(b2)) =
                        (len(&rig_t, a, e), len(&rig_t, e, w), len(&bt, a, e), len(&bt, e, w))
                    {
                        arm_scale.push((r1 + r2) / (b1 + b2));
                    }
                }
            }
            let rig = deixis_pipeline::pixels::rig_skeleton(&cam, j);
            if let (Some((x, _)), Some(y)) = (
                deixis_core::arm_fit::features(&bp, right),
                deixis_core::arm_fit::target(&bp, &rig, right),
            ) {
                fit_x.push(x);
                fit_y.push(y);
            }
        }
        if let Some((_, text)) = dump.as_mut() {
            let mut row = vec![t as f64, f64::from(u8::from(right)), look.outfit as f64, back, dist];
            for jj in DUMP_JOINTS {
                row.extend(bp.joints[jj].map_or([f64::NAN; 3], |k| [k.x, k.y, k.c]));
            }
            for q in &j[1..=8] {
                row.extend(cam.project(*q).map_or([f64::NAN; 2], |(uv, _)| uv));
            }
            for q in [s3, cam.to_camera(j[je]), w3] {
                row.extend(q);
            }
            for m in HAND_LANDMARKS {
                let l = &p.landmarks[m];
                row.extend([l.x, l.y, l.visibility]);
            }
            let cells: Vec<String> = row.iter().map(|v| format!("{v:.4}")).collect();
            text.push_str(&cells.join(","));
            text.push('\n');
        }
        if varied {
            continue;
        }
        // (region, mirrored, person): a view the model finds nobody in is
        // left out, and each figure takes only the views it names.
        let views: Vec<(usize, bool, deixis_vision::blazepose::Person)> = {
            let mut v = vec![];
            let jit = [
                (0.0, 0.0, 1.0, 0.0),
                (0.04, -0.03, 0.92, 0.08),
                (-0.04, 0.03, 1.08, -0.08),
                (0.03, 0.04, 1.0, 0.12),
                (-0.03, -0.04, 0.96, -0.12),
            ];
            for (i, &(jx, jy, js, jr)) in jit.iter().enumerate() {
                let roi = deixis_vision::pose::Roi {
                    cx: p.roi.cx + jx * p.roi.size,
                    cy: p.roi.cy + jy * p.roi.size,
                    size: p.roi.size * js,
                    rotation: p.roi.rotation + jr,
                };
                for mirror in [false, true] {
                    if let Ok(Some((q, _))) = pose.landmarks_in(&img, &roi, mirror) {
                        v.push((i, mirror, q));
                    }
                }
            }
            v
        };
        let mean_of = |qs: &[&deixis_vision::blazepose::Person]| {
            let n = qs.len() as f64;
            let m = |i: usize| {
                (
                    qs.iter().map(|q| q.landmarks[i].x).sum::<f64>() / n,
                    qs.iter().map(|q| q.landmarks[i].y).sum::<f64>() / n,
                )
            };
            (m(ms), m(mw))
        };
        let view = |i: usize, mirror: bool| views.iter().find(|v| v.0 == i && v.1 == mirror).map(|v| &v.2);
        if let (Some(v0), Some(v1)) = (view(0, false), view(0, true)) {
            emir.push(from_px(
                v1.landmarks[ms].x,
                v1.landmarks[ms].y,
                v1.landmarks[mw].x,
                v1.landmarks[mw].y,
            ));
            let ((sx, sy), (wx, wy)) = mean_of(&[v0, v1]);
            epair.push(from_px(sx, sy, wx, wy));
            let all: Vec<_> = views.iter().map(|v| &v.2).collect();
            let ((sx, sy), (wx, wy)) = mean_of(&all);
            ejit.push(from_px(sx, sy, wx, wy));
            let plain: Vec<_> = views.iter().filter(|v| !v.1).map(|v| &v.2).collect();
            let ((sx, sy), (wx, wy)) = mean_of(&plain);
            ejit1.push(from_px(sx, sy, wx, wy));
        }
        // (b) world landmarks: camera-aligned metric directions.
        ewl.push(angle(sub(p.world[mw], p.world[ms]), d_true));
        ewi.push(angle(sub(p.world[mw + 4], p.world[ms]), d_true));
        // (c) relative depth z (pixel scale of x), weak perspective.
        ez.push(angle([lw.x - ls.x, lw.y - ls.y, p.z[16] - p.z[12]], d_true));
        println!(
            "trial {t}: back {back:.1} m, facade {dist:.1} m: 2D {:.1}°, length {:.1}°, world wrist {:.1}°, world index {:.1}°, z {:.1}°",
            e2d[e2d.len() - 1],
            elen[elen.len() - 1],
            ewl[ewl.len() - 1],
            ewi[ewi.len() - 1],
            ez[ez.len() - 1]
        );
    }
    if let Some((f, text)) = dump {
        deixis_sim::write_replacing(std::path::Path::new(&f), &text).unwrap();
    }
    if let Some(out) = fit_out {
        let name = LandmarkModel::Heavy.keypoints().estimator.unwrap_or_default();
        let provenance = serde_json::json!({
            "people": trials,
            "found": found,
            "rows": fit_x.len(),
            "seed": seed,
            "scene": if wide {
                "arm_direction's wide scene (ARM_WIDE): a rendered person 2-8 m ahead of the drone and off to the side, pointing with either arm at a window of a facade 10-25 m beyond or across Table 2's span, turned up to 20 degrees"
            } else {
                "arm_direction's varied scene (ARM_VARIED): a rendered person 2-5 m ahead of the drone pointing with either arm at a window of a facade 10-25 m beyond, turned up to 20 degrees"
            },
            "command": format!("ARM_FIT=FILE {}cargo run --release -p deixis-pipeline --example arm_direction -- {trials} {seed}", if wide { "ARM_WIDE=1 " } else { "" }),
        });
        let n_scale = arm_scale.len();
        let scale = pct(&mut arm_scale, 0.5);
        println!(
            "calibration T-pose: the rig's arm / BlazePose's, median {scale:.4}, quartiles {:.4} {:.4}, {n_scale} arms",
            pct(&mut arm_scale, 0.25),
            pct(&mut arm_scale, 0.75)
        );
        let mut fit =
            deixis_core::arm_fit::ArmFit::fit(&name, &fit_x, &fit_y, ARM_FIT_LAMBDA, provenance).expect("a fit");
        fit.calibration_arm_scale = scale;
        deixis_sim::write_replacing(
            std::path::Path::new(&out),
            &(serde_json::to_string_pretty(&[fit]).unwrap() + "\n"),
        )
        .unwrap();
        println!("arm fit on {} arms written to {}", fit_x.len(), out.to_string_lossy());
    }
    if !out_share.is_empty() {
        let n = out_share.len();
        println!(
            "shoulder_out: the rig's pointing shoulder beyond BlazePose's along its shoulder line, share of the half-line: median {:.3}, quartiles {:.3} {:.3}, {n} people",
            pct(&mut out_share, 0.5),
            pct(&mut out_share, 0.25),
            pct(&mut out_share, 0.75)
        );
    }
    if !reach_pts.is_empty() {
        reach_pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let q = reach_pts.len() / 4;
        for i in 0..4 {
            let part = &reach_pts[i * q..if i == 3 { reach_pts.len() } else { (i + 1) * q }];
            let mut v: Vec<f64> = part.iter().map(|p| p.1).collect();
            println!(
                "wrist short of the rig's along the arm, foreshortening {:.2}-{:.2}: median {:.3} torso lengths, {} arms",
                part[0].0,
                part[part.len() - 1].0,
                pct(&mut v, 0.5),
                v.len()
            );
        }
        // Theil-Sen line short = base - slope * f over the arms below 0.9.
        let fit: Vec<(f64, f64)> = reach_pts.iter().copied().filter(|p| p.0 < 0.9).collect();
        let mut slopes = vec![];
        for (i, a) in fit.iter().enumerate() {
            for b in &fit[i + 1..] {
                if (b.0 - a.0).abs() > 0.05 {
                    slopes.push((b.1 - a.1) / (b.0 - a.0));
                }
            }
        }
        let slope = -pct(&mut slopes, 0.5);
        let mut bases: Vec<f64> = fit.iter().map(|p| p.1 + slope * p.0).collect();
        println!(
            "wrist_reach (Theil-Sen, {} arms under f 0.9): base {:.3}, slope {:.3}",
            fit.len(),
            pct(&mut bases, 0.5),
            slope
        );
    }
    if let Some(d) = &frames_dir {
        std::fs::write(d.join("frames.csv"), &frames_csv).unwrap();
    }
    if !lift_pts.is_empty() {
        lift_pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let q = lift_pts.len() / 4;
        for i in 0..4 {
            let part = &lift_pts[i * q..if i == 3 { lift_pts.len() } else { (i + 1) * q }];
            let mut v: Vec<f64> = part.iter().map(|p| p.1).collect();
            println!(
                "rig's wrist across BlazePose's arm line (+ towards the neck), foreshortening {:.2}-{:.2}: median {:.3} torso lengths, quartiles {:.3} {:.3}, {} arms",
                part[0].0,
                part[part.len() - 1].0,
                pct(&mut v, 0.5),
                pct(&mut v, 0.25),
                pct(&mut v, 0.75),
                v.len()
            );
        }
    }
    if !drop_s.is_empty() {
        let n = drop_s.len();
        println!(
            "pointing shoulder along the torso, torso lengths (+ below the rig's joint): median {:.3}, quartiles {:.3} {:.3}, {n} trials",
            pct(&mut drop_s, 0.5),
            pct(&mut drop_s, 0.25),
            pct(&mut drop_s, 0.75)
        );
    }
    if widths.len() > 2 {
        // Least squares of the skeleton's width on the rig's, and their
        // correlation: a slope under 1 pulls every build towards the mean.
        let n = widths.len() as f64;
        let (mx, my) = (
            widths.iter().map(|w| w.0).sum::<f64>() / n,
            widths.iter().map(|w| w.1).sum::<f64>() / n,
        );
        let sxy: f64 = widths.iter().map(|w| (w.0 - mx) * (w.1 - my)).sum();
        let sxx: f64 = widths.iter().map(|w| (w.0 - mx).powi(2)).sum();
        let syy: f64 = widths.iter().map(|w| (w.1 - my).powi(2)).sum();
        println!(
            "shoulder width over the torso: the rig's mean {mx:.3}, the skeleton's {my:.3}; slope of the skeleton's on the rig's {:.2}, correlation {:.2}, {} people",
            sxy / sxx,
            sxy / (sxx * syy).sqrt(),
            widths.len()
        );
    }
    println!("{found} of {trials} found; median / 90th percentile of the direction error, degrees:");
    for (name, v) in [
        ("2D shoulder-wrist (image)", &mut e2d),
        ("depth from true arm length", &mut elen),
        ("depth from length, via elbow", &mut eel),
        ("length, BlazePose shoulder too", &mut esh),
        ("  the shipped arm fit applied", &mut efit),
        ("  the other landmark model", &mut e_other),
        ("  the two models averaged", &mut e_mean),
        ("  the mirrored view", &mut emir),
        ("  mean of view and mirror", &mut epair),
        ("  mean of 5 jittered regions", &mut ejit1),
        ("  mean of 5 jittered + mirrors", &mut ejit),
        ("mean of wrist and elbow rays", &mut emix),
        ("world landmarks shoulder-wrist", &mut ewl),
        ("world landmarks shoulder-index", &mut ewi),
        ("landmark z shoulder-wrist", &mut ez),
    ] {
        if v.is_empty() {
            continue;
        }
        let (m, p90) = (pct(v, 0.5), pct(v, 0.9));
        println!("  {name:32} {m:6.1} {p90:6.1}");
    }
    for (i, reach) in HAND_REACHES.iter().enumerate() {
        for (name, v) in [
            ("hand", &mut ehand[i]),
            ("  mean of wrist and hand rays", &mut ehand_mix[i]),
        ] {
            if !v.is_empty() {
                let (m, p90) = (pct(v, 0.5), pct(v, 0.9));
                println!("  {:32} {m:6.1} {p90:6.1}", format!("{name} at {reach:.2} arm"));
            }
        }
    }
}
