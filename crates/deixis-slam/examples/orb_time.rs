//! Times ORB extraction on an 856 × 480 frame (the Herz-Jesu photo 0 resized,
//! as `tools/opencv_orb_bench.py` gives OpenCV). A developer aid beside the
//! criterion bench:
//!
//! - `orb_time [--image FILE] [RUNS]`: the median of RUNS (200) runs on two threads and on
//!   one, and a fingerprint of the output (FNV-1a over every feature and
//!   descriptor, so that a faster path can be checked to give the same
//!   features); FILE (any size) instead of the Herz-Jesu photo, as is;
//! - `orb_time one|two RUNS`: RUNS extractions and nothing else (for a
//!   profiler);
//!
//! `tools/orb_side_by_side.py` runs it in turns with OpenCV's ORB.
#![allow(clippy::unwrap_used, clippy::expect_used)]
use deixis_slam::orb::{extract, Gray, OrbParams};
use std::time::Instant;

fn median_ms(runs: usize, f: &mut dyn FnMut()) -> f64 {
    for _ in 0..10 {
        f();
    }
    let mut t: Vec<f64> = (0..runs.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1000.0
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn main() {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let g = if args.first().is_some_and(|a| a == "--image") {
        let file = args.get(1).expect("--image FILE").clone();
        args.drain(..2);
        Gray::from_image(&image::open(&file).unwrap())
    } else {
        let p = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../../../shared/data/slam/herz-jesu-p8/images/0000.jpg");
        Gray::from_image(&image::open(&p).unwrap()).resize(856, 480)
    };
    let two = OrbParams::default();
    let one = OrbParams { parallel: false, ..two };
    if let [mode, runs] = &args[..] {
        let p = if mode == "one" { one } else { two };
        for _ in 0..runs.parse::<usize>().unwrap() {
            std::hint::black_box(extract(&g, &p));
        }
        return;
    }
    let runs = args.first().map_or(200, |r| r.parse().unwrap());
    let (feats, descs) = extract(&g, &two);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |v: u64| {
        for b in v.to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for f in &feats {
        for v in [
            f.x.to_bits(),
            f.y.to_bits(),
            f.level as u64,
            f.angle.to_bits(),
            f.response.to_bits(),
        ] {
            eat(v);
        }
    }
    for d in &descs {
        for &w in d {
            eat(u64::from(w));
        }
    }
    let a = median_ms(runs, &mut || {
        std::hint::black_box(extract(&g, &two));
    });
    let b = median_ms(runs, &mut || {
        std::hint::black_box(extract(&g, &one));
    });
    println!(
        "deixis-slam ORB, {} features (fingerprint {h:016x}): median {a:.2} ms on two threads, {b:.2} ms on one",
        feats.len()
    );
}
