//! Which evidence gives the pointing direction best, from pixels: rendered
//! people pointing at a facade 10-25 m ahead, seen from 2-5 m behind (the
//! paper's real-world runs), through BlazePose. Per trial, the error of the
//! arm's direction in the camera frame from (a) the 2D shoulder→wrist line
//! with the wrist's depth from the true arm length (what `fused-ray` does,
//! here with a perfect calibration and the true shoulder depth), (b) the
//! landmark model's metric world landmarks, shoulder→wrist and
//! shoulder→index fingertip, (c) its per-landmark relative depth `z`; and
//! the 2D direction error of shoulder→wrist in the image.
//!
//! `cargo run --release -p deixis-pipeline --example arm_direction -- [TRIALS] [SEED] [full|heavy]`
//! (heavy by default); with `ARM_BIAS=1` it also prints, per trial, where
//! BlazePose puts the pointing arm's joints against the rig's (px and in
//! torso lengths), and the median offset of the shoulder along the torso.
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
    let k = Camera::BEBOP2;
    let (mut e2d, mut elen, mut ewl, mut ewi, mut ez, mut found) = (vec![], vec![], vec![], vec![], vec![], 0);
    let (mut eel, mut emix) = (vec![], vec![]);
    let (mut esh, mut emir, mut epair, mut ejit, mut ejit1) = (vec![], vec![], vec![], vec![], vec![]);
    let mut drop_s = vec![];
    for t in 0..trials {
        let r = |i: i64| value_hash(seed, t as i64, i);
        let body = Body::new(&assets, &Look::seeded(&assets, seed ^ t), 1.6 + 0.25 * r(1)).unwrap();
        let dist = 10.0 + 15.0 * r(2);
        let back = 2.0 + 3.0 * r(3);
        let height = 1.7 + 1.3 * r(4);
        let b = Building {
            distance_m: back + dist,
            floors: 3,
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
        let target = w.centre(b.distance_m);
        let user = [0.0, back];
        let sh = body.shoulders()[0];
        let s_world = [sh[0] + user[0], sh[1] + user[1], sh[2]];
        let dir = unit(sub(target, s_world));
        let arms = ArmsPose {
            right: (dir, dir),
            left: body.rest_arms().left,
        };
        let posed = body.pose(&arms, user, 0.0);
        let img = render(&Facade::new(&b, seed ^ t), &cam, &[(&body, &posed)], 2.0, t);
        let img = image::RgbImage::from_raw(img.width as u32, img.height as u32, img.rgb).unwrap();
        pose.reset();
        let people = pose.process(&img).unwrap();
        let j = &posed.joints;
        let (s3, w3) = (cam.to_camera(j[2]), cam.to_camera(j[4]));
        let d_true = sub(w3, s3);
        let Some(p) = people.iter().min_by(|x, y| {
            let d = |q: &deixis_vision::blazepose::Person| {
                let (u, _) = cam.project(j[2]).unwrap();
                (q.landmarks[12].x - u[0]).hypot(q.landmarks[12].y - u[1])
            };
            d(x).total_cmp(&d(y))
        }) else {
            continue;
        };
        found += 1;
        if std::env::var_os("ARM_BIAS").is_some() {
            // BlazePose's right shoulder, elbow and wrist against the rig's,
            // image px, with the arm's elevation and the torso's length.
            let px = |i: usize| cam.project(j[i]).unwrap().0;
            let tor = {
                let (n, h) = (px(1), px(8));
                (n[0] - h[0]).hypot(n[1] - h[1])
            };
            let el = (target[2] - s_world[2]).atan2((target[1] - s_world[1]).hypot(target[0] - s_world[0]));
            let bp = p.body25();
            let off = |i: usize| {
                bp.joints[i]
                    .map(|k| [k.x - px(i)[0], k.y - px(i)[1]])
                    .unwrap_or([f64::NAN; 2])
            };
            let (os, oe, ow) = (off(2), off(3), off(4));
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
        // (2D) the image direction of shoulder→wrist.
        let (ps, pw) = (cam.project(j[2]).unwrap().0, cam.project(j[4]).unwrap().0);
        let (ls, lw) = (&p.landmarks[12], &p.landmarks[16]);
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
        let le = &p.landmarks[14];
        let e3 = cam.to_camera(j[3]);
        let lu = norm(sub(e3, s3));
        let ray_e = k.ray(le.x, le.y);
        let d_el = along_ray(ray_e, s3, lu);
        eel.push(angle(d_el, d_true));
        // (a'') both, averaged as unit vectors.
        let m = deixis_sim::geom::add(unit(d_len), unit(d_el));
        emix.push(angle(m, d_true));
        // (a3) the same with BlazePose's shoulder too (at the true depth),
        // from the view, the mirrored view, their mean, and the mean over
        // jittered regions (shifted, scaled, turned) with their mirrors.
        let from_px = |sx: f64, sy: f64, wx: f64, wy: f64| {
            let rs = k.ray(sx, sy);
            let s_est = [rs[0] * s3[2], rs[1] * s3[2], s3[2]];
            angle(along_ray(k.ray(wx, wy), s_est, l), d_true)
        };
        esh.push(from_px(ls.x, ls.y, lw.x, lw.y));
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
            (m(12), m(16))
        };
        let view = |i: usize, mirror: bool| views.iter().find(|v| v.0 == i && v.1 == mirror).map(|v| &v.2);
        if let (Some(v0), Some(v1)) = (view(0, false), view(0, true)) {
            emir.push(from_px(
                v1.landmarks[12].x,
                v1.landmarks[12].y,
                v1.landmarks[16].x,
                v1.landmarks[16].y,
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
        ewl.push(angle(sub(p.world[16], p.world[12]), d_true));
        ewi.push(angle(sub(p.world[20], p.world[12]), d_true));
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
    if !drop_s.is_empty() {
        let n = drop_s.len();
        println!(
            "pointing shoulder along the torso, torso lengths (+ below the rig's joint): median {:.3}, quartiles {:.3} {:.3}, {n} trials",
            pct(&mut drop_s, 0.5),
            pct(&mut drop_s, 0.25),
            pct(&mut drop_s, 0.75)
        );
    }
    println!("{found} of {trials} found; median / 90th percentile of the direction error, degrees:");
    for (name, v) in [
        ("2D shoulder-wrist (image)", &mut e2d),
        ("depth from true arm length", &mut elen),
        ("depth from length, via elbow", &mut eel),
        ("length, BlazePose shoulder too", &mut esh),
        ("  the mirrored view", &mut emir),
        ("  mean of view and mirror", &mut epair),
        ("  mean of 5 jittered regions", &mut ejit1),
        ("  mean of 5 jittered + mirrors", &mut ejit),
        ("mean of wrist and elbow rays", &mut emix),
        ("world landmarks shoulder-wrist", &mut ewl),
        ("world landmarks shoulder-index", &mut ewi),
        ("landmark z shoulder-wrist", &mut ez),
    ] {
        let (m, p90) = (pct(v, 0.5), pct(v, 0.9));
        println!("  {name:32} {m:6.1} {p90:6.1}");
    }
}
