//! People far from the drone: rendered people 4-25 m ahead of a hovering
//! drone, through BlazePose as the pipeline runs it on a video (tracking:
//! the detector on the first frame, then the landmark model on the crop
//! around the last pose), with and without the tiled second look that the
//! detector takes when the whole frame shows nobody.
//!
//! Per distance: the person's height in the image, the frames in which the
//! user was found (the whole frame alone, with the tiles down to the quarter
//! squares, and down to the eighth squares), the frames in which somebody
//! else was found (a false person), and the
//! error of joints 2-7 against the rig, in pixels and in torso lengths (the
//! rig's neck → mid-hip in the image). Last, the same drone before the
//! building with nobody in view: frames in which anybody was found.
//!
//! `cargo run --release -p deixis-pipeline --example far_users -- [PEOPLE] [SEED] [FRAMES]`
//! (10 people a distance, seed 1, 8 frames each by default).
//! `FAR_NOBODY_ONLY=1` runs only the empty scenes; `FAR_DEBUG=1` prints
//! each false person found there (pose flag, region, mean visibility).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::Camera;
use deixis_core::skeleton::joint;
use deixis_pipeline::pixels::rig_skeleton;
use deixis_sim::body::{default_dir, ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::render::value_hash;
use deixis_sim::scene::Building;
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions};

/// Distances from the drone to the user, m.
const DISTANCES: [f64; 6] = [4.0, 8.0, 12.0, 16.0, 20.0, 25.0];

/// The drone hovering 2 m up at frame `f` (16 fps): a few centimetres of
/// drift, and `bob_m` of it up and down.
fn hovering(f: u64, bob_m: f64) -> UavCamera {
    let t = f as f64 / 16.0;
    UavCamera {
        intrinsics: Camera::BEBOP2,
        position_m: [
            0.03 * (0.9 * t).sin(),
            0.03 * (0.6 * t).sin(),
            2.0 + bob_m * (1.3 * t).sin(),
        ],
        yaw_rad: 0.0,
        pitch_rad: 4f64.to_radians(),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let people: u64 = a.get(1).map_or(10, |s| s.parse().unwrap());
    let seed: u64 = a.get(2).map_or(1, |s| s.parse().unwrap());
    let frames: u64 = a.get(3).map_or(8, |s| s.parse().unwrap());
    let assets = BodyAssets::load(&default_dir()).unwrap();
    let load = |levels: usize| {
        PoseEstimator::load_tract(
            &default_model_dir(),
            PoseOptions {
                tracking: true,
                tiles: levels > 0,
                tile_levels: levels,
                model: LandmarkModel::Heavy,
                ..PoseOptions::default()
            },
        )
        .unwrap()
    };
    // The whole frame alone; down to the quarter squares (before stop 28);
    // down to the eighth squares (now).
    let mut est = [load(0), load(2), load(3)];
    const NOW: usize = 2;
    println!("{people} people a distance, seed {seed}, {frames} frames each, BlazePose heavy, tracking");
    println!(
        "distance  height px  found: whole frame  to quarter squares  to eighth squares  joints 2-7 median px / torso lengths (eighths)  detector runs a person  frames with somebody else found"
    );
    let skip = std::env::var_os("FAR_NOBODY_ONLY").is_some();
    for d in DISTANCES.into_iter().filter(|_| !skip) {
        let (mut height, mut found, mut err_px, mut err_t) = (vec![], [0u64; 3], vec![], vec![]);
        let (mut runs, mut others) = ([0u64; 3], [0u64; 3]);
        for p in 0..people {
            let r = |i: i64| value_hash(seed, (p + 1000 * d as u64) as i64, i);
            let look = Look::seeded(&assets, seed ^ (p << 8) ^ d as u64);
            let body = Body::new(&assets, &look, 1.55 + 0.4 * r(1)).unwrap();
            // Facing away (pointing at the building) or towards the drone,
            // up to 2 m aside, the building 12 m beyond.
            let away = r(2) < 0.5;
            let x = -2.0 + 4.0 * r(3);
            let b = Building {
                distance_m: d + 12.0,
                floors: 3,
                columns: 6,
                ..Building::default()
            };
            let dir = unit([
                0.3 * (2.0 * r(4) - 1.0),
                if away { 1.0 } else { -1.0 },
                0.2 + 0.3 * r(5),
            ]);
            let arms = ArmsPose {
                right: (dir, dir),
                left: body.rest_arms().left,
            };
            let heading = if away { 0.0 } else { std::f64::consts::PI };
            let posed = body.pose(&arms, [x, d], heading);
            let facade = Facade::new(&b, seed ^ p);
            for (k, e) in est.iter_mut().enumerate() {
                e.reset();
                let before = e.detector_runs;
                for f in 0..frames {
                    let cam = hovering(f, 0.015);
                    let rig = rig_skeleton(&cam, &posed.joints);
                    if k == 0 && f == 0 {
                        if let Some(bx) = rig.bbox() {
                            height.push(bx[3] - bx[1]);
                        }
                    }
                    let img = render(&facade, &cam, &[(&body, &posed)], 2.0, seed ^ (p << 16) ^ f);
                    let img = deixis_pipeline::pixels::rendered_image(img).unwrap();
                    let got = e.process(&img).unwrap();
                    let torso = match (rig.get(joint::NECK), rig.get(joint::MID_HIP)) {
                        (Some(a), Some(b)) => a.dist(&b),
                        _ => continue,
                    };
                    // Somebody found whose neck is not within a torso of the
                    // rig's: a false person.
                    if got.iter().any(|q| {
                        q.body25()
                            .get(joint::NECK)
                            .zip(rig.get(joint::NECK))
                            .is_none_or(|(a, b)| a.dist(&b) > torso)
                    }) {
                        others[k] += 1;
                    }
                    let Some(s) = got.iter().map(|q| q.body25()).min_by(|x, y| {
                        let dn = |s: &deixis_core::skeleton::Skeleton| match (s.get(joint::NECK), rig.get(joint::NECK))
                        {
                            (Some(a), Some(b)) => a.dist(&b),
                            _ => f64::INFINITY,
                        };
                        dn(x).total_cmp(&dn(y))
                    }) else {
                        continue;
                    };
                    // Found: its neck within a torso of the rig's.
                    if s.get(joint::NECK)
                        .zip(rig.get(joint::NECK))
                        .is_none_or(|(a, b)| a.dist(&b) > torso)
                    {
                        continue;
                    }
                    found[k] += 1;
                    if k == NOW {
                        for j in 2..=7 {
                            if let (Some(a), Some(b)) = (s.get(j), rig.get(j)) {
                                err_px.push(a.dist(&b));
                                err_t.push(a.dist(&b) / torso);
                            }
                        }
                    }
                }
                runs[k] += e.detector_runs - before;
            }
        }
        let n = people * frames;
        println!(
            "{:>5.0} m  {:>9.0}  {:>12}/{n}  {:>9}/{n}  {:>9}/{n}  {:>10.1} / {:.2}  {:.1} / {:.1} / {:.1}  {} / {} / {}",
            d,
            median(height),
            found[0],
            found[1],
            found[2],
            median(err_px),
            median(err_t),
            runs[0] as f64 / people as f64,
            runs[1] as f64 / people as f64,
            runs[2] as f64 / people as f64,
            others[0],
            others[1],
            others[2],
        );
    }
    // Nobody in view: the same drone and building, no person. Any person
    // found is a false one, and every frame is an empty look.
    let (mut false_frames, mut runs) = ([0u64; 3], [0u64; 3]);
    for p in 0..people {
        let b = Building {
            distance_m: 12.0 + 13.0 * value_hash(seed, p as i64, 99),
            floors: 3,
            columns: 6,
            ..Building::default()
        };
        let facade = Facade::new(&b, seed ^ p);
        for (k, e) in est.iter_mut().enumerate() {
            e.reset();
            let before = e.detector_runs;
            for f in 0..frames {
                let cam = hovering(f, 0.0);
                let img = render(&facade, &cam, &[], 2.0, seed ^ (p << 16) ^ f);
                let img = deixis_pipeline::pixels::rendered_image(img).unwrap();
                let got = e.process(&img).unwrap();
                if !got.is_empty() {
                    false_frames[k] += 1;
                }
                if std::env::var_os("FAR_DEBUG").is_some() {
                    for q in &got {
                        let vis: f64 = q.landmarks.iter().map(|l| l.visibility).sum::<f64>() / 33.0;
                        eprintln!(
                            "k {k} p {p} f {f} flag {:.3} roi {:.1} at ({:.0},{:.0}) mean visibility {vis:.2}",
                            q.flag, q.roi.size, q.roi.cx, q.roi.cy
                        );
                    }
                }
            }
            runs[k] += e.detector_runs - before;
        }
    }
    let n = people * frames;
    println!(
        "nobody: frames with somebody found {} / {} / {} of {n}; detector runs a clip {:.1} / {:.1} / {:.1}",
        false_frames[0],
        false_frames[1],
        false_frames[2],
        runs[0] as f64 / people as f64,
        runs[1] as f64 / people as f64,
        runs[2] as f64 / people as f64,
    );
}
