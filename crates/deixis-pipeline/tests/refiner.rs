//! The built-in upper-body refiner on rendered people it was not trained
//! on (seed 19 of `refiner_scenes`, the training script's validation seed),
//! through BlazePose as the pipeline runs it: its joints land nearer the
//! rig's than BlazePose's (the neck, the shoulders and the mid-hip, the
//! joints the pipeline takes from it), the pointing shoulder most of all.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_sim::body::{default_dir, BodyAssets};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions};
use deixis_vision::refine::{Refiner, RefinerModel, APPLIED_JOINTS, REFINED_JOINTS};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// People of seed 19 looked at.
const PEOPLE: u64 = 24;
/// How far a median may move from what was measured, torso lengths.
const TOL: f64 = 0.004;

#[test]
fn the_refiner_puts_the_joints_nearer_the_rigs() {
    let assets = BodyAssets::load(&default_dir()).unwrap();
    let mut pose = PoseEstimator::load_tract(
        &default_model_dir(),
        PoseOptions {
            tracking: false,
            model: LandmarkModel::Heavy,
            ..PoseOptions::default()
        },
    )
    .unwrap();
    let mut refiner = Refiner::open(&RefinerModel::Builtin).unwrap();
    let (mut eb, mut er, mut sb, mut sr) = (vec![], vec![], vec![], vec![]);
    for t in 0..PEOPLE {
        let sc = deixis_pipeline::refiner_scenes::scene(&assets, 19, t).unwrap();
        pose.reset();
        let Some(p) = pose.process(&sc.image).unwrap().first().map(|p| p.body25()) else {
            continue;
        };
        let mut q = p;
        if !refiner.refine(&sc.image, &mut q).unwrap() {
            continue;
        }
        let (n, h) = (sc.rig.joints[1].unwrap(), sc.rig.joints[8].unwrap());
        let torso = (n.x - h.x).hypot(n.y - h.y);
        let pointing_shoulder = if sc.right { 2 } else { 5 };
        // The elbows and wrists, and every joint outside 1-8, are
        // BlazePose's as they were.
        for j in 0..25 {
            if !APPLIED_JOINTS.contains(&j) {
                assert_eq!(p.joints[j], q.joints[j], "joint {j}");
            }
        }
        for j in REFINED_JOINTS.into_iter().filter(|j| APPLIED_JOINTS.contains(j)) {
            let (Some(a), Some(b), Some(r)) = (p.joints[j], q.joints[j], sc.rig.joints[j]) else {
                assert!(
                    p.joints[j].is_none() == q.joints[j].is_none(),
                    "joint {j} appeared or went"
                );
                continue;
            };
            // A joint BlazePose gave keeps its confidence.
            assert_eq!(a.c, b.c);
            let (d0, d1) = (
                (a.x - r.x).hypot(a.y - r.y) / torso,
                (b.x - r.x).hypot(b.y - r.y) / torso,
            );
            eb.push(d0);
            er.push(d1);
            if sc.kind == 0 && j == pointing_shoulder {
                sb.push(d0);
                sr.push(d1);
            }
        }
    }
    let (mb, mr, msb, msr) = (median(&mut eb), median(&mut er), median(&mut sb), median(&mut sr));
    println!(
        "{} joints: BlazePose {mb:.4}, refined {mr:.4} torso lengths; pointing shoulder ({}): {msb:.4} -> {msr:.4}",
        eb.len(),
        sb.len()
    );
    assert!((mb - MEASURED_BLAZE).abs() < TOL, "{mb}");
    assert!((mr - MEASURED_REFINED).abs() < TOL, "{mr}");
    assert!((msb - MEASURED_SHOULDER_BLAZE).abs() < TOL, "{msb}");
    assert!((msr - MEASURED_SHOULDER_REFINED).abs() < TOL, "{msr}");
}

// Measured on the 24 people (medians, torso lengths; 96 joints, 14
// pointing shoulders).
const MEASURED_BLAZE: f64 = 0.0576;
const MEASURED_REFINED: f64 = 0.0332;
const MEASURED_SHOULDER_BLAZE: f64 = 0.1107;
const MEASURED_SHOULDER_REFINED: f64 = 0.0456;
