//! The whole SLAM on a folder of still photos taken metres apart: the eight
//! Herz-Jesu views (Strecha et al. 2008) with their ground-truth cameras.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::camera::Camera;
use deixis_slam::geometry::{triangulate, Se3};
use deixis_slam::orb::Gray;
use deixis_slam::system::{FrameResult, Slam, SlamParams};
use deixis_slam::trajectory::{align_and_ate, path_length, Pose};
use nalgebra::{Matrix3, Vector3};
use std::sync::OnceLock;

fn data(rel: &str) -> std::path::PathBuf {
    deixis_core::testdata::path(rel)
}

/// Ground truth of view i as `camera_from_world` (the files give R with the
/// camera's axes as columns and the centre C).
fn truth(i: usize) -> Se3 {
    let text = std::fs::read_to_string(data(&format!("slam/herz-jesu-p8/cameras-full-res/{i:04}.jpg.camera"))).unwrap();
    let v: Vec<f64> = text.split_whitespace().map(|x| x.parse().unwrap()).collect();
    let r = Matrix3::new(v[12], v[13], v[14], v[15], v[16], v[17], v[18], v[19], v[20]);
    let c = Vector3::new(v[21], v[22], v[23]);
    Se3 {
        r: r.transpose(),
        t: -(r.transpose() * c),
    }
}

struct Run {
    slam: Slam,
    results: Vec<FrameResult>,
    /// The final trajectory (`camera_from_world` of views 0..8).
    poses: Vec<Se3>,
}

fn run() -> &'static Run {
    static R: OnceLock<Run> = OnceLock::new();
    R.get_or_init(|| {
        let text = std::fs::read_to_string(data("slam/herz-jesu-p8/camera.yaml")).unwrap();
        let cf = Camera::from_yaml_str(&text).unwrap();
        let mut slam = Slam::new(cf.camera, cf.distortion, SlamParams::default()).unwrap();
        let mut results = Vec::new();
        for i in 0..8 {
            let img = image::open(data(&format!("slam/herz-jesu-p8/images/{i:04}.jpg"))).unwrap();
            // As `deixis slam` reads it: decoded to RGB, then grey.
            let r = slam.track(&Gray::from_rgb(&img.to_rgb8())).unwrap();
            eprintln!(
                "view {i}: {} kf {} points {}",
                r.state.name(),
                r.keyframe,
                r.map_points.len()
            );
            results.push(r);
        }
        slam.finish_mapping();
        let traj = slam.trajectory();
        assert_eq!(traj.iter().map(|t| t.0).collect::<Vec<_>>(), (0..8).collect::<Vec<_>>());
        let poses = traj.iter().map(|t| t.1).collect();
        Run { slam, results, poses }
    })
}

fn angle(r: &Matrix3<f64>) -> f64 {
    (((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0)).acos().to_degrees()
}

#[test]
fn every_view_is_tracked_and_consecutive_motions_match_the_truth() {
    let r = run();
    assert!(
        r.results[1..].iter().all(|f| f.state.has_pose()),
        "a view was not tracked"
    );
    for a in 0..7 {
        let b = a + 1;
        let est = r.poses[b].compose(&r.poses[a].inverse());
        let tru = truth(b).compose(&truth(a).inverse());
        let dr = angle(&(tru.r.transpose() * est.r));
        let dt = est
            .t
            .normalize()
            .dot(&tru.t.normalize())
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        // The live (tracking-time) estimate, before local bundle adjustment.
        let live = match (a, r.results[b].pose) {
            (0, Some(pb)) => Some(pb),
            (_, Some(pb)) => r.results[a].pose.map(|pa| pb.compose(&pa.inverse())),
            _ => None,
        };
        let live_dr = live.map_or(f64::NAN, |l| angle(&(tru.r.transpose() * l.r)));
        eprintln!("views {a}-{b}: rotation error {dr:.3}°, translation direction error {dt:.3}° (at tracking time: rotation {live_dr:.3}°)");
        assert!(dr < 1.0 && dt < 2.0, "views {a}-{b}: {dr}° / {dt}°");
    }
}

#[test]
fn trajectory_and_facade_depths_agree_with_the_truth() {
    let r = run();
    let est: Vec<Pose> = r
        .poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let w = p.inverse();
            Pose {
                t: i as f64,
                position: [w.t.x, w.t.y, w.t.z],
                rotation: w.quaternion_xyzw(),
            }
        })
        .collect();
    let gt: Vec<Pose> = (0..8)
        .map(|i| {
            let w = truth(i).inverse();
            Pose {
                t: i as f64,
                position: [w.t.x, w.t.y, w.t.z],
                rotation: w.quaternion_xyzw(),
            }
        })
        .collect();
    let ate = align_and_ate(&est, &gt, 0.1).unwrap();
    let len = path_length(&gt);
    eprintln!(
        "ATE {:.4} m over a {len:.2} m path ({:.2} %)",
        ate.rmse_m,
        100.0 * ate.rmse_m / len
    );
    assert!(ate.rmse_m < 0.02 * len);
    // Depth ordering: each map point triangulated again from two of its
    // keyframes with the true cameras; its depth in the last view against
    // the SLAM's, ranked.
    let map = r.slam.map();
    let k = r.slam.intrinsics();
    let last = r.poses[7];
    let (mut de, mut dt) = (Vec::new(), Vec::new());
    for p in map.points.iter().filter(|p| !p.bad && p.obs.len() >= 2) {
        let (ka, ia) = p.obs[0];
        let (kb, ib) = p.obs[p.obs.len() - 1];
        let (fa, fb) = (&map.keyframes[ka], &map.keyframes[kb]);
        let (qa, qb) = (fa.features.kps[ia], fb.features.kps[ib]);
        let Some(x) = triangulate(
            &truth(fa.frame),
            &truth(fb.frame),
            k.normalise(qa.u, qa.v),
            k.normalise(qb.u, qb.v),
        ) else {
            continue;
        };
        let (zt, ze) = (truth(7).apply(&x).z, last.apply(&p.pos).z);
        if zt > 0.0 && ze > 0.0 {
            dt.push(zt);
            de.push(ze);
        }
    }
    let rank = |v: &[f64]| {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut r = vec![0.0; v.len()];
        for (k, &i) in idx.iter().enumerate() {
            r[i] = k as f64;
        }
        r
    };
    let (re, rt) = (rank(&de), rank(&dt));
    let n = re.len() as f64;
    let d2: f64 = re.iter().zip(&rt).map(|(a, b)| (a - b).powi(2)).sum();
    let spearman = 1.0 - 6.0 * d2 / (n * (n * n - 1.0));
    eprintln!("{} points: Spearman rank correlation of depths {spearman:.4}", de.len());
    assert!(de.len() >= 500 && spearman > 0.95);
}
