//! The upper-body refiner on a data file of `refiner_data` (crops and
//! joints), run from Rust as the pipeline runs it: per joint the median
//! error against the rig's joint, in torso lengths, of BlazePose's joint
//! and of the refiner's; with `--print K` the first K rows' answers (crop
//! units), to set beside the training script's.
//!
//! `cargo run --release -p deixis-pipeline --example refiner_eval -- MODEL.onnx PREFIX [--print K]`
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_vision::refine::{Refiner, CROP_TORSOS, REFINED_JOINTS, REFINE_SIDE};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let mut refiner = Refiner::load(std::path::Path::new(&a[1])).unwrap();
    let prefix = &a[2];
    let print: usize = a
        .iter()
        .position(|s| s == "--print")
        .map_or(0, |i| a[i + 1].parse().unwrap());
    let bin = std::fs::read(format!("{prefix}.bin")).unwrap();
    let csv = std::fs::read_to_string(format!("{prefix}.csv")).unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let n = REFINE_SIDE * REFINE_SIDE * 3;
    let (mut eb, mut er) = (vec![vec![]; 8], vec![vec![]; 8]);
    let (mut pw_b, mut pw_r) = (vec![], vec![]);
    for (i, line) in lines.enumerate() {
        let f: Vec<f64> = line.split(',').map(|s| s.parse().unwrap_or(f64::NAN)).collect();
        let mut given = [None; 8];
        let mut rig = [[0.0; 2]; 8];
        for (k, j) in REFINED_JOINTS.iter().enumerate() {
            let (x, y, c) = (
                f[col(&format!("bx{j}"))],
                f[col(&format!("by{j}"))],
                f[col(&format!("bc{j}"))],
            );
            if x.is_finite() && y.is_finite() {
                given[k] = Some([x, y, c]);
            }
            rig[k] = [f[col(&format!("rx{j}"))], f[col(&format!("ry{j}"))]];
        }
        let got = refiner.in_crop(&bin[i * n..(i + 1) * n], &given).unwrap();
        if i < print {
            let cells: Vec<String> = got.iter().flat_map(|p| p.iter().map(|v| format!("{v:.5}"))).collect();
            println!("row {i}: {}", cells.join(" "));
        }
        let d = |p: [f64; 2], q: [f64; 2]| (p[0] - q[0]).hypot(p[1] - q[1]) * CROP_TORSOS;
        for k in 0..8 {
            if let Some([x, y, _]) = given[k] {
                eb[k].push(d([x, y], rig[k]));
                er[k].push(d(got[k], rig[k]));
            }
        }
        if f[col("kind")] == 0.0 {
            let w = if f[col("right")] == 1.0 { 3 } else { 6 };
            if let Some([x, y, _]) = given[w] {
                pw_b.push(d([x, y], rig[w]));
                pw_r.push(d(got[w], rig[w]));
            }
        }
    }
    println!("median error, torso lengths: BlazePose -> refiner");
    for (k, j) in REFINED_JOINTS.iter().enumerate() {
        println!(
            "  joint {j}: {:.4} -> {:.4} ({} crops)",
            median(&mut eb[k]),
            median(&mut er[k]),
            eb[k].len()
        );
    }
    println!(
        "  pointing wrist: {:.4} -> {:.4} ({} crops)",
        median(&mut pw_b),
        median(&mut pw_r),
        pw_b.len()
    );
}
