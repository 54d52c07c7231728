// A developer diagnostic run by hand: a panic on a malformed argument is its error message.
#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Prints, for trials of a protocol, the truth, the decisions and the fused
//! point against the true hit's projection. `cargo run --example debug_trial -- table2 [noise0]`
use deixis_core::engine::SelectOptions;
use deixis_core::select::Method;
use deixis_sim::experiment::decide;
use deixis_sim::protocol::{self, CalibrationMode};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("table2", String::as_str);
    let mut p = if which == "table3" {
        protocol::table3(1, 1)
    } else {
        protocol::table2(1)
    };
    if args.iter().any(|a| a == "noise0") {
        let n = &mut p.noise;
        n.keypoint_sigma_px = 0.0;
        n.keypoint_corr_sigma_px = 0.0;
        n.keypoint_dropout = 0.0;
        n.skeleton_miss = 0.0;
        n.box_sigma_px = 0.0;
        n.box_miss = 0.0;
        n.false_box_rate = 0.0;
        n.map_depth_sigma = 0.0;
        n.map_px_sigma = 0.0;
        n.aim_sigma_deg = 0.0;
        n.drift_sigma_m = 0.0;
        n.drift_yaw_sigma_deg = 0.0;
        n.bystander_prob = 0.0;
    }
    for a in &args {
        if let Some(v) = a.strip_prefix("iid=") {
            p.noise.keypoint_sigma_px = v.parse().unwrap();
        }
        if let Some(v) = a.strip_prefix("corr=") {
            p.noise.keypoint_corr_sigma_px = v.parse().unwrap();
        }
        if let Some(v) = a.strip_prefix("depth=") {
            p.noise.map_depth_sigma = v.parse().unwrap();
        }
        if let Some(v) = a.strip_prefix("aim=") {
            p.noise.aim_sigma_deg = v.parse().unwrap();
        }
    }
    let run = protocol::run(&p, 1, CalibrationMode::True, |_, _| {});
    let d3 = decide(
        &run,
        SelectOptions {
            method: Method::Paper3d,
            smooth: 10,
            window_s: 4.0,
        },
    );
    let df = decide(
        &run,
        SelectOptions {
            method: Method::FusedRay,
            smooth: 10,
            window_s: 4.0,
        },
    );
    if args.iter().any(|a| a == "arm") {
        arm_check(&p, &run, &["exp3-p7-w4", "exp3-p1-w4"]);
        return;
    }
    if args.iter().any(|a| a == "score") {
        for (name, d) in [("paper3d", &d3), ("fused", &df)] {
            let judged = match deixis_sim::experiment::judge_decisions(&run.truth, d) {
                Ok(j) => j,
                Err(e) => {
                    eprintln!("{name}: {e}");
                    std::process::exit(1);
                }
            };
            let c = judged.confusion(&run.truth, |_| true);
            let r4 = judged.confusion(&run.truth, |t| t.row == Some(4));
            println!("{name}: F1 {:?} MCC {:?} | row4 F1 {:?}", c.f1(), c.mcc(), r4.f1());
        }
        return;
    }
    for (i, ((spec, _), t)) in p.trials.iter().zip(&run.truth).enumerate() {
        let truth_px = spec
            .human
            .arm_ray()
            .and_then(|(o, d)| spec.building.cast(o, d))
            .and_then(|h| spec.camera.project(h))
            .map(|x| x.0);
        let f = &df[i];
        let q = &d3[i];
        // The box of the window meant (or of every window, for none), from
        // the trial's first frame.
        let boxes: Vec<[f64; 4]> = run
            .logs
            .iter()
            .flat_map(|l| &l.1.frames)
            .find(|fr| fr.trial.as_deref() == Some(&t.trial))
            .map(|fr| {
                fr.windows
                    .iter()
                    .filter(|b| t.window.is_none() || b.id == t.window)
                    .map(|b| [b.x1, b.y1, b.x2, b.y2].map(f64::round))
                    .collect()
            })
            .unwrap_or_default();
        println!(
            "{:28} row {:?} boxes {:?} truth {:6} fused {:6} paper3d {:6} | true_px {:?} fused_px {:?} p3_px {:?}",
            t.trial,
            t.row,
            boxes,
            t.window.clone().unwrap_or("-".into()),
            f.window.clone().unwrap_or("-".into()),
            q.window.clone().unwrap_or("-".into()),
            truth_px.map(|p| [p[0].round(), p[1].round()]),
            f.target_px.map(|p| [p[0].round(), p[1].round()]),
            q.target_px.map(|p| [p[0].round(), p[1].round()]),
        );
    }
}

#[allow(dead_code)]
pub fn arm_check(p: &deixis_sim::protocol::Protocol, run: &deixis_sim::protocol::SimRun, names: &[&str]) {
    use deixis_core::select::{fused, FrameInput};
    let log = &run.logs[0].1;
    let cal = log.header.calibration.clone().unwrap();
    for (spec, _) in &p.trials {
        if !names.iter().any(|n| spec.name == *n) {
            continue;
        }
        let f = log
            .frames
            .iter()
            .find(|f| f.trial.as_deref() == Some(&spec.name))
            .unwrap();
        let j = spec.human.joints();
        let input = FrameInput {
            camera: &log.header.camera,
            calibration: &cal,
            user: &f.people[0],
            windows: &f.windows,
            map_points: &f.map_points,
        };
        let a = fused::arm_ray(&input, [0.0, -0.139, 0.99]).unwrap();
        let (s, w) = if matches!(spec.human.pose, deixis_sim::human::Pose::Point { right: true, .. }) {
            (2, 4)
        } else {
            (5, 7)
        };
        println!(
            "{} true S {:?} W {:?} neck {:?}",
            spec.name,
            spec.camera.to_camera(j[s]),
            spec.camera.to_camera(j[w]),
            spec.camera.to_camera(j[1])
        );
        println!(
            "{} est  S {:?} W {:?} neck {:.3}",
            spec.name, a.shoulder, a.wrist, a.neck_depth_m
        );
        let cl: Vec<f64> = [(2, 3), (3, 4), (1, 8), (1, 2)]
            .iter()
            .map(|&(a, b)| cal.segment_m_rays(&log.header.camera, a, b).unwrap())
            .collect();
        println!(
            "cal segs {:?} true upper {:.3} fore {:.3}",
            cl,
            0.186 * 1.75,
            0.146 * 1.75
        );
    }
}
