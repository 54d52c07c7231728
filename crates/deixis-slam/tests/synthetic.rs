//! The SLAM on rendered sequences with exact ground truth (deixis-sim's
//! textured facade, ground and person-sized box; the paper's flight: a 1 m
//! slide sideways, then hovering with drift).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::{Camera, Distortion};
use deixis_sim::render::{expose, slide_and_hover, slide_and_hover_at, CameraPose, Rendered, Surface, TexturedScene};
use deixis_slam::orb::Gray;
use deixis_slam::system::{FrameResult, Slam, SlamParams, State};
use deixis_slam::trajectory::{align_and_ate, path_length, Pose};
use std::sync::OnceLock;

const FPS: f64 = 30.0;

struct Run {
    truth: Vec<CameraPose>,
    frames: Vec<Rendered>,
    results: Vec<FrameResult>,
}

fn run() -> &'static Run {
    static RUN: OnceLock<Run> = OnceLock::new();
    RUN.get_or_init(|| {
        let cam = Camera::BEBOP2;
        let scene = TexturedScene::default();
        let truth = slide_and_hover(45, 75, 1.0, 0.05, 1.8);
        let frames: Vec<Rendered> = truth.iter().map(|p| scene.render(&cam, p)).collect();
        let mut slam = Slam::new(cam, Distortion::default(), SlamParams::default()).unwrap();
        let mut results = Vec::new();
        for f in &frames {
            let r = slam.track(&gray(f)).unwrap();
            eprintln!(
                "frame {:3} {:15} kf {} features {} points {}",
                r.index,
                r.state.name(),
                r.keyframe,
                r.features,
                r.map_points.len()
            );
            results.push(r);
        }
        slam.finish_mapping();
        eprintln!("{slam:?}");
        Run { truth, frames, results }
    })
}

/// A rendered frame as the SLAM's input.
fn gray(f: &Rendered) -> Gray {
    Gray {
        width: f.width,
        height: f.height,
        data: f.gray.clone(),
    }
}

/// The posed frames of a run as a TUM trajectory (frames 1/30 s apart).
fn estimate(results: &[FrameResult]) -> Vec<Pose> {
    results
        .iter()
        .filter_map(|f| {
            let w = f.world_from_camera()?;
            Some(Pose {
                t: f.index as f64 / FPS,
                position: [w.t.x, w.t.y, w.t.z],
                rotation: w.quaternion_xyzw(),
            })
        })
        .collect()
}

fn tum_truth(p: &CameraPose, t: f64) -> Pose {
    Pose {
        t,
        position: p.centre,
        rotation: p.world_from_camera_quaternion(),
    }
}

/// The person/facade ratio of median depths from a frame's map points
/// (estimate, truth, person points, facade points); with fewer than
/// 10 person or 50 facade points, an error naming the counts.
fn depth_ratio(f: &FrameResult, img: &Rendered) -> Result<(f64, f64, usize, usize), String> {
    let (mut est_p, mut est_f, mut tru_p, mut tru_f) = (vec![], vec![], vec![], vec![]);
    for &[u, v, d] in &f.map_points {
        let (x, y) = (u.round() as usize, v.round() as usize);
        if x >= img.width || y >= img.height {
            continue;
        }
        let i = y * img.width + x;
        match img.surface[i] {
            Surface::Person => {
                est_p.push(d);
                tru_p.push(f64::from(img.depth[i]));
            }
            Surface::Facade => {
                est_f.push(d);
                tru_f.push(f64::from(img.depth[i]));
            }
            _ => {}
        }
    }
    if est_p.len() < 10 || est_f.len() < 50 {
        return Err(format!(
            "frame {}: {} person, {} facade points",
            f.index,
            est_p.len(),
            est_f.len()
        ));
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (np, nf) = (est_p.len(), est_f.len());
    Ok((
        med(&mut est_p) / med(&mut est_f),
        med(&mut tru_p) / med(&mut tru_f),
        np,
        nf,
    ))
}

#[test]
fn initialises_during_the_slide_and_tracks_every_frame_after() {
    let r = run();
    let first = r.results.iter().position(|f| f.state.has_pose()).unwrap();
    assert!(first < 45, "initialised at frame {first}");
    let lost = r.results[first..].iter().filter(|f| !f.state.has_pose()).count();
    assert_eq!(lost, 0);
    assert!(r.results.iter().all(|f| f.resets == 0));
}

#[test]
fn trajectory_error_is_under_two_percent_of_the_path() {
    let r = run();
    let est = estimate(&r.results);
    let gt: Vec<Pose> = r
        .truth
        .iter()
        .enumerate()
        .map(|(i, p)| tum_truth(p, i as f64 / FPS))
        .collect();
    let ate = align_and_ate(&est, &gt, 1e-3).unwrap();
    let len = path_length(&gt);
    eprintln!(
        "ATE rmse {:.4} m over {} poses, path {:.3} m: {:.2} %",
        ate.rmse_m,
        est.len(),
        len,
        100.0 * ate.rmse_m / len
    );
    assert!(ate.rmse_m < 0.02 * len);
}

#[test]
fn person_to_facade_depth_ratio_within_three_percent() {
    let r = run();
    let mut checked = 0;
    for (f, img) in r.results.iter().zip(&r.frames).skip(45).step_by(15) {
        let (est, tru, np, nf) = depth_ratio(f, img).unwrap();
        eprintln!(
            "frame {}: ratio {est:.4} truth {tru:.4} ({np} person, {nf} facade points)",
            f.index
        );
        assert!((est / tru - 1.0).abs() < 0.03);
        checked += 1;
        assert_eq!(f.state, State::Tracking);
    }
    assert!(checked >= 4);
}

/// Through a lens with strong barrel distortion (k1 = −0.28, k2 = 0.09,
/// small tangential terms): the keypoints are undistorted with the camera's
/// coefficients and the flight is tracked as well as through a pinhole.
#[test]
fn a_distorting_lens_is_undistorted() {
    let cam = Camera::BEBOP2;
    let d = Distortion {
        coeffs: [-0.28, 0.09, 0.001, -0.0015, 0.0],
    };
    let scene = TexturedScene::default();
    let truth = slide_and_hover(40, 20, 1.0, 0.05, 1.8);
    let frames: Vec<Gray> = truth
        .iter()
        .map(|p| gray(&scene.render_distorted(&cam, &d, p)))
        .collect();
    let run = |dist: Distortion| {
        let mut slam = Slam::new(cam, dist, SlamParams::default()).unwrap();
        let mut est = Vec::new();
        for (i, g) in frames.iter().enumerate() {
            if let Some(w) = slam.track(g).unwrap().world_from_camera() {
                est.push(Pose {
                    t: i as f64 / FPS,
                    position: [w.t.x, w.t.y, w.t.z],
                    rotation: w.quaternion_xyzw(),
                });
            }
        }
        est
    };
    let gt: Vec<Pose> = truth
        .iter()
        .enumerate()
        .map(|(i, p)| tum_truth(p, i as f64 / FPS))
        .collect();
    let len = path_length(&gt);
    let est = run(d);
    assert!(est.len() >= 45, "{} frames posed", est.len());
    let ate = align_and_ate(&est, &gt, 1e-3).unwrap();
    // The same frames with the distortion ignored, for contrast.
    let naive = run(Distortion::default());
    let naive_ate = align_and_ate(&naive, &gt, 1e-3).map_or(f64::INFINITY, |a| a.rmse_m);
    eprintln!(
        "distorted lens: ATE {:.4} m ({:.2} % of {len:.3} m) over {} poses; distortion ignored: {naive_ate:.4} m over {} poses",
        ate.rmse_m,
        100.0 * ate.rmse_m / len,
        est.len(),
        naive.len()
    );
    assert!(ate.rmse_m < 0.02 * len);
    assert!(ate.rmse_m < naive_ate);
}

/// As a real camera sees the flight: each frame exposed for the whole frame
/// interval (the mean of five renders from 0.4 frame before to 0.4 after:
/// motion blur of up to about 3 px on the person-sized box during the slide)
/// and Gaussian sensor noise of σ = 4 grey levels (seeded per frame). The
/// truth is the pose at the middle of each exposure.
#[test]
fn noise_and_motion_blur() {
    const SIGMA: f64 = 4.0;
    let cam = Camera::BEBOP2;
    let scene = TexturedScene::default();
    let (slide, hover) = (45, 45);
    let at = |f: f64| slide_and_hover_at(slide, 1.0, 0.05, 1.8, f);
    let render = |i: usize| {
        let exposure = (0..5)
            .map(|k| scene.render(&cam, &at(i as f64 + 0.2 * k as f64 - 0.4)))
            .collect();
        expose(exposure, SIGMA, i as u64).unwrap()
    };
    // Rendered on two threads, a half each.
    let n = slide + hover;
    let frames: Vec<Rendered> = std::thread::scope(|sc| {
        let second = sc.spawn(|| (n / 2..n).map(render).collect::<Vec<_>>());
        let mut frames: Vec<Rendered> = (0..n / 2).map(render).collect();
        frames.extend(second.join().unwrap());
        frames
    });
    let mut slam = Slam::new(cam, Distortion::default(), SlamParams::default()).unwrap();
    let results: Vec<FrameResult> = frames.iter().map(|f| slam.track(&gray(f)).unwrap()).collect();
    let first = results.iter().position(|f| f.state.has_pose()).unwrap();
    let lost = results[first..].iter().filter(|f| !f.state.has_pose()).count();
    let est = estimate(&results);
    let gt: Vec<Pose> = (0..n).map(|i| tum_truth(&at(i as f64), i as f64 / FPS)).collect();
    let ate = align_and_ate(&est, &gt, 1e-3).unwrap();
    let len = path_length(&gt);
    // The person/facade depth ratio on the hovering frames, as above.
    let mut worst: f64 = 0.0;
    for (f, img) in results.iter().zip(&frames).skip(slide).step_by(15) {
        let (est, tru, np, nf) = depth_ratio(f, img).unwrap();
        eprintln!(
            "noisy, blurred frame {}: ratio {est:.4} truth {tru:.4} ({np} person, {nf} facade points)",
            f.index
        );
        worst = worst.max((est / tru - 1.0).abs());
    }
    eprintln!(
        "noise σ {SIGMA} + motion blur: initialised at frame {first}, {lost} lost after, {} resets; ATE {:.4} m = {:.2} % of {len:.3} m over {} poses; worst depth-ratio error {:.2} %",
        results.last().map_or(0, |r| r.resets),
        ate.rmse_m,
        100.0 * ate.rmse_m / len,
        est.len(),
        100.0 * worst
    );
    assert!(first < slide);
    assert_eq!(lost, 0);
    assert!(ate.rmse_m < 0.02 * len);
    assert!(worst < 0.03);
}

/// A long flight with a bounded map: the paper's slide and hover played
/// forwards and backwards three times (the drone sliding to and fro), at
/// most 12 keyframes kept. The map never holds more, tracking never breaks,
/// the trajectory has a pose for every posed frame, and the map points'
/// person/facade depth ratio still holds (measured: 68 keyframes made in
/// 714 frames, 2010 point-table entries left, ratio errors within 1.9 %).
#[test]
fn a_bounded_map_keeps_its_keyframes_and_tracks_a_long_flight() {
    const MAX_KF: usize = 12;
    let r = run();
    let n = r.frames.len();
    let order: Vec<usize> = (0..3 * (2 * n - 2))
        .map(|k| {
            let c = k % (2 * n - 2);
            if c < n {
                c
            } else {
                2 * n - 2 - c
            }
        })
        .collect();
    let params = SlamParams {
        max_keyframes: MAX_KF,
        ..SlamParams::default()
    };
    let mut slam = Slam::new(Camera::BEBOP2, Distortion::default(), params).unwrap();
    let (mut made, mut posed, mut most) = (0, 0, 0);
    let mut ratios = Vec::new();
    for (k, &i) in order.iter().enumerate() {
        let f = slam.track(&gray(&r.frames[i])).unwrap();
        made += usize::from(f.keyframe);
        most = most.max(f.keyframes_in_map);
        assert!(
            f.keyframes_in_map <= MAX_KF,
            "frame {k}: {} keyframes",
            f.keyframes_in_map
        );
        assert_eq!(f.resets, 0, "frame {k}");
        if k >= 45 {
            assert!(f.state.has_pose(), "frame {k} (rendered {i}): {}", f.state.name());
            if k % 15 == 0 {
                if let Ok((est, truth, _, _)) = depth_ratio(&f, &r.frames[i]) {
                    ratios.push(est / truth - 1.0);
                }
            }
        }
        posed += usize::from(f.state.has_pose());
    }
    slam.finish_mapping();
    eprintln!(
        "{} frames: {made} keyframes made, at most {most} kept, {} points left; depth ratio errors {ratios:.3?}",
        order.len(),
        slam.map().points.len()
    );
    assert!(made > 10, "keyframes were dropped: {made} made");
    // Local mapping ran in its thread for each keyframe on the map shared,
    // not on a copy of it.
    assert!(params.threaded);
    assert_eq!(slam.map_copies(), 0);
    assert_eq!(most, MAX_KF);
    // The trajectory also poses the initialisation's first frame, which had
    // no pose when it was tracked.
    assert_eq!(slam.trajectory().len(), posed + 1);
    // Measured: within 1.9 % (45 frames); the 3 % of the test above.
    assert!(
        !ratios.is_empty() && ratios.iter().all(|e| e.abs() < 0.03),
        "{ratios:?}"
    );
}
