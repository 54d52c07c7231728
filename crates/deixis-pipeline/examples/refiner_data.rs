//! Training data for the upper-body refiner (`deixis_vision::refine`,
//! `tools/train_refiner.py`): rendered people, BlazePose (heavy) on each
//! frame, and per person found the crop the refiner reads (centred on
//! BlazePose's neck, three of its torso lengths on a side) with, in the
//! crop's units, BlazePose's joints 1-8 and the rig's.
//!
//! `cargo run --release -p deixis-pipeline --example refiner_data -- PEOPLE SEED OUT`
//! writes `OUT.bin` (the crops, 128 × 128 × 3 bytes each, one after the
//! other) and `OUT.csv` (a row per crop). The people: 70% seen from 2-8 m
//! behind and up to 0.6 of that to the side, the drone 1.5-3.5 m up,
//! pointing with either arm at a window of a facade 10-25 m beyond or in a
//! direction across Table 2's span, turned up to ±20° (the scenes of
//! `arm_direction`'s `ARM_WIDE`); 15% in the calibration's T-pose facing
//! the drone 2.5-4 m away; 15% with the arms hanging, seen from behind.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_sim::body::{default_dir, BodyAssets};
use deixis_vision::blazepose::{default_model_dir, LandmarkModel, PoseEstimator, PoseOptions};
use deixis_vision::refine::{sample, Crop, REFINED_JOINTS, REFINE_SIDE};
use std::io::Write;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let people: u64 = a.get(1).map_or(100, |s| s.parse().unwrap());
    let seed: u64 = a.get(2).map_or(1, |s| s.parse().unwrap());
    let out = a.get(3).cloned().unwrap_or_else(|| "refiner".into());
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
    // Written beside their names and renamed over them at the end, so an
    // interrupted run leaves the files as they were; neither may be other
    // than a regular file.
    let (bin_path, csv_path) = (format!("{out}.bin"), format!("{out}.csv"));
    for p in [&bin_path, &csv_path] {
        deixis_sim::check_replaceable(std::path::Path::new(p)).unwrap();
    }
    let mut bin = std::io::BufWriter::new(std::fs::File::create(format!("{bin_path}.tmp")).unwrap());
    let mut csv = std::io::BufWriter::new(std::fs::File::create(format!("{csv_path}.tmp")).unwrap());
    let mut head = vec!["person".to_string(), "kind".into(), "outfit".into(), "right".into()];
    for j in REFINED_JOINTS {
        head.extend([format!("bx{j}"), format!("by{j}"), format!("bc{j}")]);
    }
    for j in REFINED_JOINTS {
        head.extend([format!("rx{j}"), format!("ry{j}")]);
    }
    head.push("side".into());
    writeln!(csv, "{}", head.join(",")).unwrap();
    let mut crop_bytes = vec![0u8; REFINE_SIDE * REFINE_SIDE * 3];
    let (mut found, mut kept) = (0, 0);
    for t in 0..people {
        let sc = deixis_pipeline::refiner_scenes::scene(&assets, seed, t).unwrap();
        let (img, rig, kind, right) = (sc.image, sc.rig, sc.kind, sc.right);
        pose.reset();
        let found_people = pose.process(&img).unwrap();
        let Some(neck) = rig.joints[1] else { continue };
        // The person nearest the rig's neck.
        let Some(p) = found_people.iter().map(|p| p.body25()).min_by(|x, y| {
            let d = |s: &deixis_core::skeleton::Skeleton| {
                s.joints[1].map_or(f64::INFINITY, |q| (q.x - neck.x).hypot(q.y - neck.y))
            };
            d(x).total_cmp(&d(y))
        }) else {
            continue;
        };
        found += 1;
        let Some(crop) = Crop::of(&p) else { continue };
        if REFINED_JOINTS.iter().any(|&j| rig.joints[j].is_none()) {
            continue;
        }
        let near = p.joints[1].is_some_and(|q| (q.x - neck.x).hypot(q.y - neck.y) < 0.3 * crop.side);
        if !near {
            continue;
        }
        sample(&img, &crop, &mut crop_bytes);
        bin.write_all(&crop_bytes).unwrap();
        let mut row = vec![
            t.to_string(),
            kind.to_string(),
            sc.outfit.to_string(),
            u8::from(right).to_string(),
        ];
        for j in REFINED_JOINTS {
            match p.joints[j] {
                Some(q) => {
                    let [x, y] = crop.to_unit(q.x, q.y);
                    row.extend([format!("{x:.5}"), format!("{y:.5}"), format!("{:.4}", q.c)]);
                }
                None => row.extend(["nan".into(), "nan".into(), "0".into()]),
            }
        }
        for j in REFINED_JOINTS {
            let q = rig.joints[j].unwrap();
            let [x, y] = crop.to_unit(q.x, q.y);
            row.extend([format!("{x:.5}"), format!("{y:.5}")]);
        }
        row.push(format!("{:.2}", crop.side));
        writeln!(csv, "{}", row.join(",")).unwrap();
        kept += 1;
        if t % 200 == 0 {
            eprintln!("{t}: {found} found, {kept} kept");
        }
    }
    bin.flush().unwrap();
    csv.flush().unwrap();
    for p in [&bin_path, &csv_path] {
        std::fs::rename(format!("{p}.tmp"), p).unwrap();
    }
    println!("{people} people, {found} found, {kept} crops written to {out}.bin and {out}.csv");
}
