//! Fits the decisions' confidence models (`deixis_core::confidence`) on the
//! simulator's trials of one seed and checks them on another.
//!
//! ```text
//! cargo run --release -p deixis-sim --example fit_confidence -- \
//!     crates/deixis-core/data/confidence.json [FIT_SEED REPEAT HELD_OUT_SEED]
//! ```
//!
//! Defaults: fitted on seed 1 with 3 repeats of the Table 2, Table 3 and
//! gesture protocols, checked on seed 2 (1 repeat). Prints each method's
//! reliability curve and expected calibration error on the held-out seed.

use deixis_core::confidence::features;
use deixis_core::confidence::{ece, fit, reliability, MethodModel, Model, BINS, FEATURES, FEATURE_NAMES};
use deixis_core::select::Method;
use deixis_sim::experiment::{judged_trials, Judged};
use serde_json::json;

const L2: f64 = 1e-3;
const ITERATIONS: usize = 100;

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let out = args
        .first()
        .ok_or("usage: fit_confidence OUT.json [FIT_SEED REPEAT HELD_OUT_SEED]")?;
    deixis_sim::check_replaceable(std::path::Path::new(out))?;
    let num = |i: usize, d: u64| -> Result<u64, String> {
        args.get(i)
            .map_or(Ok(d), |s| s.parse().map_err(|e| format!("argument {i} `{s}`: {e}")))
    };
    let (fit_seed, repeat, held_seed) = (num(1, 1)?, num(2, 3)?, num(3, 2)?);
    let methods = Method::ALL;
    let train = judged_trials(&methods, usize::try_from(repeat).map_err(|e| e.to_string())?, fit_seed);
    let held = judged_trials(&methods, 1, held_seed);
    let mut models = Vec::new();
    let mut scored = serde_json::Map::new();
    for m in methods {
        let of = |j: &&Judged| j.decision.method == m.name();
        let samples = |window: bool| -> Vec<([f64; FEATURES], usize)> {
            train
                .iter()
                .filter(of)
                .filter(|j| j.decision.window.is_some() == window)
                .map(|j| (features(&j.decision), j.class()))
                .collect()
        };
        let (sw, sn) = (samples(true), samples(false));
        let window: [[f64; FEATURES]; 3] = fit(&sw, L2, ITERATIONS);
        let none: [[f64; FEATURES]; 2] = fit(&sn, L2, ITERATIONS);
        let model = MethodModel {
            method: m.name().to_string(),
            window,
            none: none[0],
        };
        let judge = |set: &[Judged]| -> Vec<(f64, bool)> {
            set.iter()
                .filter(of)
                .map(|j| {
                    let c = model.assess(&features(&j.decision), j.decision.window.is_some());
                    (c.of_decision(), j.right())
                })
                .collect()
        };
        let (pairs, train_pairs) = (judge(&held), judge(&train));
        let train_ece = ece(&reliability(&train_pairs, BINS)).unwrap_or(f64::NAN);
        println!("  on its own trials (seed {fit_seed}): ECE {train_ece:.4}");
        let curve = reliability(&pairs, BINS);
        let e = ece(&curve).unwrap_or(f64::NAN);
        println!(
            "{}: fitted on {} window and {} none decisions; held out (seed {held_seed}): {} decisions, ECE {e:.4}",
            m.name(),
            sw.len(),
            sn.len(),
            pairs.len()
        );
        println!("  confidence   decisions  mean conf  accuracy");
        for b in curve.iter().filter(|b| b.count > 0) {
            println!(
                "  {:.1}–{:.1}   {:>9}  {:>9.3}  {:>8.3}",
                b.lo, b.hi, b.count, b.confidence, b.accuracy
            );
        }
        scored.insert(
            m.name().to_string(),
            json!({"fit_window": sw.len(), "fit_none": sn.len(), "held_out": pairs.len(), "ece_held_out": e}),
        );
        models.push(model);
    }
    let model = Model {
        features: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
        provenance: json!({
            "fitted_by": "cargo run --release -p deixis-sim --example fit_confidence",
            "trials": "deixis_sim::experiment::judged_trials: Table 2, Table 3 and the gestures protocol, own T-pose calibration",
            "fit_seed": fit_seed,
            "fit_repeat": repeat,
            "held_out_seed": held_seed,
            "held_out_repeat": 1,
            "l2": L2,
            "iterations": ITERATIONS,
            "bins": BINS,
            "methods": scored,
        }),
        methods: models,
    };
    let text = serde_json::to_string_pretty(&model).map_err(|e| e.to_string())?;
    // Beside the target, then renamed over it: never half-written; and
    // never over a FIFO, a device or a folder.
    deixis_sim::write_replacing(std::path::Path::new(out), &(text + "\n"))?;
    println!("wrote {out}");
    Ok(())
}
